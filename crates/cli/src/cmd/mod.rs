//! One module per subcommand: `Args` (clap) and `run(args) -> anyhow::Result<()>`.

pub mod bench;
pub mod bench_sim;
pub mod compare;
pub mod demo;
pub mod entropy;
pub mod eval;
pub mod export;
pub mod inspect;
pub mod label;
pub mod pipeline;
pub mod plan;
pub mod record;
pub mod replay;
pub mod segment;
pub mod speed_test;
pub mod study;
pub mod train;

use std::path::Path;

use anyhow::{bail, Context, Result};
use serde_json::Value;

/// Parses a kebab-case enum name (`paper`, `official-aloha`, …) through its serde names, so the
/// CLI and the run-directory files spell every option the same way.
pub fn parse_kebab<T: serde::de::DeserializeOwned>(s: &str, choices: &[&str]) -> Result<T, String> {
    serde_json::from_value(Value::String(s.to_string())).map_err(|_| {
        format!(
            "unknown value `{s}`, expected one of: {}",
            choices.join(", ")
        )
    })
}

/// The kebab-case name of an enum value (the inverse of `parse_kebab`), as run files record it.
pub fn kebab_name<T: serde::Serialize>(v: T) -> String {
    serde_json::to_value(v)
        .ok()
        .and_then(|v| v.as_str().map(str::to_string))
        .unwrap_or_default()
}

/// Replaces the text between two marker lines of a Markdown file (the markers stay), atomically.
pub fn replace_between(file: &Path, begin: &str, end: &str, text: &str) -> Result<()> {
    let old = std::fs::read_to_string(file)
        .map_err(|e| anyhow::anyhow!("reading {}: {e}", file.display()))?;
    let (Some(a), Some(b)) = (old.find(begin), old.find(end)) else {
        anyhow::bail!(
            "{}: expected the markers `{begin}` and `{end}`",
            file.display()
        );
    };
    let out = format!("{}{begin}\n\n{text}{}", &old[..a], &old[b..]);
    demospeedup_data::write_atomic(file, out.as_bytes())?;
    Ok(())
}

/// `--vcodec`: `av1` or `h264` (FFmpeg's encoder names `libsvtav1` / `libx264` too).
pub fn parse_vcodec(s: &str) -> Result<demospeedup_data::VideoCodec, String> {
    demospeedup_data::VideoCodec::parse(s)
        .ok_or_else(|| format!("expected av1 or h264, found `{s}`"))
}

/// The largest stride `plan` takes (r_low, r_high and every constant rate).
pub const MAX_STRIDE: usize = 20;

/// An integer flag in `lo..=hi` (clap names the flag in its message).
pub fn usize_in(text: &str, lo: usize, hi: usize) -> Result<usize, String> {
    text.parse::<usize>()
        .ok()
        .filter(|v| (lo..=hi).contains(v))
        .ok_or_else(|| format!("expected an integer in {lo}..={hi}, found `{text}`"))
}

/// `--sampler` of `train`, `eval` and `label` (Diffusion Policy): `ddpm` (all T steps, the
/// official code's), `ddim:S` (S deterministic steps, the paper's S = 10) or `ddim:S:η` (η of
/// fresh noise per step, 0 ≤ η ≤ 1; the default `ddim:10:1`).
pub fn sampler(text: &str) -> Result<demospeedup_policy::diffusion::Sampler, String> {
    use demospeedup_policy::diffusion::Sampler;
    let bad = || {
        format!("expected `ddpm`, `ddim:S` or `ddim:S:η` (S steps, 0 ≤ η ≤ 1) such as `ddim:10:1`, found `{text}`")
    };
    if text == "ddpm" {
        return Ok(Sampler::Ddpm);
    }
    let rest = text.strip_prefix("ddim:").ok_or_else(bad)?;
    let (steps, eta) = match rest.split_once(':') {
        Some((s, e)) => (s, e.parse::<f64>().ok().filter(|e| (0.0..=1.0).contains(e))),
        None => (rest, Some(0.0)),
    };
    match (usize_in(steps, 1, 1000), eta) {
        (Ok(steps), Some(eta)) => Ok(Sampler::Ddim { steps, eta }),
        _ => Err(bad()),
    }
}

/// The text `sampler` reads back to `s`.
pub fn sampler_text(s: demospeedup_policy::diffusion::Sampler) -> String {
    use demospeedup_policy::diffusion::Sampler;
    match s {
        Sampler::Ddpm => "ddpm".into(),
        Sampler::Ddim { steps, eta: 0.0 } => format!("ddim:{steps}"),
        Sampler::Ddim { steps, eta } => format!("ddim:{steps}:{eta}"),
    }
}

/// `--anticipate` of `segment`, `label`, `run` and `compare`: one bound for all four, so a
/// value one accepts is never refused by another.
pub fn anticipate(text: &str) -> Result<usize, String> {
    usize_in(text, 0, 100_000)
}

/// A number flag that must satisfy `ok`; `expected` says what in the message.
fn number_where(text: &str, ok: impl Fn(f64) -> bool, expected: &str) -> Result<f64, String> {
    text.parse::<f64>()
        .ok()
        .filter(|v| ok(*v))
        .ok_or_else(|| format!("expected {expected}, found `{text}`"))
}

/// A finite number > 0 (a learning rate).
pub fn positive(text: &str) -> Result<f64, String> {
    number_where(text, |v| v.is_finite() && v > 0.0, "a finite number > 0")
}

/// A z-score cut: a finite number in [−10, 10].
pub fn z_cut(text: &str) -> Result<f64, String> {
    number_where(
        text,
        |v| (-10.0..=10.0).contains(&v),
        "a number in [−10, 10]",
    )
}

