//! The teleoperation server: axum + tokio for the network, one simulation thread that owns
//! the [`Session`] (the simulation's OpenGL context cannot move between threads).
//!
//! - `GET /` → the desktop / WebXR page (`web/teleop.html`, built into the binary);
//!   `GET /ws` → the WebSocket of the protocol (`?token=…` when the server has a token).
//! - With WebRTC on ([`ServeConfig::webrtc`]), the original headset app's link beside it:
//!   `GET /webrtc/offer` → a fresh offer (`{"sdp", "type": "offer"}`), `POST /webrtc/answer`
//!   takes the answer; the stereo frames then go as VP8 over UDP and the headset's JSON comes on
//!   the `control` data channel ([`crate::webrtc::link`]). The same session, controls and
//!   checks as the WebSocket's.
//! - One operator at a time, whatever the transport: a second connection gets a `busy` error.
//! - Bad client messages are answered with an `error` message and counted; they never stop
//!   the server. A frame the client cannot take in time is dropped, never queued without end.
//! - Work per connection is bounded: controls coalesce into a short inbox (a client that sends
//!   faster than the simulation steps costs a few controls per tick, not one per message),
//!   queued commands and error replies are capped, and what a connection left queued is
//!   dropped when it ends, so a departed or flooding client costs the next operator nothing.
//! - Timing: the simulation thread ticks at `fps` (25 Hz): a step while the operator is engaged,
//!   then a new frame. In *lockstep* mode it instead steps once per control message that
//!   acknowledges the newest frame (deterministic; for tests and benchmarks).

use crate::protocol::{parse_client_message, ClientMessage, Control, ServerMessage, PROTOCOL_VERSION};
use crate::session::{ClientInfo, Session, SessionConfig};
use crate::webrtc::link::{LinkConfig, LinkFrame, LinkHandle};
use crate::TeleopError;
use axum::extract::ws::{CloseFrame, Message, WebSocket, WebSocketUpgrade};
use axum::extract::{Query, State};
use axum::http::{header, StatusCode};
use axum::response::{Html, IntoResponse, Response};
use axum::routing::{get, post};
use axum::Router;
use futures_util::{SinkExt, StreamExt};
use std::collections::HashMap;
use std::collections::VecDeque;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::sync::mpsc as tmpsc;
use webrtc::{webrtc_answer, webrtc_offer, LocalAddr, WebRtcState};

mod webrtc;

/// The desktop / WebXR client page.
const PAGE_HTML: &str = include_str!("../../../web/teleop.html");
/// Its script.
const PAGE_JS: &str = include_str!("../../../web/teleop.js");
/// The WebRTC page (the headset app's link in a browser), its script and its frame transform.
const WEBRTC_HTML: &str = include_str!("../../../web/webrtc.html");
const WEBRTC_JS: &str = include_str!("../../../web/webrtc.js");
const WEBRTC_WORKER_JS: &str = include_str!("../../../web/webrtc-worker.js");

/// What a second operator is told, whichever the transport.
const BUSY: &str = "another operator is connected; try again when they have finished";
/// Frames queued for a client before new ones are dropped (2 per tick: 2 ticks).
const FRAME_QUEUE: usize = 4;
/// A connection must say hello within this time.
const HELLO_TIMEOUT: Duration = Duration::from_secs(10);
/// The WebSocket layer closes connections whose messages exceed this (our own, politer
/// limit, [`crate::protocol::MAX_CLIENT_MESSAGE_BYTES`], is checked first).
const HARD_MESSAGE_LIMIT: usize = 1 << 20;
/// Feedback period (about 10 Hz, SPEC §3).
const FEEDBACK_PERIOD: Duration = Duration::from_millis(100);
/// A running real-time episode pauses when the last control message is older than this.
const STALE_CONTROL: Duration = Duration::from_millis(500);
/// A lockstep server re-sends its frame when nothing acknowledged it for this long.
const LOCKSTEP_RESEND: Duration = Duration::from_secs(1);
/// A connection that sends nothing for this long is closed (it holds the operator slot).
const SILENT_CLIENT: Duration = Duration::from_secs(30);
/// Controls waiting for the simulation thread, per connection; beyond it the oldest waiting
/// one is dropped (normal clients never come close: the thread takes each at once).
const CONTROL_INBOX: usize = 8;
/// Commands waiting for the simulation thread, per connection; beyond it they are refused.
const COMMAND_QUEUE: usize = 16;
/// Error replies waiting to be sent, per connection (about 100 KiB); beyond it they are counted
/// and summed up in one later reply, so a client that floods without reading cannot grow the
/// server's memory, while a burst of bad messages is still answered one by one.
const ERROR_QUEUE: usize = 1024;

