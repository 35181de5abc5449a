//! # demospeedup-core — the DemoSpeedup method, pure
//!
//! DemoSpeedup (Guo et al., CoRL 2025) accelerates imitation-learned policies by down-sampling
//! demonstrations more where a proxy policy is uncertain (casual phases) and less where it is
//! sure (precision phases). This crate is the method alone — no neural network, no simulator, no
//! file formats — so it builds in seconds and works on samples from any policy:
//!
//! 1. [`entropy`]: per-frame KDE entropy of the proxy's N sampled chunks, pooled over every chunk
//!    that covers the frame (paper Eq. 1–2; the official code's estimator as an option).
//! 2. [`outliers`]: a seeded Isolation Forest and the official neighbour replacement.
//! 3. [`hdbscan`]: HDBSCAN with an exact MST, following the reference Python package.
//! 4. [`segment`]: z-scores, clustering and the precision rule → one [`Phase`] per frame.
//! 5. [`plan`]: each frame's accelerated target chunk (Algorithm 1 and the official walks),
//!    geometric chunk sizing, and replicate-before-downsample.
//!
//! [`rates`] chooses r_low / r_high automatically (candidates, admission, the pick).
//!
//! [`tracking`] fits the arm's tracking lag on the demonstrations and leads accelerated targets
//! by it.
//!
//! [`awe`] is the AWE* waypoint baseline the comparison measures the method against.
//!
//! [`policy`] holds the interface the evaluation runner drives, shared by simulator and policies.
//!
//! Each stage takes plain data and returns plain data; the `demospeedup` binary writes them to
//! a run directory between stages.
#![deny(missing_docs)]

pub mod awe;
pub mod entropy;
mod error;
pub mod hdbscan;
pub mod outliers;
pub mod plan;
pub mod policy;
pub mod rates;
pub mod segment;
pub mod stats;
pub mod tracking;

pub use entropy::{
    entropy_curve, episode_entropy, Bandwidth, ChunkSamples, EntropyConfig, Estimator,
};
pub use error::CoreError;
pub use hdbscan::{hdbscan, HdbscanConfig};
pub use outliers::IsolationForestConfig;
pub use plan::walk_rates;
pub use plan::{
    plan_episode, replicate_before_downsample, AcceleratedEpisode, EpisodePlan, PlanConfig,
    PlanSummary, Walk,
};
pub use segment::{
    anticipate, closing_coverage, gripper_closings, guard_closings, segment, smooth, GripperCloses,
    Phase, PrecisionRule, SegmentConfig, Segmentation, Smoothing, MISSED_CLOSING,
};

/// Serde's `skip_serializing_if` for options that are off at their default (0 steps, a 0.0
/// weight), so files written before an option existed read and write as before.
pub fn is_default<T: Default + PartialEq>(v: &T) -> bool {
    *v == T::default()
}
