//! Training: seeded episode split, batches of (observation, target chunk, pad mask) — the
//! recorded next K actions, or with a plan each frame's accelerated chunk — AdamW with global-norm
//! gradient clipping, validation loss, `best` / `last` checkpoints and exact resumption.
//!
//! Every random draw of step s (the batch, the latent noise, dropout) comes from generators seeded
//! with (seed, s), so a run resumed from its last checkpoint continues bit for bit as if it had
//! never stopped.

use std::path::{Path, PathBuf};

use demospeedup_core::EpisodePlan;
use demospeedup_data::{camera_matches, Dataset};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tch::nn::VarStore;
use tch::{Kind, Tensor};

use crate::act::{Act, ActLoss};
use crate::checkpoint::{load_weights, named_variables, read_tensors, save_tensors, save_weights};
use crate::error::PolicyError;
use crate::normalize::{env_state_of, Normalizer};

/// Optimisation settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// Gradient steps.
    pub steps: usize,
    /// Frames per batch.
    pub batch_size: usize,
    /// AdamW learning rate (constant, as ACT).
    pub lr: f64,
    /// Learning rate of the image backbone (`model.backbone.*`; LeRobot's
    /// `optimizer_lr_backbone`); none = `lr`.
    #[serde(default)]
    pub lr_backbone: Option<f64>,
    /// AdamW decoupled weight decay (ACT: 1e-4).
    pub weight_decay: f64,
    /// Global gradient-norm clip (LeRobot: 10; 0 = off).
    pub grad_clip_norm: f64,
    /// Share of episodes held out for validation (ACT: 0.2).
    pub val_fraction: f64,
    /// Steps between validations (and loss-curve points).
    pub val_every: usize,
    /// At most this many validation frames (evenly spaced) per validation.
    pub val_frames: usize,
    /// Steps between `last` checkpoints (also written at the end).
    pub checkpoint_every: usize,
    /// Seed of the split, the batches, the latent noise and dropout.
    pub seed: u64,
    /// KL warm-up: the KL weight rises linearly from 0 to its value over this many steps
    /// (Bowman et al. 2016), so the decoder learns to read z before the penalty closes it.
    /// 0 = off (ACT). Validation always uses the full weight.
    #[serde(default, skip_serializing_if = "demospeedup_core::is_default")]
    pub kl_anneal_steps: usize,
    /// AdamW's (β₁, β₂) (ACT: PyTorch's 0.9 / 0.999; Diffusion Policy: 0.95 / 0.999).
    #[serde(default = "adam_betas", skip_serializing_if = "is_adam_betas")]
    pub betas: [f64; 2],
    /// How the learning rate moves over the steps (ACT: constant).
    #[serde(default, skip_serializing_if = "LrSchedule::is_constant")]
    pub lr_schedule: LrSchedule,
    /// An exponential moving average of the weights, which validation, `best` and inference use
    /// (Diffusion Policy, Chi et al.); none: the trained weights themselves (ACT).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ema: Option<EmaConfig>,
}

/// PyTorch's AdamW default (β₁, β₂).
fn adam_betas() -> [f64; 2] {
    [0.9, 0.999]
}

fn is_adam_betas(b: &[f64; 2]) -> bool {
    *b == adam_betas()
}

/// The learning rate's course over training, as a factor of the base rate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", tag = "kind")]
pub enum LrSchedule {
    /// The base rate throughout (ACT).
    #[default]
    Constant,
    /// Linear warm-up from 0 over `warmup_steps`, then half a cosine down to 0 at the last step:
    /// diffusers' `get_cosine_schedule_with_warmup`, which LeRobot's Diffusion Policy uses (500).
    Cosine {
        /// Steps of the linear warm-up.
        warmup_steps: usize,
    },
}

impl LrSchedule {
    fn is_constant(&self) -> bool {
        *self == Self::Constant
    }

    /// The factor for update `step` (0-based) of `total`; as with PyTorch's `LambdaLR` stepped
    /// after each update, the first update uses the factor at 0.
    pub fn factor(&self, step: usize, total: usize) -> f64 {
        match *self {
            Self::Constant => 1.0,
            Self::Cosine { warmup_steps } => {
                if step < warmup_steps {
                    return step as f64 / warmup_steps.max(1) as f64;
                }
                let progress =
                    (step - warmup_steps) as f64 / total.saturating_sub(warmup_steps).max(1) as f64;
                (0.5 * (1.0 + (std::f64::consts::PI * progress).cos())).max(0.0)
            }
        }
    }
}

/// The weights' exponential moving average with Chi et al.'s warm-up: the k-th update (0-based)
/// moves the average by `1 − decay(k)`, `decay(k) = clamp(1 − k^−power, 0, max_decay)` and 0 for
/// the first two (their `EMAModel` with `inv_gamma` 1, `update_after_step` 0, `min_value` 0).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EmaConfig {
    /// Warm-up power (Chi: 0.75).
    pub power: f64,
    /// The decay's ceiling (Chi: 0.9999).
    pub max_decay: f64,
}

impl EmaConfig {
    /// Diffusion Policy's settings (power 0.75, ceiling 0.9999).
    pub fn chi() -> Self {
        Self {
            power: 0.75,
            max_decay: 0.9999,
        }
    }

    /// The decay of update `k` (0-based).
    pub fn decay(&self, k: usize) -> f64 {
        if k < 2 {
            return 0.0;
        }
        (1.0 - (k as f64).powf(-self.power)).clamp(0.0, self.max_decay)
    }
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            steps: 4000,
            batch_size: 32,
            lr: 3e-4,
            lr_backbone: None,
            weight_decay: 1e-4,
            grad_clip_norm: 10.0,
            val_fraction: 0.2,
            val_every: 100,
            val_frames: 1024,
            checkpoint_every: 500,
            seed: 0,
            kl_anneal_steps: 0,
            betas: adam_betas(),
            lr_schedule: LrSchedule::Constant,
            ema: None,
        }
    }
}

/// One episode, normalised (images stay bytes until a batch needs them).
#[derive(Debug)]
struct Prepared {
    len: usize,
    state: Vec<f32>,
    env_state: Option<Vec<f32>>,
    action: Vec<f32>,
    /// `[T, n_cameras, H, W, 3]` RGB bytes.
    images: Option<Vec<u8>>,
}

/// What the policy sees for a batch of frames.
#[derive(Debug)]
pub struct Obs {
    /// `[B, S]`.
    pub state: Tensor,
    /// `[B, E]`.
    pub env_state: Option<Tensor>,
    /// `[B, n_cameras, 3, H, W]`, normalised.
    pub images: Option<Tensor>,
}

/// The most image bytes a training set may hold in memory (ACT trains on every frame of every
/// camera; 50 episodes of 400 frames at 480×640 are 18 GB).
pub const MAX_IMAGE_BYTES: usize = 12 << 30;

