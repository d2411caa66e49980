//! A scripted client that speaks the protocol like a headset would: for every stereo frame it
//! receives it replies with the scripted expert's next controller and head poses and the
//! synthetic gaze, tagged with that frame's id. It runs the expert in its own copy of the scene
//! (reset with the seed each `episode` message announces), so the server reproduces the
//! expert's motion through the relative pose mapping and its own IK — a test of the whole
//! teleoperation path, and the load for the latency benchmark. Over WebSocket here; over the
//! original's WebRTC link as the headset app speaks it in [`webrtc_client`].

mod webrtc_client;

use crate::mapping::world_to_xr_pose;
use crate::protocol::{
    decode_frame, ClientMessage, Command, Control, Controller, Displayed, EpisodeState, Eye, Gaze,
    GazeSource, LatencyStats, Pose, ServerMessage, Transport, PROTOCOL_VERSION,
};
use crate::TeleopError;
use fovea_sim::camera::normalized_to_pixel;
use fovea_sim::expert::GazingExpert;
use fovea_sim::gaze::GazeConfig;
use fovea_sim::ik::{IkConfig, IkSolver};
use fovea_sim::robot::{Arm, ACTION_DIM};
use fovea_sim::{Env, EnvConfig, Task, TaskVariant};
use futures_util::{SinkExt, StreamExt};
use std::time::{Duration, Instant};
use tokio_tungstenite::tungstenite::Message;

/// Settings of the bot.
#[derive(Clone, Debug)]
pub struct BotConfig {
    /// The server's `host:port`.
    pub server: String,
    /// The server's token, if it has one.
    pub token: Option<String>,
    /// The link to speak: fovea's WebSocket, or the headset app's WebRTC.
    pub transport: Transport,
    /// WebRTC: take the offer from this Firestore document and answer there, as the app does
    /// (the server runs with the same `--firestore`), instead of fovea's HTTP endpoints.
    pub firestore: Option<crate::webrtc::firestore::FirestoreConfig>,
    /// Episodes to get saved.
    pub episodes: u64,
    /// Give up after this many episodes (saved or not).
    pub max_attempts: u64,
    /// Give up when nothing arrives for this long.
    pub idle_timeout: Duration,
}

impl BotConfig {
    /// `episodes` episodes from the server at `host:port`, over the WebSocket.
    pub fn new(host: &str, port: u16, episodes: u64) -> Self {
        BotConfig {
            server: format!("{host}:{port}"),
            token: None,
            transport: Transport::WebSocket,
            firestore: None,
            episodes,
            max_attempts: episodes * 3 + 2,
            idle_timeout: Duration::from_secs(30),
        }
    }

    /// `?token=…` when there is one.
    pub fn token_query(&self) -> String {
        crate::protocol::token_query(self.token.as_deref())
    }

    /// `ws://HOST:PORT/ws`, with the token.
    pub fn ws_url(&self) -> String {
        crate::protocol::ws_url(&self.server, self.token.as_deref())
    }
}

/// What the bot saw.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BotSummary {
    /// Episodes the server saved.
    pub saved: u64,
    /// Episodes started.
    pub attempts: u64,
    /// Stereo frames received (a frame = both eyes).
    pub frames: u64,
    /// Image bytes received (JPEG, or VP8 with its frame-id trailers).
    pub bytes: u64,
    /// WebRTC: UDP payload bytes received (media, control, ICE, DTLS).
    pub udp_bytes: u64,
    /// Seconds from the welcome to the end.
    pub elapsed_s: f64,
    /// Round trips of each saved episode, as the server measured them.
    pub latency: Vec<LatencyStats>,
    /// Error messages received from the server.
    pub errors: Vec<String>,
    /// The bot spoke the headset app's WebRTC link, not the WebSocket.
    pub over_webrtc: bool,
}

impl BotSummary {
    /// Stereo frames per second.
    pub fn frames_per_s(&self) -> f64 {
        self.frames as f64 / self.elapsed_s.max(1e-9)
    }
}

/// The episodes and the image stream; the UDP rates over WebRTC; each error the server sent.
impl std::fmt::Display for BotSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "bot: {} of {} episode(s) saved; {} stereo frames in {:.1} s = {:.1} frames/s, {:.1} KiB per frame",
            self.saved,
            self.attempts,
            self.frames,
            self.elapsed_s,
            self.frames_per_s(),
            self.bytes as f64 / self.frames.max(1) as f64 / 1024.0
        )?;
        if self.over_webrtc {
            let kbit_per_s = |bytes: u64| bytes as f64 * 8.0 / 1000.0 / self.elapsed_s.max(1e-9);
            write!(
                f,
                "\nbot: {:.0} kbit/s over UDP, {:.0} kbit/s of VP8 frames (both eyes)",
                kbit_per_s(self.udp_bytes),
                kbit_per_s(self.bytes)
            )?;
        }
        for e in &self.errors {
            write!(f, "\nserver said: {e}")?;
        }
        Ok(())
    }
}

