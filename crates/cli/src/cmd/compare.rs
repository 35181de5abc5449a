//! `demospeedup compare`: the paper's comparison — baselines, oracles and ablations of the same
//! demonstrations, each (arm, seed) evaluated on the same poses, pooled over training seeds with
//! paired statistics. Every stage is a cell keyed by a hash of its request (`cells.rs`), so arms
//! share what they have in common (one Origin per seed, one label stage) and a re-run resumes.

use std::collections::{BTreeMap, BTreeSet, HashMap, HashSet};
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use demospeedup_core::stats::mcnemar_exact;
use demospeedup_data::write_atomic;
use demospeedup_policy::host::Host;
use demospeedup_policy::run::{read_policy_file, Which};
use demospeedup_sim::rollout::wilson_ci95;
use demospeedup_sim::Task;
use serde::{Deserialize, Serialize};
use serde_json::Value;

use super::pipeline::Stages;
use crate::cells::{self, hash};
use crate::run::{read_json, write_json, PlanFile};

/// The arms `compare` builds, by their contract names (BENCHMARKS.md "The comparison").
pub const ARMS: [&str; 14] = [
    "origin",
    "origin-high-gain",
    "test-time-2x",
    "constant-2x",
    "constant-3x",
    "constant-4x",
    "awe",
    "contact-oracle",
    "phase-oracle",
    "inverse-oracle",
    "demospeedup",
    "no-rbd",
    "no-geometric",
    "no-high-gain",
];

/// Arms built but not run by default (named in `--arms`): `demospeedup-auto`, DemoSpeedup with
/// r_low / r_high chosen by `plan --auto` (the paper's comparison has no such row).
pub const EXTRA_ARMS: [&str; 1] = ["demospeedup-auto"];

/// The rate arms, named in `--arms`: `constant-Nx` (the recorded walk strided by N everywhere)
/// and `demospeedup-L-H` (DemoSpeedup's labels at r_low L, r_high H). Together they are the grid
/// `plan --auto` chooses from, so its pick can be placed on the trained policies' front.
pub const RATE_ARMS: &str = "constant-Nx, demospeedup-L-H (strides 1–20)";

/// The strides of a rate arm (`constant-3x` → (3, 3), `demospeedup-1-5` → (1, 5)), with whether
/// it plans from the entropy labels; None for any other name or a stride outside 1–20.
fn rate_arm(name: &str) -> Option<(usize, usize, bool)> {
    let stride = |s: &str| {
        s.parse::<usize>()
            .ok()
            .filter(|r| (1..=super::MAX_STRIDE).contains(r) && !s.starts_with(['+', '0']))
    };
    if let Some(n) = name
        .strip_prefix("constant-")
        .and_then(|s| s.strip_suffix('x'))
    {
        let r = stride(n)?;
        return Some((r, r, false));
    }
    let (l, h) = name.strip_prefix("demospeedup-")?.split_once('-')?;
    Some((stride(l)?, stride(h)?, true))
}

/// Arms whose GIFs the report shows side by side, when they are compared.
const FILMED: [&str; 3] = ["origin", "constant-3x", "demospeedup"];

#[derive(clap::Args)]
pub struct Args {
    /// Comparison folder: one sub-folder per cell, `table.json`, `table.md`, `pareto.png`,
    /// `report.html` and `results/` (the rows as small JSON files, for the repository).
    #[arg(long, default_value = "runs/compare")]
    pub out: PathBuf,
    /// `transfer_cube` or `insertion`.
    #[arg(long, default_value = "transfer_cube", value_parser = |s: &str| super::parse_kebab::<Task>(s, &super::TASKS))]
    pub task: Task,
    /// Comma-separated arms (default: every built arm): origin, origin-high-gain, test-time-2x,
    /// constant-2x, constant-3x, constant-4x, awe, contact-oracle, phase-oracle, inverse-oracle, demospeedup, no-rbd,
    /// no-geometric, no-high-gain; opt-in: demospeedup-auto (`plan --auto`'s rates) and the rate
    /// arms constant-Nx and demospeedup-L-H (DemoSpeedup's labels at r_low L, r_high H).
    #[arg(long, value_delimiter = ',')]
    pub arms: Vec<String>,
    /// Comma-separated training seeds (each records its own demonstrations).
    #[arg(long, value_delimiter = ',', default_value = "0")]
    pub seeds: Vec<u64>,
    /// Training seeds of every fast policy beside each of `--seeds`, comma-separated numbers
    /// or `seed` (that seed itself; the default): each arm with a plan trains and evaluates one
    /// fast policy per training seed, and its row pools them. Two trainings of one plan can
    /// differ by 0.26 in success (BENCHMARKS "Training variance"). Origin is trained once.
    #[arg(long, value_delimiter = ',', value_parser = super::fast_seed)]
    pub fast_seeds: Vec<super::FastSeed>,
    /// GIFs of the first rollouts of origin, constant-3x and demospeedup (first seed) for the
    /// report (0: none; needs EGL rendering).
    #[arg(long, default_value_t = 2)]
    pub videos: usize,
    /// Regenerate the tables from a tree of result rows (a comparison's `results/`, or the
    /// repository's) instead of running anything; prints Markdown.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// With `--report`: replace the text between `<!-- compare begin -->` and
    /// `<!-- compare end -->` in this file.
    #[arg(long, requires = "report")]
    pub update: Option<PathBuf>,
    #[command(flatten)]
    pub stages: Stages,
}

/// How an arm's policy is made.
#[derive(Clone, Copy)]
enum Source {
    /// Origin, trained on the demonstrations.
    Origin,
    /// A plan from the recorded phases (swapped with `invert`) at these strides.
    Phases {
        r_low: usize,
        r_high: usize,
        invert: bool,
    },
    /// DemoSpeedup's entropy labels (fast K by geometric consistency).
    Entropy,
    /// DemoSpeedup's labels with the proxy's K (no geometric consistency).
    EntropyProxyChunk,
    /// DemoSpeedup's labels with r_low / r_high from `plan --auto`.
    EntropyAuto,
    /// DemoSpeedup's labels at these strides (fast K by geometric consistency).
    EntropyRates { r_low: usize, r_high: usize },
    /// AWE*'s waypoints, with the proxy's entropy as the error budget, at 2×.
    Awe,
    /// Precision around every change of the object contacts, the window matched to
    /// DemoSpeedup's precision share; 2/4 walk.
    Contacts,
}

