//! `demospeedup run`: the paper's main experiment in one command — record demonstrations, train
//! the proxy, label, plan, train the fast policy, evaluate both, report.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use clap::Parser;
use demospeedup_core::{Estimator, PrecisionRule};
use demospeedup_policy::act::Preset;
use demospeedup_policy::normalize::ActionNorm;
use demospeedup_policy::run::Which;
use demospeedup_sim::{Style, Task};
use serde::Serialize;
use serde_json::Value;

use crate::run::{read_json, write_json, PlanFile};

#[derive(clap::Args, Clone)]
pub struct Args {
    /// Run directory (a re-run continues an interrupted run; completed stages are kept).
    #[arg(long, default_value = "runs/main")]
    pub out: PathBuf,
    /// `transfer_cube` or `insertion`.
    #[arg(long, default_value = "transfer_cube", value_parser = |s: &str| super::parse_kebab::<Task>(s, &super::TASKS))]
    pub task: Task,
    /// Demonstration style: `human` (slow, varied) or `scripted`.
    #[arg(long, default_value = "human", value_parser = |s: &str| super::parse_kebab::<Style>(s, &["human", "scripted"]))]
    pub style: Style,
    /// Demonstrations to record.
    #[arg(long, default_value_t = 50)]
    pub episodes: usize,
    /// ACT preset of both policies: `cpu` or `paper`.
    #[arg(long, default_value = "cpu", value_parser = |s: &str| super::parse_kebab::<Preset>(s, &["cpu", "paper"]))]
    pub preset: Preset,
    /// Proxy chunk K.
    #[arg(long, default_value_t = 50)]
    pub chunk: usize,
    /// Training steps of the proxy.
    #[arg(long, default_value_t = 4000)]
    pub proxy_steps: usize,
    /// Training steps of the fast policy.
    #[arg(long, default_value_t = 4000)]
    pub fast_steps: usize,
    /// Batch size of both trainings.
    #[arg(long, default_value_t = 32)]
    pub batch_size: usize,
    /// Learning rate of both trainings.
    #[arg(long, default_value_t = 3e-4)]
    pub lr: f64,
    /// Action normalisation: `std` or `two-std` (official).
    #[arg(long, default_value = "std", value_parser = |s: &str| super::parse_kebab::<ActionNorm>(s, &["std", "two-std"]))]
    pub action_norm: ActionNorm,
    /// Proxy samples per frame N.
    #[arg(long, default_value_t = 10)]
    pub samples: usize,
    /// Entropy estimator.
    #[arg(long, default_value = "paper", value_parser = |s: &str| super::parse_kebab::<Estimator>(s, &super::ESTIMATORS))]
    pub estimator: Estimator,
    /// KDE bandwidth (normalised action units).
    #[arg(long, default_value_t = 1.0)]
    pub bandwidth: f64,
    /// Precision rule.
    #[arg(long, default_value = "paper", value_parser = |s: &str| super::parse_kebab::<PrecisionRule>(s, &super::RULES))]
    pub rule: PrecisionRule,
    /// Stride in precision phases.
    #[arg(long, default_value_t = 2)]
    pub r_low: usize,
    /// Stride in casual phases.
    #[arg(long, default_value_t = 4)]
    pub r_high: usize,
    /// K of the fast policy (default: from the plan, geometric consistency).
    #[arg(long)]
    pub fast_chunk: Option<usize>,
    /// Rollouts per policy.
    #[arg(long, default_value_t = 50)]
    pub eval_episodes: usize,
    /// Seed of the evaluation's object poses.
    #[arg(long, default_value_t = 1000)]
    pub eval_seed: u64,
    /// Gripper gain of the DemoSpeedup policy's evaluation (`true`: kp 400 as the paper).
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set)]
    pub high_gain_gripper: bool,
    /// Observe the `top` camera at this size, "WxH", through ResNet18 (with qpos, without the
    /// object state — the paper's observation) instead of state only. Slow on CPU: ~0.9 GFLOP
    /// per 128×96 image, 22 GFLOP at 640×480.
    #[arg(long)]
    pub image_size: Option<String>,
    /// Rendering quality of the images (`fast` or `scene`), recorded and evaluated alike.
    #[arg(long, default_value = "fast", value_parser = |s: &str| super::parse_kebab::<demospeedup_sim::render::Quality>(s, &["scene", "fast"]))]
    pub quality: demospeedup_sim::render::Quality,
    /// Benchmark setting of recording and both evaluations: `standard`, `servo-lag` or
    /// `realistic` (README "Benchmark settings").
    #[arg(long, default_value = "standard", value_parser = |s: &str| super::parse_kebab::<demospeedup_sim::Benchmark>(s, &demospeedup_sim::BENCHMARKS))]
    pub benchmark: demospeedup_sim::Benchmark,
    /// Seed of everything else (demonstrations, initialisation, batches, samples).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// The task assets.
    #[arg(long, default_value = "third_party/aloha-assets")]
    pub assets: PathBuf,
}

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

