//! Diffusion Policy (Chi et al.): configuration, the ConditionalUnet1D ([`unet`]), the noise
//! schedules and samplers ([`scheduler`]), training through the shared loop ([`Trainable`]) and
//! N-sample chunk prediction. State observations for now (qpos, optionally `env_state`,
//! `n_obs_steps` 1): the condition is their concatenation, as LeRobot's state-only model.
//!
//! `train --policy diffusion`, `label` and `eval` run it; cameras are the next step.

pub mod policy;
pub mod scheduler;
pub mod unet;

pub use policy::DiffusionPolicy;

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tch::nn::Path;
use tch::{Device, Kind, Tensor};

use crate::error::PolicyError;
use crate::train::{normals, Batch, FamilyLoss, Trainable};
use scheduler::{alphas_cumprod, Ddim, Ddpm, Scheduler};
use unet::{Unet, UnetConfig};

/// Which sampler predicts chunks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", tag = "kind")]
pub enum Sampler {
    /// Every training timestep, stochastic (the official ALOHA code).
    Ddpm,
    /// Deterministic DDIM over this many steps (the paper: 10).
    Ddim {
        /// Sampling steps S.
        steps: usize,
    },
}

/// Diffusion Policy's settings (LeRobot's names where it has them).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DiffusionConfig {
    /// Chunk length predicted (LeRobot's `horizon`); a multiple of 2^levels.
    pub horizon: usize,
    /// Channels per U-Net level.
    pub down_dims: Vec<usize>,
    /// Convolution kernel.
    pub kernel_size: usize,
    /// GroupNorm groups.
    pub n_groups: usize,
    /// Width of the diffusion-step embedding.
    pub diffusion_step_embed_dim: usize,
    /// FiLM scale as well as bias.
    pub use_film_scale_modulation: bool,
    /// Training timesteps T.
    pub num_train_timesteps: usize,
    /// The sampler of prediction and labelling.
    pub sampler: Sampler,
    /// x̂₀ is clipped to ±this (normalised action units); none: no clipping.
    pub clip_sample_range: Option<f64>,
}

impl DiffusionConfig {
    /// A small network for this machine's 2 cores (widths 64/128/256, K 32, DDIM 10).
    pub fn cpu() -> Self {
        Self {
            horizon: 32,
            down_dims: vec![64, 128, 256],
            kernel_size: 5,
            n_groups: 8,
            diffusion_step_embed_dim: 128,
            use_film_scale_modulation: true,
            num_train_timesteps: 100,
            sampler: Sampler::Ddim { steps: 10 },
            clip_sample_range: Some(1.0),
        }
    }

    /// The paper's network (Chi et al.'s and LeRobot's widths 512/1024/2048, horizon 48, DDIM 10):
    /// ~250 M parameters, a GPU's network.
    pub fn paper() -> Self {
        Self {
            horizon: 48,
            down_dims: vec![512, 1024, 2048],
            ..Self::cpu()
        }
    }

    /// A named preset.
    pub fn preset(p: crate::act::Preset) -> Self {
        match p {
            crate::act::Preset::Cpu => Self::cpu(),
            crate::act::Preset::Paper => Self::paper(),
        }
    }

    /// Refuses settings the network cannot run.
    pub fn validate(&self) -> Result<(), PolicyError> {
        let bad = |field: &str, value: String, expected: &str| PolicyError::Config {
            field: field.into(),
            value,
            expected: expected.into(),
        };
        if self.down_dims.is_empty()
            || self
                .down_dims
                .iter()
                .any(|&d| d == 0 || d % self.n_groups.max(1) != 0 || d % 8 != 0)
        {
            return Err(bad(
                "down_dims",
                format!("{:?}", self.down_dims),
                "at least one level, each a multiple of n_groups and of 8",
            ));
        }
        // LeRobot's rule (one halving fewer would do; kept so its checkpoints and ours agree).
        let factor = 1usize << self.down_dims.len();
        if self.horizon == 0 || !self.horizon.is_multiple_of(factor) {
            return Err(bad(
                "horizon",
                self.horizon.to_string(),
                &format!("a positive multiple of {factor} (2^levels, as LeRobot requires)"),
            ));
        }
        if self.kernel_size.is_multiple_of(2) || self.diffusion_step_embed_dim < 4 {
            return Err(bad(
                "kernel_size / diffusion_step_embed_dim",
                format!("{} / {}", self.kernel_size, self.diffusion_step_embed_dim),
                "an odd kernel and an embedding of at least 4",
            ));
        }
        if self.num_train_timesteps < 2 {
            return Err(bad(
                "num_train_timesteps",
                self.num_train_timesteps.to_string(),
                "≥ 2",
            ));
        }
        if let Sampler::Ddim { steps } = self.sampler {
            if steps == 0 || steps > self.num_train_timesteps {
                return Err(bad(
                    "sampler.steps",
                    steps.to_string(),
                    "1 ≤ S ≤ num_train_timesteps",
                ));
            }
        }
        Ok(())
    }
}

/// Diffusion Policy on state observations.
#[derive(Debug)]
pub struct Diffusion {
    unet: Unet,
    config: DiffusionConfig,
    action_dim: usize,
    alphas_cumprod: Vec<f64>,
}

