//! What the policy test binaries share.
#![allow(dead_code)]

use demospeedup_data::{Dataset, Episode, Format};
use demospeedup_policy::act::{ActConfig, Preset};
use tch::Tensor;

/// libtorch's generator (initialisation, dropout) is process-global and tests run on threads:
/// whatever draws from it holds this lock.
static TORCH_RNG: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Takes the lock on libtorch's global generator.
pub fn torch_rng() -> std::sync::MutexGuard<'static, ()> {
    TORCH_RNG.lock().unwrap_or_else(|e| e.into_inner())
}

/// Largest absolute elementwise difference.
pub fn max_diff(a: &Tensor, b: &Tensor) -> f64 {
    (a - b).abs().max().double_value(&[])
}

/// An in-memory ACT-format dataset of these episodes at 50 Hz.
pub fn dataset(episodes: Vec<Episode>) -> Dataset {
    Dataset {
        root: "toy".into(),
        format: Format::ActHdf5,
        fps: 50.0,
        robot: None,
        tasks: vec![],
        episodes,
    }
}

/// A tiny ACT (width 16, one layer each, K = 4) for training tests.
pub fn tiny_config() -> ActConfig {
    ActConfig {
        chunk_size: 4,
        dim_model: 16,
        n_heads: 2,
        dim_feedforward: 32,
        n_encoder_layers: 1,
        n_decoder_layers: 1,
        n_vae_encoder_layers: 1,
        latent_dim: 4,
        ..ActConfig::preset(Preset::Cpu)
    }
}
