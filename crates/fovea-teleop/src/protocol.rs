//! The teleoperation wire protocol, version [`PROTOCOL_VERSION`] (documented for client authors
//! in `docs/teleop-protocol.md`; this module is its source of truth).
//!
//! One WebSocket per operator. Server → client: binary *frame* messages (a stereo image, one
//! eye per message, see [`encode_frame`]) at 25 Hz and JSON text messages ([`ServerMessage`]).
//! Client → server: JSON text messages only ([`ClientMessage`]), at most
//! [`MAX_CLIENT_MESSAGE_BYTES`] each.
//!
//! Frames of the client (poses): the WebXR / OpenXR tracking convention — right-handed, metres,
//! +x right, +y up, −z forward; quaternions `[x, y, z, w]`. Gaze: pixels of the received image,
//! origin at its top-left corner, x right, y down.

use serde::{Deserialize, Serialize};

/// Version of this protocol; a client's `hello` must carry it.
pub const PROTOCOL_VERSION: u32 = 1;

/// Largest client message accepted, bytes. A control message is ~1 KiB.
pub const MAX_CLIENT_MESSAGE_BYTES: usize = 16 * 1024;

/// Bytes before the JPEG in a binary frame message: frame id (u32 big-endian) + eye (u8).
pub const FRAME_HEADER_BYTES: usize = 5;

/// `?token=…` when there is a token: how a client presents it (page, WebSocket, signalling).
pub fn token_query(token: Option<&str>) -> String {
    token.map(|t| format!("?token={t}")).unwrap_or_default()
}

/// The WebSocket of the server at `server` (`HOST:PORT`): `ws://HOST:PORT/ws`, with the token.
pub fn ws_url(server: &str, token: Option<&str>) -> String {
    format!("ws://{server}/ws{}", token_query(token))
}

/// Which eye an image or a gaze point belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Eye {
    /// The left stereo camera (`zed_cam_left`); the one the policy sees.
    Left = 0,
    /// The right stereo camera (`zed_cam_right`).
    Right = 1,
}

/// A binary frame message: `[frame id: u32 BE][eye: u8][JPEG bytes]`.
pub fn encode_frame(frame_id: u32, eye: Eye, jpeg: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(FRAME_HEADER_BYTES + jpeg.len());
    out.extend_from_slice(&frame_id.to_be_bytes());
    out.push(eye as u8);
    out.extend_from_slice(jpeg);
    out
}

/// Splits a binary frame message into (frame id, eye, JPEG bytes).
pub fn decode_frame(bytes: &[u8]) -> Result<(u32, Eye, &[u8]), ProtocolError> {
    if bytes.len() < FRAME_HEADER_BYTES {
        return Err(ProtocolError::Malformed(format!(
            "a frame message has a {FRAME_HEADER_BYTES}-byte header; got {} bytes",
            bytes.len()
        )));
    }
    let id = u32::from_be_bytes([bytes[0], bytes[1], bytes[2], bytes[3]]);
    let eye = match bytes[4] {
        0 => Eye::Left,
        1 => Eye::Right,
        e => return Err(ProtocolError::Malformed(format!("eye byte must be 0 or 1, got {e}"))),
    };
    Ok((id, eye, &bytes[FRAME_HEADER_BYTES..]))
}

/// A pose in the client's tracking frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Metres.
    pub position: [f64; 3],
    /// Unit quaternion `[x, y, z, w]`.
    pub orientation: [f64; 4],
}

impl Pose {
    /// The pose at the origin, unrotated.
    pub const IDENTITY: Pose = Pose { position: [0.0; 3], orientation: [0.0, 0.0, 0.0, 1.0] };
}

/// One hand controller.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Controller {
    /// Grip pose.
    pub pose: Pose,
    /// Trigger 0..=1; the gripper closes as it is pulled (gripper = 1 − trigger).
    #[serde(default)]
    pub trigger: f64,
    /// Grip / squeeze 0..=1 (clients may use it as the engage control).
    #[serde(default)]
    pub grip: f64,
    /// Thumbstick (x right, y up), each −1..=1.
    #[serde(default)]
    pub thumbstick: [f64; 2],
    /// Further buttons, pressed or not, in the client's gamepad order.
    #[serde(default)]
    pub buttons: Vec<bool>,
}

/// Gaze of both eyes in pixels of the displayed images (absent: not known for that eye).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Gaze {
    /// Left eye, `[x, y]` pixels of the left image.
    pub left: Option<[f64; 2]>,
    /// Right eye, `[x, y]` pixels of the right image.
    pub right: Option<[f64; 2]>,
}

/// Id of the last frame each eye displayed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Displayed {
    /// Left eye.
    pub left: Option<u32>,
    /// Right eye (mono clients leave it out).
    pub right: Option<u32>,
}