/// How the dataset's camera frames are brought into memory.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LoadOptions {
    /// Video decoders side by side per camera ([`demospeedup_data::DecodeOptions::threads`]; 0:
    /// one per core).
    pub decode_threads: usize,
    /// The most bytes the frames, at the policy's image size, may take.
    pub max_image_bytes: usize,
}

impl Default for LoadOptions {
    fn default() -> Self {
        LoadOptions {
            decode_threads: 0,
            max_image_bytes: MAX_IMAGE_BYTES,
        }
    }
}

/// A batch of training pairs.
#[derive(Debug)]
pub struct Batch {
    /// The observations.
    pub obs: Obs,
    /// The observations of the steps before, oldest first (empty without a history: ACT, and
    /// Diffusion Policy at `n_obs_steps` 1).
    pub history: Vec<Obs>,
    /// `[B, h + K, A]` targets: the h past steps' actions (history h), then the K from now.
    pub action: Tensor,
    /// `[B, h + K]` bool, true where a target is padding (also a past step before frame 0).
    pub action_is_pad: Tensor,
}

/// The dataset as the trainer sees it: normalised arrays and, per frame, its K targets.
#[derive(Debug)]
pub struct TrainingData {
    episodes: Vec<Prepared>,
    plans: Option<Vec<EpisodePlan>>,
    chunk: usize,
    dims: (usize, usize, usize),
    images: Option<crate::normalize::ImageNorm>,
    /// Per episode, the frames trained on (None: every frame).
    frames: Option<Vec<Vec<usize>>>,
    /// Past observation steps per frame (Diffusion Policy's To − 1).
    history: usize,
    /// Per episode and frame, the frame one control step before, where a plan defines it.
    previous: Option<Vec<Vec<usize>>>,
    /// Per episode, `[T × A]` `lag · q / scale` in normalised action units ([`Self::with_lead`]).
    lead: Option<Vec<Vec<f32>>>,
    /// Per episode and frame, whether a target there is led (None: every target).
    led: Option<Vec<Vec<bool>>>,
}

impl TrainingData {
    /// Targets are `a_t … a_{t+K−1}` (padded past the end), or each frame's planned chunk.
    pub fn new(
        ds: &Dataset,
        norm: &Normalizer,
        chunk: usize,
        plans: Option<Vec<EpisodePlan>>,
    ) -> Result<Self, PolicyError> {
        Self::load(ds, norm, chunk, plans, LoadOptions::default())
    }

    /// [`Self::new`], reading camera frames as `load` says (decoders, memory cap).
    pub fn load(
        ds: &Dataset,
        norm: &Normalizer,
        chunk: usize,
        plans: Option<Vec<EpisodePlan>>,
        load: LoadOptions,
    ) -> Result<Self, PolicyError> {
        if ds.episodes.is_empty() {
            return Err(PolicyError::file(&ds.root, "no episodes to train on"));
        }
        if let Some(p) = &plans {
            if p.len() != ds.episodes.len() {
                return Err(PolicyError::Input(format!(
                    "the plan has {} episodes, the dataset {} has {}",
                    p.len(),
                    ds.root.display(),
                    ds.episodes.len()
                )));
            }
        }
        if let Some(img) = &norm.images {
            let bytes: usize = ds
                .episodes
                .iter()
                .map(|e| e.len() * img.frame_bytes())
                .sum();
            if bytes > load.max_image_bytes {
                return Err(PolicyError::file(
                    &ds.root,
                    format!(
                        "cameras [{}]: the images take {} in memory at {}×{}, more than the cap of {}; train at a smaller size (--image-size), on fewer episodes, or raise the cap (--max-image-gib)",
                        img.cameras.join(", "),
                        size_text(bytes),
                        img.width,
                        img.height,
                        size_text(load.max_image_bytes)
                    ),
                ));
            }
        }
        let mut episodes = Vec::with_capacity(ds.episodes.len());
        for (i, e) in ds.episodes.iter().enumerate() {
            if let Some(p) = plans.as_ref().map(|p| &p[i]) {
                if p.frames() != e.len() || p.chunk != chunk {
                    return Err(PolicyError::Input(format!(
                        "plan of episode {i}: expected {} frames with K = {chunk}, found {} frames with K = {}",
                        e.len(),
                        p.frames(),
                        p.chunk
                    )));
                }
            }
            let env_state = match &norm.env_state {
                Some(n) => Some(n.apply(env_state_of(e).ok_or_else(|| {
                    PolicyError::file(&e.source, "field `env_state`: expected the environment state the policy was configured with, found none")
                })?)),
                None => None,
            };
            let images = match &norm.images {
                Some(img) => Some(episode_images(e, img, load.decode_threads)?),
                None => None,
            };
            episodes.push(Prepared {
                len: e.len(),
                state: norm.state.apply(&e.state),
                env_state,
                action: norm.action.apply(&e.action),
                images,
            });
        }
        let env_dim = norm.env_state.as_ref().map_or(0, |n| n.mean.len());
        Ok(Self {
            dims: (ds.state_dim(), env_dim, ds.action_dim()),
            episodes,
            plans,
            chunk,
            images: norm.images.clone(),
            frames: None,
            history: 0,
            previous: None,
            lead: None,
            led: None,
        })
    }

    /// Leads every planned target by the arm's tracking lag (`lag`: per action dimension the
    /// factor `λ − 1` of [`demospeedup_core::tracking::lead_steps`], 0 for none): the target a[i]
    /// of an arm standing at frame x is trained as `a[i] + lag · (q[i] − q[x])`, q the state's
    /// same dimension, so the accelerated arm trails its command no further than the
    /// demonstrations' did. With `only`, a target is led only where `only[e][i]` (its frame
    /// casual, `--lag-lead casual`).
    pub fn with_lead(
        mut self,
        ds: &Dataset,
        norm: &Normalizer,
        lag: &[f64],
        only: Option<Vec<Vec<bool>>>,
    ) -> Result<Self, PolicyError> {
        if let Some(m) = &only {
            if m.len() != ds.episodes.len()
                || m.iter().zip(&ds.episodes).any(|(m, e)| m.len() != e.len())
            {
                return Err(PolicyError::Input(
                    "tracking lead: the frames to lead do not match the dataset's episodes".into(),
                ));
            }
        }
        let (s, _, a) = self.dims;
        if self.plans.is_none() {
            return Err(PolicyError::Input(
                "a tracking lead needs a plan: it leads accelerated targets".into(),
            ));
        }
        if lag.len() != a || lag.iter().enumerate().any(|(d, &l)| l != 0.0 && d >= s) {
            return Err(PolicyError::Input(format!(
                "tracking lead: expected {a} lags, each led dimension below the state's {s}, found {} lags",
                lag.len()
            )));
        }
        let lead = ds
            .episodes
            .iter()
            .map(|e| {
                (0..e.len())
                    .flat_map(|t| {
                        let q = e.state.row(t);
                        (0..a).map(move |d| match lag[d] {
                            0.0 => 0.0,
                            l => (l * q[d] as f64 / norm.action.scale[d] as f64) as f32,
                        })
                    })
                    .collect()
            })
            .collect();
        self.lead = Some(lead);
        self.led = only;
        Ok(self)
    }

