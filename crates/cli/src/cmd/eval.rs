use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use demospeedup_core::policy::Policy;
use demospeedup_data::read_any;
use demospeedup_policy::act::Execution;
use demospeedup_policy::host::Host;
use demospeedup_policy::normalize::env_state_of;
use demospeedup_policy::run::{load_model, read_policy_file, PolicyFile, Which};
use demospeedup_sim::render::{Camera, Quality};
use demospeedup_sim::rollout::{
    evaluate_with_progress, metrics, object_poses, rollout_rendered, CameraSpec,
};
use demospeedup_sim::scripted::{Plan, ScriptedPolicy};
use demospeedup_sim::{AlohaModel, ReplayPolicy, Task};

#[derive(clap::Args)]
pub struct Args {
    /// `transfer_cube` or `insertion`.
    #[arg(long, value_parser = |s: &str| super::parse_kebab::<Task>(s, &super::TASKS))]
    pub task: Task,
    /// A trained policy's run directory (`demospeedup train`), `replay` (a dataset's recorded
    /// actions from its recorded initial object poses) or `scripted` (the scripted demonstrator
    /// from seeded object poses: the oracle's success rate).
    #[arg(long)]
    pub policy: String,
    /// Trained policies: `last` (the official choice) or `best` (minimum validation loss).
    #[arg(long, default_value = "last", value_parser = |s: &str| super::parse_kebab::<Which>(s, &["best", "last"]))]
    pub checkpoint: Which,
    /// Trained policies: `ensemble` (query every step, temporal ensembling) or `chunk`
    /// (execute --n-action-steps actions per query). Default: the policy's (`ensemble`).
    #[arg(long)]
    pub execution: Option<String>,
    /// Temporal-ensembling decay: weights exp(−coeff·m), m = 0 the oldest prediction.
    #[arg(long, default_value_t = 0.01, value_parser = super::non_negative)]
    pub coeff: f64,
    /// Actions executed per query with `--execution chunk` (default: the whole chunk).
    #[arg(long, value_parser = |s: &str| super::usize_in(s, 1, 1000))]
    pub n_action_steps: Option<usize>,
    /// Diffusion Policy: sample with `ddpm`, `ddim:S` or `ddim:S:η` (`train --sampler`)
    /// instead of the policy's own.
    #[arg(long, value_parser = super::sampler)]
    pub sampler: Option<demospeedup_policy::diffusion::Sampler>,
    /// Trained policies: execute every N-th action of each predicted chunk (the test-time
    /// speed-up baseline, `chunk[0::N]`, one action per control step; no retraining).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..=16))]
    pub test_time_stride: u64,
    /// Seed of the object poses (policies that do not replay a dataset).
    #[arg(long, default_value_t = 1000)]
    pub seed: u64,
    /// Dataset for `--policy replay`.
    #[arg(long)]
    pub dataset: Option<PathBuf>,
    /// `--policy scripted`: the demonstrator's gripper heading (`record --heading`).
    #[arg(long, default_value = "face", value_parser = |s: &str| super::parse_kebab::<demospeedup_sim::Heading>(s, &super::HEADINGS))]
    pub heading: demospeedup_sim::Heading,
    /// Rollouts (replay: at most the dataset's episodes).
    #[arg(long, default_value_t = 50, value_parser = |s: &str| super::usize_in(s, 1, 100000))]
    pub episodes: usize,
    /// Finger kp 400 (the paper's setting for accelerated policies): `--high-gain-gripper
    /// [true|false]`; default on for policies trained on a plan, off otherwise.
    #[arg(long, num_args = 0..=1, default_missing_value = "true")]
    pub high_gain_gripper: Option<bool>,
    /// Step budget (default: the task's, 400 / 500).
    #[arg(long, value_parser = |s: &str| super::usize_in(s, 1, 100000))]
    pub max_steps: Option<usize>,
    /// Also write GIFs of the first K rollouts to `RUN/videos/` (needs EGL rendering).
    #[arg(long, default_value_t = 0, value_parser = |s: &str| super::usize_in(s, 0, 1000))]
    pub video: usize,
    /// Video frame size, "WxH".
    #[arg(long, default_value = "320x240")]
    pub video_size: String,
    /// Image policies: rendering quality of the observed `top` camera, `scene` or `fast` (as the
    /// demonstrations were recorded).
    #[arg(long, default_value = "scene", value_parser = |s: &str| super::parse_kebab::<Quality>(s, &["scene", "fast"]))]
    pub quality: Quality,
    /// Run directory for `metrics.json`.
    #[arg(long)]
    pub out: PathBuf,
    /// Device of a trained policy: `auto` (CUDA when libtorch sees a GPU, else the CPU), `cpu`,
    /// `cuda` or `cuda:N`.
    #[arg(long, default_value = "auto", value_parser = |s: &str| demospeedup_policy::run::parse_device(s))]
    pub device: demospeedup_policy::Device,
    /// Benchmark setting (`standard`, `servo-lag`, `realistic`; README "Benchmark settings").
    /// Default: the one the demonstrations were recorded in (their `summary.json`), else `standard`.
    #[arg(long, value_parser = |s: &str| super::parse_kebab::<demospeedup_sim::Benchmark>(s, &demospeedup_sim::BENCHMARKS))]
    pub benchmark: Option<demospeedup_sim::Benchmark>,
    /// The task assets.
    #[arg(long, default_value = "third_party/aloha-assets")]
    pub assets: PathBuf,
}

