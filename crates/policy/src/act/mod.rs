//! ACT: configuration ([`config`]), network ([`model`]) and deployment ([`policy`]).

pub mod config;
pub mod model;
pub mod policy;

pub use crate::execution::{ensemble_weights, Execution, TemporalEnsembler};
pub use config::{ActConfig, ActSpec, Activation, Preset};
pub use model::{Act, ActLoss, ActOutput};
pub use policy::ActPolicy;