    /// Gives every frame the observations (and past targets) of `steps` control steps before
    /// it, as Diffusion Policy with `n_obs_steps` To = steps + 1 sees them. One control step
    /// before frame t is frame t − 1 on the demonstrations; on a plan's accelerated episodes it
    /// is the earliest frame one step of whose walk reaches t (its first target ≥ t − 1), and
    /// on the walk alone ([`Self::with_frames`]) the walk's frame before t. Steps before frame 0
    /// repeat frame 0's observation, and their targets are padding (LeRobot).
    pub fn with_history(mut self, steps: usize) -> Self {
        self.history = steps;
        self.previous = match (&self.plans, steps) {
            (Some(plans), 1..) => Some(plans.iter().map(previous_frames).collect()),
            _ => None,
        };
        self
    }

    /// Past observation steps per frame ([`Self::with_history`]).
    pub fn history(&self) -> usize {
        self.history
    }

    /// The frame one control step before frame `t` ≥ 1 of episode `e`: on the walk alone
    /// ([`Self::with_frames`]) the walk's frame before it, else as [`Self::with_history`] says.
    fn step_before(&self, e: usize, t: usize) -> usize {
        if let Some(walk) = &self.frames {
            if let Ok(i @ 1..) = walk[e].binary_search(&t) {
                return walk[e][i - 1];
            }
        }
        match &self.previous {
            Some(p) => p[e][t],
            None => t - 1,
        }
    }

    /// The observation frames of the `history` steps before frame t, oldest first, each with
    /// whether it lies before frame 0 (then it is frame 0).
    fn past(&self, e: usize, t: usize) -> Vec<(usize, bool)> {
        let mut out = Vec::with_capacity(self.history);
        let (mut f, mut before) = (t, false);
        for _ in 0..self.history {
            match f {
                0 => before = true,
                _ => f = self.step_before(e, f),
            }
            out.push((f, before));
        }
        out.reverse();
        out
    }

    /// Trains on these frames of each episode only (the ablation without
    /// replicate-before-downsample: the observations of the walk from frame 0).
    pub fn with_frames(mut self, frames: Vec<Vec<usize>>) -> Result<Self, PolicyError> {
        if frames.len() != self.episodes.len() {
            return Err(PolicyError::Input(format!(
                "training frames of {} episodes for a dataset of {}",
                frames.len(),
                self.episodes.len()
            )));
        }
        for (e, f) in frames.iter().enumerate() {
            if let Some(&t) = f.iter().find(|&&t| t >= self.episodes[e].len) {
                return Err(PolicyError::Input(format!(
                    "training frame {t} of episode {e}: the episode has {} frames",
                    self.episodes[e].len
                )));
            }
        }
        self.frames = Some(frames);
        Ok(self)
    }

    /// Frames of the given episodes as (episode, t).
    pub fn frames_of(&self, episodes: &[usize]) -> Vec<(usize, usize)> {
        episodes
            .iter()
            .flat_map(|&e| {
                let ts: Vec<usize> = match &self.frames {
                    Some(f) => f[e].clone(),
                    None => (0..self.episodes[e].len).collect(),
                };
                ts.into_iter().map(move |t| (e, t))
            })
            .collect()
    }

    /// Number of episodes.
    pub fn episodes(&self) -> usize {
        self.episodes.len()
    }

    /// The K targets of (episode, t) and their pad flags.
    fn targets(&self, e: usize, t: usize) -> (Vec<usize>, Vec<bool>) {
        match &self.plans {
            Some(p) => {
                let (i, pad) = p[e].chunk_of(t);
                (i.to_vec(), pad.to_vec())
            }
            None => {
                let len = self.episodes[e].len;
                (0..self.chunk)
                    .map(|k| ((t + k).min(len - 1), t + k >= len))
                    .unzip()
            }
        }
    }

    /// The observation window of frames `range` of episode `e`: the history's steps, oldest
    /// first, then the frames themselves ([`Self::with_history`]).
    pub fn observation_window(&self, e: usize, range: std::ops::Range<usize>) -> Vec<Obs> {
        let frames: Vec<(usize, usize)> = range.map(|t| (e, t)).collect();
        let mut out = self.history_obs(&frames, &self.pasts(&frames));
        out.push(self.obs(&frames));
        out
    }

    /// [`Self::past`] of every frame.
    fn pasts(&self, frames: &[(usize, usize)]) -> Vec<Vec<(usize, bool)>> {
        frames.iter().map(|&(e, t)| self.past(e, t)).collect()
    }

    /// The history's observations of `frames` (whose [`Self::pasts`] are `past`), oldest step
    /// first.
    fn history_obs(&self, frames: &[(usize, usize)], past: &[Vec<(usize, bool)>]) -> Vec<Obs> {
        (0..self.history)
            .map(|j| {
                let at: Vec<(usize, usize)> = frames
                    .iter()
                    .zip(past)
                    .map(|(&(e, _), p)| (e, p[j].0))
                    .collect();
                self.obs(&at)
            })
            .collect()
    }

    /// Observations of the given (episode, t) frames.
    fn obs(&self, frames: &[(usize, usize)]) -> Obs {
        let (s, en, _) = self.dims;
        let b = frames.len();
        let gather = |d: usize, pick: &dyn Fn(&Prepared) -> Option<&Vec<f32>>| -> Option<Tensor> {
            let mut v = Vec::with_capacity(b * d);
            for &(e, t) in frames {
                v.extend_from_slice(&pick(&self.episodes[e])?[t * d..(t + 1) * d]);
            }
            (d > 0).then(|| Tensor::from_slice(&v).view([b as i64, d as i64]))
        };
        let images = self.images.as_ref().map(|img| {
            let n = img.frame_bytes();
            let mut px = Vec::with_capacity(b * n);
            for &(e, t) in frames {
                if let Some(v) = &self.episodes[e].images {
                    px.extend_from_slice(&v[t * n..(t + 1) * n]);
                }
            }
            img.tensor(&px, b)
        });
        Obs {
            state: gather(s, &|p| Some(&p.state)).expect("a state per frame"),
            env_state: gather(en, &|p| p.env_state.as_ref()),
            images,
        }
    }

    /// Frames of episode `e`.
    pub fn episode_len(&self, e: usize) -> usize {
        self.episodes[e].len
    }