pub fn run(args: Args) -> Result<()> {
    let trained = !matches!(args.policy.as_str(), "replay" | "scripted");
    if !trained && args.sampler.is_some() {
        bail!(
            "--sampler: for a trained Diffusion Policy (`{}` samples nothing)",
            args.policy
        );
    }
    let mut sources: Vec<&Path> = args.dataset.iter().map(PathBuf::as_path).collect();
    if trained {
        sources.push(Path::new(&args.policy));
    }
    crate::outdir::prepare(&args.out, crate::outdir::Kind::Eval, &sources)?;
    if !trained && args.test_time_stride > 1 {
        bail!(
            "--test-time-stride: applies to a trained policy's chunks, not to `--policy {}`",
            args.policy
        );
    }
    let policy_file = if trained {
        let dir = Path::new(&args.policy);
        if !dir.join("policy.json").is_file() {
            bail!("--policy: expected `replay`, `scripted` or a run directory with policy.json (from `demospeedup train`), found `{}`", args.policy);
        }
        Some(read_policy_file(dir)?)
    } else {
        None
    };
    let high_gain = args
        .high_gain_gripper
        .unwrap_or(policy_file.as_ref().is_some_and(|f| f.high_gain_gripper));
    let recorded = match (&policy_file, &args.dataset) {
        (Some(f), _) => super::recorded_benchmark(&f.dataset),
        (None, Some(d)) if args.policy == "replay" => super::recorded_benchmark(d),
        _ => None,
    };
    check_task(&args, policy_file.as_ref())?;
    let benchmark = args
        .benchmark
        .or(recorded)
        .unwrap_or(demospeedup_sim::Benchmark::Standard);
    let model = super::load_model(&args.assets, args.task, high_gain, benchmark.dynamics())?;
    let max_steps = args.max_steps.unwrap_or(args.task.episode_len());
    // A learned policy's rollouts: where they ran (libtorch's kernels differ across CPUs).
    let mut host = None;
    let started = std::time::Instant::now();
    let (results, name) = match args.policy.as_str() {
        "replay" => {
            let Some(path) = &args.dataset else {
                bail!("--policy replay needs --dataset DIR (demonstrations recorded by `demospeedup record`)");
            };
            let ds = read_any(path)?;
            let dim = args.task.env_state_dim();
            if let Some(e) = ds
                .episodes
                .iter()
                .find(|e| env_state_of(e).is_some_and(|m| m.cols != dim))
            {
                bail!(
                    "{}: field `env_state`: expected {dim} values per frame (the object poses of --task {}), found {}",
                    e.source.display(),
                    args.task.name(),
                    env_state_of(e).map_or(0, |m| m.cols)
                );
            }
            let episodes: Vec<_> = ds.episodes.into_iter().take(args.episodes).collect();
            let poses: Vec<Vec<f64>> = episodes
                .iter()
                .map(|e| {
                    ReplayPolicy::initial_pose(e).with_context(|| {
                        format!(
                            "{}: field `env_state`: expected the recorded object poses, found none",
                            e.source.display()
                        )
                    })
                })
                .collect::<Result<_>>()?;
            let make = |i: usize| -> Result<Box<dyn Policy>, String> {
                Ok(Box::new(ReplayPolicy::new(&episodes[i])))
            };
            write_videos(&args, &model, &make, &poses, max_steps, None)?;
            (
                rollouts(&model, &make, &poses, max_steps, None)?,
                "replay".to_string(),
            )
        }
        "scripted" => {
            let poses = object_poses(args.task, args.episodes, args.seed);
            let make = |i: usize| -> Result<Box<dyn Policy + '_>, String> {
                let plan =
                    Plan::new(&model, &poses[i], args.heading).ok_or("no plan for this task")?;
                Ok(Box::new(
                    ScriptedPolicy::new(&model, plan).ok_or("the model lacks the gripper links")?,
                ))
            };
            write_videos(&args, &model, &make, &poses, max_steps, None)?;
            (
                rollouts(&model, &make, &poses, max_steps, None)?,
                "scripted".to_string(),
            )
        }
        dir => {
            let file = policy_file.as_ref().context("policy.json")?;
            let execution = match args.execution.as_deref() {
                None => file.execution,
                Some("ensemble") => Execution::TemporalEnsemble { coeff: args.coeff },
                Some("chunk") => Execution::Chunk {
                    n_action_steps: args.n_action_steps.unwrap_or(file.family.chunk_size()),
                },
                Some(o) => bail!("--execution: expected `ensemble` or `chunk`, found `{o}`"),
            };
            // Load once up front so a broken checkpoint (or a sampler it cannot take) is one
            // error, not one per rollout.
            let load = || -> Result<_> {
                let l = load_model(Path::new(dir), args.checkpoint, args.device)?;
                Ok(match args.sampler {
                    Some(s) => l.with_sampler(s).context("--sampler")?,
                    None => l,
                })
            };
            let loaded = load()?;
            // A policy trained on resized frames sees renders at the dataset's size, resized
            // the same way (`Normalizer::observation`).
            let render_size = loaded.norm.images.as_ref().map(|i| i.stored_size());
            drop(loaded);
            let poses = object_poses(args.task, args.episodes, args.seed);
            let stride = args.test_time_stride as usize;
            let family = file.family.name();
            let name = match (file.plan.is_some(), stride) {
                (true, 1) => format!("{family} (accelerated)"),
                (false, 1) => family.to_string(),
                (true, k) => format!("{family} (accelerated, test-time {k}×)"),
                (false, k) => format!("{family} (test-time {k}×)"),
            };
            let make = |_: usize| -> Result<Box<dyn Policy>, String> {
                let l = load().map_err(|e| format!("{e:#}"))?;
                Ok(l.into_policy(execution, stride, name.clone(), args.seed))
            };
            let spec = file.spec;
            let (height, width) = render_size.unwrap_or((spec.image_height, spec.image_width));
            let camera = (spec.n_cameras > 0).then_some(CameraSpec {
                width,
                height,
                quality: args.quality,
            });
            write_videos(&args, &model, &make, &poses, max_steps, camera)?;
            // One libtorch thread per rollout: rollouts already run in parallel.
            let threads = demospeedup_policy::threads();
            demospeedup_policy::set_threads(1);
            host = Some(Host::current());
            let r = rollouts(&model, &make, &poses, max_steps, camera);
            demospeedup_policy::set_threads(threads);
            (r?, name)
        }
    };
    // Throughput (BENCHMARKS.md "Evaluation throughput"): the wall time of the rollouts, policy
    // loading and any --video rollouts included.
    let seconds = started.elapsed().as_secs_f64();
    let m = metrics(args.task, &name, results);
    std::fs::create_dir_all(&args.out)?;
    crate::run::write_config(
        &args.out,
        "eval",
        &EvalToml {
            task: args.task.name(),
            policy: &args.policy,
            seed: args.seed,
            episodes: args.episodes,
            high_gain_gripper: high_gain,
            max_steps,
            quality: super::kebab_name(args.quality),
            benchmark: super::kebab_name(benchmark),
            test_time_stride: args.test_time_stride,
            sampler: args.sampler.map(super::sampler_text),
        },
    )?;
    let mut file = serde_json::to_value(&m)?;
    if let Some(h) = host {
        file["host"] = serde_json::to_value(h)?;
    }
    file["seconds"] = seconds.into();
    file["rollouts_per_second"] = (m.episodes as f64 / seconds).into();
    crate::run::write_json(&args.out.join("metrics.json"), &file)?;
    let fmt = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{x:.1}"));
    println!(
        "eval: {} {} ({}): success {:.3} [{:.3}, {:.3}] over {} episodes, mean successful length {} steps (median {}, official {}) → {}",
        args.task.name(),
        name,
        super::kebab_name(benchmark),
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

/// GIFs (25 fps: every other 50 Hz step) of the first `--video` rollouts, rendered `fast`.
fn write_videos<'p>(
    args: &Args,
    model: &AlohaModel,
    make: &(dyn Fn(usize) -> Result<Box<dyn Policy + 'p>, String> + Sync),
    poses: &[Vec<f64>],
    max_steps: usize,
    observe: Option<CameraSpec>,
) -> Result<()> {
    if args.video == 0 {
        return Ok(());
    }
    let (w, h) = super::parse_size("--video-size", &args.video_size)?;
    let mut camera = Camera::top(model, w, h, Quality::Fast)?;
    let mut seen = observe.map(|c| c.open(model)).transpose()?;
    let dir = args.out.join("videos");
    std::fs::create_dir_all(&dir)?;
    for (i, pose) in poses.iter().enumerate().take(args.video) {
        let mut policy = make(i).map_err(|e| anyhow::anyhow!(e))?;
        let (result, frames) = rollout_rendered(
            model,
            policy.as_mut(),
            i,
            pose,
            max_steps,
            seen.as_mut(),
            Some(&mut camera),
        )?;
        let path = dir.join(format!("episode_{i}.gif"));
        let tmp = dir.join(format!(".episode_{i}.gif.tmp"));
        {
            let file = std::fs::File::create(&tmp)?;
            let mut enc = gif::Encoder::new(file, w as u16, h as u16, &[])?;
            enc.set_repeat(gif::Repeat::Infinite)?;
            for rgb in frames.iter().step_by(2) {
                let mut frame = gif::Frame::from_rgb_speed(w as u16, h as u16, rgb, 20);
                frame.delay = 4;
                enc.write_frame(&frame)?;
            }
        }
        std::fs::rename(&tmp, &path)?;
        println!(
            "eval: video of rollout {i} ({}, {} steps) → {}",
            if result.success { "success" } else { "failure" },
            frames.len() - 1,
            path.display()
        );
    }
    Ok(())
}

#[derive(serde::Serialize)]
struct EvalToml<'a> {
    task: &'a str,
    policy: &'a str,
    seed: u64,
    episodes: usize,
    high_gain_gripper: bool,
    max_steps: usize,
    /// Rendering quality of an image policy's camera.
    quality: String,
    /// The benchmark setting the rollouts ran in.
    benchmark: String,
    /// Test-time stride of each predicted chunk (1: as trained).
    test_time_stride: u64,
    /// A Diffusion Policy's sampler where `--sampler` replaced its own.
    #[serde(skip_serializing_if = "Option::is_none")]
    sampler: Option<String>,
}

