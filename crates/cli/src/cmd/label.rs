use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use demospeedup_core::entropy::{dataset_bandwidth, entropy_curve, EntropyConfig};
use demospeedup_core::{Bandwidth, ChunkSamples, Estimator, PrecisionRule};
use demospeedup_data::npy::write_npy;
use demospeedup_data::read_any;
use demospeedup_policy::host::Host;
use demospeedup_policy::model::Model;
use demospeedup_policy::run::{load_model, Which};
use demospeedup_policy::sample::sample_model_episode;
use demospeedup_policy::train::TrainingData;
use serde::Serialize;

use crate::run::{read_json, write_config, write_json, EntropyFile, EpisodeEntropy};
use crate::shard::{Manifest, Part, Shard};

#[derive(clap::Args, Clone)]
pub struct Args {
    /// Run directory of the trained proxy (`demospeedup train`).
    #[arg(long)]
    pub proxy: PathBuf,
    /// Demonstrations to label (default: the proxy's training dataset).
    #[arg(long)]
    pub dataset: Option<PathBuf>,
    /// Samples per frame N (z ~ N(0, I)).
    #[arg(long, default_value_t = 10, value_parser = |s: &str| super::usize_in(s, 1, 1000))]
    pub samples: usize,
    /// A Diffusion Policy proxy: draw its samples with `ddpm`, `ddim:S` or `ddim:S:η`
    /// (`train --sampler`) instead of its own sampler.
    #[arg(long, value_parser = super::sampler)]
    pub sampler: Option<demospeedup_policy::diffusion::Sampler>,
    /// Run directory for entropy.json, labels.json, plan.json and the plots.
    #[arg(long)]
    pub out: PathBuf,
    /// Which proxy weights: `best` (minimum validation loss, as the official code) or `last`.
    #[arg(long, default_value = "best", value_parser = |s: &str| super::parse_kebab::<Which>(s, &["best", "last"]))]
    pub checkpoint: Which,
    /// Frames decoded together (× N samples per forward pass).
    #[arg(long, default_value_t = 32, value_parser = |s: &str| super::usize_in(s, 1, 65536))]
    pub frames_per_batch: usize,
    /// Seed of the latent samples.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Entropy estimator: `relative` (default, chosen by `study labels`: the centred spread in
    /// units of the proxy's predicted speed), `centred` (the previous default), `paper` (the
    /// paper's pooled KDE), `official`, `chunk-spread` or `paper-literal` (`demospeedup entropy
    /// --help`).
    #[arg(long, default_value = "relative", value_parser = |s: &str| super::parse_kebab::<Estimator>(s, &super::ESTIMATORS))]
    pub estimator: Estimator,
    /// Kernel bandwidth h of the KDE estimators (`centred`, `paper`, `paper-literal`) in the
    /// proxy's normalised action units: a number (the paper's is 1), or `scott` (the default) /
    /// `silverman`, computed once over the whole dataset's samples, which are then held in
    /// memory (~T·N·K·A·4 bytes). Ignored by `relative`, `chunk-spread` and `official`.
    #[arg(long, default_value = "scott", allow_hyphen_values = true, value_parser = super::bandwidth_text)]
    pub bandwidth: String,
    /// Action dimensions the entropy sees: `auto` (the default: all but the grippers the
    /// dataset declares, `Dataset::gripper_dims`; chosen by `study labels`, since a gripper's
    /// open/close timing spreads the samples exactly at a grasp), `all` (the paper), or a list
    /// such as `0-5,7-12`. Saved samples keep every dimension.
    #[arg(long, default_value = "auto", value_parser = super::entropy_dims)]
    pub entropy_dims: super::EntropyDims,
    /// Which chunks a frame's entropy pools: `auto` (the default: the chunks predicted at the
    /// last 10 frames with `relative` and `centred`, chosen by `study labels`; all K with the other
    /// estimators), `all` (the K chunks that cover t, the paper's pool) or a window W.
    #[arg(long, default_value = "auto", value_parser = super::pool_chunks)]
    pub pool_chunks: super::PoolChunks,
    /// Also keep the samples as `samples/episode_<i>.npy` ([T, N, K, A]) for `demospeedup entropy`.
    #[arg(long)]
    pub save_samples: bool,
    /// Precision rule: `paper`, `official-aloha` or `official-bigym`.
    #[arg(long, default_value = "paper", value_parser = |s: &str| super::parse_kebab::<PrecisionRule>(s, &super::RULES))]
    pub rule: PrecisionRule,
    /// HDBSCAN min_cluster_size: `auto` (the default: 10 with `relative`, chosen by `study
    /// labels`; the paper's 5 with the other estimators) or a size.
    #[arg(long, default_value = "auto", value_parser = super::min_cluster_size)]
    pub min_cluster_size: super::MinClusterSize,
    /// HDBSCAN min_samples.
    #[arg(long, default_value_t = 5, value_parser = |s: &str| super::usize_in(s, 1, 100000))]
    pub min_samples: usize,
    /// The precision rule's z-entropy cut: `auto` (the default, chosen by `study labels`: with
    /// the `paper` rule the paper's 0 for `relative` and 0.2 for the other estimators; the
    /// official rules' own) or a number (`segment --precision-cut`).
    #[arg(long, default_value = "auto", allow_hyphen_values = true, value_parser = super::precision_cut)]
    pub precision_cut: super::PrecisionCut,
    /// Temporal smoothing of the labels: `auto` (the default: casual gaps of ≤ 10 frames closed
    /// and precision runs of < 30 dropped with `relative`, chosen on the selection seeds;
    /// none with the other estimators), `none` (the paper's labels) or `GAP,MIN`
    /// (`segment --smoothing`).
    #[arg(long, default_value = "auto", value_parser = super::smoothing)]
    pub smoothing: super::SmoothingArg,
    /// The gripper guard (`segment --gripper-guard`): frames from W before each closing of a
    /// gripper to its end labelled precision. `auto` (the default): 30 with `relative` where the
    /// dataset names its grippers, chosen on selection data; off with the other estimators and
    /// on a dataset that does not name them. 0: off, the paper's labels.
    #[arg(long, default_value = "auto", value_parser = super::gripper_guard)]
    pub gripper_guard: super::GripperGuard,
    /// Frames before each precision phase also labelled precision (`segment --anticipate`; 0:
    /// the paper's labels).
    #[arg(long, default_value_t = 0, value_parser = super::anticipate)]
    pub anticipate: usize,
    #[command(flatten)]
    pub plan: super::plan::Options,
    /// Arithmetic of the proxy's forward passes: `f32` (exact, the default) or `bf16` (weights and
    /// activations in bfloat16: several times faster on CPUs with AMX / AVX-512 BF16, samples
    /// rounded to ~3 significant digits — BENCHMARKS.md measures what that does to the labels).
    #[arg(long, default_value = "f32", value_parser = ["f32", "bf16"])]
    pub precision: String,
    /// Choose r_low / r_high (and the precision lead, with a simulator) with `plan --auto` on
    /// the labelled demonstrations (replayed in the simulator when they were recorded by
    /// `demospeedup record`) instead of `--r-low/--r-high`.
    #[arg(long)]
    pub auto_rates: bool,
    /// With `--auto-rates`: `auto` or `casual` (or `replay`, as `casual`) replays each
    /// candidate's targets led by the arm's tracking lag, as `train --lag-lead` trains them
    /// (`plan --lag-lead`).
    #[arg(long, default_value = "off", value_parser = |s: &str| super::parse_kebab::<super::LagLead>(s, &super::LAG_LEADS), requires = "auto_rates")]
    pub lag_lead: super::LagLead,
    /// With `--auto-rates`: the task assets of the simulator.
    #[arg(long, default_value = "third_party/aloha-assets")]
    pub assets: PathBuf,
    /// Device of the proxy: `auto` (CUDA when libtorch sees a GPU, else the CPU), `cpu`, `cuda` or `cuda:N`.
    #[arg(long, default_value = "auto", value_parser = |s: &str| demospeedup_policy::run::parse_device(s))]
    pub device: demospeedup_policy::Device,
    /// Threads for libtorch (default: all cores).
    #[arg(long, value_parser = super::threads)]
    pub threads: Option<i32>,
    #[command(flatten)]
    pub image_load: super::ImageLoad,
    /// Label one shard of whole episodes, balanced by frames: `I/N` (0 ≤ I < N), or `auto/N`
    /// with I from `SLURM_ARRAY_TASK_ID` or `JOB_COMPLETION_INDEX`. Writes
    /// `OUT/shards/I-of-N/`; `--merge` with the same flags then writes the labelling.
    #[arg(long, conflicts_with = "merge")]
    pub shard: Option<String>,
    /// Merge every shard under `OUT/shards/` into entropy.json, labels.json and plan.json,
    /// identical to an unsharded `label` with the same flags.
    #[arg(long)]
    pub merge: bool,
}

