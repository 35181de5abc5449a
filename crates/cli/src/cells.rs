//! The experiment's stages as typed requests — record, train, label, plan from the recorded
//! phases, re-plan, evaluate — each run into a folder of its own (a *cell*). `run` gives the
//! cells fixed names; `compare` names them by a hash of the request, so arms that need the same
//! cell share it and a re-run skips what is finished. A request serialises its input folders by
//! their last component (a cell's hashed name), so a hash does not change when the whole
//! comparison folder moves.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::Parser;
use demospeedup_core::{Bandwidth, Estimator, PrecisionRule};
use demospeedup_policy::act::Preset;
use demospeedup_policy::normalize::ActionNorm;
use demospeedup_policy::run::{Family, Which};
use demospeedup_sim::render::Quality;
use demospeedup_sim::{Benchmark, Heading, Style, Task};
use serde::{Serialize, Serializer};
use serde_json::Value;

use crate::cmd::kebab_name;
use crate::run::read_json;

/// Parses a stage's arguments the way its command line would, so every default is the command's.
fn stage_args<A: clap::Args>(argv: Vec<String>) -> Result<A> {
    #[derive(Parser)]
    struct Wrap<A: clap::Args> {
        #[command(flatten)]
        a: A,
    }
    let argv = std::iter::once("demospeedup".to_string()).chain(argv);
    Ok(Wrap::<A>::try_parse_from(argv)?.a)
}

fn s(p: &Path) -> String {
    p.display().to_string()
}

fn leaf<S: Serializer>(p: &Path, ser: S) -> Result<S::Ok, S::Error> {
    ser.serialize_str(
        &p.file_name()
            .map_or(String::new(), |n| n.to_string_lossy().into()),
    )
}

fn leaf_opt<S: Serializer>(p: &Option<PathBuf>, ser: S) -> Result<S::Ok, S::Error> {
    match p {
        Some(p) => leaf(p, ser),
        None => ser.serialize_none(),
    }
}

fn leaf_pair<S: Serializer>(p: &Option<(PathBuf, PathBuf)>, ser: S) -> Result<S::Ok, S::Error> {
    let name = |p: &Path| {
        p.file_name()
            .map_or(String::new(), |n| n.to_string_lossy().into())
    };
    match p {
        Some((a, b)) => (name(a), name(b)).serialize(ser),
        None => ser.serialize_none(),
    }
}

/// FNV-1a (64 bit) of a request's JSON: a stable name for its cell.
pub fn hash<T: Serialize>(request: &T) -> String {
    let text = serde_json::to_string(request).unwrap_or_default();
    crate::shard::fnv(text.bytes())
}

/// `plan --auto`'s admission as a cell names it: replay success only (its default since
/// 2026-12-22; `plan --auto-tracking` is not reachable from a cell).
fn auto_rule<S: serde::Serializer>(_: &bool, ser: S) -> Result<S::Ok, S::Error> {
    ser.serialize_str("replay-success-lead")
}

/// Serde's test for the heading every cell recorded before it could be chosen.
fn is_world(h: &Heading) -> bool {
    *h == Heading::World
}

/// Serde's test for a min_cluster_size left out of a request or a file at the paper's 5.
pub fn is_paper_min_cluster_size(v: &usize) -> bool {
    *v == crate::cmd::PAPER_MIN_CLUSTER_SIZE
}

/// Serde's test for settings left out of a request or a file at 1.
pub fn is_one(v: &usize) -> bool {
    *v == 1
}

/// A cell that is already complete says so (so a resumed run shows what it kept).
fn kept(done: bool, path: &Path, what: &str) -> bool {
    if done {
        println!("{what}: kept from an earlier run ({})", path.display());
    }
    done
}

/// A plan stage (label, plan) is complete when its plan.json exists.
fn plan_done(out: &Path) -> bool {
    out.join("plan.json").exists()
}

