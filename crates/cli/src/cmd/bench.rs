use std::path::PathBuf;
use std::time::Instant;

use anyhow::Result;
use demospeedup_core::{episode_entropy, Estimator, PlanConfig, SegmentConfig, Walk};

use crate::synthetic;

#[derive(clap::Args)]
pub struct Args {
    /// Episodes.
    #[arg(long, default_value_t = 50)]
    pub episodes: usize,
    /// Frames per episode.
    #[arg(long, default_value_t = 500)]
    pub frames: usize,
    /// Samples per frame N.
    #[arg(long, default_value_t = 10)]
    pub samples: usize,
    /// Chunk K.
    #[arg(long, default_value_t = 50)]
    pub chunk: usize,
    /// Action dims A.
    #[arg(long, default_value_t = 14)]
    pub dims: usize,
    /// Estimator.
    #[arg(long, default_value = "paper")]
    pub estimator: String,
    /// Also write the timings as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

/// Times entropy + segment + plan; generating the synthetic samples is excluded (they are made
/// one episode at a time, so the 3.5 GB of a 50 × 500 × 10 × 50 × 14 run never sit in memory).
pub fn run(args: Args) -> Result<()> {
    let estimator = match args.estimator.as_str() {
        "official" => Estimator::Official,
        _ => Estimator::Paper,
    };
    let ds = synthetic::dataset(args.episodes, args.frames, args.dims, 7);
    let pb = crate::progress::bar(args.episodes as u64, "entropy");
    let mut t_entropy = 0.0;
    let mut curves = Vec::with_capacity(args.episodes);
    for (i, ep) in ds.episodes.iter().enumerate() {
        let s = synthetic::samples(
            &ep.action,
            ep.phases.as_deref().unwrap_or_default(),
            args.samples,
            args.chunk,
            100 + i as u64,
        )?;
        let t0 = Instant::now();
        curves.push(episode_entropy(&s, estimator, 1.0)?);
        t_entropy += t0.elapsed().as_secs_f64();
        pb.inc(1);
    }
    pb.finish_and_clear();
    let t0 = Instant::now();
    let segs = crate::stages::segment_all(&curves, &SegmentConfig::default())?;
    let t_segment = t0.elapsed().as_secs_f64();
    let labels: Vec<_> = segs.into_iter().map(|s| s.labels).collect();
    let t0 = Instant::now();
    let cfg = PlanConfig {
        r_low: 2,
        r_high: 4,
        chunk: crate::stages::fast_chunk(
            &labels,
            &PlanConfig {
                r_low: 2,
                r_high: 4,
                chunk: 3,
                walk: Walk::Paper,
                lead: 0,
            },
            args.chunk,
        ),
        walk: Walk::Paper,
        lead: 0,
    };
    let plans = crate::stages::plan_all(&labels, &cfg)?;
    let t_plan = t0.elapsed().as_secs_f64();
    let f1: f64 = labels
        .iter()
        .zip(&ds.episodes)
        .map(|(l, e)| crate::stages::precision_f1(l, e.phases.as_deref().unwrap_or_default()))
        .sum::<f64>()
        / labels.len().max(1) as f64;
    let total = t_entropy + t_segment + t_plan;
    let threads = rayon::current_num_threads();
    println!(
        "bench: {} episodes × {} frames, N = {}, K = {}, A = {}, {} estimator, {threads} threads",
        args.episodes, args.frames, args.samples, args.chunk, args.dims, args.estimator
    );
    println!("  entropy  {t_entropy:8.3} s");
    println!("  segment  {t_segment:8.3} s  (isolation forest + HDBSCAN)");
    println!(
        "  plan     {t_plan:8.3} s  (K = {}, {} frames planned)",
        cfg.chunk,
        plans.iter().map(|(p, _)| p.frames()).sum::<usize>()
    );
    println!("  total    {total:8.3} s   (precision F1 vs planted phases {f1:.3})");
    if let Some(p) = args.json {
        crate::run::write_json(
            &p,
            &serde_json::json!({"episodes": args.episodes, "frames": args.frames, "N": args.samples, "K": args.chunk, "A": args.dims, "threads": threads, "entropy_s": t_entropy, "segment_s": t_segment, "plan_s": t_plan, "total_s": total, "precision_f1": f1}),
        )?;
    }
    Ok(())
}
