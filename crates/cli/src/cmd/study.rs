//! `demospeedup study labels`: how well each proxy × estimator × segmentation variant's labels
//! find the recorded precision phases (issue "labels that find the precision phases").
//!
//! Per seed it records demonstrations, trains each proxy variant, samples every proxy once
//! (N = `--samples`, kept on disk: the N = 10 variants take the first 10 samples of each frame,
//! which is exactly what N = 10 would have drawn), then re-estimates and re-segments in
//! process. The cells are named by a hash of their request (as `compare`'s), so a re-run skips
//! what is finished and a proxy variant shared with a comparison is not trained twice.
//!
//! The default seeds are 100–102: *selection* demonstrations, disjoint from the seeds the
//! comparison reports (0–2), so a default chosen here is not chosen on what the table reports.
//! No rollout is run: the labels are scored against the recorder's phases only.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use demospeedup_core::entropy::dataset_bandwidth;
use demospeedup_core::{
    entropy_curve, Bandwidth, ChunkSamples, EntropyConfig, Estimator, HdbscanConfig,
    IsolationForestConfig, Phase, PlanConfig, PrecisionRule, SegmentConfig, Walk,
};
use demospeedup_data::{read_any, Dataset};
use demospeedup_policy::run::{Family, Which};
use demospeedup_sim::Heading;
use rayon::prelude::*;
use serde::Serialize;
use serde_json::Value;

use super::entropy::{load_samples, sample_files};
use super::pipeline::Stages;
use crate::cells::{self, ProxyOptions};
use crate::run::{read_json, write_json};

#[derive(clap::Subcommand)]
pub enum Study {
    /// Labels against the recorded phases, for proxy, estimator and segmentation variants.
    Labels(LabelsArgs),
}

pub fn run(study: Study) -> Result<()> {
    match study {
        Study::Labels(a) => labels(a),
    }
}

/// The proxy variants (`--proxies`).
pub const PROXIES: [&str; 10] = [
    "default",
    "kl-1",
    "kl-0.1",
    "free-bits",
    "anneal",
    "no-env-state",
    "long",
    "camera",
    "dp",
    "dp-long",
];

/// The `camera` variant's image when `--image-size` does not name one: the top camera at the
/// size the issue's study asks for (ResNet18 from scratch costs ~4× ACT's state-only step here).
const CAMERA_SIZE: &str = "64x48";

#[derive(clap::Args)]
pub struct LabelsArgs {
    /// Study folder: `cells/`, `study.json`, `study.md`, `results/` (small JSON per seed).
    #[arg(long, default_value = "runs/study/labels")]
    pub out: PathBuf,
    /// `transfer_cube` or `insertion`.
    #[arg(long, default_value = "transfer_cube", value_parser = |s: &str| super::parse_kebab::<demospeedup_sim::Task>(s, &super::TASKS))]
    pub task: demospeedup_sim::Task,
    /// Comma-separated seeds of the demonstrations and proxies (default: the selection seeds,
    /// never the comparison's 0–2).
    #[arg(long, value_delimiter = ',', default_value = "100,101,102")]
    pub seeds: Vec<u64>,
    /// Comma-separated proxy variants: default (ACT, kl 10), kl-1, kl-0.1, free-bits (λ 0.25
    /// nats per latent dimension), anneal (KL warm-up over the first half), no-env-state, long
    /// (twice the steps), camera (qpos and the top camera through ResNet18, no object state:
    /// `run --image-size`'s proxy, at `--image-size` or 64x48; its demonstrations are recorded
    /// again with the camera and must match the plain ones); dp (Diffusion Policy with its
    /// family's defaults, as `run --policy diffusion` trains it) and dp-long (LeRobot's
    /// recipe, lr 1e-4, over four times the steps). Default: the ACT ones but long and camera.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "default,kl-1,kl-0.1,free-bits,anneal,no-env-state"
    )]
    pub proxies: Vec<String>,
    /// Comma-separated proxy checkpoints to label with: best, last.
    #[arg(long, value_delimiter = ',', default_value = "best,last")]
    pub checkpoints: Vec<String>,
    /// Samples per frame drawn and kept; the estimators are scored at `--samples` (N, as in
    /// `run`) and at this larger N.
    #[arg(long, default_value_t = 30)]
    pub max_samples: usize,
    /// Regenerate the tables from a tree of result files (a study's `results/`, or the
    /// repository's `results/study/labels`) instead of running anything; prints Markdown.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// With `--report`: replace the text between `<!-- study begin -->` and `<!-- study end -->`
    /// in this file.
    #[arg(long, requires = "report")]
    pub update: Option<PathBuf>,
    /// After the run, merge each seed's result file into this tree (the repository's
    /// `results/study/labels`): every row it shares with a file already there must be equal bit
    /// for bit, that file's other rows are kept, and its commit, command and note go to
    /// `earlier`. Nothing is written unless every seed merges.
    #[arg(long, conflicts_with = "report")]
    pub install: Option<PathBuf>,
    #[command(flatten)]
    pub stages: Stages,
}

