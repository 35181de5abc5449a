//! Per-frame action entropy from a proxy policy's samples (paper Eq. 1–2).
//!
//! Input: for one episode, `S[t]` = N sampled chunks of K actions (A dims each) predicted at
//! frame t, in normalised action units ([`ChunkSamples`], layout `[T, N, K, A]`).
//! For frame t the estimator pools, from every chunk j ∈ [max(0, t−K+1), t] that covers t, the
//! N samples of the action that chunk predicts for t (chunk element t−j): M = N·min(t+1, K)
//! points in R^A, all A dims jointly.
//!
//! Every estimator needs the same kernel sums `S_i = Σ_j exp(−‖x_i − x_j‖² / (2h²))` (self term
//! included, so `S_i ≥ 1` and nothing underflows); they differ only in how S becomes H:
//!
//! | estimator | p̂(x_i) | H |
//! |---|---|---|
//! | [`Estimator::Paper`] | `S_i / (M (2π h²)^{A/2})` (normalised A-D Gaussian KDE) | `−(1/M) Σ_i ln p̂(x_i)` |
//! | [`Estimator::Official`] | `S_i / M` (unnormalised kernel, h = 1) | `−(1/M) Σ_i ln(p̂(x_i) + 1e−8)` |
//! | [`Estimator::PaperLiteral`] | `S_i / (M h √(2π))` (Eq. 1's 1-D constant) | `−Σ_i p̂ ln p̂` (Eq. 2 as printed) |
//!
//! Two estimators measure only the proxy's own sampling spread, so that the disagreement
//! between the chunks pooled at a frame (large whatever the latent does) cannot swamp it
//! (`shared/reference/entropy.md`, last section):
//! - [`Estimator::Centred`]: `Paper` on the pool with each chunk's N samples centred on their
//!   mean (x − mean_n x), i.e. only the within-chunk spread, still pooled over K chunks;
//! - [`Estimator::ChunkSpread`]: the Gaussian entropy of the N samples of the chunk predicted
//!   at t alone, averaged over its K·A values: `(1/KA) Σ_{k,a} ½ ln(2πe σ²_{k,a})`, σ² the
//!   population variance over the N samples. No kernel, no pool, no bandwidth.
//! - [`Estimator::Relative`]: the spread of `Centred`'s pool in units of the proxy's own
//!   predicted motion, per dimension: `(1/A) Σ_a [½ ln(2πe σ²_a) − ln(v_a + s_a)]`, σ²_a the
//!   variance of the centred pool, v_a = |x̄_{t,H} − x̄_{t,0}| / H the speed of chunk t's mean
//!   over its first H = [`SPEED_HORIZON`] steps, and s_a the median of v_a over the episode (a
//!   floor, so a still arm does not divide by zero). σ / v is how many control steps of timing
//!   the samples disagree by: a latent that encodes *when* (the demonstrator's varying pace)
//!   spreads the samples in proportion to the speed, so the raw spread is high wherever the arm
//!   moves fast, precision or not; in step units a consistent precision phase reads low even
//!   while it moves. No kernel, no bandwidth; scale-free in the action units.
//!
//! `Paper` is the resubstitution estimate of the differential entropy that Eq. 2 stands for; it is
//! computed in log space (`ln S_i − ln M − (A/2) ln(2πh²)`), so tight clusters cannot underflow.
//! `PaperLiteral` is kept for fidelity experiments only: it is *large* where samples agree, i.e.
//! it inverts the precision signal (`shared/reference/entropy.md`).
//!
//! The O(M²·A) pairwise sum is the hot loop: points are gathered structure-of-arrays, distances
//! and kernels are computed in f32 over the upper triangle in 8-wide lanes (AVX2+FMA when the CPU
//! has it, detected at run time), and frames run in parallel (rayon). Per-point sums and the final
//! entropy are accumulated in f64. f32 is what the official PyTorch code uses as well.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::CoreError;

/// N sampled action chunks per frame of one episode, `[T, N, K, A]` row-major, normalised units.
#[derive(Debug, Clone, PartialEq)]
pub struct ChunkSamples {
    data: Vec<f32>,
    frames: usize,
    samples: usize,
    chunk: usize,
    action_dim: usize,
}

impl ChunkSamples {
    /// Wraps `data` of shape `[frames, samples, chunk, action_dim]`.
    pub fn new(
        data: Vec<f32>,
        frames: usize,
        samples: usize,
        chunk: usize,
        action_dim: usize,
    ) -> Result<Self, CoreError> {
        let expected = frames * samples * chunk * action_dim;
        if expected == 0 || data.len() != expected {
            return Err(CoreError::Shape(format!(
                "samples [T={frames}, N={samples}, K={chunk}, A={action_dim}] need {expected} values (all dims > 0), found {}",
                data.len()
            )));
        }
        if let Some(pos) = data.iter().position(|v| !v.is_finite()) {
            let a = pos % action_dim;
            let k = (pos / action_dim) % chunk;
            let n = (pos / (action_dim * chunk)) % samples;
            let t = pos / (action_dim * chunk * samples);
            return Err(CoreError::NonFinite(format!(
                "sample value at [t={t}, n={n}, k={k}, a={a}] is {}",
                data[pos]
            )));
        }
        Ok(Self {
            data,
            frames,
            samples,
            chunk,
            action_dim,
        })
    }

    /// Number of frames T.
    pub fn frames(&self) -> usize {
        self.frames
    }
    /// Samples per frame N.
    pub fn samples(&self) -> usize {
        self.samples
    }
    /// Chunk length K.
    pub fn chunk(&self) -> usize {
        self.chunk
    }
    /// Action dimension A.
    pub fn action_dim(&self) -> usize {
        self.action_dim
    }
    /// The raw `[T, N, K, A]` values.
    pub fn as_slice(&self) -> &[f32] {
        &self.data
    }

    /// Action `a` predicted for time `j + k` by sample `n` of the chunk drawn at frame `j`.
    fn action(&self, j: usize, n: usize, k: usize) -> &[f32] {
        let off = ((j * self.samples + n) * self.chunk + k) * self.action_dim;
        &self.data[off..off + self.action_dim]
    }

    /// Number of pooled points for frame t: N·min(t+1, K).
    pub fn pool_size(&self, t: usize) -> usize {
        self.samples * (t + 1).min(self.chunk)
    }

