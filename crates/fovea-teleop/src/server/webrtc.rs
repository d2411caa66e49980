//! The server's side of the WebRTC link (docs/teleop.md § The WebRTC link): the signalling
//! endpoints, the original's Firestore exchange, and the bridge from a link's events to the
//! session's inbox, which the WebSocket's controls and commands share.

use super::{json_error, unauthorised, AppState, ClientLink, Inbox, SlotGuard, ToSim, BUSY};
use crate::protocol::{ClientMessage, GazeSource, ServerMessage};
use crate::session::ClientInfo;
use crate::webrtc::firestore::FirestoreConfig;
use crate::webrtc::headset::{parse_headset_data, HeadsetButtons};
use crate::webrtc::link::{self, LinkConfig, LinkCounters, LinkEvents, LinkHandle};
use crate::webrtc::peer::RobotPeer;
use crate::webrtc::signal::{local_ip_towards, parse_answer, HttpUrl, SessionDescription};
use crate::TeleopError;
use axum::extract::{ConnectInfo, Query, State};
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use std::collections::HashMap;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// The WebRTC side of a server: the offer waiting for its answer, and the links.
pub(super) struct WebRtcState {
    pub(super) config: LinkConfig,
    pub(super) pending: Mutex<Option<PendingOffer>>,
    pub(super) counters: Arc<LinkCounters>,
    pub(super) shutdown: Arc<AtomicBool>,
    /// The links' threads, joined when the server stops.
    pub(super) links: Mutex<Vec<std::thread::JoinHandle<()>>>,
    /// The Firestore signaller's thread (it runs until the server stops).
    pub(super) signaller: Mutex<Option<std::thread::JoinHandle<()>>>,
}

/// An offer sent, its answer not yet taken. A newer offer replaces it.
pub(super) struct PendingOffer {
    peer: RobotPeer,
    socket: std::net::UdpSocket,
    client: ClientInfo,
}

/// The first address of a base URL's host.
fn firestore_host(base_url: &str) -> Option<SocketAddr> {
    use std::net::ToSocketAddrs;
    HttpUrl::parse(base_url)?.address.to_socket_addrs().ok()?.next()
}

/// The local address a client reached the server on: an address of this host that the client
/// can reach, so the one its WebRTC candidates name.
#[derive(Clone, Copy, Debug)]
pub(super) struct LocalAddr(pub(super) SocketAddr);

impl axum::extract::connect_info::Connected<axum::serve::IncomingStream<'_, super::NoDelayListener>>
    for LocalAddr
{
    fn connect_info(stream: axum::serve::IncomingStream<'_, super::NoDelayListener>) -> Self {
        LocalAddr(stream.io().local_addr().unwrap_or_else(|_| ([127, 0, 0, 1], 0).into()))
    }
}

/// Starts the Firestore signaller when the link has one. Its host candidate: the bound
/// address, or the one this host reaches the service from.
pub(super) fn start_firestore(
    state: &AppState,
    w: &Arc<WebRtcState>,
    bound: std::net::IpAddr,
) -> Result<(), TeleopError> {
    let Some(firestore) = w.config.firestore.clone() else { return Ok(()) };
    let ip = if bound.is_unspecified() {
        firestore_host(&firestore.base_url).and_then(|a| local_ip_towards(a).ok()).unwrap_or(bound)
    } else {
        bound
    };
    let (state, w2) = (state.clone(), w.clone());
    let handle = std::thread::Builder::new()
        .name("fovea-teleop-firestore".into())
        .spawn(move || firestore_signalling(state, w2, firestore, ip))
        .map_err(|e| TeleopError::Network(e.to_string()))?;
    *w.signaller.lock().expect("signaller lock") = Some(handle);
    Ok(())
}

/// `GET /webrtc/offer[?client=NAME&gaze_source=eye-tracking|head-ray|mouse|scripted]`: a fresh
/// connection's offer, its ICE candidates gathered (host candidates on the address the client
/// reached this server on; no trickle). The headset app sends no hello, so the query names it.
pub(super) async fn webrtc_offer(
    Query(query): Query<HashMap<String, String>>,
    ConnectInfo(LocalAddr(local)): ConnectInfo<LocalAddr>,
    State(state): State<AppState>,
) -> Response {
    if !state.authorised(&query) {
        return unauthorised(&state);
    }
    let Some(webrtc) = &state.webrtc else {
        return json_error(
            StatusCode::NOT_FOUND,
            "webrtc",
            "this server has no WebRTC link: start it with --transport webrtc",
        );
    };
    if state.busy.load(Ordering::SeqCst) {
        state.counters.refused.fetch_add(1, Ordering::Relaxed);
        return json_error(StatusCode::CONFLICT, "busy", BUSY);
    }
    let gaze_source = match query.get("gaze_source").map(|g| serde_json::from_value(g.as_str().into())) {
        None => GazeSource::EyeTracking,
        Some(Ok(g)) => g,
        Some(Err(_)) => {
            return json_error(
                StatusCode::BAD_REQUEST,
                "malformed",
                "gaze_source must be eye-tracking, head-ray, mouse or scripted",
            )
        }
    };
    let name = query.get("client").cloned().unwrap_or_else(|| "av-aloha-headset".into());
    let client = ClientInfo { name, gaze_source, stereo: true };
    let stun = webrtc.config.stun.clone();
    // Blocking: a STUN server may take its time (at most STUN_TIMEOUT each).
    let offer = tokio::task::spawn_blocking(move || new_offer(local, &stun, client))
        .await
        .unwrap_or_else(|e| Err(TeleopError::Network(format!("the offer task failed: {e}"))));
    match offer {
        Ok((pending, sdp)) => {
            *webrtc.pending.lock().expect("pending lock") = Some(pending);
            let body = serde_json::to_string(&SessionDescription::offer(sdp)).expect("serialisable");
            ([(header::CONTENT_TYPE, "application/json")], body).into_response()
        }
        Err(e) => json_error(StatusCode::INTERNAL_SERVER_ERROR, "internal", e.to_string()),
    }
}