impl Args {
    /// `--pool-chunks` resolved for `--estimator` (None: all K chunks).
    pub fn pool_window(&self) -> Option<usize> {
        self.pool_chunks.resolve(self.estimator)
    }
}

/// What every part of a labelling reads: the proxy, the dataset and the resolved settings.
struct Setup {
    proxy: demospeedup_policy::run::LoadedModel,
    dataset: PathBuf,
    ds: demospeedup_data::Dataset,
    rule: Bandwidth,
    k: usize,
    /// The action dimensions the entropy sees (None: all).
    dims: Option<Vec<usize>>,
    /// Whether the dataset says which action dimensions command a gripper.
    grippers: bool,
    /// The gripper guard's window, resolved (0: off).
    guard: usize,
}

impl Setup {
    fn new(args: &Args) -> Result<Self> {
        let mut proxy = load_model(&args.proxy, args.checkpoint, args.device)?;
        if let Some(s) = args.sampler {
            proxy = proxy.with_sampler(s).context("--sampler")?;
        }
        if args.precision == "bf16" {
            if !matches!(proxy.model, Model::Act(_)) {
                bail!(
                    "--precision bf16: for ACT proxies only (this one is `{}`)",
                    proxy.file.family.name()
                );
            }
            proxy.vs.bfloat16();
        }
        let dataset = args
            .dataset
            .clone()
            .unwrap_or_else(|| proxy.file.dataset.clone());
        crate::outdir::prepare(
            &args.out,
            crate::outdir::Kind::Run,
            &[&args.proxy, &dataset],
        )?;
        let ds = read_any(&dataset)
            .with_context(|| format!("the dataset to label ({})", dataset.display()))?;
        ds.validate(1)?;
        let spec = proxy.file.spec;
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
        // An estimator without a kernel needs no dataset-wide pass (nor the samples held for it).
        let rule = if args.estimator.uses_bandwidth() {
            super::parse_bandwidth(&args.bandwidth)?
        } else {
            Bandwidth::Fixed(1.0)
        };
        let k = proxy.file.family.chunk_size();
        let dims = args.entropy_dims.resolve(Some(&ds), ds.action_dim())?;
        let grippers = ds.gripper_dims().is_some();
        // Before any sampling, so a guard the dataset cannot serve writes nothing.
        if let (super::GripperGuard::Frames(w @ 1..), false) = (args.gripper_guard, grippers) {
            bail!(
                "{}: --gripper-guard {w}: {}",
                dataset.display(),
                super::segment::NO_GRIPPER
            );
        }
        let guard = args.gripper_guard.resolve(args.estimator, grippers);
        if guard == 0 && args.gripper_guard.resolve(args.estimator, true) > 0 {
            println!(
                "label: the gripper guard is off: {}: {}",
                dataset.display(),
                super::segment::NO_GRIPPER
            );
        }
        Ok(Self {
            proxy,
            dataset,
            ds,
            rule,
            k,
            dims,
            grippers,
            guard,
        })
    }

