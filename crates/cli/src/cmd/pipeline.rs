//! `demospeedup run`: the paper's main experiment in one command — record demonstrations, train
//! the proxy, label, plan, train the fast policy, evaluate both, report.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use demospeedup_core::{Bandwidth, Estimator, PrecisionRule};
use demospeedup_policy::act::Preset;
use demospeedup_policy::normalize::ActionNorm;
use demospeedup_policy::run::{Family, Which};
use demospeedup_sim::{Heading, Style, Task};
use serde::Serialize;
use serde_json::Value;

use crate::cells;
use crate::run::{read_json, write_json, PlanFile};

#[derive(clap::Args, Clone)]
pub struct Args {
    /// Run directory (a re-run continues an interrupted run; completed stages are kept).
    #[arg(long, default_value = "runs/main")]
    pub out: PathBuf,
    /// `transfer_cube` or `insertion`.
    #[arg(long, default_value = "transfer_cube", value_parser = |s: &str| super::parse_kebab::<Task>(s, &super::TASKS))]
    pub task: Task,
    /// K of the fast policy (default: from the plan, geometric consistency).
    #[arg(long, value_parser = |s: &str| super::usize_in(s, 1, 1000))]
    pub fast_chunk: Option<usize>,
    /// Gripper gain of the DemoSpeedup policy's evaluation (`true`: kp 400 as the paper).
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set)]
    pub high_gain_gripper: bool,
    /// Seed of everything else (demonstrations, initialisation, batches, samples).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Training seeds of the DemoSpeedup policy, comma-separated numbers or `seed` (`--seed`;
    /// the default): one fast policy trained and evaluated per seed on the same plan and poses,
    /// the table pooling them. Two trainings of one plan can differ by 0.26 in success
    /// (BENCHMARKS "Training variance"), so one training does not rank two labellings. A
    /// re-run may add seeds: the stages it has are kept.
    #[arg(long, value_delimiter = ',', value_parser = super::fast_seed)]
    pub fast_seeds: Vec<super::FastSeed>,
    /// Choose DemoSpeedup's r_low / r_high and precision lead automatically (`plan --auto`:
    /// every candidate's accelerated demonstrations replayed in the simulator) instead of
    /// `--r-low/--r-high`.
    #[arg(long)]
    pub auto_rates: bool,
    #[command(flatten)]
    pub stages: Stages,
}

