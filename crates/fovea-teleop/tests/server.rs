//! The teleoperation server end to end on loopback: the bot records a successful episode of
//! every task over both transports,
//! malformed input never stops it, one operator at a time, a disconnect loses only its
//! episode, and the token guards non-loopback addresses.

use fovea_data::reader::Dataset;
use fovea_teleop::bot::{idle_control, run_bot, BotConfig};
use fovea_teleop::protocol::{ClientMessage, GazeSource, ServerMessage, Transport, PROTOCOL_VERSION};
use fovea_teleop::server::{ServeConfig, Server};
use fovea_teleop::session::{read_teleop_episodes, SessionConfig};
use fovea_teleop::webrtc::firestore::FirestoreConfig;
use fovea_teleop::webrtc::link::LinkConfig;
use fovea_teleop::TeleopError;
use futures_util::{SinkExt, StreamExt};
use rand::{Rng, SeedableRng};
use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;
use tokio_tungstenite::tungstenite::Message;

fn tempdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("fovea-teleop-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn config(out: PathBuf, image_size: (u32, u32), lockstep: bool) -> ServeConfig {
    let mut session = SessionConfig::new(out);
    session.image_size = image_size;
    session.max_steps = Some(600);
    ServeConfig {
        session,
        addr: "127.0.0.1:0".parse().unwrap(),
        token: None,
        fps: 25.0,
        lockstep,
        stop_after_episodes: None,
        webrtc: None,
    }
}

fn hello() -> Message {
    let m = ClientMessage::Hello {
        protocol: PROTOCOL_VERSION,
        client: "test".into(),
        gaze_source: GazeSource::Mouse,
        stereo: true,
    };
    Message::Text(serde_json::to_string(&m).unwrap().into())
}

type Ws = tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

async fn open(addr: SocketAddr) -> Ws {
    tokio_tungstenite::connect_async(format!("ws://{addr}/ws")).await.expect("connect").0
}

/// The next text message, skipping frames; None when the connection ends or nothing comes.
async fn next_text(ws: &mut Ws) -> Option<ServerMessage> {
    loop {
        match tokio::time::timeout(Duration::from_secs(20), ws.next()).await.ok()?? {
            Ok(Message::Text(t)) => return Some(serde_json::from_str(t.as_str()).expect("server JSON")),
            Ok(Message::Binary(_)) | Ok(Message::Ping(_)) | Ok(Message::Pong(_)) => {}
            _ => return None,
        }
    }
}

/// The next frame message's id.
async fn next_frame_id(ws: &mut Ws) -> u32 {
    loop {
        match tokio::time::timeout(Duration::from_secs(20), ws.next()).await.expect("a frame in time") {
            Some(Ok(Message::Binary(b))) => return fovea_teleop::protocol::decode_frame(&b).unwrap().0,
            Some(Ok(_)) => {}
            other => panic!("connection ended: {other:?}"),
        }
    }
}

fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap()
}

/// Serves `cfg` until one episode is saved, with the bot as the operator; the bot's summary.
fn bot_saves_one_episode(mut cfg: ServeConfig) -> fovea_teleop::bot::BotSummary {
    cfg.stop_after_episodes = Some(1);
    let server = Server::start(cfg).unwrap();
    let bot = BotConfig::new("127.0.0.1", server.addr().port(), 1);
    let summary = run_bot(&bot, |_, _| {}).unwrap();
    let served = if summary.saved == 1 { server.wait() } else { server.stop() }.unwrap();
    assert_eq!((summary.saved, served.saved_episodes), (1, 1), "{summary:?}");
    summary
}