    /// The samples as the entropy sees them: only `--entropy-dims`' dimensions.
    fn entropy_view(&self, s: ChunkSamples) -> Result<ChunkSamples> {
        super::entropy_view(s, self.dims.as_deref())
    }

    /// What shards of this labelling must share (`shard` / `episodes` filled per part).
    fn manifest(&self, args: &Args, shard: Shard, episodes: Vec<usize>) -> Result<Manifest> {
        let dir = demospeedup_policy::run::checkpoints(&args.proxy);
        let weights = match args.checkpoint {
            Which::Best => dir.best(),
            Which::Last => dir.last(),
        }
        .join("model.safetensors");
        let bytes =
            std::fs::read(&weights).with_context(|| format!("reading {}", weights.display()))?;
        let data = self.ds.episodes.iter().flat_map(|e| {
            let head = [e.index as u64, e.len() as u64];
            head.into_iter()
                .flat_map(u64::to_le_bytes)
                .chain(e.state.data.iter().flat_map(|v| v.to_le_bytes()))
                .chain(e.action.data.iter().flat_map(|v| v.to_le_bytes()))
        });
        let mut settings = serde_json::json!({
            "samples": args.samples, "checkpoint": super::kebab_name(args.checkpoint),
            "frames_per_batch": args.frames_per_batch, "precision": args.precision,
            "seed": args.seed, "estimator": super::kebab_name(args.estimator),
            "bandwidth": args.bandwidth, "dims": self.dims,
        });
        // Only when set, so shards written before the option still merge.
        if let Some(w) = args.pool_window() {
            settings["pool_chunks"] = w.into();
        }
        if let Some(s) = args.sampler {
            settings["sampler"] = super::sampler_text(s).into();
        }
        let settings = settings.to_string();
        Ok(Manifest {
            shard: shard.index,
            shards: shard.count,
            proxy: crate::shard::fnv(bytes),
            dataset: crate::shard::fnv(data),
            settings: crate::shard::fnv(settings.bytes()),
            device: demospeedup_policy::run::device_name(args.device),
            episodes,
        })
    }
}

