//! # demospeedup-sim — the ALOHA bimanual tasks on MuJoCo
//!
//! `transfer_cube` and `insertion` as ACT / gym-aloha define them (`shared/reference/mujoco.md`):
//! 50 Hz control with 10 physics substeps in dm_control's order, 14-D joint-position actions with
//! the gripper mapping, qpos/qvel observations with normalised grippers, object poses as
//! `env_state`, contact rewards 0–4 (success at 4), the objects' randomisation ranges and the
//! reset pose; `high_gain_gripper` loads the finger-kp-400 variant DemoSpeedup evaluates
//! accelerated policies with. Only this crate (and the binary) link MuJoCo.
#![deny(missing_docs)]

pub mod benchmark;
pub mod demos;
mod env;
mod error;
pub mod ik;
pub mod render;
pub mod rollout;
pub mod scripted;
mod task;

pub use benchmark::{Benchmark, Dynamics, BENCHMARKS};
pub use demos::{record, record_many, render_demo, Demo, Demonstrator, HumanStyle, Style};
pub use env::{
    unnormalize_gripper, AlohaEnv, AlohaModel, EnvConfig, Observation, Step, CONTROL_DT,
    START_ACTION, SUBSTEPS,
};
pub use error::SimError;
pub use rollout::{
    contact_changes, evaluate, metrics, object_poses, EpisodeResult, EvalMetrics, ReplayPolicy,
};
pub use scripted::Heading;
pub use task::{sample_object_pose, Task};