    /// Assembles a batch.
    pub fn batch(&self, frames: &[(usize, usize)]) -> Batch {
        let (_, _, a) = self.dims;
        let k = self.history + self.chunk;
        let b = frames.len();
        let (mut action, mut pad) = (Vec::with_capacity(b * k * a), Vec::with_capacity(b * k));
        let past = self.pasts(frames);
        for (&(e, t), steps) in frames.iter().zip(&past) {
            let ep = &self.episodes[e];
            let (mut idx, mut p) = (Vec::with_capacity(k), Vec::with_capacity(k));
            // Each target's frame where the arm stands when it is commanded (the lead's x).
            let mut at = Vec::with_capacity(k);
            for &(f, before) in steps {
                // A past step's target: the first of its own chunk.
                idx.push(self.targets(e, f).0[0]);
                p.push(before);
                at.push(f);
            }
            let (now, now_pad) = self.targets(e, t);
            at.push(t);
            at.extend(
                now.iter()
                    .take(now.len() - 1)
                    .map(|&i| (i + 1).min(ep.len - 1)),
            );
            idx.extend(now);
            p.extend(now_pad);
            for (&i, &x) in idx.iter().zip(&at) {
                let target = &ep.action[i * a..(i + 1) * a];
                match &self.lead {
                    Some(lead) if self.led.as_ref().is_none_or(|m| m[e][i]) => {
                        let l = &lead[e];
                        action.extend((0..a).map(|d| target[d] + l[i * a + d] - l[x * a + d]));
                    }
                    _ => action.extend_from_slice(target),
                }
            }
            pad.extend(p.into_iter().map(u8::from));
        }
        let b = b as i64;
        Batch {
            obs: self.obs(frames),
            history: self.history_obs(frames, &past),
            action: Tensor::from_slice(&action).view([b, k as i64, a as i64]),
            action_is_pad: Tensor::from_slice(&pad)
                .view([b, k as i64])
                .to_kind(Kind::Bool),
        }
    }
}

/// Per frame t of a plan's episode, the frame one accelerated control step before it: the
/// earliest s < t whose walk's first step lands at or past t (first target + 1 ≥ t); frame 0
/// for frame 0.
fn previous_frames(plan: &EpisodePlan) -> Vec<usize> {
    let n = plan.frames();
    let mut prev: Vec<Option<usize>> = vec![None; n];
    for s in 0..n {
        let reach = (plan.chunk_of(s).0[0] + 1).min(n - 1);
        for p in prev.iter_mut().take(reach + 1).skip(s + 1) {
            p.get_or_insert(s);
        }
    }
    prev.iter()
        .enumerate()
        .map(|(t, p)| p.unwrap_or(t.saturating_sub(1)))
        .collect()
}

/// Bytes as GiB, or MiB under one GiB.
fn size_text(bytes: usize) -> String {
    let gib = bytes as f64 / (1u64 << 30) as f64;
    if gib >= 1.0 {
        format!("{gib:.1} GiB")
    } else {
        format!("{:.2} MiB", bytes as f64 / (1u64 << 20) as f64)
    }
}

/// `[T, n, H, W, 3]` bytes of the normaliser's cameras for one episode, at the policy's size
/// (resized while decoding when the dataset's differs).
fn episode_images(
    e: &demospeedup_data::Episode,
    img: &crate::normalize::ImageNorm,
    decode_threads: usize,
) -> Result<Vec<u8>, PolicyError> {
    let per = img.height * img.width * 3;
    let mut streams = Vec::with_capacity(img.cameras.len());
    for name in &img.cameras {
        let cam = e
            .cameras
            .iter()
            .find(|c| camera_matches(&c.name, name))
            .ok_or_else(|| {
                PolicyError::file(
                    &e.source,
                    format!("camera `{name}`: expected (the policy sees it), not found"),
                )
            })?;
        let (h, w) = img.stored_size();
        if (cam.height, cam.width, cam.len()) != (h, w, e.len()) {
            return Err(PolicyError::file(
                &e.source,
                format!(
                    "camera `{name}`: expected {} frames of {}×{}, found {} of {}×{}",
                    e.len(),
                    h,
                    w,
                    cam.len(),
                    cam.height,
                    cam.width
                ),
            ));
        }
        streams.push(cam.read_all_with(img.decode_options(decode_threads))?);
    }
    if streams.len() == 1 {
        return Ok(streams.pop().expect("one stream"));
    }
    let mut out = Vec::with_capacity(e.len() * per * streams.len());
    for t in 0..e.len() {
        for s in &streams {
            out.extend_from_slice(&s[t * per..(t + 1) * per]);
        }
    }
    Ok(out)
}

/// Seeded episode split: (train, validation), each sorted. With one episode, no validation.
pub fn split_episodes(n: usize, val_fraction: f64, seed: u64) -> (Vec<usize>, Vec<usize>) {
    let mut order: Vec<usize> = (0..n).collect();
    order.shuffle(&mut ChaCha8Rng::seed_from_u64(seed));
    let n_val = if n < 2 {
        0
    } else {
        ((n as f64 * val_fraction).round() as usize).clamp(usize::from(val_fraction > 0.0), n - 1)
    };
    let mut val = order[..n_val].to_vec();
    let mut train = order[n_val..].to_vec();
    val.sort_unstable();
    train.sort_unstable();
    (train, val)
}

/// One point of the loss curve: the total and whatever named parts the family's loss has
/// (ACT: `l1`, `kld`), written as `train_<part>` keys between `train_loss` and `val_loss`.
#[derive(Debug, Clone, PartialEq)]
pub struct LossPoint {
    /// Steps done.
    pub step: usize,
    /// Mean training loss since the previous point.
    pub train_loss: f64,
    /// Mean of each named part of the training loss since the previous point, in the family's
    /// order.
    pub parts: Vec<(String, f64)>,
    /// Validation loss at this step (no dropout), if there is a validation set.
    pub val_loss: Option<f64>,
}

impl LossPoint {
    /// The mean of part `name` (e.g. `kld`), if the family's loss has it.
    pub fn part(&self, name: &str) -> Option<f64> {
        self.parts.iter().find(|(n, _)| n == name).map(|(_, v)| *v)
    }
}

impl Serialize for LossPoint {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let mut m = s.serialize_map(Some(3 + self.parts.len()))?;
        m.serialize_entry("step", &self.step)?;
        m.serialize_entry("train_loss", &self.train_loss)?;
        for (name, v) in &self.parts {
            m.serialize_entry(&format!("train_{name}"), v)?;
        }
        m.serialize_entry("val_loss", &self.val_loss)?;
        m.end()
    }
}

