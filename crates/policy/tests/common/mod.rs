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

/// The largest element-wise gap between two equally long slices: batched samples agree across
/// batchings only to float rounding, since libtorch picks GEMM and convolution kernels by the
/// batch's size on some CPUs (on an AMD EPYC the last bits differ).
pub fn largest_gap(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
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

/// `scripts/fixture_hash.py`'s `unit`: a 32-bit integer hash of (tensor number, element) in
/// [0, 1).
fn unit(k: u64, i: u64) -> f64 {
    let mut h = ((i + 1) * 2_654_435_761 + (k + 1) * 40_503) % (1 << 32);
    h ^= h >> 16;
    h = (h * 2_246_822_519) % (1 << 32);
    h ^= h >> 13;
    h as f64 / (1u64 << 32) as f64
}

/// `scripts/fixture_hash.py`'s `backbone_value`: tensor number `k` of a backbone's state dict.
pub fn backbone_value(name: &str, shape: &[i64], k: u64) -> Tensor {
    let n: i64 = shape.iter().product();
    let v: Vec<f32> = (0..n as u64)
        .map(|i| {
            let u = unit(k, i);
            let v = if name.ends_with("running_var") {
                1.0 + 0.5 * u
            } else if name.ends_with("running_mean") || name.ends_with("bias") {
                0.1 * (2.0 * u - 1.0)
            } else if shape.len() == 1 {
                1.0 + 0.2 * (2.0 * u - 1.0)
            } else {
                let fan_in: i64 = shape[1..].iter().product();
                (6.0 / fan_in as f64).sqrt() * (2.0 * u - 1.0)
            };
            v as f32
        })
        .collect();
    Tensor::from_slice(&v).view(shape)
}

/// A fixture's weights (`fixture_dir`: `rest.safetensors` and `names.json`): the saved rest
/// plus the hashed backbone under `prefix` (numbered in sorted-name order, as the script
/// hashes them), loaded into `vs` through one safetensors file in `scratch`.
pub fn load_hashed_weights(
    vs: &mut tch::nn::VarStore,
    fixture_dir: &std::path::Path,
    prefix: &str,
    scratch: &std::path::Path,
) {
    use demospeedup_policy::checkpoint::{load_weights, read_tensors, save_tensors};
    let mut all: Vec<(String, Tensor)> = read_tensors(&fixture_dir.join("rest.safetensors"))
        .unwrap()
        .into_iter()
        .collect();
    let names: std::collections::BTreeMap<String, Vec<i64>> =
        serde_json::from_str(&std::fs::read_to_string(fixture_dir.join("names.json")).unwrap())
            .unwrap();
    let backbone = names.iter().filter(|(n, _)| n.starts_with(prefix));
    for (k, (name, shape)) in backbone.enumerate() {
        let short = name.trim_start_matches(prefix);
        all.push((name.clone(), backbone_value(short, shape, k as u64)));
    }
    let path = scratch.join("all.safetensors");
    save_tensors(&path, &all).unwrap();
    load_weights(vs, &path).unwrap();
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
        action_names: None,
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

/// Episodes whose only clue to the action is the `top` camera (h × w, h ≥ 20): a bright square
/// that moves with time; the state is constant.
pub fn image_dataset(h: usize, w: usize, episodes: usize, len: usize) -> Dataset {
    let eps = (0..episodes)
        .map(|e| {
            let (mut st, mut ac, mut px) = (Vec::new(), Vec::new(), Vec::new());
            for t in 0..len {
                let x = t as f32 / len as f32;
                st.extend([0.5, 0.5]);
                ac.extend([x, 1.0 - x]);
                let col = (x * (w - 8) as f32) as usize;
                for r in 0..h {
                    for c in 0..w {
                        let on = (12..20).contains(&r) && (col..col + 8).contains(&c);
                        let v = if on { 230 } else { 20 + e as u8 };
                        px.extend([v, v / 2, 255 - v]);
                    }
                }
            }
            Episode {
                index: e,
                state: Matrix::new(len, 2, st),
                action: Matrix::new(len, 2, ac),
                extra: vec![],
                cameras: vec![demospeedup_data::CameraStream {
                    name: "top".into(),
                    height: h,
                    width: w,
                    frames: len,
                    source: demospeedup_data::CameraSource::Memory {
                        pixels: std::sync::Arc::new(px),
                    },
                    frame_map: None,
                }],
                phases: None,
                source: PathBuf::from(format!("toy/episode_{e}.hdf5")),
                provenance: None,
            }
        })
        .collect();
    dataset(eps)
}
