//! Signalling: the offer and the answer as the original's Firestore document held them —
//! `{"sdp": …, "type": "offer" | "answer"}` — carried by fovea's own HTTP server
//! (`GET /webrtc/offer`, `POST /webrtc/answer`; docs/teleop-protocol.md).

use crate::TeleopError;
use serde::{Deserialize, Serialize};
use std::io::{Read, Write};
use std::time::Duration;

/// An SDP offer or answer, the two fields of the original's signalling document.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct SessionDescription {
    /// The SDP text.
    pub sdp: String,
    /// `offer` or `answer`.
    #[serde(rename = "type")]
    pub kind: String,
}

impl SessionDescription {
    /// An offer.
    pub fn offer(sdp: String) -> Self {
        SessionDescription { sdp, kind: "offer".into() }
    }

    /// An answer.
    pub fn answer(sdp: String) -> Self {
        SessionDescription { sdp, kind: "answer".into() }
    }
}

/// Reads an answer's body. Lenient where the headset app is: it builds its JSON by string
/// interpolation and escapes only `\n`, so the SDP's CR characters arrive raw inside the
/// string, which strict JSON refuses (docs/research/webrtc-link.md §1.1).
pub fn parse_answer(body: &str) -> Result<String, String> {
    let description: SessionDescription = serde_json::from_str(body)
        .or_else(|_| serde_json::from_str(&body.replace('\r', "\\r")))
        .map_err(|e| format!("the body must be {{\"sdp\": \"…\", \"type\": \"answer\"}} ({e})"))?;
    if description.kind != "answer" {
        return Err(format!("expected \"type\": \"answer\", got {:?}", description.kind));
    }
    if !description.sdp.starts_with("v=0") {
        return Err("the sdp is not a session description (it must start with v=0)".into());
    }
    Ok(description.sdp)
}

/// One HTTP/1.1 request to fovea's server at `server` (`host:port`), `Connection: close`:
/// the status and the body. Enough for the signalling's two requests (the bot, the tests).
pub fn http_request(
    server: &str,
    method: &str,
    path: &str,
    body: Option<&str>,
) -> Result<(u16, String), TeleopError> {
    http_request_url(method, &format!("http://{server}{path}"), body, &[])
}

/// One HTTP/1.1 request to `url` (`http://` or `https://`, the latter on the system OpenSSL
/// with its trust store), `Connection: close`, with extra `headers`: the status and the body
/// (chunked or not). The Firestore exchange needs no more.
pub fn http_request_url(
    method: &str,
    url: &str,
    body: Option<&str>,
    headers: &[(&str, &str)],
) -> Result<(u16, String), TeleopError> {
    let net = |e: &dyn std::fmt::Display| TeleopError::Network(format!("{method} {url}: {e}"));
    let Some(HttpUrl { tls, authority, host, address, path }) = HttpUrl::parse(url) else {
        return Err(net(&"not an http:// or https:// URL"));
    };
    let tcp = std::net::TcpStream::connect(&address).map_err(|e| net(&e))?;
    tcp.set_read_timeout(Some(Duration::from_secs(10))).map_err(|e| net(&e))?;
    let body = body.unwrap_or("");
    let mut request = format!(
        "{method} {path} HTTP/1.1\r\nHost: {authority}\r\nConnection: close\r\nContent-Type: application/json\r\nContent-Length: {}\r\n",
        body.len()
    );
    for (k, v) in headers {
        request.push_str(&format!("{k}: {v}\r\n"));
    }
    request.push_str("\r\n");
    request.push_str(body);
    let mut response = Vec::new();
    if tls {
        let connector =
            openssl::ssl::SslConnector::builder(openssl::ssl::SslMethod::tls()).map_err(|e| net(&e))?.build();
        let mut stream = connector.connect(host, tcp).map_err(|e| net(&e))?;
        stream.write_all(request.as_bytes()).map_err(|e| net(&e))?;
        read_all(&mut stream, &mut response).map_err(|e| net(&e))?;
    } else {
        let mut tcp = tcp;
        tcp.write_all(request.as_bytes()).map_err(|e| net(&e))?;
        read_all(&mut tcp, &mut response).map_err(|e| net(&e))?;
    }
    let response = String::from_utf8_lossy(&response);
    let (head, body) = response.split_once("\r\n\r\n").ok_or_else(|| net(&"not an HTTP response"))?;
    let status = head.split(' ').nth(1).and_then(|s| s.parse().ok()).ok_or_else(|| net(&"no status"))?;
    let chunked = head.lines().any(|l| {
        l.to_ascii_lowercase().starts_with("transfer-encoding:") && l.to_ascii_lowercase().contains("chunked")
    });
    let body =
        if chunked { dechunk(body).ok_or_else(|| net(&"a broken chunked body"))? } else { body.to_string() };
    Ok((status, body))
}