    /// Gathers the pool of frame t structure-of-arrays: `out[d * M + m]`, M = [`Self::pool_size`].
    /// Point order: chunk j ascending, then sample n.
    pub fn gather_pool(&self, t: usize, out: &mut Vec<f32>) {
        self.gather_window(t, self.chunk, out);
    }

    /// [`Self::gather_pool`] over the chunks drawn at the last `window` (≤ K) frames; returns M.
    fn gather_window(&self, t: usize, window: usize, out: &mut Vec<f32>) -> usize {
        let window = window.min(self.chunk);
        let m = self.samples * (t + 1).min(window);
        out.clear();
        out.resize(m * self.action_dim, 0.0);
        let j0 = (t + 1).saturating_sub(window);
        let mut idx = 0;
        for j in j0..=t {
            for n in 0..self.samples {
                for (d, &v) in self.action(j, n, t - j).iter().enumerate() {
                    out[d * m + idx] = v;
                }
                idx += 1;
            }
        }
        m
    }

    /// The first `n` samples of every frame (samples are drawn per frame in order, so this is
    /// what N = n would have drawn).
    pub fn first_samples(&self, n: usize) -> Result<Self, CoreError> {
        if n == 0 || n > self.samples {
            return Err(CoreError::Config(format!(
                "cannot take {n} of {} samples per frame",
                self.samples
            )));
        }
        let per = self.chunk * self.action_dim;
        let mut data = Vec::with_capacity(self.frames * n * per);
        for t in 0..self.frames {
            let off = t * self.samples * per;
            data.extend_from_slice(&self.data[off..off + n * per]);
        }
        Self::new(data, self.frames, n, self.chunk, self.action_dim)
    }

    /// Only the action dimensions `dims` (in the order given), e.g. the arm joints without the
    /// grippers: a gripper's open/close is a step whose timing the proxy is unsure of exactly
    /// at a grasp, so its spread rises in the precision phases the entropy should find there.
    pub fn select_dims(&self, dims: &[usize]) -> Result<Self, CoreError> {
        if dims.is_empty() {
            return Err(CoreError::Config(
                "the entropy needs at least one action dimension".into(),
            ));
        }
        if let Some(&d) = dims.iter().find(|&&d| d >= self.action_dim) {
            return Err(CoreError::Config(format!(
                "action dimension {d} does not exist (the samples have A = {})",
                self.action_dim
            )));
        }
        let data = self
            .data
            .chunks_exact(self.action_dim)
            .flat_map(|row| dims.iter().map(move |&d| row[d]))
            .collect();
        Self::new(data, self.frames, self.samples, self.chunk, dims.len())
    }

    /// Each chunk's samples minus their mean over the N samples (per chunk element and dim).
    pub fn centred(&self) -> Self {
        let (n, per) = (self.samples, self.chunk * self.action_dim);
        let mut data = self.data.clone();
        for (j, frame) in data.chunks_exact_mut(n * per).enumerate() {
            for i in 0..per {
                let mean = self.element_mean(j, i);
                for s in 0..n {
                    frame[s * per + i] = (frame[s * per + i] as f64 - mean) as f32;
                }
            }
        }
        Self { data, ..*self }
    }

    /// The N samples of value `i` (= k·A + a) of chunk j.
    fn element(&self, j: usize, i: usize) -> impl Iterator<Item = f64> + '_ {
        let (n, per) = (self.samples, self.chunk * self.action_dim);
        (0..n).map(move |s| self.data[(j * n + s) * per + i] as f64)
    }

    /// The mean over the N samples of value `i` (= k·A + a) of chunk j.
    fn element_mean(&self, j: usize, i: usize) -> f64 {
        self.element(j, i).sum::<f64>() / self.samples as f64
    }

    /// [`Self::element_mean`] and the sum of the samples' squared deviations from it.
    fn element_moments(&self, j: usize, i: usize) -> (f64, f64) {
        let mean = self.element_mean(j, i);
        let squares = self.element(j, i).map(|x| (x - mean).powi(2)).sum::<f64>();
        (mean, squares)
    }

    /// Population variance over the N samples of each of chunk t's K·A values.
    fn chunk_variances(&self, t: usize) -> impl Iterator<Item = f64> + '_ {
        let n = self.samples as f64;
        (0..self.chunk * self.action_dim).map(move |i| self.element_moments(t, i).1 / n)
    }

    /// Per frame t, the mean over chunk t's K·A values of the standard deviation over its N
    /// samples (normalised action units): how far the proxy's own samples spread.
    pub fn frame_spread(&self) -> Vec<f64> {
        let per = (self.chunk * self.action_dim) as f64;
        (0..self.frames)
            .map(|t| self.chunk_variances(t).map(f64::sqrt).sum::<f64>() / per)
            .collect()
    }

    /// The proxy's sampling spread: the median over frames of [`Self::frame_spread`].
    pub fn sample_spread(&self) -> f64 {
        median_of(&mut self.frame_spread())
    }
}

/// Which entropy estimate to compute from the kernel sums (see the module table).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Estimator {
    /// Normalised Gaussian KDE, resubstitution entropy (default).
    Paper,
    /// The official code: unnormalised kernel, h = 1, `−mean ln(p + 1e−8)`.
    Official,
    /// Eq. 2 printed literally (`−Σ p ln p`, 1-D constant). Inverted signal; experiments only.
    PaperLiteral,
    /// `Paper` on the pool with each chunk's samples centred on their chunk mean.
    Centred,
    /// Gaussian entropy of the N samples of the chunk predicted at t (no pooling, no kernel).
    ChunkSpread,
    /// Gaussian entropy of `Centred`'s pool in units of the predicted speed (module docs).
    Relative,
}

impl Estimator {
    /// Whether the estimate uses the kernel bandwidth h.
    pub fn uses_bandwidth(self) -> bool {
        matches!(self, Self::Paper | Self::Centred | Self::PaperLiteral)
    }
}

/// Per-dimension variance floor of [`Estimator::ChunkSpread`] (normalised units²), so that N
/// identical samples give a finite, minimal entropy.
pub const SPREAD_FLOOR: f64 = 1e-12;

