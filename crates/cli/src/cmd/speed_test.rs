//! `demospeedup speed-test`: which moments of a task limit its speed. Records demonstrations in
//! memory, then replays each one open loop, time-compressed by a stride in one scope only (the
//! whole episode, one phase, or one plan stage such as `grasp` or `insert`) and at each gripper
//! gain. A compressed replay is what a perfect imitation of that accelerated demonstration
//! executes, so a scope whose compression fails is one where rushing costs success whatever the
//! labeller does. The label arms replay the recorded phases as labels (`phase-oracle`, precision
//! ×r_low, casual ×r_high) and swapped (`inverse-oracle`).

use std::path::PathBuf;

use anyhow::{bail, Result};
use demospeedup_core::policy::Policy;
use demospeedup_core::Phase;
use demospeedup_sim::rollout::{evaluate, metrics};
use demospeedup_sim::{
    record_many, Benchmark, Demo, Demonstrator, Heading, HumanStyle, ReplayPolicy, Style, Task,
};
use serde::Serialize;

#[derive(clap::Args)]
pub struct Args {
    /// `transfer_cube` or `insertion`.
    #[arg(long, value_parser = |s: &str| super::parse_kebab::<Task>(s, &super::TASKS))]
    pub task: Task,
    /// Demonstration style (the recorder's defaults).
    #[arg(long, default_value = "human", value_parser = |s: &str| super::parse_kebab::<Style>(s, &["human", "scripted"]))]
    pub style: Style,
    /// Gripper heading of the demonstrations (`record --heading`).
    #[arg(long, default_value = "face", value_parser = |s: &str| super::parse_kebab::<Heading>(s, &super::HEADINGS))]
    pub heading: Heading,
    /// Demonstrations.
    #[arg(long, default_value_t = 20, value_parser = |s: &str| super::usize_in(s, 1, 10000))]
    pub episodes: usize,
    /// Seed of the demonstrations (as `record --seed`).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Benchmark setting (actuation and perception; README "Benchmark settings").
    #[arg(long, default_value = "standard", value_parser = |s: &str| super::parse_kebab::<Benchmark>(s, &demospeedup_sim::BENCHMARKS))]
    pub benchmark: Benchmark,
    /// Exploration: the arm set-point speed limit in rad/s instead of the setting's (recorded in
    /// the config; name a setting for results you report).
    #[arg(long)]
    pub arm_velocity: Option<f64>,
    /// Exploration: the gripper set-point speed limit (opening per second) instead of the setting's.
    #[arg(long)]
    pub gripper_velocity: Option<f64>,
    /// Exploration: the arm set-point lag time constant in s instead of the setting's.
    #[arg(long)]
    pub arm_lag: Option<f64>,
    /// Exploration: the gripper set-point lag time constant in s instead of the setting's.
    #[arg(long)]
    pub gripper_lag: Option<f64>,
    /// Strides to try, comma-separated.
    #[arg(long, default_value = "2,3,4,6")]
    pub rates: String,
    /// Label arms: stride of precision frames.
    #[arg(long, default_value_t = 2)]
    pub r_low: usize,
    /// Label arms: stride of casual frames.
    #[arg(long, default_value_t = 4)]
    pub r_high: usize,
    /// Output folder (`speed.json`, `speed.md`, `config.toml`).
    #[arg(long)]
    pub out: PathBuf,
    /// The task assets.
    #[arg(long, default_value = "third_party/aloha-assets")]
    pub assets: PathBuf,
    /// Redraws allowed per demonstration.
    #[arg(long, default_value_t = 20)]
    pub max_attempts: usize,
}

/// One replayed configuration.
#[derive(Debug, Clone, Serialize)]
pub struct Row {
    /// `all`, `precision`, `casual`, a stage name, `origin`, `phase-oracle`, `inverse-oracle`.
    pub scope: String,
    /// Stride inside the scope (1 elsewhere); label arms: 0.
    pub rate: usize,
    /// Finger kp 400.
    pub high_gain_gripper: bool,
    /// Successful replays.
    pub successes: usize,
    /// Replays.
    pub episodes: usize,
    /// Mean control steps to success over successful replays.
    pub mean_success_len: Option<f64>,
    /// Mean replay length (steps of the compressed action sequence) over all demonstrations.
    pub mean_commanded_len: f64,
}