/// A stage's output is complete when its last file exists.
fn done(path: &Path, stage: &str) -> bool {
    let d = path.exists();
    if d {
        println!(
            "run: {stage}: kept from an earlier run ({})",
            path.display()
        );
    }
    d
}

fn trained(dir: &Path, steps: usize) -> bool {
    let state = dir.join("checkpoints/last/state.json");
    read_json::<Value>(&state)
        .ok()
        .and_then(|v| v["step"].as_u64())
        .is_some_and(|s| s as usize >= steps)
        && dir.join("plots/loss.png").exists()
}

pub fn run(args: Args) -> Result<()> {
    let started = Instant::now();
    let out = &args.out;
    std::fs::create_dir_all(out)?;
    let demos = out.join("demos");
    let proxy = out.join("proxy");
    let label = out.join("label");
    let fast = out.join("fast");
    let eval_origin = out.join("eval_origin");
    let eval_fast = out.join("eval_demospeedup");
    let seed = args.seed.to_string();
    let mut timings = serde_json::Map::new();
    let mut lap = |name: &str, t: Instant| {
        timings.insert(name.into(), Value::from(t.elapsed().as_secs_f64()));
    };

    let image = image_size(&args)?;
    let t = Instant::now();
    if !done(&demos, "record") {
        let mut render = Vec::new();
        if let Some((w, h)) = image {
            render = vec![
                "--render".into(),
                "--width".into(),
                w.to_string(),
                "--height".into(),
                h.to_string(),
                "--quality".into(),
                super::kebab_name(args.quality),
            ];
        }
        super::record::run(stage_args(
            [
                vec![
                    "--task".into(),
                    args.task.name().into(),
                    "--episodes".into(),
                    args.episodes.to_string(),
                    "--style".into(),
                    super::kebab_name(args.style),
                    "--seed".into(),
                    seed.clone(),
                    "--out".into(),
                    s(&demos),
                    "--assets".into(),
                    s(&args.assets),
                    "--benchmark".into(),
                    super::kebab_name(args.benchmark),
                ],
                render,
            ]
            .concat(),
        )?)?;
    }
    lap("record", t);

    let train_args = |data: &Path, dir: &Path, steps: usize, plan: Option<&Path>| -> Vec<String> {
        let mut v = vec![
            "--dataset".into(),
            s(data),
            "--out".into(),
            s(dir),
            "--preset".into(),
            super::kebab_name(args.preset),
            "--steps".into(),
            steps.to_string(),
            "--batch-size".into(),
            args.batch_size.to_string(),
            "--lr".into(),
            args.lr.to_string(),
            "--action-norm".into(),
            super::kebab_name(args.action_norm),
            "--seed".into(),
            seed.clone(),
            "--resume".into(),
        ];
        if image.is_some() {
            v.extend(["--camera".into(), "top".into(), "--no-env-state".into()]);
        }
        match plan {
            Some(p) => v.extend(["--plan".into(), s(p)]),
            None => v.extend(["--chunk".into(), args.chunk.to_string()]),
        }
        v
    };
    let t = Instant::now();
    if !trained(&proxy, args.proxy_steps) {
        super::train::run(stage_args(train_args(
            &demos,
            &proxy,
            args.proxy_steps,
            None,
        ))?)?;
    } else {
        done(&proxy, "train proxy");
    }
    lap("train_proxy", t);

    let t = Instant::now();
    if !done(&label.join("plan.json"), "label") {
        if label.exists() {
            // An interrupted labelling: its files are redone from the start.
            std::fs::remove_dir_all(&label)?;
        }
        let mut v = vec![
            "--proxy".into(),
            s(&proxy),
            "--dataset".into(),
            s(&demos),
            "--samples".into(),
            args.samples.to_string(),
            "--out".into(),
            s(&label),
            "--seed".into(),
            seed.clone(),
            "--estimator".into(),
            super::kebab_name(args.estimator),
            "--bandwidth".into(),
            args.bandwidth.to_string(),
            "--rule".into(),
            super::kebab_name(args.rule),
            "--r-low".into(),
            args.r_low.to_string(),
            "--r-high".into(),
            args.r_high.to_string(),
        ];
        if let Some(k) = args.fast_chunk {
            v.extend(["--chunk".into(), k.to_string()]);
        }
        super::label::run(stage_args(v)?)?;
    }
    lap("label", t);

    let t = Instant::now();
    if !trained(&fast, args.fast_steps) {
        super::train::run(stage_args(train_args(
            &demos,
            &fast,
            args.fast_steps,
            Some(&label),
        ))?)?;
    } else {
        done(&fast, "train fast");
    }
    lap("train_fast", t);

    let eval_args = |policy: &Path, dir: &Path, high_gain: bool| -> Vec<String> {
        vec![
            "--task".into(),
            args.task.name().into(),
            "--policy".into(),
            s(policy),
            "--checkpoint".into(),
            super::kebab_name(Which::Last),
            "--episodes".into(),
            args.eval_episodes.to_string(),
            "--seed".into(),
            args.eval_seed.to_string(),
            "--high-gain-gripper".into(),
            high_gain.to_string(),
            "--out".into(),
            s(dir),
            "--assets".into(),
            s(&args.assets),
            "--quality".into(),
            super::kebab_name(args.quality),
            "--benchmark".into(),
            super::kebab_name(args.benchmark),
        ]
    };
    let t = Instant::now();
    if !done(&eval_origin.join("metrics.json"), "eval origin") {
        super::eval::run(stage_args(eval_args(&proxy, &eval_origin, false))?)?;
    }
    if !done(&eval_fast.join("metrics.json"), "eval demospeedup") {
        super::eval::run(stage_args(eval_args(
            &fast,
            &eval_fast,
            args.high_gain_gripper,
        ))?)?;
    }
    lap("eval", t);

    let origin: Value = read_json(&eval_origin.join("metrics.json"))?;
    let ours: Value = read_json(&eval_fast.join("metrics.json"))?;
    let plan: PlanFile = read_json(&label.join("plan.json"))?;
    let speedup = match (
        origin["mean_success_len"].as_f64(),
        ours["mean_success_len"].as_f64(),
    ) {
        (Some(a), Some(b)) if b > 0.0 => Some(a / b),
        _ => None,
    };
    let metrics = serde_json::json!({
        "origin": origin,
        "demospeedup": ours,
        "speedup": speedup,
        "plan_speedup": plan.summary.speedup,
        "fast_chunk": plan.chunk,
        "seconds": timings,
        "total_seconds": started.elapsed().as_secs_f64(),
    });
    write_json(&out.join("metrics.json"), &metrics)?;
    crate::run::write_config(out, "run", &RunToml::from(&args))?;
    let table = table(&args, &origin, &ours, speedup, &plan);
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

/// The result table (plain text).
pub fn table(
    args: &Args,
    origin: &Value,
    ours: &Value,
    speedup: Option<f64>,
    plan: &PlanFile,
) -> String {
    let row = |name: &str, m: &Value, sp: Option<f64>| {
        let ci = &m["success_ci95"];
        format!(
            "{name:<12} {:>5.2} [{:.2}, {:.2}]   {:>8}   {:>7}\n",
            m["success_rate"].as_f64().unwrap_or(0.0),
            ci[0].as_f64().unwrap_or(0.0),
            ci[1].as_f64().unwrap_or(0.0),
            m["mean_success_len"]
                .as_f64()
                .map_or("-".into(), |v| format!("{v:.1}")),
            sp.map_or("-".into(), |v| format!("{v:.2}×")),
        )
    };
    let mut t = format!(
        "{} · {} demonstrations ({}) · benchmark {} · ACT {}{} · {} rollouts each · seed {}\n",
        args.task.name(),
        args.episodes,
        super::kebab_name(args.style),
        super::kebab_name(args.benchmark),
        super::kebab_name(args.preset),
        args.image_size
            .as_ref()
            .map_or(String::new(), |s| format!(" on the top camera ({s})")),
        args.eval_episodes,
        args.seed
    );
    t.push_str(&format!(
        "{:<12} {:<19} {:>8}   {:>7}\n",
        "policy", "success [95% CI]", "length", "speed-up"
    ));
    t.push_str(&row("Origin", origin, Some(1.0)));
    t.push_str(&row("DemoSpeedup", ours, speedup));
    t.push_str(&format!(
        "plan: r_low {} r_high {}, K {} → {}, planned speed-up {:.2}×, precision share {:.0} %\n",
        plan.r_low,
        plan.r_high,
        plan.proxy_chunk,
        plan.chunk,
        plan.summary.speedup,
        100.0 * plan.summary.precision_share
    ));
    t
}

#[derive(Serialize)]
struct RunToml {
    task: String,
    style: String,
    episodes: usize,
    preset: String,
    chunk: usize,
    proxy_steps: usize,
    fast_steps: usize,
    batch_size: usize,
    lr: f64,
    action_norm: String,
    samples: usize,
    estimator: String,
    bandwidth: f64,
    rule: String,
    r_low: usize,
    r_high: usize,
    eval_episodes: usize,
    eval_seed: u64,
    high_gain_gripper: bool,
    image_size: Option<String>,
    quality: String,
    benchmark: String,
    seed: u64,
}

impl From<&Args> for RunToml {
    fn from(a: &Args) -> Self {
        Self {
            task: a.task.name().into(),
            style: super::kebab_name(a.style),
            episodes: a.episodes,
            preset: super::kebab_name(a.preset),
            chunk: a.chunk,
            proxy_steps: a.proxy_steps,
            fast_steps: a.fast_steps,
            batch_size: a.batch_size,
            lr: a.lr,
            action_norm: super::kebab_name(a.action_norm),
            samples: a.samples,
            estimator: super::kebab_name(a.estimator),
            bandwidth: a.bandwidth,
            rule: super::kebab_name(a.rule),
            r_low: a.r_low,
            r_high: a.r_high,
            eval_episodes: a.eval_episodes,
            eval_seed: a.eval_seed,
            high_gain_gripper: a.high_gain_gripper,
            image_size: a.image_size.clone(),
            quality: super::kebab_name(a.quality),
            benchmark: super::kebab_name(a.benchmark),
            seed: a.seed,
        }
    }
}

/// `--image-size WxH` as (width, height).
fn image_size(args: &Args) -> Result<Option<(usize, usize)>> {
    args.image_size
        .as_deref()
        .map(|t| super::parse_size("--image-size", t))
        .transpose()
}

/// Refuses flags that cannot work before any stage starts.
pub fn check(args: &Args) -> Result<()> {
    image_size(args)?;
    if args.episodes < 2 {
        bail!(
            "--episodes: expected ≥ 2 (one is held out for validation), found {}",
            args.episodes
        );
    }
    Ok(())
}
