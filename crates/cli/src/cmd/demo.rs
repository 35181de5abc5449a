use std::path::PathBuf;

use anyhow::{bail, Result};
use demospeedup_core::PrecisionRule;
use demospeedup_data::{act_hdf5, npy::write_npy};

use crate::synthetic;

#[derive(clap::Args)]
pub struct Args {
    /// Run directory (created; must not hold an earlier demo).
    #[arg(long, default_value = "runs/demo")]
    pub out: PathBuf,
    /// Episodes to generate.
    #[arg(long, default_value_t = 10, value_parser = |s: &str| super::usize_in(s, 1, 10_000))]
    pub episodes: usize,
    /// Frames per episode.
    #[arg(long, default_value_t = 400, value_parser = |s: &str| super::usize_in(s, 10, 100_000))]
    pub frames: usize,
    /// Proxy samples per frame N.
    #[arg(long, default_value_t = 10, value_parser = |s: &str| super::usize_in(s, 1, 1000))]
    pub samples: usize,
    /// Proxy chunk K.
    #[arg(long, default_value_t = 50, value_parser = |s: &str| super::usize_in(s, 1, 1000))]
    pub chunk: usize,
    /// Seed of everything generated.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

/// Until the simulator and the ACT proxy land, the main job runs the existing pipeline on a
/// generated dataset with known phases and proxy samples whose spread follows those phases.
pub fn run(args: Args) -> Result<()> {
    if args.out.join("entropy.json").exists() {
        bail!(
            "{}: already holds a run; choose another --out or remove it",
            args.out.display()
        );
    }
    crate::outdir::prepare(&args.out, crate::outdir::Kind::Run, &[])?;
    let ds = synthetic::dataset(args.episodes, args.frames, 14, args.seed);
    let data_dir = args.out.join("dataset");
    if !data_dir.exists() {
        act_hdf5::write(&ds, &data_dir)?;
    }
    let samples_dir = args.out.join("samples");
    let pb = crate::progress::bar(ds.episodes.len() as u64, "samples");
    for (i, ep) in ds.episodes.iter().enumerate() {
        let phases = ep.phases.as_deref().unwrap_or_default();
        let s = synthetic::samples(
            &ep.action,
            phases,
            args.samples,
            args.chunk,
            args.seed.wrapping_add(1000 + i as u64),
        )?;
        write_npy(
            &samples_dir.join(format!("episode_{i}.npy")),
            &[s.frames(), s.samples(), s.chunk(), s.action_dim()],
            s.as_slice(),
        )?;
        pb.inc(1);
    }
    pb.finish_and_clear();
    println!("demo: {} episodes × {} frames written to {} (ground-truth phases inside), proxy samples N = {}, K = {} in {}", args.episodes, args.frames, data_dir.display(), args.samples, args.chunk, samples_dir.display());
    super::entropy::run(super::entropy::Args {
        samples: samples_dir,
        out: args.out.clone(),
        estimator: demospeedup_core::Estimator::Paper,
        bandwidth: "1.0".into(),
        pool_chunks: None,
        entropy_dims: super::EntropyDims::All,
    })?;
    super::segment::run(super::segment::Args {
        run: args.out.clone(),
        rule: PrecisionRule::Paper,
        outliers: "auto".into(),
        contamination: 0.1,
        trees: 100,
        min_cluster_size: 5,
        min_samples: 5,
        seed: args.seed,
        anticipate: 0,
        cut: None,
        smoothing: super::SmoothingArg::Off,
        truth: Some(data_dir.clone()),
        gripper_guard: 0,
        dataset: None,
    })?;
    super::plan::run(super::plan::Args::for_run(
        args.out.clone(),
        super::plan::Options {
            r_low: 2,
            r_high: 4,
            chunk: None,
            proxy_chunk: None,
            walk: demospeedup_core::Walk::Paper,
            lead: 0,
        },
    ))?;
    let fast = args.out.join("accelerated");
    if fast.exists() {
        std::fs::remove_dir_all(&fast)?;
    }
    super::export::run(super::export::Args {
        run: args.out.clone(),
        dataset: data_dir,
        format: "act-hdf5".into(),
        out: fast,
        drop_cameras: false,
        vcodec: demospeedup_data::VideoCodec::Av1,
    })?;
    println!(
        "demo: done — plots in {}, metrics in {}",
        args.out.join("plots").display(),
        args.out.join("metrics.json").display()
    );
    Ok(())
}