impl<'de> Deserialize<'de> for LossPoint {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Visit;
        impl<'de> serde::de::Visitor<'de> for Visit {
            type Value = LossPoint;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a loss point (step, train_loss, train_<part>…, val_loss)")
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(
                self,
                mut a: A,
            ) -> Result<LossPoint, A::Error> {
                let (mut step, mut train_loss, mut val_loss) = (None, None, None);
                let mut parts = Vec::new();
                while let Some(key) = a.next_key::<String>()? {
                    match key.as_str() {
                        "step" => step = Some(a.next_value()?),
                        "train_loss" => train_loss = Some(a.next_value()?),
                        "val_loss" => val_loss = Some(a.next_value()?),
                        k => match k.strip_prefix("train_") {
                            Some(part) => parts.push((part.to_string(), a.next_value()?)),
                            None => {
                                a.next_value::<serde::de::IgnoredAny>()?;
                            }
                        },
                    }
                }
                Ok(LossPoint {
                    step: step.ok_or_else(|| serde::de::Error::missing_field("step"))?,
                    train_loss: train_loss
                        .ok_or_else(|| serde::de::Error::missing_field("train_loss"))?,
                    parts,
                    val_loss: val_loss.unwrap_or(None),
                })
            }
        }
        d.deserialize_map(Visit)
    }
}

/// A batch's loss as a family computes it: the tensor to minimise and its named parts.
pub struct FamilyLoss {
    /// The total, with gradients.
    pub total: Tensor,
    /// Named parts for the loss curve (ACT: `l1`, `kld`), in a fixed order.
    pub parts: Vec<(&'static str, f64)>,
}

/// A policy family as the training loop sees it.
pub trait Trainable {
    /// The loss on batch `b`. `rng` is the step's generator after the batch's frames were drawn
    /// (or validation's own): the family draws its randomness from it in a fixed order. `train`
    /// switches dropout; `warmup` ∈ (0, 1] scales a regulariser during a warm-up (ACT: the KL).
    fn batch_loss(&self, b: &Batch, rng: &mut ChaCha8Rng, train: bool, warmup: f64) -> FamilyLoss;
}

impl Trainable for Act {
    fn batch_loss(&self, b: &Batch, rng: &mut ChaCha8Rng, train: bool, warmup: f64) -> FamilyLoss {
        // Latent noise first, then (training only) the dropout stream's seed.
        let noise = normals(rng, b.action.size()[0] as usize, self.config().latent_dim);
        if train {
            self.seed_dropout(rng.gen());
        }
        let out = self.forward(
            &b.obs.state,
            b.obs.env_state.as_ref(),
            b.obs.images.as_ref(),
            &b.action,
            &b.action_is_pad,
            &noise,
            train,
        );
        let ActLoss { l1, kld, loss } = self.loss(&out, &b.action, &b.action_is_pad, warmup);
        FamilyLoss {
            total: loss,
            parts: vec![("l1", l1), ("kld", kld)],
        }
    }
}

/// What a checkpoint remembers besides the weights.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainState {
    /// Steps done.
    pub step: usize,
    /// The minimum validation loss so far and its step.
    pub best: Option<(f64, usize)>,
    /// The loss curve.
    pub history: Vec<LossPoint>,
    /// Training episodes.
    pub train_episodes: Vec<usize>,
    /// Validation episodes.
    pub val_episodes: Vec<usize>,
}

/// Shown while training.
#[derive(Debug, Clone, Copy)]
pub struct Progress {
    /// Steps done.
    pub step: usize,
    /// Steps in all.
    pub steps: usize,
    /// Latest mean training loss.
    pub loss: f64,
    /// Latest validation loss.
    pub val_loss: Option<f64>,
}

/// AdamW (PyTorch's formulas), with its moments saved in checkpoints.
struct AdamW {
    params: Vec<(String, Tensor)>,
    m: Vec<Tensor>,
    v: Vec<Tensor>,
    step: i64,
    betas: [f64; 2],
    /// As large as the largest parameter, for the update's intermediates: without it every step
    /// allocates (and page-faults in) ~7 temporaries per parameter — for the `paper` U-Net,
    /// 84 MB apiece.
    scratch: Tensor,
}

const EPS: f64 = 1e-8;

/// The first `g.numel()` elements of `scratch`, shaped as `g`.
fn shaped(scratch: &Tensor, g: &Tensor) -> Tensor {
    scratch
        .narrow(0, 0, g.numel() as i64)
        .view(g.size().as_slice())
}

/// One AdamW update of `p` (PyTorch's formulas, bias-corrected), its intermediates written into
/// `s` (shaped as `p`). The operations are those of
/// `m ← β₁m + g(1−β₁); v ← β₂v + g·g(1−β₂); p ← p(1−lr·wd) − lr/bc₁ · m / (√v/√bc₂ + ε)` written
/// out-of-place, so the result is the same to the bit (tested) without the temporaries.
#[allow(clippy::too_many_arguments)]
fn adamw_step(
    p: &mut Tensor,
    g: &Tensor,
    m: &mut Tensor,
    v: &mut Tensor,
    s: &Tensor,
    [beta1, beta2]: [f64; 2],
    [bc1, bc2]: [f64; 2],
    lr: f64,
    wd: f64,
) {
    let mut s = s.shallow_clone();
    let _ = p.g_mul_scalar_(1.0 - lr * wd);
    let _ = m.g_mul_scalar_(beta1);
    s.copy_(g);
    let _ = s.g_mul_scalar_(1.0 - beta1);
    let _ = m.g_add_(&s);
    let _ = v.g_mul_scalar_(beta2);
    let _ = g.mul_out(&s, g);
    let _ = s.g_mul_scalar_(1.0 - beta2);
    let _ = v.g_add_(&s);
    let _ = v.sqrt_out(&s);
    let _ = s.g_div_scalar_(bc2.sqrt());
    let _ = s.g_add_scalar_(EPS);
    let _ = m.div_out(&s, &s);
    let _ = s.g_mul_scalar_(-lr / bc1);
    let _ = p.g_add_(&s);
}

impl AdamW {
    fn new(vs: &VarStore, betas: [f64; 2]) -> Self {
        let params: Vec<(String, Tensor)> = named_variables(vs)
            .into_iter()
            .filter(|(_, t)| t.requires_grad())
            .collect();
        let m = params.iter().map(|(_, p)| p.zeros_like()).collect();
        let v = params.iter().map(|(_, p)| p.zeros_like()).collect();
        let numel = params.iter().map(|(_, p)| p.numel()).max().unwrap_or(0);
        let (kind, device) = params
            .first()
            .map_or((Kind::Float, tch::Device::Cpu), |(_, p)| {
                (p.kind(), p.device())
            });
        Self {
            params,
            m,
            v,
            step: 0,
            betas,
            scratch: Tensor::empty([numel as i64], (kind, device)),
        }
    }

    fn zero_grad(&mut self) {
        for (_, p) in &mut self.params {
            p.zero_grad();
        }
    }

    /// Clips the global gradient norm to `max` and returns the norm before clipping.
    fn clip(&self, max: f64) -> f64 {
        let _g = tch::no_grad_guard();
        let grads: Vec<Tensor> = self
            .params
            .iter()
            .map(|(_, p)| p.grad())
            .filter(Tensor::defined)
            .collect();
        if grads.is_empty() {
            return 0.0;
        }
        let sq: Vec<Tensor> = grads
            .iter()
            .map(|g| {
                let s = shaped(&self.scratch, g);
                g.pow_tensor_scalar_out(&s, 2).sum(Kind::Float)
            })
            .collect();
        let norm = Tensor::stack(&sq, 0)
            .sum(Kind::Float)
            .sqrt()
            .double_value(&[]);
        if max > 0.0 {
            let coef = max / (norm + 1e-6);
            if coef < 1.0 {
                for mut g in grads {
                    let _ = g.g_mul_scalar_(coef);
                }
            }
        }
        norm
    }

