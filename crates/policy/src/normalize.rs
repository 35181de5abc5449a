//! Input/output normalisation, built from dataset statistics and saved beside the checkpoint
//! (`normalization.json`), so a policy is rebuilt from its run directory alone.

use std::path::Path;

use demospeedup_data::FeatureStats;
use demospeedup_data::{camera_matches, Dataset, Episode, Matrix};
use serde::{Deserialize, Serialize};

use crate::error::PolicyError;

/// Names under which datasets carry the environment (object) state.
pub const ENV_STATE_NAMES: [&str; 2] = ["env_state", "observation.environment_state"];

/// How actions (and, with `MinMax`, the state) are scaled. The entropy is computed in these
/// units, so a proxy's labels depend on the choice.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ActionNorm {
    /// `(a − mean) / std` (ACT, LeRobot's ACT).
    Std,
    /// `(a − mean) / (2·std)`: the official DemoSpeedup ALOHA code's `action_std`.
    TwoStd,
    /// Each dimension of the actions, the state and the environment state to [−1, 1] by its
    /// min / max over the dataset (LeRobot's Diffusion Policy, whose x̂₀ clip at ±1 then bounds
    /// the actions to what the demonstrations did).
    MinMax,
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

    /// `[min, max] → [−1, 1]`: LeRobot's `(x − min) / (max − min + 1e-8) · 2 − 1` written as
    /// `(x − centre) / half-range` (equal up to the 1e-8). The half-range is floored at 1e-4 so a dimension that never
    /// moves in the demonstrations maps to 0 rather than amplifying noise by 10⁸.
    fn min_max(s: &FeatureStats) -> Self {
        let half: Vec<f64> = s
            .min
            .iter()
            .zip(&s.max)
            .map(|(&lo, &hi)| ((hi - lo + 1e-8) / 2.0).max(1e-4))
            .collect();
        Self {
            mean: s
                .min
                .iter()
                .zip(&s.max)
                .map(|(&lo, &hi)| ((lo + hi) / 2.0) as f32)
                .collect(),
            scale: half.iter().map(|&h| h as f32).collect(),
        }
    }

    /// By the rule of `norm`.
    fn of(s: &FeatureStats, norm: ActionNorm, std_factor: f64) -> Self {
        match norm {
            ActionNorm::MinMax => Self::min_max(s),
            _ => Self::from_stats(s, std_factor),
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
    /// The dataset's `(height, width)` when the policy sees its frames resized to `height ×
    /// width` (`train --image-size`): videos are resized while they decode, other frames and
    /// rendered observations of this size with the same bilinear filter. None: not resized.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stored: Option<(usize, usize)>,
}

impl ImageNorm {
    /// The size of the frames in the dataset (and of the observations to render).
    pub fn stored_size(&self) -> (usize, usize) {
        self.stored.unwrap_or((self.height, self.width))
    }

    /// How to read the dataset's frames for this policy: at its size, on `threads` decoders.
    pub fn decode_options(&self, threads: usize) -> demospeedup_data::DecodeOptions {
        demospeedup_data::DecodeOptions {
            size: Some((self.height, self.width)),
            threads,
        }
    }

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
            Some(Affine::of(&FeatureStats::compute(parts), action_norm, 1.0))
        } else {
            None
        };
        let factor = match action_norm {
            ActionNorm::TwoStd => 2.0,
            _ => 1.0,
        };
        Ok(Self {
            state: Affine::of(&stats.state, action_norm, 1.0),
            env_state,
            action: Affine::of(&stats.action, action_norm, factor),
            action_norm,
            images: None,
        })
    }

    /// One observation as the network's batch-of-one inputs: `[1, S]` state, `[1, E]` object state
    /// (when the policy sees it) and `[1, n_cameras, 3, H, W]` images (when it has cameras),
    /// normalised; widths and camera sizes are checked against what it was trained on.
    pub fn observation(
        &self,
        obs: &demospeedup_core::policy::Observation,
    ) -> Result<(tch::Tensor, Option<tch::Tensor>, Option<tch::Tensor>), String> {
        use tch::Tensor;
        let width = |what: &str, want: usize, got: usize| {
            (want != got)
                .then(|| format!("observation `{what}`: expected {want} values, found {got}"))
        };
        if let Some(e) = width("qpos", self.state.mean.len(), obs.qpos.len()) {
            return Err(e);
        }
        let state = Tensor::from_slice(&self.state.apply_f64(&obs.qpos)).unsqueeze(0);
        let env = match &self.env_state {
            Some(n) => {
                if let Some(e) = width("env_state", n.mean.len(), obs.env_state.len()) {
                    return Err(e);
                }
                Some(Tensor::from_slice(&n.apply_f64(&obs.env_state)).unsqueeze(0))
            }
            None => None,
        };
        let images = match &self.images {
            Some(img) => {
                let mut px = Vec::with_capacity(img.frame_bytes());
                for name in &img.cameras {
                    let cam = obs.images.iter().find(|c| camera_matches(&c.name, name)).ok_or_else(|| {
                        format!("observation: expected an image of camera `{name}` (the policy sees it), found none — the runner must render it")
                    })?;
                    let size = (cam.height, cam.width);
                    if cam.rgb.len() != size.0 * size.1 * 3
                        || (size != (img.height, img.width) && size != img.stored_size())
                    {
                        return Err(format!(
                            "observation camera `{name}`: expected a {}×{} RGB image (the dataset's size), found {}×{} ({} bytes)",
                            img.stored_size().0, img.stored_size().1, cam.height, cam.width, cam.rgb.len()
                        ));
                    }
                    if size == (img.height, img.width) {
                        px.extend_from_slice(&cam.rgb);
                    } else {
                        let mut r = demospeedup_data::Resizer::new(size, (img.height, img.width))
                            .map_err(|e| format!("observation camera `{name}`: {e}"))?;
                        px.extend(
                            r.resize(&cam.rgb)
                                .map_err(|e| format!("observation camera `{name}`: {e}"))?,
                        );
                    }
                }
                Some(img.tensor(&px, 1))
            }
            None => None,
        };
        Ok((state, env, images))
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
                let cam = e.cameras.iter().find(|c| camera_matches(&c.name, name)).ok_or_else(|| {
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
            stored: None,
        });
        Ok(self)
    }

    /// The policy sees its cameras resized to `(height, width)` (from the dataset's size, kept
    /// in [`ImageNorm::stored`]); the dataset's own size undoes a resize.
    pub fn with_image_size(mut self, size: (usize, usize)) -> Result<Self, PolicyError> {
        let Some(img) = self.images.as_mut() else {
            return Err(PolicyError::Input(
                "an image size without cameras: the policy sees none".into(),
            ));
        };
        if size.0 == 0 || size.1 == 0 {
            return Err(PolicyError::Input(format!(
                "image size: expected a height and width ≥ 1, found {}×{}",
                size.1, size.0
            )));
        }
        let stored = img.stored_size();
        img.stored = (size != stored).then_some(stored);
        (img.height, img.width) = size;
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn min_max_maps_the_range_to_plus_minus_one() {
        let m = Matrix {
            rows: 3,
            cols: 2,
            data: vec![1.0, 5.0, 3.0, 5.0, 5.0, 5.0],
        };
        let a = Affine::min_max(&FeatureStats::compute([&m]));
        // Dimension 0 spans [1, 5]: LeRobot's (x − 1)/(4 + 1e-8)·2 − 1.
        let got = a.apply(&m);
        for (g, x) in got.iter().step_by(2).zip([1.0f64, 3.0, 5.0]) {
            let want = (x - 1.0) / (4.0 + 1e-8) * 2.0 - 1.0;
            assert!((*g as f64 - want).abs() < 1e-6, "{g} vs {want}");
        }
        // Dimension 1 never moves: 0, not ±1e8 on a small deviation.
        assert_eq!(got[1], 0.0);
        assert_eq!(a.scale[1], 1e-4);
        assert!((a.invert(&[-1.0, 0.0])[0] - 1.0).abs() < 1e-6);
    }
}
