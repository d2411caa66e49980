//! # fovea-data
//!
//! Datasets of demonstrations with gaze, in the LeRobot format (codebase v3.0) that Python
//! LeRobot loads unchanged:
//! - [`collect`]: scripted collection (the expert with synthetic gaze, retries, shards);
//! - [`features`]: the feature names (`observation.state`, `left_eye`, …);
//! - [`gaze`]: the one synchronisation of gaze samples to recorded frames, shared by scripted
//!   collection and teleoperation;
//! - [`lerobot`]: the crash-safe writer (create or append, whole episodes only);
//! - [`merge`]: joining the datasets of a sharded collection into one;
//! - [`reader`]: opening, describing and validating datasets;
//! - [`recorder`]: the one recorder scripted collection and teleoperation write through (spec
//!   from the robot and the task, seed continuation);
//! - [`shard`]: part K of N of a seed list (job arrays);
//! - [`stats`]: per-feature statistics with exact aggregation across episodes;
//! - [`video`]: AV1 video features through ffmpeg;
//! - [`windows`]: training windows (history, action chunk, padding) and the uint8 frame cache.
#![warn(missing_docs)]

pub mod bench;
pub mod collect;
pub mod features;
pub mod format;
pub mod gaze;
pub mod lerobot;
pub mod merge;
pub mod reader;
pub mod recorder;
pub mod shard;
pub mod spool;
pub mod stats;
mod tables;
pub mod video;
pub mod windows;
