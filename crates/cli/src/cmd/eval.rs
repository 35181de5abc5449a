use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use demospeedup_core::policy::Policy;
use demospeedup_data::read_any;
use demospeedup_sim::rollout::{evaluate, metrics};
use demospeedup_sim::{AlohaModel, EnvConfig, ReplayPolicy, Task};

#[derive(clap::Args)]
pub struct Args {
    /// `transfer_cube` or `insertion`.
    #[arg(long, value_parser = |s: &str| super::parse_kebab::<Task>(s, &super::TASKS))]
    pub task: Task,
    /// `replay` (a dataset's recorded actions from its recorded initial object poses).
    #[arg(long)]
    pub policy: String,
    /// Dataset for `--policy replay`.
    #[arg(long)]
    pub dataset: Option<PathBuf>,
    /// Rollouts (replay: at most the dataset's episodes).
    #[arg(long, default_value_t = 50)]
    pub episodes: usize,
    /// Finger kp 400 (the paper's setting for accelerated policies).
    #[arg(long)]
    pub high_gain_gripper: bool,
    /// Step budget (default: the task's, 400 / 500).
    #[arg(long)]
    pub max_steps: Option<usize>,
    /// Run directory for `metrics.json`.
    #[arg(long)]
    pub out: PathBuf,
    /// The task assets.
    #[arg(long, default_value = "third_party/aloha-assets")]
    pub assets: PathBuf,
}

pub fn run(args: Args) -> Result<()> {
    let model = AlohaModel::load(
        &args.assets,
        EnvConfig {
            task: args.task,
            high_gain_gripper: args.high_gain_gripper,
        },
    )?;
    let max_steps = args.max_steps.unwrap_or(args.task.episode_len());
    let (results, name) = match args.policy.as_str() {
        "replay" => {
            let Some(path) = &args.dataset else {
                bail!("--policy replay needs --dataset DIR (demonstrations recorded by `demospeedup record`)");
            };
            let ds = read_any(path)?;
            let episodes: Vec<_> = ds.episodes.into_iter().take(args.episodes).collect();
            let poses: Vec<Vec<f64>> = episodes
                .iter()
                .map(|e| ReplayPolicy::initial_pose(e).with_context(|| format!("{}: field `env_state`: expected the recorded object poses, found none", e.source.display())))
                .collect::<Result<_>>()?;
            let make = |i: usize| -> Result<Box<dyn Policy>, String> { Ok(Box::new(ReplayPolicy::new(&episodes[i]))) };
            (evaluate(&model, &make, &poses, max_steps)?, "replay")
        }
        other => bail!("--policy: expected `replay`, found `{other}` (trained policies come with the ACT issue)"),
    };
    let m = metrics(args.task, name, results);
    std::fs::create_dir_all(&args.out)?;
    crate::run::write_json(&args.out.join("metrics.json"), &m)?;
    let fmt = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{x:.1}"));
    println!(
        "eval: {} {}: success {:.3} [{:.3}, {:.3}] over {} episodes, mean successful length {} steps (median {}, official {}) → {}",
        args.task.name(),
        name,
        m.success_rate,
        m.success_ci95[0],
        m.success_ci95[1],
        m.episodes,
        fmt(m.mean_success_len),
        fmt(m.median_success_len),
        fmt(m.mean_success_len_official),
        args.out.join("metrics.json").display()
    );
    Ok(())
}
