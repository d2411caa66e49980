//! The robot's side of one headset connection on a UDP socket: a thread that drives the
//! [`RobotPeer`] (its datagrams and timers), encodes each frame the simulation hands it (VP8,
//! one encoder per eye, a keyframe whenever the receiver asks) and sends the session's
//! messages on the control channel in the app's format ([`RobotMessage`]). What the headset
//! sends goes to the [`LinkEvents`] the server implements.
//!
//! The thread blocks on the socket for at most [`FRAME_POLL`] at a time, so a frame from the
//! simulation waits at most that long before it is encoded: sans-IO str0m needs no runtime, and
//! the encoder (a few milliseconds per frame) stays off the simulation thread.

use super::headset::{HeadsetFeedback, RobotMessage};
use super::peer::{PeerEvent, PeerOutput, RobotPeer};
use super::vp8::{Vp8Config, Vp8Encoder, RTP_CLOCK_HZ};
use crate::protocol::{Eye, ServerMessage};
use fovea_sim::Image;
use std::net::UdpSocket;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{mpsc, Arc};
use std::time::{Duration, Instant};

/// Longest wait on the socket before the link looks for new frames and messages.
pub const FRAME_POLL: Duration = Duration::from_millis(2);
/// Frames waiting for the encoder; beyond it the simulation's new frames are dropped.
const FRAME_QUEUE: usize = 2;
/// How long a link goes on after its session ended, so that the last messages (the `saved`
/// of a server that stops after it) reach the headset: at least the first, until the control
/// channel has nothing left to send, at most the second (a loaded host's SCTP may hold them
/// for the headset's acknowledgements).
const LINGER: (Duration, Duration) = (Duration::from_millis(200), Duration::from_secs(3));

/// Settings of a link.
#[derive(Clone, Debug)]
pub struct LinkConfig {
    /// The simulation's frame rate, Hz (the encoders' rate control).
    pub fps: f64,
    /// Target bit rate per eye, kbit/s.
    pub bitrate_kbps: u32,
    /// Give up when ICE and DTLS are not up this long after the answer.
    pub connect_timeout: Duration,
    /// Close when the headset sends nothing on the control channel for this long.
    pub silent_timeout: Duration,
    /// STUN servers (`stun:HOST[:PORT]`) to learn the media socket's public address from, for
    /// a server-reflexive candidate beside the host one (none: host candidates only).
    pub stun: Vec<String>,
    /// Signal through this Firestore document too, as the original did (the shipped app reads
    /// its offer there), beside the HTTP endpoints.
    pub firestore: Option<super::firestore::FirestoreConfig>,
}

impl Default for LinkConfig {
    fn default() -> Self {
        LinkConfig {
            fps: 25.0,
            bitrate_kbps: 500,
            connect_timeout: Duration::from_secs(20),
            silent_timeout: Duration::from_secs(30),
            stun: Vec::new(),
            firestore: None,
        }
    }
}

/// One stereo frame for the headset: both eyes' images under one id.
pub struct LinkFrame {
    /// Frame id (never 0).
    pub id: u32,
    /// Left and right eye.
    pub images: Box<[Image; 2]>,
}

/// How the simulation side reaches an open link. Dropping every handle closes the link.
#[derive(Clone)]
pub struct LinkHandle {
    frames: mpsc::SyncSender<LinkFrame>,
    messages: mpsc::Sender<ServerMessage>,
}

impl LinkHandle {
    /// Hands a frame to the encoder; false when two are still waiting (then it is dropped:
    /// the newest frame matters, not a queue of old ones).
    pub fn send_frame(&self, frame: LinkFrame) -> bool {
        self.frames.try_send(frame).is_ok()
    }

    /// Sends a message on the control channel (never dropped).
    pub fn send_message(&self, message: ServerMessage) {
        let _ = self.messages.send(message);
    }
}

/// What a link tells the server. Called on the link's thread.
pub trait LinkEvents: Send + 'static {
    /// The control channel opened: the operator is connected; `handle` reaches the link.
    fn open(&mut self, handle: LinkHandle);
    /// A message from the headset; an error comes back to it as fovea's `error` message.
    fn headset_data(&mut self, bytes: &[u8]) -> Result<(), ServerMessage>;
    /// The link ended (after `open`, or instead of it).
    fn closed(&mut self, reason: &str);
}

/// What the links of a server sent (for the bandwidth report).
#[derive(Debug, Default)]
pub struct LinkCounters {
    /// UDP payload bytes sent (media, control, ICE, DTLS).
    pub udp_bytes: AtomicU64,
    /// VP8 bitstream bytes sent per eye (without descriptors, trailers and headers).
    pub vp8_bytes: [AtomicU64; 2],
    /// Stereo frames encoded and sent.
    pub frames_sent: AtomicU64,
    /// Frames the simulation handed over that were not sent (not connected yet, or the
    /// encoder's rate control skipped one eye).
    pub frames_not_sent: AtomicU64,
}