impl Diffusion {
    /// Builds the network under `p` (LeRobot's prefix: `diffusion`), for `cond_dim` observation
    /// features (state + env_state widths) and `action_dim` actions.
    pub fn new(
        p: Path,
        config: &DiffusionConfig,
        cond_dim: usize,
        action_dim: usize,
    ) -> Result<Self, PolicyError> {
        config.validate()?;
        let unet = Unet::new(
            &p / "unet",
            &UnetConfig {
                action_dim,
                global_cond_dim: cond_dim,
                down_dims: config.down_dims.clone(),
                kernel_size: config.kernel_size,
                n_groups: config.n_groups,
                step_embed_dim: config.diffusion_step_embed_dim,
                film_scale: config.use_film_scale_modulation,
            },
        );
        Ok(Self {
            unet,
            config: config.clone(),
            action_dim,
            alphas_cumprod: alphas_cumprod(config.num_train_timesteps),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &DiffusionConfig {
        &self.config
    }

    /// The noise schedule ᾱ_t, t = 0..T−1.
    pub fn alphas_cumprod(&self) -> &[f64] {
        &self.alphas_cumprod
    }

    /// Action width A.
    pub fn action_dim(&self) -> usize {
        self.action_dim
    }

    /// The observation features `[B, S(+E)]`: the state, then the object state.
    pub fn condition(state: &Tensor, env_state: Option<&Tensor>) -> Tensor {
        match env_state {
            Some(e) => Tensor::cat(&[state, e], -1),
            None => state.shallow_clone(),
        }
    }

    /// The configured sampler.
    pub fn scheduler(&self) -> Box<dyn Scheduler> {
        let clip = self.config.clip_sample_range;
        match self.config.sampler {
            Sampler::Ddpm => Box::new(Ddpm::new(self.alphas_cumprod.clone(), clip)),
            Sampler::Ddim { steps } => {
                Box::new(Ddim::new(self.alphas_cumprod.clone(), steps, clip))
            }
        }
    }

    /// `[B, K, A]` chunks for conditions `cond` `[B, G]`: starting from `noise(shape)` and, for a
    /// stochastic sampler, a fresh `noise(shape)` at every step (the caller seeds it, e.g. per
    /// (episode, frame, sample), so samples do not depend on batching).
    pub fn sample(&self, cond: &Tensor, noise: &mut dyn FnMut(&[i64]) -> Tensor) -> Tensor {
        let _g = tch::no_grad_guard();
        let device = self.device();
        let b = cond.size()[0];
        let shape = [b, self.config.horizon as i64, self.action_dim as i64];
        let cond = cond.to_device(device);
        let s = self.scheduler();
        let mut x = noise(&shape).to_device(device);
        for t in s.timesteps() {
            let ts = Tensor::full([b], t as i64, (Kind::Int64, device));
            let eps = self.unet.forward(&x, &ts, &cond);
            let z = s.needs_noise().then(|| noise(&shape).to_device(device));
            x = s.step(&eps, t, &x, z.as_ref());
        }
        x
    }

    /// The network's ε prediction for noisy chunks `x` `[B, K, A]` at timesteps `t` `[B]`.
    pub fn denoise(&self, x: &Tensor, t: &Tensor, cond: &Tensor) -> Tensor {
        let device = self.device();
        self.unet.forward(
            &x.to_device(device),
            &t.to_device(device),
            &cond.to_device(device),
        )
    }

    /// The ε-prediction MSE of clean chunks `x0` noised by `eps` at timesteps `t`, averaged over
    /// the unpadded frames × action width (not over every element: LeRobot 0.4.4's masked mean
    /// divides by all of them, so padding shrinks its loss).
    pub fn loss(
        &self,
        x0: &Tensor,
        cond: &Tensor,
        eps: &Tensor,
        t: &[i64],
        action_is_pad: &Tensor,
    ) -> Tensor {
        let device = self.device();
        let rows = t.len() as i64;
        let a = x0.size()[2];
        let ab: Vec<f32> = t
            .iter()
            .map(|&i| self.alphas_cumprod[i as usize] as f32)
            .collect();
        let ab = Tensor::from_slice(&ab).view([rows, 1, 1]).to_device(device);
        let (x0, eps) = (x0.to_device(device), eps.to_device(device));
        let xt = &x0 * ab.sqrt() + &eps * (-&ab + 1.0).sqrt();
        let pred = self.denoise(&xt, &Tensor::from_slice(t), cond);
        let keep = action_is_pad
            .to_device(device)
            .to_kind(Kind::Bool)
            .logical_not()
            .unsqueeze(-1)
            .to_kind(Kind::Float);
        let valid = keep.sum(Kind::Float) * a as f64;
        ((pred - eps).pow_tensor_scalar(2) * keep).sum(Kind::Float) / valid.clamp_min(1.0)
    }

    /// Where its weights live.
    pub fn device(&self) -> Device {
        self.unet.device()
    }
}

impl Trainable for Diffusion {
    /// ε-prediction MSE at t ~ U{0..T−1} ([`Diffusion::loss`]). Draws the noise, then the
    /// timesteps, from `rng`.
    fn batch_loss(
        &self,
        b: &Batch,
        rng: &mut ChaCha8Rng,
        _train: bool,
        _warmup: f64,
    ) -> FamilyLoss {
        let size = b.action.size();
        let (rows, k, a) = (size[0], size[1], size[2]);
        let eps = normals(rng, (rows * k) as usize, a as usize).view([rows, k, a]);
        let t: Vec<i64> = (0..rows)
            .map(|_| rng.gen_range(0..self.config.num_train_timesteps) as i64)
            .collect();
        let cond = Self::condition(&b.obs.state, b.obs.env_state.as_ref());
        let total = self.loss(&b.action, &cond, &eps, &t, &b.action_is_pad);
        let mse = total.double_value(&[]);
        FamilyLoss {
            total,
            parts: vec![("mse", mse)],
        }
    }
}