/// How long a STUN server may take to answer before the offer goes without its candidate.
const STUN_TIMEOUT: Duration = Duration::from_secs(2);

/// A peer and its media socket on `local`'s address, with a server-reflexive candidate from
/// each STUN server that answers (one that does not is logged and skipped, as a browser does).
fn new_offer(
    local: SocketAddr,
    stun: &[String],
    client: ClientInfo,
) -> Result<(PendingOffer, String), TeleopError> {
    let socket = std::net::UdpSocket::bind((local.ip(), 0))
        .map_err(|e| TeleopError::Network(format!("cannot open a UDP socket on {}: {e}", local.ip())))?;
    let addr = socket.local_addr().map_err(|e| TeleopError::Network(e.to_string()))?;
    let mut reflexive = Vec::new();
    for url in stun {
        match crate::webrtc::stun::reflexive_address(&socket, url, STUN_TIMEOUT) {
            Ok(mapped) if mapped != addr => reflexive.push((mapped, addr)),
            Ok(_) => {} // no NAT on the way: the host candidate is the same address
            Err(e) => tracing::warn!("STUN: {e}; offering host candidates only"),
        }
    }
    let (peer, sdp) = RobotPeer::offer(Instant::now(), &[addr], &reflexive)?;
    Ok((PendingOffer { peer, socket, client }, sdp))
}

/// `POST /webrtc/answer` with `{"sdp": …, "type": "answer"}`: connects the waiting offer.
/// 204 once the answer is taken; the operator is connected when the control channel opens.
pub(super) async fn webrtc_answer(
    Query(query): Query<HashMap<String, String>>,
    State(state): State<AppState>,
    body: String,
) -> Response {
    if !state.authorised(&query) {
        return unauthorised(&state);
    }
    let Some(webrtc) = state.webrtc.clone() else {
        return json_error(
            StatusCode::NOT_FOUND,
            "webrtc",
            "this server has no WebRTC link: start it with --transport webrtc",
        );
    };
    let sdp = match parse_answer(&body) {
        Ok(sdp) => sdp,
        Err(e) => return json_error(StatusCode::BAD_REQUEST, "malformed", e),
    };
    let Some(pending) = webrtc.pending.lock().expect("pending lock").take() else {
        return json_error(
            StatusCode::CONFLICT,
            "no_offer",
            "no offer is waiting for an answer: GET /webrtc/offer first",
        );
    };
    match connect_answer(&state, &webrtc, pending, &sdp) {
        Ok(()) => StatusCode::NO_CONTENT.into_response(),
        Err((status, code, message)) => json_error(status, code, message),
    }
}

/// Takes the answer to `pending` and starts its link: the operator is connected when the
/// control channel opens. Whichever way the answer came (HTTP, Firestore).
fn connect_answer(
    state: &AppState,
    webrtc: &WebRtcState,
    mut pending: PendingOffer,
    sdp: &str,
) -> Result<(), (StatusCode, &'static str, String)> {
    if let Err(e) = pending.peer.accept_answer(sdp) {
        return Err((StatusCode::BAD_REQUEST, "malformed", e.to_string()));
    }
    if state.busy.swap(true, Ordering::SeqCst) {
        state.counters.refused.fetch_add(1, Ordering::Relaxed);
        return Err((StatusCode::CONFLICT, "busy", BUSY.to_string()));
    }
    let conn = state.next_conn.fetch_add(1, Ordering::Relaxed);
    let events = HeadsetEvents {
        _slot: SlotGuard(state.busy.clone()),
        state: state.clone(),
        conn,
        client: Some(pending.client),
        inbox: Arc::new(Inbox::default()),
        buttons: HeadsetButtons::default(),
        opened: false,
    };
    let spawned = link::spawn(
        pending.peer,
        pending.socket,
        webrtc.config.clone(),
        Box::new(events),
        webrtc.counters.clone(),
        webrtc.shutdown.clone(),
    );
    match spawned {
        Ok(handle) => {
            let mut links = webrtc.links.lock().expect("links lock");
            links.retain(|h| !h.is_finished());
            links.push(handle);
            Ok(())
        }
        Err(e) => Err((StatusCode::INTERNAL_SERVER_ERROR, "internal", e.to_string())),
    }
}