/// Sampled episodes: scored at once with a fixed h, held for a dataset-wide one.
#[derive(Default)]
struct Sampled {
    scored: Vec<EpisodeEntropy>,
    held: Vec<(usize, ChunkSamples)>,
    sample_s: f64,
    entropy_s: f64,
    /// The machines that drew the samples (a merge's shards may have run on several): the
    /// same proxy samples other bits on another CPU, so the labels say where they came from.
    hosts: Vec<Host>,
}

impl Sampled {
    fn add_host(&mut self, host: Host) {
        if !self.hosts.contains(&host) {
            self.hosts.push(host);
        }
    }

    fn score(&mut self, args: &Args, s: &ChunkSamples, h: f64, index: usize) -> Result<()> {
        let t1 = Instant::now();
        let config = EntropyConfig {
            pool_chunks: args.pool_window(),
            ..EntropyConfig::new(args.estimator, h)
        };
        let entropy = entropy_curve(s, &config)?;
        self.entropy_s += t1.elapsed().as_secs_f64();
        self.scored.push(EpisodeEntropy {
            episode: index,
            entropy,
            spread: s.frame_spread(),
        });
        Ok(())
    }

    /// With a dataset-wide rule: h from every held sample (in dataset order), then each
    /// episode's curve. Returns h.
    fn resolve(&mut self, args: &Args, rule: Bandwidth) -> Result<f64> {
        match rule {
            Bandwidth::Fixed(h) => Ok(h),
            _ => {
                let held = std::mem::take(&mut self.held);
                let h = dataset_bandwidth(rule, args.estimator, held.iter().map(|(_, s)| s))?;
                for (index, s) in &held {
                    self.score(args, s, h, *index)?;
                }
                Ok(h)
            }
        }
    }
}