/// The parts of an `http://` or `https://` URL a request needs.
pub struct HttpUrl<'a> {
    /// `https`.
    pub tls: bool,
    /// `host[:port]` as written (the `Host` header).
    pub authority: &'a str,
    /// The host alone (TLS's server name).
    pub host: &'a str,
    /// `host:port`, the port defaulted (80, 443): what to connect to.
    pub address: String,
    /// The path and query, `/` at least.
    pub path: &'a str,
}

impl<'a> HttpUrl<'a> {
    /// None for anything but `http://` and `https://`.
    pub fn parse(url: &'a str) -> Option<Self> {
        let (tls, rest) = match url.split_once("://")? {
            ("http", rest) => (false, rest),
            ("https", rest) => (true, rest),
            _ => return None,
        };
        let (authority, path) = rest.find('/').map_or((rest, "/"), |i| (&rest[..i], &rest[i..]));
        let host = authority
            .rsplit_once(':')
            .filter(|(_, p)| p.parse::<u16>().is_ok())
            .map_or(authority, |(h, _)| h);
        let address = if authority.len() > host.len() {
            authority.to_string()
        } else {
            format!("{host}:{}", if tls { 443 } else { 80 })
        };
        Some(HttpUrl { tls, authority, host, address, path })
    }
}

/// Reads to the end; a TLS peer that closes without close_notify ends the body too.
fn read_all(stream: &mut impl Read, out: &mut Vec<u8>) -> std::io::Result<()> {
    match stream.read_to_end(out) {
        Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof || e.kind() == std::io::ErrorKind::Other => {
            Ok(())
        }
        r => r.map(|_| ()),
    }
}

/// A `Transfer-Encoding: chunked` body's data.
fn dechunk(mut body: &str) -> Option<String> {
    let mut out = String::new();
    loop {
        let (size, rest) = body.split_once("\r\n")?;
        let size = usize::from_str_radix(size.split(';').next()?.trim(), 16).ok()?;
        if size == 0 {
            return Some(out);
        }
        out.push_str(rest.get(..size)?);
        body = rest.get(size..)?.strip_prefix("\r\n")?;
    }
}

/// `GET /webrtc/offer` (with `query`, e.g. `?token=…&client=…`): the offer's SDP.
pub fn fetch_offer(server: &str, query: &str) -> Result<String, TeleopError> {
    let (status, body) = http_request(server, "GET", &format!("/webrtc/offer{query}"), None)?;
    if status != 200 {
        return Err(TeleopError::Network(format!("the server refused the offer ({status}): {body}")));
    }
    let offer: SessionDescription = serde_json::from_str(&body)
        .map_err(|e| TeleopError::Network(format!("the offer is not {{\"sdp\", \"type\"}} JSON: {e}")))?;
    Ok(offer.sdp)
}

/// `POST /webrtc/answer` (with `query`, e.g. `?token=…`).
pub fn send_answer(server: &str, query: &str, sdp: String) -> Result<(), TeleopError> {
    let body = serde_json::to_string(&SessionDescription::answer(sdp)).expect("serialisable");
    let (status, reply) = http_request(server, "POST", &format!("/webrtc/answer{query}"), Some(&body))?;
    if status != 204 {
        return Err(TeleopError::Network(format!("the server refused the answer ({status}): {reply}")));
    }
    Ok(())
}

