//! The core's one error type: every message says what was expected and what was found.

use thiserror::Error;

/// Errors of the method core.
#[derive(Debug, Error)]
pub enum CoreError {
    /// Array sizes that do not fit together.
    #[error("shape mismatch: {0}")]
    Shape(String),
    /// A NaN or infinity where a number is required.
    #[error("non-finite value: {0}")]
    NonFinite(String),
    /// A parameter outside its valid range.
    #[error("invalid setting: {0}")]
    Config(String),
}