/// Refuses `--task` where the demonstrations (replayed, or a policy's training set) were
/// recorded for the other task, or where a policy reads object poses of another width.
fn check_task(args: &Args, policy: Option<&PolicyFile>) -> Result<()> {
    let (dataset, whose) = match (policy, &args.dataset) {
        (Some(f), _) => (Some(f.dataset.as_path()), "the policy was trained on"),
        (None, Some(d)) if args.policy == "replay" => (Some(d.as_path()), "replayed"),
        _ => (None, ""),
    };
    if let Some(d) = dataset {
        if let Ok((task, _)) = super::recorded_task(d, "--task") {
            if task != args.task {
                bail!(
                    "--task {}: the demonstrations {whose} ({}) were recorded for {} (summary.json)",
                    args.task.name(),
                    d.display(),
                    task.name()
                );
            }
        }
    }
    if let Some(f) = policy {
        let (have, want) = (f.spec.env_state_dim, args.task.env_state_dim());
        if have != 0 && have != want {
            bail!(
                "--task {}: {}/policy.json reads {have} object-pose values, the task has {want}",
                args.task.name(),
                args.policy
            );
        }
    }
    Ok(())
}

/// The rollouts, in parallel, with progress (plain `eval: 12/50 …` lines off a terminal).
fn rollouts<'p>(
    model: &AlohaModel,
    make: &(dyn Fn(usize) -> Result<Box<dyn Policy + 'p>, String> + Sync),
    poses: &[Vec<f64>],
    max_steps: usize,
    camera: Option<CameraSpec>,
) -> Result<Vec<demospeedup_sim::rollout::EpisodeResult>> {
    let pb = crate::progress::bar(poses.len() as u64, "eval");
    let r = evaluate_with_progress(model, make, poses, max_steps, camera, &|| pb.inc(1));
    pb.finish_and_clear();
    Ok(r?)
}