/// `demospeedup record`.
#[derive(Serialize, Clone)]
pub struct Record {
    pub task: Task,
    pub style: Style,
    /// The grippers' heading (`world`, what every earlier cell recorded, is no part of the
    /// request's name, so those cells keep theirs and are never taken for `face` ones).
    #[serde(skip_serializing_if = "is_world")]
    pub heading: Heading,
    pub episodes: usize,
    pub seed: u64,
    pub benchmark: Benchmark,
    /// Rendered `top` camera (width, height) and its quality.
    pub render: Option<((usize, usize), Quality)>,
    #[serde(skip)]
    pub assets: PathBuf,
}

impl Record {
    /// Complete when its folder exists (`record` writes it atomically).
    pub fn done(&self, out: &Path) -> bool {
        out.exists()
    }

    pub fn ensure(&self, out: &Path) -> Result<()> {
        if kept(self.done(out), out, "record") {
            return Ok(());
        }
        let mut v = vec![
            "--task".into(),
            self.task.name().into(),
            "--episodes".into(),
            self.episodes.to_string(),
            "--style".into(),
            kebab_name(self.style),
            "--heading".into(),
            kebab_name(self.heading),
            "--seed".into(),
            self.seed.to_string(),
            "--out".into(),
            s(out),
            "--assets".into(),
            s(&self.assets),
            "--benchmark".into(),
            kebab_name(self.benchmark),
        ];
        if let Some(((w, h), quality)) = self.render {
            v.extend([
                "--render".into(),
                "--width".into(),
                w.to_string(),
                "--height".into(),
                h.to_string(),
                "--quality".into(),
                kebab_name(quality),
            ]);
        }
        crate::cmd::record::run(stage_args(v)?)
    }
}

/// The settings every training of an experiment shares.
#[derive(Serialize, Clone, Copy)]
pub struct Training {
    /// The family (not part of the request's name for ACT, so every earlier cell keeps its name).
    #[serde(skip_serializing_if = "is_act")]
    pub policy: Family,
    pub preset: Preset,
    pub batch_size: usize,
    pub lr: f64,
    pub action_norm: ActionNorm,
    pub seed: u64,
    /// Observe the `top` camera (and qpos, without the object state).
    pub camera: bool,
    /// The GPU it trains on (None: the CPU, and no part of the request's name, so every
    /// earlier cell keeps its name).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cuda: Option<usize>,
    /// Diffusion Policy's observation steps (1: no part of the request's name).
    #[serde(skip_serializing_if = "is_one")]
    pub n_obs_steps: usize,
}

fn is_act(f: &Family) -> bool {
    *f == Family::Act
}

/// `--device` for a cell's GPU (or the CPU).
pub fn device_arg(cuda: Option<usize>) -> String {
    cuda.map_or("cpu".into(), |i| format!("cuda:{i}"))
}

/// `demospeedup train`: on the demonstrations with chunk K (Origin, the proxy), or on a plan's
/// accelerated chunks (a fast policy).
#[derive(Serialize, Clone)]
pub struct Train {
    #[serde(serialize_with = "leaf")]
    pub dataset: PathBuf,
    #[serde(serialize_with = "leaf_opt")]
    pub plan: Option<PathBuf>,
    /// K without a plan (a plan carries its own).
    pub chunk: Option<usize>,
    pub steps: usize,
    pub training: Training,
    /// Train on the walk from frame 0 only (no replicate-before-downsample; not part of the
    /// request's name when false).
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub no_rbd: bool,
    /// Lead the plan's arm targets by the fitted tracking lag (`train --lag-lead`; not part of
    /// the name when off).
    #[serde(skip_serializing_if = "demospeedup_core::is_default")]
    pub lag_lead: crate::cmd::LagLead,
    /// The proxy's training variant (the labels study; not part of the name at the default).
    #[serde(skip_serializing_if = "ProxyOptions::is_default")]
    pub proxy: ProxyOptions,
    /// The task assets `--lag-lead replay` replays in (where they are is not part of the name).
    #[serde(skip)]
    pub assets: PathBuf,
}

