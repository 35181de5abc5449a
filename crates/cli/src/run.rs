//! The run directory: what each stage writes and the next one reads (DESIGN.md "Run directory").

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use demospeedup_core::{EpisodePlan, Phase, PlanSummary};
use demospeedup_data::write_atomic;
use serde::{de::DeserializeOwned, Deserialize, Serialize};

/// `entropy.json`.
#[derive(Debug, Serialize, Deserialize)]
pub struct EntropyFile {
    pub estimator: String,
    pub bandwidth: f64,
    /// K of the proxy's chunks (for geometric consistency later).
    pub chunk: usize,
    pub samples_per_frame: usize,
    pub episodes: Vec<EpisodeEntropy>,
}

#[derive(Debug, Serialize, Deserialize)]
pub struct EpisodeEntropy {
    pub episode: usize,
    pub entropy: Vec<f64>,
    /// Per frame, the mean std over the N samples of the chunk predicted there (`label` only).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub spread: Vec<f64>,
}

/// `labels.json`.
#[derive(Debug, Serialize, Deserialize)]
pub struct LabelsFile {
    pub rule: String,
    pub outliers: bool,
    pub episodes: Vec<EpisodeLabels>,
}

#[derive(Debug, Serialize, Deserialize)]
pub struct EpisodeLabels {
    pub episode: usize,
    /// 0 = precision, 1 = casual.
    pub labels: Vec<Phase>,
    /// Frames the Isolation Forest replaced.
    pub outliers: Vec<usize>,
    /// HDBSCAN clusters (−1 noise) after the rule's edits.
    pub clusters: Vec<i32>,
}

/// `plan.json`.
#[derive(Debug, Serialize, Deserialize)]
pub struct PlanFile {
    pub r_low: usize,
    pub r_high: usize,
    pub chunk: usize,
    pub proxy_chunk: usize,
    pub suggested_chunk: usize,
    pub walk: String,
    /// `plan --auto`'s candidates and pick (absent when the rates were given).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub auto: Option<crate::cmd::plan::AutoRates>,
    pub summary: PlanTotals,
    pub episodes: Vec<EpisodePlanJson>,
}

#[derive(Debug, Serialize, Deserialize)]
pub struct PlanTotals {
    pub frames: usize,
    pub steps: usize,
    pub speedup: f64,
    pub mean_stride: f64,
    pub precision_share: f64,
}

#[derive(Debug, Serialize, Deserialize)]
pub struct EpisodePlanJson {
    pub episode: usize,
    pub summary: PlanSummary,
    /// Per frame: the K source indices of its target chunk.
    pub indices: Vec<Vec<usize>>,
    /// Per frame: true where the target is padding.
    pub pad: Vec<Vec<bool>>,
}

impl EpisodePlanJson {
    pub fn new(episode: usize, plan: &EpisodePlan, summary: PlanSummary) -> Self {
        let (indices, pad) = (0..plan.frames())
            .map(|t| {
                let (i, p) = plan.chunk_of(t);
                (i.to_vec(), p.to_vec())
            })
            .unzip();
        Self {
            episode,
            summary,
            indices,
            pad,
        }
    }
}

impl EpisodePlanJson {
    /// Back to the core's flat plan (K from plan.json).
    pub fn to_plan(&self, chunk: usize) -> EpisodePlan {
        EpisodePlan {
            chunk,
            indices: self.indices.concat(),
            pad: self.pad.concat(),
        }
    }
}

pub fn read_json<T: DeserializeOwned>(path: &Path) -> Result<T> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text)
        .with_context(|| format!("{}: not the expected JSON", path.display()))
}

pub fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<()> {
    let text = serde_json::to_string(value)?;
    write_atomic(path, text.as_bytes()).map_err(Into::into)
}

/// Writes `config.toml` (how to re-run this stage) under `<run>/config/<stage>.toml`, and the
/// merged view at `<run>/config.toml`.
pub fn write_config<T: Serialize>(run: &Path, stage: &str, config: &T) -> Result<()> {
    let path = run.join("config").join(format!("{stage}.toml"));
    write_atomic(&path, toml::to_string_pretty(config)?.as_bytes())?;
    let mut merged = String::from("# Every stage's settings; each table re-runs one stage.\n");
    let dir = run.join("config");
    let mut entries: Vec<PathBuf> = std::fs::read_dir(&dir)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    entries.sort();
    for p in entries {
        let name = p
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        let body = std::fs::read_to_string(&p)?;
        merged.push_str(&format!("\n[{name}]\n{body}"));
    }
    write_atomic(&run.join("config.toml"), merged.as_bytes()).map_err(Into::into)
}

pub fn require(run: &Path, file: &str, producer: &str) -> Result<PathBuf> {
    let p = run.join(file);
    if !p.is_file() {
        bail!(
            "{}: missing — run `demospeedup {producer}` with this run directory first",
            p.display()
        );
    }
    Ok(p)
}
