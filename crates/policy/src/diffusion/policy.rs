//! Deployment: Diffusion Policy behind the core's `Policy` trait. Each query samples one chunk
//! from the observation window (noise seeded by (rollout, step), so a rollout repeats exactly);
//! the shared [`ChunkExecutor`] executes it (the official code: the whole chunk open loop). With
//! `n_obs_steps` To > 1 the policy keeps the last To − 1 steps' observations, and before the
//! rollout has that many the first one stands in for the missing (LeRobot's queues).

use std::collections::VecDeque;

use demospeedup_core::policy::{Observation, Policy};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tch::Device;

use super::vision::Crop;
use super::Diffusion;
use crate::execution::{ChunkExecutor, Execution};
use crate::normalize::Normalizer;
use crate::train::{normals, Obs};

/// A trained Diffusion Policy as a controller (one rollout at a time).
pub struct DiffusionPolicy {
    dp: Diffusion,
    /// Keeps the weights alive.
    _vs: tch::nn::VarStore,
    norm: Normalizer,
    executor: ChunkExecutor,
    name: String,
    seed: u64,
    episode: usize,
    /// The previous steps' normalised observations, oldest first (at most To − 1).
    past: VecDeque<Obs>,
}

impl DiffusionPolicy {
    /// Wraps a model (and the store holding its weights) with its normalisation; `seed` seeds
    /// the sampling noise of every query; `stride` is the test-time stride (1: as trained).
    pub fn new(
        dp: Diffusion,
        vs: tch::nn::VarStore,
        norm: Normalizer,
        (execution, stride): (Execution, usize),
        name: String,
        seed: u64,
    ) -> Self {
        let (k, a) = (dp.config().chunk(), dp.action_dim());
        Self {
            executor: ChunkExecutor::new(execution, k, a, stride),
            dp,
            _vs: vs,
            norm,
            name,
            seed,
            episode: 0,
            past: VecDeque::new(),
        }
    }
}

/// An observation in the policy's units.
fn normalised(norm: &Normalizer, obs: &Observation) -> Result<Obs, String> {
    let (state, env_state, images) = norm.observation(obs)?;
    Ok(Obs {
        state,
        env_state,
        images,
    })
}

/// The window of `history` past steps and `now`, oldest first, from the `past` kept so far
/// (the oldest kept, or `now`, fills the steps before the rollout's first).
fn window<'a>(past: &'a VecDeque<Obs>, now: &'a Obs, history: usize) -> Vec<&'a Obs> {
    let oldest = past.front().unwrap_or(now);
    let mut steps: Vec<&Obs> = (0..history)
        .map(|i| match (i + past.len()).checked_sub(history) {
            Some(j) => &past[j],
            None => oldest,
        })
        .collect();
    steps.push(now);
    steps
}

/// One sampled chunk `[K × A]` (normalised units) for one observation window at `step`.
fn predict(
    dp: &Diffusion,
    steps: &[&Obs],
    step: usize,
    seed: u64,
    episode: usize,
) -> Result<Vec<f32>, String> {
    let cond = tch::no_grad(|| dp.condition_window(steps, Crop::Centre));
    let mut rng =
        ChaCha8Rng::seed_from_u64(seed ^ (episode as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
    rng.set_stream(step as u64);
    let mut noise = |shape: &[i64]| {
        let n: i64 = shape.iter().product();
        normals(&mut rng, n as usize, 1).view(shape)
    };
    let chunk = dp.sample(&cond, &mut noise);
    Vec::<f32>::try_from(chunk.flatten(0, -1).to_device(Device::Cpu)).map_err(|e| e.to_string())
}

impl Policy for DiffusionPolicy {
    fn name(&self) -> String {
        self.name.clone()
    }

    fn reset(&mut self, episode: usize) -> Result<(), String> {
        self.executor.reset();
        self.past.clear();
        self.episode = episode;
        Ok(())
    }

    fn act(&mut self, obs: &Observation) -> Result<Vec<f64>, String> {
        let history = self.dp.config().history();
        // With a history every step's observation is kept; without, only queries need one.
        let current = match history {
            0 => None,
            _ => Some(normalised(&self.norm, obs)?),
        };
        let (dp, norm, past, seed, episode) =
            (&self.dp, &self.norm, &self.past, self.seed, self.episode);
        let chunk = self.executor.act(obs.step, || {
            let fresh;
            let now = match &current {
                Some(c) => c,
                None => {
                    fresh = normalised(norm, obs)?;
                    &fresh
                }
            };
            predict(dp, &window(past, now, history), obs.step, seed, episode)
        })?;
        if let Some(c) = current {
            self.past.push_back(c);
            if self.past.len() > history {
                self.past.pop_front();
            }
        }
        Ok(self.norm.action.invert(&chunk))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::Tensor;

    fn obs(v: f32) -> Obs {
        Obs {
            state: Tensor::from_slice(&[v]),
            env_state: None,
            images: None,
        }
    }

    #[test]
    fn the_window_repeats_the_first_observation_until_there_are_enough() {
        let states =
            |w: Vec<&Obs>| -> Vec<f64> { w.iter().map(|o| o.state.double_value(&[0])).collect() };
        let now = obs(9.0);
        let mut past = VecDeque::new();
        assert_eq!(states(window(&past, &now, 0)), [9.0]);
        assert_eq!(states(window(&past, &now, 2)), [9.0, 9.0, 9.0]);
        past.push_back(obs(1.0));
        assert_eq!(states(window(&past, &now, 1)), [1.0, 9.0]);
        assert_eq!(states(window(&past, &now, 2)), [1.0, 1.0, 9.0]);
        past.push_back(obs(2.0));
        assert_eq!(states(window(&past, &now, 2)), [1.0, 2.0, 9.0]);
    }
}
