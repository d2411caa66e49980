//! # fovea-sim
//!
//! A deterministic, headless MuJoCo simulation of AV-ALOHA (two ViperX-300S gripper arms and a
//! 7-DoF arm carrying a stereo camera) that follows the original number for number
//! (docs/sim.md), with its tasks behind one seam ([`task::TaskDef`]) and their variants.
//!
//! ```no_run
//! use fovea_sim::{Env, EnvConfig, TaskVariant, Camera};
//! let mut env = Env::new(EnvConfig::policy().with_cameras(vec![Camera::ZedLeft]))?;
//! let first = env.reset(7, TaskVariant::Distractors)?;
//! let step = env.step(&first.state)?; // hold the current pose
//! assert!(step.reward <= 5);
//! # Ok::<(), fovea_sim::SimError>(())
//! ```
//!
//! ## Conventions
//! - World frame: z up, table top at z = 0; the camera arm stands at y < 0 and looks toward +y;
//!   the left gripper arm is at x < 0. Metres, radians, seconds.
//! - Quaternions are MuJoCo's (w, x, y, z).
//! - Actions and states are 21-D in the SPEC order (see [`robot`]); joint values in radians,
//!   gripper values normalised to 0..=1 (1 = open).
//! - Images are RGB, uint8, row-major, rows top-down (pixel (0, 0) is the top-left corner).
#![warn(missing_docs)]

pub mod bench;
pub mod camera;
pub mod env;
pub mod error;
pub mod expert;
pub mod gaze;
pub mod geometry;
pub mod ik;
pub mod image;
pub mod linalg;
pub mod mesh;
pub mod mjcf;
pub mod robot;
pub mod snapshot;
pub mod task;

pub use camera::Camera;
pub use env::{ControlRate, Env, EnvConfig, Observation, Step};
pub use error::SimError;
pub use image::Image;
pub use mjcf::{scene_version_mismatch, Integrator, SceneConfig, VisualProfile, SCENE_VERSION};
pub use task::{Layout, Task, TaskVariant};