struct ArmSpec {
    source: Source,
    high_gain: bool,
    /// Test-time stride of each predicted chunk (1: as trained).
    stride: usize,
    /// Train on the walk from frame 0 only (no replicate-before-downsample).
    no_rbd: bool,
}

fn arm_spec(name: &str, st: &Stages) -> Option<ArmSpec> {
    let arm = |source, high_gain| ArmSpec {
        source,
        high_gain,
        stride: 1,
        no_rbd: false,
    };
    let fast = |source| arm(source, true);
    let phases = |r_low, r_high, invert| Source::Phases {
        r_low,
        r_high,
        invert,
    };
    Some(match name {
        "origin" => arm(Source::Origin, false),
        "origin-high-gain" => fast(Source::Origin),
        // The Origin checkpoint at Origin's gain, each chunk strided by 2 at test time.
        "test-time-2x" => ArmSpec {
            stride: 2,
            ..arm(Source::Origin, false)
        },
        "awe" => fast(Source::Awe),
        "contact-oracle" => fast(Source::Contacts),
        "phase-oracle" => fast(phases(st.r_low, st.r_high, false)),
        "inverse-oracle" => fast(phases(st.r_low, st.r_high, true)),
        "demospeedup" => fast(Source::Entropy),
        "no-geometric" => fast(Source::EntropyProxyChunk),
        "no-rbd" => ArmSpec {
            no_rbd: true,
            ..fast(Source::Entropy)
        },
        "no-high-gain" => arm(Source::Entropy, false),
        "demospeedup-auto" => fast(Source::EntropyAuto),
        _ => match rate_arm(name)? {
            (r_low, r_high, true) => fast(Source::EntropyRates { r_low, r_high }),
            (r_low, r_high, false) => fast(phases(r_low, r_high, false)),
        },
    })
}

/// An arm's tracking lead: `casual` (and `replay`'s fallback) leads by the arm's own labels,
/// so the arms whose strides use no labels (constant-Nx, whose labels.json holds the recorded
/// phases; AWE*, which has none) are led everywhere instead of by phases they never used.
fn arm_lead(source: &Source, lead: super::LagLead) -> super::LagLead {
    match (source, lead) {
        (Source::Phases { r_low, r_high, .. }, super::LagLead::Casual | super::LagLead::Replay)
            if r_low == r_high =>
        {
            super::LagLead::Auto
        }
        (Source::Awe, super::LagLead::Casual | super::LagLead::Replay) => super::LagLead::Auto,
        _ => lead,
    }
}

/// One stage to run, in its hashed folder.
enum Job {
    Record(cells::Record),
    Train(cells::Train),
    Label(cells::Label),
    Plan(cells::Plan),
    Eval(cells::Eval),
}

struct Cell {
    dir: PathBuf,
    job: Job,
    /// What the progress line says.
    what: String,
    /// Relative cost, for the ETA (training steps; other stages a guess in step units).
    cost: f64,
}

impl Cell {
    fn run(&self) -> Result<()> {
        let what = format!("compare: {}", self.what);
        match &self.job {
            Job::Record(r) => r.ensure(&self.dir),
            Job::Train(t) => t.ensure(&self.dir, &what),
            Job::Label(l) => l.ensure(&self.dir),
            Job::Plan(p) => p.ensure(&self.dir),
            Job::Eval(e) => e.ensure(&self.dir, &what),
        }
    }

    /// Whether a previous run finished it (then it costs nothing now): what `ensure` skips.
    fn finished(&self) -> bool {
        let d = &self.dir;
        match &self.job {
            Job::Record(r) => r.done(d),
            Job::Train(t) => t.done(d),
            Job::Label(l) => l.done(d),
            Job::Plan(p) => p.done(d),
            Job::Eval(e) => e.done(d),
        }
    }
}

/// The cells of a comparison, each once, in the order that finishes whole arms early.
struct Graph {
    root: PathBuf,
    cells: Vec<Cell>,
    seen: HashSet<PathBuf>,
    /// Each cell's request, for the result files.
    requests: HashMap<PathBuf, Value>,
}

impl Graph {
    fn add<T: Serialize>(
        &mut self,
        kind: &str,
        request: &T,
        job: Job,
        what: String,
        cost: f64,
    ) -> PathBuf {
        let dir = self.root.join(format!("{kind}-{}", hash(request)));
        if self.seen.insert(dir.clone()) {
            self.requests.insert(
                dir.clone(),
                serde_json::to_value(request).unwrap_or(Value::Null),
            );
            self.cells.push(Cell {
                dir: dir.clone(),
                job,
                what,
                cost,
            });
        }
        dir
    }
}

/// A cell's request with its folder name.
fn request_of(g: &Graph, dir: &Path) -> Value {
    serde_json::json!({
        "cell": dir.file_name().map(|n| n.to_string_lossy().into_owned()),
        "request": g.requests.get(dir),
    })
}

/// An arm × seed × training × checkpoint: the evaluation cell that gives its row, and what
/// made it.
struct Planned {
    arm: String,
    seed: u64,
    /// The fast policy's training seed where it is not `seed`.
    fast_seed: Option<u64>,
    checkpoint: Which,
    eval: PathBuf,
    policy: PathBuf,
    plan: Option<PathBuf>,
    /// Every request on the way, for the result file.
    config: Value,
}

/// Everything a comparison runs: the cells, the rows they give, and the filmed rollouts.
struct Comparison {
    graph: Graph,
    planned: Vec<Planned>,
    films: Vec<(String, cells::Eval)>,
}