/// Settings of a server.
#[derive(Clone, Debug)]
pub struct ServeConfig {
    /// What to simulate and where to record.
    pub session: SessionConfig,
    /// Address to bind (port 0: any free port).
    pub addr: SocketAddr,
    /// Clients must present it (`/ws?token=…`); required unless `addr` is a loopback address.
    pub token: Option<String>,
    /// Frame rate, Hz.
    pub fps: f64,
    /// Step once per acknowledged frame instead of at `fps`.
    pub lockstep: bool,
    /// Stop after this many saved episodes.
    pub stop_after_episodes: Option<u64>,
    /// Serve the WebRTC link too (`/webrtc/offer`, `/webrtc/answer`), with these settings.
    pub webrtc: Option<LinkConfig>,
}

impl ServeConfig {
    /// Checks the settings: a non-loopback address needs a token.
    pub fn validate(&self) -> Result<(), TeleopError> {
        if !self.addr.ip().is_loopback() && self.token.as_deref().is_none_or(str::is_empty) {
            return Err(TeleopError::Config(format!(
                "binding {} exposes the robot to the network: pass --token SECRET (the page is then opened as http://HOST:{}/?token=SECRET), or bind 127.0.0.1",
                self.addr.ip(),
                self.addr.port()
            )));
        }
        if !(1.0..=120.0).contains(&self.fps) {
            return Err(TeleopError::Config(format!("--fps must be 1..=120, got {}", self.fps)));
        }
        Ok(())
    }
}

/// What a server did, when it stops.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ServeSummary {
    /// Episodes written.
    pub saved_episodes: u64,
    /// Frame messages (one eye each) handed to clients.
    pub frames_sent: u64,
    /// Frame messages dropped because a client was slow.
    pub frames_dropped: u64,
    /// Ticks that started late by more than a period.
    pub late_ticks: u64,
    /// Client messages rejected (malformed, too large, binary, out of order).
    pub rejected_messages: u64,
    /// Controls dropped from a full inbox (a client sending faster than the simulation steps).
    pub controls_coalesced: u64,
    /// Connections accepted, and refused because one was active.
    pub connections: u64,
    /// Connections refused (busy, bad hello).
    pub refused_connections: u64,
    /// WebRTC: UDP payload bytes sent (media, control, ICE, DTLS).
    pub udp_bytes_sent: u64,
    /// WebRTC: VP8 bitstream bytes sent, per eye.
    pub vp8_bytes_sent: [u64; 2],
    /// The WebRTC link was served beside the WebSocket.
    pub webrtc: bool,
}

/// A line of counts, and one of WebRTC traffic when the link was served.
impl std::fmt::Display for ServeSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "saved {} episode(s); {} frame messages sent, {} dropped for slow clients, {} late ticks; {} message(s) rejected; {} connection(s), {} refused",
            self.saved_episodes,
            self.frames_sent,
            self.frames_dropped,
            self.late_ticks,
            self.rejected_messages,
            self.connections,
            self.refused_connections
        )?;
        if self.webrtc {
            let mib = |bytes: u64| bytes as f64 / 1048576.0;
            let [left, right] = self.vp8_bytes_sent;
            write!(
                f,
                "\nWebRTC: {:.1} MiB over UDP; VP8 {:.1} MiB left eye, {:.1} MiB right eye",
                mib(self.udp_bytes_sent),
                mib(left),
                mib(right)
            )?;
        }
        Ok(())
    }
}

/// Counters shared by the network tasks and the simulation thread.
#[derive(Default)]
struct Counters {
    coalesced: AtomicU64,
    rejected: AtomicU64,
    rejected_this_connection: AtomicU64,
    connections: AtomicU64,
    refused: AtomicU64,
}

/// What a connection hands the simulation thread besides messages: its waiting controls and
/// the count of its queued commands.
#[derive(Default)]
struct Inbox {
    controls: Mutex<VecDeque<(Box<Control>, Instant)>>,
    queued_commands: AtomicUsize,
}

impl Inbox {
    /// Queues a control for the simulation thread (the oldest waiting one goes when the inbox
    /// is full). False when the simulation has stopped.
    fn deliver_control(&self, state: &AppState, conn: u64, control: Box<Control>) -> bool {
        let was_empty = {
            let mut controls = self.controls.lock().expect("inbox lock");
            if controls.len() >= CONTROL_INBOX {
                controls.pop_front();
                state.counters.coalesced.fetch_add(1, Ordering::Relaxed);
            }
            controls.push_back((control, Instant::now()));
            controls.len() == 1
        };
        !was_empty || state.to_sim.send(ToSim::Controls { conn }).is_ok()
    }

