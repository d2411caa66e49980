//! The server-reflexive address of a media socket (RFC 8489 Binding): what a STUN server sees
//! this socket as, for the offer's candidates on real networks (`--stun stun:HOST:PORT`), where
//! the headset reaches the robot through a NAT. str0m gathers nothing by itself; this is the
//! one request the original's aiortc made (G:vr/headset.py, its two Google STUN servers).

use std::net::{SocketAddr, ToSocketAddrs, UdpSocket};
use std::time::{Duration, Instant};

const BINDING_REQUEST: u16 = 0x0001;
const BINDING_SUCCESS: u16 = 0x0101;
const MAGIC_COOKIE: u32 = 0x2112_A442;
const XOR_MAPPED_ADDRESS: u16 = 0x0020;
/// Older servers (RFC 3489) answer with this one, not XORed.
const MAPPED_ADDRESS: u16 = 0x0001;

/// A Binding request with transaction id `transaction` (no attributes).
pub fn binding_request(transaction: [u8; 12]) -> [u8; 20] {
    let mut m = [0u8; 20];
    m[0..2].copy_from_slice(&BINDING_REQUEST.to_be_bytes());
    // Length 0: no attributes.
    m[4..8].copy_from_slice(&MAGIC_COOKIE.to_be_bytes());
    m[8..20].copy_from_slice(&transaction);
    m
}

/// A Binding success response to `transaction` naming `mapped` (XOR-MAPPED-ADDRESS): what a
/// STUN server answers (the tests' server).
pub fn binding_response(transaction: [u8; 12], mapped: SocketAddr) -> Vec<u8> {
    let mut key = MAGIC_COOKIE.to_be_bytes().to_vec();
    key.extend_from_slice(&transaction);
    let (family, ip): (u8, Vec<u8>) = match mapped {
        SocketAddr::V4(a) => (0x01, a.ip().octets().to_vec()),
        SocketAddr::V6(a) => (0x02, a.ip().octets().to_vec()),
    };
    let mut value = vec![0x00, family];
    value.extend_from_slice(&(mapped.port() ^ (MAGIC_COOKIE >> 16) as u16).to_be_bytes());
    value.extend(ip.iter().zip(&key).map(|(b, k)| b ^ k));
    let mut m = BINDING_SUCCESS.to_be_bytes().to_vec();
    m.extend_from_slice(&((4 + value.len()) as u16).to_be_bytes());
    m.extend_from_slice(&key); // the cookie, then the transaction id
    m.extend_from_slice(&XOR_MAPPED_ADDRESS.to_be_bytes());
    m.extend_from_slice(&(value.len() as u16).to_be_bytes());
    m.extend(value);
    m
}

/// The mapped address of a Binding success response to `transaction`; None for anything else.
pub fn parse_binding_response(m: &[u8], transaction: [u8; 12]) -> Option<SocketAddr> {
    if m.len() < 20 || u16::from_be_bytes([m[0], m[1]]) != BINDING_SUCCESS {
        return None;
    }
    let length = u16::from_be_bytes([m[2], m[3]]) as usize;
    if u32::from_be_bytes([m[4], m[5], m[6], m[7]]) != MAGIC_COOKIE || m[8..20] != transaction {
        return None;
    }
    let body = m.get(20..20 + length)?;
    let mut at = 0;
    let mut plain = None;
    while at + 4 <= body.len() {
        let kind = u16::from_be_bytes([body[at], body[at + 1]]);
        let len = u16::from_be_bytes([body[at + 2], body[at + 3]]) as usize;
        let value = body.get(at + 4..at + 4 + len)?;
        match kind {
            XOR_MAPPED_ADDRESS => return address(value, Some(&m[4..20])),
            MAPPED_ADDRESS => plain = address(value, None),
            _ => {}
        }
        at += 4 + len.div_ceil(4) * 4; // attributes are padded to 4 bytes
    }
    plain
}

/// An address attribute's value; `xor`: the cookie and transaction id it is XORed with.
fn address(value: &[u8], xor: Option<&[u8]>) -> Option<SocketAddr> {
    let key = |i: usize| xor.map_or(0, |k| k[i]);
    let port = u16::from_be_bytes([value.get(2)? ^ key(0), value.get(3)? ^ key(1)]);
    match value.get(1)? {
        0x01 => {
            let b: [u8; 4] = std::array::from_fn(|i| value.get(4 + i).map_or(0, |v| v ^ key(i)));
            (value.len() >= 8).then(|| SocketAddr::from((b, port)))
        }
        0x02 => {
            let b: [u8; 16] = std::array::from_fn(|i| value.get(4 + i).map_or(0, |v| v ^ key(i)));
            (value.len() >= 20).then(|| SocketAddr::from((b, port)))
        }
        _ => None,
    }
}