fn plan_graph(args: &Args, arms: &[String]) -> Result<Comparison> {
    let st = &args.stages;
    let mut g = Graph {
        root: args.out.join("cells"),
        cells: Vec::new(),
        seen: HashSet::new(),
        requests: HashMap::new(),
    };
    let mut planned = Vec::new();
    let mut films = Vec::new();
    let eval_cost = st.eval_episodes as f64 * 6.0;
    // The fast policies' K: ACT's by geometric consistency (none here); Diffusion Policy's half
    // the proxy's horizon, a multiple of 8 for its U-Net, as `run` (48 → 24).
    let fast_k = st.fast_chunk(None);
    for &seed in &args.seeds {
        let record = st.record(args.task, seed)?;
        let demos = g.add(
            "demos",
            &record,
            Job::Record(record.clone()),
            format!("record seed {seed}"),
            50.0,
        );
        let origin_req = st.origin(&demos, seed)?;
        let origin = g.add(
            "train",
            &origin_req,
            Job::Train(origin_req.clone()),
            format!("train origin seed {seed}"),
            st.proxy_steps as f64,
        );
        for arm in arms {
            let spec = arm_spec(arm, st).context("arm")?;
            // The label cell of this seed (with `auto_rates`: plan --auto's rates); the graph
            // keeps one cell per request, so arms that share it get the same folder.
            let label_with = |g: &mut Graph, auto_rates: bool| {
                let req = cells::Label::new(
                    &origin,
                    &demos,
                    st.labelling_rates(seed, fast_k, auto_rates),
                    &st.assets,
                );
                let (what, cost) = if auto_rates {
                    (format!("label (automatic rates) seed {seed}"), 800.0)
                } else {
                    (format!("label seed {seed}"), 500.0)
                };
                g.add("label", &req, Job::Label(req.clone()), what, cost)
            };
            let label = |g: &mut Graph| label_with(g, false);
            let plan_req = |phases_from: Option<&Path>,
                            labels: Option<&Path>,
                            r_low,
                            r_high,
                            invert,
                            chunk| cells::Plan {
                awe: None,
                contacts: None,
                phases_from: phases_from.map(Path::to_path_buf),
                invert,
                labels: labels.map(Path::to_path_buf),
                r_low,
                r_high,
                proxy_chunk: st.proxy_chunk(),
                chunk,
                assets: st.assets.clone(),
            };
            let add_plan = |g: &mut Graph, req: cells::Plan, cost: f64| {
                g.add(
                    "plan",
                    &req,
                    Job::Plan(req.clone()),
                    format!("plan {arm} seed {seed}"),
                    cost,
                )
            };
            // Costs are guesses for the ETA; the entropy labels' plan is the label stage's.
            let plan = match spec.source {
                Source::Origin => None,
                Source::Entropy => Some(label(&mut g)),
                Source::EntropyAuto => Some(label_with(&mut g, true)),
                Source::Phases {
                    r_low,
                    r_high,
                    invert,
                } => {
                    let req = plan_req(Some(&demos), None, r_low, r_high, invert, fast_k);
                    Some(add_plan(&mut g, req, 5.0))
                }
                Source::EntropyRates { r_low, r_high } => {
                    let labels = label(&mut g);
                    let req = plan_req(None, Some(&labels), r_low, r_high, false, fast_k);
                    Some(add_plan(&mut g, req, 5.0))
                }
                Source::EntropyProxyChunk => {
                    let labels = label(&mut g);
                    let req = plan_req(
                        None,
                        Some(&labels),
                        st.r_low,
                        st.r_high,
                        false,
                        Some(st.proxy_chunk()),
                    );
                    Some(add_plan(&mut g, req, 5.0))
                }
                Source::Contacts => {
                    let labels = label(&mut g);
                    let req = cells::Plan {
                        contacts: Some((demos.clone(), labels)),
                        ..plan_req(None, None, st.r_low, st.r_high, false, fast_k)
                    };
                    Some(add_plan(&mut g, req, 100.0))
                }
                Source::Awe => {
                    let labels = label(&mut g);
                    let req = cells::Plan {
                        awe: Some(labels),
                        ..plan_req(Some(&demos), None, st.r_low, st.r_high, false, fast_k)
                    };
                    Some(add_plan(&mut g, req, 20.0))
                }
            };
            // Origin's arms: its one policy; an arm with a plan: one fast policy per training
            // seed (the seed itself first, the cell every earlier comparison made).
            let policies: Vec<(Option<u64>, PathBuf)> = match &plan {
                None => vec![(None, origin.clone())],
                Some(p) => {
                    let mut each = Vec::new();
                    for f in super::FastSeed::all(&args.fast_seeds, seed)? {
                        let req = cells::Train {
                            lag_lead: arm_lead(&spec.source, st.lag_lead),
                            ..st.fast(&demos, p, f, spec.no_rbd)?
                        };
                        let fast_seed = (f != seed).then_some(f);
                        let dir = g.add(
                            "train",
                            &req,
                            Job::Train(req.clone()),
                            format!("train {arm} seed {seed}{}", training(fast_seed)),
                            // A fast policy's chunk is ~2.5× shorter: ~2.5× faster steps.
                            0.4 * st.fast_steps as f64,
                        );
                        each.push((fast_seed, dir));
                    }
                    each
                }
            };
            // The table uses `last` (the official choice); Origin and DemoSpeedup also `best`.
            let checkpoints: &[Which] = if arm == "origin" || arm == "demospeedup" {
                &[Which::Last, Which::Best]
            } else {
                &[Which::Last]
            };
            for (fast_seed, policy) in &policies {
                for &checkpoint in checkpoints {
                    let mut req = st.eval(args.task, policy, checkpoint, spec.high_gain);
                    req.test_time_stride = spec.stride;
                    let eval = g.add(
                        "eval",
                        &req,
                        Job::Eval(req.clone()),
                        format!(
                            "eval {arm} ({}) seed {seed}{}",
                            super::kebab_name(checkpoint),
                            training(*fast_seed)
                        ),
                        eval_cost,
                    );
                    // Every request on the way, each under its cell's name.
                    let config = serde_json::json!({
                        "record": record,
                        "origin": origin_req,
                        "plan": plan.as_ref().map(|p| request_of(&g, p)),
                        "fast": plan.as_ref().map(|_| request_of(&g, policy)),
                        "eval": request_of(&g, &eval),
                    });
                    planned.push(Planned {
                        arm: arm.clone(),
                        seed,
                        fast_seed: *fast_seed,
                        checkpoint,
                        eval,
                        policy: policy.clone(),
                        plan: plan.clone(),
                        config,
                    });
                }
            }
            let policy = &policies[0].1;
            if args.videos > 0 && seed == args.seeds[0] && FILMED.contains(&arm.as_str()) {
                let mut req = st.eval(args.task, policy, Which::Last, spec.high_gain);
                req.episodes = args.videos;
                req.video = args.videos;
                films.push((arm.clone(), req));
            }
        }
    }
    Ok(Comparison {
        graph: g,
        planned,
        films,
    })
}

/// `" (training seed F)"` for a fast policy trained with another seed than its
/// demonstrations'.
fn training(fast_seed: Option<u64>) -> String {
    fast_seed.map_or(String::new(), |f| format!(" (training seed {f})"))
}

