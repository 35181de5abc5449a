//! Sharded labelling (`label --shard I/N`, `label --merge`): which episodes a shard labels, the
//! manifest that proves shards belong together, and where their parts live.
//!
//! A shard writes `OUT/shards/<I>-of-<N>/` atomically: `part.json` (manifest + the episodes'
//! entropy curves) and, with a dataset-wide bandwidth, `samples/episode_<id>.npy` — the merge
//! needs every sample for Scott's / Silverman's h before any entropy is final.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};

use crate::run::EpisodeEntropy;

/// One shard of N.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl Shard {
    /// `I/N` with 0 ≤ I < N ≤ 10 000, or `auto/N`: I from `SLURM_ARRAY_TASK_ID` (a Slurm array
    /// job) or `JOB_COMPLETION_INDEX` (a Kubernetes Indexed Job).
    pub fn parse(text: &str) -> Result<Self> {
        let env = |k: &str| std::env::var(k).ok();
        Self::parse_with(text, env)
    }

    fn parse_with(text: &str, env: impl Fn(&str) -> Option<String>) -> Result<Self> {
        let bad = || {
            anyhow::anyhow!("--shard: expected I/N (0 ≤ I < N ≤ 10000) or auto/N, found `{text}`")
        };
        let (i, n) = text.split_once('/').ok_or_else(bad)?;
        let count: usize = n
            .parse()
            .ok()
            .filter(|n| (1..=10_000).contains(n))
            .ok_or_else(bad)?;
        let index: usize = if i == "auto" {
            let (var, value) = ["SLURM_ARRAY_TASK_ID", "JOB_COMPLETION_INDEX"]
                .iter()
                .find_map(|k| env(k).map(|v| (*k, v)))
                .ok_or_else(|| {
                    anyhow::anyhow!(
                        "--shard auto/{count}: neither SLURM_ARRAY_TASK_ID nor JOB_COMPLETION_INDEX is set"
                    )
                })?;
            value.trim().parse().map_err(|_| {
                anyhow::anyhow!("--shard auto/{count}: {var} = `{value}` is not a shard index")
            })?
        } else {
            i.parse().map_err(|_| bad())?
        };
        if index >= count {
            bail!("--shard {text}: shard index {index} is not below the shard count {count}");
        }
        Ok(Self { index, count })
    }

    /// The folder of this shard's part.
    pub fn dir(&self, out: &Path) -> PathBuf {
        shards_dir(out).join(format!("{}-of-{}", self.index, self.count))
    }

    /// The positions (in dataset order) of the episodes this shard labels: whole episodes,
    /// longest first to the shard with the fewest frames so far (ties: lower shard), so every
    /// shard gets about the same number of frames, the same way on every machine.
    pub fn positions(&self, lengths: &[usize]) -> Vec<usize> {
        let mut order: Vec<usize> = (0..lengths.len()).collect();
        order.sort_by_key(|&p| (std::cmp::Reverse(lengths[p]), p));
        let mut load = vec![0usize; self.count];
        let mut mine = Vec::new();
        for p in order {
            let s = (0..self.count).min_by_key(|&s| (load[s], s)).unwrap_or(0);
            load[s] += lengths[p];
            if s == self.index {
                mine.push(p);
            }
        }
        mine.sort_unstable();
        mine
    }
}

pub fn shards_dir(out: &Path) -> PathBuf {
    out.join("shards")
}

/// What every shard of one labelling must agree on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    pub shard: usize,
    pub shards: usize,
    /// FNV-1a of the proxy checkpoint's `model.safetensors`.
    pub proxy: String,
    /// FNV-1a of the dataset's episode ids, lengths, states and actions.
    pub dataset: String,
    /// FNV-1a of the sampling and entropy settings.
    pub settings: String,
    /// Where it sampled (`cpu`, `cuda:0`): all shards must agree (GPU and CPU samples differ in
    /// the last bits), the merge itself samples nothing and may run anywhere.
    pub device: String,
    /// The episode ids in this part.
    pub episodes: Vec<usize>,
}

/// `part.json`: the manifest, the bandwidth it used (fixed h) and its episodes' curves (empty
/// entropy with a dataset-wide bandwidth: the merge computes them from the samples).
#[derive(Debug, Serialize, Deserialize)]
pub struct Part {
    pub manifest: Manifest,
    pub episodes: Vec<EpisodeEntropy>,
    pub sampling_seconds: f64,
    pub entropy_seconds: f64,
    /// The machine that sampled the shard (absent in parts written before it was recorded).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub host: Option<demospeedup_policy::host::Host>,
}

