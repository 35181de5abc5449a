//! Errors of the policy crate.

use std::path::PathBuf;

/// What can go wrong building, training, saving or running a policy.
#[derive(Debug, thiserror::Error)]
pub enum PolicyError {
    /// A configuration value the network cannot be built with.
    #[error("config field `{field}`: expected {expected}, found {value}")]
    Config {
        /// Field name.
        field: String,
        /// What it held.
        value: String,
        /// What it must be.
        expected: String,
    },
    /// A file that is missing, unreadable or not what it should be.
    #[error("{}: {message}", path.display())]
    File {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        message: String,
    },
    /// Inputs that do not fit the model (dimensions, missing features).
    #[error("{0}")]
    Input(String),
    /// From libtorch.
    #[error("libtorch: {0}")]
    Torch(#[from] tch::TchError),
    /// From the dataset layer.
    #[error(transparent)]
    Data(#[from] demospeedup_data::DataError),
    /// From the core (plans).
    #[error(transparent)]
    Core(#[from] demospeedup_core::CoreError),
}

impl PolicyError {
    pub(crate) fn file(path: impl Into<PathBuf>, message: impl std::fmt::Display) -> Self {
        Self::File {
            path: path.into(),
            message: message.to_string(),
        }
    }
}