/// The stage settings `run` and `compare` share.
#[derive(clap::Args, Clone)]
pub struct Stages {
    /// Policy family of the proxy and every fast policy: `act` or `diffusion` (Diffusion
    /// Policy; its defaults: horizon 48 → fast 24, LeRobot's optimiser, min–max scaling, EMA).
    #[arg(long, default_value = "act", value_parser = |s: &str| super::parse_kebab::<Family>(s, &super::FAMILIES))]
    pub policy: Family,
    /// Device: `auto` (CUDA when libtorch sees a GPU, else the CPU), `cpu`, `cuda` or `cuda:N`.
    #[arg(long, default_value = "auto", value_parser = |s: &str| demospeedup_policy::run::parse_device(s))]
    pub device: demospeedup_policy::Device,
    /// Demonstration style: `human` (slow, varied) or `scripted`.
    #[arg(long, default_value = "human", value_parser = |s: &str| super::parse_kebab::<Style>(s, &["human", "scripted"]))]
    pub style: Style,
    /// Gripper heading of the demonstrations: `face` or `world` (`record --heading`; every
    /// result recorded before the option existed used `world`).
    #[arg(long, default_value = "face", value_parser = |s: &str| super::parse_kebab::<Heading>(s, &super::HEADINGS))]
    pub heading: Heading,
    /// Demonstrations to record (at least 2: one is held out for validation).
    #[arg(long, default_value_t = 50, value_parser = |s: &str| super::usize_in(s, 2, 10_000))]
    pub episodes: usize,
    /// ACT preset of every policy: `cpu` or `paper`.
    #[arg(long, default_value = "cpu", value_parser = |s: &str| super::parse_kebab::<Preset>(s, &["cpu", "paper"]))]
    pub preset: Preset,
    /// Proxy chunk K (1–1000; default: ACT 50, Diffusion Policy 48, its horizon).
    #[arg(long, value_parser = |s: &str| super::usize_in(s, 1, 1000))]
    pub chunk: Option<usize>,
    /// Diffusion Policy: observation steps every policy's condition sees (`train
    /// --n-obs-steps`; the paper's: 1).
    #[arg(long, default_value_t = 1, value_parser = |s: &str| super::usize_in(s, 1, 16))]
    pub n_obs_steps: usize,
    /// Training steps of the proxy (Origin).
    #[arg(long, default_value_t = 4000, value_parser = super::steps)]
    pub proxy_steps: usize,
    /// Training steps of each fast policy.
    #[arg(long, default_value_t = 4000, value_parser = super::steps)]
    pub fast_steps: usize,
    /// Batch size of every training.
    #[arg(long, default_value_t = 32, value_parser = |s: &str| super::usize_in(s, 1, 65536))]
    pub batch_size: usize,
    /// Learning rate of every training (default: the family's, `train --lr`).
    #[arg(long, allow_hyphen_values = true, value_parser = super::positive)]
    pub lr: Option<f64>,
    /// Action normalisation: `std`, `two-std` (official) or `min-max` (default: the family's,
    /// `train --action-norm`).
    #[arg(long, value_parser = |s: &str| super::parse_kebab::<ActionNorm>(s, &super::ACTION_NORMS))]
    pub action_norm: Option<ActionNorm>,
    /// Proxy samples per frame N.
    #[arg(long, default_value_t = 10, value_parser = |s: &str| super::usize_in(s, 1, 1000))]
    pub samples: usize,
    /// Entropy estimator: `relative` (the default, chosen by `study labels` on selection
    /// demonstrations: the centred spread in units of the predicted speed), `centred` (the
    /// previous default), `paper` (the paper's pooled KDE), `official`, `chunk-spread`.
    #[arg(long, default_value = "relative", value_parser = |s: &str| super::parse_kebab::<Estimator>(s, &super::ESTIMATORS))]
    pub estimator: Estimator,
    /// KDE bandwidth (`centred`, `paper`): a number (normalised action units; the paper's is 1)
    /// or `scott` / `silverman` (once for the dataset; the default). `relative` uses none.
    #[arg(long, default_value = "scott", allow_hyphen_values = true, value_parser = |s: &str| super::parse_bandwidth(s))]
    pub bandwidth: Bandwidth,
    /// Action dimensions the entropy sees: `auto` (all but the dataset's grippers, the
    /// default), `all` (the paper) or a list such as `0-5,7-12` (`label --entropy-dims`).
    #[arg(long, default_value = "auto", value_parser = super::entropy_dims)]
    pub entropy_dims: super::EntropyDims,
    /// Which chunks a frame's entropy pools: `auto` (the default: the last 10 frames' with
    /// `relative` and `centred`, all K with the other estimators), `all` (the paper's pool) or a window W
    /// (`label --pool-chunks`).
    #[arg(long, default_value = "auto", value_parser = super::pool_chunks)]
    pub pool_chunks: super::PoolChunks,
    /// Precision rule.
    #[arg(long, default_value = "paper", value_parser = |s: &str| super::parse_kebab::<PrecisionRule>(s, &super::RULES))]
    pub rule: PrecisionRule,
    /// The precision rule's z-entropy cut: `auto` (the default: with the `paper` rule the
    /// paper's 0 for `relative`, 0.2 for the other estimators) or a number (`label
    /// --precision-cut`).
    #[arg(long, default_value = "auto", allow_hyphen_values = true, value_parser = super::precision_cut)]
    pub precision_cut: super::PrecisionCut,
    /// Temporal smoothing of the labels: `auto` (the default: gaps ≤ 10 closed and precision
    /// runs < 30 dropped with `relative`, none with the other estimators), `none` or `GAP,MIN`
    /// (`label --smoothing`).
    #[arg(long, default_value = "auto", value_parser = super::smoothing)]
    pub smoothing: super::SmoothingArg,
    /// The gripper guard (`label --gripper-guard`): frames from W before each closing of a
    /// gripper to its end labelled precision. `auto` (the default): 30 with `relative`, off with
    /// the other estimators; 0: off, the paper's labels.
    #[arg(long, default_value = "auto", value_parser = super::gripper_guard)]
    pub gripper_guard: super::GripperGuard,
    /// Frames before each precision phase also labelled precision (`label --anticipate`; 0:
    /// the paper's labels).
    #[arg(long, default_value_t = 0, value_parser = super::anticipate)]
    pub anticipate: usize,
    /// Stride in precision phases (1–20).
    #[arg(long, default_value_t = 2, value_parser = |s: &str| super::usize_in(s, 1, super::MAX_STRIDE))]
    pub r_low: usize,
    /// Stride in casual phases (1–20).
    #[arg(long, default_value_t = 4, value_parser = |s: &str| super::usize_in(s, 1, super::MAX_STRIDE))]
    pub r_high: usize,
    /// Frames before each precision phase also walked at r_low (`plan --lead`; `--auto-rates`
    /// chooses its own).
    #[arg(long, default_value_t = 0, value_parser = |s: &str| super::usize_in(s, 0, 1000))]
    pub lead: usize,
    /// The fast policies' tracking lead (`train --lag-lead`), by the arm's tracking lag fitted
    /// on the demonstrations, so the fast arm trails its command no further than the
    /// demonstrator's: `replay` (the default, chosen on selection data: BENCHMARKS.md "Where to
    /// lead, by replay") leads every accelerated arm target where the plan's walks, led
    /// everywhere, replay in the simulator within 4 points of the demonstrations, else as
    /// `casual`; `casual` leads the targets of casual frames; `auto` every target; `off` trains
    /// the plan's targets as they are (the paper). In `compare`, arms whose strides use no
    /// labels (constant-Nx, AWE*) are led everywhere under `casual` and `replay`.
    #[arg(long, default_value = "replay", value_parser = |s: &str| super::parse_kebab::<super::LagLead>(s, &super::LAG_LEADS))]
    pub lag_lead: super::LagLead,
    /// Rollouts per policy.
    #[arg(long, default_value_t = 50, value_parser = |s: &str| super::usize_in(s, 1, 100_000))]
    pub eval_episodes: usize,
    /// Seed of the evaluation's object poses.
    #[arg(long, default_value_t = 1000)]
    pub eval_seed: u64,
    /// Observe the `top` camera at this size, "WxH", through ResNet18 (with qpos, without the
    /// object state — the paper's observation) instead of state only. Slow on CPU: ~0.9 GFLOP
    /// per 128×96 image, 22 GFLOP at 640×480.
    #[arg(long)]
    pub image_size: Option<String>,
    /// Rendering quality of the images (`fast` or `scene`), recorded and evaluated alike.
    #[arg(long, default_value = "fast", value_parser = |s: &str| super::parse_kebab::<demospeedup_sim::render::Quality>(s, &["scene", "fast"]))]
    pub quality: demospeedup_sim::render::Quality,
    /// Benchmark setting of recording and every evaluation: `servo-lag` (the default: a setting
    /// where rushing the precision phases fails, as on a real arm), `standard` (the idealised
    /// simulator) or `realistic` (README "Benchmark settings").
    #[arg(long, default_value = "servo-lag", value_parser = |s: &str| super::parse_kebab::<demospeedup_sim::Benchmark>(s, &demospeedup_sim::BENCHMARKS))]
    pub benchmark: demospeedup_sim::Benchmark,
    /// The task assets.
    #[arg(long, default_value = "third_party/aloha-assets")]
    pub assets: PathBuf,
}

