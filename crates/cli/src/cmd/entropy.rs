use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use demospeedup_core::entropy::{dataset_bandwidth, entropy_curve, EntropyConfig};
use demospeedup_core::{Bandwidth, ChunkSamples, Estimator};
use demospeedup_data::npy::read_npy;
use serde::Serialize;

use crate::run::{write_config, write_json, EntropyFile, EpisodeEntropy};

#[derive(clap::Args)]
pub struct Args {
    /// Folder of `episode_<i>.npy`, float32 [T, N, K, A] in normalised action units.
    #[arg(long)]
    pub samples: PathBuf,
    /// Run directory to write `entropy.json` into.
    #[arg(long)]
    pub out: PathBuf,
    /// `paper` (normalised KDE, resubstitution entropy), `official` (the released code),
    /// `centred` (the KDE of each chunk's samples centred on their mean), `chunk-spread` (the
    /// Gaussian entropy of the chunk predicted at t alone), `relative` (the centred spread in
    /// units of the proxy's predicted speed: steps of timing) or `paper-literal` (Eq. 2 as
    /// printed; inverted, for experiments).
    #[arg(long, default_value = "paper", value_parser = |s: &str| super::parse_kebab::<Estimator>(s, &super::ESTIMATORS))]
    pub estimator: Estimator,
    /// Kernel bandwidth h: a number, or `scott` / `silverman` (computed once for the dataset).
    #[arg(long, default_value = "1.0", allow_hyphen_values = true, value_parser = super::bandwidth_text)]
    pub bandwidth: String,
    /// Action dimensions the entropy sees: `all` (the default) or a list such as `0-5,7-12`
    /// (what `label --entropy-dims auto` resolved to is in its entropy.json, `dims`).
    #[arg(long, default_value = "all", value_parser = super::entropy_dims)]
    pub entropy_dims: super::EntropyDims,
    /// Pool only the chunks predicted at the last W frames (default: all K that cover t).
    #[arg(long, value_parser = |s: &str| super::usize_in(s, 1, 1000))]
    pub pool_chunks: Option<usize>,
}

/// `episode_<i>.npy` files by ascending i.
pub fn sample_files(dir: &Path) -> Result<Vec<(usize, PathBuf)>> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).with_context(|| format!("reading {}", dir.display()))? {
        let p = e?.path();
        let name = p
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        if let Some(i) = name
            .strip_prefix("episode_")
            .and_then(|r| r.strip_suffix(".npy"))
            .and_then(|n| n.parse().ok())
        {
            out.push((i, p));
        }
    }
    out.sort();
    if out.is_empty() {
        bail!("{}: no episode_<i>.npy files", dir.display());
    }
    // `episode_1.npy` and `episode_01.npy` would both be episode 1.
    if let Some(w) = out.windows(2).find(|w| w[0].0 == w[1].0) {
        bail!(
            "{}: episode {} twice ({} and {}); keep one",
            dir.display(),
            w[0].0,
            w[0].1.display(),
            w[1].1.display()
        );
    }
    Ok(out)
}

/// One `episode_<i>.npy` as samples, its (N, K, A) checked against `expect`.
pub fn load_samples(path: &Path, expect: Option<(usize, usize, usize)>) -> Result<ChunkSamples> {
    let arr = read_npy(path)?;
    let [t, n, k, a] = arr.shape[..] else {
        bail!(
            "{}: field `shape`: expected 4 dimensions [T, N, K, A], found {:?}",
            path.display(),
            arr.shape
        );
    };
    if let Some(e) = expect {
        if (n, k, a) != e {
            bail!(
                "{}: field `shape`: expected [T, {}, {}, {}] (as the first episode), found {:?}",
                path.display(),
                e.0,
                e.1,
                e.2,
                arr.shape
            );
        }
    }
    ChunkSamples::new(arr.data, t, n, k, a).with_context(|| path.display().to_string())
}

pub fn run(args: Args) -> Result<()> {
    crate::outdir::prepare(&args.out, crate::outdir::Kind::Run, &[&args.samples])?;
    let files = sample_files(&args.samples)?;
    let rule = super::parse_bandwidth(&args.bandwidth)?;
    let first = load_samples(&files[0].1, None)?;
    let shape = (first.samples(), first.chunk(), first.action_dim());
    let dims = args.entropy_dims.resolve(None, shape.2)?;
    let view = |s| super::entropy_view(s, dims.as_deref());
    let load = |p: &Path| load_samples(p, Some(shape)).and_then(view);
    let first = view(first)?;
    let h = match rule {
        Bandwidth::Fixed(h) => h,
        _ => {
            // A data-adaptive bandwidth is computed once over every episode: a first pass that
            // streams the files one at a time.
            let mut failure = None;
            let stream = files.iter().map_while(|(_, p)| match load(p) {
                Ok(s) => Some(s),
                Err(e) => {
                    failure = Some(e);
                    None
                }
            });
            let h = dataset_bandwidth(rule, args.estimator, stream);
            if let Some(e) = failure {
                return Err(e);
            }
            h?
        }
    };
    let pb = crate::progress::bar(files.len() as u64, "entropy");
    let mut episodes = Vec::with_capacity(files.len());
    let mut cached = Some(first);
    for (i, p) in &files {
        let s = match cached.take() {
            Some(s) => s,
            None => load(p)?,
        };
        let config = EntropyConfig {
            pool_chunks: args.pool_chunks,
            ..EntropyConfig::new(args.estimator, h)
        };
        let entropy = entropy_curve(&s, &config).with_context(|| p.display().to_string())?;
        episodes.push(EpisodeEntropy {
            episode: *i,
            entropy,
            spread: s.frame_spread(),
        });
        pb.inc(1);
    }
    pb.finish_and_clear();
    let name = super::kebab_name(args.estimator);
    let file = EntropyFile {
        estimator: name.clone(),
        bandwidth: h,
        chunk: shape.1,
        samples_per_frame: shape.0,
        dims: dims.clone(),
        episodes,
    };
    crate::run::clear_after(&args.out, crate::run::Stage::Entropy)?;
    write_json(&args.out.join("entropy.json"), &file)?;
    #[derive(Serialize)]
    struct Config<'a> {
        samples: &'a Path,
        estimator: &'a str,
        bandwidth: &'a str,
        resolved_bandwidth: f64,
        #[serde(skip_serializing_if = "Option::is_none")]
        pool_chunks: Option<usize>,
        #[serde(skip_serializing_if = "Option::is_none")]
        dims: Option<&'a [usize]>,
    }
    write_config(
        &args.out,
        "entropy",
        &Config {
            samples: &args.samples,
            estimator: &name,
            bandwidth: &args.bandwidth,
            resolved_bandwidth: h,
            pool_chunks: args.pool_chunks,
            dims: dims.as_deref(),
        },
    )?;
    let frames: usize = file.episodes.iter().map(|e| e.entropy.len()).sum();
    super::record_metrics(
        &args.out,
        "entropy",
        serde_json::json!({"episodes": file.episodes.len(), "frames": frames, "estimator": name, "bandwidth": h, "N": shape.0, "K": shape.1, "A": shape.2}),
    )?;
    println!(
        "entropy: {} episodes, {frames} frames (N = {}, K = {}, A = {}, {name}, h = {h:.4}) → {}",
        file.episodes.len(),
        shape.0,
        shape.1,
        shape.2,
        args.out.join("entropy.json").display()
    );
    Ok(())
}