/// Steps of chunk t over which [`Estimator::Relative`] measures the predicted speed (at most
/// K − 1): long enough to average out one step's jitter, short enough to stay local (1, 5 and
/// 10 were compared on the selection seeds; BENCHMARKS.md, the labels study).
pub const SPEED_HORIZON: usize = 5;

/// Speed floor of [`Estimator::Relative`] (normalised units per step) for a dimension that never
/// moves in the episode.
pub const SPEED_FLOOR: f64 = 1e-6;

/// Kernel bandwidth h in normalised action units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Bandwidth {
    /// A fixed h (the paper and official code use 1).
    Fixed(f64),
    /// Scott's rule, computed once per dataset by [`dataset_bandwidth`].
    Scott,
    /// Silverman's rule, computed once per dataset by [`dataset_bandwidth`].
    Silverman,
}

/// Resolves a data-adaptive bandwidth once for a whole dataset.
///
/// A bandwidth that follows each frame's own spread cancels the spread and makes the entropy
/// constant (`shared/reference/entropy.md`), so the rule is applied to the dataset instead:
/// σ = √(mean over dims of the variance of all sample values), n = N·K (a full pool), d = A;
/// Scott h = σ·n^(−1/(d+4)), Silverman h = σ·(n(d+2)/4)^(−1/(d+4)).
/// Episodes are visited once, as they come, so a caller can stream them from disk. For
/// [`Estimator::Centred`] σ is that of the centred samples, the points its kernel sees.
pub fn dataset_bandwidth<S: std::borrow::Borrow<ChunkSamples>>(
    rule: Bandwidth,
    estimator: Estimator,
    episodes: impl IntoIterator<Item = S>,
) -> Result<f64, CoreError> {
    if let Bandwidth::Fixed(h) = rule {
        return check_bandwidth(h);
    }
    let (mut count, mut dims, mut pool) = (0usize, 0usize, 0usize);
    let mut sum: Vec<f64> = Vec::new();
    let mut sum_sq: Vec<f64> = Vec::new();
    for ep in episodes {
        let centred;
        let ep = if estimator == Estimator::Centred {
            centred = ep.borrow().centred();
            &centred
        } else {
            ep.borrow()
        };
        if dims == 0 {
            dims = ep.action_dim;
            pool = ep.samples * ep.chunk;
            sum = vec![0.0; dims];
            sum_sq = vec![0.0; dims];
        }
        if ep.action_dim != dims {
            return Err(CoreError::Shape(format!(
                "action dim {} differs from the first episode's {dims}",
                ep.action_dim
            )));
        }
        for row in ep.data.chunks_exact(dims) {
            for (d, &v) in row.iter().enumerate() {
                sum[d] += v as f64;
                sum_sq[d] += (v as f64) * (v as f64);
            }
        }
        count += ep.data.len() / dims;
    }
    if count < 2 {
        return Err(CoreError::Shape(
            "a data-adaptive bandwidth needs at least 2 sample points".into(),
        ));
    }
    let n = count as f64;
    let mean_var = (0..dims)
        .map(|d| (sum_sq[d] / n - (sum[d] / n).powi(2)).max(0.0))
        .sum::<f64>()
        / dims as f64;
    let sigma = mean_var.sqrt();
    let (p, d) = (pool as f64, dims as f64);
    let factor = match rule {
        Bandwidth::Scott => p.powf(-1.0 / (d + 4.0)),
        Bandwidth::Silverman => (p * (d + 2.0) / 4.0).powf(-1.0 / (d + 4.0)),
        Bandwidth::Fixed(_) => unreachable!("handled above"),
    };
    check_bandwidth(sigma * factor)
}

fn check_bandwidth(h: f64) -> Result<f64, CoreError> {
    if h.is_finite() && h > 0.0 {
        Ok(h)
    } else {
        Err(CoreError::Config(format!(
            "bandwidth must be a finite number > 0, found {h}"
        )))
    }
}

/// How the per-frame entropy is estimated from one episode's samples.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EntropyConfig {
    /// The estimate (module table).
    pub estimator: Estimator,
    /// Kernel bandwidth h in normalised action units (unused by `Official`, which uses 1, and
    /// by `ChunkSpread`).
    pub bandwidth: f64,
    /// Pool only the chunks predicted at the last `pool_chunks` frames (None: all K that cover
    /// t). A KDE's resubstitution entropy grows with its pool size, so frames t < K, whose
    /// pools are smaller, read as more certain; a short window confines that to t < window.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pool_chunks: Option<usize>,
}

impl EntropyConfig {
    /// An estimator with a bandwidth and the full pool.
    pub fn new(estimator: Estimator, bandwidth: f64) -> Self {
        Self {
            estimator,
            bandwidth,
            pool_chunks: None,
        }
    }
}

/// Entropy of every frame of one episode. `bandwidth` is h (ignored by `Official`, which uses 1).
pub fn episode_entropy(
    samples: &ChunkSamples,
    estimator: Estimator,
    bandwidth: f64,
) -> Result<Vec<f64>, CoreError> {
    entropy_curve(samples, &EntropyConfig::new(estimator, bandwidth))
}

/// Entropy of every frame of one episode under `config`.
pub fn entropy_curve(
    samples: &ChunkSamples,
    config: &EntropyConfig,
) -> Result<Vec<f64>, CoreError> {
    let window = match config.pool_chunks {
        Some(0) => {
            return Err(CoreError::Config(
                "pool_chunks must be ≥ 1 (or absent for all K chunks)".into(),
            ))
        }
        Some(w) => w.min(samples.chunk),
        None => samples.chunk,
    };
    let estimator = config.estimator;
    if estimator == Estimator::Relative {
        return relative_curve(samples, window);
    }
    if estimator == Estimator::ChunkSpread {
        if samples.samples < 2 {
            return Err(CoreError::Config(format!(
                "the chunk-spread estimator needs N ≥ 2 samples per frame, found {}",
                samples.samples
            )));
        }
        let per = (samples.chunk * samples.action_dim) as f64;
        let c = 0.5 * (2.0 * std::f64::consts::PI * std::f64::consts::E).ln();
        return Ok((0..samples.frames)
            .into_par_iter()
            .map(|t| {
                c + samples
                    .chunk_variances(t)
                    .map(|v| 0.5 * (v + SPREAD_FLOOR).ln())
                    .sum::<f64>()
                    / per
            })
            .collect());
    }
    let h = match estimator {
        Estimator::Official => 1.0,
        _ => check_bandwidth(config.bandwidth)?,
    };
    let centred;
    let (samples, kernel) = if estimator == Estimator::Centred {
        centred = samples.centred();
        (&centred, Estimator::Paper)
    } else {
        (samples, estimator)
    };
    let a = samples.action_dim;
    Ok((0..samples.frames)
        .into_par_iter()
        .map_init(
            || (Vec::new(), Vec::new(), Vec::new()),
            |(pool, sums, scratch), t| {
                let m = samples.gather_window(t, window, pool);
                kernel_sums(pool, m, a, h, sums, scratch);
                entropy_from_sums(sums, a, h, kernel)
            },
        )
        .collect())
}