impl Stages {
    /// Recording the demonstrations of one seed.
    pub fn record(&self, task: Task, seed: u64) -> Result<cells::Record> {
        Ok(cells::Record {
            task,
            style: self.style,
            heading: self.heading,
            episodes: self.episodes,
            seed,
            benchmark: self.benchmark,
            render: self.image_size()?.map(|size| (size, self.quality)),
            assets: self.assets.clone(),
        })
    }

    /// The shared training settings of one seed.
    pub fn training(&self, seed: u64) -> Result<cells::Training> {
        Ok(cells::Training {
            policy: self.policy,
            preset: self.preset,
            batch_size: self.batch_size,
            lr: self.lr(),
            action_norm: self.action_norm(),
            seed,
            camera: self.image_size()?.is_some(),
            cuda: self.cuda(),
            n_obs_steps: self.n_obs_steps,
        })
    }

    /// Training Origin (the proxy) on the demonstrations with chunk K.
    pub fn origin(&self, demos: &Path, seed: u64) -> Result<cells::Train> {
        Ok(cells::Train {
            dataset: demos.to_path_buf(),
            plan: None,
            chunk: Some(self.chunk()),
            steps: self.proxy_steps,
            training: self.training(seed)?,
            no_rbd: false,
            lag_lead: Default::default(),
            proxy: Default::default(),
            assets: self.assets.clone(),
        })
    }

