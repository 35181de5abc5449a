//! One error type for all formats; the message names the file, the field, what was expected and
//! what was found.

use std::fmt::Display;
use std::path::{Path, PathBuf};

use thiserror::Error;

/// A dataset could not be read or written.
#[derive(Debug, Error)]
pub enum DataError {
    /// The content is not what the format requires.
    #[error("{file}: field `{field}`: expected {expected}, found {found}")]
    Invalid {
        /// The file (or folder) at fault.
        file: PathBuf,
        /// The key, column or attribute.
        field: String,
        /// What the format requires.
        expected: String,
        /// What is there.
        found: String,
    },
    /// The operating system refused. The cause is part of the message, not a separate source,
    /// so a chain printed with `{:#}` says it once.
    #[error("{file}: {cause}")]
    Io {
        /// The path.
        file: PathBuf,
        /// The cause.
        cause: std::io::Error,
    },
    /// The file is not readable as HDF5 / Parquet / JSON (truncated or corrupt).
    #[error("{file}: {what} (truncated or corrupt?): {detail}")]
    Corrupt {
        /// The path.
        file: PathBuf,
        /// What was being read.
        what: String,
        /// The library's message.
        detail: String,
    },
    /// A feature that exists in the dataset but that this version cannot provide yet.
    #[error("{file}: {what} is not supported yet: {detail}")]
    Unsupported {
        /// The path.
        file: PathBuf,
        /// The feature.
        what: String,
        /// Why, and what to do instead.
        detail: String,
    },
}

impl DataError {
    /// A content error.
    pub fn invalid(
        file: &Path,
        field: impl Into<String>,
        expected: impl Display,
        found: impl Display,
    ) -> Self {
        DataError::Invalid {
            file: file.to_path_buf(),
            field: field.into(),
            expected: expected.to_string(),
            found: found.to_string(),
        }
    }
    /// An I/O error.
    pub fn io(file: &Path, source: std::io::Error) -> Self {
        DataError::Io {
            file: file.to_path_buf(),
            cause: source,
        }
    }
    /// A library error while parsing.
    pub fn corrupt(file: &Path, what: impl Into<String>, detail: impl Display) -> Self {
        DataError::Corrupt {
            file: file.to_path_buf(),
            what: what.into(),
            detail: detail.to_string(),
        }
    }
    /// The same content error reported under another field name (e.g. its full HDF5 path).
    pub(crate) fn with_field(self, field: &str) -> Self {
        match self {
            DataError::Invalid {
                file,
                expected,
                found,
                ..
            } => DataError::Invalid {
                file,
                field: field.into(),
                expected,
                found,
            },
            other => other,
        }
    }
    /// Not supported yet.
    pub fn unsupported(file: &Path, what: impl Into<String>, detail: impl Into<String>) -> Self {
        DataError::Unsupported {
            file: file.to_path_buf(),
            what: what.into(),
            detail: detail.into(),
        }
    }
}