    /// Queues a command with the controls that came before it (so they apply first).
    /// `Ok(false)` when the simulation has stopped; `Err` with the refusal when too many wait.
    fn deliver_command(&self, state: &AppState, conn: u64, message: ClientMessage) -> Result<bool, String> {
        if self.queued_commands.load(Ordering::Relaxed) >= COMMAND_QUEUE {
            return Err(format!("more than {COMMAND_QUEUE} commands are waiting: wait for their replies"));
        }
        self.queued_commands.fetch_add(1, Ordering::Relaxed);
        let controls_before: Vec<(Box<Control>, Instant)> =
            self.controls.lock().expect("inbox lock").drain(..).collect();
        Ok(state.to_sim.send(ToSim::Message { conn, message, controls_before }).is_ok())
    }
}

/// How the simulation thread reaches its operator.
enum ClientLink {
    /// Text and binary (JPEG) messages on the WebSocket.
    WebSocket { text: tmpsc::UnboundedSender<String>, frames: tmpsc::Sender<Vec<u8>> },
    /// The WebRTC link's thread: raw frames to encode, messages for the control channel.
    WebRtc(LinkHandle),
}

enum ToSim {
    Connect {
        conn: u64,
        client: ClientInfo,
        link: ClientLink,
        inbox: Arc<Inbox>,
    },
    /// The connection's control inbox went from empty to not empty.
    Controls {
        conn: u64,
    },
    /// A command (save, redo), with the controls that arrived before it (in order).
    Message {
        conn: u64,
        message: ClientMessage,
        controls_before: Vec<(Box<Control>, Instant)>,
    },
    Disconnect {
        conn: u64,
    },
    Shutdown,
}

#[derive(Clone)]
struct AppState {
    to_sim: mpsc::Sender<ToSim>,
    busy: Arc<AtomicBool>,
    token: Option<Arc<str>>,
    next_conn: Arc<AtomicU64>,
    counters: Arc<Counters>,
    webrtc: Option<Arc<WebRtcState>>,
}

impl AppState {
    /// Whether a request presents the server's token (always, without one).
    fn authorised(&self, query: &HashMap<String, String>) -> bool {
        self.token.as_ref().is_none_or(|t| query.get("token").map(String::as_str) == Some(&**t))
    }
}

/// The server's TCP listener, TCP_NODELAY on every connection: without it, Nagle's algorithm
/// and the peer's delayed ACK hold the tail of each JPEG back by up to 40 ms, a frame period.
struct NoDelayListener(tokio::net::TcpListener);

impl axum::serve::Listener for NoDelayListener {
    type Io = tokio::net::TcpStream;
    type Addr = SocketAddr;

    async fn accept(&mut self) -> (Self::Io, Self::Addr) {
        let (tcp, addr) = axum::serve::Listener::accept(&mut self.0).await;
        let _ = tcp.set_nodelay(true);
        (tcp, addr)
    }

    fn local_addr(&self) -> std::io::Result<Self::Addr> {
        self.0.local_addr()
    }
}

/// A running server (see [`Server::start`]).
pub struct Server {
    addr: SocketAddr,
    to_sim: mpsc::Sender<ToSim>,
    shutdown: Option<tokio::sync::oneshot::Sender<()>>,
    sim: Option<std::thread::JoinHandle<Result<ServeSummary, TeleopError>>>,
    net: Option<std::thread::JoinHandle<()>>,
    counters: Arc<Counters>,
    webrtc: Option<Arc<WebRtcState>>,
}