    /// Training a fast policy on a plan's accelerated chunks (`no_rbd`: on the walk from frame
    /// 0 only).
    pub fn fast(&self, demos: &Path, plan: &Path, seed: u64, no_rbd: bool) -> Result<cells::Train> {
        Ok(cells::Train {
            dataset: demos.to_path_buf(),
            plan: Some(plan.to_path_buf()),
            chunk: None,
            steps: self.fast_steps,
            training: self.training(seed)?,
            no_rbd,
            lag_lead: self.lag_lead,
            proxy: Default::default(),
            assets: self.assets.clone(),
        })
    }

    /// Labelling with the proxy (fast K by geometric consistency unless `chunk`).
    pub fn labelling(&self, seed: u64, chunk: Option<usize>) -> cells::Labelling {
        cells::Labelling {
            samples: self.samples,
            seed,
            estimator: self.estimator,
            entropy_dims: self.entropy_dims.clone(),
            bandwidth: self.bandwidth,
            pool_chunks: self.pool_chunks.resolve(self.estimator),
            rule: self.rule,
            cut: self.precision_cut.resolve(self.rule, self.estimator),
            min_cluster_size: crate::cmd::MinClusterSize::Auto.resolve(self.estimator),
            smoothing: self.smoothing.resolve(self.estimator),
            anticipation: self.anticipate,
            gripper_guard: self.gripper_guard(),
            r_low: self.r_low,
            r_high: self.r_high,
            lead: self.lead,
            chunk,
            auto_rates: false,
            lag_lead: Default::default(),
            cuda: self.cuda(),
        }
    }

    /// [`Self::labelling`], with `plan --auto`'s rates where `auto_rates`; their replays are led
    /// as the fast policies will be trained.
    pub fn labelling_rates(
        &self,
        seed: u64,
        chunk: Option<usize>,
        auto_rates: bool,
    ) -> cells::Labelling {
        cells::Labelling {
            auto_rates,
            lag_lead: if auto_rates {
                self.lag_lead
            } else {
                Default::default()
            },
            ..self.labelling(seed, chunk)
        }
    }

    /// Evaluating one policy.
    pub fn eval(
        &self,
        task: Task,
        policy: &Path,
        checkpoint: Which,
        high_gain_gripper: bool,
    ) -> cells::Eval {
        cells::Eval {
            task,
            policy: policy.to_path_buf(),
            checkpoint,
            high_gain_gripper,
            episodes: self.eval_episodes,
            seed: self.eval_seed,
            benchmark: self.benchmark,
            quality: self.quality,
            test_time_stride: 1,
            cuda: self.cuda(),
            video: 0,
            assets: self.assets.clone(),
        }
    }

    /// The proxy's K (Diffusion Policy: its horizon).
    pub fn chunk(&self) -> usize {
        self.chunk
            .unwrap_or(self.policy.defaults(self.preset).chunk)
    }

    /// Past observation steps of every policy (Diffusion Policy's To − 1).
    pub fn history(&self) -> usize {
        self.n_obs_steps - 1
    }

    /// The proxy's chunk from the current step on, as its samples have it: K, or a Diffusion
    /// Policy's horizon less its past steps.
    pub fn proxy_chunk(&self) -> usize {
        self.chunk() - self.history()
    }

    /// Every training's learning rate.
    pub fn lr(&self) -> f64 {
        self.lr.unwrap_or(self.policy.defaults(self.preset).lr)
    }

    /// The gripper guard's window, resolved. The simulator's tasks are ALOHA's, whose datasets
    /// name their grippers.
    pub fn gripper_guard(&self) -> usize {
        self.gripper_guard.resolve(self.estimator, true)
    }

    /// Every training's action scaling.
    pub fn action_norm(&self) -> ActionNorm {
        self.action_norm
            .unwrap_or(self.policy.defaults(self.preset).action_norm)
    }

    /// The fast policy's K (ACT) or horizon (Diffusion Policy) when `--fast-chunk` does not
    /// give one: ACT's from geometric consistency (None); Diffusion Policy's half the proxy's, a
    /// multiple of 8 for the U-Net (the paper: 48 → 24).
    fn fast_horizon(&self, asked: Option<usize>) -> Option<usize> {
        match self.policy {
            Family::Act => asked,
            Family::Diffusion => Some(asked.unwrap_or_else(|| (self.chunk() / 2 / 8 * 8).max(8))),
        }
    }

