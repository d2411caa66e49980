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
    #[error("unknown task variant '{given}'; known task variants: {known}")]
    UnknownVariant {
        /// What the user asked for.
        given: String,
        /// The valid names, comma-separated.
        known: String,
    },
    /// A variant the task does not have (color-cubes has no adverse object).
    #[error("{task} has no '{variant}' variant (the original has none); its variants: {known}")]
    VariantNotInTask {
        /// The task.
        task: &'static str,
        /// The variant asked for, by name.
        variant: &'static str,
        /// The task's variants, comma-separated.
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
    #[error("{action} {path}: {source}{}", free_space_note(*.free_bytes))]
    Io {
        /// What was being done ("writing", "reading").
        action: &'static str,
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
        /// Bytes left on the file system of `path` when a write failed for want of space.
        free_bytes: Option<u64>,
    },
}

fn free_space_note(free: Option<u64>) -> String {
    free.map_or(String::new(), |b| {
        format!(" ({:.1} MiB free on that file system: free space or write elsewhere)", b as f64 / 1048576.0)
    })
}

impl SimError {
    /// Wraps an I/O error with the file it concerns (and, when the disk is full, the space left).
    pub fn io(action: &'static str, path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        let path = path.into();
        let full =
            source.kind() == std::io::ErrorKind::StorageFull || source.raw_os_error() == Some(libc::ENOSPC);
        let free_bytes = if full { free_bytes(&path) } else { None };
        SimError::Io { action, path, source, free_bytes }
    }
}

/// Bytes available to unprivileged writers on the file system holding `path` (or its nearest
/// existing ancestor), when the system says.
pub fn free_bytes(path: &std::path::Path) -> Option<u64> {
    use std::os::unix::ffi::OsStrExt;
    let existing = path.ancestors().find(|p| p.exists())?;
    let c = std::ffi::CString::new(existing.as_os_str().as_bytes()).ok()?;
    let mut s: libc::statvfs = unsafe { std::mem::zeroed() };
    // SAFETY: `c` is a valid NUL-terminated path and `s` a writable statvfs.
    (unsafe { libc::statvfs(c.as_ptr(), &mut s) } == 0).then(|| s.f_bavail as u64 * s.f_frsize as u64)
}
