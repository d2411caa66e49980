//! The policy crate's errors.

use std::path::PathBuf;

/// Why a policy could not be built, named, saved or loaded.
#[derive(Debug, thiserror::Error)]
pub enum PolicyError {
    /// A name, size or setting that does not fit; the message says what would.
    #[error("{0}")]
    Config(String),
    /// A tensor file (weights, optimiser or EMA state) could not be read or written.
    #[error("{action} {path}")]
    Tensors {
        /// What was being done ("reading", "writing", "reading ResNet18 weights").
        action: &'static str,
        /// The file.
        path: PathBuf,
        /// libtorch's reason.
        #[source]
        source: tch::TchError,
    },
}

impl PolicyError {
    pub(crate) fn config(message: impl Into<String>) -> Self {
        PolicyError::Config(message.into())
    }
}