    /// One step: `lr_backbone` for the image backbone's parameters, `lr` for the rest.
    fn update(&mut self, lr: f64, lr_backbone: f64, wd: f64) {
        let _g = tch::no_grad_guard();
        let scratch = &self.scratch;
        self.step += 1;
        let [beta1, beta2] = self.betas;
        let bc1 = 1.0 - beta1.powi(self.step as i32);
        let bc2 = 1.0 - beta2.powi(self.step as i32);
        for ((name, p), (m, v)) in self
            .params
            .iter_mut()
            .zip(self.m.iter_mut().zip(self.v.iter_mut()))
        {
            let g = p.grad();
            if !g.defined() {
                continue;
            }
            let lr = if name.starts_with("model.backbone.") {
                lr_backbone
            } else {
                lr
            };
            adamw_step(
                p,
                &g,
                m,
                v,
                &shaped(scratch, &g),
                [beta1, beta2],
                [bc1, bc2],
                lr,
                wd,
            );
        }
    }

    fn save(&self, path: &Path) -> Result<(), PolicyError> {
        let mut named = Vec::with_capacity(2 * self.params.len() + 1);
        for ((n, _), (m, v)) in self.params.iter().zip(self.m.iter().zip(&self.v)) {
            named.push((format!("exp_avg.{n}"), m.shallow_clone()));
            named.push((format!("exp_avg_sq.{n}"), v.shallow_clone()));
        }
        named.push(("step".into(), Tensor::from_slice(&[self.step])));
        save_tensors(path, &named)
    }

    fn load(&mut self, path: &Path) -> Result<(), PolicyError> {
        let file = read_tensors(path)?;
        let get = |k: String| {
            file.get(&k).map(Tensor::shallow_clone).ok_or_else(|| {
                PolicyError::file(
                    path,
                    format!("tensor `{k}`: expected in the optimizer state, not found"),
                )
            })
        };
        let _g = tch::no_grad_guard();
        for ((n, _), (m, v)) in self
            .params
            .iter()
            .zip(self.m.iter_mut().zip(self.v.iter_mut()))
        {
            m.copy_(&get(format!("exp_avg.{n}"))?);
            v.copy_(&get(format!("exp_avg_sq.{n}"))?);
        }
        self.step = get("step".into())?.int64_value(&[0]);
        Ok(())
    }
}

/// The moving average of every variable of a store (Chi's `EMAModel`: trainable ones averaged,
/// the rest copied).
struct Ema {
    config: EmaConfig,
    vars: Vec<Tensor>,
    shadow: Vec<Tensor>,
}

impl Ema {
    fn new(vs: &VarStore, config: EmaConfig) -> Self {
        let _g = tch::no_grad_guard();
        let vars: Vec<Tensor> = named_variables(vs).into_iter().map(|(_, t)| t).collect();
        let shadow = vars.iter().map(|v| v.detach().copy()).collect();
        Self {
            config,
            vars,
            shadow,
        }
    }

    /// Update `k` (0-based): `shadow ← decay·shadow + (1 − decay)·weights`.
    fn update(&mut self, k: usize) {
        let _g = tch::no_grad_guard();
        let decay = self.config.decay(k);
        for (v, s) in self.vars.iter().zip(self.shadow.iter_mut()) {
            if v.requires_grad() {
                // s + (1 − d)(v − s): one pass, no temporary.
                let _ = s.lerp_(v, 1.0 - decay);
            } else {
                s.copy_(v);
            }
        }
    }

    /// Exchanges the store's weights and the average (twice restores them); the tensors keep
    /// their storage, so the optimiser's references stay valid.
    fn swap(&mut self) {
        let _g = tch::no_grad_guard();
        for (v, s) in self.vars.iter_mut().zip(self.shadow.iter_mut()) {
            let held = v.detach().copy();
            v.copy_(s);
            s.copy_(&held);
        }
    }
}

/// Runs `f` with the average's weights in the store when there is one.
fn with_average<T>(
    ema: &mut Option<Ema>,
    f: impl FnOnce() -> Result<T, PolicyError>,
) -> Result<T, PolicyError> {
    if let Some(e) = ema.as_mut() {
        e.swap();
    }
    let out = f();
    if let Some(e) = ema.as_mut() {
        e.swap();
    }
    out
}

fn step_rng(seed: u64, step: usize) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(step as u64 + 1);
    r
}

/// `[n, d]` standard normals from `rng`.
pub fn normals(rng: &mut impl Rng, n: usize, d: usize) -> Tensor {
    let v: Vec<f32> = (0..n * d)
        .map(|_| rng.sample(rand_distr::StandardNormal))
        .collect();
    Tensor::from_slice(&v).view([n as i64, d as i64])
}

/// Where the checkpoints of a training run live.
#[derive(Debug, Clone)]
pub struct CheckpointDir(pub PathBuf);

impl CheckpointDir {
    /// `<dir>/last` (weights, optimizer, state) and `<dir>/best` (weights).
    pub fn last(&self) -> PathBuf {
        self.0.join("last")
    }
    /// The minimum-validation-loss weights.
    pub fn best(&self) -> PathBuf {
        self.0.join("best")
    }
    /// Whether a resumable checkpoint exists.
    pub fn resumable(&self) -> bool {
        self.last().join("state.json").is_file()
    }
}

/// Where `last` keeps the trained weights when `model.safetensors` holds their average.
const TRAINED_WEIGHTS: &str = "train.safetensors";

fn write_last(
    dir: &CheckpointDir,
    vs: &mut VarStore,
    ema: &mut Option<Ema>,
    opt: &AdamW,
    state: &TrainState,
) -> Result<(), PolicyError> {
    // The files go into a fresh folder that replaces `last` by renames, so a kill leaves
    // either the old or the new checkpoint, never a mix. `model.safetensors` is always what
    // inference loads (the average, with one); the trained weights go beside it to resume.
    let tmp = dir.0.join(".last.tmp");
    let old = dir.0.join(".last.old");
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp).map_err(|e| PolicyError::file(&tmp, e))?;
    if ema.is_some() {
        save_weights(vs, &tmp.join(TRAINED_WEIGHTS))?;
    }
    with_average(ema, || save_weights(vs, &tmp.join("model.safetensors")))?;
    opt.save(&tmp.join("optimizer.safetensors"))?;
    let json = serde_json::to_string_pretty(state).map_err(|e| PolicyError::file(&tmp, e))?;
    std::fs::write(tmp.join("state.json"), json).map_err(|e| PolicyError::file(&tmp, e))?;
    let last = dir.last();
    let _ = std::fs::remove_dir_all(&old);
    if last.exists() {
        std::fs::rename(&last, &old).map_err(|e| PolicyError::file(&last, e))?;
    }
    std::fs::rename(&tmp, &last).map_err(|e| PolicyError::file(&last, e))?;
    let _ = std::fs::remove_dir_all(&old);
    Ok(())
}

