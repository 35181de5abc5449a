use std::path::PathBuf;

use anyhow::{bail, Result};
use demospeedup_core::{PlanConfig, Walk};
use demospeedup_data::{
    act_hdf5, export::accelerate, lerobot, read_any, EncodeOptions, VideoCodec,
};

use crate::run::{read_json, require, LabelsFile, PlanFile};

#[derive(clap::Args)]
pub struct Args {
    /// Run directory holding `labels.json` and `plan.json`.
    #[arg(long)]
    pub run: PathBuf,
    /// The source dataset (read only).
    #[arg(long)]
    pub dataset: PathBuf,
    /// `act-hdf5` or `lerobot` (v3.0).
    #[arg(long)]
    pub format: String,
    /// Output folder (must not exist).
    #[arg(long)]
    pub out: PathBuf,
    /// LeRobot output: leave camera streams out (a state-only dataset).
    #[arg(long)]
    pub drop_cameras: bool,
    /// LeRobot output: the cameras' codec, `av1` (libsvtav1, LeRobot's default; frames of at
    /// least 64×64) or `h264` (libx264). Either way yuv420p, GOP 2, CRF 30, as LeRobot encodes.
    #[arg(long, default_value = "av1", value_parser = super::parse_vcodec)]
    pub vcodec: VideoCodec,
}

pub fn run(args: Args) -> Result<()> {
    match (args.format.as_str(), args.drop_cameras) {
        ("act-hdf5", true) => bail!(
            "--drop-cameras: only for --format lerobot (act-hdf5 keeps the cameras as image datasets)"
        ),
        ("act-hdf5" | "lerobot", _) => {}
        (o, _) => bail!("--format: expected act-hdf5 or lerobot, found `{o}`"),
    }
    crate::outdir::refuse_sources(&args.out, &[&args.dataset])?;
    let labels: LabelsFile = read_json(&require(&args.run, "labels.json", "segment")?)?;
    let plan: PlanFile = read_json(&require(&args.run, "plan.json", "plan")?)?;
    let walk: Walk = super::parse_kebab(&plan.walk, &super::WALKS).map_err(|e| {
        anyhow::anyhow!(
            "{}: field `walk`: {e}",
            args.run.join("plan.json").display()
        )
    })?;
    let config = PlanConfig {
        r_low: plan.r_low,
        r_high: plan.r_high,
        chunk: plan.chunk,
        walk,
        lead: 0,
    };
    let ds = read_any(&args.dataset)?;
    ds.validate(1)?;
    let phases = labels.phases_of(&ds, &args.run.join("labels.json"))?;
    let (fast, summary) = accelerate(&ds, &phases, &config)?;
    match args.format.as_str() {
        "act-hdf5" => act_hdf5::write(&fast, &args.out)?,
        _ => lerobot::write_v30(
            &fast,
            &args.out,
            lerobot_cameras(args.drop_cameras, args.vcodec),
        )?,
    };
    super::record_metrics(&args.run, "export", serde_json::to_value(summary)?)?;
    println!(
        "export: {} source episodes ({} frames) → {} accelerated episodes ({} frames, every source frame shown) in {}",
        summary.source_episodes,
        summary.source_frames,
        summary.episodes,
        summary.frames,
        args.out.display()
    );
    Ok(())
}

/// The LeRobot writer's camera handling from `--drop-cameras` / `--vcodec`.
pub fn lerobot_cameras(drop: bool, codec: VideoCodec) -> lerobot::Cameras {
    if drop {
        lerobot::Cameras::Drop
    } else {
        lerobot::Cameras::Encode(EncodeOptions {
            codec,
            ..EncodeOptions::default()
        })
    }
}
