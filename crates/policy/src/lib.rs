//! Neural policies on libtorch (`tch`) for DemoSpeedup: ACT as the proxy whose samples give the
//! entropy, and as the fast policy trained on the plan.
//!
//! - [`act`]: configuration, network (LeRobot's parameter names), deployment (temporal ensembling
//!   or chunk execution) behind the core's `Policy` trait;
//! - [`normalize`]: mean/std normalisation from dataset statistics, saved with the run;
//! - [`train`]: seeded split, batches (recorded or planned chunks), AdamW, checkpoints, resume;
//! - [`sample`]: batched N-sample prediction from the CVAE prior, for labelling;
//! - [`checkpoint`]: safetensors in and out, with name and shape checks;
//! - [`run`]: the run directory of a trained policy.
#![deny(missing_docs)]

pub mod act;
pub mod checkpoint;
pub mod error;
pub mod nn;
pub mod normalize;
pub mod resnet;
pub mod run;
pub mod sample;
pub mod train;

pub use error::PolicyError;
