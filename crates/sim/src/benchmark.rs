//! Named benchmark settings: how the simulated robot moves and perceives, beyond the task itself.
//!
//! The tasks' rewards, budgets and assets never change; a setting only adds what a real robot has
//! and the idealised simulator lacks:
//! - **actuation**: the servos' position set-points follow the command through a first-order lag
//!   (a position servo's finite bandwidth) and, optionally, at a limited speed (a Dynamixel's
//!   profile velocity), per arm joint and for the gripper, updated every physics step;
//! - **perception**: the object pose the policy observes is a few control steps old, biased per
//!   episode (calibration) and noisy per step (pose estimation), as a camera pipeline delivers it.
//!
//! `standard` is the idealised simulator every earlier result used (exact, instant pose;
//! set-points jump to the command), bit for bit. Which setting is discriminative, and why, is
//! measured by `demospeedup speed-test` (BENCHMARKS.md).

use serde::{Deserialize, Serialize};

/// A named setting (`--benchmark NAME`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Benchmark {
    /// The idealised simulator: exact, instant object pose; set-points jump to the command.
    Standard,
    /// The arms' servos track their set-points through a first-order lag of 0.1 s (a position
    /// servo's finite bandwidth): rushed precision motions arrive late, free-air motions do not
    /// matter.
    ServoLag,
    /// `servo-lag` plus a perceived object pose: 3 steps (60 ms) old, biased per episode
    /// (σ 3 mm) and noisy per step (σ 2 mm).
    Realistic,
}

/// `--benchmark` values.
pub const BENCHMARKS: [&str; 3] = ["standard", "servo-lag", "realistic"];

impl Benchmark {
    /// What the setting changes.
    pub fn dynamics(self) -> Dynamics {
        match self {
            Benchmark::Standard => Dynamics::default(),
            Benchmark::ServoLag => Dynamics {
                arm_lag_s: Some(0.1),
                ..Dynamics::default()
            },
            Benchmark::Realistic => Dynamics {
                pose_noise_m: 0.002,
                pose_bias_m: 0.003,
                pose_latency_steps: 3,
                ..Benchmark::ServoLag.dynamics()
            },
        }
    }
}

/// Actuation and perception beyond the idealised simulator (all off by default).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Dynamics {
    /// Arm joints: the set-point moves toward the command at most this fast (rad/s).
    pub arm_velocity: Option<f64>,
    /// Arm joints: the set-point follows the command through a first-order lag with this time
    /// constant (s): a servo's finite bandwidth, so a fast command is tracked late by v·τ.
    pub arm_lag_s: Option<f64>,
    /// Gripper: first-order lag of the finger set-point (s).
    pub gripper_lag_s: Option<f64>,
    /// Gripper: the set-point moves at most this fast (normalised opening per second: 1 = fully
    /// open to closed in one second).
    pub gripper_velocity: Option<f64>,
    /// Per-step Gaussian noise σ on each observed object position coordinate (m).
    pub pose_noise_m: f64,
    /// Per-episode Gaussian bias σ on each observed object position coordinate (m).
    pub pose_bias_m: f64,
    /// The observed object pose is this many control steps old.
    pub pose_latency_steps: usize,
}

impl Dynamics {
    /// Whether the set-points are rate limited.
    pub fn limits_actuation(&self) -> bool {
        self.arm_velocity.is_some()
            || self.gripper_velocity.is_some()
            || self.arm_lag_s.is_some()
            || self.gripper_lag_s.is_some()
    }
    /// Whether the observed object pose differs from the true one.
    pub fn perturbs_perception(&self) -> bool {
        self.pose_noise_m > 0.0 || self.pose_bias_m > 0.0 || self.pose_latency_steps > 0
    }
    /// Checks the values (finite, positive limits, non-negative noise).
    pub fn validate(&self) -> Result<(), String> {
        for (name, v) in [
            ("arm_velocity", self.arm_velocity),
            ("gripper_velocity", self.gripper_velocity),
            ("arm_lag_s", self.arm_lag_s),
            ("gripper_lag_s", self.gripper_lag_s),
        ] {
            if let Some(v) = v {
                if !(v.is_finite() && v > 0.0) {
                    return Err(format!("{name}: expected a positive speed, found {v}"));
                }
            }
        }
        for (name, v) in [
            ("pose_noise_m", self.pose_noise_m),
            ("pose_bias_m", self.pose_bias_m),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{name}: expected a finite value ≥ 0, found {v}"));
            }
        }
        if self.pose_latency_steps > 50 {
            return Err(format!(
                "pose_latency_steps: expected at most 50 (1 s), found {}",
                self.pose_latency_steps
            ));
        }
        Ok(())
    }
}