/// A finite number ≥ 0 (a weight, a decay).
pub fn non_negative(text: &str) -> Result<f64, String> {
    number_where(text, |v| v.is_finite() && v >= 0.0, "a finite number ≥ 0")
}

/// A speed-up factor: a finite number > 1.
pub fn speedup(text: &str) -> Result<f64, String> {
    number_where(text, |v| v.is_finite() && v > 1.0, "a finite number > 1")
}

/// The Isolation Forest's contamination: a share in (0, 0.5].
pub fn contamination(text: &str) -> Result<f64, String> {
    number_where(text, |v| v > 0.0 && v <= 0.5, "a share in (0, 0.5]")
}

/// A count of steps, 1..=10⁹.
pub fn steps(text: &str) -> Result<usize, String> {
    usize_in(text, 1, 1_000_000_000)
}

/// `--bandwidth` kept as typed (for config.toml), checked where clap parses it.
pub fn bandwidth_text(s: &str) -> Result<String, String> {
    parse_bandwidth(s)
        .map(|_| s.to_string())
        .map_err(|e| e.to_string())
}

/// Which action dimensions the entropy sees (`--entropy-dims`).
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum EntropyDims {
    /// All but the gripper dimensions the dataset declares ([`demospeedup_data::Dataset::gripper_dims`]);
    /// all of them where it declares none.
    Auto,
    /// Every action dimension (the paper).
    All,
    /// These dimensions, ascending.
    List(Vec<usize>),
}

impl EntropyDims {
    /// The flag's text for these dimensions (`entropy_dims` parses it back).
    pub fn arg(&self) -> String {
        match self {
            Self::Auto => "auto".into(),
            Self::All => "all".into(),
            Self::List(d) => d.iter().map(usize::to_string).collect::<Vec<_>>().join(","),
        }
    }

    /// The dimensions to keep, or None for all `a` of them; `ds` answers `auto`.
    pub fn resolve(
        &self,
        ds: Option<&demospeedup_data::Dataset>,
        a: usize,
    ) -> anyhow::Result<Option<Vec<usize>>> {
        let keep = match self {
            Self::All => return Ok(None),
            Self::List(d) => d.clone(),
            Self::Auto => {
                let Some(ds) = ds else {
                    anyhow::bail!("--entropy-dims auto needs the dataset; name the dimensions (e.g. 0-5,7-12) or `all`")
                };
                match ds.gripper_dims() {
                    Some(g) => (0..a).filter(|d| !g.contains(d)).collect(),
                    None => return Ok(None),
                }
            }
        };
        if let Some(&d) = keep.iter().find(|&&d| d >= a) {
            anyhow::bail!("--entropy-dims: dimension {d} does not exist (the actions have {a})");
        }
        Ok(if keep.is_empty() || keep.len() == a {
            None
        } else {
            Some(keep)
        })
    }
}

/// The samples as the entropy sees them: only `dims` (None: all, unchanged).
pub fn entropy_view(
    s: demospeedup_core::ChunkSamples,
    dims: Option<&[usize]>,
) -> anyhow::Result<demospeedup_core::ChunkSamples> {
    Ok(match dims {
        Some(d) => s.select_dims(d)?,
        None => s,
    })
}

/// `--pool-chunks auto`'s window for the `centred` and `relative` estimators (`relative` was
/// scored on this window only): on the selection seeds the
/// 10-chunk window ranked insertion's precision frames at AUC 0.83 against 0.71 for all K,
/// and transfer's at 0.87 against 0.85 (BENCHMARKS.md, the labels study).
pub const DEFAULT_POOL_CHUNKS: usize = 10;

/// `--precision-cut auto`'s cut for the `paper` rule with every estimator but `relative`: a cluster is precision when its mean
/// cleaned z-entropy is below 0.2 (the paper: 0). On the selection seeds it raised both
/// tasks' mean F1, on five seeds of six (BENCHMARKS.md, the labels study).
pub const DEFAULT_PAPER_CUT: f64 = 0.2;

/// `--min-cluster-size auto`'s size with `relative`: on the selection seeds it raised F1 on both
/// tasks over 5 (transfer 0.667 → 0.715, insertion 0.700 → 0.710; BENCHMARKS.md, the labels
/// study). Its curve dips briefly inside casual motion, which size-5 clusters label precision.
pub const RELATIVE_MIN_CLUSTER_SIZE: usize = 10;

/// The paper's (and the official code's) HDBSCAN min_cluster_size.
pub const PAPER_MIN_CLUSTER_SIZE: usize = 5;

/// `--smoothing auto` with `relative`: casual gaps of ≤ 10 frames closed, precision runs of
/// < 30 frames dropped. The labels came in ~6 precision pieces per episode against the
/// recorder's 2; on the selection seeds this raised F1 from 0.715 to 0.783 (transfer) and 0.710
/// to 0.732 (insertion) with ~2.0 pieces per episode (`scripts/smoothing_screen.py`, BENCHMARKS.md).
pub const RELATIVE_SMOOTHING: demospeedup_core::Smoothing = demospeedup_core::Smoothing {
    close_gap: 10,
    min_precision: 30,
};

/// `--gripper-guard auto`'s window with `relative`: every frame from 30 before each closing of
/// a gripper to its end labelled precision, because where the entropy misses a grasp the fast
/// policy rushes it. The window was chosen on the seed-100 selection labels (F1 against the
/// recorded phases, best of 0–40 on transfer); the default by the selection closed loop over
/// seeds 100, 200 and 300 (BENCHMARKS.md, "The gripper guard's selection closed loop").
pub const RELATIVE_GRIPPER_GUARD: usize = 30;

