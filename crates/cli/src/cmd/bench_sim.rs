use std::path::PathBuf;
use std::time::Instant;

use anyhow::Result;
use demospeedup_data::read_any;
use demospeedup_sim::{ReplayPolicy, Task, START_ACTION};

#[derive(clap::Args)]
pub struct Args {
    /// `transfer_cube` or `insertion`.
    #[arg(long, value_parser = |s: &str| super::parse_kebab::<Task>(s, &super::TASKS))]
    pub task: Task,
    /// Recorded demonstrations whose actions are replayed (contacts, grasps); without it the arms hold the start pose.
    #[arg(long)]
    pub dataset: Option<PathBuf>,
    /// Episodes to time.
    #[arg(long, default_value_t = 4)]
    pub episodes: usize,
    /// The task assets.
    #[arg(long, default_value = "third_party/aloha-assets")]
    pub assets: PathBuf,
}

/// Physics only: one control step = set controls, 10 substeps, observation and reward; single
/// thread, as gym-aloha's `env.step` minus its rendering.
pub fn run(args: Args) -> Result<()> {
    let model = super::load_model(&args.assets, args.task, false, Default::default())?;
    let hold = START_ACTION.to_vec();
    let runs: Vec<(Vec<f64>, Vec<Vec<f64>>)> = match &args.dataset {
        Some(p) => read_any(p)?
            .episodes
            .iter()
            .take(args.episodes)
            .filter_map(|e| {
                let pose = ReplayPolicy::initial_pose(e)?;
                Some((
                    pose,
                    (0..e.len())
                        .map(|t| e.action.row(t).iter().map(|&v| v as f64).collect())
                        .collect(),
                ))
            })
            .collect(),
        None => {
            // The objects where scripts/bench_gym_aloha.py puts them.
            let pose = match args.task {
                Task::TransferCube => vec![0.1, 0.5, 0.05, 1.0, 0.0, 0.0, 0.0],
                Task::Insertion => vec![
                    0.15, 0.5, 0.05, 1.0, 0.0, 0.0, 0.0, -0.15, 0.5, 0.05, 1.0, 0.0, 0.0, 0.0,
                ],
            };
            (0..args.episodes)
                .map(|_| (pose.clone(), vec![hold.clone(); args.task.episode_len()]))
                .collect()
        }
    };
    let (mut steps, mut secs) = (0usize, 0.0f64);
    for (pose, actions) in &runs {
        let mut env = model.env();
        env.reset(pose)?;
        let t0 = Instant::now();
        for a in actions {
            env.step(a)?;
        }
        secs += t0.elapsed().as_secs_f64();
        steps += actions.len();
    }
    println!(
        "bench-sim: {} {}: {steps} control steps in {secs:.3} s = {:.3} ms per step (10 substeps, 1 thread)",
        args.task.name(),
        if args.dataset.is_some() { "replaying demonstrations" } else { "holding the start pose" },
        1e3 * secs / steps.max(1) as f64
    );
    Ok(())
}