    /// The K of the fast policies' plans: [`Self::fast_horizon`], less a Diffusion Policy's
    /// past steps (its window's first To − 1 actions are not the plan's).
    pub fn fast_chunk(&self, asked: Option<usize>) -> Option<usize> {
        self.fast_horizon(asked).map(|k| k - self.history())
    }

    /// `--device` as the cells record it: the GPU's index, None on the CPU.
    pub fn cuda(&self) -> Option<usize> {
        match self.device {
            demospeedup_policy::Device::Cuda(i) => Some(i),
            _ => None,
        }
    }

    /// `--image-size WxH` as (width, height).
    pub fn image_size(&self) -> Result<Option<(usize, usize)>> {
        self.image_size
            .as_deref()
            .map(|t| super::parse_size("--image-size", t))
            .transpose()
    }

    /// Refuses flags that cannot work before any stage starts.
    pub fn check(&self) -> Result<()> {
        self.image_size()?;
        if self.policy == Family::Diffusion {
            for (flag, k) in [
                ("--chunk", Some(self.chunk())),
                ("--fast-chunk", self.fast_horizon(None)),
            ] {
                if let Some(k) = k.filter(|k| k % 8 != 0) {
                    anyhow::bail!("{flag} {k}: Diffusion Policy's horizon must be a multiple of 8 (2^levels of its U-Net)");
                }
                if let Some(k) = k.filter(|&k| k <= self.history()) {
                    anyhow::bail!("{flag} {k}: the horizon must hold more than the n_obs_steps − 1 = {} past actions", self.history());
                }
            }
        } else if self.n_obs_steps != 1 {
            anyhow::bail!(
                "--n-obs-steps: a Diffusion Policy setting (ACT sees the current observation only)"
            );
        }
        Ok(())
    }
}

impl Args {
    /// The DemoSpeedup policy's training seeds: `--fast-seeds`, or `--seed` alone.
    pub fn fast_seeds(&self) -> Result<Vec<u64>> {
        super::FastSeed::all(&self.fast_seeds, self.seed)
    }
}

/// The folders of the fast policy trained with `fast_seed` and of its evaluation: `fast/` and
/// `eval_demospeedup/` for the run's own seed (as every run before `--fast-seeds`), else
/// `fast-seed<S>/` and `eval_demospeedup-seed<S>/`.
fn fast_dirs(out: &Path, seed: u64, fast_seed: u64) -> (PathBuf, PathBuf) {
    let tail = if fast_seed == seed {
        String::new()
    } else {
        format!("-seed{fast_seed}")
    };
    (
        out.join(format!("fast{tail}")),
        out.join(format!("eval_demospeedup{tail}")),
    )
}

/// The evaluations of several trainings as one: every rollout of each, in order (the same
/// poses once per training), through the evaluation's own aggregation.
fn pooled_eval(task: Task, evals: &[Value]) -> Result<Value> {
    let mut rollouts = Vec::new();
    for m in evals {
        let per: Vec<demospeedup_sim::rollout::EpisodeResult> =
            serde_json::from_value(m["per_episode"].clone())
                .context("an evaluation's metrics.json: field `per_episode`")?;
        rollouts.extend(per);
    }
    let policy = evals
        .first()
        .and_then(|m| m["policy"].as_str())
        .unwrap_or("act (accelerated)");
    Ok(serde_json::to_value(demospeedup_sim::rollout::metrics(
        task, policy, rollouts,
    ))?)
}

/// Origin's mean successful length over a policy's (None without successes).
fn speedup_of(origin: &Value, ours: &Value) -> Option<f64> {
    super::compare::ratio(
        origin["mean_success_len"].as_f64(),
        ours["mean_success_len"].as_f64(),
    )
}

