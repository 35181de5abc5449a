//! Diffusion Policy (Chi et al.): configuration, the ConditionalUnet1D ([`unet`]), the noise
//! schedules and samplers ([`scheduler`]), training through the shared loop ([`Trainable`]) and
//! N-sample chunk prediction. Observations: qpos, optionally cameras through LeRobot's encoder
//! ([`vision`]) and optionally `env_state`; a step's condition is their concatenation in
//! LeRobot's order (state, every camera's features, environment state), and with
//! `n_obs_steps` To > 1 the last To steps' conditions stand side by side, oldest first.
//!
//! The U-Net's window of `horizon` H actions starts To − 1 steps in the past (LeRobot's
//! `action_delta_indices`); what is executed and labelled is the rest, from the current step:
//! [`DiffusionConfig::chunk`] = H − To + 1 actions.
//!
//! `train --policy diffusion`, `label` and `eval` run it.

pub mod policy;
pub mod scheduler;
pub mod unet;
pub mod vision;

pub use policy::DiffusionPolicy;
pub use vision::Crop;

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tch::nn::Path;
use tch::{Device, Kind, Tensor};

use crate::act::ActSpec;
use crate::error::PolicyError;
use crate::train::{normals, Batch, FamilyLoss, Obs, Trainable};
use scheduler::{alphas_cumprod, Ddim, Ddpm, Scheduler};
use unet::{Unet, UnetConfig};
use vision::RgbEncoder;

/// Which sampler predicts chunks.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", tag = "kind")]
pub enum Sampler {
    /// Every training timestep, stochastic (the official ALOHA code).
    Ddpm,
    /// DDIM over this many steps (the paper: 10).
    Ddim {
        /// Sampling steps S.
        steps: usize,
        /// Noise scale η: 0 deterministic given the initial noise (absent from files where 0),
        /// 1 the posterior's variance at each step.
        #[serde(default, skip_serializing_if = "demospeedup_core::is_default")]
        eta: f64,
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
    /// The camera encoder's settings (used when the policy has cameras).
    #[serde(default, skip_serializing_if = "VisionConfig::is_default")]
    pub vision: VisionConfig,
    /// Observation steps To the condition sees (the current one and To − 1 before it); absent
    /// from files where 1 (the paper's and the official code's).
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub n_obs_steps: usize,
}

fn one() -> usize {
    1
}

fn is_one(v: &usize) -> bool {
    *v == 1
}

/// LeRobot's camera-encoder settings (`crop_shape`, `crop_is_random`,
/// `spatial_softmax_num_keypoints`; backbone ResNet18 with GroupNorm, not pretrained).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VisionConfig {
    /// (rows, columns) cut from each image; none: the whole image.
    pub crop_shape: Option<(usize, usize)>,
    /// Training crops at a random place (one draw per batch); otherwise centred.
    pub crop_is_random: bool,
    /// Keypoint maps of the spatial soft-argmax (features per camera: twice this).
    pub spatial_softmax_num_keypoints: usize,
}

impl Default for VisionConfig {
    /// LeRobot 0.4.4's: no crop, random crops when there is one, 32 keypoints.
    fn default() -> Self {
        Self {
            crop_shape: None,
            crop_is_random: true,
            spatial_softmax_num_keypoints: 32,
        }
    }
}

impl VisionConfig {
    fn is_default(&self) -> bool {
        *self == Self::default()
    }

    /// LeRobot's `crop_ratio` rule: (⌊rows·ratio⌋, ⌊columns·ratio⌋) for (rows, columns) images;
    /// none at a ratio of 1 (no crop). Chi et al. cropped 84 to 76 (≈ 0.9).
    pub fn crop_for((h, w): (usize, usize), ratio: f64) -> Option<(usize, usize)> {
        (ratio < 1.0).then(|| {
            let cut = |x: usize| ((x as f64 * ratio) as usize).max(1);
            (cut(h), cut(w))
        })
    }
}

impl DiffusionConfig {
    /// A small network for this machine's 2 cores (widths 64/128/256, K 32, DDIM 10 at η = 1).
    pub fn cpu() -> Self {
        Self {
            horizon: 32,
            down_dims: vec![64, 128, 256],
            kernel_size: 5,
            n_groups: 8,
            diffusion_step_embed_dim: 128,
            use_film_scale_modulation: true,
            num_train_timesteps: 100,
            // η = 1: deterministic DDIM (η = 0, the paper's) fails in closed loop on our
            // transfer demonstrations where the same weights succeed with noise (BENCHMARKS.md
            // "Diffusion Policy's sampler").
            sampler: Sampler::Ddim {
                steps: 10,
                eta: 1.0,
            },
            clip_sample_range: Some(1.0),
            vision: VisionConfig::default(),
            n_obs_steps: 1,
        }
    }

    /// Past observation steps the condition sees besides the current one (To − 1).
    pub fn history(&self) -> usize {
        self.n_obs_steps.saturating_sub(1)
    }