/// The bot records one successful episode of every task in the registry over `transport`
/// (lockstep, so the run is deterministic and as fast as the two simulations).
fn the_bot_saves_every_task(transport: Transport, tasks: impl Iterator<Item = fovea_sim::Task>) {
    for task in tasks {
        let out = tempdir(&format!("bot-{}-{}", transport.name(), task.name()));
        let mut cfg = config(out.clone(), (64, 48), true);
        cfg.session.task = task;
        cfg.session.max_steps = None; // the task's own duration
        cfg.webrtc = (transport == Transport::WebRtc).then(LinkConfig::default);
        cfg.stop_after_episodes = Some(1);
        let server = Server::start(cfg).unwrap();
        let bot = BotConfig { transport, ..BotConfig::new("127.0.0.1", server.addr().port(), 1) };
        let summary = run_bot(&bot, |_, _| {}).unwrap();
        // A bot that gave up leaves a server that would wait for its episode: stop it.
        let served = if summary.saved == 1 { server.wait() } else { server.stop() }.unwrap();
        assert_eq!((summary.saved, served.saved_episodes), (1, 1), "{}: {summary:?}", task.name());
        let dataset = Dataset::open(&out).unwrap();
        assert!(dataset.validate().is_empty(), "{}: {:?}", task.name(), dataset.validate());
        let e = &read_teleop_episodes(&out).unwrap()[0];
        assert!(e.success && e.max_reward == task.max_reward(), "{}: {e:?}", task.name());
        assert_eq!(e.gaze_labelled_frames, e.frames, "{}: the bot labels every frame", task.name());
        if transport == Transport::WebRtc {
            assert!(served.vp8_bytes_sent.iter().all(|b| *b > 0), "{served:?}");
            assert!(summary.udp_bytes > 0 && summary.bytes > 0, "{summary:?}");
        }
        let _ = std::fs::remove_dir_all(&out);
    }
}

#[test]
fn the_bot_saves_every_task_over_the_websocket() {
    the_bot_saves_every_task(Transport::WebSocket, fovea_sim::Task::all());
}

#[test]
fn the_bot_saves_every_task_over_webrtc() {
    the_bot_saves_every_task(Transport::WebRtc, fovea_sim::Task::all());
}

#[test]
fn with_a_stun_server_the_offer_carries_a_server_reflexive_candidate() {
    // The test's STUN server answers that the media socket is 203.0.113.7 (a NAT's address).
    let stun = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let stun_url = format!("stun:{}", stun.local_addr().unwrap());
    let answering = std::thread::spawn(move || {
        let mut buf = [0u8; 64];
        let (_, from) = stun.recv_from(&mut buf).unwrap();
        let t: [u8; 12] = buf[8..20].try_into().unwrap();
        let public = SocketAddr::from(([203, 0, 113, 7], from.port()));
        stun.send_to(&fovea_teleop::webrtc::stun::binding_response(t, public), from).unwrap();
    });
    let mut cfg = config(tempdir("stun"), (64, 48), true);
    cfg.webrtc =
        Some(LinkConfig { stun: vec![stun_url, "stun:127.0.0.1:9".into()], ..LinkConfig::default() });
    let server = Server::start(cfg).unwrap();
    let offer = fovea_teleop::webrtc::signal::fetch_offer(&server.addr().to_string(), "").unwrap();
    answering.join().unwrap();
    let candidates: Vec<&str> = offer.lines().filter(|l| l.starts_with("a=candidate")).collect();
    // "a=candidate:F 1 udp PRIORITY ADDRESS PORT typ KIND …": the host's port, seen by the NAT.
    let port_of = |kind: &str, address: &str| {
        candidates.iter().find_map(|c| {
            let f: Vec<&str> = c.split(' ').collect();
            (f[7] == kind && f[4] == address).then(|| f[5].to_string())
        })
    };
    let host = port_of("host", "127.0.0.1").unwrap_or_else(|| panic!("{candidates:?}"));
    assert_eq!(port_of("srflx", "203.0.113.7"), Some(host), "{candidates:?}");
    // The silent second server costs its timeout, not the offer.
    server.stop().unwrap();
}

