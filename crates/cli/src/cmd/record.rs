use std::path::PathBuf;

use anyhow::Result;
use demospeedup_core::Phase;
use demospeedup_data::{act_hdf5, write_atomic, Dataset, Format};
use demospeedup_sim::render::{Camera, Quality};
use demospeedup_sim::{record_many, render_demo, Demonstrator, Heading, HumanStyle, Style, Task};
use rayon::prelude::*;

#[derive(clap::Args)]
pub struct Args {
    /// `transfer_cube` or `insertion`.
    #[arg(long, value_parser = |s: &str| super::parse_kebab::<Task>(s, &super::TASKS))]
    pub task: Task,
    /// Demonstrations to record.
    #[arg(long, default_value_t = 50, value_parser = |s: &str| super::usize_in(s, 1, 10000))]
    pub episodes: usize,
    /// `human` (slow, varied casual phases) or `scripted` (brisk, deterministic).
    #[arg(long, default_value = "human", value_parser = |s: &str| super::parse_kebab::<Style>(s, &["human", "scripted"]))]
    pub style: Style,
    /// Gripper heading: `face` (turned toward each target from the arm's base, as a teleoperator
    /// grasps) or `world` (ACT's world-fixed orientations, which spin the forearm and wrist by
    /// ±π on the way to the object; every result recorded before this option existed).
    #[arg(long, default_value = "face", value_parser = |s: &str| super::parse_kebab::<Heading>(s, &super::HEADINGS))]
    pub heading: Heading,
    /// Seed: episode i draws from seed + i, so results do not depend on the thread count.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output folder (must not exist).
    #[arg(long)]
    pub out: PathBuf,
    /// `act-hdf5` (ACT/ALOHA episodes) or `lerobot` (a LeRobot v3.0 dataset: the camera as
    /// `observation.images.top` video, the phases as the `phase` feature).
    #[arg(long, default_value = "act-hdf5", value_parser = ["act-hdf5", "lerobot"])]
    pub format: String,
    /// LeRobot output: the camera's codec, `av1` (frames of at least 64×64) or `h264`.
    #[arg(long, default_value = "av1", value_parser = super::parse_vcodec)]
    pub vcodec: demospeedup_data::VideoCodec,
    /// Also record the `top` camera (EGL offscreen; `scripts/setup.sh --render` installs it).
    #[arg(long)]
    pub render: bool,
    /// Rendering quality: `scene` (shadows, MSAA, as gym-aloha) or `fast`.
    #[arg(long, default_value = "scene", value_parser = |s: &str| super::parse_kebab::<Quality>(s, &["scene", "fast"]))]
    pub quality: Quality,
    /// Image width.
    #[arg(long, default_value_t = 640)]
    pub width: usize,
    /// Image height.
    #[arg(long, default_value_t = 480)]
    pub height: usize,
    /// Benchmark setting: `standard` (the idealised simulator), `servo-lag` (the arms' servos lag
    /// 0.1 s) or `realistic` (servo lag and a delayed, noisy object pose; README "Benchmark settings").
    #[arg(long, default_value = "standard", value_parser = |s: &str| super::parse_kebab::<demospeedup_sim::Benchmark>(s, &demospeedup_sim::BENCHMARKS))]
    pub benchmark: demospeedup_sim::Benchmark,
    /// The task assets (scripts/fetch-mujoco.sh puts them here).
    #[arg(long, default_value = "third_party/aloha-assets")]
    pub assets: PathBuf,
    /// Human style: casual-phase slowdown range, "lo,hi".
    #[arg(long, default_value = "2.0,3.0")]
    pub casual_slowdown: String,
    /// Human style: precision-phase slowdown.
    #[arg(long, default_value_t = 1.3)]
    pub precision_slowdown: f64,
    /// Human style: chance of a pause in each casual segment.
    #[arg(long, default_value_t = 0.5)]
    pub pause_probability: f64,
    /// Human style: pause length range in control steps, "lo,hi".
    #[arg(long, default_value = "5,20")]
    pub pause_steps: String,
    /// Human style: chance of a via-point detour per arm and casual segment.
    #[arg(long, default_value_t = 0.7)]
    pub detour_probability: f64,
    /// Human style: detour peak distance range in metres, "lo,hi".
    #[arg(long, default_value = "0.02,0.05")]
    pub detour_m: String,
    /// Human style: speed swing inside casual segments, ± fraction (0 = constant speed).
    #[arg(long, default_value_t = 0.3)]
    pub speed_jitter: f64,
    /// Redraws allowed per demonstration.
    #[arg(long, default_value_t = 20)]
    pub max_attempts: usize,
}