/// `--report DIR`: one table set per (setting, task) found under DIR/<setting>/<task>/seed*.json.
fn report(dir: &Path, update: Option<&Path>) -> Result<()> {
    let mut groups: Vec<(String, String, Vec<u64>, Vec<Row>)> = Vec::new();
    let mut files: Vec<PathBuf> = Vec::new();
    for setting in std::fs::read_dir(dir).with_context(|| format!("reading {}", dir.display()))? {
        let setting = setting?.path();
        for task in std::fs::read_dir(&setting)?.flatten() {
            for f in std::fs::read_dir(task.path())?.flatten() {
                if f.path().extension().is_some_and(|e| e == "json") {
                    files.push(f.path());
                }
            }
        }
    }
    files.sort();
    for f in files {
        let v: Value = read_json(&f)?;
        let rows: Vec<Row> = serde_json::from_value(v["rows"].clone())
            .with_context(|| format!("{}: field `rows`", f.display()))?;
        let task = f
            .parent()
            .and_then(Path::file_name)
            .map(|n| n.to_string_lossy().into_owned());
        let setting = f
            .parent()
            .and_then(Path::parent)
            .and_then(Path::file_name)
            .map(|n| n.to_string_lossy().into_owned());
        let (Some(task), Some(setting)) = (task, setting) else {
            continue;
        };
        let seed = rows.first().map(|r| r.seed);
        match groups
            .iter_mut()
            .find(|g| (&g.0, &g.1) == (&setting, &task))
        {
            Some(g) => {
                g.2.extend(seed);
                g.3.extend(rows);
            }
            None => groups.push((setting, task, seed.into_iter().collect(), rows)),
        }
    }
    if groups.is_empty() {
        bail!(
            "{}: no <setting>/<task>/seed*.json result files",
            dir.display()
        );
    }
    let md: String = groups
        .iter()
        .map(|(setting, task, seeds, rows)| markdown(task, &setting_label(setting), seeds, rows))
        .collect::<Vec<_>>()
        .join("\n");
    match update {
        Some(file) => {
            super::replace_between(file, "<!-- study begin -->", "<!-- study end -->", &md)?;
            println!(
                "study: tables of {} groups → {}",
                groups.len(),
                file.display()
            );
        }
        None => print!("{md}"),
    }
    Ok(())
}

/// One proxy variant: its family, training options, steps, learning rate (none: the family's
/// default, or `--lr`) and whether it sees the camera.
struct ProxyVariant {
    name: String,
    family: Family,
    options: ProxyOptions,
    steps: usize,
    lr: Option<f64>,
    camera: bool,
}

impl ProxyVariant {
    /// The stages this variant's proxy is trained and labelled through.
    fn stages(&self, st: &Stages) -> Stages {
        // `--image-size` gives every variant the camera; the camera variant has one regardless.
        let camera = || self.camera.then(|| CAMERA_SIZE.to_string());
        Stages {
            policy: self.family,
            image_size: st.image_size.clone().or_else(camera),
            lr: st.lr.or(self.lr),
            ..st.clone()
        }
    }
}

/// One proxy variant's training request.
fn proxy_variant(name: &str, steps: usize) -> Result<ProxyVariant> {
    let d = ProxyOptions::default();
    let (family, options, steps, lr) = match name {
        "dp" => (Family::Diffusion, d, steps, None),
        // LeRobot's recipe (1e-4), which trains far longer than ACT's.
        "dp-long" => (Family::Diffusion, d, 4 * steps, Some(1e-4)),
        other => {
            let (options, steps) = act_proxy_options(other, steps)?;
            (Family::Act, options, steps, None)
        }
    };
    Ok(ProxyVariant {
        name: name.into(),
        family,
        options,
        steps,
        lr,
        camera: name == "camera",
    })
}

/// An ACT proxy variant's training options and steps.
fn act_proxy_options(name: &str, steps: usize) -> Result<(ProxyOptions, usize)> {
    let d = ProxyOptions::default();
    Ok(match name {
        "default" => (d, steps),
        "kl-1" => (
            ProxyOptions {
                kl_weight: Some(1.0),
                ..d
            },
            steps,
        ),
        "kl-0.1" => (
            ProxyOptions {
                kl_weight: Some(0.1),
                ..d
            },
            steps,
        ),
        "free-bits" => (
            ProxyOptions {
                kl_free_bits: 0.25,
                ..d
            },
            steps,
        ),
        "anneal" => (
            ProxyOptions {
                kl_anneal_steps: (steps / 2).max(1),
                ..d
            },
            steps,
        ),
        "no-env-state" => (
            ProxyOptions {
                no_env_state: true,
                ..d
            },
            steps,
        ),
        "long" => (d, 2 * steps),
        "camera" => (d, steps),
        other => bail!(
            "--proxies: unknown variant `{other}` (expected one of {})",
            PROXIES.join(", ")
        ),
    })
}

/// An entropy variant: the estimate, its bandwidth, the samples per frame and the pool.
#[derive(Clone, Serialize)]
pub struct EstimatorVariant {
    pub name: String,
    pub estimator: Estimator,
    pub bandwidth: Bandwidth,
    pub samples: usize,
    pub pool_chunks: Option<usize>,
    /// Only these action dimensions (None: all).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dims: Option<Vec<usize>>,
}

