use std::path::PathBuf;

use anyhow::Result;
use demospeedup_core::{PlanConfig, Walk};
use serde::Serialize;

use crate::run::{
    read_json, require, write_config, write_json, EntropyFile, EpisodePlanJson, LabelsFile,
    PlanFile, PlanTotals,
};

#[derive(clap::Args)]
pub struct Args {
    /// Run directory holding `labels.json`.
    #[arg(long)]
    pub run: PathBuf,
    #[command(flatten)]
    pub options: Options,
}

/// The plan's settings (also flags of `label`, which ends with this stage).
#[derive(clap::Args, Clone)]
pub struct Options {
    /// Stride in precision phases.
    #[arg(long, default_value_t = 2)]
    pub r_low: usize,
    /// Stride in casual phases.
    #[arg(long, default_value_t = 4)]
    pub r_high: usize,
    /// Target chunk K of the fast policy (default: K_proxy / realised speed-up, geometric consistency).
    #[arg(long)]
    pub chunk: Option<usize>,
    /// K of the proxy (default: the samples' K from entropy.json).
    #[arg(long)]
    pub proxy_chunk: Option<usize>,
    /// `paper` (Algorithm 1), `official-aloha` or `official-bigym` index walks.
    #[arg(long, default_value = "paper", value_parser = |s: &str| super::parse_kebab::<Walk>(s, &super::WALKS))]
    pub walk: Walk,
}

pub fn run(args: Args) -> Result<()> {
    let labels: LabelsFile = read_json(&require(&args.run, "labels.json", "segment")?)?;
    let proxy_chunk = match args.options.proxy_chunk {
        Some(k) => k,
        None => read_json::<EntropyFile>(&require(&args.run, "entropy.json", "entropy")?)?.chunk,
    };
    let phases: Vec<Vec<_>> = labels.episodes.iter().map(|e| e.labels.clone()).collect();
    let probe = PlanConfig {
        r_low: args.options.r_low,
        r_high: args.options.r_high,
        chunk: 3,
        walk: args.options.walk,
    };
    let suggested = crate::stages::fast_chunk(&phases, &probe, proxy_chunk);
    let config = PlanConfig {
        chunk: args.options.chunk.unwrap_or(suggested),
        ..probe
    };
    let plans = crate::stages::plan_all(&phases, &config)?;
    let frames: usize = plans.iter().map(|(_, s)| s.frames).sum();
    let steps: usize = plans.iter().map(|(_, s)| s.steps).sum();
    let stride_w: f64 = plans
        .iter()
        .map(|(_, s)| s.mean_stride * s.frames as f64)
        .sum();
    let prec_w: f64 = plans
        .iter()
        .map(|(_, s)| s.precision_share * s.frames as f64)
        .sum();
    let totals = PlanTotals {
        frames,
        steps,
        speedup: frames as f64 / steps.max(1) as f64,
        mean_stride: stride_w / frames.max(1) as f64,
        precision_share: prec_w / frames.max(1) as f64,
    };
    let walk = super::kebab_name(args.options.walk);
    let file = PlanFile {
        r_low: args.options.r_low,
        r_high: args.options.r_high,
        chunk: config.chunk,
        proxy_chunk,
        suggested_chunk: suggested,
        walk: walk.clone(),
        episodes: labels
            .episodes
            .iter()
            .zip(&plans)
            .map(|(e, (p, s))| EpisodePlanJson::new(e.episode, p, *s))
            .collect(),
        summary: totals,
    };
    write_json(&args.run.join("plan.json"), &file)?;
    #[derive(Serialize)]
    struct Config<'a> {
        r_low: usize,
        r_high: usize,
        chunk: usize,
        proxy_chunk: usize,
        walk: &'a str,
    }
    write_config(
        &args.run,
        "plan",
        &Config {
            r_low: args.options.r_low,
            r_high: args.options.r_high,
            chunk: config.chunk,
            proxy_chunk,
            walk: &walk,
        },
    )?;
    let t = &file.summary;
    super::record_metrics(
        &args.run,
        "plan",
        serde_json::json!({"speedup": t.speedup, "mean_stride": t.mean_stride, "precision_share": t.precision_share, "chunk": config.chunk, "suggested_chunk": suggested, "proxy_chunk": proxy_chunk, "frames": t.frames, "steps": t.steps}),
    )?;
    println!(
        "plan: speed-up {:.2}× ({} source frames in {} steps), mean stride {:.2}, precision {:.1} %, K = {} (suggested {suggested} from K_proxy {proxy_chunk}) → {}",
        t.speedup,
        t.frames,
        t.steps,
        t.mean_stride,
        100.0 * t.precision_share,
        config.chunk,
        args.run.join("plan.json").display()
    );
    Ok(())
}