impl Server {
    /// Binds, starts the simulation thread and the network, and returns once both are ready.
    pub fn start(config: ServeConfig) -> Result<Server, TeleopError> {
        config.validate()?;
        let listener = std::net::TcpListener::bind(config.addr).map_err(|e| {
            TeleopError::Network(format!("cannot listen on {}: {e} (is the port in use?)", config.addr))
        })?;
        listener.set_nonblocking(true).map_err(|e| TeleopError::Network(e.to_string()))?;
        let addr = listener.local_addr().map_err(|e| TeleopError::Network(e.to_string()))?;
        let counters = Arc::new(Counters::default());
        let (to_sim, from_net) = mpsc::channel();
        let (ready_tx, ready_rx) = mpsc::channel();
        let sim_config = config.clone();
        let sim_counters = counters.clone();
        let sim = std::thread::Builder::new()
            .name("fovea-teleop-sim".into())
            .spawn(move || simulation_thread(sim_config, from_net, ready_tx, sim_counters))
            .map_err(|e| TeleopError::Network(e.to_string()))?;
        match ready_rx.recv() {
            Ok(Ok(())) => {}
            Ok(Err(message)) => {
                let _ = sim.join();
                return Err(TeleopError::Config(message));
            }
            Err(_) => {
                return Err(match sim.join() {
                    Ok(Err(e)) => e,
                    _ => TeleopError::Config("the simulation thread stopped while starting".into()),
                })
            }
        }
        let webrtc = config.webrtc.clone().map(|config| {
            Arc::new(WebRtcState {
                config,
                pending: Mutex::new(None),
                counters: Arc::default(),
                shutdown: Arc::default(),
                links: Mutex::default(),
                signaller: Mutex::default(),
            })
        });
        let state = AppState {
            to_sim: to_sim.clone(),
            busy: Arc::new(AtomicBool::new(false)),
            token: config.token.map(Arc::from),
            next_conn: Arc::new(AtomicU64::new(1)),
            counters: counters.clone(),
            webrtc: webrtc.clone(),
        };
        if let Some(w) = &webrtc {
            webrtc::start_firestore(&state, w, config.addr.ip())?;
        }
        let (shutdown, shutdown_rx) = tokio::sync::oneshot::channel::<()>();
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .thread_name("fovea-teleop-net")
            .enable_all()
            .build()
            .map_err(|e| TeleopError::Network(e.to_string()))?;
        let net = std::thread::Builder::new()
            .name("fovea-teleop-serve".into())
            .spawn(move || {
                runtime.block_on(async move {
                    let listener = match tokio::net::TcpListener::from_std(listener) {
                        Ok(l) => NoDelayListener(l),
                        Err(e) => {
                            tracing::error!("teleop listener: {e}");
                            return;
                        }
                    };
                    let app = Router::new()
                        .route("/", get(|| async { Html(PAGE_HTML) }))
                        .route(
                            "/teleop.js",
                            get(|| async {
                                ([(header::CONTENT_TYPE, "text/javascript; charset=utf-8")], PAGE_JS)
                            }),
                        )
                        .route("/webrtc.html", get(|| async { Html(WEBRTC_HTML) }))
                        .route("/webrtc.js", get(|| async { javascript(WEBRTC_JS) }))
                        .route("/webrtc-worker.js", get(|| async { javascript(WEBRTC_WORKER_JS) }))
                        .route("/ws", get(ws_handler))
                        .route("/webrtc/offer", get(webrtc_offer))
                        .route("/webrtc/answer", post(webrtc_answer))
                        .with_state(state);
                    let app = app.into_make_service_with_connect_info::<LocalAddr>();
                    let serve = axum::serve(listener, app).with_graceful_shutdown(async move {
                        let _ = shutdown_rx.await;
                    });
                    if let Err(e) = serve.await {
                        tracing::error!("teleop server: {e}");
                    }
                });
                // Connections still open are dropped with the runtime.
                runtime.shutdown_timeout(Duration::from_secs(1));
            })
            .map_err(|e| TeleopError::Network(e.to_string()))?;
        Ok(Server {
            addr,
            to_sim,
            shutdown: Some(shutdown),
            sim: Some(sim),
            net: Some(net),
            counters,
            webrtc,
        })
    }

    /// The bound address.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Blocks until the simulation thread ends (after `stop_after_episodes`, or a fatal
    /// error), then stops the network.
    pub fn wait(mut self) -> Result<ServeSummary, TeleopError> {
        let result = self.sim.take().map(|h| h.join());
        // Let the connection's writer flush what the simulation sent last (the `saved`).
        std::thread::sleep(Duration::from_millis(300));
        self.finish(result)
    }

    /// Stops the server; an episode in progress is discarded.
    pub fn stop(mut self) -> Result<ServeSummary, TeleopError> {
        let _ = self.to_sim.send(ToSim::Shutdown);
        let result = self.sim.take().map(|h| h.join());
        self.finish(result)
    }