/// The estimators the study scores at N = `samples` and, if more were drawn, at N = `max`
/// (named `…-n<max>`); with `arms` (the action dimensions without the grippers) also the
/// `…-arms` variants that see only those. `relative-arms-window10` with the `paper-mcs10`
/// segmentation is `label`'s default since 2026-12-23 (`centred-scott-arms-window10` with
/// `paper-cut0.2` before it).
pub fn estimator_variants(
    samples: usize,
    max_samples: usize,
    arms: Option<&[usize]>,
) -> Vec<EstimatorVariant> {
    let v = |name: &str, estimator, bandwidth, samples, pool_chunks| EstimatorVariant {
        name: name.into(),
        estimator,
        bandwidth,
        samples,
        pool_chunks,
        dims: None,
    };
    let fixed = Bandwidth::Fixed(1.0);
    let n = samples.min(max_samples);
    let mut out = vec![
        v("pooled", Estimator::Paper, fixed, n, None),
        v("pooled-scott", Estimator::Paper, Bandwidth::Scott, n, None),
        v("pooled-window5", Estimator::Paper, fixed, n, Some(5)),
        v("official", Estimator::Official, fixed, n, None),
        v(
            "centred-scott",
            Estimator::Centred,
            Bandwidth::Scott,
            n,
            None,
        ),
        v("chunk-spread", Estimator::ChunkSpread, fixed, n, None),
    ];
    if max_samples > n {
        let m = max_samples;
        out.extend([
            v(&format!("pooled-n{m}"), Estimator::Paper, fixed, m, None),
            v(
                &format!("centred-scott-n{m}"),
                Estimator::Centred,
                Bandwidth::Scott,
                m,
                None,
            ),
            v(
                &format!("chunk-spread-n{m}"),
                Estimator::ChunkSpread,
                fixed,
                m,
                None,
            ),
        ]);
    }
    if let Some(arms) = arms {
        let with_arms = |x: EstimatorVariant| EstimatorVariant {
            dims: Some(arms.to_vec()),
            ..x
        };
        out.extend([
            with_arms(v("pooled-arms", Estimator::Paper, fixed, n, None)),
            with_arms(v(
                "centred-scott-arms",
                Estimator::Centred,
                Bandwidth::Scott,
                n,
                None,
            )),
        ]);
        // The pool window: 10 is the default; 5 and 20 bracket it (AUC peaks between one
        // chunk, `chunk-spread`, and all K).
        for w in [5, 10, 20] {
            out.push(with_arms(v(
                &format!("centred-scott-arms-window{w}"),
                Estimator::Centred,
                Bandwidth::Scott,
                n,
                Some(w),
            )));
        }
        if max_samples > n {
            let m = max_samples;
            out.push(with_arms(v(
                &format!("centred-scott-arms-n{m}"),
                Estimator::Centred,
                Bandwidth::Scott,
                m,
                None,
            )));
            out.push(with_arms(v(
                &format!("centred-scott-arms-window10-n{m}"),
                Estimator::Centred,
                Bandwidth::Scott,
                m,
                Some(10),
            )));
        }
        // The spread in units of the predicted speed (`relative`), on the default window.
        out.push(with_arms(v(
            "relative-arms-window10",
            Estimator::Relative,
            fixed,
            n,
            Some(10),
        )));
        if max_samples > n {
            out.push(with_arms(v(
                &format!("relative-arms-window10-n{max_samples}"),
                Estimator::Relative,
                fixed,
                max_samples,
                Some(10),
            )));
        }
    }
    out
}

/// A segmentation variant.
#[derive(Clone, Copy, Serialize)]
pub struct SegmentVariant {
    pub name: &'static str,
    pub rule: PrecisionRule,
    pub min_cluster_size: usize,
    pub isolation_forest: bool,
    /// `label --anticipate`: frames before each precision phase also labelled precision.
    pub anticipation: usize,
    /// `segment --precision-cut`: the rule's z-entropy cut (None: the rule's own).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cut: Option<f64>,
    /// `segment --smoothing` (None: the paper's labels).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub smoothing: Option<demospeedup_core::Smoothing>,
}

/// The segmentations the study scores (`paper-mcs10-smooth` is `label`'s default with
/// `relative`, `paper-cut0.2` with the other estimators).
pub fn segment_variants() -> Vec<SegmentVariant> {
    let v = |name, rule, min_cluster_size, isolation_forest, anticipation| SegmentVariant {
        name,
        rule,
        min_cluster_size,
        isolation_forest,
        anticipation,
        cut: None,
        smoothing: None,
    };
    let cut = |name, z| SegmentVariant {
        cut: Some(z),
        ..v(name, PrecisionRule::Paper, 5, true, 0)
    };
    vec![
        v("paper", PrecisionRule::Paper, 5, true, 0),
        v("paper-mcs10", PrecisionRule::Paper, 10, true, 0),
        v("paper-mcs20", PrecisionRule::Paper, 20, true, 0),
        v("paper-no-outliers", PrecisionRule::Paper, 5, false, 0),
        v("official-aloha", PrecisionRule::OfficialAloha, 5, false, 0),
        // The labelled precision onsets lag the recorded ones (BENCHMARKS.md "Labels on the arm
        // joints"): the same labels with each precision phase started earlier.
        v("paper-ahead10", PrecisionRule::Paper, 5, true, 10),
        v("paper-ahead20", PrecisionRule::Paper, 5, true, 20),
        v("paper-ahead30", PrecisionRule::Paper, 5, true, 30),
        // Insertion's labels mark too few frames (22 % against 32 %) while its curve ranks
        // them well: clusters up to a little above the mean entropy also become precision.
        cut("paper-cut0.2", 0.2),
        cut("paper-cut0.4", 0.4),
        // The labels come in several precision pieces per recorded phase: `relative`'s
        // default, gaps ≤ 10 frames closed and runs < 30 dropped.
        SegmentVariant {
            name: "paper-mcs10-smooth",
            smoothing: Some(super::RELATIVE_SMOOTHING),
            ..v("paper-mcs10", PrecisionRule::Paper, 10, true, 0)
        },
    ]
}

/// One scored variant of one seed.
#[derive(Serialize, serde::Deserialize, Clone)]
pub struct Row {
    pub seed: u64,
    pub proxy: String,
    pub checkpoint: String,
    pub estimator: String,
    pub segmentation: String,
    /// Mean over episodes of the precision-class F1 against the recorded phases.
    pub precision_f1: f64,
    /// Mean over episodes of the ROC AUC of −entropy for the recorded precision frames.
    pub auc: Option<f64>,
    /// Mean over episodes of the best F1 a threshold on the entropy reaches, chosen knowing the
    /// phases: how well the curve's ranking alone allows, to tell a weak curve from a weak
    /// segmentation of it (absent in files written before it was recorded).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub best_threshold_f1: Option<f64>,
    /// Share of frames labelled precision (the recorded share is `true_share`).
    pub precision_share: f64,
    pub true_share: f64,
    /// Source frames per executed step of the walk from frame 0 (r_low / r_high of the run).
    pub planned_speedup: f64,
    /// The proxy's training KL at the labelled checkpoint (nats, summed over latent dims).
    pub proxy_kl: Option<f64>,
    /// Median over frames of the mean std over the N samples of chunk t (normalised units).
    pub sample_spread: f64,
    pub bandwidth: f64,
}

/// How one variant's curves and labels match the recorded phases.
pub struct Scores {
    /// Mean over episodes of the precision-class F1.
    pub f1: f64,
    /// Mean over episodes of the ROC AUC of −entropy for precision frames.
    pub auc: Option<f64>,
    /// Mean over episodes of the best F1 of a threshold on the entropy.
    pub best_threshold_f1: Option<f64>,
    /// Share of frames labelled precision.
    pub share: f64,
    /// Source frames per executed step of the walk from frame 0.
    pub speedup: f64,
}

