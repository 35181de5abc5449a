use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use demospeedup_core::entropy::dataset_bandwidth;
use demospeedup_core::{episode_entropy, Bandwidth, ChunkSamples, Estimator, PrecisionRule};
use demospeedup_data::npy::write_npy;
use demospeedup_data::read_any;
use demospeedup_policy::run::{load, Which};
use demospeedup_policy::sample::sample_episode;
use demospeedup_policy::train::TrainingData;
use serde::Serialize;

use crate::run::{write_config, write_json, EntropyFile, EpisodeEntropy};

#[derive(clap::Args, Clone)]
pub struct Args {
    /// Run directory of the trained proxy (`demospeedup train`).
    #[arg(long)]
    pub proxy: PathBuf,
    /// Demonstrations to label (default: the proxy's training dataset).
    #[arg(long)]
    pub dataset: Option<PathBuf>,
    /// Samples per frame N (z ~ N(0, I)).
    #[arg(long, default_value_t = 10)]
    pub samples: usize,
    /// Run directory for entropy.json, labels.json, plan.json and the plots.
    #[arg(long)]
    pub out: PathBuf,
    /// Which proxy weights: `best` (minimum validation loss, as the official code) or `last`.
    #[arg(long, default_value = "best", value_parser = |s: &str| super::parse_kebab::<Which>(s, &["best", "last"]))]
    pub checkpoint: Which,
    /// Frames decoded together (× N samples per forward pass).
    #[arg(long, default_value_t = 32)]
    pub frames_per_batch: usize,
    /// Seed of the latent samples.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Entropy estimator: `centred` (default, chosen by `study labels`), `paper` (the paper's
    /// pooled KDE), `official`, `chunk-spread` or `paper-literal` (`demospeedup entropy --help`).
    #[arg(long, default_value = "centred", value_parser = |s: &str| super::parse_kebab::<Estimator>(s, &super::ESTIMATORS))]
    pub estimator: Estimator,
    /// Kernel bandwidth h in the proxy's normalised action units: a number (the paper's is 1),
    /// or `scott` (the default) / `silverman`, computed once over the whole dataset's samples,
    /// which are then held in memory (~T·N·K·A·4 bytes).
    #[arg(long, default_value = "scott")]
    pub bandwidth: String,
    /// Also keep the samples as `samples/episode_<i>.npy` ([T, N, K, A]) for `demospeedup entropy`.
    #[arg(long)]
    pub save_samples: bool,
    /// Precision rule: `paper`, `official-aloha` or `official-bigym`.
    #[arg(long, default_value = "paper", value_parser = |s: &str| super::parse_kebab::<PrecisionRule>(s, &super::RULES))]
    pub rule: PrecisionRule,
    /// HDBSCAN min_cluster_size.
    #[arg(long, default_value_t = 5)]
    pub min_cluster_size: usize,
    /// HDBSCAN min_samples.
    #[arg(long, default_value_t = 5)]
    pub min_samples: usize,
    #[command(flatten)]
    pub plan: super::plan::Options,
    /// Arithmetic of the proxy's forward passes: `f32` (exact, the default) or `bf16` (weights and
    /// activations in bfloat16: several times faster on CPUs with AMX / AVX-512 BF16, samples
    /// rounded to ~3 significant digits — BENCHMARKS.md measures what that does to the labels).
    #[arg(long, default_value = "f32", value_parser = ["f32", "bf16"])]
    pub precision: String,
    /// Choose r_low / r_high with `plan --auto` on the labelled demonstrations (replayed in the
    /// simulator when they were recorded by `demospeedup record`) instead of `--r-low/--r-high`.
    #[arg(long)]
    pub auto_rates: bool,
    /// With `--auto-rates`: the task assets of the simulator.
    #[arg(long, default_value = "third_party/aloha-assets")]
    pub assets: PathBuf,
    /// Threads for libtorch (default: all cores).
    #[arg(long, value_parser = super::threads)]
    pub threads: Option<i32>,
}