/// The expert replaying in the bot's own scene.
pub(crate) struct Replay {
    env: Env,
    agent: GazingExpert,
    ik: IkSolver,
    /// The operator "holds" the engage control from the first frame on.
    engaged: bool,
    finished_locally: bool,
}

fn hand(ik: &mut IkSolver, arm: Arm, joints: &[f64], gripper: f32) -> Controller {
    let (p, m) = ik.forward(arm, joints);
    Controller {
        pose: world_to_xr_pose(p, &m),
        trigger: (1.0 - gripper as f64).clamp(0.0, 1.0),
        grip: 1.0,
        thumbstick: [0.0, 0.0],
        buttons: Vec::new(),
    }
}

/// The controller and head poses that command `action` (forward kinematics of its joints).
fn control_for(ik: &mut IkSolver, action: &[f32; ACTION_DIM], engaged: bool) -> Control {
    let joints = |arm: Arm, n: usize| -> Vec<f64> {
        let o = arm.action_offset();
        action[o..o + n].iter().map(|v| *v as f64).collect()
    };
    let left = hand(ik, Arm::Left, &joints(Arm::Left, 6), action[6]);
    let right = hand(ik, Arm::Right, &joints(Arm::Right, 6), action[13]);
    let (p, m) = ik.forward(Arm::Camera, &joints(Arm::Camera, 7));
    Control {
        engaged,
        head: world_to_xr_pose(p, &m),
        left,
        right,
        gaze: Gaze::default(),
        displayed: Displayed::default(),
        t_ms: None,
    }
}

impl Replay {
    fn new(task: Task, seed: u64, variant: TaskVariant, max_steps: u32) -> Result<Self, TeleopError> {
        // No cameras: the bot only needs the scene's state and the camera poses for its gaze.
        let config =
            EnvConfig { task, ..EnvConfig::recording() }.with_cameras(Vec::new()).with_max_steps(max_steps);
        let mut env = Env::new(config)?;
        env.reset(seed, variant)?;
        let agent = GazingExpert::new(&env, seed, GazeConfig::default())?;
        let ik = env.ik_solver(IkConfig::default())?;
        Ok(Replay { env, agent, ik, engaged: false, finished_locally: false })
    }

    /// The reply to frame `id`.
    fn reply(&mut self, id: u32, image_size: (u32, u32)) -> Result<Control, TeleopError> {
        let state = self.env.observe()?.state;
        let (mut control, gaze) = if !self.engaged || self.finished_locally {
            // Engage at the current poses (the anchor), or hold after the expert is done.
            self.engaged = true;
            (control_for(&mut self.ik, &state, true), None)
        } else {
            let (look, action) = self.agent.step(&self.env)?;
            let sample =
                self.agent.gaze.sample(&self.env, look.point, look.head, look.glancing, image_size)?;
            let control = control_for(&mut self.ik, &action, true);
            self.finished_locally = self.env.step(&action)?.done;
            (control, Some((sample.left_eye, sample.right_eye)))
        };
        let to_px = |n: [f32; 2]| normalized_to_pixel([n[0] as f64, n[1] as f64], image_size);
        // Before the first expert step the gaze is where the scene starts: the image centre.
        let (l, r) = gaze.unwrap_or(([0.0, 0.0], [0.0, 0.0]));
        control.gaze = Gaze { left: Some(to_px(l)), right: Some(to_px(r)) };
        control.displayed = Displayed { left: Some(id), right: Some(id) };
        Ok(control)
    }
}

fn text(message: &ClientMessage) -> Message {
    Message::Text(serde_json::to_string(message).expect("serialisable").into())
}

/// What the bot does next, after a server message.
pub(crate) enum Reaction {
    Nothing,
    Send(Command),
    Stop,
}

/// The bot's side of the protocol, whatever carries it: the server's messages in, the
/// controls and commands out.
pub(crate) struct Brain<'a> {
    config: &'a BotConfig,
    on_saved: &'a mut dyn FnMut(u64, &LatencyStats),
    summary: BotSummary,
    task: Task,
    /// The task's highest reward stage, as the welcome announces it.
    top_stage: u8,
    image_size: (u32, u32),
    replay: Option<Replay>,
    decided: bool,
    started: Instant,
}

impl<'a> Brain<'a> {
    fn new(config: &'a BotConfig, on_saved: &'a mut dyn FnMut(u64, &LatencyStats)) -> Self {
        let task = Task::THREAD_NEEDLE;
        Brain {
            config,
            on_saved,
            summary: BotSummary::default(),
            task,
            top_stage: task.max_reward(),
            image_size: (0, 0),
            replay: None,
            decided: false,
            started: Instant::now(),
        }
    }

