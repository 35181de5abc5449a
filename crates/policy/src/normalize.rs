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
    /// The cameras the policy sees, when it sees any.
    #[serde(default)]
    pub images: Option<ImageNorm>,
}

/// ImageNet's per-channel RGB mean (torchvision), the statistics ACT's backbone expects.
pub const IMAGENET_MEAN: [f32; 3] = [0.485, 0.456, 0.406];
/// ImageNet's per-channel RGB std.
pub const IMAGENET_STD: [f32; 3] = [0.229, 0.224, 0.225];

/// Camera inputs: which cameras, their size, and `(x/255 − mean) / std` per channel.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ImageNorm {
    /// Camera names in input order (e.g. `top`).
    pub cameras: Vec<String>,
    /// Image rows.
    pub height: usize,
    /// Image columns.
    pub width: usize,
    /// Per-channel mean of x/255 (ImageNet's).
    pub mean: [f32; 3],
    /// Per-channel std of x/255 (ImageNet's).
    pub std: [f32; 3],
}

impl ImageNorm {
    /// Bytes of one frame of every camera (`n · H · W · 3`).
    pub fn frame_bytes(&self) -> usize {
        self.cameras.len() * self.height * self.width * 3
    }

    /// `b` frames of every camera, `[b, n, H, W, 3]` RGB bytes → `[b, n, 3, H, W]` normalised.
    pub fn tensor(&self, pixels: &[u8], b: usize) -> tch::Tensor {
        let (n, h, w) = (
            self.cameras.len() as i64,
            self.height as i64,
            self.width as i64,
        );
        let mean = tch::Tensor::from_slice(&self.mean).view([1, 1, 3, 1, 1]);
        let std = tch::Tensor::from_slice(&self.std).view([1, 1, 3, 1, 1]);
        let x = tch::Tensor::from_slice(pixels)
            .view([b as i64, n, h, w, 3])
            .permute([0, 1, 4, 2, 3])
            .to_kind(tch::Kind::Float)
            / 255.0;
        ((x - mean) / std).contiguous()
    }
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
            images: None,
        })
    }

    /// The network's input and output widths, as this normalisation sees the data.
    pub fn spec(&self) -> crate::act::ActSpec {
        let img = self.images.as_ref();
        crate::act::ActSpec {
            state_dim: self.state.mean.len(),
            env_state_dim: self.env_state.as_ref().map_or(0, |n| n.mean.len()),
            action_dim: self.action.mean.len(),
            n_cameras: img.map_or(0, |i| i.cameras.len()),
            image_height: img.map_or(0, |i| i.height),
            image_width: img.map_or(0, |i| i.width),
        }
    }

    /// Adds camera inputs: every episode of `ds` must have each of `cameras`, all of one size.
    pub fn with_cameras(mut self, ds: &Dataset, cameras: &[String]) -> Result<Self, PolicyError> {
        if cameras.is_empty() {
            self.images = None;
            return Ok(self);
        }
        let mut size = None;
        for e in &ds.episodes {
            for name in cameras {
                let cam = e.cameras.iter().find(|c| &c.name == name).ok_or_else(|| {
                    let have: Vec<&str> = e.cameras.iter().map(|c| c.name.as_str()).collect();
                    PolicyError::file(
                        &e.source,
                        format!(
                            "camera `{name}`: expected in every episode, found cameras [{}] (record with --render, or train on state only)",
                            have.join(", ")
                        ),
                    )
                })?;
                let hw = (cam.height, cam.width);
                match size {
                    None => size = Some(hw),
                    Some(s) if s != hw => {
                        return Err(PolicyError::file(
                            &e.source,
                            format!(
                                "camera `{name}`: expected {}×{} images like the first episode's, found {}×{}",
                                s.0, s.1, hw.0, hw.1
                            ),
                        ))
                    }
                    _ => {}
                }
            }
        }
        let (height, width) = size.unwrap_or((0, 0));
        self.images = Some(ImageNorm {
            cameras: cameras.to_vec(),
            height,
            width,
            mean: IMAGENET_MEAN,
            std: IMAGENET_STD,
        });
        Ok(self)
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