    fn finish(
        &mut self,
        result: Option<std::thread::Result<Result<ServeSummary, TeleopError>>>,
    ) -> Result<ServeSummary, TeleopError> {
        if let Some(tx) = self.shutdown.take() {
            let _ = tx.send(());
        }
        if let Some(h) = self.net.take() {
            let _ = h.join();
        }
        if let Some(w) = &self.webrtc {
            // Links whose session ended finish sending on their own (the last `saved`), within
            // their linger; then whatever is left is stopped.
            let deadline = Instant::now() + Duration::from_secs(4);
            while Instant::now() < deadline
                && !w.links.lock().expect("links lock").iter().all(|h| h.is_finished())
            {
                std::thread::sleep(Duration::from_millis(20));
            }
            w.shutdown.store(true, Ordering::Relaxed);
            for h in w.links.lock().expect("links lock").drain(..) {
                let _ = h.join();
            }
            if let Some(h) = w.signaller.lock().expect("signaller lock").take() {
                let _ = h.join();
            }
        }
        let mut summary = match result {
            Some(Ok(r)) => r?,
            Some(Err(_)) => return Err(TeleopError::Config("the simulation thread panicked".into())),
            None => ServeSummary::default(),
        };
        summary.rejected_messages = self.counters.rejected.load(Ordering::Relaxed);
        summary.controls_coalesced = self.counters.coalesced.load(Ordering::Relaxed);
        summary.connections = self.counters.connections.load(Ordering::Relaxed);
        summary.refused_connections = self.counters.refused.load(Ordering::Relaxed);
        if let Some(w) = &self.webrtc {
            summary.webrtc = true;
            summary.udp_bytes_sent = w.counters.udp_bytes.load(Ordering::Relaxed);
            summary.vp8_bytes_sent = [0, 1].map(|k| w.counters.vp8_bytes[k].load(Ordering::Relaxed));
        }
        Ok(summary)
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        if self.sim.is_some() {
            let _ = self.to_sim.send(ToSim::Shutdown);
            let result = self.sim.take().map(|h| h.join());
            let _ = self.finish(result);
        }
    }
}

fn error_json(code: &str, message: impl Into<String>) -> String {
    serde_json::to_string(&ServerMessage::Error { code: code.into(), message: message.into() })
        .expect("serialisable")
}

async fn ws_handler(
    ws: WebSocketUpgrade,
    Query(query): Query<HashMap<String, String>>,
    State(state): State<AppState>,
) -> Response {
    if !state.authorised(&query) {
        return unauthorised(&state);
    }
    ws.max_message_size(HARD_MESSAGE_LIMIT)
        .max_frame_size(HARD_MESSAGE_LIMIT)
        .on_upgrade(move |socket| connection(socket, state))
}

fn javascript(text: &'static str) -> Response {
    ([(header::CONTENT_TYPE, "text/javascript; charset=utf-8")], text).into_response()
}

fn unauthorised(state: &AppState) -> Response {
    state.counters.refused.fetch_add(1, Ordering::Relaxed);
    (StatusCode::UNAUTHORIZED, "this server needs its token: open the page as http://HOST:PORT/?token=SECRET")
        .into_response()
}

fn json_error(status: StatusCode, code: &str, message: impl Into<String>) -> Response {
    (status, [(header::CONTENT_TYPE, "application/json")], error_json(code, message)).into_response()
}

/// Frees the single-operator slot when a connection ends, however it ends.
struct SlotGuard(Arc<AtomicBool>);

impl Drop for SlotGuard {
    fn drop(&mut self) {
        self.0.store(false, Ordering::SeqCst);
    }
}

async fn close_with(socket: &mut WebSocket, code: &str, message: &str, close_code: u16) {
    let _ = socket.send(Message::Text(error_json(code, message).into())).await;
    let _ = socket.send(Message::Close(Some(CloseFrame { code: close_code, reason: code.into() }))).await;
}