/// How a proxy is trained, beyond the shared settings: the labels study's proxy variants.
#[derive(Serialize, Clone, Copy, Default, PartialEq, Debug)]
pub struct ProxyOptions {
    /// KL weight (None: the preset's 10).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub kl_weight: Option<f64>,
    /// Free bits λ per latent dimension (0 = off).
    #[serde(skip_serializing_if = "demospeedup_core::is_default")]
    pub kl_free_bits: f64,
    /// KL warm-up steps (0 = off).
    #[serde(skip_serializing_if = "demospeedup_core::is_default")]
    pub kl_anneal_steps: usize,
    /// Without the object state.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub no_env_state: bool,
}

impl ProxyOptions {
    pub fn is_default(&self) -> bool {
        *self == Self::default()
    }

    fn argv(&self) -> Vec<String> {
        let mut v = Vec::new();
        if let Some(w) = self.kl_weight {
            v.extend(["--kl-weight".into(), w.to_string()]);
        }
        if self.kl_free_bits > 0.0 {
            v.extend(["--kl-free-bits".into(), self.kl_free_bits.to_string()]);
        }
        if self.kl_anneal_steps > 0 {
            v.extend(["--kl-anneal-steps".into(), self.kl_anneal_steps.to_string()]);
        }
        if self.no_env_state {
            v.push("--no-env-state".into());
        }
        v
    }
}

impl Train {
    /// Complete when the last checkpoint reached the step count and the loss plot exists.
    pub fn done(&self, out: &Path) -> bool {
        read_json::<Value>(&out.join("checkpoints/last/state.json"))
            .ok()
            .and_then(|v| v["step"].as_u64())
            .is_some_and(|s| s as usize >= self.steps)
            && out.join("plots/loss.png").exists()
    }

    /// An interrupted training resumes.
    pub fn ensure(&self, out: &Path, what: &str) -> Result<()> {
        if kept(self.done(out), out, what) {
            return Ok(());
        }
        let t = &self.training;
        let mut v = vec![
            "--policy".into(),
            kebab_name(t.policy),
            "--dataset".into(),
            s(&self.dataset),
            "--out".into(),
            s(out),
            "--preset".into(),
            kebab_name(t.preset),
            "--steps".into(),
            self.steps.to_string(),
            "--batch-size".into(),
            t.batch_size.to_string(),
            "--lr".into(),
            t.lr.to_string(),
            "--action-norm".into(),
            kebab_name(t.action_norm),
            "--seed".into(),
            t.seed.to_string(),
            "--resume".into(),
        ];
        if t.camera {
            v.extend(["--camera".into(), "top".into(), "--no-env-state".into()]);
        }
        if t.n_obs_steps != 1 {
            v.extend(["--n-obs-steps".into(), t.n_obs_steps.to_string()]);
        }
        if let Some(p) = &self.plan {
            v.extend(["--plan".into(), s(p)]);
        }
        if let Some(k) = self.chunk {
            v.extend(["--chunk".into(), k.to_string()]);
        }
        if self.no_rbd {
            v.push("--no-rbd".into());
        }
        if self.lag_lead != crate::cmd::LagLead::Off {
            v.extend(["--lag-lead".into(), kebab_name(self.lag_lead)]);
        }
        if self.lag_lead == crate::cmd::LagLead::Replay {
            v.extend(["--assets".into(), s(&self.assets)]);
        }
        v.extend(["--device".into(), device_arg(t.cuda)]);
        v.extend(self.proxy.argv());
        crate::cmd::train::run(stage_args(v)?)
    }
}