/// Entropy of one set of M points given structure-of-arrays (`points[d * M + m]`).
pub fn pool_entropy(
    points: &[f32],
    m: usize,
    estimator: Estimator,
    bandwidth: f64,
) -> Result<f64, CoreError> {
    if m == 0 || !points.len().is_multiple_of(m) {
        return Err(CoreError::Shape(format!(
            "{} values are not M = {m} points",
            points.len()
        )));
    }
    if matches!(
        estimator,
        Estimator::Centred | Estimator::ChunkSpread | Estimator::Relative
    ) {
        return Err(CoreError::Config(
            "centred, chunk-spread and relative need the chunks a pool comes from: use entropy_curve"
                .into(),
        ));
    }
    let h = match estimator {
        Estimator::Official => 1.0,
        _ => check_bandwidth(bandwidth)?,
    };
    let a = points.len() / m;
    let (mut sums, mut scratch) = (Vec::new(), Vec::new());
    kernel_sums(points, m, a, h, &mut sums, &mut scratch);
    Ok(entropy_from_sums(&sums, a, h, estimator))
}

fn entropy_from_sums(sums: &[f64], a: usize, h: f64, estimator: Estimator) -> f64 {
    let m = sums.len() as f64;
    match estimator {
        Estimator::Paper | Estimator::Centred => {
            let log_norm = m.ln() + 0.5 * a as f64 * (2.0 * std::f64::consts::PI * h * h).ln();
            sums.iter().map(|s| log_norm - s.ln()).sum::<f64>() / m
        }
        Estimator::Official => -sums.iter().map(|s| (s / m + 1e-8).ln()).sum::<f64>() / m,
        Estimator::PaperLiteral => {
            let norm = m * h * (2.0 * std::f64::consts::PI).sqrt();
            -sums
                .iter()
                .map(|s| {
                    let p = s / norm;
                    p * p.ln()
                })
                .sum::<f64>()
        }
        Estimator::ChunkSpread | Estimator::Relative => {
            unreachable!("chunk-spread and relative use no kernel sums")
        }
    }
}

/// [`Estimator::Relative`] over the chunks drawn at the last `window` frames.
fn relative_curve(samples: &ChunkSamples, window: usize) -> Result<Vec<f64>, CoreError> {
    let (n, k, a) = (samples.samples, samples.chunk, samples.action_dim);
    if n < 2 || k < 2 {
        return Err(CoreError::Config(format!(
            "the relative estimator needs N ≥ 2 samples per frame and chunks of K ≥ 2 actions, found N = {n}, K = {k}"
        )));
    }
    let horizon = SPEED_HORIZON.min(k - 1);
    // Moments of the N samples of chunk j's action for time j + kk, dimension d.
    let moments = |j: usize, kk: usize, d: usize| samples.element_moments(j, kk * a + d);
    let mean = |j: usize, kk: usize, d: usize| samples.element_mean(j, kk * a + d);
    let speed: Vec<f64> = (0..samples.frames)
        .flat_map(|t| {
            (0..a).map(move |d| (mean(t, horizon, d) - mean(t, 0, d)).abs() / horizon as f64)
        })
        .collect();
    let floor: Vec<f64> = (0..a)
        .map(|d| {
            let mut v: Vec<f64> = speed.iter().skip(d).step_by(a).copied().collect();
            median_of(&mut v) + SPEED_FLOOR
        })
        .collect();
    let c = 0.5 * (2.0 * std::f64::consts::PI * std::f64::consts::E).ln();
    Ok((0..samples.frames)
        .into_par_iter()
        .map(|t| {
            let j0 = (t + 1).saturating_sub(window);
            let count = (n * (t + 1 - j0)) as f64;
            let total: f64 = (0..a)
                .map(|d| {
                    let sq: f64 = (j0..=t).map(|j| moments(j, t - j, d).1).sum();
                    0.5 * (sq / count + SPREAD_FLOOR).ln() - (speed[t * a + d] + floor[d]).ln()
                })
                .sum();
            c + total / a as f64
        })
        .collect())
}

/// The median of `v` (reordered); 0 for an empty slice.
fn median_of(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    let m = v.len();
    if m % 2 == 1 {
        v[m / 2]
    } else {
        0.5 * (v[m / 2 - 1] + v[m / 2])
    }
}

/// `sums[i] = Σ_j exp(−‖x_i − x_j‖² / (2h²))` over all j (self included).
fn kernel_sums(
    points: &[f32],
    m: usize,
    a: usize,
    h: f64,
    sums: &mut Vec<f64>,
    scratch: &mut Vec<f32>,
) {
    let c = (1.0 / (2.0 * h * h)) as f32;
    sums.clear();
    sums.resize(m, 1.0);
    scratch.clear();
    scratch.resize(scratch_len(m, a), 0.0);
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            // SAFETY: the CPU supports AVX2 and FMA (checked just above).
            unsafe { upper_triangle_avx2(points, m, a, c, sums, scratch) };
            return;
        }
    }
    upper_triangle(points, m, a, c, sums, scratch);
}

const LANES: usize = 8;

