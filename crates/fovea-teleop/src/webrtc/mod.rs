//! The WebRTC link of the original (paper §3.1, shared/AV-ALOHA.md §10; the design in
//! docs/research/webrtc-link.md): the stereo camera as two VP8 tracks whose frames carry their
//! frame id in a 4-byte trailer, the headset's JSON on a `control` data channel.
//!
//! - [`vp8`]: the codec (libvpx), RGB → I420;
//! - [`rtp_vp8`]: frames into RTP payloads (RFC 7741) with the frame-id trailer, and back;
//! - [`headset`]: the headset app's control-channel JSON, and its mapping onto fovea's controls;
//! - [`peer`]: the robot's side of one connection (str0m, Sans-IO): offer, answer, media, channel;
//! - [`link`]: that connection on a UDP socket, in a thread of its own, with the encoders;
//! - [`stun`]: the media socket's public address, for `--stun`;
//! - [`firestore`]: the original's signalling through a Firestore document, for `--firestore`;
//! - [`signal`]: the offer and answer over fovea's HTTP server (`GET /webrtc/offer`,
//!   `POST /webrtc/answer`).
//!
//! The headset's side, as the original app speaks it, is the bot's (`bot/webrtc_client.rs`).

pub mod firestore;
pub mod headset;
pub mod link;
pub mod peer;
pub mod rtp_vp8;
pub mod signal;
pub mod stun;
pub mod vp8;