/// A stand-in for Firestore's REST API on loopback, the calls the original link makes: PATCH,
/// GET and DELETE of the one document and POST `documents:commit` (whose body it reads as
/// leniently as the real service, the app's raw CRs included). Logs every call.
fn fake_firestore() -> (SocketAddr, std::sync::Arc<std::sync::Mutex<Vec<String>>>) {
    use std::io::{BufRead, BufReader, Read, Write};
    let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = listener.local_addr().unwrap();
    let log = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
    let calls = log.clone();
    std::thread::spawn(move || {
        let mut document: Option<serde_json::Value> = None;
        for stream in listener.incoming() {
            let mut stream = stream.unwrap();
            let mut reader = BufReader::new(stream.try_clone().unwrap());
            let mut line = String::new();
            reader.read_line(&mut line).unwrap();
            let mut parts = line.split(' ');
            let (method, path) = (parts.next().unwrap().to_string(), parts.next().unwrap().to_string());
            let mut length = 0;
            loop {
                let mut header = String::new();
                reader.read_line(&mut header).unwrap();
                if header == "\r\n" {
                    break;
                }
                if let Some(v) = header.to_ascii_lowercase().strip_prefix("content-length:") {
                    length = v.trim().parse().unwrap();
                }
            }
            let mut body = vec![0u8; length];
            reader.read_exact(&mut body).unwrap();
            let body = String::from_utf8(body).unwrap();
            let raw_cr = body.contains('\r');
            calls.lock().unwrap().push(format!(
                "{method} {}{}",
                path.rsplit('/').next().unwrap(),
                if raw_cr { " (raw CR)" } else { "" }
            ));
            let json = |b: &str| serde_json::from_str::<serde_json::Value>(&b.replace('\r', "\\r")).unwrap();
            let (status, reply) = match (method.as_str(), path.ends_with(":commit")) {
                ("PATCH", false) => {
                    document = Some(json(&body)["fields"].clone());
                    ("200 OK", "{}".to_string())
                }
                ("GET", false) => match &document {
                    Some(fields) => {
                        ("200 OK", serde_json::json!({"name": path, "fields": fields}).to_string())
                    }
                    None => ("404 Not Found", r#"{"error":{"code":404}}"#.to_string()),
                },
                ("DELETE", false) => {
                    document = None;
                    ("200 OK", "{}".to_string())
                }
                ("POST", true) => {
                    document = Some(json(&body)["writes"][0]["update"]["fields"].clone());
                    ("200 OK", "{}".to_string())
                }
                _ => ("400 Bad Request", "{}".to_string()),
            };
            let _ = write!(
                stream,
                "HTTP/1.1 {status}\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{reply}",
                reply.len()
            );
        }
    });
    (addr, log)
}

#[test]
fn the_original_firestore_exchange_connects_the_headset() {
    // The robot offers in the document, the app (fovea's bot, answering as the app does: a
    // documents:commit with raw CRs) answers there, the robot deletes it and connects.
    let (addr, log) = fake_firestore();
    let firestore = FirestoreConfig {
        base_url: format!("http://{addr}"),
        ..FirestoreConfig::parse("av-aloha-demo/secret/robot-1").unwrap()
    };
    let mut cfg = config(tempdir("firestore"), (64, 48), true);
    cfg.webrtc = Some(LinkConfig { firestore: Some(firestore.clone()), ..LinkConfig::default() });
    cfg.stop_after_episodes = Some(1);
    let server = Server::start(cfg).unwrap();
    let bot = BotConfig {
        transport: Transport::WebRtc,
        firestore: Some(firestore),
        ..BotConfig::new("127.0.0.1", server.addr().port(), 1)
    };
    let summary = run_bot(&bot, |_, _| {}).unwrap();
    let served = if summary.saved == 1 { server.wait() } else { server.stop() }.unwrap();
    assert_eq!((summary.saved, served.saved_episodes), (1, 1), "{summary:?}");
    let log = log.lock().unwrap().clone();
    let at = |call: &str| log.iter().position(|c| c == call).unwrap_or_else(|| panic!("no {call}: {log:?}"));
    assert!(at("PATCH robot-1") < at("POST documents:commit (raw CR)"), "{log:?}");
    assert!(at("POST documents:commit (raw CR)") < at("DELETE robot-1"), "{log:?}");
}

#[test]
fn the_welcome_names_the_task_and_its_highest_stage() {
    let json = serde_json::to_string(&ServerMessage::Welcome {
        protocol: PROTOCOL_VERSION,
        task: "peg-insertion".into(),
        max_reward: 4,
        image: fovea_teleop::protocol::ImageInfo { width: 320, height: 240 },
        fps: 25.0,
        lockstep: false,
        keep_failed: false,
    })
    .unwrap();
    assert!(json.contains("\"max_reward\":4"), "{json}");
    // A server from before the field: thread-needle's 5.
    let old = json.replace(",\"max_reward\":4", "");
    match serde_json::from_str::<ServerMessage>(&old).unwrap() {
        ServerMessage::Welcome { max_reward, .. } => assert_eq!(max_reward, 5),
        other => panic!("{other:?}"),
    }
}

#[test]
fn the_bot_records_a_successful_episode_with_gaze_through_the_server() {
    let out = tempdir("bot");
    let summary = bot_saves_one_episode(config(out.clone(), (160, 120), true));
    assert!(summary.errors.is_empty(), "{:?}", summary.errors);
    let dataset = Dataset::open(&out).unwrap();
    assert!(dataset.validate().is_empty(), "{:?}", dataset.validate());
    assert_eq!(dataset.episodes.len(), 1);
    let frames = dataset.read_frames(0).unwrap();
    assert!(frames.len() > 100, "{} frames", frames.len());
    // The gaze moved with the expert's attention and stayed on the image.
    let left: Vec<[f32; 2]> =
        frames.iter().map(|f| [f.vectors["left_eye"][0], f.vectors["left_eye"][1]]).collect();
    assert!(left.iter().all(|g| g.iter().all(|v| (-1.0..=1.0).contains(v))));
    let spread = left.iter().map(|g| g[0]).fold(f32::MIN, f32::max)
        - left.iter().map(|g| g[0]).fold(f32::MAX, f32::min);
    assert!(spread > 0.05, "gaze x spread {spread}");
    let teleop = read_teleop_episodes(&out).unwrap();
    assert_eq!(teleop.len(), 1);
    let e = &teleop[0];
    assert!(e.success && e.max_reward == 5, "{e:?}");
    assert_eq!(e.gaze_source, GazeSource::Scripted);
    assert!(!e.right_eye_from_left);
    assert_eq!(e.gaze_labelled_frames, e.frames, "the bot labels every frame");
    assert!(e.latency.count as f64 > 0.9 * e.frames as f64, "{:?}", e.latency);
    assert_eq!(e.frames, frames.len());
}

#[test]
fn malformed_messages_are_answered_counted_and_survived() {
    let server = Server::start(config(tempdir("fuzz"), (64, 48), false)).unwrap();
    let addr = server.addr();
    let sent = 300;
    runtime().block_on(async {
        let mut ws = open(addr).await;
        ws.send(hello()).await.unwrap();
        assert!(matches!(next_text(&mut ws).await, Some(ServerMessage::Welcome { .. })));
        let valid =
            serde_json::to_string(&ClientMessage::Control(Box::new(idle_control(false, Some(0))))).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for i in 0..sent {
            let message = match i % 6 {
                0 => Message::Text(
                    (0..rng.gen_range(0..200)).map(|_| rng.gen::<char>()).collect::<String>().into(),
                ),
                1 => Message::Text(valid[..rng.gen_range(0..valid.len())].to_string().into()),
                2 => {
                    // A valid message with one character changed.
                    let mut bytes = valid.clone().into_bytes();
                    let k = rng.gen_range(0..bytes.len());
                    bytes[k] = b"{}[]\":,0x-e9"[rng.gen_range(0..12)];
                    let text = String::from_utf8(bytes).unwrap();
                    if fovea_teleop::protocol::parse_client_message(&text).is_ok() {
                        Message::Text("{\"type\":\"control\"}".into())
                    } else {
                        Message::Text(text.into())
                    }
                }
                3 => Message::Binary(
                    (0..rng.gen_range(0..64)).map(|_| rng.gen::<u8>()).collect::<Vec<u8>>().into(),
                ),
                4 => Message::Text(
                    format!("{{\"type\":\"command\",\"action\":\"{}\"}}", "x".repeat(20_000)).into(),
                ),
                _ => Message::Text(valid.replace("\"trigger\":0.0", "\"trigger\":7.0").into()),
            };
            ws.send(message).await.unwrap();
        }
        let mut errors = 0;
        while errors < sent {
            match next_text(&mut ws).await {
                Some(ServerMessage::Error { .. }) => errors += 1,
                Some(ServerMessage::Feedback(f)) => assert!(f.rejected_messages <= sent as u64),
                Some(_) => {}
                None => panic!("the server closed the connection after {errors} errors"),
            }
        }
        // Still serving this client: a valid control is taken and frames keep coming.
        ws.send(Message::Text(valid.clone().into())).await.unwrap();
        let a = next_frame_id(&mut ws).await;
        let mut b = a;
        while b == a {
            b = next_frame_id(&mut ws).await; // both eyes of a frame share its id
        }
        assert!(b > a);
        ws.close(None).await.unwrap();
        // And the next client too.
        tokio::time::sleep(Duration::from_millis(200)).await;
        let mut ws = open(addr).await;
        ws.send(hello()).await.unwrap();
        assert!(matches!(next_text(&mut ws).await, Some(ServerMessage::Welcome { .. })));
    });
    let summary = server.stop().unwrap();
    assert_eq!(summary.rejected_messages, sent as u64);
    assert_eq!(summary.connections, 2);
}

#[test]
fn a_second_operator_is_refused_and_a_disconnect_loses_only_its_episode() {
    let out = tempdir("single");
    let server = Server::start(config(out.clone(), (64, 48), false)).unwrap();
    let addr = server.addr();
    runtime().block_on(async {
        let mut first = open(addr).await;
        first.send(hello()).await.unwrap();
        assert!(matches!(next_text(&mut first).await, Some(ServerMessage::Welcome { .. })));
        let seed = match next_text(&mut first).await {
            Some(ServerMessage::Episode { seed, .. }) => seed,
            other => panic!("{other:?}"),
        };
        let mut second = open(addr).await;
        second.send(hello()).await.unwrap();
        match next_text(&mut second).await {
            Some(ServerMessage::Error { code, .. }) => assert_eq!(code, "busy"),
            other => panic!("{other:?}"),
        }
        // Engage and record a few frames, then vanish mid-episode.
        for _ in 0..8 {
            let id = next_frame_id(&mut first).await;
            let c = ClientMessage::Control(Box::new(idle_control(true, Some(id))));
            first.send(Message::Text(serde_json::to_string(&c).unwrap().into())).await.unwrap();
        }
        loop {
            match next_text(&mut first).await {
                Some(ServerMessage::Feedback(f)) if f.recorded_frames > 2 => break,
                Some(_) => {}
                None => panic!("closed"),
            }
        }
        drop(first);
        tokio::time::sleep(Duration::from_millis(300)).await;
        let mut third = open(addr).await;
        third.send(hello()).await.unwrap();
        assert!(matches!(next_text(&mut third).await, Some(ServerMessage::Welcome { .. })));
        match next_text(&mut third).await {
            Some(ServerMessage::Episode { seed: s, index, .. }) => {
                assert_eq!((s, index), (seed, 0), "the same episode again")
            }
            other => panic!("{other:?}"),
        }
    });
    let summary = server.stop().unwrap();
    assert_eq!((summary.connections, summary.refused_connections, summary.saved_episodes), (2, 1, 0));
    let dataset = Dataset::open(&out).unwrap();
    assert!(dataset.episodes.is_empty() && dataset.validate().is_empty());
}

#[test]
fn other_addresses_need_a_token_and_clients_must_present_it() {
    let mut cfg = config(tempdir("token"), (64, 48), false);
    cfg.addr = "0.0.0.0:0".parse().unwrap();
    match Server::start(cfg.clone()) {
        Err(TeleopError::Config(m)) => assert!(m.contains("--token"), "{m}"),
        other => panic!("{:?}", other.map(|s| s.addr())),
    }
    cfg.token = Some("s3cret".into());
    let server = Server::start(cfg).unwrap();
    let port = server.addr().port();
    runtime().block_on(async {
        let refused = tokio_tungstenite::connect_async(format!("ws://127.0.0.1:{port}/ws?token=wrong")).await;
        assert!(refused.is_err(), "a wrong token must be refused");
        let (mut ws, _) =
            tokio_tungstenite::connect_async(format!("ws://127.0.0.1:{port}/ws?token=s3cret")).await.unwrap();
        ws.send(hello()).await.unwrap();
        assert!(matches!(next_text(&mut ws).await, Some(ServerMessage::Welcome { .. })));
    });
    server.stop().unwrap();
}

#[test]
fn saving_an_unfinished_episode_is_refused_unless_failures_are_kept() {
    let out = tempdir("save");
    let server = Server::start(config(out.clone(), (64, 48), false)).unwrap();
    let addr = server.addr();
    let command =
        |action: &str| Message::Text(format!("{{\"type\":\"command\",\"action\":\"{action}\"}}").into());
    runtime().block_on(async {
        let mut ws = open(addr).await;
        ws.send(hello()).await.unwrap();
        ws.send(command("save")).await.unwrap();
        loop {
            match next_text(&mut ws).await {
                Some(ServerMessage::Error { code, message }) => {
                    assert_eq!(code, "not_done", "{message}");
                    break;
                }
                Some(_) => {}
                None => panic!("closed"),
            }
        }
    });
    server.stop().unwrap();
    assert!(Dataset::open(&out).unwrap().episodes.is_empty());
}

#[test]
fn a_running_episode_pauses_when_the_controls_stop() {
    let server = Server::start(config(tempdir("stale"), (64, 48), false)).unwrap();
    let addr = server.addr();
    runtime().block_on(async {
        let mut ws = open(addr).await;
        ws.send(hello()).await.unwrap();
        let id = next_frame_id(&mut ws).await;
        let c = ClientMessage::Control(Box::new(idle_control(true, Some(id))));
        ws.send(Message::Text(serde_json::to_string(&c).unwrap().into())).await.unwrap();
        let mut seen_running = false;
        // Then silence: the server must stop following within about half a second.
        loop {
            match next_text(&mut ws).await {
                Some(ServerMessage::Feedback(f)) => match f.state {
                    fovea_teleop::protocol::EpisodeState::Running => seen_running = true,
                    fovea_teleop::protocol::EpisodeState::Paused => {
                        assert!(seen_running && f.status.contains("no control"), "{}", f.status);
                        break;
                    }
                    _ => {}
                },
                Some(_) => {}
                None => panic!("closed"),
            }
        }
    });
    server.stop().unwrap();
}

#[test]
fn a_flood_is_answered_bounded_and_forgotten_when_its_client_leaves() {
    let server = Server::start(config(tempdir("flood"), (64, 48), false)).unwrap();
    let addr = server.addr();
    let flood = fovea_teleop::fuzz::FuzzConfig {
        url: format!("ws://{addr}/ws"),
        messages: 9_000,
        max_duration: Duration::from_secs(60),
        seed: 11,
    };
    let s = fovea_teleop::fuzz::run_fuzz(&flood).unwrap();
    assert_eq!(s.sent, 9_000, "{s:?}");
    assert!(!s.closed_by_server, "the flood's connection stays open: {s:?}");
    assert!(s.errors_received > 100, "error replies: {s:?}");
    // One message in nine is a valid control (a mutated one now and then too).
    assert!((1_000..1_200).contains(&s.valid_controls), "{s:?}");
    // The next operator is served at once: welcome, then frames.
    runtime().block_on(async {
        let mut ws = open(addr).await;
        ws.send(hello()).await.unwrap();
        assert!(matches!(next_text(&mut ws).await, Some(ServerMessage::Welcome { .. })));
        let a = next_frame_id(&mut ws).await;
        let mut b = a;
        while b == a {
            b = next_frame_id(&mut ws).await;
        }
        ws.close(None).await.unwrap();
    });
    let summary = server.stop().unwrap();
    // Every message that was not a valid control was rejected (a mutated one may be valid).
    assert!(summary.rejected_messages >= 7_000 && summary.rejected_messages <= 8_000, "{summary:?}");
    assert_eq!(summary.connections, 2);
}

#[test]
fn a_text_message_that_is_not_utf8_closes_with_1007_and_the_next_client_is_served() {
    use tokio_tungstenite::tungstenite::protocol::frame::coding::{Data, OpCode};
    use tokio_tungstenite::tungstenite::protocol::frame::Frame;
    let server = Server::start(config(tempdir("utf8"), (64, 48), false)).unwrap();
    let addr = server.addr();
    runtime().block_on(async {
        let mut ws = open(addr).await;
        ws.send(hello()).await.unwrap();
        assert!(matches!(next_text(&mut ws).await, Some(ServerMessage::Welcome { .. })));
        let bad = Frame::message(vec![b'{', 0xff, 0xfe, b'}'], OpCode::Data(Data::Text), true);
        ws.send(Message::Frame(bad)).await.unwrap();
        let code = loop {
            match tokio::time::timeout(Duration::from_secs(10), ws.next()).await.expect("a reply in time") {
                Some(Ok(Message::Close(frame))) => break frame.map(|f| u16::from(f.code)),
                Some(Ok(_)) => {}
                Some(Err(e)) => panic!("no close frame: {e}"),
                None => panic!("the connection ended without a close frame"),
            }
        };
        assert_eq!(code, Some(1007));
        tokio::time::sleep(Duration::from_millis(200)).await;
        let mut ws = open(addr).await;
        ws.send(hello()).await.unwrap();
        assert!(matches!(next_text(&mut ws).await, Some(ServerMessage::Welcome { .. })));
    });
    server.stop().unwrap();
}