pub fn run(args: Args) -> Result<()> {
    let started = Instant::now();
    let out = &args.out;
    let st = &args.stages;
    crate::outdir::prepare(out, crate::outdir::Kind::Pipeline, &[])?;
    let request = RunToml::try_from(&args)?;
    same_request(out, &request)?;
    crate::run::write_config(out, "run", &request)?;
    let demos = out.join("demos");
    let proxy = out.join("proxy");
    let label = out.join("label");
    let eval_origin = out.join("eval_origin");
    // Per training seed: its fast policy's folder and its evaluation's.
    let trained: Vec<(u64, PathBuf, PathBuf)> = args
        .fast_seeds()?
        .into_iter()
        .map(|s| {
            let (fast, eval) = fast_dirs(out, args.seed, s);
            (s, fast, eval)
        })
        .collect();
    let mut timings = serde_json::Map::new();
    let mut lap = |name: &str, t: Instant| {
        timings.insert(name.into(), Value::from(t.elapsed().as_secs_f64()));
    };

    let t = Instant::now();
    st.record(args.task, args.seed)?.ensure(&demos)?;
    lap("record", t);

    let t = Instant::now();
    st.origin(&demos, args.seed)?
        .ensure(&proxy, "run: train proxy")?;
    lap("train_proxy", t);

    let t = Instant::now();
    cells::Label::new(
        &proxy,
        &demos,
        st.labelling_rates(args.seed, st.fast_chunk(args.fast_chunk), args.auto_rates),
        &st.assets,
    )
    .ensure(&label)?;
    lap("label", t);

    let t = Instant::now();
    for (s, fast, _) in &trained {
        let what = if trained.len() == 1 {
            "run: train fast".to_string()
        } else {
            format!("run: train fast (seed {s})")
        };
        st.fast(&demos, &label, *s, false)?.ensure(fast, &what)?;
    }
    lap("train_fast", t);

    let t = Instant::now();
    st.eval(args.task, &proxy, Which::Last, false)
        .ensure(&eval_origin, "run: eval origin")?;
    let mut evals = Vec::new();
    for (_, fast, eval_fast) in &trained {
        st.eval(args.task, fast, Which::Last, args.high_gain_gripper)
            .ensure(eval_fast, "run: eval demospeedup")?;
        evals.push(read_json::<Value>(&eval_fast.join("metrics.json"))?);
    }
    lap("eval", t);

    let origin: Value = read_json(&eval_origin.join("metrics.json"))?;
    let plan: PlanFile = read_json(&label.join("plan.json"))?;
    // One training: its evaluation as it is (every earlier run's metrics.json); several: their
    // pool, and each beside it.
    let (ours, trainings) = if let [one] = &evals[..] {
        (one.clone(), Vec::new())
    } else {
        let each = trained
            .iter()
            .zip(&evals)
            .map(|((s, _, eval), m)| Training {
                seed: *s,
                eval: eval
                    .file_name()
                    .map_or(String::new(), |n| n.to_string_lossy().into()),
                success_rate: m["success_rate"].as_f64().unwrap_or(0.0),
                success_ci95: serde_json::from_value(m["success_ci95"].clone())
                    .unwrap_or([0.0, 1.0]),
                mean_success_len: m["mean_success_len"].as_f64(),
                speedup: speedup_of(&origin, m),
            })
            .collect();
        (pooled_eval(args.task, &evals)?, each)
    };
    let speedup = speedup_of(&origin, &ours);
    let mut metrics = serde_json::json!({
        "origin": origin,
        "demospeedup": ours,
        "speedup": speedup,
        "plan_speedup": plan.summary.speedup,
        "fast_chunk": plan.chunk,
        "seconds": timings,
        "total_seconds": started.elapsed().as_secs_f64(),
    });
    if !trainings.is_empty() {
        metrics["demospeedup_trainings"] = serde_json::to_value(&trainings)?;
    }
    write_json(&out.join("metrics.json"), &metrics)?;
    let table = table(&args, &origin, &ours, speedup, &plan, &trainings);
    crate::report::write(out, &args.task, &table, &metrics, &plan)
        .context("writing report.html")?;
    super::print(&format!(
        "{table}\nrun: done in {:.1} min → {} ({})\n",
        started.elapsed().as_secs_f64() / 60.0,
        out.join("report.html").display(),
        out.join("metrics.json").display()
    ))?;
    Ok(())
}

/// One of several trainings of the DemoSpeedup policy (`--fast-seeds`), as metrics.json lists
/// it beside their pool.
#[derive(Serialize)]
pub struct Training {
    pub seed: u64,
    /// Its evaluation's folder in the run.
    pub eval: String,
    pub success_rate: f64,
    pub success_ci95: [f64; 2],
    pub mean_success_len: Option<f64>,
    /// Origin's mean successful length over this training's.
    pub speedup: Option<f64>,
}