pub fn run(args: Args) -> Result<()> {
    if let Some(n) = args.threads {
        demospeedup_policy::set_threads(n);
    }
    let shard = args.shard.as_deref().map(Shard::parse).transpose()?;
    if args.out.join("entropy.json").exists() {
        bail!(
            "{}: already holds a labelling; choose another --out or remove it",
            args.out.display()
        );
    }
    let setup = Setup::new(&args)?;
    if args.merge {
        return merge(&args, setup);
    }
    let lengths: Vec<usize> = setup.ds.episodes.iter().map(|e| e.len()).collect();
    let positions: Vec<usize> = match shard {
        Some(s) => s.positions(&lengths),
        None => (0..lengths.len()).collect(),
    };
    if let Some(s) = shard {
        let dir = s.dir(&args.out);
        if dir.join("part.json").is_file() {
            let part: Part = read_json(&dir.join("part.json"))?;
            let want = setup.manifest(&args, s, part.manifest.episodes.clone())?;
            if part.manifest != want {
                bail!(
                    "{}: shard {}-of-{} was labelled with other settings; remove it to label it again",
                    dir.display(),
                    s.index,
                    s.count
                );
            }
            println!(
                "label: shard {}-of-{} kept from an earlier run ({})",
                s.index,
                s.count,
                dir.display()
            );
            return Ok(());
        }
    }
    // Samples go into the shard's part when the merge needs them (a dataset-wide h), or when
    // asked to keep them; unsharded, into OUT/samples.
    let atomic = shard
        .map(|s| demospeedup_data::AtomicDir::new(&s.dir(&args.out)))
        .transpose()?;
    let keep_samples = match &atomic {
        Some(_) => args.save_samples || !matches!(setup.rule, Bandwidth::Fixed(_)),
        None => args.save_samples,
    };
    let samples_dir = match &atomic {
        Some(a) => a.path().join("samples"),
        None => args.out.join("samples"),
    };
    let data = TrainingData::load(
        &setup.ds,
        &setup.proxy.norm,
        setup.k,
        None,
        args.image_load.options(),
    )?
    .with_history(setup.proxy.file.family.history());
    let frames: usize = positions.iter().map(|&p| lengths[p]).sum();
    let pb = crate::progress::bar(frames as u64, "label");
    let mut sampled = Sampled::default();
    for &i in &positions {
        let ep = &setup.ds.episodes[i];
        let t0 = Instant::now();
        let s = sample_model_episode(
            &setup.proxy.model,
            &data,
            i,
            args.samples,
            args.frames_per_batch,
            args.seed,
        )?;
        sampled.sample_s += t0.elapsed().as_secs_f64();
        if keep_samples {
            write_npy(
                &samples_dir.join(format!("episode_{}.npy", ep.index)),
                &[s.frames(), s.samples(), s.chunk(), s.action_dim()],
                s.as_slice(),
            )?;
        }
        let s = setup.entropy_view(s)?;
        match (setup.rule, &atomic) {
            (Bandwidth::Fixed(h), _) => sampled.score(&args, &s, h, ep.index)?,
            // A shard cannot know a dataset-wide h: the merge scores its saved samples.
            (_, Some(_)) => {}
            (_, None) => sampled.held.push((ep.index, s)),
        }
        pb.inc(ep.len() as u64);
    }
    pb.finish_and_clear();
    if let (Some(s), Some(atomic)) = (shard, atomic) {
        let ids = positions
            .iter()
            .map(|&p| setup.ds.episodes[p].index)
            .collect();
        let part = Part {
            manifest: setup.manifest(&args, s, ids)?,
            episodes: sampled.scored,
            sampling_seconds: sampled.sample_s,
            entropy_seconds: sampled.entropy_s,
            host: Some(Host::current()),
        };
        write_json(&atomic.path().join("part.json"), &part)?;
        let dir = atomic.commit()?;
        println!(
            "label: shard {}-of-{}: {} episodes, {frames} frames in {:.1} s → {} (then `label --merge`)",
            s.index,
            s.count,
            positions.len(),
            sampled.sample_s,
            dir.display()
        );
        return Ok(());
    }
    sampled.add_host(Host::current());
    let h = sampled.resolve(&args, setup.rule)?;
    finish(&args, &setup, h, sampled)
}

/// `--merge`: every shard's part, checked against this merge's own manifest, into the
/// labelling an unsharded `label` writes.
fn merge(args: &Args, setup: Setup) -> Result<()> {
    // The shard count comes from the parts; proxy, dataset and settings must match what this
    // merge would have labelled.
    let expect = setup.manifest(args, Shard { index: 0, count: 1 }, Vec::new())?;
    let parts = crate::shard::read_parts(&args.out, &expect)?;
    let mut sampled = Sampled::default();
    let mut by_id = std::collections::HashMap::new();
    let mut sample_files = std::collections::HashMap::new();
    for (dir, part) in parts {
        sampled.sample_s += part.sampling_seconds;
        sampled.entropy_s += part.entropy_seconds;
        if let Some(h) = part.host {
            sampled.add_host(h);
        }
        for id in &part.manifest.episodes {
            if sample_files
                .insert(*id, dir.join("samples").join(format!("episode_{id}.npy")))
                .is_some()
            {
                bail!("{}: episode {id} is in two shards", dir.display());
            }
        }
        for e in part.episodes {
            by_id.insert(e.episode, e);
        }
    }
    for e in &setup.ds.episodes {
        let Some(file) = sample_files.get(&e.index) else {
            bail!(
                "{}: no shard labelled episode {}",
                crate::shard::shards_dir(&args.out).display(),
                e.index
            );
        };
        if args.save_samples {
            let to = args
                .out
                .join("samples")
                .join(format!("episode_{}.npy", e.index));
            std::fs::create_dir_all(to.parent().unwrap_or(&args.out))?;
            std::fs::copy(file, &to)
                .with_context(|| format!("{} → {}", file.display(), to.display()))?;
        }
        match setup.rule {
            Bandwidth::Fixed(_) => {
                let got = by_id.remove(&e.index).with_context(|| {
                    format!("{}: no entropy for episode {}", file.display(), e.index)
                })?;
                sampled.scored.push(got);
            }
            _ => sampled.held.push((
                e.index,
                setup.entropy_view(super::entropy::load_samples(file, None)?)?,
            )),
        }
    }
    if sample_files.len() != setup.ds.episodes.len() {
        bail!(
            "{}: the shards hold {} episodes, the dataset {}",
            crate::shard::shards_dir(&args.out).display(),
            sample_files.len(),
            setup.ds.episodes.len()
        );
    }
    let h = sampled.resolve(args, setup.rule)?;
    finish(args, &setup, h, sampled)
}