/// One row of the table: an arm, a training seed and a checkpoint on the evaluation poses.
#[derive(Serialize, Deserialize, Clone)]
pub struct Row {
    pub task: String,
    pub policy: String,
    pub benchmark: String,
    pub arm: String,
    pub seed: u64,
    /// The fast policy's training seed where it is not `seed` (`compare --fast-seeds`; absent
    /// in every row before the option).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fast_seed: Option<u64>,
    /// `last` (what the table uses) or `best` (minimum validation loss).
    pub checkpoint: String,
    pub success_rate: f64,
    pub success_ci95: [f64; 2],
    pub mean_success_len: Option<f64>,
    pub n_success: usize,
    /// Origin's mean successful length over this arm's, same seed (ratio of means).
    pub speedup_vs_origin: Option<f64>,
    /// The policy's folder.
    pub policy_dir: String,
    /// The plan's folder (accelerated arms).
    #[serde(default)]
    pub plan_dir: Option<String>,
    /// The evaluation cell's hash (its folder name).
    pub config_hash: String,
    /// The plan's planned speed-up and precision share (accelerated arms).
    pub plan_speedup: Option<f64>,
    pub precision_share: Option<f64>,
    /// Per evaluation pose: steps to success, `null` for a failure — what the paired tests pair.
    pub lengths: Vec<Option<usize>>,
}

/// An arm pooled over its seeds, paired with Origin (`last`) on the same seeds and poses.
#[derive(Serialize, Deserialize, Clone)]
pub struct Pooled {
    pub task: String,
    pub policy: String,
    pub benchmark: String,
    pub arm: String,
    pub checkpoint: String,
    pub seeds: Vec<u64>,
    /// Its rows: one per seed, or several where a seed's fast policy was trained more than once
    /// (absent in files written before `--fast-seeds`: one per seed).
    #[serde(default)]
    pub trainings: usize,
    pub rollouts: usize,
    pub success_rate: f64,
    pub success_ci95: [f64; 2],
    pub mean_success_len: Option<f64>,
    /// Origin's pooled mean successful length over this arm's.
    pub speedup_ratio_of_means: Option<f64>,
    /// The per-row (seed and training) speed-ups' range.
    pub speedup_seed_range: Option<[f64; 2]>,
    /// Origin's mean length over this arm's on the poses where both succeeded.
    pub paired_speedup: Option<f64>,
    pub paired_n: usize,
    /// Exact McNemar test of success against Origin (and against the phase oracle).
    pub mcnemar_p_vs_origin: Option<f64>,
    pub mcnemar_p_vs_phase_oracle: Option<f64>,
}

fn mean(v: impl Iterator<Item = f64>) -> Option<f64> {
    let (n, s) = v.fold((0usize, 0.0), |(n, s), x| (n + 1, s + x));
    (n > 0).then(|| s / n as f64)
}

/// a / b where both are known and b is positive (a speed-up: Origin's length over an arm's).
pub fn ratio(a: Option<f64>, b: Option<f64>) -> Option<f64> {
    match (a, b) {
        (Some(a), Some(b)) if b > 0.0 => Some(a / b),
        _ => None,
    }
}

/// Paired over (seed, training, pose) on the seeds both have: the discordant counts and the
/// lengths where both succeeded. A row pairs with the reference's row of its seed and training,
/// or with the reference's only row of its seed (Origin, trained once): then each training of
/// the arm meets the same reference rollouts, which the exact test takes as independent.
struct Pairing {
    only_reference: usize,
    only_arm: usize,
    both: Vec<(f64, f64)>,
}

fn pair(reference: &[&Row], arm: &[&Row]) -> Option<Pairing> {
    let mut p = Pairing {
        only_reference: 0,
        only_arm: 0,
        both: Vec::new(),
    };
    let mut common = 0;
    for r in arm {
        // A seed the reference has not run yet pairs with nothing.
        let same_seed: Vec<&&Row> = reference.iter().filter(|o| o.seed == r.seed).collect();
        let o = match same_seed.iter().find(|o| o.fast_seed == r.fast_seed) {
            Some(o) => o,
            None if same_seed.len() == 1 => same_seed[0],
            None => continue,
        };
        if o.lengths.len() != r.lengths.len() {
            return None;
        }
        common += 1;
        for (x, y) in o.lengths.iter().zip(&r.lengths) {
            match (x, y) {
                (Some(x), Some(y)) => p.both.push((*x as f64, *y as f64)),
                (Some(_), None) => p.only_reference += 1,
                (None, Some(_)) => p.only_arm += 1,
                (None, None) => {}
            }
        }
    }
    (common > 0).then_some(p)
}

impl Pairing {
    fn mcnemar(&self) -> f64 {
        mcnemar_exact(self.only_reference, self.only_arm)
    }
}

/// Pools the rows of one (task, policy, benchmark), arms in the order they first appear.
pub fn pool(rows: &[Row]) -> Vec<Pooled> {
    let mut keys: Vec<(String, String)> = Vec::new();
    for r in rows {
        let k = (r.arm.clone(), r.checkpoint.clone());
        if !keys.contains(&k) {
            keys.push(k);
        }
    }
    let select = |arm: &str, ckpt: &str| -> Vec<&Row> {
        rows.iter()
            .filter(|r| r.arm == arm && r.checkpoint == ckpt)
            .collect()
    };
    let origin = select("origin", "last");
    let oracle = select("phase-oracle", "last");
    let pooled_len = |rs: &[&Row]| {
        mean(
            rs.iter()
                .flat_map(|r| r.lengths.iter().flatten().map(|&l| l as f64)),
        )
    };
    keys.iter()
        .map(|(arm, ckpt)| {
            let rs = select(arm, ckpt);
            // Origin on this arm's seeds only (seeds may not all have run every arm yet).
            let origin_here: Vec<&Row> = origin
                .iter()
                .copied()
                .filter(|o| rs.iter().any(|r| r.seed == o.seed))
                .collect();
            let origin_len = pooled_len(&origin_here);
            let n: usize = rs.iter().map(|r| r.lengths.len()).sum();
            let k: usize = rs.iter().map(|r| r.n_success).sum();
            let len = pooled_len(&rs);
            let per_seed: Vec<f64> = rs.iter().filter_map(|r| r.speedup_vs_origin).collect();
            let range = (!per_seed.is_empty()).then(|| {
                per_seed
                    .iter()
                    .fold([f64::INFINITY, f64::NEG_INFINITY], |[lo, hi], &x| {
                        [lo.min(x), hi.max(x)]
                    })
            });
            let vs_origin = (!origin.is_empty()).then(|| pair(&origin, &rs)).flatten();
            let vs_oracle = (!oracle.is_empty()).then(|| pair(&oracle, &rs)).flatten();
            let (paired_speedup, paired_n) = match vs_origin.as_ref().map(|p| &p.both) {
                Some(both) if !both.is_empty() => (
                    ratio(
                        mean(both.iter().map(|p| p.0)),
                        mean(both.iter().map(|p| p.1)),
                    ),
                    both.len(),
                ),
                _ => (None, 0),
            };
            Pooled {
                task: rs[0].task.clone(),
                policy: rs[0].policy.clone(),
                benchmark: rs[0].benchmark.clone(),
                arm: arm.clone(),
                checkpoint: ckpt.clone(),
                seeds: rs
                    .iter()
                    .map(|r| r.seed)
                    .collect::<BTreeSet<_>>()
                    .into_iter()
                    .collect(),
                trainings: rs.len(),
                rollouts: n,
                success_rate: if n == 0 { 0.0 } else { k as f64 / n as f64 },
                success_ci95: wilson_ci95(k, n),
                mean_success_len: len,
                speedup_ratio_of_means: ratio(origin_len, len),
                speedup_seed_range: range,
                paired_speedup,
                paired_n,
                mcnemar_p_vs_origin: vs_origin.as_ref().map(Pairing::mcnemar),
                mcnemar_p_vs_phase_oracle: vs_oracle.as_ref().map(Pairing::mcnemar),
            }
        })
        .collect()
}