/// What the `auto` segmentation options resolve to for one estimator. `study labels` chose
/// each estimator's settings together on selection demonstrations, so they stand in one table;
/// `paper` and `official` keep the paper's pool and cluster size, so they stay the paper's and
/// the official code's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AutoDefaults {
    /// `--pool-chunks auto`: the chunks of the last W frames (None: all K).
    pub pool_chunks: Option<usize>,
    /// `--precision-cut auto` with the `paper` rule.
    pub paper_cut: f64,
    /// `--min-cluster-size auto`.
    pub min_cluster_size: usize,
    /// `--smoothing auto` (None: the paper's labels, unsmoothed).
    pub smoothing: Option<demospeedup_core::Smoothing>,
    /// `--gripper-guard auto` where the dataset names its grippers (0: the paper's labels).
    pub gripper_guard: usize,
}

impl AutoDefaults {
    /// The table.
    pub fn of(estimator: demospeedup_core::Estimator) -> Self {
        use demospeedup_core::Estimator as E;
        match estimator {
            E::Relative => Self {
                pool_chunks: Some(DEFAULT_POOL_CHUNKS),
                // The paper's own cut: with `relative`, 0.2 over-labelled transfer.
                paper_cut: 0.0,
                min_cluster_size: RELATIVE_MIN_CLUSTER_SIZE,
                smoothing: Some(RELATIVE_SMOOTHING),
                gripper_guard: RELATIVE_GRIPPER_GUARD,
            },
            E::Centred => Self {
                pool_chunks: Some(DEFAULT_POOL_CHUNKS),
                paper_cut: DEFAULT_PAPER_CUT,
                min_cluster_size: PAPER_MIN_CLUSTER_SIZE,
                smoothing: None,
                gripper_guard: 0,
            },
            E::Paper | E::Official | E::PaperLiteral | E::ChunkSpread => Self {
                pool_chunks: None,
                paper_cut: DEFAULT_PAPER_CUT,
                min_cluster_size: PAPER_MIN_CLUSTER_SIZE,
                smoothing: None,
                gripper_guard: 0,
            },
        }
    }
}

/// Which of the K chunks that cover a frame its entropy pools (`--pool-chunks`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PoolChunks {
    /// The estimator's [`AutoDefaults::pool_chunks`].
    Auto,
    /// All K chunks that cover the frame (the paper's pool).
    All,
    /// The chunks predicted at the last W frames.
    Last(usize),
}

impl PoolChunks {
    /// The window of [`demospeedup_core::entropy::EntropyConfig::pool_chunks`] (None: all K).
    pub fn resolve(self, estimator: demospeedup_core::Estimator) -> Option<usize> {
        match self {
            Self::Auto => AutoDefaults::of(estimator).pool_chunks,
            Self::All => None,
            Self::Last(w) => Some(w),
        }
    }

    /// The flag's text for a resolved window (`pool_chunks` parses it back).
    pub fn arg(window: Option<usize>) -> String {
        window.map_or("all".into(), |w| w.to_string())
    }
}

/// `--pool-chunks`: `auto`, `all`, or a window W of 1–1000 frames.
pub fn pool_chunks(text: &str) -> Result<PoolChunks, String> {
    match text {
        "auto" => Ok(PoolChunks::Auto),
        "all" => Ok(PoolChunks::All),
        _ => usize_in(text, 1, 1000).map(PoolChunks::Last).map_err(|_| {
            format!("expected `auto`, `all` or a window of 1..=1000 frames, found `{text}`")
        }),
    }
}

/// One of `--fast-seeds`: the training seed of one fast policy.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FastSeed {
    /// The demonstrations' seed (`--seed`, or each of `compare --seeds`): one training as
    /// before the option, in the same cell.
    Own,
    /// This seed.
    Fixed(u64),
}

impl FastSeed {
    /// The training seed beside demonstrations of `seed`.
    pub fn resolve(self, seed: u64) -> u64 {
        match self {
            Self::Own => seed,
            Self::Fixed(s) => s,
        }
    }

    /// The training seeds beside demonstrations of `seed` (`[seed]` when none are asked),
    /// refusing one that comes twice.
    pub fn all(list: &[FastSeed], seed: u64) -> Result<Vec<u64>> {
        let seeds: Vec<u64> = if list.is_empty() {
            vec![seed]
        } else {
            list.iter().map(|f| f.resolve(seed)).collect()
        };
        if let Some(s) = seeds
            .iter()
            .find(|s| seeds.iter().filter(|t| t == s).count() > 1)
        {
            anyhow::bail!(
                "--fast-seeds: training seed {s} comes twice beside seed {seed} (each trains one fast policy)"
            );
        }
        Ok(seeds)
    }
}

/// `--fast-seeds`: `seed` (the demonstrations' seed) or a number.
pub fn fast_seed(text: &str) -> Result<FastSeed, String> {
    match text {
        "seed" => Ok(FastSeed::Own),
        _ => text.parse().map(FastSeed::Fixed).map_err(|_| {
            format!("expected `seed` (the demonstrations' seed) or a seed number, found `{text}`")
        }),
    }
}

/// The precision rule's z-entropy cut (`--precision-cut`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PrecisionCut {
    /// The estimator's [`AutoDefaults::paper_cut`] with the `paper` rule; the official rules
    /// keep their code's cuts.
    Auto,
    /// This cut.
    Z(f64),
}