/// The link between the robot and an operator's client.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Transport {
    /// fovea's protocol: JSON text and JPEG frames on a WebSocket (this file).
    #[default]
    WebSocket,
    /// The original headset app's: two VP8 tracks with frame-id trailers and the `control`
    /// data channel (crate::webrtc).
    WebRtc,
}

impl Transport {
    /// Every transport, in `--help` order.
    pub const ALL: [Transport; 2] = [Transport::WebSocket, Transport::WebRtc];

    /// Its name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Transport::WebSocket => "websocket",
            Transport::WebRtc => "webrtc",
        }
    }
}

impl std::str::FromStr for Transport {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Transport::ALL
            .into_iter()
            .find(|t| t.name() == s)
            .ok_or_else(|| format!("unknown transport '{s}': use websocket or webrtc"))
    }
}

/// Where a client's gaze comes from; stored with each episode.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum GazeSource {
    /// A headset's eye tracker (a native app with `XR_EXT_eye_gaze_interaction`, say).
    EyeTracking,
    /// The head's forward ray: the image centre (WebXR without eye tracking).
    HeadRay,
    /// The desktop mouse pointer.
    Mouse,
    /// The scripted expert's synthetic gaze (the bot client).
    Scripted,
}

/// The control state, sent about 20–25 Hz (the desktop page and the bot send one per
/// displayed frame).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Control {
    /// The operator holds the engage control: the robot follows and the episode records.
    /// Poses are applied relative to where they were when it became true.
    pub engaged: bool,
    /// Head pose (moves the camera arm).
    pub head: Pose,
    /// Left controller (left gripper arm).
    pub left: Controller,
    /// Right controller (right gripper arm).
    pub right: Controller,
    /// Gaze while `displayed` was shown.
    #[serde(default)]
    pub gaze: Gaze,
    /// The frames on display when this message was sent.
    pub displayed: Displayed,
    /// Client clock, milliseconds (echoed in nothing; for the client's own logs).
    #[serde(default)]
    pub t_ms: Option<f64>,
}

/// An episode-level request.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Command {
    /// Keep the episode (refused unless it reached the task's highest reward or the server keeps failures).
    Save,
    /// Drop the episode and start the next one.
    Redo,
}

/// Client → server messages.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum ClientMessage {
    /// The first message of a connection.
    Hello {
        /// Must be [`PROTOCOL_VERSION`].
        protocol: u32,
        /// Free text naming the client (stored with each episode).
        client: String,
        /// Where the gaze points come from.
        gaze_source: GazeSource,
        /// Views shown: true for both eyes, false for the left image only.
        #[serde(default = "default_true")]
        stereo: bool,
    },
    /// The control state.
    Control(Box<Control>),
    /// Save or redo the episode.
    Command {
        /// What to do.
        action: Command,
    },
}

fn default_true() -> bool {
    true
}

/// Image settings announced in the welcome.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ImageInfo {
    /// Pixels.
    pub width: u32,
    /// Pixels.
    pub height: u32,
}

/// The server's state of the episode.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EpisodeState {
    /// Waiting for the operator to engage; nothing is recorded.
    Waiting,
    /// Engaged: the simulation runs and every frame is recorded.
    Running,
    /// Disengaged mid-episode: the simulation holds; engaging again re-anchors the poses.
    Paused,
    /// The task's highest reward reached, or the step budget spent: save or redo.
    Done,
}

/// A pose in the robot's world frame (z up, metres; quaternion `[w, x, y, z]`, MuJoCo's order).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct WorldPose {
    /// Metres.
    pub position: [f64; 3],
    /// `[w, x, y, z]`.
    pub orientation: [f64; 4],
}

/// End-effector poses sent back to the client.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct EndEffectors {
    /// Left gripper TCP.
    pub left: WorldPose,
    /// Right gripper TCP.
    pub right: WorldPose,
    /// Stereo camera optical centre.
    pub camera: WorldPose,
}

/// Frame-id round trip: server send → a control message naming the frame as displayed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LatencyStats {
    /// Round trips measured.
    pub count: usize,
    /// Milliseconds.
    pub mean_ms: f64,
    /// 95th percentile, milliseconds.
    pub p95_ms: f64,
    /// Milliseconds.
    pub max_ms: f64,
}