fn f(v: Option<f64>, digits: usize) -> String {
    v.map_or("–".into(), |x| format!("{x:.digits$}"))
}

fn p_value(p: Option<f64>) -> String {
    match p {
        None => "–".into(),
        Some(p) if p < 1e-3 => format!("{p:.0e}"),
        Some(p) => format!("{p:.3}"),
    }
}

/// The premise test in words: the recorded phases as labels against their swap and against a
/// constant rate of about the same mean (BENCHMARKS.md "A benchmark that can tell").
fn premise(pooled: &[Pooled]) -> Option<String> {
    let get = |a: &str| pooled.iter().find(|p| p.arm == a && p.checkpoint == "last");
    let oracle = get("phase-oracle")?;
    let mut s = format!(
        "Premise test: the phase oracle {:.2} at {} steps",
        oracle.success_rate,
        f(oracle.mean_success_len, 0)
    );
    for a in ["inverse-oracle", "constant-3x", "constant-4x"] {
        if let Some(p) = get(a) {
            s.push_str(&format!(
                "; {a} {:.2} at {} steps (McNemar vs the oracle p = {})",
                p.success_rate,
                f(p.mean_success_len, 0),
                p_value(p.mcnemar_p_vs_phase_oracle)
            ));
        }
    }
    s.push('.');
    Some(s)
}

/// The Markdown table of one (task, policy, benchmark).
pub fn markdown(pooled: &[Pooled]) -> String {
    let Some(first) = pooled.first() else {
        return String::new();
    };
    let seeds = |p: &Pooled| {
        p.seeds
            .iter()
            .map(u64::to_string)
            .collect::<Vec<_>>()
            .join(",")
    };
    // Arms whose seeds differ from the first's say theirs.
    let uneven = pooled.iter().any(|p| p.seeds != first.seeds);
    let mut t = format!(
        "#### {} · {} · `{}` · seeds {}{} · {} rollouts per seed\n\n",
        first.task,
        match first.policy.as_str() {
            "diffusion" => "Diffusion Policy".to_string(),
            other => other.to_uppercase(),
        },
        first.benchmark,
        seeds(first),
        if uneven {
            " (other arms: as listed)"
        } else {
            ""
        },
        first.rollouts / first.trainings.max(first.seeds.len()).max(1)
    );
    if let Some(p) = premise(pooled) {
        t.push_str(&p);
        t.push_str("\n\n");
    }
    t.push_str("| arm | checkpoint | success [95 % CI] | mean successful length | speed-up (ratio of means) [seed range] | paired speed-up (n) | McNemar p vs origin | vs phase-oracle |\n|---|---|---|---|---|---|---|---|\n");
    for p in pooled {
        let mut arm = if uneven {
            format!("{} (seeds {})", p.arm, seeds(p))
        } else {
            p.arm.clone()
        };
        if p.trainings > p.seeds.len() {
            arm.push_str(&format!(" ({} trainings)", p.trainings));
        }
        let range = p
            .speedup_seed_range
            .map_or(String::new(), |[a, b]| format!(" [{a:.2}, {b:.2}]"));
        t.push_str(&format!(
            "| {} | {} | {:.2} [{:.2}, {:.2}] | {} | {}×{range} | {}× ({}) | {} | {} |\n",
            arm,
            p.checkpoint,
            p.success_rate,
            p.success_ci95[0],
            p.success_ci95[1],
            f(p.mean_success_len, 1),
            f(p.speedup_ratio_of_means, 2),
            f(p.paired_speedup, 2),
            p.paired_n,
            p_value(p.mcnemar_p_vs_origin),
            p_value(p.mcnemar_p_vs_phase_oracle),
        ));
    }
    t
}

/// A result file under `results/`: one row, the requests that made it and the commit.
#[derive(Serialize, Deserialize)]
struct ResultFile {
    row: Row,
    commit: String,
    command: String,
    config: Value,
    /// The machine that trained the row's policy and the one that evaluated it (absent in
    /// files written before they were recorded): the same seed is another sample on another CPU.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    train_host: Option<Host>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    eval_host: Option<Host>,
}