impl PrecisionCut {
    /// [`demospeedup_core::SegmentConfig::cut`] for `rule` and `estimator` (None: the rule's
    /// own cut). `auto` keeps the paper's cut 0 with `relative`: its study chose it.
    pub fn resolve(
        self,
        rule: demospeedup_core::PrecisionRule,
        estimator: demospeedup_core::Estimator,
    ) -> Option<f64> {
        let z = match self {
            Self::Auto if rule == demospeedup_core::PrecisionRule::Paper => {
                AutoDefaults::of(estimator).paper_cut
            }
            Self::Auto => return None,
            Self::Z(z) => z,
        };
        (z != rule.default_cut()).then_some(z)
    }

    /// The flag's text for a resolved cut (`precision_cut` parses it back).
    pub fn arg(cut: Option<f64>, rule: demospeedup_core::PrecisionRule) -> String {
        rule.effective_cut(cut).to_string()
    }
}

/// HDBSCAN's min_cluster_size (`--min-cluster-size`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MinClusterSize {
    /// The estimator's [`AutoDefaults::min_cluster_size`].
    Auto,
    /// This size.
    Fixed(usize),
}

impl MinClusterSize {
    /// The size for `estimator`.
    pub fn resolve(self, estimator: demospeedup_core::Estimator) -> usize {
        match self {
            Self::Auto => AutoDefaults::of(estimator).min_cluster_size,
            Self::Fixed(n) => n,
        }
    }
}

/// `--min-cluster-size`: `auto` or a size in 2..=100000.
pub fn min_cluster_size(text: &str) -> Result<MinClusterSize, String> {
    match text {
        "auto" => Ok(MinClusterSize::Auto),
        _ => usize_in(text, 2, 100000)
            .map(MinClusterSize::Fixed)
            .map_err(|_| format!("expected `auto` or a size of 2..=100000, found `{text}`")),
    }
}

/// Temporal smoothing of the labels (`--smoothing`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SmoothingArg {
    /// The estimator's [`AutoDefaults::smoothing`].
    Auto,
    /// None (the paper's labels).
    Off,
    /// These lengths.
    Fixed(demospeedup_core::Smoothing),
}

impl SmoothingArg {
    /// [`demospeedup_core::SegmentConfig::smoothing`] for `estimator`.
    pub fn resolve(
        self,
        estimator: demospeedup_core::Estimator,
    ) -> Option<demospeedup_core::Smoothing> {
        match self {
            Self::Auto => AutoDefaults::of(estimator).smoothing,
            Self::Off => None,
            Self::Fixed(s) => Some(s),
        }
    }

    /// The flag's text for resolved smoothing (`smoothing` parses it back).
    pub fn arg(s: Option<demospeedup_core::Smoothing>) -> String {
        s.map_or("none".into(), |s| {
            format!("{},{}", s.close_gap, s.min_precision)
        })
    }
}

impl From<Option<demospeedup_core::Smoothing>> for SmoothingArg {
    /// A resolved smoothing as the flag that names it.
    fn from(s: Option<demospeedup_core::Smoothing>) -> Self {
        s.map_or(Self::Off, Self::Fixed)
    }
}

/// The gripper guard's window (`--gripper-guard`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GripperGuard {
    /// The estimator's [`AutoDefaults::gripper_guard`], where the dataset names its grippers.
    Auto,
    /// This many frames (0: off).
    Frames(usize),
}

impl GripperGuard {
    /// The window for `estimator` on a dataset that does (`grippers`) or does not say which
    /// action dimensions command a gripper. `auto` on one that does not is off, not an error: a
    /// user's own dataset labels as it did; an explicit window there is `label`'s error.
    pub fn resolve(self, estimator: demospeedup_core::Estimator, grippers: bool) -> usize {
        match self {
            Self::Auto if grippers => AutoDefaults::of(estimator).gripper_guard,
            Self::Auto => 0,
            Self::Frames(w) => w,
        }
    }
}

/// `--gripper-guard`: `auto` or a window of 0–100000 frames.
pub fn gripper_guard(text: &str) -> Result<GripperGuard, String> {
    match text {
        "auto" => Ok(GripperGuard::Auto),
        _ => anticipate(text).map(GripperGuard::Frames).map_err(|_| {
            format!("expected `auto` or a number of frames 0..=100000, found `{text}`")
        }),
    }
}

/// `--smoothing`: `auto`, `none`, or `GAP,MIN` (close casual gaps of ≤ GAP frames, then drop
/// precision runs of < MIN frames; each 0–10000).
pub fn smoothing(text: &str) -> Result<SmoothingArg, String> {
    let fixed = || {
        let (g, m) = text.split_once(',')?;
        Some(demospeedup_core::Smoothing {
            close_gap: usize_in(g.trim(), 0, 10000).ok()?,
            min_precision: usize_in(m.trim(), 0, 10000).ok()?,
        })
    };
    match text {
        "auto" => Ok(SmoothingArg::Auto),
        "none" => Ok(SmoothingArg::Off),
        _ => fixed().map(SmoothingArg::Fixed).ok_or_else(|| {
            format!("expected `auto`, `none` or GAP,MIN frames such as `10,30`, found `{text}`")
        }),
    }
}

/// `--precision-cut`: `auto` or a z-entropy in [−10, 10].
pub fn precision_cut(text: &str) -> Result<PrecisionCut, String> {
    match text {
        "auto" => Ok(PrecisionCut::Auto),
        _ => z_cut(text)
            .map(PrecisionCut::Z)
            .map_err(|_| format!("expected `auto` or a number in [−10, 10], found `{text}`")),
    }
}