/// How entropy becomes a plan (the `label` stage after sampling).
#[derive(Serialize, Clone)]
pub struct Labelling {
    pub samples: usize,
    pub seed: u64,
    pub estimator: Estimator,
    /// `label --entropy-dims` (not part of the name at `all`, what every cell before it saw).
    #[serde(skip_serializing_if = "is_all_dims")]
    pub entropy_dims: crate::cmd::EntropyDims,
    /// A fixed h serialises as the number (as before rules existed), a rule by its name.
    #[serde(serialize_with = "bandwidth_ser")]
    pub bandwidth: Bandwidth,
    pub rule: PrecisionRule,
    /// `label --pool-chunks` resolved for the estimator (not part of the name when absent: all
    /// K chunks, the paper's pool and what every cell before the option saw).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pool_chunks: Option<usize>,
    /// `label --precision-cut` resolved for the rule (not part of the name when absent: the
    /// rule's own cut, what every cell before the option used).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cut: Option<f64>,
    /// `label --min-cluster-size` resolved for the estimator (not part of the name at the
    /// paper's 5, what every cell before the option used).
    #[serde(skip_serializing_if = "is_paper_min_cluster_size")]
    pub min_cluster_size: usize,
    /// `label --smoothing` resolved for the estimator (not part of the name when absent: the
    /// paper's labels, what every cell before the option used).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub smoothing: Option<demospeedup_core::Smoothing>,
    /// `label --anticipate` (not part of the name at 0, the paper's labels).
    #[serde(skip_serializing_if = "demospeedup_core::is_default")]
    pub anticipation: usize,
    /// `label --gripper-guard` (not part of the name at 0, the paper's labels).
    #[serde(skip_serializing_if = "demospeedup_core::is_default")]
    pub gripper_guard: usize,
    pub r_low: usize,
    pub r_high: usize,
    /// The plan's precision lead (not part of the name at 0, Algorithm 1's).
    #[serde(skip_serializing_if = "demospeedup_core::is_default")]
    pub lead: usize,
    /// K of the fast policy (None: geometric consistency).
    pub chunk: Option<usize>,
    /// r_low / r_high chosen by `plan --auto` (then `r_low`/`r_high` are unused; not part of the
    /// name when false). Named by the replay test's rule, so a cell labelled under the earlier
    /// tracking-bounded rule (named `true`) is never taken for one of today's.
    #[serde(
        skip_serializing_if = "std::ops::Not::not",
        serialize_with = "auto_rule"
    )]
    pub auto_rates: bool,
    /// With `auto_rates`: replay the candidates led by the arm's tracking lag, as the fast
    /// policy is trained (`--lag-lead`; not part of the name when off).
    #[serde(skip_serializing_if = "demospeedup_core::is_default")]
    pub lag_lead: crate::cmd::LagLead,
    /// The GPU the proxy is sampled on (None: the CPU, not part of the name).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cuda: Option<usize>,
}

/// `demospeedup label`: the proxy's samples → entropy → labels → plan.
#[derive(Serialize, Clone)]
pub struct Label {
    #[serde(serialize_with = "leaf")]
    pub proxy: PathBuf,
    #[serde(serialize_with = "leaf")]
    pub dataset: PathBuf,
    pub labelling: Labelling,
    /// The proxy's weights (not part of the name at `best`, label's default).
    #[serde(serialize_with = "which", skip_serializing_if = "is_best")]
    pub checkpoint: Which,
    /// Keep the samples for re-estimation (not part of the name when false).
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub save_samples: bool,
    /// The simulator's assets (`plan --auto`).
    #[serde(skip)]
    pub assets: PathBuf,
}

/// `--bandwidth`'s text for a bandwidth.
pub fn bandwidth_arg(b: Bandwidth) -> String {
    match b {
        Bandwidth::Fixed(h) => h.to_string(),
        Bandwidth::Scott => "scott".into(),
        Bandwidth::Silverman => "silverman".into(),
    }
}

fn bandwidth_ser<S: Serializer>(b: &Bandwidth, ser: S) -> Result<S::Ok, S::Error> {
    match b {
        Bandwidth::Fixed(h) => ser.serialize_f64(*h),
        other => ser.serialize_str(&bandwidth_arg(*other)),
    }
}

fn is_all_dims(d: &crate::cmd::EntropyDims) -> bool {
    *d == crate::cmd::EntropyDims::All
}

fn is_best(w: &Which) -> bool {
    *w == Which::Best
}

fn which<S: Serializer>(w: &Which, ser: S) -> Result<S::Ok, S::Error> {
    ser.serialize_str(&kebab_name(*w))
}