/// Asks the STUN server `url` (`stun:HOST:PORT`, port 3478 by default) what `socket` looks like
/// from outside, waiting at most `timeout` (with retransmissions at 250 and 750 ms).
pub fn reflexive_address(socket: &UdpSocket, url: &str, timeout: Duration) -> Result<SocketAddr, String> {
    let host = url.strip_prefix("stun:").ok_or_else(|| format!("{url}: a STUN URL starts with stun:"))?;
    let host = if host.rsplit_once(':').is_some_and(|(_, p)| p.parse::<u16>().is_ok()) {
        host.to_string()
    } else {
        format!("{host}:3478")
    };
    let local = socket.local_addr().map_err(|e| e.to_string())?;
    let server = host
        .to_socket_addrs()
        .map_err(|e| format!("{url}: {e}"))?
        .find(|a| a.is_ipv4() == local.is_ipv4())
        .ok_or_else(|| format!("{url}: no address of this socket's IP version"))?;
    // Unguessable enough for a binding (RFC 8489 §6: random): two fresh hash seeds.
    let (a, b) = (super::peer::random_start().to_be_bytes(), super::peer::random_start().to_be_bytes());
    let transaction: [u8; 12] = std::array::from_fn(|i| if i < 8 { a[i] } else { b[i - 8] });
    let request = binding_request(transaction);
    let start = Instant::now();
    let mut resend =
        [Duration::ZERO, Duration::from_millis(250), Duration::from_millis(750)].into_iter().peekable();
    let mut buf = [0u8; 1500];
    while start.elapsed() < timeout {
        if resend.peek().is_some_and(|t| start.elapsed() >= *t) {
            resend.next();
            socket.send_to(&request, server).map_err(|e| format!("{url}: {e}"))?;
        }
        let _ = socket.set_read_timeout(Some(Duration::from_millis(50)));
        match socket.recv_from(&mut buf) {
            Ok((n, from)) if from == server => {
                if let Some(mapped) = parse_binding_response(&buf[..n], transaction) {
                    return Ok(mapped);
                }
            }
            Ok(_) => {}
            Err(e) if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut) => {}
            Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => {}
            Err(e) => return Err(format!("{url}: {e}")),
        }
    }
    Err(format!("{url}: no answer within {} ms", timeout.as_millis()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_binding_response_gives_the_mapped_address() {
        let t = [7u8; 12];
        let req = binding_request(t);
        assert_eq!(&req[..8], &[0x00, 0x01, 0x00, 0x00, 0x21, 0x12, 0xa4, 0x42]);
        // 203.0.113.5:40000 XORed: port 40000 ^ 0x2112 = 0xbd52, cb.00.71.05 ^ 21.12.a4.42 = ea.12.d5.47.
        let r = binding_response(t, "203.0.113.5:40000".parse().unwrap());
        assert_eq!(&r[26..32], &[0xbd, 0x52, 0xea, 0x12, 0xd5, 0x47]);
        let v6: SocketAddr = "[2001:db8::7]:3478".parse().unwrap();
        assert_eq!(parse_binding_response(&binding_response(t, v6), t), Some(v6));
        assert_eq!(parse_binding_response(&r, t), Some("203.0.113.5:40000".parse().unwrap()));
        assert_eq!(parse_binding_response(&r, [8u8; 12]), None, "another transaction");
        assert_eq!(parse_binding_response(&r[..10], t), None);
    }

    #[test]
    fn the_socket_learns_what_a_stun_server_sees() {
        // A STUN server of the test's own on loopback: it reports the source it saw.
        let server = UdpSocket::bind("127.0.0.1:0").unwrap();
        let url = format!("stun:{}", server.local_addr().unwrap());
        let answering = std::thread::spawn(move || {
            let mut buf = [0u8; 64];
            let (n, from) = server.recv_from(&mut buf).unwrap();
            assert_eq!(n, 20);
            let t: [u8; 12] = buf[8..20].try_into().unwrap();
            server.send_to(&binding_response(t, from), from).unwrap();
        });
        let media = UdpSocket::bind("127.0.0.1:0").unwrap();
        let mapped = reflexive_address(&media, &url, Duration::from_secs(2)).unwrap();
        assert_eq!(mapped, media.local_addr().unwrap());
        answering.join().unwrap();
        let silent = UdpSocket::bind("127.0.0.1:0").unwrap();
        let url = format!("stun:{}", silent.local_addr().unwrap());
        let e = reflexive_address(&media, &url, Duration::from_millis(300)).unwrap_err();
        assert!(e.contains("no answer"), "{e}");
        assert!(reflexive_address(&media, "turn:x", Duration::from_millis(10))
            .unwrap_err()
            .contains("stun:"));
    }
}