/// Starts the link thread for `peer` (its answer already taken) on `socket`, which must be
/// bound to the address the offer's candidates name.
pub fn spawn(
    peer: RobotPeer,
    socket: UdpSocket,
    config: LinkConfig,
    events: Box<dyn LinkEvents>,
    counters: Arc<LinkCounters>,
    shutdown: Arc<AtomicBool>,
) -> std::io::Result<std::thread::JoinHandle<()>> {
    std::thread::Builder::new().name("fovea-teleop-webrtc".into()).spawn(move || {
        let mut events = events;
        let reason = match Link::new(peer, socket, config, counters, shutdown) {
            Ok(mut link) => link.run(&mut *events),
            Err(e) => format!("the link could not start: {e}"),
        };
        tracing::info!("webrtc link ended: {reason}");
        events.closed(&reason);
    })
}

struct Link {
    peer: RobotPeer,
    socket: UdpSocket,
    local: std::net::SocketAddr,
    config: LinkConfig,
    counters: Arc<LinkCounters>,
    shutdown: Arc<AtomicBool>,
    encoders: Option<[Vp8Encoder; 2]>,
    keyframe: [bool; 2],
    started: Instant,
    /// The last feedback in the app's format: every message carries it.
    feedback: HeadsetFeedback,
    /// The task's highest reward, from the welcome.
    top_stage: u8,
}

impl Link {
    fn new(
        peer: RobotPeer,
        socket: UdpSocket,
        config: LinkConfig,
        counters: Arc<LinkCounters>,
        shutdown: Arc<AtomicBool>,
    ) -> std::io::Result<Self> {
        let local = socket.local_addr()?;
        Ok(Link {
            peer,
            socket,
            local,
            config,
            counters,
            shutdown,
            encoders: None,
            keyframe: [true; 2],
            started: Instant::now(),
            feedback: HeadsetFeedback::initial("Connected to fovea".into()),
            top_stage: fovea_sim::Task::THREAD_NEEDLE.max_reward(),
        })
    }