/// An interrupted plan stage starts over: false when complete, else its folder is cleared.
fn fresh(out: &Path, what: &str) -> Result<bool> {
    if kept(plan_done(out), &out.join("plan.json"), what) {
        return Ok(false);
    }
    if out.exists() {
        std::fs::remove_dir_all(out).with_context(|| format!("clearing {}", out.display()))?;
    }
    Ok(true)
}

impl Label {
    /// Labelling with the `best` proxy weights, samples not kept (what `run` and `compare` do).
    pub fn new(proxy: &Path, dataset: &Path, labelling: Labelling, assets: &Path) -> Self {
        Self {
            proxy: proxy.to_path_buf(),
            dataset: dataset.to_path_buf(),
            labelling,
            checkpoint: Which::Best,
            save_samples: false,
            assets: assets.to_path_buf(),
        }
    }

    pub fn done(&self, out: &Path) -> bool {
        plan_done(out)
    }

    pub fn ensure(&self, out: &Path) -> Result<()> {
        if !fresh(out, "label")? {
            return Ok(());
        }
        let l = &self.labelling;
        let mut v = vec![
            "--proxy".into(),
            s(&self.proxy),
            "--dataset".into(),
            s(&self.dataset),
            "--samples".into(),
            l.samples.to_string(),
            "--out".into(),
            s(out),
            "--seed".into(),
            l.seed.to_string(),
            "--estimator".into(),
            kebab_name(l.estimator),
            "--bandwidth".into(),
            bandwidth_arg(l.bandwidth),
            "--entropy-dims".into(),
            l.entropy_dims.arg(),
            "--rule".into(),
            kebab_name(l.rule),
            "--precision-cut".into(),
            crate::cmd::PrecisionCut::arg(l.cut, l.rule),
            "--min-cluster-size".into(),
            l.min_cluster_size.to_string(),
            "--smoothing".into(),
            crate::cmd::SmoothingArg::arg(l.smoothing),
            "--anticipate".into(),
            l.anticipation.to_string(),
            "--gripper-guard".into(),
            l.gripper_guard.to_string(),
            "--r-low".into(),
            l.r_low.to_string(),
            "--r-high".into(),
            l.r_high.to_string(),
            "--lead".into(),
            l.lead.to_string(),
        ];
        if let Some(k) = l.chunk {
            v.extend(["--chunk".into(), k.to_string()]);
        }
        // Always named: `label`'s own default (`auto`) may not be what this cell asked for.
        v.extend([
            "--pool-chunks".into(),
            crate::cmd::PoolChunks::arg(l.pool_chunks),
        ]);
        v.extend(["--checkpoint".into(), kebab_name(self.checkpoint)]);
        v.extend(["--device".into(), device_arg(l.cuda)]);
        if l.auto_rates {
            v.extend(["--auto-rates".into(), "--assets".into(), s(&self.assets)]);
            if l.lag_lead != crate::cmd::LagLead::Off {
                v.extend(["--lag-lead".into(), kebab_name(l.lag_lead)]);
            }
        }
        if self.save_samples {
            v.push("--save-samples".into());
        }
        crate::cmd::label::run(stage_args(v)?)
    }
}

/// `demospeedup plan`: labels from a dataset's recorded phases (`--phases-from`, swapped with
/// `invert`), a labelled run's labels re-planned (`labels`: the folder holding labels.json), or
/// AWE*'s waypoints from a labelled run's entropy (`awe`, of the demonstrations `phases_from`).
#[derive(Serialize, Clone)]
pub struct Plan {
    /// AWE* from this labelled run's entropy (not part of the request's name when absent).
    #[serde(serialize_with = "leaf_opt", skip_serializing_if = "Option::is_none")]
    pub awe: Option<PathBuf>,
    /// The contact oracle on these demonstrations, its window matched to this labelled run's
    /// precision share (the pair; not part of the request's name when absent).
    #[serde(serialize_with = "leaf_pair", skip_serializing_if = "Option::is_none")]
    pub contacts: Option<(PathBuf, PathBuf)>,
    #[serde(serialize_with = "leaf_opt")]
    pub phases_from: Option<PathBuf>,
    pub invert: bool,
    #[serde(serialize_with = "leaf_opt")]
    pub labels: Option<PathBuf>,
    pub r_low: usize,
    pub r_high: usize,
    pub proxy_chunk: usize,
    pub chunk: Option<usize>,
    /// The task assets (the contact oracle replays the demonstrations).
    #[serde(skip)]
    pub assets: PathBuf,
}