/// `--entropy-dims`: `auto`, `all`, or dimensions and ranges such as `0-5,7-12`.
pub fn entropy_dims(text: &str) -> Result<EntropyDims, String> {
    match text {
        "auto" => return Ok(EntropyDims::Auto),
        "all" => return Ok(EntropyDims::All),
        _ => {}
    }
    let bad = || format!("expected `auto`, `all` or dimensions such as `0-5,7-12`, found `{text}`");
    let mut dims = Vec::new();
    for part in text.split(',') {
        let (lo, hi) = match part.split_once('-') {
            Some((a, b)) => (a.trim().parse::<usize>(), b.trim().parse::<usize>()),
            None => (part.trim().parse(), part.trim().parse()),
        };
        let (Ok(lo), Ok(hi)) = (lo, hi) else {
            return Err(bad());
        };
        if lo > hi || hi > 100_000 {
            return Err(bad());
        }
        dims.extend(lo..=hi);
    }
    dims.sort_unstable();
    dims.dedup();
    Ok(EntropyDims::List(dims))
}

/// A thread count, 1..=1024 (libtorch panics on 0).
pub fn threads(text: &str) -> Result<i32, String> {
    usize_in(text, 1, 1024).map(|v| v as i32)
}

/// How `train` and `label` bring camera frames into memory (they hold every frame).
#[derive(clap::Args, Debug, Clone)]
pub struct ImageLoad {
    /// Video decoders run side by side per camera, each on its own part of an episode (0: one
    /// per core). The frames do not depend on it.
    #[arg(long, default_value_t = 0, value_parser = |s: &str| usize_in(s, 0, 1024))]
    pub decode_threads: usize,
    /// The most memory, GiB, the camera frames may take at the policy's image size.
    #[arg(long, default_value_t = 12.0, value_parser = positive)]
    pub max_image_gib: f64,
}

impl ImageLoad {
    /// The policy crate's options.
    pub fn options(&self) -> demospeedup_policy::train::LoadOptions {
        demospeedup_policy::train::LoadOptions {
            decode_threads: self.decode_threads,
            max_image_bytes: (self.max_image_gib * (1u64 << 30) as f64) as usize,
        }
    }
}

/// An image size flag, "WxH" (each 1–4096), as (width, height).
pub fn parse_size(flag: &str, text: &str) -> anyhow::Result<(usize, usize)> {
    text.split_once('x')
        .and_then(|(w, h)| Some((w.parse::<usize>().ok()?, h.parse::<usize>().ok()?)))
        .filter(|&(w, h)| (1..=4096).contains(&w) && (1..=4096).contains(&h))
        .ok_or_else(|| anyhow::anyhow!("{flag}: expected WxH (e.g. 128x96), found `{text}`"))
}

/// `--estimator` values.
pub const ESTIMATORS: [&str; 6] = [
    "paper",
    "official",
    "centred",
    "chunk-spread",
    "relative",
    "paper-literal",
];

/// `--bandwidth`: a number h > 0, or `scott` / `silverman` (resolved once for the whole dataset).
pub fn parse_bandwidth(s: &str) -> anyhow::Result<demospeedup_core::Bandwidth> {
    use demospeedup_core::Bandwidth;
    Ok(match s {
        "scott" => Bandwidth::Scott,
        "silverman" => Bandwidth::Silverman,
        v => Bandwidth::Fixed(
            v.parse::<f64>()
                .ok()
                .filter(|h| h.is_finite() && *h > 0.0)
                .ok_or_else(|| {
                    anyhow::anyhow!("expected a number > 0, scott or silverman, found `{v}`")
                })?,
        ),
    })
}
/// `--rule` values.
/// `--action-norm` values.
pub const ACTION_NORMS: [&str; 3] = ["std", "two-std", "min-max"];
/// `--policy` values.
pub const FAMILIES: [&str; 2] = ["act", "diffusion"];
pub const RULES: [&str; 3] = ["paper", "official-aloha", "official-bigym"];
/// `--heading` values.
pub const HEADINGS: [&str; 2] = ["face", "world"];
/// `--task` values.
pub const TASKS: [&str; 2] = ["transfer_cube", "insertion"];
/// `--walk` values.
pub const WALKS: [&str; 3] = ["paper", "official-aloha", "official-bigym"];

/// Merges one stage's metrics into `<run>/metrics.json` (`{stage: {...}}`), atomically.
pub fn record_metrics(run: &Path, stage: &str, metrics: Value) -> Result<()> {
    let path = run.join("metrics.json");
    let mut all: serde_json::Map<String, Value> = if path.is_file() {
        crate::run::read_json(&path)?
    } else {
        serde_json::Map::new()
    };
    all.insert(stage.to_string(), metrics);
    crate::run::write_json(&path, &all)
}

/// Loads a task's model from the assets folder (normal or high-gain gripper) with a benchmark
/// setting's actuation and perception.
pub fn load_model(
    assets: &Path,
    task: demospeedup_sim::Task,
    high_gain_gripper: bool,
    dynamics: demospeedup_sim::Dynamics,
) -> Result<demospeedup_sim::AlohaModel> {
    Ok(demospeedup_sim::AlohaModel::load(
        assets,
        demospeedup_sim::EnvConfig {
            task,
            high_gain_gripper,
            dynamics,
        },
    )?)
}