/// How often the Firestore signaller looks for the headset's answer (the original watched
/// the document; REST polls it).
const FIRESTORE_POLL: Duration = Duration::from_millis(500);
/// An offer in the document that nobody answered is replaced by a fresh one after this.
const FIRESTORE_OFFER_LIFETIME: Duration = Duration::from_secs(60);

/// The original's signalling loop (G:vr/headset.py `run_offer`): while no operator is
/// connected, an offer in the Firestore document; its answer connects; the document is then
/// deleted; when the operator leaves, a new offer. Ends with the server.
fn firestore_signalling(
    state: AppState,
    webrtc: Arc<WebRtcState>,
    firestore: FirestoreConfig,
    ip: std::net::IpAddr,
) {
    let client =
        || ClientInfo { name: "av-aloha-headset".into(), gaze_source: GazeSource::EyeTracking, stereo: true };
    let stopped = || webrtc.shutdown.load(Ordering::Relaxed);
    let pause = |d: Duration| {
        let end = Instant::now() + d;
        while !stopped() && Instant::now() < end {
            std::thread::sleep(Duration::from_millis(50));
        }
    };
    while !stopped() {
        if state.busy.load(Ordering::SeqCst) {
            pause(Duration::from_millis(200));
            continue;
        }
        let offered = new_offer(SocketAddr::new(ip, 0), &webrtc.config.stun, client())
            .and_then(|(pending, sdp)| firestore.write(&sdp, "offer").map(|()| pending));
        let pending = match offered {
            Ok(p) => p,
            Err(e) => {
                tracing::warn!("Firestore signalling: {e}; trying again in 5 s");
                pause(Duration::from_secs(5));
                continue;
            }
        };
        tracing::info!("Firestore: an offer is waiting in {}", firestore.name());
        let since = Instant::now();
        let answer = loop {
            if stopped() || since.elapsed() > FIRESTORE_OFFER_LIFETIME {
                break None;
            }
            match firestore.read() {
                Ok(Some((sdp, kind))) if kind == "answer" => break Some(sdp),
                Ok(_) => {}
                Err(e) => tracing::warn!("Firestore signalling: {e}"),
            }
            pause(FIRESTORE_POLL);
        };
        if let Err(e) = firestore.delete() {
            tracing::warn!("Firestore signalling: {e}");
        }
        if let Some(sdp) = answer {
            match connect_answer(&state, &webrtc, pending, &sdp) {
                Ok(()) => tracing::info!("Firestore: the headset answered"),
                Err((_, _, e)) => tracing::warn!("Firestore: the answer was refused: {e}"),
            }
            // The link takes the operator slot once the answer is taken; give it a moment.
            pause(Duration::from_millis(500));
        }
    }
}

/// A WebRTC operator: the headset's messages into the session, as a WebSocket client's are.
struct HeadsetEvents {
    _slot: SlotGuard,
    state: AppState,
    conn: u64,
    client: Option<ClientInfo>,
    inbox: Arc<Inbox>,
    buttons: HeadsetButtons,
    opened: bool,
}

impl HeadsetEvents {
    fn reject(&self, code: &str, message: String) -> ServerMessage {
        self.state.counters.rejected.fetch_add(1, Ordering::Relaxed);
        self.state.counters.rejected_this_connection.fetch_add(1, Ordering::Relaxed);
        ServerMessage::Error { code: code.into(), message }
    }
}

impl LinkEvents for HeadsetEvents {
    fn open(&mut self, handle: LinkHandle) {
        let Some(client) = self.client.take() else { return };
        self.state.counters.connections.fetch_add(1, Ordering::Relaxed);
        self.state.counters.rejected_this_connection.store(0, Ordering::Relaxed);
        let connect = ToSim::Connect {
            conn: self.conn,
            client,
            link: ClientLink::WebRtc(handle),
            inbox: self.inbox.clone(),
        };
        self.opened = self.state.to_sim.send(connect).is_ok();
    }

    fn headset_data(&mut self, bytes: &[u8]) -> Result<(), ServerMessage> {
        let data = parse_headset_data(bytes).map_err(|e| self.reject(e.code(), e.to_string()))?;
        let (control, command) =
            self.buttons.control(&data).map_err(|e| self.reject(e.code(), e.to_string()))?;
        self.inbox.deliver_control(&self.state, self.conn, Box::new(control));
        if let Some(action) = command {
            let message = ClientMessage::Command { action };
            self.inbox
                .deliver_command(&self.state, self.conn, message)
                .map_err(|m| self.reject("queue_full", m))?;
        }
        Ok(())
    }

    fn closed(&mut self, reason: &str) {
        tracing::info!("webrtc operator {} left: {reason}", self.conn);
        if self.opened {
            let _ = self.state.to_sim.send(ToSim::Disconnect { conn: self.conn });
        }
        self.inbox.controls.lock().expect("inbox lock").clear();
    }
}
