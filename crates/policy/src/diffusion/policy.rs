//! Deployment: Diffusion Policy behind the core's `Policy` trait. Each query samples one chunk
//! from the observation (noise seeded by (rollout, step), so a rollout repeats exactly); the
//! shared [`ChunkExecutor`] executes it (the official code: the whole chunk open loop).

use demospeedup_core::policy::{Observation, Policy};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tch::Device;

use super::vision::Crop;
use super::Diffusion;
use crate::execution::{ChunkExecutor, Execution};
use crate::normalize::Normalizer;
use crate::train::normals;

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
        let (k, a) = (dp.config().horizon, dp.action_dim());
        Self {
            executor: ChunkExecutor::new(execution, k, a, stride),
            dp,
            _vs: vs,
            norm,
            name,
            seed,
            episode: 0,
        }
    }
}

/// One sampled chunk `[K × A]` (normalised units) for one observation.
fn predict(
    dp: &Diffusion,
    norm: &Normalizer,
    obs: &Observation,
    seed: u64,
    episode: usize,
) -> Result<Vec<f32>, String> {
    let (state, env, images) = norm.observation(obs)?;
    let cond = tch::no_grad(|| dp.condition(&state, env.as_ref(), images.as_ref(), Crop::Centre));
    let mut rng =
        ChaCha8Rng::seed_from_u64(seed ^ (episode as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
    rng.set_stream(obs.step as u64);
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
        self.episode = episode;
        Ok(())
    }

    fn act(&mut self, obs: &Observation) -> Result<Vec<f64>, String> {
        let (dp, norm, seed, episode) = (&self.dp, &self.norm, self.seed, self.episode);
        let normalised = self
            .executor
            .act(obs.step, || predict(dp, norm, obs, seed, episode))?;
        Ok(self.norm.action.invert(&normalised))
    }
}