/// The benchmark setting a dataset was recorded in (`summary.json` of `demospeedup record`),
/// if it says.
/// The task of a dataset recorded by `demospeedup record` (its summary.json), and its setting.
pub fn recorded_task(
    dataset: &Path,
    flag: &str,
) -> Result<(demospeedup_sim::Task, demospeedup_sim::Benchmark)> {
    let summary: Value = crate::run::read_json(&dataset.join("summary.json")).map_err(|e| {
        anyhow::anyhow!(
            "{flag}: {} is not a dataset recorded by `demospeedup record` ({e})",
            dataset.display()
        )
    })?;
    let task = summary
        .get("task")
        .and_then(|t| serde_json::from_value(t.clone()).ok())
        .ok_or_else(|| {
            anyhow::anyhow!(
                "{}/summary.json: field `task`: expected transfer_cube or insertion",
                dataset.display()
            )
        })?;
    Ok((
        task,
        recorded_benchmark(dataset).unwrap_or(demospeedup_sim::Benchmark::Standard),
    ))
}

pub fn recorded_benchmark(dataset: &Path) -> Option<demospeedup_sim::Benchmark> {
    let v: Value = crate::run::read_json(&dataset.join("summary.json")).ok()?;
    serde_json::from_value(v.get("benchmark")?.clone()).ok()
}

/// Writes to stdout; a closed pipe (`| head`) is not an error.
pub fn print(text: &str) -> Result<()> {
    use std::io::Write;
    match std::io::stdout().lock().write_all(text.as_bytes()) {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        other => Ok(other?),
    }
}

/// A matrix's rows as f64 (the simulator's and the rate rules' units).
pub fn rows(m: &demospeedup_data::Matrix) -> Vec<Vec<f64>> {
    (0..m.rows)
        .map(|t| m.row(t).iter().map(|&v| v as f64).collect())
        .collect()
}

/// Where the fast policy's arm targets are led by the arm's tracking lag (`--lag-lead`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LagLead {
    /// The plan's targets as they are (the paper).
    #[default]
    Off,
    /// Every accelerated arm target.
    Auto,
    /// Only targets whose frame is labelled casual: the precision phases keep the
    /// demonstrator's targets, and the slower arrival the lag gives them.
    Casual,
    /// `auto` where the plan's walks, led everywhere, replay in the simulator as well as the
    /// demonstrations do (within 4 points), else `casual` ([`replay::lead_by_replay`]).
    Replay,
}

/// `--lag-lead` values.
pub const LAG_LEADS: [&str; 4] = ["off", "auto", "casual", "replay"];

/// The arm's tracking fitted on a dataset's demonstrations: every action dimension but the
/// grippers (whose command is not their position), state column d against action column d.
pub fn tracking_fit(
    ds: &demospeedup_data::Dataset,
) -> Result<Vec<demospeedup_core::tracking::JointTracking>> {
    let (a, s) = (ds.action_dim(), ds.state_dim());
    let grippers = ds.gripper_dims().unwrap_or_default();
    let dims: Vec<usize> = (0..a.min(s)).filter(|d| !grippers.contains(d)).collect();
    let episodes: Vec<(&[f32], &[f32])> = ds
        .episodes
        .iter()
        .map(|e| (e.action.data.as_slice(), e.state.data.as_slice()))
        .collect();
    let fits = demospeedup_core::tracking::fit_tracking(&episodes, a, s, &dims)
        .with_context(|| format!("{}: fitting the arm's tracking", ds.root.display()))?;
    if demospeedup_core::tracking::lead_steps(&fits, a)
        .iter()
        .all(|&l| l == 0.0)
    {
        bail!(
            "{}: --lag-lead: no joint trails its command by more than the one control step each target takes (or the model of DESIGN.md \"The tracking lead\" explains under R² {} of its state), so there is no lag to lead; use --lag-lead off",
            ds.root.display(),
            demospeedup_core::tracking::MIN_R2
        );
    }
    Ok(fits)
}

/// Per episode of `ds`, whether each frame is casual in a plan run's labels.json (which frames
/// `--lag-lead casual` leads).
pub fn casual_frames(ds: &demospeedup_data::Dataset, run: &Path) -> Result<Vec<Vec<bool>>> {
    let path = crate::run::require(run, "labels.json", "label")
        .context("--lag-lead casual leads the frames the labels call casual")?;
    let labels: crate::run::LabelsFile = crate::run::read_json(&path)?;
    Ok(labels
        .phases_of(ds, &path)?
        .iter()
        .map(|p| {
            p.iter()
                .map(|&x| x == demospeedup_core::Phase::Casual)
                .collect()
        })
        .collect())
}

/// One line: each led joint's lag in control steps.
pub fn tracking_text(fits: &[demospeedup_core::tracking::JointTracking]) -> String {
    let led: Vec<String> = fits
        .iter()
        .filter(|f| f.lag_steps > 1.0)
        .map(|f| format!("{}: {:.1}", f.dim, f.lag_steps))
        .collect();
    format!(
        "tracking lead on {} of {} joints, lag in control steps (dim: steps) {}",
        led.len(),
        fits.len(),
        led.join(", ")
    )
}

#[cfg(test)]
mod tests {
    use super::{
        entropy_dims, gripper_guard, min_cluster_size, pool_chunks, precision_cut, sampler,
        sampler_text, smoothing, EntropyDims, GripperGuard, MinClusterSize, PoolChunks,
        PrecisionCut, SmoothingArg,
    };
    use demospeedup_core::{Estimator, PrecisionRule};

    #[test]
    fn a_dataset_that_tracks_within_a_step_has_no_lag_to_lead() {
        // The synthetic state is the action one frame late: β 1, γ 0, a trail of the one step
        // every target takes.
        let ds = crate::synthetic::dataset(2, 120, 3, 5);
        let e = super::tracking_fit(&ds).unwrap_err().to_string();
        assert!(
            e.contains("no joint trails its command") && e.contains("--lag-lead off"),
            "{e}"
        );
    }