pub fn run(args: Args) -> Result<()> {
    if args.out.exists() {
        // Before recording, not after: never overwrite, and never waste the work.
        anyhow::bail!(
            "{}: field `output`: expected a path that does not exist yet, found an existing file or folder",
            args.out.display()
        );
    }
    let casual_slowdown = parse_range("--casual-slowdown", &args.casual_slowdown, 1.0)?;
    let pause = parse_range("--pause-steps", &args.pause_steps, 0.0)?;
    let detour_m = parse_range("--detour-m", &args.detour_m, 0.0)?;
    for (flag, p) in [
        ("--pause-probability", args.pause_probability),
        ("--detour-probability", args.detour_probability),
    ] {
        if !(0.0..=1.0).contains(&p) {
            anyhow::bail!("{flag}: expected a probability in [0, 1], found {p}");
        }
    }
    if !(0.0..1.0).contains(&args.speed_jitter) {
        anyhow::bail!(
            "--speed-jitter: expected a fraction in [0, 1), found {}",
            args.speed_jitter
        );
    }
    if args.precision_slowdown < 1.0 {
        anyhow::bail!(
            "--precision-slowdown: expected ≥ 1, found {}",
            args.precision_slowdown
        );
    }
    let human = HumanStyle {
        casual_slowdown,
        precision_slowdown: args.precision_slowdown,
        pause_probability: args.pause_probability,
        pause_steps: (pause.0 as usize, pause.1 as usize),
        detour_probability: args.detour_probability,
        detour_m,
        speed_jitter: args.speed_jitter,
    };
    let model = super::load_model(&args.assets, args.task, false, args.benchmark.dynamics())?;
    let pb = crate::progress::bar(args.episodes as u64, "record");
    let demonstrator = Demonstrator {
        style: args.style,
        human,
        heading: args.heading,
    };
    let mut demos = record_many(
        &model,
        &demonstrator,
        args.seed,
        args.episodes,
        args.max_attempts,
        &|| pb.inc(1),
    )?;
    pb.finish_and_clear();
    let meta = Dataset {
        root: args.out.clone(),
        format: Format::ActHdf5,
        fps: 50.0,
        robot: Some("aloha-sim".into()),
        tasks: vec![args.task.name().to_string()],
        action_names: None,
        episodes: Vec::new(),
    };
    // LeRobot output streams through ACT/ALOHA HDF5 (the rendered frames never all sit in
    // memory) into the writer's own temporary folder beside a staging name; that folder is
    // re-encoded as a LeRobot dataset and never committed, so it goes however the command ends.
    let lerobot = args.format == "lerobot";
    let mut writer = act_hdf5::Writer::new(&if lerobot {
        let name = args.out.file_name().unwrap_or_default().to_string_lossy();
        args.out.with_file_name(format!("{name}.hdf5-staging"))
    } else {
        args.out.clone()
    })?;
    let threads = rayon::current_num_threads().max(1);
    let pb = crate::progress::bar(
        demos.len() as u64,
        if args.render { "render" } else { "write" },
    );
    for (c, chunk) in demos.chunks_mut(threads).enumerate() {
        if args.render {
            // One camera (GL context) per demonstration of the batch, in parallel.
            chunk.par_iter_mut().try_for_each(|d| -> Result<()> {
                let mut camera = Camera::top(&model, args.width, args.height, args.quality)?;
                render_demo(&model, d, &mut camera)?;
                Ok(())
            })?;
        }
        for (k, d) in chunk.iter_mut().enumerate() {
            writer.write_episode(&meta, &d.to_episode(c * threads + k))?;
            d.top = None; // the frames are on disk now
            pb.inc(1);
        }
    }
    pb.finish_and_clear();
    let lengths: Vec<usize> = demos.iter().map(|d| d.actions.len()).collect();
    let shares: Vec<f64> = demos
        .iter()
        .map(|d| {
            d.phases.iter().filter(|&&p| p == Phase::Precision).count() as f64
                / d.phases.len() as f64
        })
        .collect();
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let lens_f: Vec<f64> = lengths.iter().map(|&l| l as f64).collect();
    let summary = serde_json::json!({
        "task": args.task.name(), "style": args.style, "heading": args.heading, "episodes": demos.len(), "seed": args.seed,
        "length_mean": mean(&lens_f), "length_min": lengths.iter().min(), "length_max": lengths.iter().max(),
        "success_step_mean": mean(&demos.iter().map(|d| d.success_step as f64).collect::<Vec<_>>()),
        "precision_share_mean": mean(&shares), "attempts": demos.iter().map(|d| d.attempts).sum::<usize>(),
        "human_style": human, "lengths": lengths,
        "benchmark": args.benchmark, "dynamics": args.benchmark.dynamics(),
        "render": args.render.then(|| serde_json::json!({"camera": "top", "width": args.width, "height": args.height, "quality": args.quality})),
    });
    let summary_text = serde_json::to_string_pretty(&summary)?;
    if lerobot {
        let ds = demospeedup_data::read_any(writer.path())?;
        demospeedup_data::lerobot::write_v30(
            &ds,
            &args.out,
            super::export::lerobot_cameras(false, args.vcodec),
        )?;
        write_atomic(&args.out.join("summary.json"), summary_text.as_bytes())?;
    } else {
        write_atomic(&writer.path().join("summary.json"), summary_text.as_bytes())?;
        writer.commit()?;
    }
    println!(
        "record: {} {:?} {} demonstrations, length {:.0} (min {} max {}), precision {:.0} %, {} attempts → {}",
        demos.len(),
        args.style,
        args.task.name(),
        summary["length_mean"].as_f64().unwrap_or(0.0),
        summary["length_min"],
        summary["length_max"],
        100.0 * mean(&shares),
        summary["attempts"],
        args.out.display()
    );
    Ok(())
}

/// "lo,hi" with min ≤ lo ≤ hi.
fn parse_range(flag: &str, text: &str, min: f64) -> Result<(f64, f64)> {
    text.split_once(',')
        .and_then(|(a, b)| Some((a.trim().parse::<f64>().ok()?, b.trim().parse::<f64>().ok()?)))
        .filter(|(a, b)| *a >= min && b >= a)
        .ok_or_else(|| {
            anyhow::anyhow!("{flag}: expected \"lo,hi\" with {min} ≤ lo ≤ hi, found `{text}`")
        })
}