/// entropy.json, config, metrics, then `segment` and `plan` on the run folder.
fn finish(args: &Args, setup: &Setup, h: f64, sampled: Sampled) -> Result<()> {
    let (dataset, ds, rule, k) = (&setup.dataset, &setup.ds, setup.rule, setup.k);
    let (sample_s, entropy_s) = (sampled.sample_s, sampled.entropy_s);
    let estimator = super::kebab_name(args.estimator);
    write_json(
        &args.out.join("entropy.json"),
        &EntropyFile {
            estimator: estimator.clone(),
            bandwidth: h,
            chunk: k,
            samples_per_frame: args.samples,
            dims: setup.dims.clone(),
            episodes: sampled.scored,
        },
    )?;
    write_config(
        &args.out,
        "label",
        &LabelToml::new(args, dataset, &estimator, h, rule, setup.dims.as_deref()),
    )?;
    let frames = ds.total_frames();
    let mut metrics = serde_json::json!({
        "episodes": ds.episodes.len(), "frames": frames, "N": args.samples, "K": k,
        "precision": args.precision,
        // The entropy's units: the proxy's normalised actions.
        "proxy_policy": setup.proxy.file.family.name(),
        "action_units": super::kebab_name(setup.proxy.norm.action_norm),
        "sampling_seconds": sample_s, "entropy_seconds": entropy_s,
        "frames_per_second": frames as f64 / (sample_s + entropy_s).max(1e-9),
        "sample_chunks_per_second": (frames * args.samples) as f64 / sample_s.max(1e-9),
        "sampling_hosts": sampled.hosts,
    });
    // A Diffusion Policy proxy's sampler (its own, or --sampler's); ACT's metrics as before.
    if let demospeedup_policy::run::FamilyConfig::Diffusion(c) = &setup.proxy.file.family {
        metrics["sampler"] = super::sampler_text(c.sampler).into();
    }
    super::record_metrics(&args.out, "label", metrics)?;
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
        min_cluster_size: args.min_cluster_size.resolve(args.estimator),
        min_samples: args.min_samples,
        seed: args.seed,
        anticipate: args.anticipate,
        cut: args.precision_cut.resolve(args.rule, args.estimator),
        smoothing: args.smoothing.resolve(args.estimator).into(),
        truth: has_truth.then(|| dataset.clone()),
        gripper_guard: setup.guard,
        dataset: setup.grippers.then(|| dataset.clone()),
    })?;
    super::plan::run(super::plan::Args {
        auto: args.auto_rates,
        dataset: args.auto_rates.then(|| dataset.clone()),
        lag_lead: args.lag_lead,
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
    /// `--entropy-dims` as given, and the dimensions it resolved to (absent: all).
    entropy_dims: &'a super::EntropyDims,
    #[serde(skip_serializing_if = "Option::is_none")]
    dims: Option<&'a [usize]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pool_chunks: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    sampler: Option<String>,
}

impl<'a> LabelToml<'a> {
    fn new(
        a: &'a Args,
        dataset: &'a Path,
        estimator: &'a str,
        h: f64,
        rule: Bandwidth,
        dims: Option<&'a [usize]>,
    ) -> Self {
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
            entropy_dims: &a.entropy_dims,
            dims,
            pool_chunks: a.pool_window(),
            sampler: a.sampler.map(super::sampler_text),
        }
    }
}
