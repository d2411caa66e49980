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
    let net = |e: std::io::Error| TeleopError::Network(format!("{method} http://{server}{path}: {e}"));
    let mut tcp = std::net::TcpStream::connect(server).map_err(net)?;
    tcp.set_read_timeout(Some(Duration::from_secs(10))).map_err(net)?;
    let body = body.unwrap_or("");
    let request = format!(
        "{method} {path} HTTP/1.1\r\nHost: {server}\r\nConnection: close\r\nContent-Type: application/json\r\nContent-Length: {}\r\n\r\n{body}",
        body.len()
    );
    tcp.write_all(request.as_bytes()).map_err(net)?;
    let mut response = String::new();
    tcp.read_to_string(&mut response).map_err(net)?;
    let malformed = || TeleopError::Network(format!("{method} http://{server}{path}: not an HTTP response"));
    let (head, body) = response.split_once("\r\n\r\n").ok_or_else(malformed)?;
    let status = head.split(' ').nth(1).and_then(|s| s.parse().ok()).ok_or_else(malformed)?;
    Ok((status, body.to_string()))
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
    fn the_video_mids_come_in_m_line_order() {
        let sdp = "v=0\r\nm=video 9 UDP/TLS/RTP/SAVPF 96\r\na=mid:0\r\nm=video 9 UDP/TLS/RTP/SAVPF 96\r\na=mid:1\r\nm=application 9 UDP/DTLS/SCTP webrtc-datachannel\r\na=mid:2\r\n";
        assert_eq!(video_mids(sdp), ["0", "1"]);
    }
}