/// The result table (plain text); with several trainings DemoSpeedup's row is their pool and
/// one indented row per training follows.
pub fn table(
    args: &Args,
    origin: &Value,
    ours: &Value,
    speedup: Option<f64>,
    plan: &PlanFile,
    trainings: &[Training],
) -> String {
    let line = |name: &str, rate: f64, ci: [f64; 2], len: Option<f64>, sp: Option<f64>| {
        format!(
            "{name:<12} {rate:>5.2} [{:.2}, {:.2}]   {:>8}   {:>7}\n",
            ci[0],
            ci[1],
            len.map_or("-".into(), |v| format!("{v:.1}")),
            sp.map_or("-".into(), |v| format!("{v:.2}×")),
        )
    };
    let row = |name: &str, m: &Value, sp: Option<f64>| {
        let ci = &m["success_ci95"];
        line(
            name,
            m["success_rate"].as_f64().unwrap_or(0.0),
            [ci[0].as_f64().unwrap_or(0.0), ci[1].as_f64().unwrap_or(0.0)],
            m["mean_success_len"].as_f64(),
            sp,
        )
    };
    let mut t = format!(
        "{} · {} demonstrations ({}) · benchmark {} · {}{} · {} rollouts each · seed {}\n",
        args.task.name(),
        args.stages.episodes,
        super::kebab_name(args.stages.style),
        super::kebab_name(args.stages.benchmark),
        match args.stages.policy {
            Family::Act => format!("ACT {}", super::kebab_name(args.stages.preset)),
            Family::Diffusion => "Diffusion Policy (U-Net 64/128/256, DDIM 10)".to_string(),
        },
        args.stages
            .image_size
            .as_ref()
            .map_or(String::new(), |s| format!(" on the top camera ({s})")),
        args.stages.eval_episodes,
        args.seed
    );
    t.push_str(&format!(
        "{:<12} {:<19} {:>8}   {:>7}\n",
        "policy", "success [95% CI]", "length", "speed-up"
    ));
    t.push_str(&row("Origin", origin, Some(1.0)));
    t.push_str(&row("DemoSpeedup", ours, speedup));
    for r in trainings {
        t.push_str(&line(
            &format!("  seed {}", r.seed),
            r.success_rate,
            r.success_ci95,
            r.mean_success_len,
            r.speedup,
        ));
    }
    if !trainings.is_empty() {
        t.push_str(&format!(
            "DemoSpeedup: {} trainings of the same plan pooled, {} rollouts\n",
            trainings.len(),
            ours["episodes"].as_u64().unwrap_or(0)
        ));
    }
    t.push_str(&format!(
        "plan: r_low {} r_high {}{}, K {} → {}, planned speed-up {:.2}×, precision share {:.0} %\n",
        plan.r_low,
        plan.r_high,
        if plan.lead > 0 {
            format!(" lead {}", plan.lead)
        } else {
            String::new()
        },
        plan.proxy_chunk,
        plan.chunk,
        plan.summary.speedup,
        100.0 * plan.summary.precision_share
    ));
    t
}

#[derive(Serialize)]
struct RunToml {
    #[serde(skip_serializing_if = "Option::is_none")]
    policy: Option<String>,
    task: String,
    style: String,
    episodes: usize,
    preset: String,
    chunk: usize,
    #[serde(skip_serializing_if = "crate::cells::is_one")]
    n_obs_steps: usize,
    proxy_steps: usize,
    fast_steps: usize,
    batch_size: usize,
    lr: f64,
    action_norm: String,
    samples: usize,
    estimator: String,
    bandwidth: String,
    entropy_dims: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pool_chunks: Option<usize>,
    rule: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    precision_cut: Option<f64>,
    /// HDBSCAN's, resolved for the estimator (absent at the paper's 5, as every earlier run).
    #[serde(skip_serializing_if = "crate::cells::is_paper_min_cluster_size")]
    min_cluster_size: usize,
    /// `GAP,MIN` (absent: unsmoothed, as every earlier run).
    #[serde(skip_serializing_if = "Option::is_none")]
    smoothing: Option<String>,
    #[serde(skip_serializing_if = "demospeedup_core::is_default")]
    anticipate: usize,
    #[serde(skip_serializing_if = "demospeedup_core::is_default")]
    gripper_guard: usize,
    r_low: usize,
    r_high: usize,
    #[serde(skip_serializing_if = "demospeedup_core::is_default")]
    lead: usize,
    /// `auto`, `casual` or `replay` (absent: off, as every run before the lead).
    #[serde(skip_serializing_if = "Option::is_none")]
    lag_lead: Option<String>,
    eval_episodes: usize,
    eval_seed: u64,
    high_gain_gripper: bool,
    image_size: Option<String>,
    quality: String,
    benchmark: String,
    seed: u64,
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    auto_rates: bool,
    /// The fast policy's training seeds (absent: `seed` alone, as every earlier run). Not part
    /// of [`same_request`]'s check: another list only adds or leaves out trainings.
    #[serde(skip_serializing_if = "Option::is_none")]
    fast_seeds: Option<Vec<u64>>,
}