/// Scores one variant against the recorded phases.
pub fn score(
    curves: &[Vec<f64>],
    labels: &[Vec<Phase>],
    truth: &[Vec<Phase>],
    plan: &PlanConfig,
) -> Scores {
    let n = labels.len().max(1) as f64;
    let f1 = labels
        .iter()
        .zip(truth)
        .map(|(l, t)| crate::stages::precision_f1(l, t))
        .sum::<f64>()
        / n;
    // Means over the episodes where the measure is defined (both classes / any precision).
    let mean_of = |f: fn(&[f64], &[Phase]) -> Option<f64>| {
        let v: Vec<f64> = curves
            .iter()
            .zip(truth)
            .filter_map(|(c, t)| f(c, t))
            .collect();
        (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
    };
    Scores {
        f1,
        auc: mean_of(crate::stages::precision_auc),
        best_threshold_f1: mean_of(crate::stages::precision_best_threshold_f1),
        share: precision_share(labels),
        speedup: crate::stages::overall_speedup(labels, plan),
    }
}

/// Share of frames that are precision.
pub fn precision_share(labels: &[Vec<Phase>]) -> f64 {
    let frames: usize = labels.iter().map(Vec::len).sum();
    labels
        .iter()
        .flatten()
        .filter(|&&p| p == Phase::Precision)
        .count() as f64
        / frames.max(1) as f64
}

fn labels(args: LabelsArgs) -> Result<()> {
    if let Some(dir) = &args.report {
        return report(dir, args.update.as_deref());
    }
    let st = &args.stages;
    st.check()?;
    if st.policy != Family::Act {
        bail!("--policy diffusion: the study names each proxy's family in `--proxies` (dp, dp-long: Diffusion Policy; the others: ACT)");
    }
    if args.seeds.is_empty() {
        bail!("--seeds: expected at least one seed");
    }
    if args.stages.samples < 2 || args.max_samples < args.stages.samples {
        bail!(
            "--samples / --max-samples: the spread estimators need 2 ≤ N ≤ max, found {} and {}",
            args.stages.samples,
            args.max_samples
        );
    }
    let checkpoints: Vec<Which> = args
        .checkpoints
        .iter()
        .map(|c| super::parse_kebab::<Which>(c, &["best", "last"]))
        .collect::<Result<_, _>>()
        .map_err(|e| anyhow::anyhow!("--checkpoints: {e}"))?;
    let proxies: Vec<ProxyVariant> = args
        .proxies
        .iter()
        .map(|p| proxy_variant(p, st.proxy_steps))
        .collect::<Result<_>>()?;
    // Every variant's settings are checked before anything runs (Diffusion Policy's horizon,
    // the camera's size).
    for p in &proxies {
        p.stages(st)
            .check()
            .with_context(|| format!("--proxies {}", p.name))?;
    }
    crate::outdir::prepare(&args.out, crate::outdir::Kind::Study, &[])?;
    let root = args.out.join("cells");
    let cell = |kind: &str, hash: String| root.join(format!("{kind}-{hash}"));
    let plan = PlanConfig {
        r_low: st.r_low,
        r_high: st.r_high,
        chunk: st.chunk(),
        walk: Walk::Paper,
        lead: st.lead,
    };
    let total = args.seeds.len() * proxies.len() * checkpoints.len();
    let mut done = 0;
    let mut rows = Vec::new();
    for &seed in &args.seeds {
        let rec = st.record(args.task, seed)?;
        let demos = cell("demos", cells::hash(&rec));
        rec.ensure(&demos)?;
        let ds = read_any(&demos)?;
        let truth: Vec<Vec<Phase>> = ds
            .episodes
            .iter()
            .map(|e| {
                e.phases.clone().with_context(|| {
                    format!(
                        "{}: episode {} has no recorded phases",
                        demos.display(),
                        e.index
                    )
                })
            })
            .collect::<Result<_>>()?;
        let arms = super::EntropyDims::Auto.resolve(Some(&ds), ds.action_dim())?;
        let mut seed_rows = Vec::new();
        for p in &proxies {
            let name = &p.name;
            let fst = p.stages(st);
            // A camera proxy needs the demonstrations rendered: the same episodes recorded
            // again, which must hold the same actions and phases for its rows to compare.
            let rec_p = fst.record(args.task, seed)?;
            let demos = match cells::hash(&rec_p) == cells::hash(&rec) {
                true => demos.clone(),
                false => {
                    let rendered = cell("demos", cells::hash(&rec_p));
                    rec_p.ensure(&rendered)?;
                    same_episodes(&read_any(&rendered)?, &ds, &rendered, &demos)?;
                    rendered
                }
            };
            let train = cells::Train {
                proxy: p.options,
                steps: p.steps,
                ..fst.origin(&demos, seed)?
            };
            let proxy = cell("train", cells::hash(&train));
            println!("study: seed {seed} · proxy {name} → {}", proxy.display());
            train.ensure(&proxy, &format!("train proxy {name}"))?;
            let state: Value = read_json(&proxy.join("checkpoints/last/state.json"))?;
            for &which in &checkpoints {
                done += 1;
                println!(
                    "study: {done}/{total} · seed {seed} · proxy {name} · {}",
                    super::kebab_name(which)
                );
                let label = cells::Label {
                    checkpoint: which,
                    save_samples: true,
                    ..cells::Label::new(
                        &proxy,
                        &demos,
                        // The label cell's own entropy is not what is scored: pinned to the
                        // paper's estimator so the cell's name does not follow `run`'s default.
                        cells::Labelling {
                            samples: args.max_samples,
                            estimator: Estimator::Paper,
                            bandwidth: Bandwidth::Fixed(1.0),
                            entropy_dims: super::EntropyDims::All,
                            pool_chunks: None,
                            cut: None,
                            min_cluster_size: super::PAPER_MIN_CLUSTER_SIZE,
                            smoothing: None,
                            anticipation: 0,
                            gripper_guard: 0,
                            ..fst.labelling(seed, None)
                        },
                        &st.assets,
                    )
                };
                let dir = cell("label", cells::hash(&label));
                label.ensure(&dir)?;
                let kl = proxy_kl(&state, which);
                seed_rows.extend(score_cell(
                    &dir.join("samples"),
                    &truth,
                    &plan,
                    (st.samples, args.max_samples),
                    arms.as_deref(),
                    seed,
                    name,
                    which,
                    kl,
                )?);
            }
            // Written after every proxy, so a long study shows (and keeps) what it has.
            write_seed_results(&args, seed, &seed_rows, arms.as_deref())?;
            let so_far: Vec<Row> = rows.iter().chain(&seed_rows).cloned().collect();
            write_tables(&args, &so_far)?;
        }
        rows.extend(seed_rows);
    }
    print!("{}", write_tables(&args, &rows)?);
    if let Some(dir) = &args.install {
        install(&args, dir)?;
    }
    Ok(())
}

/// `--install DIR`: each seed's file of this study merged into DIR's (see `LabelsArgs::install`).
fn install(args: &LabelsArgs, dir: &Path) -> Result<()> {
    let setting = setting_dir(args.stages.benchmark, args.stages.heading);
    let mut merged = Vec::new();
    for seed in &args.seeds {
        let name = format!("seed{seed}.json");
        let src = seed_results_dir(args).join(&name);
        let dst = dir.join(&setting).join(args.task.name()).join(&name);
        let mut file: Value = read_json(&src)?;
        let summary = match dst.exists() {
            true => install_into(&mut file, &read_json(&dst)?, &dst)?,
            false => "no earlier file".to_string(),
        };
        file["note"] = Value::from(format!(
            "installed by `study labels --install` from {}: {summary}",
            args.out.display()
        ));
        merged.push((dst, file, summary));
    }
    for (dst, file, summary) in merged {
        write_json(&dst, &file)?;
        println!("study: installed {} ({summary})", dst.display());
    }
    Ok(())
}

/// Merges the earlier file `old` (at `path`) into `file`: the rows both hold must be equal bit
/// for bit; `old`'s other rows are kept. Returns what the note says about it.
fn install_into(file: &mut Value, old: &Value, path: &Path) -> Result<String> {
    let key = |r: &Value| {
        ["proxy", "checkpoint", "estimator", "segmentation"]
            .map(|k| r[k].as_str().unwrap_or_default().to_string())
    };
    // The new rows by key, once: both the bit-for-bit check and what `keep_earlier` keeps.
    let rows: std::collections::HashMap<[String; 4], Value> = file["rows"]
        .as_array()
        .into_iter()
        .flatten()
        .map(|r| (key(r), r.clone()))
        .collect();
    let mut shared = 0;
    for old_row in old["rows"].as_array().into_iter().flatten() {
        let Some(new_row) = rows.get(&key(old_row)) else {
            continue;
        };
        shared += 1;
        if new_row != old_row {
            let fields = old_row.as_object().into_iter().flatten();
            let field = fields
                .filter(|(k, v)| new_row.get(k.as_str()) != Some(v))
                .map(|(k, _)| k.as_str())
                .next()
                .unwrap_or("rows");
            bail!(
                "{}: row {} differs in field `{field}` ({} there, {} now): expected every row \
                 both files hold to reproduce bit for bit (remove the file to replace it)",
                path.display(),
                key(old_row).join(" · "),
                old_row[field],
                new_row[field]
            );
        }
    }
    let kept = keep_earlier(file, old, path, |r| {
        let k = [&r.proxy, &r.checkpoint, &r.estimator, &r.segmentation].map(String::clone);
        rows.contains_key(&k)
    })?;
    Ok(format!(
        "{shared} rows shared with the earlier file (commit {}) reproduced bit for bit, {kept} of its rows kept",
        old["commit"].as_str().unwrap_or("unknown")
    ))
}

/// Keeps in `file` (after its own rows) the rows of the earlier seed file `old` (at `path`)
/// that `replaced` does not match, with the estimators they use, and records `old`'s commit,
/// command and note under `earlier`. Returns how many rows were kept.
fn keep_earlier(
    file: &mut Value,
    old: &Value,
    path: &Path,
    replaced: impl Fn(&Row) -> bool,
) -> Result<usize> {
    let old_rows: Vec<Row> = serde_json::from_value(old["rows"].clone())
        .with_context(|| format!("{}: field `rows`", path.display()))?;
    let kept: Vec<Row> = old_rows.into_iter().filter(|r| !replaced(r)).collect();
    if kept.is_empty() {
        return Ok(0);
    }
    let mut estimators = file["estimators"].as_array().cloned().unwrap_or_default();
    // The kept rows' estimators stay described (an earlier run may have drawn more N).
    for e in old["estimators"].as_array().cloned().unwrap_or_default() {
        if !estimators.iter().any(|x| x["name"] == e["name"]) {
            estimators.push(e);
        }
    }
    let mut earlier = file["earlier"].as_array().cloned().unwrap_or_default();
    let mut this = serde_json::json!({"commit": old["commit"], "command": old["command"]});
    if let Some(note) = old.get("note") {
        this["note"] = note.clone();
    }
    let runs = old["earlier"].as_array().cloned().unwrap_or_default();
    for r in runs.into_iter().chain([this]) {
        let current = r["commit"] == file["commit"] && r["command"] == file["command"];
        if !current && !earlier.contains(&r) {
            earlier.push(r);
        }
    }
    let mut rows = file["rows"].as_array().cloned().unwrap_or_default();
    rows.extend(kept.iter().map(|r| serde_json::json!(r)));
    file["rows"] = Value::from(rows);
    file["estimators"] = Value::from(estimators);
    if !earlier.is_empty() {
        file["earlier"] = Value::from(earlier);
    }
    Ok(kept.len())
}

/// Refuses rendered demonstrations whose actions or phases differ from the plain recording's.
fn same_episodes(rendered: &Dataset, plain: &Dataset, dir: &Path, plain_dir: &Path) -> Result<()> {
    let same = rendered.episodes.len() == plain.episodes.len()
        && rendered
            .episodes
            .iter()
            .zip(&plain.episodes)
            .all(|(r, p)| r.action == p.action && r.phases == p.phases);
    if !same {
        bail!(
            "{}: the rendered demonstrations' actions or phases differ from those of {} \
             (expected the same episodes, recorded with the camera)",
            dir.display(),
            plain_dir.display()
        );
    }
    Ok(())
}

/// `study.json` and `study.md`; returns the Markdown.
fn write_tables(args: &LabelsArgs, rows: &[Row]) -> Result<String> {
    let md = markdown(
        args.task.name(),
        &setting_label(&setting_dir(args.stages.benchmark, args.stages.heading)),
        &args.seeds,
        rows,
    );
    write_json(
        &args.out.join("study.json"),
        &serde_json::json!({"task": args.task.name(), "benchmark": super::kebab_name(args.stages.benchmark), "seeds": args.seeds, "rows": rows}),
    )?;
    std::fs::write(args.out.join("study.md"), &md)?;
    Ok(md)
}

/// The training KL at the labelled checkpoint: the history point of the best step, or the last.
fn proxy_kl(state: &Value, which: Which) -> Option<f64> {
    let history = state["history"].as_array()?;
    let step = match which {
        Which::Best => state["best"].get(1).and_then(Value::as_u64),
        Which::Last => state["step"].as_u64(),
    }?;
    history
        .iter()
        .find(|p| p["step"].as_u64() == Some(step))
        .and_then(|p| p["train_kld"].as_f64())
}

#[allow(clippy::too_many_arguments)]
fn score_cell(
    samples_dir: &Path,
    truth: &[Vec<Phase>],
    plan: &PlanConfig,
    (samples, max_samples): (usize, usize),
    arms: Option<&[usize]>,
    seed: u64,
    proxy: &str,
    which: Which,
    kl: Option<f64>,
) -> Result<Vec<Row>> {
    let files = sample_files(samples_dir)?;
    if files.len() != truth.len() {
        bail!(
            "{}: {} sample files for {} episodes",
            samples_dir.display(),
            files.len(),
            truth.len()
        );
    }
    let all: Vec<ChunkSamples> = files
        .iter()
        .map(|(_, p)| load_samples(p, None))
        .collect::<Result<_>>()?;
    let mut rows = Vec::new();
    let segs = segment_variants();
    let true_share = precision_share(truth);
    // The N-sample subsets and their spread, once per distinct N (the variants share them).
    let mut subsets: Vec<(usize, Vec<ChunkSamples>, f64)> = Vec::new();
    for v in estimator_variants(samples, max_samples, arms) {
        if !subsets.iter().any(|(n, _, _)| *n == v.samples) {
            let subset: Vec<ChunkSamples> = all
                .iter()
                .map(|s| s.first_samples(v.samples))
                .collect::<Result<_, _>>()?;
            let mut spreads: Vec<f64> = subset.par_iter().map(|s| s.sample_spread()).collect();
            spreads.sort_by(f64::total_cmp);
            let spread = spreads[spreads.len() / 2];
            subsets.push((v.samples, subset, spread));
        }
        let (_, subset, spread) = subsets
            .iter()
            .find(|(n, _, _)| *n == v.samples)
            .expect("inserted just above");
        let spread = *spread;
        let selected: Vec<ChunkSamples>;
        let subset = match &v.dims {
            Some(d) => {
                selected = subset
                    .iter()
                    .map(|s| s.select_dims(d))
                    .collect::<Result<_, _>>()?;
                &selected
            }
            None => subset,
        };
        let h = dataset_bandwidth(v.bandwidth, v.estimator, subset)?;
        let config = EntropyConfig {
            estimator: v.estimator,
            bandwidth: h,
            pool_chunks: v.pool_chunks,
        };
        let curves: Vec<Vec<f64>> = subset
            .iter()
            .map(|s| entropy_curve(s, &config))
            .collect::<Result<_, _>>()?;
        for sv in &segs {
            let sc = SegmentConfig {
                outliers: sv.isolation_forest.then(|| IsolationForestConfig {
                    seed,
                    ..Default::default()
                }),
                hdbscan: HdbscanConfig {
                    min_cluster_size: sv.min_cluster_size,
                    min_samples: 5,
                },
                rule: sv.rule,
                anticipation: sv.anticipation,
                cut: sv.cut,
                smoothing: sv.smoothing,
            };
            let labels: Vec<Vec<Phase>> = crate::stages::segment_all(&curves, &sc)?
                .into_iter()
                .map(|s| s.labels)
                .collect();
            let sc = score(&curves, &labels, truth, plan);
            rows.push(Row {
                seed,
                proxy: proxy.into(),
                checkpoint: super::kebab_name(which),
                estimator: v.name.clone(),
                segmentation: sv.name.into(),
                precision_f1: sc.f1,
                auc: sc.auc,
                best_threshold_f1: sc.best_threshold_f1,
                precision_share: sc.share,
                true_share,
                planned_speedup: sc.speedup,
                proxy_kl: kl,
                sample_spread: spread,
                bandwidth: h,
            });
        }
    }
    Ok(rows)
}

/// A result tree's setting folder: the benchmark, with `-world` for `--heading world`
/// demonstrations, so rows of the two recorders never merge into one seed file (every study
/// before the heading existed recorded `world`; `face` is the default).
fn setting_dir(benchmark: demospeedup_sim::Benchmark, heading: Heading) -> String {
    let name = super::kebab_name(benchmark);
    match heading {
        Heading::Face => name,
        Heading::World => format!("{name}{WORLD_SUFFIX}"),
    }
}

const WORLD_SUFFIX: &str = "-world";

/// The report's name for a setting folder: `servo-lag-world` reads `servo-lag` · heading world.
fn setting_label(dir: &str) -> String {
    match dir.strip_suffix(WORLD_SUFFIX) {
        Some(b) => format!("`{b}` · heading world"),
        None => format!("`{dir}` · heading face"),
    }
}

/// `OUT/results/<setting>/<task>/seed<s>.json` (`setting_dir`): the seed's rows with the commit and command.
/// Rows of proxies (or checkpoints) this run did not ask for are kept from the file already
/// there, so a proxy can be added to a seed scored earlier; that file's commits and commands go
/// to `earlier`.
fn write_seed_results(
    args: &LabelsArgs,
    seed: u64,
    rows: &[Row],
    arms: Option<&[usize]>,
) -> Result<()> {
    let dir = seed_results_dir(args);
    std::fs::create_dir_all(&dir)?;
    let path = dir.join(format!("seed{seed}.json"));
    let heading = match args.stages.heading {
        Heading::World => " --heading world",
        Heading::Face => "",
    };
    let command = format!("demospeedup study labels --task {} --seeds {seed} --proxies {} --checkpoints {} --proxy-steps {} --samples {} --max-samples {}{heading}", args.task.name(), args.proxies.join(","), args.checkpoints.join(","), args.stages.proxy_steps, args.stages.samples, args.max_samples);
    let estimators: Vec<Value> = estimator_variants(args.stages.samples, args.max_samples, arms)
        .iter()
        .map(|v| serde_json::json!(v))
        .collect();
    let mut file = serde_json::json!({
        "commit": env!("DEMOSPEEDUP_COMMIT"),
        "command": command,
        "estimators": estimators,
        "segmentations": segment_variants(),
        "rows": rows,
    });
    if path.exists() {
        keep_earlier(&mut file, &read_json(&path)?, &path, |r| {
            args.proxies.contains(&r.proxy) && args.checkpoints.contains(&r.checkpoint)
        })?;
    }
    write_json(&path, &file)
}

/// `OUT/results/<setting>/<task>`: where the study writes its seed files.
fn seed_results_dir(args: &LabelsArgs) -> PathBuf {
    args.out
        .join("results")
        .join(setting_dir(args.stages.benchmark, args.stages.heading))
        .join(args.task.name())
}

/// Mean of a field over seeds, for one variant.
fn mean(rows: &[&Row], f: impl Fn(&Row) -> Option<f64>) -> Option<f64> {
    let v: Vec<f64> = rows.iter().filter_map(|r| f(r)).collect();
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

fn fmt(v: Option<f64>, digits: usize) -> String {
    v.map_or("–".into(), |v| format!("{v:.digits$}"))
}

/// Two tables, means over seeds: every proxy × checkpoint × estimator at the default
/// segmentation, and every segmentation of the default proxy's best checkpoint.
pub fn markdown(task: &str, setting: &str, seeds: &[u64], rows: &[Row]) -> String {
    let seeds: Vec<String> = seeds.iter().map(u64::to_string).collect();
    let mut md = format!(
        "#### Labels study · {} · {} · seeds {} (means over seeds)\n\n| proxy | ckpt | estimator | AUC | F1 | F1 of the best threshold | precision share (true) | planned speed-up | proxy KL | sample spread |\n|---|---|---|---|---|---|---|---|---|---|\n",
        task,
        setting,
        seeds.join(", ")
    );
    // A name whose means cover only `n` of the seeds (a variant added to some seeds only) says so.
    let of_seeds = |name: &str, n: usize| {
        if n < seeds.len() {
            format!("{name} ({n} of {} seeds)", seeds.len())
        } else {
            name.to_string()
        }
    };
    let mut keys: Vec<(String, String, String)> = Vec::new();
    for r in rows {
        let k = (r.proxy.clone(), r.checkpoint.clone(), r.estimator.clone());
        if !keys.contains(&k) {
            keys.push(k);
        }
    }
    for (p, c, e) in &keys {
        let sel: Vec<&Row> = rows
            .iter()
            .filter(|r| {
                (&r.proxy, &r.checkpoint, &r.estimator) == (p, c, e) && r.segmentation == "paper"
            })
            .collect();
        // Older files lack it: say over how many seeds it is a mean.
        let with_best = sel.iter().filter(|r| r.best_threshold_f1.is_some()).count();
        let best = match mean(&sel, |r| r.best_threshold_f1) {
            Some(v) if with_best < sel.len() => {
                format!("{v:.3} ({with_best} of {} seeds)", sel.len())
            }
            v => fmt(v, 3),
        };
        let proxy = of_seeds(p, sel.len());
        md += &format!(
            "| {proxy} | {c} | {e} | {} | {} | {best} | {} ({}) | {}× | {} | {} |\n",
            fmt(mean(&sel, |r| r.auc), 3),
            fmt(mean(&sel, |r| Some(r.precision_f1)), 3),
            fmt(mean(&sel, |r| Some(r.precision_share)), 2),
            fmt(mean(&sel, |r| Some(r.true_share)), 2),
            fmt(mean(&sel, |r| Some(r.planned_speedup)), 2),
            mean(&sel, |r| r.proxy_kl).map_or("–".into(), |v| format!("{v:.1e}")),
            mean(&sel, |r| Some(r.sample_spread)).map_or("–".into(), |v| format!("{v:.1e}")),
        );
    }
    let (p0, c0) = rows
        .first()
        .map(|r| (r.proxy.clone(), r.checkpoint.clone()))
        .unwrap_or_default();
    // The segmentations these rows were scored with (files older than a variant lack it).
    let segs: Vec<SegmentVariant> = segment_variants()
        .into_iter()
        .filter(|s| rows.iter().any(|r| r.segmentation == s.name))
        .collect();
    md += &format!(
        "\nSegmentations, proxy `{p0}` · `{c0}`: precision F1 (share)\n\n| estimator |{}\n|---|{}\n",
        segs.iter()
            .map(|s| format!(" {} |", s.name))
            .collect::<String>(),
        "---|".repeat(segs.len())
    );
    let mut estimators: Vec<&str> = Vec::new();
    for r in rows.iter().filter(|r| r.proxy == p0 && r.checkpoint == c0) {
        if !estimators.contains(&r.estimator.as_str()) {
            estimators.push(&r.estimator);
        }
    }
    for e in estimators {
        let n = rows
            .iter()
            .filter(|r| {
                r.proxy == p0 && r.checkpoint == c0 && r.estimator == e && r.segmentation == "paper"
            })
            .count();
        md += &format!("| {} |", of_seeds(e, n));
        for s in &segs {
            let sel: Vec<&Row> = rows
                .iter()
                .filter(|r| {
                    r.proxy == p0
                        && r.checkpoint == c0
                        && r.estimator == e
                        && r.segmentation == s.name
                })
                .collect();
            md += &format!(
                " {} ({}) |",
                fmt(mean(&sel, |r| Some(r.precision_f1)), 3),
                fmt(mean(&sel, |r| Some(r.precision_share)), 2)
            );
        }
        md += "\n";
    }
    md
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[test]
    fn world_heading_rows_have_their_own_setting_folder() {
        use demospeedup_sim::Benchmark;
        let face = setting_dir(Benchmark::ServoLag, Heading::Face);
        let world = setting_dir(Benchmark::ServoLag, Heading::World);
        assert_eq!(
            (face.as_str(), world.as_str()),
            ("servo-lag", "servo-lag-world")
        );
        assert_eq!(setting_label(&face), "`servo-lag` · heading face");
        assert_eq!(setting_label(&world), "`servo-lag` · heading world");
        assert_eq!(
            setting_dir(Benchmark::Standard, Heading::World),
            "standard-world"
        );
    }

    #[test]
    fn a_variant_scored_on_some_seeds_says_over_how_many_its_means_are() {
        let row = |seed, estimator: &str, f1| Row {
            seed,
            proxy: "default".into(),
            checkpoint: "best".into(),
            estimator: estimator.into(),
            segmentation: "paper".into(),
            precision_f1: f1,
            auc: Some(0.8),
            best_threshold_f1: Some(0.7),
            precision_share: 0.3,
            true_share: 0.3,
            planned_speedup: 3.0,
            proxy_kl: None,
            sample_spread: 0.01,
            bandwidth: 1.0,
        };
        let rows = [row(100, "a", 0.5), row(101, "a", 0.7), row(100, "b", 0.4)];
        let md = markdown("insertion", "x", &[100, 101], &rows);
        // Both tables: `a` over both seeds (F1 0.6), `b` marked as one seed's.
        assert!(
            md.contains("| default | best | a | 0.800 | 0.600 |"),
            "{md}"
        );
        assert!(md.contains("| default (1 of 2 seeds) | best | b |"), "{md}");
        assert!(md.contains("| a | 0.600 (0.30) |"), "{md}");
        assert!(md.contains("| b (1 of 2 seeds) | 0.400 (0.30) |"), "{md}");
    }

    fn stages(argv: &[&str]) -> Stages {
        #[derive(Parser)]
        struct Wrap {
            #[command(flatten)]
            s: Stages,
        }
        Wrap::try_parse_from(std::iter::once("study").chain(argv.iter().copied()))
            .unwrap()
            .s
    }

    #[test]
    fn variants_name_their_family_steps_rate_and_camera() {
        let st = stages(&[]);
        let v = |name: &str| proxy_variant(name, 100).unwrap();
        // dp is `run --policy diffusion`'s proxy (the cpu preset's 1e-3); dp-long LeRobot's
        // recipe over four times the steps, unless --lr names a rate.
        let dp = v("dp");
        assert_eq!((dp.family, dp.steps), (Family::Diffusion, 100));
        assert_eq!(dp.stages(&st).lr(), 1e-3);
        let long = v("dp-long");
        assert_eq!((long.family, long.steps), (Family::Diffusion, 400));
        assert_eq!(long.stages(&st).lr(), 1e-4);
        assert_eq!(long.stages(&stages(&["--lr", "3e-4"])).lr(), 3e-4);
        assert_eq!(v("long").steps, 200);
        // camera: ACT on the top camera, at 64x48 unless --image-size says otherwise.
        let cam = v("camera");
        assert_eq!(cam.family, Family::Act);
        assert_eq!(cam.stages(&st).image_size.as_deref(), Some("64x48"));
        let sized = stages(&["--image-size", "32x24"]);
        assert_eq!(cam.stages(&sized).image_size.as_deref(), Some("32x24"));
        assert_eq!(v("default").stages(&st).image_size, None);
        let e = proxy_variant("cam", 100).err().unwrap().to_string();
        assert!(
            e.contains("unknown variant `cam`") && e.contains("camera"),
            "{e}"
        );
    }

    #[test]
    fn rendered_demonstrations_must_be_the_plain_ones() {
        use demospeedup_data::{Episode, Format, Matrix};
        let episode = |a: f32, phase: Phase| Episode {
            index: 0,
            state: Matrix::new(2, 1, vec![0.0, 0.0]),
            action: Matrix::new(2, 1, vec![a, a]),
            extra: vec![],
            cameras: vec![],
            phases: Some(vec![phase, Phase::Casual]),
            source: PathBuf::new(),
            provenance: None,
        };
        let set = |episodes: Vec<Episode>| Dataset {
            root: PathBuf::new(),
            format: Format::ActHdf5,
            fps: 50.0,
            robot: None,
            tasks: vec![],
            action_names: None,
            episodes,
        };
        let plain = set(vec![episode(1.0, Phase::Precision)]);
        let (dir, plain_dir) = (Path::new("cells/demos-r"), Path::new("cells/demos-p"));
        assert!(same_episodes(&plain, &plain, dir, plain_dir).is_ok());
        for other in [
            set(vec![episode(2.0, Phase::Precision)]),
            set(vec![episode(1.0, Phase::Casual)]),
            set(vec![]),
        ] {
            let e = same_episodes(&other, &plain, dir, plain_dir)
                .unwrap_err()
                .to_string();
            assert!(
                e.starts_with("cells/demos-r: the rendered") && e.contains("cells/demos-p"),
                "{e}"
            );
        }
    }
}