    pub(crate) fn message(&mut self, message: ServerMessage) -> Result<Reaction, TeleopError> {
        match message {
            ServerMessage::Welcome { protocol, task, max_reward, image, .. } => {
                if protocol != PROTOCOL_VERSION {
                    return Err(TeleopError::Network(format!("server speaks protocol {protocol}")));
                }
                self.task = task.parse()?;
                self.top_stage = max_reward;
                self.image_size = (image.width, image.height);
            }
            ServerMessage::Episode { seed, variant, max_steps, .. } => {
                if self.summary.attempts >= self.config.max_attempts {
                    return Ok(Reaction::Stop);
                }
                self.summary.attempts += 1;
                self.replay = Some(Replay::new(self.task, seed, variant.parse()?, max_steps)?);
                self.decided = false;
            }
            ServerMessage::Feedback(f) => {
                // Closed loop: the bot's scene follows the server's, so a tick the server
                // held (a late reply) or a dropped frame cannot make the two diverge; the
                // expert re-plans from the robot's actual state.
                if let Some(r) = self.replay.as_mut().filter(|_| f.state == EpisodeState::Running) {
                    if !f.joint_state.is_empty() && !r.finished_locally {
                        // A state that does not fit this scene is reported, not fatal.
                        if let Err(e) = r.env.set_state(&f.joint_state, &f.environment_state) {
                            self.summary.errors.push(format!("the server's state: {e}"));
                        }
                    }
                }
                if f.state == EpisodeState::Done && !self.decided {
                    self.decided = true;
                    // Success is the task's highest stage (5 for thread-needle only).
                    let action = if f.max_reward >= self.top_stage { Command::Save } else { Command::Redo };
                    self.await_next_episode();
                    return Ok(Reaction::Send(action));
                }
            }
            ServerMessage::Saved { episode_index, latency, .. } => {
                self.summary.saved += 1;
                self.summary.latency.push(latency);
                (self.on_saved)(episode_index, &latency);
                if self.summary.saved >= self.config.episodes {
                    return Ok(Reaction::Stop);
                }
            }
            ServerMessage::Error { code, message } => {
                if code == "busy" || code == "protocol" || code == "hello" {
                    return Err(TeleopError::Network(format!("server refused the bot: {message}")));
                }
                self.summary.errors.push(format!("{code}: {message}"));
                if code == "not_done" {
                    // The save was refused (the top stage was reached only on a step that a
                    // physics reset ended, say): the next episode, not a wait.
                    self.await_next_episode();
                    return Ok(Reaction::Send(Command::Redo));
                }
            }
        }
        Ok(Reaction::Nothing)
    }

    /// No replies until the next `episode` message: over WebRTC the new episode's first
    /// frames (video) can come before its announcement (data channel), and a reply from the old
    /// scene would engage the new episode at the old episode's last poses — an anchor that
    /// sends every later pose astray.
    fn await_next_episode(&mut self) {
        self.replay = None;
    }

    /// Both eyes of frame `id` arrived (`bytes` of images): the control that answers it.
    pub(crate) fn frame(&mut self, id: u32, bytes: usize) -> Result<Option<Control>, TeleopError> {
        self.summary.frames += 1;
        self.summary.bytes += bytes as u64;
        let Some(r) = self.replay.as_mut() else { return Ok(None) };
        r.reply(id, self.image_size).map(Some)
    }

    /// Something went wrong that the summary should tell.
    pub(crate) fn error(&mut self, message: String) {
        self.summary.errors.push(message);
    }

    /// UDP bytes received (WebRTC).
    pub(crate) fn count_udp(&mut self, bytes: usize) {
        self.summary.udp_bytes += bytes as u64;
    }

    /// Its settings.
    pub(crate) fn config(&self) -> &BotConfig {
        self.config
    }

    pub(crate) fn finish(mut self) -> BotSummary {
        self.summary.elapsed_s = self.started.elapsed().as_secs_f64();
        self.summary.over_webrtc = self.config.transport == Transport::WebRtc;
        self.summary
    }
}

/// Connects, records `config.episodes` episodes, and returns what it saw. Blocking.
pub fn run_bot(
    config: &BotConfig,
    mut on_saved: impl FnMut(u64, &LatencyStats),
) -> Result<BotSummary, TeleopError> {
    match config.transport {
        Transport::WebSocket => {
            let runtime = tokio::runtime::Builder::new_current_thread()
                .enable_all()
                .build()
                .map_err(|e| TeleopError::Network(e.to_string()))?;
            runtime.block_on(bot(config, &mut on_saved))
        }
        Transport::WebRtc => webrtc_client::run_bot(config, Brain::new(config, &mut on_saved)),
    }
}