/// Scratch layout: `[points in zero-padded rows (A × stride) | column sums (stride)]`, stride =
/// m rounded up to whole lanes plus one lane: a block starting at any j0 < m stays inside.
fn scratch_len(m: usize, a: usize) -> usize {
    let stride = m.div_ceil(LANES) * LANES + LANES;
    a * stride + stride
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn upper_triangle_avx2(
    points: &[f32],
    m: usize,
    a: usize,
    c: f32,
    sums: &mut [f64],
    scratch: &mut [f32],
) {
    upper_triangle(points, m, a, c, sums, scratch)
}

/// The pairwise loop. Row i visits j > i once, in blocks of 8 lanes whose squared distances
/// stay in registers across all A dims, and credits the kernel to both i and j (symmetry).
#[inline(always)]
fn upper_triangle(
    points: &[f32],
    m: usize,
    a: usize,
    c: f32,
    sums: &mut [f64],
    scratch: &mut [f32],
) {
    let stride = m.div_ceil(LANES) * LANES + LANES;
    let (padded, col) = scratch.split_at_mut(a * stride);
    // Copy into rows of `stride` (a whole number of lanes, zero tail) so blocks never run out.
    padded.fill(0.0);
    for d in 0..a {
        padded[d * stride..d * stride + m].copy_from_slice(&points[d * m..(d + 1) * m]);
    }
    let padded = &*padded;
    for i in 0..m.saturating_sub(1) {
        let mut row_acc = [0.0f32; LANES];
        let mut j0 = i + 1;
        while j0 < m {
            let mut acc = [0.0f32; LANES];
            for d in 0..a {
                let row = &padded[d * stride..(d + 1) * stride];
                let xi = row[i];
                let xs = &row[j0..j0 + LANES];
                for l in 0..LANES {
                    let diff = xs[l] - xi;
                    acc[l] = diff.mul_add(diff, acc[l]);
                }
            }
            let cc = &mut col[j0..j0 + LANES];
            for l in 0..LANES {
                let e = if j0 + l < m { exp_neg(acc[l] * c) } else { 0.0 };
                row_acc[l] += e;
                cc[l] += e;
            }
            j0 += LANES;
        }
        sums[i] += row_acc.iter().map(|&v| v as f64).sum::<f64>();
    }
    for (s, &cs) in sums.iter_mut().zip(col.iter()) {
        *s += cs as f64;
    }
}

/// exp(−x) for x ≥ 0 in f32, branch-free so that it vectorises: Cody–Waite reduction to
/// r ∈ [−ln2/2, ln2/2] and a degree-6 polynomial (max relative error ≈ 2e−7); exp(−x) = 0 for
/// x > 87 (below f32's normal range — negligible against the self term 1).
#[inline(always)]
fn exp_neg(x: f32) -> f32 {
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    const LN2_HI: f32 = 0.693_145_75;
    const LN2_LO: f32 = 1.428_606_8e-6;
    const MAGIC: f32 = 12_582_912.0; // 1.5 · 2^23: adding it rounds to an integer
    let y = -x.min(87.0);
    let t = y * LOG2E + MAGIC;
    let k = t - MAGIC;
    let r = y - k * LN2_HI - k * LN2_LO;
    let p = 1.0
        + r * (1.0
            + r * (0.5
                + r * (1.0 / 6.0 + r * (1.0 / 24.0 + r * (1.0 / 120.0 + r * (1.0 / 720.0))))));
    let ki = (t.to_bits() as i32).wrapping_sub(MAGIC.to_bits() as i32);
    let scale = f32::from_bits(((ki + 127) as u32) << 23);
    let v = p * scale;
    if x > 87.0 {
        0.0
    } else {
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Straightforward f64 reference of the kernel sums.
    fn reference_sums(points: &[f32], m: usize, h: f64) -> Vec<f64> {
        let a = points.len() / m;
        (0..m)
            .map(|i| {
                (0..m)
                    .map(|j| {
                        let d2: f64 = (0..a)
                            .map(|d| (points[d * m + i] as f64 - points[d * m + j] as f64).powi(2))
                            .sum();
                        (-d2 / (2.0 * h * h)).exp()
                    })
                    .sum()
            })
            .collect()
    }

    #[test]
    fn exp_neg_is_accurate() {
        for i in 0..=1740 {
            let x = i as f32 * 0.05;
            let want = (-(x as f64)).exp();
            let got = exp_neg(x) as f64;
            assert!(
                (got - want).abs() <= 3e-7 * want + 1e-38,
                "x={x} got {got} want {want}"
            );
        }
        assert_eq!(exp_neg(100.0), 0.0);
        assert_eq!(exp_neg(0.0), 1.0);
    }

    #[test]
    fn kernel_sums_match_reference() {
        for (m, h) in [
            (1, 1.0),
            (8, 0.3),
            (16, 1.0),
            (37, 0.3),
            (37, 1.0),
            (37, 2.5),
        ] {
            let a = 5;
            let points: Vec<f32> = (0..m * a)
                .map(|i| ((i * 7919 % 101) as f32 / 50.0) - 1.0)
                .collect();
            {
                let (mut sums, mut scratch) = (Vec::new(), Vec::new());
                kernel_sums(&points, m, a, h, &mut sums, &mut scratch);
                let want = reference_sums(&points, m, h);
                for (g, w) in sums.iter().zip(&want) {
                    assert!((g - w).abs() < 1e-5 * w, "h={h}: {g} vs {w}");
                }
                let (mut s2, mut scratch2) = (vec![1.0; m], vec![0.0; scratch_len(m, a)]);
                upper_triangle(
                    &points,
                    m,
                    a,
                    (1.0 / (2.0 * h * h)) as f32,
                    &mut s2,
                    &mut scratch2,
                );
                for (g, w) in s2.iter().zip(&want) {
                    assert!((g - w).abs() < 1e-5 * w, "portable path h={h}: {g} vs {w}");
                }
            }
        }
    }

    /// Two points at distance 1 in 1-D, h = 1: S = 1 + e^{−1/2} for both.
    #[test]
    fn two_points_by_hand() {
        let pts = [0.0f32, 1.0];
        let s = 1.0 + (-0.5f64).exp();
        let official = -((s / 2.0 + 1e-8).ln());
        let paper = (2.0f64).ln() + 0.5 * (2.0 * std::f64::consts::PI).ln() - s.ln();
        let p_lit = s / (2.0 * (2.0 * std::f64::consts::PI).sqrt());
        let literal = -2.0 * p_lit * p_lit.ln();
        assert!((pool_entropy(&pts, 2, Estimator::Official, 1.0).unwrap() - official).abs() < 1e-6);
        assert!((pool_entropy(&pts, 2, Estimator::Paper, 1.0).unwrap() - paper).abs() < 1e-6);
        assert!(
            (pool_entropy(&pts, 2, Estimator::PaperLiteral, 1.0).unwrap() - literal).abs() < 1e-6
        );
    }

    /// Three points in 2-D (SoA: xs then ys) at (0,0), (1,0), (0,2); h = 0.5 for the paper estimator.
    #[test]
    fn three_points_by_hand() {
        let pts = [0.0f32, 1.0, 0.0, 0.0, 0.0, 2.0];
        let h: f64 = 0.5;
        let k = |d2: f64| (-d2 / (2.0 * h * h)).exp();
        let s = [
            1.0 + k(1.0) + k(4.0),
            1.0 + k(1.0) + k(5.0),
            1.0 + k(4.0) + k(5.0),
        ];
        let norm = 3.0 * 2.0 * std::f64::consts::PI * h * h; // M (2π h²)^{A/2}, A = 2
        let want = -s.iter().map(|v| (v / norm).ln()).sum::<f64>() / 3.0;
        let got = pool_entropy(&pts, 3, Estimator::Paper, h).unwrap();
        assert!((got - want).abs() < 1e-6, "{got} vs {want}");
        let k1 = |d2: f64| (-d2 / 2.0f64).exp();
        let s1 = [
            1.0 + k1(1.0) + k1(4.0),
            1.0 + k1(1.0) + k1(5.0),
            1.0 + k1(4.0) + k1(5.0),
        ];
        let want_off = -s1.iter().map(|v| (v / 3.0 + 1e-8).ln()).sum::<f64>() / 3.0;
        let got_off = pool_entropy(&pts, 3, Estimator::Official, 123.0).unwrap();
        assert!((got_off - want_off).abs() < 1e-6, "{got_off} vs {want_off}");
    }

    fn lcg_points(m: usize, a: usize, scale: f32, seed: u64) -> Vec<f32> {
        let mut s = seed;
        (0..m * a)
            .map(|_| {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                ((s >> 40) as f32 / (1u64 << 24) as f32 - 0.5) * scale
            })
            .collect()
    }

    /// Scaling points and bandwidth by c shifts the paper (differential) entropy by exactly A·ln c.
    #[test]
    fn paper_estimator_scales_by_a_log_c() {
        let (m, a) = (60, 14);
        let pts = lcg_points(m, a, 1.0, 7);
        let base = pool_entropy(&pts, m, Estimator::Paper, 0.4).unwrap();
        for c in [0.5f32, 2.0, 3.0] {
            let scaled: Vec<f32> = pts.iter().map(|v| v * c).collect();
            let got = pool_entropy(&scaled, m, Estimator::Paper, 0.4 * c as f64).unwrap();
            let want = base + a as f64 * (c as f64).ln();
            assert!((got - want).abs() < 1e-4, "c={c}: {got} vs {want}");
        }
    }

    /// For spreads ≪ h the official estimator is ≈ (1/(2M²)) Σ_ij ‖x_i − x_j‖² = trace of the
    /// sample covariance (official-code.md §2.1), so scaling all samples by c scales it by c².
    #[test]
    fn official_estimator_small_spread_limit() {
        let (m, a) = (80, 14);
        let pts = lcg_points(m, a, 0.02, 5);
        let trace: f64 = (0..a)
            .map(|d| {
                let col: Vec<f64> = pts[d * m..(d + 1) * m].iter().map(|&v| v as f64).collect();
                let mean = col.iter().sum::<f64>() / m as f64;
                col.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / m as f64
            })
            .sum();
        let h = pool_entropy(&pts, m, Estimator::Official, 1.0).unwrap();
        assert!((h - trace).abs() < 0.01 * trace, "{h} vs trace {trace}");
        let scaled: Vec<f32> = pts.iter().map(|v| v * 3.0).collect();
        let h3 = pool_entropy(&scaled, m, Estimator::Official, 1.0).unwrap();
        assert!((h3 / h - 9.0).abs() < 0.1, "ratio {}", h3 / h);
    }

    /// Identical samples give the minimum: Paper = (A/2) ln(2πh²), Official = −ln(1 + 1e−8).
    #[test]
    fn identical_samples_give_the_minimum() {
        let (m, a) = (40, 3);
        let same: Vec<f32> = (0..a)
            .flat_map(|d| std::iter::repeat_n(d as f32 * 0.3, m))
            .collect();
        let h = 0.7f64;
        let min_paper = 0.5 * a as f64 * (2.0 * std::f64::consts::PI * h * h).ln();
        let got = pool_entropy(&same, m, Estimator::Paper, h).unwrap();
        assert!((got - min_paper).abs() < 1e-9);
        let got_off = pool_entropy(&same, m, Estimator::Official, 1.0).unwrap();
        assert!((got_off + (1.0f64 + 1e-8).ln()).abs() < 1e-12);
        let spread = lcg_points(m, a, 0.2, 3);
        assert!(pool_entropy(&spread, m, Estimator::Paper, h).unwrap() > got);
        assert!(pool_entropy(&spread, m, Estimator::Official, 1.0).unwrap() > got_off);
    }

    #[test]
    fn permutation_invariant() {
        let (m, a) = (50, 4);
        let pts = lcg_points(m, a, 2.0, 11);
        let perm: Vec<usize> = (0..m).map(|i| (i * 17 + 3) % m).collect();
        let mut permuted = vec![0.0; m * a];
        for d in 0..a {
            for (new, &old) in perm.iter().enumerate() {
                permuted[d * m + new] = pts[d * m + old];
            }
        }
        for est in [
            Estimator::Paper,
            Estimator::Official,
            Estimator::PaperLiteral,
        ] {
            let x = pool_entropy(&pts, m, est, 1.0).unwrap();
            let y = pool_entropy(&permuted, m, est, 1.0).unwrap();
            // f32 sums in another order: equal up to rounding.
            assert!(
                (x - y).abs() < 1e-7 * x.abs().max(1.0),
                "{est:?}: {x} vs {y}"
            );
        }
    }

    /// Pooling follows Eq. 1: frame t takes element t−j of every chunk j ∈ [t−K+1, t].
    #[test]
    fn pool_takes_element_t_minus_j() {
        let (t, n, k, a) = (6, 2, 3, 1);
        // value = 100·j + 10·n + (j + k): the target time is the last digit.
        let data: Vec<f32> = (0..t)
            .flat_map(|j| {
                (0..n).flat_map(move |s| (0..k).map(move |kk| (100 * j + 10 * s + j + kk) as f32))
            })
            .collect();
        let cs = ChunkSamples::new(data, t, n, k, a).unwrap();
        let mut pool = Vec::new();
        cs.gather_pool(4, &mut pool);
        assert_eq!(pool, vec![204.0, 214.0, 304.0, 314.0, 404.0, 414.0]);
        cs.gather_pool(0, &mut pool);
        assert_eq!(pool, vec![0.0, 10.0]);
        assert_eq!(cs.pool_size(1), 4);
    }

    #[test]
    fn low_spread_frames_have_low_entropy() {
        // Frames 10..20 tight (σ 0.03), the rest wide (σ 0.6): both usable estimators must see it.
        let (t, n, k, a) = (30, 6, 5, 14);
        let mut data = Vec::with_capacity(t * n * k * a);
        let mut s = 99u64;
        for j in 0..t {
            for _ in 0..n {
                for kk in 0..k {
                    let target = j + kk;
                    let sigma = if (10..20).contains(&target) {
                        0.03
                    } else {
                        0.6
                    };
                    for _ in 0..a {
                        s = s
                            .wrapping_mul(6364136223846793005)
                            .wrapping_add(1442695040888963407);
                        data.push(((s >> 40) as f32 / (1u64 << 24) as f32 - 0.5) * 3.46 * sigma);
                    }
                }
            }
        }
        let cs = ChunkSamples::new(data, t, n, k, a).unwrap();
        for est in [Estimator::Paper, Estimator::Official] {
            let h = episode_entropy(&cs, est, 1.0).unwrap();
            let max_precision = h[10..20].iter().cloned().fold(f64::MIN, f64::max);
            let min_casual = h[22..].iter().cloned().fold(f64::MAX, f64::min);
            assert!(
                max_precision < min_casual,
                "{est:?}: {max_precision} !< {min_casual}"
            );
        }
    }

    #[test]
    fn relative_by_hand() {
        // T = 2, N = 2, K = 2, A = 1: x[t][n] = [x(t + 0), x(t + 1)].
        let data = vec![0.0, 1.0, 2.0, 3.0, 1.0, 1.0, 1.0, 5.0];
        let cs = ChunkSamples::new(data, 2, 2, 2, 1).unwrap();
        // Speed (H = min(5, K − 1) = 1): chunk 0's mean goes 1 → 2, chunk 1's 1 → 3; median 1.5.
        // Frame 0 pools chunk 0's element 0 (0, 2: variance 1); frame 1 chunk 0's element 1
        // (1, 3) and chunk 1's element 0 (1, 1): variance (1 + 1 + 0 + 0) / 4 = 0.5.
        let c = 0.5 * (2.0 * std::f64::consts::PI * std::f64::consts::E).ln();
        let f = 1.5 + SPEED_FLOOR;
        let want = [
            c + 0.5 * (1.0 + SPREAD_FLOOR).ln() - (1.0 + f).ln(),
            c + 0.5 * (0.5 + SPREAD_FLOOR).ln() - (2.0 + f).ln(),
        ];
        let cfg = EntropyConfig::new(Estimator::Relative, f64::NAN);
        let got = entropy_curve(&cs, &cfg).unwrap();
        for (g, w) in got.iter().zip(want) {
            assert!((g - w).abs() < 1e-12, "{got:?} vs {want:?}");
        }
        // A window of one chunk: frame 1 sees only chunk 1's two equal samples.
        let one = EntropyConfig {
            pool_chunks: Some(1),
            ..cfg
        };
        let got = entropy_curve(&cs, &one).unwrap();
        let w1 = c + 0.5 * SPREAD_FLOOR.ln() - (2.0 + f).ln();
        assert!((got[1] - w1).abs() < 1e-9, "{got:?}");
        assert!((got[0] - want[0]).abs() < 1e-12);
        // K = 1 has no speed to measure.
        let flat = ChunkSamples::new(vec![0.0, 1.0], 1, 2, 1, 1).unwrap();
        let err = entropy_curve(&flat, &cfg).unwrap_err().to_string();
        assert!(err.contains("K ≥ 2"), "{err}");
    }

    #[test]
    fn relative_is_scale_free() {
        // Spread and speed scale together, so scaling every action (a change of units) and
        // shifting it leave the estimate unchanged, up to the floors.
        let (t, n, k, a) = (12, 4, 6, 3);
        let pts = lcg_points(t * n * k, a, 1.0, 7);
        let cs = ChunkSamples::new(pts.clone(), t, n, k, a).unwrap();
        let scaled: Vec<f32> = pts.iter().map(|v| 8.0 * v + 3.0).collect();
        let cs8 = ChunkSamples::new(scaled, t, n, k, a).unwrap();
        let cfg = EntropyConfig {
            pool_chunks: Some(4),
            ..EntropyConfig::new(Estimator::Relative, 1.0)
        };
        let (h, h8) = (
            entropy_curve(&cs, &cfg).unwrap(),
            entropy_curve(&cs8, &cfg).unwrap(),
        );
        for (x, y) in h.iter().zip(&h8) {
            assert!((x - y).abs() < 1e-4, "{x} vs {y}");
        }
        // Whereas the spread alone moves by ln 8.
        let cfg = EntropyConfig::new(Estimator::ChunkSpread, 1.0);
        let d = entropy_curve(&cs8, &cfg).unwrap()[0] - entropy_curve(&cs, &cfg).unwrap()[0];
        assert!((d - 8f64.ln()).abs() < 1e-4, "{d}");
    }

    #[test]
    fn rejects_bad_input() {
        assert!(ChunkSamples::new(vec![0.0; 5], 1, 1, 2, 3).is_err());
        let err = ChunkSamples::new(vec![0.0, f32::NAN], 1, 1, 1, 2).unwrap_err();
        assert!(err.to_string().contains("[t=0, n=0, k=0, a=1]"), "{err}");
        assert!(pool_entropy(&[0.0, 1.0], 2, Estimator::Paper, 0.0).is_err());
    }

    #[test]
    fn dataset_bandwidth_rules() {
        // One frame, N=2, K=1, A=1: values ±1 → σ = 1, n = 2, d = 1.
        let cs = ChunkSamples::new(vec![-1.0, 1.0], 1, 2, 1, 1).unwrap();
        let scott = dataset_bandwidth(Bandwidth::Scott, Estimator::Paper, [&cs]).unwrap();
        assert!((scott - 2f64.powf(-0.2)).abs() < 1e-12);
        let silverman = dataset_bandwidth(Bandwidth::Silverman, Estimator::Paper, [&cs]).unwrap();
        assert!((silverman - (2.0f64 * 3.0 / 4.0).powf(-0.2)).abs() < 1e-12);
        assert_eq!(
            dataset_bandwidth(Bandwidth::Fixed(0.5), Estimator::Paper, [&cs]).unwrap(),
            0.5
        );
        // Centred: two frames (T=2) whose samples are ±1 around 0 and around 10 → σ = 1, not
        // the raw values' σ ≈ 5.1.
        let two = ChunkSamples::new(vec![-1.0, 1.0, 9.0, 11.0], 2, 2, 1, 1).unwrap();
        let c = dataset_bandwidth(Bandwidth::Scott, Estimator::Centred, [&two]).unwrap();
        assert!((c - 2f64.powf(-0.2)).abs() < 1e-12);
        let raw = dataset_bandwidth(Bandwidth::Scott, Estimator::Paper, [&two]).unwrap();
        assert!((raw - 26f64.sqrt() * 2f64.powf(-0.2)).abs() < 1e-12);
    }

    #[test]
    fn chunk_spread_by_hand() {
        // T=2, N=2, K=1, A=2. Frame 0: samples (0, 0) and (2, 4) → variances 1 and 4;
        // frame 1: identical samples → variance 0 (floored).
        let cs =
            ChunkSamples::new(vec![0.0, 0.0, 2.0, 4.0, 1.0, 1.0, 1.0, 1.0], 2, 2, 1, 2).unwrap();
        let h = entropy_curve(&cs, &EntropyConfig::new(Estimator::ChunkSpread, 1.0)).unwrap();
        let c = 0.5 * (2.0 * std::f64::consts::PI * std::f64::consts::E).ln();
        assert!((h[0] - (c + 0.25 * (1f64.ln() + 4f64.ln()))).abs() < 1e-12);
        assert!((h[1] - (c + 0.5 * SPREAD_FLOOR.ln())).abs() < 1e-9);
        // The spread is the median over frames of the mean std: frames 1.5 and 0 → 0.75.
        assert!((cs.sample_spread() - 0.75).abs() < 1e-12);
        let one = cs.first_samples(1).unwrap();
        assert_eq!(one.as_slice(), &[0.0, 0.0, 1.0, 1.0]);
        assert!(entropy_curve(&one, &EntropyConfig::new(Estimator::ChunkSpread, 1.0)).is_err());
        assert!(cs.first_samples(3).is_err());
    }

    #[test]
    fn select_dims_keeps_the_named_dims_in_order() {
        // T=1, N=2, K=1, A=3: rows (1, 2, 3) and (4, 5, 6).
        let cs = ChunkSamples::new(vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0], 1, 2, 1, 3).unwrap();
        let two = cs.select_dims(&[2, 0]).unwrap();
        assert_eq!(two.action_dim(), 2);
        assert_eq!(two.as_slice(), &[3.0, 1.0, 6.0, 4.0]);
        // The KDE then sees only those dims: (3, 1) and (6, 4) are 3√2 apart.
        let h = episode_entropy(&two, Estimator::Paper, 1.0).unwrap();
        let want = pool_entropy(&[3.0, 6.0, 1.0, 4.0], 2, Estimator::Paper, 1.0).unwrap();
        assert!((h[0] - want).abs() < 1e-9);
        let err = cs.select_dims(&[3]).unwrap_err().to_string();
        assert!(
            err.contains("dimension 3") && err.contains("A = 3"),
            "{err}"
        );
        assert!(cs.select_dims(&[]).is_err());
    }

    #[test]
    fn centred_removes_chunk_disagreement() {
        // T=2, N=2, K=2, A=1. Chunk 0 predicts (t=0, t=1) = (±0.1, 5 ± 0.1); chunk 1 predicts
        // t=1 as −3 ± 0.1. Frame 1's pool disagrees by 8 between chunks, but centred it is the
        // four points ±0.1, ±0.1.
        let cs =
            ChunkSamples::new(vec![-0.1, 4.9, 0.1, 5.1, -3.1, 0.0, -2.9, 0.0], 2, 2, 2, 1).unwrap();
        let h = entropy_curve(&cs, &EntropyConfig::new(Estimator::Centred, 0.5)).unwrap();
        let want1 = pool_entropy(&[-0.1, 0.1, -0.1, 0.1], 4, Estimator::Paper, 0.5).unwrap();
        let want0 = pool_entropy(&[-0.1, 0.1], 2, Estimator::Paper, 0.5).unwrap();
        assert!((h[1] - want1).abs() < 1e-6 && (h[0] - want0).abs() < 1e-6);
        let raw = episode_entropy(&cs, Estimator::Paper, 0.5).unwrap();
        // Two far-apart clusters of the same shape: ln 2 more than one.
        assert!((raw[1] - h[1] - 2f64.ln()).abs() < 1e-3, "{raw:?} vs {h:?}");
        assert!(pool_entropy(&[0.0, 1.0], 2, Estimator::Centred, 1.0).is_err());
    }

    #[test]
    fn pool_window_keeps_the_latest_chunks() {
        // The same samples: with a window of 1 chunk, frame 1 pools only chunk 1's samples.
        let cs =
            ChunkSamples::new(vec![-0.1, 4.9, 0.1, 5.1, -3.1, 0.0, -2.9, 0.0], 2, 2, 2, 1).unwrap();
        let cfg = EntropyConfig {
            pool_chunks: Some(1),
            ..EntropyConfig::new(Estimator::Paper, 0.5)
        };
        let h = entropy_curve(&cs, &cfg).unwrap();
        let want = pool_entropy(&[-3.1, -2.9], 2, Estimator::Paper, 0.5).unwrap();
        assert!((h[1] - want).abs() < 1e-6);
        let zero = EntropyConfig {
            pool_chunks: Some(0),
            ..cfg
        };
        assert!(entropy_curve(&cs, &zero).is_err());
    }
}