    /// The chunk from the current step on that execution and labelling see: H − To + 1.
    pub fn chunk(&self) -> usize {
        self.horizon - self.history()
    }

    /// The paper's network (Chi et al.'s and LeRobot's widths 512/1024/2048, horizon 48, DDIM 10 at η = 1):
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
        if self.n_obs_steps == 0 || self.n_obs_steps > self.horizon {
            return Err(bad(
                "n_obs_steps",
                self.n_obs_steps.to_string(),
                &format!("1 ≤ To ≤ the horizon {}", self.horizon),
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
        if self.vision.spatial_softmax_num_keypoints == 0 {
            return Err(bad(
                "vision.spatial_softmax_num_keypoints",
                "0".into(),
                "≥ 1",
            ));
        }
        if let Sampler::Ddim { steps, eta } = self.sampler {
            if steps == 0 || steps > self.num_train_timesteps {
                return Err(bad(
                    "sampler.steps",
                    steps.to_string(),
                    "1 ≤ S ≤ num_train_timesteps",
                ));
            }
            if !(0.0..=1.0).contains(&eta) {
                return Err(bad("sampler.eta", eta.to_string(), "0 ≤ η ≤ 1"));
            }
        }
        Ok(())
    }
}

/// Diffusion Policy.
#[derive(Debug)]
pub struct Diffusion {
    unet: Unet,
    rgb: Option<RgbEncoder>,
    config: DiffusionConfig,
    spec: ActSpec,
    alphas_cumprod: Vec<f64>,
}

impl Diffusion {
    /// Builds the network under `p` (LeRobot's prefix: `diffusion`) for the inputs and outputs
    /// of `spec` (state, environment state, cameras, actions).
    pub fn new(p: Path, config: &DiffusionConfig, spec: ActSpec) -> Result<Self, PolicyError> {
        config.validate()?;
        let rgb = if spec.n_cameras > 0 {
            let image = (spec.image_height, spec.image_width);
            if let Some(c) = config.vision.crop_shape {
                if c.0 < 1 || c.1 < 1 || c.0 > image.0 || c.1 > image.1 {
                    return Err(PolicyError::Config {
                        field: "vision.crop_shape".into(),
                        value: format!("{}×{} (rows × columns)", c.0, c.1),
                        expected: format!(
                            "at least 1×1 and at most the images' {}×{}",
                            image.0, image.1
                        ),
                    });
                }
            }
            // A 1×1 map makes the soft-argmax constant: the camera would carry nothing.
            let seen = config.vision.crop_shape.unwrap_or(image);
            if crate::resnet::feature_size(seen.0, seen.1) == (1, 1) {
                return Err(PolicyError::Config {
                    field: "image size".into(),
                    value: format!("{}×{} (rows × columns, after the crop)", seen.0, seen.1),
                    expected: "more than 32 pixels in rows or columns: ResNet18 shrinks 32 to 1 pixel, and a spatial soft-argmax over a 1×1 feature map is constant".into(),
                });
            }
            Some(RgbEncoder::new(
                &p / "rgb_encoder",
                image,
                config.vision.crop_shape,
                config.vision.spatial_softmax_num_keypoints,
            ))
        } else {
            None
        };
        let image_features = rgb.as_ref().map_or(0, |r| r.feature_dim() * spec.n_cameras);
        let action_dim = spec.action_dim;
        let unet = Unet::new(
            &p / "unet",
            &UnetConfig {
                action_dim,
                global_cond_dim: (spec.state_dim + image_features + spec.env_state_dim)
                    * config.n_obs_steps,
                down_dims: config.down_dims.clone(),
                kernel_size: config.kernel_size,
                n_groups: config.n_groups,
                step_embed_dim: config.diffusion_step_embed_dim,
                film_scale: config.use_film_scale_modulation,
            },
        );
        Ok(Self {
            unet,
            rgb,
            config: config.clone(),
            spec,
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
        self.spec.action_dim
    }

    /// The observation condition `[B, G]` (LeRobot's `_prepare_global_conditioning`): the state
    /// `[B, S]`, each camera's features (images `[B, n_cameras, 3, H, W]`, normalised, cropped
    /// as `crop` says), then the environment state `[B, E]`.
    ///
    /// # Panics
    /// When the policy has cameras and `images` is none.
    pub fn condition(
        &self,
        state: &Tensor,
        env_state: Option<&Tensor>,
        images: Option<&Tensor>,
        crop: Crop,
    ) -> Tensor {
        let device = self.device();
        let mut parts = vec![state.to_device(device)];
        if let Some(rgb) = &self.rgb {
            let img = images
                .expect("a Diffusion Policy with cameras needs images")
                .to_device(device);
            let (b, n) = (img.size()[0], img.size()[1]);
            let features = rgb.forward(&img.flatten(0, 1), crop);
            // [B·n, F] → [B, n·F]: the cameras' features side by side, in order.
            parts.push(features.view([b, n * rgb.feature_dim() as i64]));
        }
        if let Some(e) = env_state {
            parts.push(e.to_device(device));
        }
        Tensor::cat(&parts, -1)
    }

    /// The condition `[B, To·G]` of a window of observation steps, oldest first: each step's
    /// [`Diffusion::condition`] side by side (LeRobot flattens `[B, To, G]` in time order),
    /// every step cropped at the same place.
    ///
    /// # Panics
    /// When the window does not hold `n_obs_steps` steps.
    pub fn condition_window(&self, steps: &[&Obs], crop: Crop) -> Tensor {
        assert_eq!(
            steps.len(),
            self.config.n_obs_steps,
            "a window of n_obs_steps observations"
        );
        let parts: Vec<Tensor> = steps
            .iter()
            .map(|o| self.condition(&o.state, o.env_state.as_ref(), o.images.as_ref(), crop))
            .collect();
        match parts.len() {
            1 => parts.into_iter().next().expect("one step"),
            _ => Tensor::cat(&parts, -1),
        }
    }

    /// A training crop: one random place per batch when the encoder crops at random (drawn
    /// from `rng`, torchvision's `RandomCrop` range), else centred.
    fn training_crop(&self, rng: &mut ChaCha8Rng) -> Crop {
        match &self.rgb {
            Some(rgb) if self.config.vision.crop_is_random => match rgb.crop() {
                Some((ch, cw)) => {
                    let (h, w) = rgb.image();
                    Crop::At {
                        top: rng.gen_range(0..=h - ch),
                        left: rng.gen_range(0..=w - cw),
                    }
                }
                None => Crop::Centre,
            },
            _ => Crop::Centre,
        }
    }

    /// Samples with `sampler` from now on (`eval --sampler`, `label --sampler`), checked as
    /// the configuration is.
    pub fn set_sampler(&mut self, sampler: Sampler) -> Result<(), PolicyError> {
        let config = DiffusionConfig {
            sampler,
            ..self.config.clone()
        };
        config.validate()?;
        self.config = config;
        Ok(())
    }

    /// The configured sampler.
    pub fn scheduler(&self) -> Box<dyn Scheduler> {
        let clip = self.config.clip_sample_range;
        match self.config.sampler {
            Sampler::Ddpm => Box::new(Ddpm::new(self.alphas_cumprod.clone(), clip)),
            Sampler::Ddim { steps, eta } => {
                Box::new(Ddim::new(self.alphas_cumprod.clone(), steps, clip, eta))
            }
        }
    }

    /// `[B, H − To + 1, A]` chunks from the current step on (the window of H actions without its
    /// To − 1 past ones, as LeRobot's `generate_actions` keeps) for conditions `cond`
    /// `[B, To·G]`: starting from `noise([B, H, A])` and, for a stochastic sampler, a fresh
    /// `noise([B, H, A])` at every step (the caller seeds it, e.g. per (episode, frame, sample),
    /// so samples do not depend on batching).
    pub fn sample(&self, cond: &Tensor, noise: &mut dyn FnMut(&[i64]) -> Tensor) -> Tensor {
        let _g = tch::no_grad_guard();
        let device = self.device();
        let b = cond.size()[0];
        let shape = [b, self.config.horizon as i64, self.spec.action_dim as i64];
        let cond = cond.to_device(device);
        let s = self.scheduler();
        let mut x = noise(&shape).to_device(device);
        for t in s.timesteps() {
            let ts = Tensor::full([b], t as i64, (Kind::Int64, device));
            let eps = self.unet.forward(&x, &ts, &cond);
            let z = s.needs_noise().then(|| noise(&shape).to_device(device));
            x = s.step(&eps, t, &x, z.as_ref());
        }
        match self.config.history() {
            0 => x,
            h => x.narrow(1, h as i64, self.config.chunk() as i64),
        }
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
    /// timesteps, then (training, with a random crop) the crop's place, from `rng`.
    fn batch_loss(&self, b: &Batch, rng: &mut ChaCha8Rng, train: bool, _warmup: f64) -> FamilyLoss {
        let size = b.action.size();
        let (rows, k, a) = (size[0], size[1], size[2]);
        let eps = normals(rng, (rows * k) as usize, a as usize).view([rows, k, a]);
        let t: Vec<i64> = (0..rows)
            .map(|_| rng.gen_range(0..self.config.num_train_timesteps) as i64)
            .collect();
        let crop = if train {
            self.training_crop(rng)
        } else {
            Crop::Centre
        };
        let steps: Vec<&Obs> = b.history.iter().chain([&b.obs]).collect();
        let cond = self.condition_window(&steps, crop);
        let total = self.loss(&b.action, &cond, &eps, &t, &b.action_is_pad);
        let mse = total.double_value(&[]);
        FamilyLoss {
            total,
            parts: vec![("mse", mse)],
        }
    }
}
