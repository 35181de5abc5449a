//! Input/output normalisation, built from dataset statistics and saved beside the checkpoint
//! (`normalization.json`), so a policy is rebuilt from its run directory alone.

use std::path::Path;

use demospeedup_data::FeatureStats;
use demospeedup_data::{Dataset, Episode, Matrix};
use serde::{Deserialize, Serialize};

use crate::error::PolicyError;

/// Names under which datasets carry the environment (object) state.
pub const ENV_STATE_NAMES: [&str; 2] = ["env_state", "observation.environment_state"];

/// How actions are scaled.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ActionNorm {
    /// `(a − mean) / std` (ACT, LeRobot).
    Std,
    /// `(a − mean) / (2·std)`: the official DemoSpeedup ALOHA code's `action_std`.
    TwoStd,
}

/// `x_n = (x − mean) / scale`, per dimension.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Affine {
    /// Per-dimension mean.
    pub mean: Vec<f32>,
    /// Per-dimension scale (a clipped std, so never 0).
    pub scale: Vec<f32>,
}

impl Affine {
    fn from_stats(s: &FeatureStats, factor: f64) -> Self {
        Self {
            mean: s.mean.iter().map(|&v| v as f32).collect(),
            scale: s.std.iter().map(|&v| (v * factor) as f32).collect(),
        }
    }

    /// Normalises a matrix (rows are frames).
    pub fn apply(&self, m: &Matrix) -> Vec<f32> {
        let d = self.mean.len();
        m.data
            .iter()
            .enumerate()
            .map(|(i, &v)| (v - self.mean[i % d]) / self.scale[i % d])
            .collect()
    }

    /// Normalises one vector given in f64.
    pub fn apply_f64(&self, x: &[f64]) -> Vec<f32> {
        x.iter()
            .zip(self.mean.iter().zip(&self.scale))
            .map(|(&v, (&m, &s))| (v as f32 - m) / s)
            .collect()
    }

    /// Back to the original units.
    pub fn invert(&self, x: &[f32]) -> Vec<f64> {
        x.iter()
            .zip(self.mean.iter().zip(&self.scale))
            .map(|(&v, (&m, &s))| (v * s + m) as f64)
            .collect()
    }
}

/// The normalisation of one policy.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Normalizer {
    /// Robot state (mean, std clipped to [1e-2, 10]).
    pub state: Affine,
    /// Environment state, when the policy sees it.
    pub env_state: Option<Affine>,
    /// Actions.
    pub action: Affine,
    /// Which action scale.
    pub action_norm: ActionNorm,
}

/// An episode's environment-state matrix, if it has one.
pub fn env_state_of(e: &Episode) -> Option<&Matrix> {
    e.extra
        .iter()
        .find(|f| ENV_STATE_NAMES.contains(&f.name.as_str()))
        .map(|f| &f.values)
}

impl Normalizer {
    /// Statistics over every frame of `ds`; with `use_env_state` every episode must carry an
    /// environment state (`env_state` / `observation.environment_state`).
    pub fn from_dataset(
        ds: &Dataset,
        use_env_state: bool,
        action_norm: ActionNorm,
    ) -> Result<Self, PolicyError> {
        let stats = ds.stats();
        let env_state = if use_env_state {
            let mut parts = Vec::with_capacity(ds.episodes.len());
            for e in &ds.episodes {
                parts.push(env_state_of(e).ok_or_else(|| {
                    PolicyError::file(&e.source, "field `env_state`: expected the environment (object) state per frame (or train without it: --no-env-state), found none")
                })?);
            }
            Some(Affine::from_stats(&FeatureStats::compute(parts), 1.0))
        } else {
            None
        };
        let factor = match action_norm {
            ActionNorm::Std => 1.0,
            ActionNorm::TwoStd => 2.0,
        };
        Ok(Self {
            state: Affine::from_stats(&stats.state, 1.0),
            env_state,
            action: Affine::from_stats(&stats.action, factor),
            action_norm,
        })
    }

    /// Writes `normalization.json` (atomically).
    pub fn save(&self, path: &Path) -> Result<(), PolicyError> {
        let text = serde_json::to_string_pretty(self).map_err(|e| PolicyError::file(path, e))?;
        demospeedup_data::write_atomic(path, text.as_bytes())?;
        Ok(())
    }

    /// Reads `normalization.json`.
    pub fn load(path: &Path) -> Result<Self, PolicyError> {
        let text = std::fs::read_to_string(path).map_err(|e| PolicyError::file(path, e))?;
        serde_json::from_str(&text)
            .map_err(|e| PolicyError::file(path, format!("not a normalization file: {e}")))
    }
}