    #[test]
    fn gripper_guard_parse_and_resolve() {
        assert_eq!(gripper_guard("auto"), Ok(GripperGuard::Auto));
        assert_eq!(gripper_guard("0"), Ok(GripperGuard::Frames(0)));
        assert_eq!(gripper_guard("30"), Ok(GripperGuard::Frames(30)));
        for bad in ["-1", "x", "100001", ""] {
            let e = gripper_guard(bad).unwrap_err();
            assert!(e.contains(&format!("`{bad}`")) && e.contains("auto"), "{e}");
        }
        // `auto`: 30 frames with `relative` on a dataset that names its grippers; off on one
        // that does not, and with every other estimator (the paper's labels).
        let r = Estimator::Relative;
        assert_eq!(GripperGuard::Auto.resolve(r, true), 30);
        assert_eq!(GripperGuard::Auto.resolve(r, false), 0);
        for e in [Estimator::Centred, Estimator::Paper, Estimator::Official] {
            assert_eq!(GripperGuard::Auto.resolve(e, true), 0, "{e:?}");
        }
        // A number is that number whatever the estimator (`label` refuses one > 0 on a dataset
        // without grippers before resolving).
        assert_eq!(GripperGuard::Frames(5).resolve(Estimator::Paper, false), 5);
        assert_eq!(GripperGuard::Frames(0).resolve(r, true), 0);
    }

    #[test]
    fn precision_cut_parse_and_resolve() {
        assert_eq!(precision_cut("auto"), Ok(PrecisionCut::Auto));
        assert_eq!(precision_cut("-0.5"), Ok(PrecisionCut::Z(-0.5)));
        for bad in ["11", "x", "NaN", ""] {
            let e = precision_cut(bad).unwrap_err();
            assert!(e.contains(&format!("`{bad}`")), "{e}");
        }
        // `auto` moves the paper rule's cut only; a rule's own cut resolves to None.
        let c = Estimator::Centred;
        assert_eq!(
            PrecisionCut::Auto.resolve(PrecisionRule::Paper, c),
            Some(0.2)
        );
        assert_eq!(
            PrecisionCut::Auto.resolve(PrecisionRule::OfficialAloha, c),
            None
        );
        assert_eq!(
            PrecisionCut::Auto.resolve(PrecisionRule::OfficialBigym, c),
            None
        );
        assert_eq!(PrecisionCut::Z(0.0).resolve(PrecisionRule::Paper, c), None);
        assert_eq!(
            PrecisionCut::Z(1.0).resolve(PrecisionRule::OfficialBigym, c),
            None
        );
        assert_eq!(
            PrecisionCut::Z(0.5).resolve(PrecisionRule::OfficialBigym, c),
            Some(0.5)
        );
        // With `relative`, `auto` is the paper's own cut; a number is a number.
        let r = Estimator::Relative;
        assert_eq!(PrecisionCut::Auto.resolve(PrecisionRule::Paper, r), None);
        assert_eq!(
            PrecisionCut::Z(0.2).resolve(PrecisionRule::Paper, r),
            Some(0.2)
        );
        // The text a cell passes back resolves to the same cut.
        for (cut, rule) in [
            (None, PrecisionRule::Paper),
            (Some(0.2), PrecisionRule::Paper),
            (None, PrecisionRule::OfficialBigym),
        ] {
            let back = precision_cut(&PrecisionCut::arg(cut, rule)).unwrap();
            assert_eq!(back.resolve(rule, c), cut);
        }
    }

    #[test]
    fn min_cluster_size_parse_and_resolve() {
        assert_eq!(min_cluster_size("auto"), Ok(MinClusterSize::Auto));
        assert_eq!(min_cluster_size("7"), Ok(MinClusterSize::Fixed(7)));
        for bad in ["1", "100001", "x", ""] {
            let e = min_cluster_size(bad).unwrap_err();
            assert!(e.contains(&format!("`{bad}`")) && e.contains("auto"), "{e}");
        }
        assert_eq!(MinClusterSize::Auto.resolve(Estimator::Relative), 10);
        for e in [Estimator::Centred, Estimator::Paper, Estimator::Official] {
            assert_eq!(MinClusterSize::Auto.resolve(e), 5, "{e:?}");
        }
        assert_eq!(MinClusterSize::Fixed(7).resolve(Estimator::Relative), 7);
    }

    #[test]
    fn samplers_parse_and_print_back() {
        use demospeedup_policy::diffusion::Sampler;
        assert_eq!(sampler("ddpm"), Ok(Sampler::Ddpm));
        assert_eq!(
            sampler("ddim:10"),
            Ok(Sampler::Ddim {
                steps: 10,
                eta: 0.0
            })
        );
        assert_eq!(
            sampler("ddim:10:1"),
            Ok(Sampler::Ddim {
                steps: 10,
                eta: 1.0
            })
        );
        assert_eq!(
            sampler("ddim:4:0.5"),
            Ok(Sampler::Ddim { steps: 4, eta: 0.5 })
        );
        for bad in [
            "ddim",
            "ddim:0",
            "ddim:10:1.5",
            "ddim:10:-1",
            "ddim:x",
            "ddim:10:",
            "dpm",
        ] {
            let e = sampler(bad).unwrap_err();
            assert!(
                e.contains(&format!("`{bad}`")) && e.contains("ddim:10:1"),
                "{e}"
            );
        }
        for s in ["ddpm", "ddim:10", "ddim:10:1", "ddim:4:0.5"] {
            assert_eq!(sampler_text(sampler(s).unwrap()), s);
        }
    }

