//! Deployment: ACT behind the core's `Policy` trait; its chunks are executed by the shared
//! [`ChunkExecutor`] (temporal ensembling, open-loop chunks, test-time stride).

use demospeedup_core::policy::{Observation, Policy};
use tch::Device;

use super::model::Act;
use crate::execution::{ChunkExecutor, Execution};
use crate::normalize::Normalizer;

/// A trained ACT as a controller (one rollout at a time).
pub struct ActPolicy {
    act: Act,
    /// Keeps the weights alive.
    _vs: tch::nn::VarStore,
    norm: Normalizer,
    execution: Execution,
    executor: ChunkExecutor,
    name: String,
}

impl ActPolicy {
    /// Wraps a model (and the store holding its weights) with its normalisation.
    pub fn new(
        act: Act,
        vs: tch::nn::VarStore,
        norm: Normalizer,
        execution: Execution,
        name: String,
    ) -> Self {
        let (k, a) = (act.config().chunk_size, act.spec().action_dim);
        Self {
            executor: ChunkExecutor::new(execution, k, a, 1),
            act,
            _vs: vs,
            norm,
            execution,
            name,
        }
    }

    /// Executes every `stride`-th action of each predicted chunk (the test-time speed-up
    /// baseline); with temporal ensembling the strided chunk fills the next ⌈K / stride⌉ steps.
    pub fn with_test_time_stride(mut self, stride: usize) -> Self {
        let (k, a) = (self.act.config().chunk_size, self.act.spec().action_dim);
        self.executor = ChunkExecutor::new(self.execution, k, a, stride);
        self
    }

    /// The chunk `[K × A]` (normalised units) for one observation, with latent z = 0.
    pub fn predict(&self, obs: &Observation) -> Result<Vec<f32>, String> {
        predict(&self.act, &self.norm, obs)
    }
}

/// [`ActPolicy::predict`] on its parts (so the executor can hold `&mut` while it predicts).
fn predict(act: &Act, norm: &Normalizer, obs: &Observation) -> Result<Vec<f32>, String> {
    let (state, env, images) = norm.observation(obs)?;
    let chunk = tch::no_grad(|| {
        let z = act.zero_latent(1, act.device());
        act.decode(&state, env.as_ref(), images.as_ref(), &z, false)
    });
    Vec::<f32>::try_from(chunk.flatten(0, -1).to_device(Device::Cpu)).map_err(|e| e.to_string())
}

impl Policy for ActPolicy {
    fn name(&self) -> String {
        self.name.clone()
    }

    fn reset(&mut self, _episode: usize) -> Result<(), String> {
        self.executor.reset();
        Ok(())
    }

    fn act(&mut self, obs: &Observation) -> Result<Vec<f64>, String> {
        let (act, norm) = (&self.act, &self.norm);
        let normalised = self.executor.act(obs.step, || predict(act, norm, obs))?;
        Ok(self.norm.action.invert(&normalised))
    }
}