    /// Runs until the connection or the session ends; returns why.
    fn run(&mut self, events: &mut dyn LinkEvents) -> String {
        let (frames_tx, frames) = mpsc::sync_channel::<LinkFrame>(FRAME_QUEUE);
        let (messages_tx, messages) = mpsc::channel::<ServerMessage>();
        let mut handle = Some(LinkHandle { frames: frames_tx, messages: messages_tx });
        let answered = Instant::now();
        let mut heard = Instant::now();
        let mut ending: Option<Instant> = None;
        let mut buf = vec![0u8; 65536]; // a datagram cut short would never parse
        loop {
            if self.shutdown.load(Ordering::Relaxed) {
                return "the server stopped".into();
            }
            if let Some(since) = ending {
                let waited = since.elapsed();
                if waited > LINGER.1 || (waited > LINGER.0 && self.peer.control_buffered() == 0) {
                    return "the session ended".into();
                }
            }
            // Everything the peer wants done now.
            let deadline = loop {
                match self.peer.poll() {
                    Ok(PeerOutput::Transmit { destination, contents, .. }) => {
                        if self.socket.send_to(&contents, destination).is_ok() {
                            self.counters.udp_bytes.fetch_add(contents.len() as u64, Ordering::Relaxed);
                        }
                    }
                    Ok(PeerOutput::Event(event)) => match event {
                        PeerEvent::Connected => self.keyframe = [true; 2],
                        PeerEvent::ControlOpen => {
                            heard = Instant::now();
                            if let Some(h) = handle.take() {
                                events.open(h);
                            }
                        }
                        PeerEvent::Control(bytes) => {
                            heard = Instant::now();
                            if let Err(reply) = events.headset_data(&bytes) {
                                self.send_message(reply);
                            }
                        }
                        PeerEvent::KeyframeRequest(eye) => self.keyframe[eye as usize] = true,
                        PeerEvent::Disconnected => return "the headset closed the connection".into(),
                    },
                    Ok(PeerOutput::Timeout(t)) => break t,
                    Err(e) => return e.to_string(),
                }
            };
            // The session's messages, then its newest frames; once every handle is gone (the
            // operator was disconnected, the server stopped) the link ends.
            let opened = handle.is_none();
            let mut sent = false;
            loop {
                match messages.try_recv() {
                    Ok(m) => {
                        self.send_message(m);
                        sent = true;
                    }
                    Err(mpsc::TryRecvError::Empty) => break,
                    Err(mpsc::TryRecvError::Disconnected) if opened => {
                        ending.get_or_insert_with(Instant::now);
                        break;
                    }
                    Err(mpsc::TryRecvError::Disconnected) => break,
                }
            }
            while let Ok(frame) = frames.try_recv() {
                match self.send_frame(&frame) {
                    Ok(()) => sent = true,
                    Err(e) => return e,
                }
            }
            if sent {
                continue; // their packets first
            }
            let now = Instant::now();
            if !self.peer.is_connected() && now.duration_since(answered) > self.config.connect_timeout {
                return format!(
                    "no connection {} s after the answer (ICE: can the headset reach this host's UDP address?)",
                    self.config.connect_timeout.as_secs()
                );
            }
            if opened && now.duration_since(heard) > self.config.silent_timeout {
                return format!("nothing from the headset for {} s", self.config.silent_timeout.as_secs());
            }
            let wait = deadline.saturating_duration_since(now).clamp(Duration::from_millis(1), FRAME_POLL);
            let _ = self.socket.set_read_timeout(Some(wait));
            match self.socket.recv_from(&mut buf) {
                Ok((n, source)) => {
                    // A datagram str0m cannot parse is the sender's problem, not the link's.
                    if let Err(e) = self.peer.receive(Instant::now(), source, self.local, &buf[..n]) {
                        tracing::debug!(
                            "webrtc datagram from {source} ignored ({n} bytes from {:02x?}): {e}",
                            &buf[..n.min(8)]
                        );
                    }
                }
                Err(e)
                    if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut) => {}
                // ICMP port unreachable shows up here on Linux: the peer is gone or not yet there.
                Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => {}
                Err(e) => return format!("the UDP socket failed: {e}"),
            }
            if let Err(e) = self.peer.timeout(Instant::now()) {
                return e.to_string();
            }
        }
    }

    /// One of fovea's messages, with the last feedback in the app's keys.
    fn send_message(&mut self, message: ServerMessage) {
        match &message {
            ServerMessage::Welcome { max_reward, .. } => self.top_stage = *max_reward,
            ServerMessage::Feedback(f) => self.feedback = HeadsetFeedback::from_feedback(f, self.top_stage),
            _ => {}
        }
        let text =
            serde_json::to_string(&RobotMessage { feedback: self.feedback.clone(), fovea: Some(message) })
                .expect("serialisable");
        if let Err(e) = self.peer.send_control(&text) {
            tracing::debug!("control message not sent: {e}");
        }
    }

    /// Encodes both eyes and sends them under the frame's id. Errors end the link.
    fn send_frame(&mut self, frame: &LinkFrame) -> Result<(), String> {
        if !self.peer.is_connected() {
            self.counters.frames_not_sent.fetch_add(1, Ordering::Relaxed);
            return Ok(());
        }
        let (w, h) = (frame.images[0].width, frame.images[0].height);
        if self.encoders.as_ref().is_none_or(|e| e[0].config().width != w || e[0].config().height != h) {
            let config = Vp8Config { bitrate_kbps: self.config.bitrate_kbps, ..Vp8Config::new(w, h) };
            let make = || Vp8Encoder::new(config.clone()).map_err(|e| e.to_string());
            self.encoders = Some([make()?, make()?]);
            self.keyframe = [true; 2];
        }
        // Both eyes of a frame share its RTP time, on the wall clock since the link started.
        let now = Instant::now();
        let ticks = (now.duration_since(self.started).as_secs_f64() * RTP_CLOCK_HZ as f64) as u64;
        let duration = (RTP_CLOCK_HZ as f64 / self.config.fps.max(1.0)) as u64;
        let encoders = self.encoders.as_mut().expect("made above");
        let mut both = true;
        for (eye, encoder) in [Eye::Left, Eye::Right].into_iter().zip(encoders.iter_mut()) {
            let k = eye as usize;
            let encoded = encoder
                .encode(&frame.images[k].rgb, ticks as i64, duration, self.keyframe[k])
                .map_err(|e| e.to_string())?;
            let Some(encoded) = encoded else {
                both = false;
                continue;
            };
            self.keyframe[k] = false;
            self.peer.send_frame(eye, frame.id, &encoded, ticks as u32, now).map_err(|e| e.to_string())?;
            self.counters.vp8_bytes[k].fetch_add(encoded.data.len() as u64, Ordering::Relaxed);
        }
        let counter = if both { &self.counters.frames_sent } else { &self.counters.frames_not_sent };
        counter.fetch_add(1, Ordering::Relaxed);
        Ok(())
    }
}