/// The periodic status (about 10 Hz).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Feedback {
    /// Episode state.
    pub state: EpisodeState,
    /// One line for the operator.
    pub status: String,
    /// Index the episode will get in the dataset.
    pub episode_index: u64,
    /// Its reset seed.
    pub seed: u64,
    /// Env steps so far (25 Hz).
    pub step: u32,
    /// Step budget.
    pub max_steps: u32,
    /// Reward stage now, 0 to the task's highest (the welcome's `max_reward`).
    pub reward: u8,
    /// Highest reward stage so far.
    pub max_reward: u8,
    /// Frames recorded in this episode.
    pub recorded_frames: usize,
    /// Episodes saved by this server.
    pub saved_episodes: u64,
    /// An eye is more than [`crate::session::MAX_FRAMES_BEHIND`] frames behind the stream, or
    /// the eyes show different frames.
    pub out_of_sync_left: bool,
    /// As `out_of_sync_left`, for the right eye.
    pub out_of_sync_right: bool,
    /// Round trips over the last 100 frames.
    pub latency: LatencyStats,
    /// Where the arms are now.
    pub end_effectors: EndEffectors,
    /// Messages of this connection that were rejected.
    pub rejected_messages: u64,
    /// The robot's joint state now (the datasets' `observation.state` layout), so that a
    /// scripted client can re-plan from where the robot really is (absent from older servers).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub joint_state: Vec<f32>,
    /// The task's environment state now (`observation.environment_state`: object poses).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub environment_state: Vec<f32>,
}

/// What a `welcome` without `max_reward` means: the servers before it served thread-needle only.
fn thread_needle_max_reward() -> u8 {
    fovea_sim::Task::THREAD_NEEDLE.max_reward()
}

/// Server → client text messages.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum ServerMessage {
    /// Reply to `hello`.
    Welcome {
        /// [`PROTOCOL_VERSION`].
        protocol: u32,
        /// Task name.
        task: String,
        /// The task's highest reward stage: reaching it is success (5 for thread-needle, 4 or
        /// 3 for the others). Absent from servers before it was sent: thread-needle's 5.
        #[serde(default = "thread_needle_max_reward")]
        max_reward: u8,
        /// Size of every image.
        image: ImageInfo,
        /// Frame rate, Hz.
        fps: f64,
        /// True when the server steps once per acknowledged frame instead of at a fixed rate.
        lockstep: bool,
        /// Failed episodes can be saved too.
        keep_failed: bool,
    },
    /// A new episode began (after the welcome, and after each save or redo).
    Episode {
        /// Index it will get in the dataset.
        index: u64,
        /// Reset seed (a client may reset its own copy of the scene with it).
        seed: u64,
        /// Task variant.
        variant: String,
        /// Step budget.
        max_steps: u32,
    },
    /// Status.
    Feedback(Box<Feedback>),
    /// An episode was written to the dataset.
    Saved {
        /// Its index in the dataset.
        episode_index: u64,
        /// Frames written.
        frames: usize,
        /// Reached the task's highest reward.
        success: bool,
        /// Round trips over the episode.
        latency: LatencyStats,
    },
    /// A request was refused or a message rejected; the connection stays open unless said.
    Error {
        /// Machine-readable reason: `malformed`, `too_large`, `binary`, `protocol`, `hello`,
        /// `busy`, `not_done`, `no_gaze`, `internal`.
        code: String,
        /// What happened and what to do.
        message: String,
    },
}

/// Why a client message was rejected.
#[derive(Debug, PartialEq, thiserror::Error)]
pub enum ProtocolError {
    /// Not valid JSON for any message, or a value out of range.
    #[error("{0}")]
    Malformed(String),
    /// Over [`MAX_CLIENT_MESSAGE_BYTES`].
    #[error("message of {0} bytes is over the limit of {MAX_CLIENT_MESSAGE_BYTES} bytes")]
    TooLarge(usize),
}

impl ProtocolError {
    /// The `code` of the error message sent back.
    pub fn code(&self) -> &'static str {
        match self {
            ProtocolError::Malformed(_) => "malformed",
            ProtocolError::TooLarge(_) => "too_large",
        }
    }
}

/// Parses and checks one client text message.
pub fn parse_client_message(text: &str) -> Result<ClientMessage, ProtocolError> {
    if text.len() > MAX_CLIENT_MESSAGE_BYTES {
        return Err(ProtocolError::TooLarge(text.len()));
    }
    let message: ClientMessage = serde_json::from_str(text)
        .map_err(|e| ProtocolError::Malformed(format!("not a protocol-{PROTOCOL_VERSION} message: {e}")))?;
    if let ClientMessage::Control(c) = &message {
        check_control(c)?;
    }
    Ok(message)
}

fn check_pose(what: &str, p: &Pose) -> Result<(), ProtocolError> {
    if p.position.iter().chain(&p.orientation).any(|v| !v.is_finite()) {
        return Err(ProtocolError::Malformed(format!("{what}: pose values must be finite numbers")));
    }
    if p.position.iter().any(|v| v.abs() > 100.0) {
        return Err(ProtocolError::Malformed(format!("{what}: position beyond 100 m")));
    }
    let n2: f64 = p.orientation.iter().map(|v| v * v).sum();
    if (n2.sqrt() - 1.0).abs() > 0.05 {
        return Err(ProtocolError::Malformed(format!(
            "{what}: orientation must be a unit quaternion [x, y, z, w] (norm {:.3})",
            n2.sqrt()
        )));
    }
    Ok(())
}