pub fn run(args: Args) -> Result<()> {
    if let Some(dir) = &args.report {
        return report(dir, args.update.as_deref());
    }
    args.stages.check()?;
    let arms: Vec<String> = if args.arms.is_empty() {
        ARMS.iter().map(|s| s.to_string()).collect()
    } else {
        args.arms.clone()
    };
    for a in &arms {
        if arm_spec(a, &args.stages).is_none() {
            bail!(
                "--arms: unknown arm `{a}`, expected some of: {}, {}, {RATE_ARMS}",
                ARMS.join(", "),
                EXTRA_ARMS.join(", ")
            );
        }
    }
    if args.seeds.is_empty() {
        bail!("--seeds: expected at least one seed");
    }
    for &seed in &args.seeds {
        super::FastSeed::all(&args.fast_seeds, seed)?;
    }
    crate::outdir::prepare(&args.out, crate::outdir::Kind::Compare, &[])?;
    let started = Instant::now();
    let Comparison {
        graph,
        planned,
        films,
    } = plan_graph(&args, &arms)?;
    let total = graph.cells.len();
    let finished: Vec<bool> = graph.cells.iter().map(Cell::finished).collect();
    let todo: f64 = graph
        .cells
        .iter()
        .zip(&finished)
        .filter(|(_, &f)| !f)
        .map(|(c, _)| c.cost)
        .sum();
    let mut spent = 0.0;
    for ((i, cell), &skip) in graph.cells.iter().enumerate().zip(&finished) {
        let elapsed = started.elapsed().as_secs_f64();
        let eta = (spent > 0.0).then(|| elapsed / spent * (todo - spent).max(0.0));
        println!(
            "compare: cell {}/{total}: {}{} · {:.1} min{}",
            i + 1,
            cell.what,
            if skip { " (done)" } else { "" },
            elapsed / 60.0,
            eta.map_or(String::new(), |e| format!(", ETA {:.1} min", e / 60.0))
        );
        cell.run()
            .with_context(|| format!("compare: {} ({})", cell.what, cell.dir.display()))?;
        if !skip {
            spent += cell.cost;
        }
    }
    let benchmark = super::kebab_name(args.stages.benchmark);
    let mut rows = Vec::new();
    let mut hosts = Vec::new();
    for p in &planned {
        let m: Value = read_json(&p.eval.join("metrics.json"))?;
        hosts.push((
            read_policy_file(&p.policy)?.host,
            serde_json::from_value::<Option<Host>>(m["host"].clone())?,
        ));
        let lengths: Vec<Option<usize>> = m["per_episode"]
            .as_array()
            .context("metrics.json: per_episode")?
            .iter()
            .map(|e| e["steps_to_success"].as_u64().map(|v| v as usize))
            .collect();
        let plan: Option<PlanFile> = p
            .plan
            .as_ref()
            .map(|d| read_json(&d.join("plan.json")))
            .transpose()?;
        rows.push(Row {
            task: args.task.name().into(),
            policy: super::kebab_name(args.stages.policy),
            benchmark: benchmark.clone(),
            arm: p.arm.clone(),
            seed: p.seed,
            fast_seed: p.fast_seed,
            checkpoint: super::kebab_name(p.checkpoint),
            success_rate: m["success_rate"].as_f64().unwrap_or(0.0),
            success_ci95: serde_json::from_value(m["success_ci95"].clone())?,
            mean_success_len: m["mean_success_len"].as_f64(),
            n_success: lengths.iter().flatten().count(),
            speedup_vs_origin: None,
            policy_dir: p.policy.display().to_string(),
            plan_dir: p.plan.as_ref().map(|d| d.display().to_string()),
            config_hash: p
                .eval
                .file_name()
                .map_or(String::new(), |n| n.to_string_lossy().into()),
            plan_speedup: plan.as_ref().map(|p| p.summary.speedup),
            precision_share: plan.as_ref().map(|p| p.summary.precision_share),
            lengths,
        });
    }
    set_speedups(&mut rows);
    let pooled = pool(&rows);
    write_json(
        &args.out.join("table.json"),
        &serde_json::json!({"rows": rows, "pooled": pooled}),
    )?;
    let md = markdown(&pooled);
    write_atomic(&args.out.join("table.md"), md.as_bytes())?;
    let commit = env!("DEMOSPEEDUP_COMMIT");
    let command = std::env::args().collect::<Vec<_>>().join(" ");
    for ((r, p), (train_host, eval_host)) in rows.iter().zip(&planned).zip(hosts) {
        let path = args
            .out
            .join("results")
            .join(&r.benchmark)
            .join(&r.task)
            .join(&r.policy)
            .join(&r.arm)
            .join(format!(
                "seed{}-{}{}.json",
                r.seed,
                r.fast_seed
                    .map_or(String::new(), |f| format!("training{f}-")),
                r.checkpoint
            ));
        write_json(
            &path,
            &ResultFile {
                row: r.clone(),
                commit: commit.into(),
                command: command.clone(),
                config: p.config.clone(),
                train_host,
                eval_host,
            },
        )?;
    }
    crate::plot::pareto_plot(
        &args.out.join("pareto.png"),
        &format!("{} · {}", args.task.name(), benchmark),
        &pooled,
    )?;
    let mut gifs = Vec::new();
    for (arm, req) in &films {
        let dir = args.out.join("videos").join(arm);
        req.ensure(&dir, &format!("compare: video {arm}"))?;
        gifs.push((
            arm.clone(),
            (0..req.video)
                .map(|i| format!("videos/{arm}/videos/episode_{i}.gif"))
                .collect::<Vec<_>>(),
        ));
    }
    crate::report::write_compare(&args.out, &md, &gifs)?;
    super::print(&format!(
        "{md}\ncompare: {} rows in {:.1} min → {} ({}, {})\n",
        rows.len(),
        started.elapsed().as_secs_f64() / 60.0,
        args.out.join("report.html").display(),
        args.out.join("table.json").display(),
        args.out.join("results").display()
    ))
}

/// Each row's speed-up against Origin (`last`) of its own seed.
fn set_speedups(rows: &mut [Row]) {
    let origin: BTreeMap<(String, String, String, u64), Option<f64>> = rows
        .iter()
        .filter(|r| r.arm == "origin" && r.checkpoint == "last")
        .map(|r| {
            (
                (
                    r.task.clone(),
                    r.policy.clone(),
                    r.benchmark.clone(),
                    r.seed,
                ),
                r.mean_success_len,
            )
        })
        .collect();
    for r in rows.iter_mut() {
        let o = origin
            .get(&(
                r.task.clone(),
                r.policy.clone(),
                r.benchmark.clone(),
                r.seed,
            ))
            .copied()
            .flatten();
        r.speedup_vs_origin = ratio(o, r.mean_success_len);
    }
}

