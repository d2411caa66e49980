//! # fovea-teleop
//!
//! Human teleoperation with gaze (SPEC §3): a WebSocket server that streams the stereo camera
//! as JPEG frames tagged with frame ids, receives head and controller poses with the
//! operator's gaze, drives the simulation through inverse kinematics and records LeRobot
//! episodes with gaze synchronised by frame id.
//!
//! - [`protocol`]: the versioned wire protocol (also `docs/teleop-protocol.md`);
//! - [`mapping`]: client frame ↔ robot frame, poses relative to engage → joint targets;
//! - [`latency`]: the frame-id round trip;
//! - [`session`]: the episode state machine and the recording (no networking);
//! - [`server`]: axum + tokio, one operator at a time, the web pages of `web/`;
//! - [`bot`]: a scripted client that replays the scripted expert's poses and gaze, over the
//!   WebSocket or, as the headset app, over the WebRTC link;
//! - [`fuzz`]: a hostile client that floods the server (robustness checks);
//! - [`webrtc`]: the original's WebRTC link (VP8 tracks with frame-id trailers; in progress).
#![warn(missing_docs)]

pub mod bot;
pub mod fuzz;
pub mod jpeg;
pub mod latency;
pub mod mapping;
pub mod protocol;
pub mod server;
pub mod session;
pub mod webrtc;

/// Why teleoperation failed.
#[derive(Debug, thiserror::Error)]
pub enum TeleopError {
    /// The simulation failed.
    #[error(transparent)]
    Sim(#[from] fovea_sim::SimError),
    /// The dataset could not be written.
    #[error(transparent)]
    Dataset(#[from] fovea_data::format::DatasetError),
    /// Gaze could not be synchronised.
    #[error(transparent)]
    Gaze(#[from] fovea_data::gaze::GazeError),
    /// A file could not be read or written.
    #[error("{0}: {1}")]
    Io(String, #[source] std::io::Error),
    /// A setting or a request is not usable; the message says what to do.
    #[error("{0}")]
    Config(String),
    /// The network connection failed.
    #[error("connection: {0}")]
    Network(String),
    /// The video codec failed.
    #[error("{0}")]
    Codec(String),
}
