//! Errors of the simulator crate.

use std::path::PathBuf;

use thiserror::Error;

/// What can go wrong loading or running a task.
#[derive(Debug, Error)]
pub enum SimError {
    /// The task XML (or an asset it includes) could not be loaded.
    #[error(
        "{path}: cannot load the MuJoCo model: {detail} (scripts/setup.sh fetches the assets)"
    )]
    Model {
        /// The XML.
        path: PathBuf,
        /// MuJoCo's message.
        detail: String,
    },
    /// A named element the task needs is not in the model.
    #[error("{path}: the model has no {kind} named `{name}`")]
    Missing {
        /// The XML.
        path: PathBuf,
        /// geom, joint, …
        kind: &'static str,
        /// Its name.
        name: String,
    },
    /// Offscreen rendering failed (EGL missing, context lost, …).
    #[error("rendering: {0}")]
    Render(String),
    /// Wrong input size or value.
    #[error("invalid input: {0}")]
    Input(String),
}