async fn connection(mut socket: WebSocket, state: AppState) {
    if state.busy.swap(true, Ordering::SeqCst) {
        state.counters.refused.fetch_add(1, Ordering::Relaxed);
        close_with(&mut socket, "busy", BUSY, 1013).await;
        return;
    }
    let _slot = SlotGuard(state.busy.clone());
    let client = match tokio::time::timeout(HELLO_TIMEOUT, socket.recv()).await {
        Ok(Some(Ok(Message::Text(text)))) => match parse_client_message(text.as_str()) {
            Ok(ClientMessage::Hello { protocol, client, gaze_source, stereo })
                if protocol == PROTOCOL_VERSION =>
            {
                ClientInfo { name: client, gaze_source, stereo }
            }
            Ok(ClientMessage::Hello { protocol, .. }) => {
                state.counters.refused.fetch_add(1, Ordering::Relaxed);
                let m = format!("this server speaks protocol {PROTOCOL_VERSION}, the client {protocol}: update the client");
                close_with(&mut socket, "protocol", &m, 1002).await;
                return;
            }
            Ok(_) | Err(_) => {
                state.counters.refused.fetch_add(1, Ordering::Relaxed);
                let m = format!(
                    "the first message must be {{\"type\":\"hello\",\"protocol\":{PROTOCOL_VERSION},...}} (docs/teleop-protocol.md)"
                );
                close_with(&mut socket, "hello", &m, 1002).await;
                return;
            }
        },
        _ => {
            state.counters.refused.fetch_add(1, Ordering::Relaxed);
            close_with(
                &mut socket,
                "hello",
                "the first message must be a hello text message, within 10 s",
                1002,
            )
            .await;
            return;
        }
    };
    let conn = state.next_conn.fetch_add(1, Ordering::Relaxed);
    state.counters.connections.fetch_add(1, Ordering::Relaxed);
    state.counters.rejected_this_connection.store(0, Ordering::Relaxed);
    let (text_tx, mut text_rx) = tmpsc::unbounded_channel::<String>();
    let (frame_tx, mut frame_rx) = tmpsc::channel::<Vec<u8>>(FRAME_QUEUE);
    let (error_tx, mut error_rx) = tmpsc::channel::<String>(ERROR_QUEUE);
    // A close frame to send, after its error reply: (code, reason, error JSON).
    let (close_tx, mut close_rx) = tokio::sync::oneshot::channel::<(u16, String, String)>();
    let unsent_errors = Arc::new(AtomicU64::new(0));
    let inbox = Arc::new(Inbox::default());
    let link = ClientLink::WebSocket { text: text_tx.clone(), frames: frame_tx };
    let connect = ToSim::Connect { conn, client, link, inbox: inbox.clone() };
    if state.to_sim.send(connect).is_err() {
        close_with(&mut socket, "internal", "the simulation has stopped", 1011).await;
        return;
    }
    let (mut sink, mut stream) = socket.split();
    let unsent = unsent_errors.clone();
    let mut writer = tokio::spawn(async move {
        loop {
            let message = tokio::select! {
                biased;
                c = &mut close_rx => {
                    if let Ok((code, reason, error)) = c {
                        let _ = sink.send(Message::Text(error.into())).await;
                        let _ = sink.send(Message::Close(Some(CloseFrame { code, reason: reason.into() }))).await;
                    }
                    break;
                }
                t = text_rx.recv() => match t { Some(t) => Message::Text(t.into()), None => break },
                e = error_rx.recv() => match e {
                    Some(e) => Message::Text(e.into()),
                    None => break,
                },
                f = frame_rx.recv() => match f { Some(f) => Message::Binary(f.into()), None => break },
            };
            if sink.send(message).await.is_err() {
                break;
            }
            // Rejections whose replies did not fit the queue, summed up once there is room.
            let n = unsent.swap(0, Ordering::Relaxed);
            if n > 0 {
                let m =
                    format!("{n} more messages were rejected while this client was not reading the replies");
                if sink.send(Message::Text(error_json("malformed", m).into())).await.is_err() {
                    break;
                }
            }
        }
        let _ = sink.close().await;
    });
    let reject = |code: &str, message: String| {
        state.counters.rejected.fetch_add(1, Ordering::Relaxed);
        state.counters.rejected_this_connection.fetch_add(1, Ordering::Relaxed);
        if error_tx.try_send(error_json(code, message)).is_err() {
            unsent_errors.fetch_add(1, Ordering::Relaxed);
        }
    };
    let mut close_tx = Some(close_tx);
    loop {
        let Ok(Some(received)) = tokio::time::timeout(SILENT_CLIENT, stream.next()).await else {
            let _ = text_tx.send(error_json("hello", "nothing received for 30 s: closing the connection"));
            break;
        };
        match received {
            Ok(Message::Text(text)) => match parse_client_message(text.as_str()) {
                Ok(ClientMessage::Hello { .. }) => reject("malformed", "hello was already received".into()),
                Ok(ClientMessage::Control(control)) => {
                    if !inbox.deliver_control(&state, conn, control) {
                        break;
                    }
                }
                Ok(message) => match inbox.deliver_command(&state, conn, message) {
                    Ok(true) => {}
                    Ok(false) => break,
                    Err(refusal) => reject("queue_full", refusal),
                },
                Err(e) => reject(e.code(), e.to_string()),
            },
            Ok(Message::Binary(b)) => reject(
                "binary",
                format!("clients send JSON text messages only (got {} binary bytes)", b.len()),
            ),
            Ok(Message::Close(_)) => break,
            Ok(Message::Ping(_) | Message::Pong(_)) => {}
            // A transport error or a protocol violation (e.g. over the hard size limit) ends
            // the connection (not counted as a rejected message: a vanished client looks alike).
            Err(e) => {
                // RFC 6455 §8.1: a text message that is not UTF-8 fails the connection with 1007.
                if e.to_string().to_lowercase().contains("utf-8") {
                    state.counters.rejected.fetch_add(1, Ordering::Relaxed);
                    state.counters.rejected_this_connection.fetch_add(1, Ordering::Relaxed);
                    let error = error_json("malformed", "a text message was not valid UTF-8: closing (1007)");
                    if let Some(tx) = close_tx.take() {
                        let _ = tx.send((1007, "invalid UTF-8".into(), error));
                    }
                }
                tracing::info!("teleop connection {conn} ended: {e}");
                break;
            }
        }
    }
    let _ = state.to_sim.send(ToSim::Disconnect { conn });
    // What this connection left waiting is dropped, not worked off for a departed client.
    inbox.controls.lock().expect("inbox lock").clear();
    // Free the slot now (the Disconnect is queued before any later Connect): a client that
    // reconnects at once is not refused as busy while this writer drains.
    drop(_slot);
    drop(text_tx);
    drop(error_tx);
    if tokio::time::timeout(Duration::from_secs(1), &mut writer).await.is_err() {
        writer.abort(); // a client that stopped reading: its unsent replies go
    }
}

