//! Neural policies on libtorch (`tch`) for DemoSpeedup: ACT as the proxy whose samples give the
//! entropy, and as the fast policy trained on the plan.
//!
//! - [`act`]: configuration, network (LeRobot's parameter names), deployment (temporal ensembling
//!   or chunk execution) behind the core's `Policy` trait;
//! - [`normalize`]: mean/std normalisation from dataset statistics, saved with the run;
//! - [`train`]: seeded split, batches (recorded or planned chunks), AdamW, checkpoints, resume;
//! - [`sample`]: batched N-sample prediction from the CVAE prior, for labelling;
//! - [`checkpoint`]: safetensors in and out, with name and shape checks;
//! - [`run`]: the run directory of a trained policy;
//! - [`host`]: the machine a stage ran on (the bits are exact per machine).
#![deny(missing_docs)]

pub mod act;
pub mod checkpoint;
pub mod diffusion;
pub mod error;
pub mod execution;
pub mod host;
pub mod model;
pub mod nn;
pub mod normalize;
pub mod resnet;
pub mod run;
pub mod sample;
pub mod train;

pub use error::PolicyError;
/// The device type of `--device`, so callers need not depend on `tch` themselves.
pub use tch::Device;

/// libtorch's intra-op threads (`--threads`).
pub fn set_threads(n: i32) {
    tch::set_num_threads(n);
}

/// libtorch's current intra-op thread count.
pub fn threads() -> i32 {
    tch::get_num_threads()
}

/// Lets freed memory stay in the process heap for reuse (glibc). libtorch allocates every
/// activation afresh; blocks above glibc's mmap threshold become a new mapping each time, whose
/// pages fault in on first touch — about a quarter of a labelling pass (32 frames × 10 samples:
/// 32 MB feed-forward activations). The threshold goes to its maximum (32 MiB) and trimming
/// off, so such blocks are recycled; the process keeps its peak heap until it exits.
/// Process-wide: the binary calls it once at start.
pub fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only sets allocator parameters; called before any threads allocate.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 32 << 20);
        libc::mallopt(libc::M_TRIM_THRESHOLD, i32::MAX);
    }
}
