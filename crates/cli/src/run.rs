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
    /// The action dimensions the entropy saw (absent: all of them).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dims: Option<Vec<usize>>,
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

impl LabelsFile {
    /// The labels of `ds`'s episodes, in its order, matched by episode id (`file` names this
    /// labels.json in errors).
    pub fn phases_of(
        &self,
        ds: &demospeedup_data::Dataset,
        file: &Path,
    ) -> Result<Vec<Vec<Phase>>> {
        Ok(match_episodes(ds, &self.episodes, |e| e.episode, file)?
            .into_iter()
            .map(|e| e.labels.clone())
            .collect())
    }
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
    /// Frames before each precision phase also walked at r_low (`plan --lead`; absent: 0).
    #[serde(default, skip_serializing_if = "demospeedup_core::is_default")]
    pub lead: usize,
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

/// The first line of a run folder's merged `config.toml`.
pub const CONFIG_HEADER: &str = "# Every stage's settings; each table re-runs one stage.";

/// Writes `config.toml` (how to re-run this stage) under `<run>/config/<stage>.toml`, and the
/// merged view at `<run>/config.toml`.
pub fn write_config<T: Serialize>(run: &Path, stage: &str, config: &T) -> Result<()> {
    let path = run.join("config").join(format!("{stage}.toml"));
    write_atomic(&path, toml::to_string_pretty(config)?.as_bytes())?;
    let mut merged = format!("{CONFIG_HEADER}\n");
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

/// The stages that write into one run folder, in order. Re-running one makes every later stage's
/// files stale, so they are removed before it writes (a folder never mixes two labellings).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Stage {
    Entropy,
    Segment,
    Plan,
    /// `export --run R` records its summary in R's metrics.
    Export,
}

impl Stage {
    /// What the stage writes: files, the per-episode plot prefix, its config and metrics keys.
    fn outputs(
        self,
    ) -> (
        &'static [&'static str],
        Option<&'static str>,
        &'static [&'static str],
    ) {
        match self {
            Stage::Entropy => (&["entropy.json"], None, &["entropy"]),
            Stage::Segment => (&["labels.json"], Some("episode_"), &["segment"]),
            Stage::Plan => (
                &["plan.json", "awe.json", "auto.json", "contacts.json"],
                None,
                &["plan"],
            ),
            // `demo` writes its export inside the run.
            Stage::Export => (&["accelerated"], None, &["export"]),
        }
    }
}

/// Removes the outputs of every stage after `stage` from `run`, with their configs and metrics.
pub fn clear_after(run: &Path, stage: Stage) -> Result<()> {
    let rm = |p: &Path| match if p.is_dir() {
        std::fs::remove_dir_all(p)
    } else {
        std::fs::remove_file(p)
    } {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
            Err(e).with_context(|| format!("{}: removing a stale output", p.display()))
        }
        _ => Ok(()),
    };
    let mut keys = Vec::new();
    for later in [Stage::Segment, Stage::Plan, Stage::Export]
        .into_iter()
        .filter(|s| *s > stage)
    {
        let (files, plots, metrics) = later.outputs();
        for f in files {
            rm(&run.join(f))?;
        }
        if let Some(prefix) = plots {
            if let Ok(entries) = std::fs::read_dir(run.join("plots")) {
                for e in entries.flatten() {
                    if e.file_name().to_string_lossy().starts_with(prefix) {
                        rm(&e.path())?;
                    }
                }
            }
        }
        for k in metrics {
            rm(&run.join("config").join(format!("{k}.toml")))?;
            keys.push(*k);
        }
    }
    let path = run.join("metrics.json");
    if path.is_file() {
        let mut all: serde_json::Map<String, serde_json::Value> = read_json(&path)?;
        let before = all.len();
        all.retain(|k, _| !keys.contains(&k.as_str()));
        if all.len() != before {
            write_json(&path, &all)?;
        }
    }
    Ok(())
}

/// `items` (each carrying its episode id) in the order of `ds`'s episodes, matched by id, never by
/// position: a dataset episode without an item, an item without an episode, or an id twice is an
/// error naming `file`.
pub fn match_episodes<'a, T>(
    ds: &demospeedup_data::Dataset,
    items: &'a [T],
    id: impl Fn(&T) -> usize,
    file: &Path,
) -> Result<Vec<&'a T>> {
    let mut by_id = std::collections::HashMap::with_capacity(items.len());
    for it in items {
        if by_id.insert(id(it), it).is_some() {
            bail!("{}: episode {} twice", file.display(), id(it));
        }
    }
    let out: Vec<&T> = ds
        .episodes
        .iter()
        .map(|e| {
            by_id.remove(&e.index).with_context(|| {
                format!(
                    "{}: no entry for episode {} of {}",
                    file.display(),
                    e.index,
                    ds.root.display()
                )
            })
        })
        .collect::<Result<_>>()?;
    if let Some(extra) = by_id.keys().min() {
        bail!(
            "{}: episode {extra} is not in {} (its episodes: {})",
            file.display(),
            ds.root.display(),
            ids(ds)
        );
    }
    Ok(out)
}

/// A dataset's episode ids, shortened for messages.
fn ids(ds: &demospeedup_data::Dataset) -> String {
    let v: Vec<String> = ds
        .episodes
        .iter()
        .take(8)
        .map(|e| e.index.to_string())
        .collect();
    let more = if ds.episodes.len() > 8 { ", …" } else { "" };
    format!("{}{more}", v.join(", "))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floats_read_back_bit_for_bit() {
        // Without serde_json's exact float parsing, `0.4123897758629622`-like values came back
        // one ulp off (loss.json after --resume differed from an uninterrupted run).
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let v: Vec<f64> = (0..20_000)
            .map(|_| rng.gen::<f64>() * 10f64.powi(rng.gen_range(-12..12)))
            .chain([0.4123897758629622, 0.1 + 0.2, f64::MIN_POSITIVE, 1e308])
            .collect();
        let tmp = tempfile::tempdir().unwrap();
        let p = tmp.path().join("v.json");
        write_json(&p, &v).unwrap();
        let back: Vec<f64> = read_json(&p).unwrap();
        assert!(v.iter().zip(&back).all(|(a, b)| a.to_bits() == b.to_bits()));
    }

    #[test]
    fn clear_after_segment_keeps_the_labels_and_drops_the_plan() {
        let tmp = tempfile::tempdir().unwrap();
        let r = tmp.path();
        for f in ["entropy.json", "labels.json", "plan.json", "auto.json"] {
            std::fs::write(r.join(f), "{}").unwrap();
        }
        write_json(
            &r.join("metrics.json"),
            &serde_json::json!({"entropy": 1, "segment": 2, "plan": 3, "export": 4}),
        )
        .unwrap();
        write_config(r, "plan", &serde_json::json!({"r_low": 2})).unwrap();
        clear_after(r, Stage::Segment).unwrap();
        assert!(r.join("labels.json").exists() && r.join("entropy.json").exists());
        assert!(!r.join("plan.json").exists() && !r.join("auto.json").exists());
        assert!(!r.join("config/plan.toml").exists());
        let m: serde_json::Value = read_json(&r.join("metrics.json")).unwrap();
        assert_eq!(m, serde_json::json!({"entropy": 1, "segment": 2}));
    }
}