    #[test]
    fn smoothing_parse_and_resolve() {
        use demospeedup_core::Smoothing;
        let s = |close_gap, min_precision| Smoothing {
            close_gap,
            min_precision,
        };
        assert_eq!(smoothing("auto"), Ok(SmoothingArg::Auto));
        assert_eq!(smoothing("none"), Ok(SmoothingArg::Off));
        assert_eq!(smoothing("10,30"), Ok(SmoothingArg::Fixed(s(10, 30))));
        assert_eq!(smoothing("0, 5"), Ok(SmoothingArg::Fixed(s(0, 5))));
        for bad in ["10", "10,", ",30", "a,b", "10,30,1", "10001,1", "-1,3", ""] {
            let e = smoothing(bad).unwrap_err();
            assert!(
                e.contains(&format!("`{bad}`")) && e.contains("10,30"),
                "{e}"
            );
        }
        // `auto` smooths the relative labels only: every other estimator keeps the paper's.
        assert_eq!(
            SmoothingArg::Auto.resolve(Estimator::Relative),
            Some(s(10, 30))
        );
        for e in [Estimator::Centred, Estimator::Paper, Estimator::Official] {
            assert_eq!(SmoothingArg::Auto.resolve(e), None, "{e:?}");
        }
        assert_eq!(SmoothingArg::Off.resolve(Estimator::Relative), None);
        // The text a cell passes back parses to the same smoothing.
        for v in [None, Some(s(3, 7))] {
            let back = smoothing(&SmoothingArg::arg(v)).unwrap();
            assert_eq!(back.resolve(Estimator::Centred), v);
        }
    }

    #[test]
    fn pool_chunks_parse_and_resolve() {
        assert_eq!(pool_chunks("auto"), Ok(PoolChunks::Auto));
        assert_eq!(pool_chunks("all"), Ok(PoolChunks::All));
        assert_eq!(pool_chunks("7"), Ok(PoolChunks::Last(7)));
        for bad in ["0", "1001", "ten", ""] {
            let e = pool_chunks(bad).unwrap_err();
            assert!(e.contains(&format!("`{bad}`")) && e.contains("auto"), "{e}");
        }
        // `auto` windows the default estimator only; the paper's and the code's keep all K.
        assert_eq!(PoolChunks::Auto.resolve(Estimator::Centred), Some(10));
        assert_eq!(PoolChunks::Auto.resolve(Estimator::Relative), Some(10));
        for e in [
            Estimator::Paper,
            Estimator::Official,
            Estimator::ChunkSpread,
        ] {
            assert_eq!(PoolChunks::Auto.resolve(e), None, "{e:?}");
        }
        assert_eq!(PoolChunks::All.resolve(Estimator::Centred), None);
        assert_eq!(PoolChunks::Last(3).resolve(Estimator::Paper), Some(3));
        // The text a cell passes back parses to the same window.
        for w in [None, Some(4)] {
            let back = pool_chunks(&PoolChunks::arg(w)).unwrap();
            assert_eq!(back.resolve(Estimator::Centred), w);
        }
    }

    #[test]
    fn entropy_dims_parse_and_resolve() {
        assert_eq!(entropy_dims("auto"), Ok(EntropyDims::Auto));
        assert_eq!(entropy_dims("all"), Ok(EntropyDims::All));
        assert_eq!(
            entropy_dims("7-9,0,2-2"),
            Ok(EntropyDims::List(vec![0, 2, 7, 8, 9]))
        );
        for bad in ["", "3-1", "a", "1,,2", "-2"] {
            assert!(entropy_dims(bad).unwrap_err().contains(bad), "{bad}");
        }
        // An ALOHA-layout ACT HDF5 set: the grippers are 6 and 13.
        let mut ds = crate::synthetic::dataset(1, 4, 14, 0);
        let arms: Vec<usize> = (0..6).chain(7..13).collect();
        assert_eq!(
            EntropyDims::Auto.resolve(Some(&ds), 14).unwrap(),
            Some(arms)
        );
        assert_eq!(EntropyDims::All.resolve(Some(&ds), 14).unwrap(), None);
        // LeRobot-style names say which dimension is a gripper, whatever the layout.
        ds.action_names = Some(
            (0..14)
                .map(|d| {
                    if d == 3 {
                        "right_Gripper".into()
                    } else {
                        format!("j{d}")
                    }
                })
                .collect(),
        );
        let want: Vec<usize> = (0..14).filter(|&d| d != 3).collect();
        assert_eq!(
            EntropyDims::Auto.resolve(Some(&ds), 14).unwrap(),
            Some(want)
        );
        // A dataset that names no gripper keeps every dimension.
        let plain = crate::synthetic::dataset(1, 4, 3, 0);
        assert_eq!(EntropyDims::Auto.resolve(Some(&plain), 3).unwrap(), None);
        let err = EntropyDims::List(vec![0, 3])
            .resolve(None, 3)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("dimension 3") && err.contains("have 3"),
            "{err}"
        );
        assert!(EntropyDims::Auto.resolve(None, 3).is_err());
    }

    #[test]
    fn sizes_parse_as_width_by_height() {
        assert_eq!(
            super::parse_size("--image-size", "64x48").unwrap(),
            (64, 48)
        );
        for bad in ["64", "0x48", "64x", "ax48", "5000x10"] {
            let err = super::parse_size("--image-size", bad)
                .unwrap_err()
                .to_string();
            assert!(err.contains("--image-size") && err.contains(bad), "{err}");
        }
    }
}
