//! What the policy test binaries share.
#![allow(dead_code)]

use std::path::PathBuf;

use demospeedup_data::{Dataset, Episode, Feature, Format, Matrix};
use demospeedup_policy::act::{ActConfig, Preset};
use tch::Tensor;

/// libtorch's generator (initialisation, dropout) is process-global and tests run on threads:
/// whatever draws from it holds this lock.
static TORCH_RNG: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Takes the lock on libtorch's global generator.
pub fn torch_rng() -> std::sync::MutexGuard<'static, ()> {
    TORCH_RNG.lock().unwrap_or_else(|e| e.into_inner())
}

/// The store's parameter names and shapes equal those of a checkpoint written by the
/// reference implementation.
pub fn assert_names_and_shapes_match(vs: &tch::nn::VarStore, checkpoint: &std::path::Path) {
    use std::collections::BTreeSet;
    let ours: BTreeSet<(String, Vec<i64>)> = demospeedup_policy::checkpoint::named_variables(vs)
        .into_iter()
        .map(|(n, t)| (n, t.size()))
        .collect();
    let theirs: BTreeSet<(String, Vec<i64>)> =
        demospeedup_policy::checkpoint::read_tensors(checkpoint)
            .unwrap()
            .into_iter()
            .map(|(n, t)| (n, t.size()))
            .collect();
    assert_eq!(ours, theirs);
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

/// A tiny dataset: the action is a smooth function of the state (3 → 2), the env state (2) a
/// constant per episode.
pub fn toy_dataset(episodes: usize, len: usize) -> Dataset {
    let eps = (0..episodes)
        .map(|e| {
            let (mut st, mut ac, mut env) = (Vec::new(), Vec::new(), Vec::new());
            for t in 0..len {
                let x = t as f32 / len as f32 + e as f32 * 0.1;
                st.extend([x, (3.0 * x).sin(), 1.0 - x]);
                ac.extend([x + 0.05, (3.0 * x + 0.1).sin()]);
                env.extend([e as f32, 0.5]);
            }
            Episode {
                index: e,
                state: Matrix::new(len, 3, st),
                action: Matrix::new(len, 2, ac),
                extra: vec![Feature {
                    name: "env_state".into(),
                    values: Matrix::new(len, 2, env),
                }],
                cameras: vec![],
                phases: None,
                source: PathBuf::from(format!("toy/episode_{e}.hdf5")),
                provenance: None,
            }
        })
        .collect();
    dataset(eps)
}