/// Per-frame strides of a row.
fn rates(demo: &Demo, scope: &str, rate: usize, r_low: usize, r_high: usize) -> Vec<usize> {
    demo.phases
        .iter()
        .zip(&demo.stages)
        .map(|(&phase, &stage)| match scope {
            "origin" => 1,
            "all" => rate,
            "phase-oracle" | "inverse-oracle" => {
                let precision = (phase == Phase::Precision) == (scope == "phase-oracle");
                if precision {
                    r_low
                } else {
                    r_high
                }
            }
            "precision" if phase == Phase::Precision => rate,
            "casual" if phase == Phase::Casual => rate,
            s if s == stage => rate,
            _ => 1,
        })
        .collect()
}

pub fn run(args: Args) -> Result<()> {
    let strides: Vec<usize> = args
        .rates
        .split(',')
        .map(|r| {
            r.trim()
                .parse::<usize>()
                .ok()
                .filter(|&r| (2..=super::MAX_STRIDE).contains(&r))
        })
        .collect::<Option<_>>()
        .ok_or_else(|| {
            anyhow::anyhow!(
                "--rates: expected comma-separated strides in 2..={}, found `{}`",
                super::MAX_STRIDE,
                args.rates
            )
        })?;
    if [args.r_low, args.r_high]
        .iter()
        .any(|r| !(1..=super::MAX_STRIDE).contains(r))
    {
        bail!(
            "--r-low/--r-high: expected strides in 1..={}, found {} and {}",
            super::MAX_STRIDE,
            args.r_low,
            args.r_high
        );
    }
    if args.episodes == 0 {
        bail!("--episodes: expected at least 1, found 0");
    }
    let dir = demospeedup_data::AtomicDir::new(&args.out)?;
    let mut dynamics = args.benchmark.dynamics();
    if let Some(v) = args.arm_velocity {
        dynamics.arm_velocity = Some(v);
    }
    if let Some(v) = args.gripper_velocity {
        dynamics.gripper_velocity = Some(v);
    }
    if let Some(v) = args.arm_lag {
        dynamics.arm_lag_s = Some(v);
    }
    if let Some(v) = args.gripper_lag {
        dynamics.gripper_lag_s = Some(v);
    }
    let overridden = dynamics != args.benchmark.dynamics();
    let normal = super::load_model(&args.assets, args.task, false, dynamics)?;
    let high = super::load_model(&args.assets, args.task, true, dynamics)?;
    let pb = crate::progress::bar(args.episodes as u64, "record");
    let demos = record_many(
        &normal,
        &Demonstrator {
            style: args.style,
            human: HumanStyle::default(),
            heading: args.heading,
        },
        args.seed,
        args.episodes,
        args.max_attempts,
        &|| pb.inc(1),
    )?;
    pb.finish_and_clear();
    let stages: Vec<&str> = {
        let mut v: Vec<&str> = Vec::new();
        for s in demos.iter().flat_map(|d| d.stages.iter()) {
            if !v.contains(s) {
                v.push(s);
            }
        }
        v
    };
    // The compressed scopes, in table order: every frame, each phase, each plan stage.
    let scopes: Vec<&str> = ["all", "precision", "casual"]
        .into_iter()
        .chain(stages.iter().copied())
        .collect();
    let mut configs: Vec<(String, usize)> = vec![("origin".into(), 1)];
    for scope in &scopes {
        configs.extend(strides.iter().map(|&r| (scope.to_string(), r)));
    }
    configs.push(("phase-oracle".into(), 0));
    configs.push(("inverse-oracle".into(), 0));
    let poses: Vec<Vec<f64>> = demos.iter().map(|d| d.object_pose.clone()).collect();
    let budget = args.task.episode_len();
    let pb = crate::progress::bar((configs.len() * 2) as u64, "replay");
    let mut rows = Vec::new();
    for (scope, rate) in &configs {
        let replays: Vec<ReplayPolicy> = demos
            .iter()
            .map(|d| {
                ReplayPolicy::time_compressed(
                    &d.actions,
                    &rates(d, scope, *rate, args.r_low, args.r_high),
                )
            })
            .collect::<Result<_, _>>()?;
        let commanded = replays.iter().map(|r| r.len() as f64).sum::<f64>() / replays.len() as f64;
        for (gain, model) in [(false, &normal), (true, &high)] {
            let make =
                |i: usize| -> Result<Box<dyn Policy>, String> { Ok(Box::new(replays[i].clone())) };
            let m = metrics(
                args.task,
                scope,
                evaluate(model, &make, &poses, budget, None)?,
            );
            rows.push(Row {
                scope: scope.clone(),
                rate: *rate,
                high_gain_gripper: gain,
                successes: m.per_episode.iter().filter(|r| r.success).count(),
                episodes: m.episodes,
                mean_success_len: m.mean_success_len,
                mean_commanded_len: commanded,
            });
            pb.inc(1);
        }
    }
    pb.finish_and_clear();
    let table = markdown(&args, &rows, &scopes, &strides, &dynamics, overridden);
    crate::run::write_config(
        dir.path(),
        "speed-test",
        &Config {
            task: args.task.name(),
            style: super::kebab_name(args.style),
            heading: super::kebab_name(args.heading),
            episodes: args.episodes,
            seed: args.seed,
            benchmark: super::kebab_name(args.benchmark),
            dynamics,
            rates: strides.clone(),
            r_low: args.r_low,
            r_high: args.r_high,
        },
    )?;
    let demo_len = demos.iter().map(|d| d.actions.len() as f64).sum::<f64>() / demos.len() as f64;
    crate::run::write_json(
        &dir.path().join("speed.json"),
        &serde_json::json!({
            "task": args.task.name(), "style": args.style, "heading": args.heading, "benchmark": args.benchmark,
            "dynamics": dynamics, "seed": args.seed, "episodes": demos.len(),
            "mean_demo_len": demo_len, "stages": stages, "rows": rows,
        }),
    )?;
    demospeedup_data::write_atomic(&dir.path().join("speed.md"), table.as_bytes())?;
    dir.commit()?;
    super::print(&table)?;
    Ok(())
}