fn check_unit(what: &str, v: f64, lo: f64) -> Result<(), ProtocolError> {
    if !v.is_finite() || v < lo || v > 1.0 {
        return Err(ProtocolError::Malformed(format!("{what} must be in {lo}..=1, got {v}")));
    }
    Ok(())
}

/// Range checks of a control message: finite values, unit quaternions, triggers in 0..=1.
pub fn check_control(c: &Control) -> Result<(), ProtocolError> {
    check_pose("head", &c.head)?;
    for (name, hand) in [("left", &c.left), ("right", &c.right)] {
        check_pose(name, &hand.pose)?;
        check_unit(&format!("{name}.trigger"), hand.trigger, 0.0)?;
        check_unit(&format!("{name}.grip"), hand.grip, 0.0)?;
        for v in hand.thumbstick {
            check_unit(&format!("{name}.thumbstick"), v, -1.0)?;
        }
        if hand.buttons.len() > 32 {
            return Err(ProtocolError::Malformed(format!("{name}.buttons: at most 32")));
        }
    }
    for p in [c.gaze.left, c.gaze.right].into_iter().flatten() {
        if p.iter().any(|v| !v.is_finite() || v.abs() > 1e5) {
            return Err(ProtocolError::Malformed("gaze must be finite pixel coordinates".into()));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn control() -> Control {
        let hand = Controller {
            pose: Pose::IDENTITY,
            trigger: 0.25,
            grip: 1.0,
            thumbstick: [0.0, -1.0],
            buttons: vec![true],
        };
        Control {
            engaged: true,
            head: Pose { position: [0.0, 1.6, 0.0], orientation: [0.0, 0.0, 0.0, 1.0] },
            left: hand.clone(),
            right: hand,
            gaze: Gaze { left: Some([80.0, 180.0]), right: None },
            displayed: Displayed { left: Some(41), right: Some(41) },
            t_ms: Some(12.5),
        }
    }

    #[test]
    fn frame_header_is_big_endian_id_then_eye() {
        let bytes = encode_frame(0x0102_0304, Eye::Right, &[0xFF, 0xD8]);
        assert_eq!(bytes, vec![1, 2, 3, 4, 1, 0xFF, 0xD8]);
        assert_eq!(decode_frame(&bytes).unwrap(), (0x0102_0304, Eye::Right, &[0xFF, 0xD8][..]));
        assert!(decode_frame(&[0, 0, 0]).is_err());
        assert!(decode_frame(&[0, 0, 0, 0, 7]).is_err());
    }

    #[test]
    fn every_message_round_trips_through_json() {
        let messages = [
            ClientMessage::Hello {
                protocol: 1,
                client: "t".into(),
                gaze_source: GazeSource::HeadRay,
                stereo: false,
            },
            ClientMessage::Control(Box::new(control())),
            ClientMessage::Command { action: Command::Redo },
        ];
        for m in messages {
            let text = serde_json::to_string(&m).unwrap();
            assert_eq!(parse_client_message(&text).unwrap(), m, "{text}");
        }
        let text = r#"{"type":"command","action":"save"}"#;
        assert_eq!(parse_client_message(text).unwrap(), ClientMessage::Command { action: Command::Save });
        let hello = r#"{"type":"hello","protocol":1,"client":"x","gaze_source":"eye-tracking"}"#;
        assert!(matches!(parse_client_message(hello).unwrap(), ClientMessage::Hello { stereo: true, .. }));
    }

    #[test]
    fn bad_values_are_rejected_with_their_reason() {
        let mut c = control();
        c.left.trigger = 1.5;
        let err = parse_client_message(&serde_json::to_string(&ClientMessage::Control(Box::new(c))).unwrap());
        assert!(matches!(err, Err(ProtocolError::Malformed(m)) if m.contains("left.trigger")));
        let mut c = control();
        c.head.orientation = [0.0, 0.0, 0.0, 2.0];
        let err = parse_client_message(&serde_json::to_string(&ClientMessage::Control(Box::new(c))).unwrap());
        assert!(matches!(err, Err(ProtocolError::Malformed(m)) if m.contains("unit quaternion")));
        assert_eq!(parse_client_message(&" ".repeat(20_000)).unwrap_err().code(), "too_large");
        assert_eq!(parse_client_message("{\"type\":\"dance\"}").unwrap_err().code(), "malformed");
        // JSON has no NaN; an overflowing number is not finite either.
        let text = serde_json::to_string(&ClientMessage::Control(Box::new(control()))).unwrap();
        assert!(parse_client_message(&text).is_ok());
        assert!(parse_client_message(&text.replace("12.5", "1e999")).is_err());
    }
}