/// The local address this host reaches `server` from (a connected UDP socket's; no packet is
/// sent): the one to name in a host candidate.
pub fn local_ip_towards(server: std::net::SocketAddr) -> std::io::Result<std::net::IpAddr> {
    let any: std::net::SocketAddr =
        if server.is_ipv4() { ([0, 0, 0, 0], 0).into() } else { ([0u16; 8], 0).into() };
    let probe = std::net::UdpSocket::bind(any)?;
    probe.connect(server)?;
    Ok(probe.local_addr()?.ip())
}

/// The `a=mid` of each video m-line of an SDP, in order (the offer's left eye, then right).
pub fn video_mids(sdp: &str) -> Vec<String> {
    let mut video = false;
    let mut mids = Vec::new();
    for line in sdp.lines() {
        if let Some(m) = line.strip_prefix("m=") {
            video = m.starts_with("video");
        } else if let Some(mid) = line.strip_prefix("a=mid:").filter(|_| video) {
            mids.push(mid.trim().to_string());
        }
    }
    mids
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_answer_reads_strict_and_as_the_headset_app_writes_it() {
        let strict = r#"{"sdp":"v=0\r\no=- 1 2 IN IP4 0.0.0.0\r\n","type":"answer"}"#;
        assert_eq!(parse_answer(strict).unwrap(), "v=0\r\no=- 1 2 IN IP4 0.0.0.0\r\n");
        // Unity's interpolation: "\n" escaped, the CR raw inside the string.
        let unity = "{\"sdp\":\"v=0\r\\no=- 1 2 IN IP4 0.0.0.0\r\\n\",\"type\":\"answer\"}";
        assert_eq!(parse_answer(unity).unwrap(), "v=0\r\no=- 1 2 IN IP4 0.0.0.0\r\n");
    }

    #[test]
    fn a_wrong_body_says_what_is_expected() {
        let offer = r#"{"sdp":"v=0\r\n","type":"offer"}"#;
        assert!(parse_answer(offer).unwrap_err().contains("\"answer\""));
        assert!(parse_answer("{}").unwrap_err().contains("\"sdp\""));
        assert!(parse_answer(r#"{"sdp":"hello","type":"answer"}"#).unwrap_err().contains("v=0"));
        let json = serde_json::to_string(&SessionDescription::offer("v=0".into())).unwrap();
        assert_eq!(json, r#"{"sdp":"v=0","type":"offer"}"#);
    }

    #[test]
    fn a_url_splits_with_its_default_port() {
        let u = HttpUrl::parse("https://firestore.googleapis.com/v1/projects/p").unwrap();
        assert_eq!(
            (u.tls, u.host, u.address.as_str(), u.path),
            (true, "firestore.googleapis.com", "firestore.googleapis.com:443", "/v1/projects/p")
        );
        let u = HttpUrl::parse("http://127.0.0.1:8080").unwrap();
        assert_eq!(
            (u.tls, u.authority, u.address.as_str(), u.path),
            (false, "127.0.0.1:8080", "127.0.0.1:8080", "/")
        );
        assert!(HttpUrl::parse("stun:example.org").is_none());
    }

    #[test]
    fn a_chunked_body_is_put_back_together() {
        assert_eq!(dechunk("4\r\nWiki\r\n6;x=1\r\npedia \r\n0\r\n\r\n").as_deref(), Some("Wikipedia "));
        assert_eq!(dechunk("5\r\nWiki"), None);
    }

    #[test]
    fn the_video_mids_come_in_m_line_order() {
        let sdp = "v=0\r\nm=video 9 UDP/TLS/RTP/SAVPF 96\r\na=mid:0\r\nm=video 9 UDP/TLS/RTP/SAVPF 96\r\na=mid:1\r\nm=application 9 UDP/DTLS/SCTP webrtc-datachannel\r\na=mid:2\r\n";
        assert_eq!(video_mids(sdp), ["0", "1"]);
    }
}