impl Plan {
    pub fn done(&self, out: &Path) -> bool {
        plan_done(out)
    }

    pub fn ensure(&self, out: &Path) -> Result<()> {
        if !fresh(out, "plan")? {
            return Ok(());
        }
        if let Some(l) = &self.labels {
            std::fs::create_dir_all(out)?;
            std::fs::copy(l.join("labels.json"), out.join("labels.json"))
                .with_context(|| format!("copying {}/labels.json", l.display()))?;
        }
        let mut v = vec![
            "--run".into(),
            s(out),
            "--r-low".into(),
            self.r_low.to_string(),
            "--r-high".into(),
            self.r_high.to_string(),
            "--proxy-chunk".into(),
            self.proxy_chunk.to_string(),
        ];
        match (&self.awe, &self.contacts, &self.phases_from) {
            (Some(l), _, Some(d)) => v.extend(["--awe".into(), s(l), "--dataset".into(), s(d)]),
            (_, Some((d, l)), _) => v.extend([
                "--contacts-from".into(),
                s(d),
                "--window-share-of".into(),
                s(l),
                "--assets".into(),
                s(&self.assets),
            ]),
            (None, None, Some(d)) => v.extend(["--phases-from".into(), s(d)]),
            _ => {}
        }
        if self.invert {
            v.push("--invert".into());
        }
        if let Some(k) = self.chunk {
            v.extend(["--chunk".into(), k.to_string()]);
        }
        crate::cmd::plan::run(stage_args(v)?)
    }
}

/// `demospeedup eval` of a trained policy.
#[derive(Serialize, Clone)]
pub struct Eval {
    pub task: Task,
    #[serde(serialize_with = "leaf")]
    pub policy: PathBuf,
    pub checkpoint: Which,
    pub high_gain_gripper: bool,
    pub episodes: usize,
    pub seed: u64,
    pub benchmark: Benchmark,
    pub quality: Quality,
    /// Execute every N-th action of each predicted chunk (1: as trained; not part of the
    /// request's name then, so cells named before the option existed keep their names).
    #[serde(skip_serializing_if = "is_one")]
    pub test_time_stride: usize,
    /// The GPU the policy runs on (None: the CPU, not part of the name).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cuda: Option<usize>,
    /// GIFs of the first rollouts (0: none).
    pub video: usize,
    #[serde(skip)]
    pub assets: PathBuf,
}

impl Eval {
    /// Complete when metrics.json exists (`eval` writes it last).
    pub fn done(&self, out: &Path) -> bool {
        out.join("metrics.json").exists()
    }

    pub fn ensure(&self, out: &Path, what: &str) -> Result<()> {
        if kept(self.done(out), &out.join("metrics.json"), what) {
            return Ok(());
        }
        let mut v = vec![
            "--task".into(),
            self.task.name().into(),
            "--policy".into(),
            s(&self.policy),
            "--checkpoint".into(),
            kebab_name(self.checkpoint),
            "--episodes".into(),
            self.episodes.to_string(),
            "--seed".into(),
            self.seed.to_string(),
            "--high-gain-gripper".into(),
            self.high_gain_gripper.to_string(),
            "--out".into(),
            s(out),
            "--assets".into(),
            s(&self.assets),
            "--quality".into(),
            kebab_name(self.quality),
            "--benchmark".into(),
            kebab_name(self.benchmark),
        ];
        v.extend(["--device".into(), device_arg(self.cuda)]);
        if self.test_time_stride > 1 {
            v.extend([
                "--test-time-stride".into(),
                self.test_time_stride.to_string(),
            ]);
        }
        if self.video > 0 {
            v.extend(["--video".into(), self.video.to_string()]);
        }
        crate::cmd::eval::run(stage_args(v)?)
    }
}