/// An error the session cannot go on from: the client is told before the server stops.
fn fatal_to_client<T>(client: &Client, result: Result<T, TeleopError>) -> Result<T, TeleopError> {
    if let Err(e) = &result {
        client.send(&internal(e));
    }
    result
}

fn internal(e: &TeleopError) -> ServerMessage {
    ServerMessage::Error { code: "internal".into(), message: e.to_string() }
}

struct Client {
    conn: u64,
    link: ClientLink,
    inbox: Arc<Inbox>,
}

impl Client {
    fn send(&self, message: &ServerMessage) {
        match &self.link {
            ClientLink::WebSocket { text, .. } => {
                let _ = text.send(serde_json::to_string(message).expect("serialisable"));
            }
            ClientLink::WebRtc(link) => link.send_message(message.clone()),
        }
    }
}

fn simulation_thread(
    config: ServeConfig,
    from_net: mpsc::Receiver<ToSim>,
    ready: mpsc::Sender<Result<(), String>>,
    counters: Arc<Counters>,
) -> Result<ServeSummary, TeleopError> {
    let mut session = match Session::new(config.session.clone()) {
        Ok(s) => {
            let _ = ready.send(Ok(()));
            s
        }
        Err(e) => {
            let _ = ready.send(Err(e.to_string()));
            return Err(e);
        }
    };
    let period = Duration::from_secs_f64(1.0 / config.fps);
    let mut summary = ServeSummary::default();
    let mut client: Option<Client> = None;
    let mut next_tick = Instant::now() + period;
    let mut next_feedback = Instant::now();
    let mut last_frame_at = Instant::now();
    // Both eyes or neither: a half-dropped frame could never be acknowledged as displayed.
    fn send_frame(
        session: &mut Session,
        client: &Client,
        summary: &mut ServeSummary,
        last_frame_at: &mut Instant,
    ) -> Result<(), TeleopError> {
        let frames = match &client.link {
            ClientLink::WebSocket { frames, .. } => frames,
            ClientLink::WebRtc(link) => {
                let id = session.advance_frame(Instant::now());
                *last_frame_at = Instant::now();
                let images = Box::new(session.displayed_images().map(Clone::clone));
                match link.send_frame(LinkFrame { id, images }) {
                    true => summary.frames_sent += 2,
                    false => summary.frames_dropped += 2,
                }
                return Ok(());
            }
        };
        let messages = session.next_frame(Instant::now())?;
        *last_frame_at = Instant::now();
        if frames.capacity() < messages.len() {
            summary.frames_dropped += messages.len() as u64;
            return Ok(());
        }
        for bytes in messages {
            match frames.try_send(bytes) {
                Ok(()) => summary.frames_sent += 1,
                Err(_) => summary.frames_dropped += 1,
            }
        }
        Ok(())
    }
    /// A connection's controls in arrival order; a lockstep server steps on each one that
    /// acknowledges its newest frame.
    fn apply_controls(
        session: &mut Session,
        c: &Client,
        controls: Vec<(Box<Control>, Instant)>,
        lockstep: bool,
        summary: &mut ServeSummary,
        last_frame_at: &mut Instant,
    ) -> Result<(), TeleopError> {
        for (control, at) in controls {
            match session.control(*control, at) {
                Ok(true) if lockstep => {
                    fatal_to_client(c, session.step())?;
                    fatal_to_client(c, send_frame(session, c, summary, last_frame_at))?;
                }
                Ok(_) => {}
                Err(e) => c.send(&internal(&e)),
            }
        }
        Ok(())
    }
    loop {
        let now = Instant::now();
        let wait = next_tick.min(next_feedback).saturating_duration_since(now);
        match from_net.recv_timeout(wait) {
            Ok(ToSim::Connect { conn, client: info, link, inbox }) => {
                session.connect(info);
                let c = Client { conn, link, inbox };
                c.send(&session.welcome(config.fps, config.lockstep));
                c.send(&session.episode_message());
                fatal_to_client(&c, send_frame(&mut session, &c, &mut summary, &mut last_frame_at))?;
                client = Some(c);
            }
            Ok(ToSim::Controls { conn }) => {
                let Some(c) = client.as_ref().filter(|c| c.conn == conn) else { continue };
                let controls: Vec<(Box<Control>, Instant)> =
                    c.inbox.controls.lock().expect("inbox lock").drain(..).collect();
                let lockstep = config.lockstep;
                apply_controls(&mut session, c, controls, lockstep, &mut summary, &mut last_frame_at)?;
            }
            Ok(ToSim::Message { conn, message, controls_before }) => {
                let Some(c) = client.as_ref().filter(|c| c.conn == conn) else { continue };
                c.inbox.queued_commands.fetch_sub(1, Ordering::Relaxed);
                let lockstep = config.lockstep;
                apply_controls(&mut session, c, controls_before, lockstep, &mut summary, &mut last_frame_at)?;
                match message {
                    ClientMessage::Control(_) => {} // controls come through the inbox
                    ClientMessage::Command { action } => {
                        match session.command(action) {
                            Ok(messages) => messages.iter().for_each(|m| c.send(m)),
                            Err(e) => c.send(&internal(&e)),
                        }
                        summary.saved_episodes = session.saved();
                        // The next episode's first frame at once (lockstep would otherwise wait).
                        fatal_to_client(c, send_frame(&mut session, c, &mut summary, &mut last_frame_at))?;
                    }
                    ClientMessage::Hello { .. } => {}
                }
            }
            Ok(ToSim::Disconnect { conn }) => {
                if client.as_ref().is_some_and(|c| c.conn == conn) {
                    client = None;
                    session.disconnect()?;
                }
            }
            Ok(ToSim::Shutdown) | Err(mpsc::RecvTimeoutError::Disconnected) => break,
            Err(mpsc::RecvTimeoutError::Timeout) => {}
        }
        let now = Instant::now();
        if now >= next_tick {
            if let Some(c) = &client {
                if !config.lockstep {
                    session.pause_if_stale(now, STALE_CONTROL);
                    fatal_to_client(c, session.step())?;
                }
                let running = session.state() == crate::protocol::EpisodeState::Running;
                // In lockstep a running episode's frames follow its steps, not the clock — unless
                // nothing was acknowledged for a while (a lost frame): then the frame again.
                let stalled = now.saturating_duration_since(last_frame_at) > LOCKSTEP_RESEND;
                if !(config.lockstep && running) || stalled {
                    fatal_to_client(c, send_frame(&mut session, c, &mut summary, &mut last_frame_at))?;
                }
            }
            next_tick += period;
            if next_tick < now {
                summary.late_ticks += 1;
                next_tick = now + period;
            }
        }
        if now >= next_feedback {
            if let Some(c) = &client {
                let mut feedback = session.feedback()?;
                feedback.rejected_messages = counters.rejected_this_connection.load(Ordering::Relaxed);
                c.send(&ServerMessage::Feedback(Box::new(feedback)));
            }
            // On a fixed schedule: `now + period` would add each wake-up's lateness (a tick's
            // rendering, say) to every period, and 10 Hz became 8.
            next_feedback += FEEDBACK_PERIOD;
            if next_feedback < now {
                next_feedback = now + FEEDBACK_PERIOD;
            }
        }
        if config.stop_after_episodes.is_some_and(|n| session.saved() >= n) {
            break;
        }
    }
    summary.saved_episodes = session.saved();
    Ok(summary)
}
