//! Synthetic demonstrations and proxy samples with known phases: what `demo` and `bench` run on
//! until the simulator and policy issues land. Not a stand-in for the product's components — a
//! generator of test input whose ground truth is known.

use demospeedup_core::{ChunkSamples, Phase};
use demospeedup_data::{Dataset, Episode, Feature, Format, Matrix};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// Ground-truth phases: alternating casual / precision runs (first and last casual).
pub fn phases(frames: usize, rng: &mut ChaCha8Rng) -> Vec<Phase> {
    let mut out = Vec::with_capacity(frames);
    let mut casual = true;
    while out.len() < frames {
        let len = if casual {
            rng.gen_range(frames / 8..frames / 4 + 2)
        } else {
            rng.gen_range(frames / 12..frames / 6 + 2)
        }
        .max(8);
        let phase = if casual {
            Phase::Casual
        } else {
            Phase::Precision
        };
        out.extend(std::iter::repeat_n(phase, len));
        casual = !casual;
    }
    out.truncate(frames);
    out
}

/// A smooth 14-D joint trajectory: slow in precision phases, fast in casual ones.
fn trajectory(phases: &[Phase], dims: usize, rng: &mut ChaCha8Rng) -> Matrix {
    let freq: Vec<f64> = (0..dims).map(|_| rng.gen_range(0.5..1.5)).collect();
    let phase0: Vec<f64> = (0..dims)
        .map(|_| rng.gen_range(0.0..std::f64::consts::TAU))
        .collect();
    let mut s = 0.0;
    let mut data = Vec::with_capacity(phases.len() * dims);
    for p in phases {
        s += if *p == Phase::Casual { 0.03 } else { 0.008 };
        for d in 0..dims {
            data.push((freq[d] * s + phase0[d]).sin() as f32);
        }
    }
    Matrix::new(phases.len(), dims, data)
}

/// A dataset of `episodes` episodes of `frames` frames (state = action shifted by one frame).
pub fn dataset(episodes: usize, frames: usize, dims: usize, seed: u64) -> Dataset {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let eps = (0..episodes)
        .map(|i| {
            let ph = phases(frames, &mut rng);
            let action = trajectory(&ph, dims, &mut rng);
            let mut state = action.data.clone();
            state.rotate_right(dims);
            state[..dims].copy_from_slice(&action.data[..dims]);
            Episode {
                index: i,
                state: Matrix::new(frames, dims, state),
                action,
                extra: vec![Feature {
                    name: "qvel".into(),
                    values: Matrix::new(frames, dims, vec![0.0; frames * dims]),
                }],
                cameras: Vec::new(),
                phases: Some(ph),
                source: Default::default(),
                provenance: None,
            }
        })
        .collect();
    Dataset {
        root: Default::default(),
        format: Format::ActHdf5,
        fps: 50.0,
        robot: Some("synthetic".into()),
        tasks: Vec::new(),
        action_names: None,
        episodes: eps,
    }
}

/// Proxy samples `[T, N, K, A]` in normalised units: each sample of chunk j predicts the
/// normalised action of time j+k plus noise σ = 0.03 where time j+k is precision, 0.6 where casual
/// (the planted spreads of `shared/reference/entropy.md`).
pub fn samples(
    actions: &Matrix,
    phases: &[Phase],
    n: usize,
    k: usize,
    seed: u64,
) -> anyhow::Result<ChunkSamples> {
    let (t, a) = (actions.rows, actions.cols);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let unit = Normal::new(0.0f32, 1.0)?;
    let mut data = Vec::with_capacity(t * n * k * a);
    for j in 0..t {
        for _ in 0..n {
            for kk in 0..k {
                let target = (j + kk).min(t - 1);
                let sigma = if phases[target] == Phase::Precision {
                    0.03
                } else {
                    0.6
                };
                for &v in actions.row(target) {
                    data.push(v + sigma * unit.sample(&mut rng));
                }
            }
        }
    }
    Ok(ChunkSamples::new(data, t, n, k, a)?)
}
