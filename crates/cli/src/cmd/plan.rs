use std::path::{Path, PathBuf};

use anyhow::{bail, Result};
use demospeedup_core::awe::{bisect_eta, waypoint_plan, AweConfig};
use demospeedup_core::plan::suggested_chunk;
use demospeedup_core::{Phase, PlanConfig, PlanSummary, Walk};
use demospeedup_data::read_any;
use serde::Serialize;

use crate::run::{
    read_json, require, write_config, write_json, EntropyFile, EpisodeLabels, EpisodePlanJson,
    LabelsFile, PlanFile, PlanTotals,
};

#[derive(clap::Args)]
pub struct Args {
    /// Run directory holding `labels.json` (with `--phases-from`: where labels.json and plan.json
    /// are written).
    #[arg(long)]
    pub run: PathBuf,
    /// Label with a dataset's recorded phases instead of `labels.json` (the phase oracle: what a
    /// perfect labeller would give), into a new or empty run directory; needs `--proxy-chunk`.
    #[arg(long)]
    pub phases_from: Option<PathBuf>,
    /// With `--phases-from`: swap precision and casual (the inverse oracle: the true precision
    /// frames strided by r_high), the premise test's control.
    #[arg(long, requires = "phases_from")]
    pub invert: bool,
    /// AWE* instead of phases (the waypoint baseline): waypoints of `--dataset`'s action
    /// trajectories with a per-frame error budget from this labelled run's entropy.json, η
    /// bisected to `--awe-speedup`; into a new or empty run directory.
    #[arg(long, conflicts_with = "phases_from", requires = "dataset")]
    pub awe: Option<PathBuf>,
    /// With `--awe`: the demonstrations the entropy belongs to.
    #[arg(long, requires = "awe")]
    pub dataset: Option<PathBuf>,
    /// With `--awe`: the speed-up η is bisected to (waypoints = frames / this).
    #[arg(long, default_value_t = 2.0, requires = "awe")]
    pub awe_speedup: f64,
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

/// labels.json from a dataset's recorded phases (swapped with `invert`).
fn recorded_phases(dataset: &Path, invert: bool) -> Result<LabelsFile> {
    let ds = read_any(dataset)?;
    let episodes = ds
        .episodes
        .iter()
        .enumerate()
        .map(|(i, e)| {
            let Some(p) = &e.phases else {
                bail!(
                    "{}: field `phase`: expected recorded phases in episode {i}, found none",
                    e.source.display()
                );
            };
            let labels = p
                .iter()
                .map(|&x| match (x, invert) {
                    (Phase::Precision, true) => Phase::Casual,
                    (Phase::Casual, true) => Phase::Precision,
                    (x, false) => x,
                })
                .collect();
            Ok(EpisodeLabels {
                episode: i,
                labels,
                outliers: Vec::new(),
                clusters: Vec::new(),
            })
        })
        .collect::<Result<_>>()?;
    Ok(LabelsFile {
        rule: if invert {
            "inverse-recorded-phases"
        } else {
            "recorded-phases"
        }
        .into(),
        outliers: false,
        episodes,
    })
}

/// `--phases-from` and `--awe` write a whole run of their own.
fn require_empty(run: &Path, flag: &str) -> Result<()> {
    if std::fs::read_dir(run).is_ok_and(|mut d| d.next().is_some()) {
        bail!(
            "{}: not empty; {flag} writes its own plan.json into a new run directory",
            run.display()
        );
    }
    Ok(())
}

/// `plan --awe LABEL_RUN --dataset D`: AWE*'s waypoints as a plan (`walk = "awe"`).
fn awe(args: &Args, label_run: &Path, dataset: &Path) -> Result<()> {
    require_empty(&args.run, "--awe")?;
    let entropy: EntropyFile = read_json(&require(label_run, "entropy.json", "label")?)?;
    let ds = read_any(dataset)?;
    if ds.episodes.len() != entropy.episodes.len() {
        bail!(
            "{}: {} episodes, but {} has entropy for {}",
            dataset.display(),
            ds.episodes.len(),
            label_run.join("entropy.json").display(),
            entropy.episodes.len()
        );
    }
    let episodes: Vec<(Vec<Vec<f64>>, Vec<f64>)> = ds
        .episodes
        .iter()
        .zip(&entropy.episodes)
        .map(|(e, h)| {
            let x = (0..e.len())
                .map(|t| e.action.row(t).iter().map(|&v| v as f64).collect())
                .collect();
            (x, h.entropy.clone())
        })
        .collect();
    let config = AweConfig::default();
    let (eta, waypoints) = bisect_eta(&episodes, args.awe_speedup, &config)?;
    let frames: usize = episodes.iter().map(|(x, _)| x.len()).sum();
    let steps: usize = waypoints.iter().map(Vec::len).sum();
    let speedup = frames as f64 / steps.max(1) as f64;
    let proxy_chunk = args.options.proxy_chunk.unwrap_or(entropy.chunk);
    let suggested = suggested_chunk(proxy_chunk, speedup);
    let chunk = args.options.chunk.unwrap_or(suggested);
    let plans: Vec<EpisodePlanJson> = waypoints
        .iter()
        .zip(&episodes)
        .enumerate()
        .map(|(i, (w, (x, _)))| {
            let t = x.len();
            let summary = PlanSummary {
                frames: t,
                steps: w.len(),
                speedup: t as f64 / w.len().max(1) as f64,
                mean_stride: t as f64 / w.len().max(1) as f64,
                // AWE* has no phases.
                precision_share: 0.0,
            };
            EpisodePlanJson::new(i, &waypoint_plan(t, w, chunk), summary)
        })
        .collect();
    let file = PlanFile {
        r_low: 0,
        r_high: 0,
        chunk,
        proxy_chunk,
        suggested_chunk: suggested,
        walk: "awe".into(),
        summary: PlanTotals {
            frames,
            steps,
            speedup,
            mean_stride: speedup,
            precision_share: 0.0,
        },
        episodes: plans,
    };
    write_json(&args.run.join("plan.json"), &file)?;
    write_json(
        &args.run.join("awe.json"),
        &serde_json::json!({"eta": eta, "max_gap": config.max_gap, "scale": config.scale, "target_speedup": args.awe_speedup, "waypoints": waypoints}),
    )?;
    #[derive(Serialize)]
    struct Config<'a> {
        awe: &'a Path,
        dataset: &'a Path,
        awe_speedup: f64,
        chunk: usize,
        proxy_chunk: usize,
    }
    write_config(
        &args.run,
        "plan",
        &Config {
            awe: label_run,
            dataset,
            awe_speedup: args.awe_speedup,
            chunk,
            proxy_chunk,
        },
    )?;
    super::record_metrics(
        &args.run,
        "plan",
        serde_json::json!({"speedup": speedup, "eta": eta, "chunk": chunk, "suggested_chunk": suggested, "proxy_chunk": proxy_chunk, "frames": frames, "steps": steps}),
    )?;
    println!(
        "plan: AWE* η {eta:.4} → {steps} waypoints for {frames} frames, speed-up {speedup:.2}×, K = {chunk} (suggested {suggested} from K_proxy {proxy_chunk}) → {}",
        args.run.join("plan.json").display()
    );
    Ok(())
}

pub fn run(args: Args) -> Result<()> {
    if let (Some(l), Some(d)) = (&args.awe, &args.dataset) {
        return awe(&args, l, d);
    }
    let labels: LabelsFile = match &args.phases_from {
        Some(d) => {
            require_empty(&args.run, "--phases-from")?;
            if args.options.proxy_chunk.is_none() {
                bail!("--phases-from: pass --proxy-chunk K (the K a proxy would have; there is no entropy.json to take it from)");
            }
            recorded_phases(d, args.invert)?
        }
        None => read_json(&require(&args.run, "labels.json", "segment")?)?,
    };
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
    if args.phases_from.is_some() {
        write_json(&args.run.join("labels.json"), &labels)?;
    }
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
        phases_from: Option<&'a Path>,
        invert: bool,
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
            phases_from: args.phases_from.as_deref(),
            invert: args.invert,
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