/// `--report DIR`: every result file under DIR, grouped by (benchmark, task, policy).
fn report(dir: &Path, update: Option<&Path>) -> Result<()> {
    let mut files = Vec::new();
    collect(dir, &mut files)?;
    files.sort();
    if files.is_empty() {
        bail!("{}: no result files (`seed<S>-<checkpoint>.json` under <benchmark>/<task>/<policy>/<arm>/, written by `demospeedup compare` into its results/)", dir.display());
    }
    // Per table: its rows, and per seed the machines that trained them.
    type Group = (Vec<Row>, BTreeMap<u64, BTreeSet<String>>);
    let mut groups: BTreeMap<(String, String, String), Group> = BTreeMap::new();
    for path in &files {
        let r: ResultFile = read_json(path)?;
        let (rows, machines) = groups
            .entry((
                r.row.benchmark.clone(),
                r.row.task.clone(),
                r.row.policy.clone(),
            ))
            .or_default();
        if let Some(h) = &r.train_host {
            machines.entry(r.row.seed).or_default().insert(h.summary());
        }
        rows.push(r.row);
    }
    let mut md = String::new();
    for (rows, machines) in groups.values_mut() {
        // Contract order of the arms, then seed and checkpoint (last first).
        rows.sort_by_key(|r| {
            (
                arm_rank(&r.arm),
                r.checkpoint != "last",
                r.seed,
                r.fast_seed,
            )
        });
        set_speedups(rows);
        md.push_str(&markdown(&pool(rows)));
        md.push_str(&mixed_machines(machines));
        md.push('\n');
    }
    match update {
        None => super::print(&md),
        Some(file) => {
            super::replace_between(file, "<!-- compare begin -->", "<!-- compare end -->", &md)?;
            println!(
                "compare: tables of {} result files → {}",
                files.len(),
                file.display()
            );
            Ok(())
        }
    }
}

/// A note under a table where one seed's arms were trained on more than one machine: its
/// label-based arms use that seed's Origin as their proxy, and the same seed on another CPU is
/// another sample, so such a seed's rows are not one paired experiment.
fn mixed_machines(machines: &BTreeMap<u64, BTreeSet<String>>) -> String {
    let mut out = String::new();
    for (seed, seen) in machines {
        if seen.len() > 1 {
            out.push_str(&format!(
                "\n> Seed {seed}: its arms were trained on {} machines ({}); the same seed on another CPU is another sample.\n",
                seen.len(),
                seen.iter().cloned().collect::<Vec<_>>().join("; ")
            ));
        }
    }
    out
}

/// The contract order, then the rate arms by their strides (after the constant ones), then
/// the rest.
fn arm_rank(arm: &str) -> (usize, bool, usize, usize) {
    match (ARMS.iter().position(|a| *a == arm), rate_arm(arm)) {
        (Some(i), _) => (i, false, 0, 0),
        (None, Some((l, h, entropy))) => (ARMS.len(), entropy, l, h),
        (None, None) => (ARMS.len() + 1, false, 0, 0),
    }
}