/// Every part of a sharded labelling, checked: one shard count N among them and all N present,
/// proxy, dataset and settings equal to `expect`'s (the merge's own hashes; its shard fields are
/// not read), one device. Returned in shard order.
pub fn read_parts(out: &Path, expect: &Manifest) -> Result<Vec<(PathBuf, Part)>> {
    let dir = shards_dir(out);
    let mut found = Vec::new();
    for e in std::fs::read_dir(&dir).with_context(|| {
        format!(
            "{}: no shards to merge (run `label --shard I/N` first)",
            dir.display()
        )
    })? {
        let e = e?;
        let name = e.file_name().to_string_lossy().into_owned();
        if name.starts_with('.') {
            continue; // a shard still being written
        }
        let path = e.path().join("part.json");
        let part: Part = crate::run::read_json(&path)?;
        found.push((e.path(), part));
    }
    let Some(n) = found.first().map(|(_, p)| p.manifest.shards) else {
        bail!(
            "{}: no shards to merge (run `label --shard I/N` first)",
            dir.display()
        );
    };
    found.sort_by_key(|(_, p)| p.manifest.shard);
    for (path, p) in &found {
        let m = &p.manifest;
        let what = if m.shards != n {
            "another shard count"
        } else if m.proxy != expect.proxy {
            "another proxy checkpoint"
        } else if m.dataset != expect.dataset {
            "another dataset"
        } else if m.settings != expect.settings {
            "other sampling or entropy settings"
        } else {
            continue;
        };
        bail!(
            "{}: made with {what} than this merge (compare its manifest with the merge's flags)",
            path.join("part.json").display()
        );
    }
    if let Some((path, p)) = found
        .iter()
        .find(|(_, p)| p.manifest.device != found[0].1.manifest.device)
    {
        bail!(
            "{}: sampled on {}, shard {} on {}; label every shard on one kind of device",
            path.join("part.json").display(),
            p.manifest.device,
            found[0].1.manifest.shard,
            found[0].1.manifest.device
        );
    }
    let have: Vec<usize> = found.iter().map(|(_, p)| p.manifest.shard).collect();
    let missing: Vec<String> = (0..n)
        .filter(|i| !have.contains(i))
        .map(|i| format!("{i}-of-{n}"))
        .collect();
    if !missing.is_empty() {
        bail!(
            "{}: shard(s) {} missing; run them with `label --shard I/{n}` and merge again",
            dir.display(),
            missing.join(", ")
        );
    }
    Ok(found)
}

/// FNV-1a 64 of a byte stream, as hex (a fingerprint to compare, not a security hash).
pub fn fnv(bytes: impl IntoIterator<Item = u8>) -> String {
    let h = bytes.into_iter().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ b as u64).wrapping_mul(0x0100_0000_01b3)
    });
    format!("{h:016x}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_parse_from_flags_and_schedulers() {
        let none = |_: &str| None;
        assert_eq!(
            Shard::parse_with("2/5", none).unwrap(),
            Shard { index: 2, count: 5 }
        );
        let slurm = |k: &str| (k == "SLURM_ARRAY_TASK_ID").then(|| "3".to_string());
        assert_eq!(Shard::parse_with("auto/4", slurm).unwrap().index, 3);
        let k8s = |k: &str| (k == "JOB_COMPLETION_INDEX").then(|| "0".to_string());
        assert_eq!(Shard::parse_with("auto/4", k8s).unwrap().index, 0);
        for bad in ["5/5", "1/0", "x/3", "3", "1/10001"] {
            assert!(Shard::parse_with(bad, none).is_err(), "{bad}");
        }
        let e = Shard::parse_with("auto/2", none).unwrap_err().to_string();
        assert!(e.contains("SLURM_ARRAY_TASK_ID"), "{e}");
    }

    #[test]
    fn shards_cover_every_episode_once_balanced_by_frames() {
        let lengths = [400, 120, 380, 90, 410, 200, 210, 50];
        let parts: Vec<Vec<usize>> = (0..3)
            .map(|i| Shard { index: i, count: 3 }.positions(&lengths))
            .collect();
        // By hand, longest first to the lightest shard: 410→0, 400→1, 380→2, 210→2, 200→1,
        // 120→0, 90→0, 50→2.
        assert_eq!(parts, vec![vec![1, 3, 4], vec![0, 5], vec![2, 6, 7]]);
        let frames: Vec<usize> = parts
            .iter()
            .map(|p| p.iter().map(|&i| lengths[i]).sum())
            .collect();
        assert_eq!(frames, vec![620, 600, 640]);
        // More shards than episodes: some shards are empty, none is repeated.
        let many: Vec<usize> = (0..10)
            .flat_map(|i| {
                Shard {
                    index: i,
                    count: 10,
                }
                .positions(&lengths[..3])
            })
            .collect();
        assert_eq!(many.len(), 3);
    }
}