pub fn run(args: Args) -> Result<()> {
    if let Some(n) = args.threads {
        tch::set_num_threads(n);
    }
    if args.out.join("entropy.json").exists() {
        bail!(
            "{}: already holds a labelling; choose another --out or remove it",
            args.out.display()
        );
    }
    let mut proxy = load(&args.proxy, args.checkpoint)?;
    if args.precision == "bf16" {
        proxy.vs.bfloat16();
    }
    let dataset = args
        .dataset
        .clone()
        .unwrap_or_else(|| proxy.file.dataset.clone());
    let ds = read_any(&dataset)
        .with_context(|| format!("the dataset to label ({})", dataset.display()))?;
    ds.validate(1)?;
    let spec = proxy.act.spec();
    if (ds.state_dim(), ds.action_dim()) != (spec.state_dim, spec.action_dim) {
        bail!(
            "{}: state/action widths {} / {} differ from the proxy's {} / {} ({})",
            dataset.display(),
            ds.state_dim(),
            ds.action_dim(),
            spec.state_dim,
            spec.action_dim,
            args.proxy.display()
        );
    }
    let rule = super::parse_bandwidth(&args.bandwidth)?;
    let k = proxy.act.config().chunk_size;
    let data = TrainingData::new(&ds, &proxy.norm, k, None)?;
    std::fs::create_dir_all(&args.out)?;
    let pb = crate::progress::bar(ds.total_frames() as u64, "label");
    let (mut sample_s, mut entropy_s) = (0.0, 0.0);
    let mut episodes = Vec::with_capacity(ds.episodes.len());
    // A fixed h scores each episode as it is sampled; a dataset-wide one needs every sample
    // first.
    let mut held = Vec::new();
    let mut score = |s: &ChunkSamples, h: f64, index: usize| -> Result<()> {
        let t1 = Instant::now();
        let entropy = episode_entropy(s, args.estimator, h)?;
        entropy_s += t1.elapsed().as_secs_f64();
        episodes.push(EpisodeEntropy {
            episode: index,
            entropy,
            spread: s.frame_spread(),
        });
        Ok(())
    };
    for (i, ep) in ds.episodes.iter().enumerate() {
        let t0 = Instant::now();
        let s = sample_episode(
            &proxy.act,
            &data,
            i,
            args.samples,
            args.frames_per_batch,
            args.seed,
        )?;
        sample_s += t0.elapsed().as_secs_f64();
        if args.save_samples {
            write_npy(
                &args
                    .out
                    .join("samples")
                    .join(format!("episode_{}.npy", ep.index)),
                &[s.frames(), s.samples(), s.chunk(), s.action_dim()],
                s.as_slice(),
            )?;
        }
        match rule {
            Bandwidth::Fixed(h) => score(&s, h, ep.index)?,
            _ => held.push((ep.index, s)),
        }
        pb.inc(ep.len() as u64);
    }
    pb.finish_and_clear();
    let h = match rule {
        Bandwidth::Fixed(h) => h,
        _ => {
            let h = dataset_bandwidth(rule, args.estimator, held.iter().map(|(_, s)| s))?;
            for (index, s) in &held {
                score(s, h, *index)?;
            }
            h
        }
    };
    let estimator = super::kebab_name(args.estimator);
    write_json(
        &args.out.join("entropy.json"),
        &EntropyFile {
            estimator: estimator.clone(),
            bandwidth: h,
            chunk: k,
            samples_per_frame: args.samples,
            episodes,
        },
    )?;
    write_config(
        &args.out,
        "label",
        &LabelToml::new(&args, &dataset, &estimator, h, rule),
    )?;
    let frames = ds.total_frames();
    super::record_metrics(
        &args.out,
        "label",
        serde_json::json!({
            "episodes": ds.episodes.len(), "frames": frames, "N": args.samples, "K": k,
            "precision": args.precision,
            "sampling_seconds": sample_s, "entropy_seconds": entropy_s,
            "frames_per_second": frames as f64 / (sample_s + entropy_s).max(1e-9),
            "sample_chunks_per_second": (frames * args.samples) as f64 / sample_s.max(1e-9),
        }),
    )?;
    println!(
        "label: {} episodes, {frames} frames × N = {} samples of K = {k} from {} in {sample_s:.1} s, entropy ({estimator}, h = {}) in {entropy_s:.1} s",
        ds.episodes.len(),
        args.samples,
        args.proxy.display(),
        h
    );
    let has_truth = ds.episodes.iter().all(|e| e.phases.is_some());
    super::segment::run(super::segment::Args {
        run: args.out.clone(),
        rule: args.rule,
        outliers: "auto".into(),
        contamination: 0.1,
        trees: 100,
        min_cluster_size: args.min_cluster_size,
        min_samples: args.min_samples,
        seed: args.seed,
        truth: has_truth.then(|| dataset.clone()),
    })?;
    super::plan::run(super::plan::Args {
        auto: args.auto_rates,
        dataset: args.auto_rates.then(|| dataset.clone()),
        assets: args.assets.clone(),
        ..super::plan::Args::for_run(args.out.clone(), args.plan.clone())
    })
}

#[derive(Serialize)]
struct LabelToml<'a> {
    proxy: &'a Path,
    dataset: &'a Path,
    samples: usize,
    checkpoint: String,
    frames_per_batch: usize,
    precision: &'a str,
    seed: u64,
    estimator: &'a str,
    bandwidth: f64,
    /// `scott` / `silverman` when h was computed from the samples.
    #[serde(skip_serializing_if = "Option::is_none")]
    bandwidth_rule: Option<&'a str>,
}

impl<'a> LabelToml<'a> {
    fn new(a: &'a Args, dataset: &'a Path, estimator: &'a str, h: f64, rule: Bandwidth) -> Self {
        Self {
            proxy: &a.proxy,
            dataset,
            samples: a.samples,
            checkpoint: super::kebab_name(a.checkpoint),
            frames_per_batch: a.frames_per_batch,
            precision: &a.precision,
            seed: a.seed,
            estimator,
            bandwidth: h,
            bandwidth_rule: (!matches!(rule, Bandwidth::Fixed(_))).then_some(a.bandwidth.as_str()),
        }
    }
}