/// The loss of one batch (`noise`: the CVAE's ε; `train` switches dropout).
fn validation_loss(
    model: &impl Trainable,
    data: &TrainingData,
    frames: &[(usize, usize)],
    seed: u64,
) -> Option<f64> {
    if frames.is_empty() {
        return None;
    }
    let _g = tch::no_grad_guard();
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x7661_6c69_6461_7465);
    let (mut sum, mut n) = (0.0, 0usize);
    for part in frames.chunks(256) {
        let b = data.batch(part);
        sum += model
            .batch_loss(&b, &mut rng, false, 1.0)
            .total
            .double_value(&[])
            * part.len() as f64;
        n += part.len();
    }
    Some(sum / n as f64)
}

/// Trains `model` (any family; its weights live in `vs`) and writes checkpoints under `dir`;
/// with `resume` and a `last` checkpoint there, continues from it. Returns the final state.
pub fn train(
    model: &impl Trainable,
    vs: &mut VarStore,
    data: &TrainingData,
    cfg: &TrainConfig,
    dir: &CheckpointDir,
    resume: bool,
    progress: &mut dyn FnMut(Progress),
) -> Result<TrainState, PolicyError> {
    if cfg.batch_size == 0 || cfg.steps == 0 || cfg.val_every == 0 || cfg.checkpoint_every == 0 {
        return Err(PolicyError::Config {
            field: "steps / batch_size / val_every / checkpoint_every".into(),
            value: format!(
                "{} / {} / {} / {}",
                cfg.steps, cfg.batch_size, cfg.val_every, cfg.checkpoint_every
            ),
            expected: "≥ 1 each".into(),
        });
    }
    let (train_eps, val_eps) = split_episodes(data.episodes(), cfg.val_fraction, cfg.seed);
    let train_frames = data.frames_of(&train_eps);
    let all_val = data.frames_of(&val_eps);
    let stride = all_val.len().div_ceil(cfg.val_frames.max(1)).max(1);
    let val_frames: Vec<_> = all_val.into_iter().step_by(stride).collect();
    let mut opt = AdamW::new(vs, cfg.betas);
    let mut ema = cfg.ema.map(|c| Ema::new(vs, c));
    let mut state = TrainState {
        step: 0,
        best: None,
        history: Vec::new(),
        train_episodes: train_eps,
        val_episodes: val_eps,
    };
    if resume && dir.resumable() {
        let last = dir.last();
        load_weights(vs, &last.join("model.safetensors"))?;
        if let Some(e) = ema.as_mut() {
            // The average was loaded into the store: move it into place, then the weights.
            e.swap();
            load_weights(vs, &last.join(TRAINED_WEIGHTS))?;
        }
        opt.load(&last.join("optimizer.safetensors"))?;
        let p = last.join("state.json");
        let text = std::fs::read_to_string(&p).map_err(|e| PolicyError::file(&p, e))?;
        let saved: TrainState =
            serde_json::from_str(&text).map_err(|e| PolicyError::file(&p, e))?;
        if (
            saved.train_episodes.as_slice(),
            saved.val_episodes.as_slice(),
        ) != (
            state.train_episodes.as_slice(),
            state.val_episodes.as_slice(),
        ) {
            return Err(PolicyError::file(&p, "field `train_episodes`: the checkpoint was trained on another split (different dataset or seed)"));
        }
        state = saved;
    }
    let (mut acc, mut acc_n) = (0.0, 0usize);
    let mut acc_parts: Vec<(&'static str, f64)> = Vec::new();
    while state.step < cfg.steps {
        let mut rng = step_rng(cfg.seed, state.step);
        let frames: Vec<(usize, usize)> = (0..cfg.batch_size)
            .map(|_| train_frames[rng.gen_range(0..train_frames.len())])
            .collect();
        let b = data.batch(&frames);
        let warmup = match cfg.kl_anneal_steps {
            0 => 1.0,
            n => ((state.step + 1) as f64 / n as f64).min(1.0),
        };
        let l = model.batch_loss(&b, &mut rng, true, warmup);
        opt.zero_grad();
        l.total.backward();
        opt.clip(cfg.grad_clip_norm);
        let f = cfg.lr_schedule.factor(state.step, cfg.steps);
        opt.update(
            cfg.lr * f,
            cfg.lr_backbone.unwrap_or(cfg.lr) * f,
            cfg.weight_decay,
        );
        if let Some(e) = ema.as_mut() {
            e.update(state.step);
        }
        let lv = l.total.double_value(&[]);
        if !lv.is_finite() {
            return Err(PolicyError::Input(format!(
                "training diverged at step {}: loss {lv} (try a lower --lr)",
                state.step
            )));
        }
        acc += lv;
        if acc_parts.is_empty() {
            acc_parts = l.parts.iter().map(|(n, _)| (*n, 0.0)).collect();
        }
        for ((_, sum), (_, v)) in acc_parts.iter_mut().zip(&l.parts) {
            *sum += v;
        }
        acc_n += 1;
        state.step += 1;
        let at_end = state.step == cfg.steps;
        if state.step.is_multiple_of(cfg.val_every) || at_end {
            let val_loss = with_average(&mut ema, || {
                Ok(validation_loss(model, data, &val_frames, cfg.seed))
            })?;
            let n = acc_n.max(1) as f64;
            state.history.push(LossPoint {
                step: state.step,
                train_loss: acc / n,
                parts: acc_parts
                    .iter()
                    .map(|(name, sum)| (name.to_string(), sum / n))
                    .collect(),
                val_loss,
            });
            let score = val_loss.unwrap_or(acc / n);
            if state.best.is_none_or(|(b, _)| score < b) {
                state.best = Some((score, state.step));
                with_average(&mut ema, || {
                    save_weights(vs, &dir.best().join("model.safetensors"))
                })?;
            }
            progress(Progress {
                step: state.step,
                steps: cfg.steps,
                loss: acc / n,
                val_loss,
            });
            (acc, acc_n) = (0.0, 0);
            acc_parts.clear();
        }
        if state.step.is_multiple_of(cfg.checkpoint_every) || at_end {
            write_last(dir, vs, &mut ema, &opt, &state)?;
        }
    }
    Ok(state)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_step_before_on_a_plan_is_the_earliest_that_reaches() {
        // First targets by hand: frame s's walk steps to first target + 1.
        let plan = EpisodePlan {
            chunk: 1,
            indices: vec![1, 2, 3, 3, 4, 5, 6, 7],
            pad: vec![false; 8],
        };
        // 0 → 2 covers 1 and 2; 1 → 3; 2 → 4; 3 → 4 again; then one frame a step.
        assert_eq!(previous_frames(&plan), [0, 0, 0, 1, 2, 4, 5, 6]);
    }

    #[test]
    fn loss_points_keep_a_familys_parts_in_order() {
        // The layout ACT's loss.json always had: parts as `train_<name>` between the totals.
        let text =
            r#"{"step":10,"train_loss":1.5,"train_l1":0.25,"train_kld":0.125,"val_loss":null}"#;
        let p: LossPoint = serde_json::from_str(text).unwrap();
        assert_eq!(p.parts, vec![("l1".into(), 0.25), ("kld".into(), 0.125)]);
        assert_eq!(
            (p.part("kld"), p.part("mse"), p.val_loss),
            (Some(0.125), None, None)
        );
        assert_eq!(serde_json::to_string(&p).unwrap(), text);
        // Another family's parts.
        let q = LossPoint {
            step: 3,
            train_loss: 2.0,
            parts: vec![("mse".into(), 2.0)],
            val_loss: Some(1.0),
        };
        let t = serde_json::to_string(&q).unwrap();
        assert_eq!(
            t,
            r#"{"step":3,"train_loss":2.0,"train_mse":2.0,"val_loss":1.0}"#
        );
        assert_eq!(serde_json::from_str::<LossPoint>(&t).unwrap(), q);
        assert!(serde_json::from_str::<LossPoint>(r#"{"train_loss":1.0}"#).is_err());
    }

    #[test]
    fn cosine_schedule_and_ema_decay_by_hand() {
        let c = LrSchedule::Cosine { warmup_steps: 4 };
        // Warm-up 0, 1/4, 2/4, 3/4; then ½(1 + cos(π·(k − 4)/8)) over the 8 steps left of 12.
        let want = [0.0, 0.25, 0.5, 0.75, 1.0];
        for (k, w) in want.iter().enumerate() {
            assert_eq!(c.factor(k, 12), *w, "step {k}");
        }
        let half = 0.5 * (1.0 + (std::f64::consts::PI / 4.0).cos());
        assert!((c.factor(6, 12) - half).abs() < 1e-15);
        assert!((c.factor(8, 12) - 0.5).abs() < 1e-15);
        assert!(c.factor(12, 12).abs() < 1e-15);
        // No warm-up: the first update already runs at the full rate.
        assert_eq!(LrSchedule::Cosine { warmup_steps: 0 }.factor(0, 10), 1.0);
        assert_eq!(LrSchedule::Constant.factor(7, 10), 1.0);
        // Chi's EMA: 0 for the first two updates, then 1 − k^−0.75, at most 0.9999.
        let e = EmaConfig::chi();
        assert_eq!((e.decay(0), e.decay(1)), (0.0, 0.0));
        assert!((e.decay(2) - (1.0 - 2f64.powf(-0.75))).abs() < 1e-15);
        assert!((e.decay(2) - 0.405_396_442_2).abs() < 1e-9);
        assert!((e.decay(100) - 0.968_377_223_4).abs() < 1e-9);
        assert_eq!(e.decay(1_000_000_000), 0.9999);
    }

    #[test]
    fn a_config_without_the_new_fields_reads_as_before() {
        // ACT's policy.json files predate betas / schedules / EMA: they read with the defaults
        // and write back without them (so their bytes and cell names do not change).
        let old = serde_json::to_value(TrainConfig::default()).unwrap();
        assert!(
            old.get("betas").is_none()
                && old.get("lr_schedule").is_none()
                && old.get("ema").is_none()
        );
        let back: TrainConfig = serde_json::from_value(old).unwrap();
        assert_eq!(back, TrainConfig::default());
        let dp = TrainConfig {
            betas: [0.95, 0.999],
            lr_schedule: LrSchedule::Cosine { warmup_steps: 500 },
            ema: Some(EmaConfig::chi()),
            ..TrainConfig::default()
        };
        let v = serde_json::to_value(&dp).unwrap();
        assert_eq!(
            v["lr_schedule"],
            serde_json::json!({"kind": "cosine", "warmup_steps": 500})
        );
        assert_eq!(serde_json::from_value::<TrainConfig>(v).unwrap(), dp);
    }

    #[test]
    fn adamw_without_temporaries_is_the_same_to_the_bit() {
        // The update as it was written before the scratch buffer (out-of-place temporaries):
        // ACT's weights must not move by a bit.
        let reference = |p: &mut Tensor, g: &Tensor, m: &mut Tensor, v: &mut Tensor, step: i32| {
            let (b1, b2, lr, wd) = (0.9f64, 0.999f64, 3e-4, 1e-4);
            let (bc1, bc2) = (1.0 - b1.powi(step), 1.0 - b2.powi(step));
            let _ = p.g_mul_scalar_(1.0 - lr * wd);
            let _ = m.g_mul_scalar_(b1);
            let _ = m.g_add_(&(g * (1.0 - b1)));
            let _ = v.g_mul_scalar_(b2);
            let _ = v.g_add_(&(g * g * (1.0 - b2)));
            let denom = v.sqrt() / bc2.sqrt() + EPS;
            let _ = p.g_add_(&(&*m / denom * (-lr / bc1)));
        };
        tch::manual_seed(11);
        let opts = (Kind::Float, tch::Device::Cpu);
        let mut p1 = Tensor::randn([37, 5], opts);
        let (mut m1, mut v1) = (p1.zeros_like(), p1.zeros_like());
        let (mut p2, mut m2, mut v2) = (p1.copy(), m1.copy(), v1.copy());
        let scratch = Tensor::empty([400], opts);
        for step in 1..=5 {
            let g = Tensor::randn([37, 5], opts) * 10f64.powi(step - 3);
            reference(&mut p1, &g, &mut m1, &mut v1, step);
            let (b1, b2) = (0.9f64, 0.999f64);
            adamw_step(
                &mut p2,
                &g,
                &mut m2,
                &mut v2,
                &shaped(&scratch, &g),
                [b1, b2],
                [1.0 - b1.powi(step), 1.0 - b2.powi(step)],
                3e-4,
                1e-4,
            );
            assert!(
                p1.equal(&p2) && m1.equal(&m2) && v1.equal(&v2),
                "step {step}"
            );
        }
    }

    #[test]
    fn split_is_seeded_and_disjoint() {
        let (t, v) = split_episodes(10, 0.2, 3);
        assert_eq!((t.len(), v.len()), (8, 2));
        assert_eq!(split_episodes(10, 0.2, 3), (t.clone(), v.clone()));
        assert!(v.iter().all(|e| !t.contains(e)));
        assert_ne!(split_episodes(10, 0.2, 4).1, v);
        assert_eq!(split_episodes(1, 0.2, 0), (vec![0], vec![]));
        assert_eq!(split_episodes(3, 0.2, 0).1.len(), 1);
    }
}