fn collect(dir: &Path, out: &mut Vec<PathBuf>) -> Result<()> {
    for e in std::fs::read_dir(dir).with_context(|| format!("reading {}", dir.display()))? {
        let p = e?.path();
        if p.is_dir() {
            collect(&p, out)?;
        } else if p.file_name().is_some_and(|n| {
            let n = n.to_string_lossy();
            n.starts_with("seed") && n.ends_with(".json")
        }) {
            out.push(p);
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(arm: &str, seed: u64, lengths: &[Option<usize>]) -> Row {
        let n_success = lengths.iter().flatten().count();
        Row {
            task: "transfer_cube".into(),
            policy: "act".into(),
            benchmark: "servo-lag".into(),
            arm: arm.into(),
            seed,
            fast_seed: None,
            checkpoint: "last".into(),
            success_rate: n_success as f64 / lengths.len() as f64,
            success_ci95: wilson_ci95(n_success, lengths.len()),
            mean_success_len: mean(lengths.iter().flatten().map(|&l| l as f64)),
            n_success,
            speedup_vs_origin: None,
            policy_dir: String::new(),
            plan_dir: None,
            config_hash: String::new(),
            plan_speedup: None,
            precision_share: None,
            lengths: lengths.to_vec(),
        }
    }

    /// Two seeds of three poses, worked by hand.
    #[test]
    fn pooled_statistics_by_hand() {
        let mut rows = vec![
            row("origin", 0, &[Some(300), Some(200), None]),
            row("origin", 1, &[Some(400), None, None]),
            row("fast", 0, &[Some(100), None, Some(90)]),
            row("fast", 1, &[Some(200), Some(80), Some(70)]),
        ];
        set_speedups(&mut rows);
        // Seed 0: origin mean 250, fast mean 95 → 2.63; seed 1: 400 / (350/3).
        assert!((rows[2].speedup_vs_origin.unwrap() - 250.0 / 95.0).abs() < 1e-12);
        assert!((rows[3].speedup_vs_origin.unwrap() - 400.0 / (350.0 / 3.0)).abs() < 1e-12);
        let p = pool(&rows);
        let fast = &p[1];
        assert_eq!((fast.rollouts, fast.success_rate), (6, 5.0 / 6.0));
        // Pooled lengths: origin (300+200+400)/3 = 300, fast 540/5 = 108.
        assert_eq!(fast.mean_success_len, Some(108.0));
        assert!((fast.speedup_ratio_of_means.unwrap() - 300.0 / 108.0).abs() < 1e-12);
        // Both succeed on (0,0) 300/100 and (1,0) 400/200: paired 350 / 150.
        assert_eq!(fast.paired_n, 2);
        assert!((fast.paired_speedup.unwrap() - 350.0 / 150.0).abs() < 1e-12);
        // Discordant: origin only (0,1) → b 1; fast only (0,2), (1,1), (1,2) → c 3:
        // p = 2 · (1 + 4) / 16.
        assert!((fast.mcnemar_p_vs_origin.unwrap() - 10.0 / 16.0).abs() < 1e-12);
        assert_eq!(p[0].mcnemar_p_vs_origin, Some(1.0));
        assert_eq!(fast.mcnemar_p_vs_phase_oracle, None);
        let [lo, hi] = fast.speedup_seed_range.unwrap();
        assert!((lo - 250.0 / 95.0).abs() < 1e-12 && (hi - 1200.0 / 350.0).abs() < 1e-12);
    }

    /// Two trainings of one seed (`--fast-seeds`): each pairs with the phase oracle's training
    /// of the same seed, and with Origin's one row; the row pools both. Worked by hand.
    #[test]
    fn trainings_pair_training_by_training() {
        let mut origin = row("origin", 0, &[Some(100), None, Some(100)]);
        origin.arm = "origin".into();
        let oracle = row("phase-oracle", 0, &[Some(50), Some(50), None]);
        let mut oracle5 = row("phase-oracle", 0, &[None, Some(50), Some(50)]);
        oracle5.fast_seed = Some(5);
        let fast = row("demospeedup", 0, &[Some(40), None, None]);
        let mut fast5 = row("demospeedup", 0, &[None, Some(40), Some(40)]);
        fast5.fast_seed = Some(5);
        // Against the oracle, training by training: pose 1 of the first training is the
        // oracle's alone; the rest agree (3 both). Pairing by seed alone would give 2 / 1 / 2.
        let p = pair(&[&oracle, &oracle5], &[&fast, &fast5]).unwrap();
        assert_eq!((p.only_reference, p.only_arm, p.both.len()), (1, 0, 3));
        // Against Origin's one row: 1 + 1 poses Origin's alone, 1 the arm's, 2 both.
        let p = pair(&[&origin], &[&fast, &fast5]).unwrap();
        assert_eq!((p.only_reference, p.only_arm, p.both.len()), (2, 1, 2));
        let mut rows = vec![origin, oracle, oracle5, fast, fast5];
        set_speedups(&mut rows);
        let pooled = pool(&rows);
        let d = pooled.iter().find(|p| p.arm == "demospeedup").unwrap();
        assert_eq!((d.seeds.clone(), d.trainings, d.rollouts), (vec![0], 2, 6));
        assert_eq!(d.success_rate, 0.5);
        // Paired lengths: Origin 100, 100 against 40, 40.
        assert_eq!((d.paired_speedup, d.paired_n), (Some(2.5), 2));
        let md = markdown(&pooled);
        assert!(
            md.contains("| demospeedup (2 trainings) | last | 0.50"),
            "{md}"
        );
        assert!(md.contains("· 3 rollouts per seed"), "{md}");
    }

    /// An arm that has run on fewer seeds than Origin is compared with Origin on its seeds.
    #[test]
    fn arms_on_fewer_seeds_compare_on_their_own() {
        let rows = vec![
            row("origin", 0, &[Some(300), Some(200)]),
            row("origin", 1, &[Some(500), None]),
            row("fast", 0, &[Some(100), None]),
        ];
        let p = pool(&rows);
        let fast = &p[1];
        assert_eq!(fast.seeds, [0]);
        // Origin's seed 0 only: 250 / 100, not 1000/3 / 100.
        assert!((fast.speedup_ratio_of_means.unwrap() - 2.5).abs() < 1e-12);
        // Paired on seed 0: origin alone on pose 1 → b 1, c 0: p = 1.
        assert_eq!((fast.paired_n, fast.mcnemar_p_vs_origin), (1, Some(1.0)));
        let md = markdown(&p);
        assert!(md.contains("| fast (seeds 0) |") && md.contains("| origin (seeds 0,1) |"));
        assert!(md.contains("seeds 0,1 (other arms: as listed)"), "{md}");
    }

    fn host(cpu: &str) -> Host {
        Host {
            cpu: cpu.into(),
            features: vec!["avx2".into()],
            threads: 2,
            libtorch: "2.13.0".into(),
        }
    }

    /// `--report` notes a seed whose arms were trained on different machines, and only that one.
    #[test]
    fn a_seed_trained_on_two_machines_is_flagged() {
        let tmp = tempfile::tempdir().unwrap();
        for (arm, seed, cpu) in [
            ("origin", 0, "A"),
            ("constant-2x", 0, "A"),
            ("origin", 2, "A"),
            ("constant-2x", 2, "B"),
        ] {
            let file = ResultFile {
                row: row(arm, seed, &[Some(100), None]),
                commit: "c".into(),
                command: "compare".into(),
                config: Value::Null,
                train_host: Some(host(cpu)),
                eval_host: None,
            };
            let path = tmp.path().join(format!(
                "servo-lag/transfer_cube/act/{arm}/seed{seed}-last.json"
            ));
            write_json(&path, &file).unwrap();
        }
        let md_file = tmp.path().join("B.md");
        std::fs::write(
            &md_file,
            "x\n<!-- compare begin -->\n<!-- compare end -->\n",
        )
        .unwrap();
        report(tmp.path(), Some(&md_file)).unwrap();
        let md = std::fs::read_to_string(&md_file).unwrap();
        assert!(
            md.contains("> Seed 2: its arms were trained on 2 machines (A (avx2), 2 threads, libtorch 2.13.0; B (avx2), 2 threads, libtorch 2.13.0)"),
            "{md}"
        );
        assert!(!md.contains("Seed 0:"), "{md}");
    }

    /// The rate arms' names, and the names that are not one.
    #[test]
    fn rate_arms_parse_their_strides() {
        assert_eq!(rate_arm("constant-5x"), Some((5, 5, false)));
        assert_eq!(rate_arm("constant-2x"), Some((2, 2, false)));
        assert_eq!(rate_arm("demospeedup-1-6"), Some((1, 6, true)));
        assert_eq!(rate_arm("demospeedup-20-3"), Some((20, 3, true)));
        for bad in [
            "constant-0x",
            "constant-21x",
            "constant-x",
            "constant-3",
            "constant-03x",
            "constant-+3x",
            "demospeedup",
            "demospeedup-auto",
            "demospeedup-2",
            "demospeedup-2-",
            "demospeedup-0-4",
            "demospeedup-2-4-6",
            "origin-2-4",
        ] {
            assert_eq!(rate_arm(bad), None, "{bad}");
        }
        // The contract's constant arms keep their place; rate arms follow the contract, constant
        // ones first, by strides.
        assert_eq!(arm_rank("constant-3x"), (4, false, 0, 0));
        assert!(arm_rank("no-high-gain") < arm_rank("constant-5x"));
        assert!(arm_rank("constant-6x") < arm_rank("demospeedup-1-4"));
        assert!(arm_rank("demospeedup-1-4") < arm_rank("demospeedup-1-5"));
        assert!(arm_rank("demospeedup-1-6") < arm_rank("demospeedup-2-5"));
        assert!(arm_rank("demospeedup-3-6") < arm_rank("demospeedup-auto"));
    }

    #[test]
    fn cell_names_ignore_where_the_comparison_lies() {
        let req = |root: &str| cells::Plan {
            awe: None,
            contacts: None,
            phases_from: Some(PathBuf::from(root).join("cells/demos-0123")),
            invert: false,
            labels: None,
            r_low: 2,
            r_high: 4,
            proxy_chunk: 50,
            chunk: None,
            assets: PathBuf::new(),
        };
        assert_eq!(hash(&req("runs/a")), hash(&req("/elsewhere/b")));
        let mut other = req("runs/a");
        other.invert = true;
        assert_ne!(hash(&req("runs/a")), hash(&other));
    }
}