#[derive(Serialize)]
struct Config {
    task: &'static str,
    style: String,
    heading: String,
    episodes: usize,
    seed: u64,
    benchmark: String,
    dynamics: demospeedup_sim::Dynamics,
    rates: Vec<usize>,
    r_low: usize,
    r_high: usize,
}

/// Successes per scope (rows) and stride × gain (columns); label arms with their mean length.
fn markdown(
    args: &Args,
    rows: &[Row],
    scopes: &[&str],
    strides: &[usize],
    dynamics: &demospeedup_sim::Dynamics,
    overridden: bool,
) -> String {
    let find = |scope: &str, rate: usize, gain: bool| {
        rows.iter()
            .find(|r| r.scope == scope && r.rate == rate && r.high_gain_gripper == gain)
    };
    let cell = |r: Option<&Row>| {
        r.map_or("-".to_string(), |r| {
            format!("{}/{}", r.successes, r.episodes)
        })
    };
    let mut s = format!(
        "speed-test: {} · {} {} demonstrations (seed {}) · benchmark {}{} · open-loop replay, successes (normal gain / kp 400)\n\n| scope |",
        args.task.name(),
        rows.first().map_or(0, |r| r.episodes),
        super::kebab_name(args.style),
        args.seed,
        super::kebab_name(args.benchmark),
        if overridden {
            format!(" (overridden: {dynamics:?})")
        } else {
            String::new()
        },
    );
    for r in strides {
        s.push_str(&format!(" {r}× |"));
    }
    s.push_str("\n|---|");
    s.push_str(&"---|".repeat(strides.len()));
    s.push('\n');
    for &scope in scopes {
        s.push_str(&format!("| {scope} |"));
        for &r in strides {
            s.push_str(&format!(
                " {} / {} |",
                cell(find(scope, r, false)),
                cell(find(scope, r, true))
            ));
        }
        s.push('\n');
    }
    s.push('\n');
    for scope in ["origin", "phase-oracle", "inverse-oracle"] {
        let rate = usize::from(scope == "origin");
        let (n, h) = (find(scope, rate, false), find(scope, rate, true));
        let len = |r: Option<&Row>| {
            r.and_then(|r| r.mean_success_len)
                .map_or("-".to_string(), |l| format!("{l:.1}"))
        };
        let label = match scope {
            "origin" => "origin (1×)".to_string(),
            "phase-oracle" => format!(
                "phase-oracle (precision {}×, casual {}×)",
                args.r_low, args.r_high
            ),
            _ => format!(
                "inverse-oracle (precision {}×, casual {}×)",
                args.r_high, args.r_low
            ),
        };
        s.push_str(&format!(
            "{label}: {} / {} (mean successful length {} / {} steps, commanded {:.1})\n",
            cell(n),
            cell(h),
            len(n),
            len(h),
            n.map_or(0.0, |r| r.mean_commanded_len)
        ));
    }
    s
}