async fn bot(
    config: &BotConfig,
    on_saved: &mut dyn FnMut(u64, &LatencyStats),
) -> Result<BotSummary, TeleopError> {
    let url = config.ws_url();
    // TCP_NODELAY (the `true`): small control messages must not wait for ACKs.
    let (mut ws, _) = tokio_tungstenite::connect_async_with_config(url.as_str(), None, true)
        .await
        .map_err(|e| TeleopError::Network(format!("{url}: {e} (is `fovea teleop serve` running?)")))?;
    let hello = ClientMessage::Hello {
        protocol: PROTOCOL_VERSION,
        client: format!("fovea-bot/{}", env!("CARGO_PKG_VERSION")),
        gaze_source: GazeSource::Scripted,
        stereo: true,
    };
    ws.send(text(&hello)).await.map_err(|e| TeleopError::Network(e.to_string()))?;
    let mut brain = Brain::new(config, on_saved);
    let mut pending: Option<(u32, usize)> = None; // (frame id, left bytes) awaiting its right eye
    let net = |e: tokio_tungstenite::tungstenite::Error| TeleopError::Network(e.to_string());
    loop {
        let next = tokio::time::timeout(config.idle_timeout, ws.next()).await.map_err(|_| {
            TeleopError::Network(format!("nothing from the server for {:?}", config.idle_timeout))
        })?;
        let Some(message) = next else { break };
        match message.map_err(net)? {
            Message::Text(t) => {
                let message: ServerMessage = serde_json::from_str(t.as_str())
                    .map_err(|e| TeleopError::Network(format!("unexpected server message {t}: {e}")))?;
                match brain.message(message)? {
                    Reaction::Nothing => {}
                    Reaction::Send(action) => {
                        ws.send(text(&ClientMessage::Command { action })).await.map_err(net)?
                    }
                    Reaction::Stop => break,
                }
            }
            Message::Binary(b) => {
                let (id, eye, jpeg) = decode_frame(&b).map_err(|e| TeleopError::Network(e.to_string()))?;
                // Reply once both eyes of a frame are in.
                let both = match (eye, pending) {
                    (Eye::Left, _) => {
                        pending = Some((id, jpeg.len()));
                        None
                    }
                    (Eye::Right, Some((p, left))) if p == id => Some(left + jpeg.len()),
                    (Eye::Right, _) => None,
                };
                let Some(bytes) = both else { continue };
                pending = None;
                if let Some(control) = brain.frame(id, bytes)? {
                    ws.send(text(&ClientMessage::Control(Box::new(control)))).await.map_err(net)?;
                }
            }
            Message::Close(_) => break,
            _ => {}
        }
    }
    let _ = ws.close(None).await;
    Ok(brain.finish())
}

/// A control message with every pose at the identity (for tests and examples).
pub fn idle_control(engaged: bool, displayed: Option<u32>) -> Control {
    let hand =
        Controller { pose: Pose::IDENTITY, trigger: 0.0, grip: 0.0, thumbstick: [0.0; 2], buttons: vec![] };
    Control {
        engaged,
        head: Pose::IDENTITY,
        left: hand.clone(),
        right: hand,
        gaze: Gaze::default(),
        displayed: Displayed { left: displayed, right: displayed },
        t_ms: None,
    }
}

/// The scripted bot records `episodes` episodes of `task` through a lockstep server on a free
/// loopback port into `out` (the teleoperation path without a browser: `fovea demo`'s look at
/// it). `on_saved` gets each saved episode's index and round trips; an error when fewer were
/// saved.
pub fn record_through_server(
    task: Task,
    out: &std::path::Path,
    episodes: u64,
    on_saved: impl FnMut(u64, &LatencyStats),
) -> Result<BotSummary, TeleopError> {
    use crate::server::{ServeConfig, Server};
    use crate::session::SessionConfig;
    let mut session = SessionConfig::new(out.to_path_buf());
    session.task = task;
    session.max_steps = Some(1500);
    let server = Server::start(ServeConfig {
        session,
        addr: std::net::SocketAddr::from(([127, 0, 0, 1], 0)),
        token: None,
        fps: 25.0,
        lockstep: true,
        stop_after_episodes: Some(episodes),
        webrtc: None,
    })?;
    let port = server.addr().port();
    let summary = run_bot(&BotConfig::new("127.0.0.1", port, episodes), on_saved)?;
    server.wait()?;
    if summary.saved < episodes {
        return Err(TeleopError::Config(format!(
            "the bot saved only {} of {episodes} episodes",
            summary.saved
        )));
    }
    Ok(summary)
}