impl TryFrom<&Args> for RunToml {
    type Error = anyhow::Error;

    fn try_from(args: &Args) -> Result<Self> {
        let a = &args.stages;
        let fast_seeds = args.fast_seeds()?;
        Ok(Self {
            policy: (a.policy != Family::Act).then(|| super::kebab_name(a.policy)),
            task: args.task.name().into(),
            style: super::kebab_name(a.style),
            episodes: a.episodes,
            preset: super::kebab_name(a.preset),
            chunk: a.chunk(),
            n_obs_steps: a.n_obs_steps,
            proxy_steps: a.proxy_steps,
            fast_steps: a.fast_steps,
            batch_size: a.batch_size,
            lr: a.lr(),
            action_norm: super::kebab_name(a.action_norm()),
            samples: a.samples,
            estimator: super::kebab_name(a.estimator),
            bandwidth: crate::cells::bandwidth_arg(a.bandwidth),
            entropy_dims: a.entropy_dims.arg(),
            pool_chunks: a.pool_chunks.resolve(a.estimator),
            rule: super::kebab_name(a.rule),
            precision_cut: a.precision_cut.resolve(a.rule, a.estimator),
            min_cluster_size: crate::cmd::MinClusterSize::Auto.resolve(a.estimator),
            smoothing: a
                .smoothing
                .resolve(a.estimator)
                .map(|s| crate::cmd::SmoothingArg::arg(Some(s))),
            anticipate: a.anticipate,
            gripper_guard: a.gripper_guard(),
            r_low: a.r_low,
            r_high: a.r_high,
            lead: a.lead,
            lag_lead: (a.lag_lead != super::LagLead::Off).then(|| super::kebab_name(a.lag_lead)),
            eval_episodes: a.eval_episodes,
            eval_seed: a.eval_seed,
            high_gain_gripper: args.high_gain_gripper,
            image_size: a.image_size.clone(),
            quality: super::kebab_name(a.quality),
            benchmark: super::kebab_name(a.benchmark),
            seed: args.seed,
            auto_rates: args.auto_rates,
            fast_seeds: Some(fast_seeds).filter(|f| f[..] != [args.seed]),
        })
    }
}

/// A re-run into the same `--out` keeps every finished stage, which is right only when it asks
/// for what the folder was started with (`config/run.toml`, written before the first stage):
/// otherwise its table would mix two settings. Refuses the re-run, naming what differs.
fn same_request(out: &Path, now: &RunToml) -> Result<()> {
    let path = out.join("config/run.toml");
    if !path.is_file() {
        return Ok(());
    }
    let text = std::fs::read_to_string(&path).with_context(|| format!("{}", path.display()))?;
    let before: toml::Table = toml::from_str(&text)
        .with_context(|| format!("{}: not a run's settings", path.display()))?;
    let now = toml::Value::try_from(now)?;
    let now = now
        .as_table()
        .context("run settings serialise as a table")?;
    let keys: std::collections::BTreeSet<&String> = before
        .keys()
        .chain(now.keys())
        .filter(|k| *k != "fast_seeds")
        .collect();
    let show = |v: Option<&toml::Value>| v.map_or("(unset)".to_string(), |v| v.to_string());
    let differ: Vec<String> = keys
        .into_iter()
        .filter(|k| before.get(*k) != now.get(*k))
        .map(|k| format!("{k}: {} → {}", show(before.get(k)), show(now.get(k))))
        .collect();
    if !differ.is_empty() {
        bail!(
            "{}: this folder holds a run with other settings ({}); its finished stages would be \
             kept, so use another --out (or delete the folder)",
            out.display(),
            differ.join(", ")
        );
    }
    Ok(())
}

/// Refuses flags that cannot work before any stage starts.
pub fn check(args: &Args) -> Result<()> {
    args.fast_seeds()?;
    args.stages.check()
}
