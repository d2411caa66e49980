//! Errors of the simulation crate. Each message says what was wrong and what to do.

use std::path::PathBuf;

/// Everything that can go wrong in `fovea-sim`.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// A task name that is not known.
    #[error("unknown task '{given}'; known tasks: {known}")]
    UnknownTask {
        /// What the user asked for.
        given: String,
        /// The valid names, comma-separated.
        known: String,
    },
    /// A variant name that is not known.
    #[error("unknown variant '{given}'; known variants: {known}")]
    UnknownVariant {
        /// What the user asked for.
        given: String,
        /// The valid names, comma-separated.
        known: String,
    },
    /// A camera name that is not known.
    #[error("unknown camera '{given}'; known cameras: {known} (or 'all')")]
    UnknownCamera {
        /// What the user asked for.
        given: String,
        /// The valid names, comma-separated.
        known: String,
    },
    /// An action of the wrong length.
    #[error("action has {got} values but the robot has {expected} actuators (SPEC §2 order: left arm 6, left gripper, right arm 6, right gripper, camera arm 7)")]
    ActionLength {
        /// The required length (21).
        expected: usize,
        /// The length given.
        got: usize,
    },
    /// NaN or infinity in an action: never clamped silently.
    #[error("action[{index}] ({actuator}) is {value}: actions must be finite numbers")]
    NonFiniteAction {
        /// Position in the action vector.
        index: usize,
        /// Name of the actuator at that position.
        actuator: &'static str,
        /// The offending value.
        value: f32,
    },
    /// A required asset file or folder does not exist.
    #[error("{what} not found at {path}: run scripts/setup.sh (it installs the MuJoCo library and the robot meshes)")]
    AssetsMissing {
        /// Which asset.
        what: &'static str,
        /// Where it was looked for.
        path: PathBuf,
    },
    /// MuJoCo rejected the assembled model.
    #[error("MuJoCo could not load the {scene} scene: {message}")]
    ModelLoad {
        /// The scene that failed (the task's, or the IK's copy).
        scene: String,
        /// MuJoCo's message.
        message: String,
    },
    /// The OpenGL renderer failed.
    #[error("rendering failed: {0} (headless rendering needs EGL: run scripts/setup.sh, which installs libegl1 and Mesa)")]
    Render(String),
    /// A configuration value out of range.
    #[error("invalid configuration: {0}")]
    InvalidConfig(String),
    /// The environment was used before `reset`.
    #[error("the environment has not been reset: call reset(seed, variant) first")]
    NotReset,
    /// A file could not be written or read.
    #[error("{action} {path}: {source}")]
    Io {
        /// What was being done ("writing", "reading").
        action: &'static str,
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
}

impl SimError {
    /// Wraps an I/O error with the file it concerns.
    pub(crate) fn io(action: &'static str, path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        SimError::Io { action, path: path.into(), source }
    }
}
