//! Outlier cleaning of an entropy curve: a seeded Isolation Forest (Liu et al. 2008, as
//! scikit-learn implements it) on the 1-D series, and the official neighbour replacement.
//!
//! Why our own forest: the crate we measured cannot be seeded and differs from scikit-learn in its
//! leaf correction and constant-node handling (`shared/reference/clustering.md`). This one follows
//! scikit-learn 1.x: `max_samples = min(256, T)` drawn without replacement per tree, depth limit
//! ⌈log2 max_samples⌉, thresholds uniform in [min, max) of the node, nodes whose values span
//! ≤ 1e−7 are leaves, path length = depth + c(leaf size) with c(1) = 0, c(2) = 1,
//! c(n) = 2(ln(n−1) + γ) − 2(n−1)/n, score = −2^(−E[h]/c(max_samples)), and a frame is an outlier
//! when its score is strictly below the `contamination` percentile of all scores.

use rand::seq::index::sample;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::error::CoreError;

/// Isolation Forest settings (defaults = scikit-learn's with the official contamination 0.1).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct IsolationForestConfig {
    /// Number of trees.
    pub n_trees: usize,
    /// Sub-sample size per tree, capped at the series length.
    pub max_samples: usize,
    /// Expected share of outliers, in (0, 0.5].
    pub contamination: f64,
    /// RNG seed; the same seed gives the same flags.
    pub seed: u64,
}

impl Default for IsolationForestConfig {
    fn default() -> Self {
        Self {
            n_trees: 100,
            max_samples: 256,
            contamination: 0.1,
            seed: 0,
        }
    }
}

impl IsolationForestConfig {
    fn validate(&self) -> Result<(), CoreError> {
        if self.n_trees == 0 || self.max_samples < 2 {
            return Err(CoreError::Config(format!(
                "isolation forest needs n_trees ≥ 1 and max_samples ≥ 2, found {} and {}",
                self.n_trees, self.max_samples
            )));
        }
        if !(self.contamination > 0.0 && self.contamination <= 0.5) {
            return Err(CoreError::Config(format!(
                "contamination must be in (0, 0.5], found {}",
                self.contamination
            )));
        }
        Ok(())
    }
}

const EULER_GAMMA: f64 = 0.577_215_664_901_532_9;

/// Average path length of an unsuccessful BST search among n points (scikit-learn's c(n)).
pub fn average_path_length(n: usize) -> f64 {
    match n {
        0 | 1 => 0.0,
        2 => 1.0,
        _ => {
            let n = n as f64;
            2.0 * ((n - 1.0).ln() + EULER_GAMMA) - 2.0 * (n - 1.0) / n
        }
    }
}

enum Node {
    Split {
        threshold: f64,
        left: usize,
        right: usize,
    },
    Leaf {
        size: usize,
    },
}

struct Tree {
    nodes: Vec<Node>,
}

impl Tree {
    fn grow(values: &mut [f64], max_depth: usize, rng: &mut ChaCha8Rng) -> Self {
        let mut tree = Tree { nodes: Vec::new() };
        tree.build(values, 0, max_depth, rng);
        tree
    }

    fn build(
        &mut self,
        values: &mut [f64],
        depth: usize,
        max_depth: usize,
        rng: &mut ChaCha8Rng,
    ) -> usize {
        let id = self.nodes.len();
        let (lo, hi) = values
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &v| {
                (l.min(v), h.max(v))
            });
        if depth >= max_depth || values.len() < 2 || hi - lo <= 1e-7 {
            self.nodes.push(Node::Leaf { size: values.len() });
            return id;
        }
        let mut threshold = rng.gen_range(lo..hi);
        if threshold >= hi {
            threshold = lo;
        }
        self.nodes.push(Node::Leaf { size: 0 }); // placeholder, replaced below
                                                 // Partition: values ≤ threshold go left (scikit-learn's convention).
        let mut split = 0;
        for i in 0..values.len() {
            if values[i] <= threshold {
                values.swap(i, split);
                split += 1;
            }
        }
        let (l, r) = values.split_at_mut(split);
        let left = self.build(l, depth + 1, max_depth, rng);
        let right = self.build(r, depth + 1, max_depth, rng);
        self.nodes[id] = Node::Split {
            threshold,
            left,
            right,
        };
        id
    }

    fn path_length(&self, x: f64) -> f64 {
        let mut id = 0;
        let mut depth = 0.0;
        loop {
            match self.nodes[id] {
                Node::Split {
                    threshold,
                    left,
                    right,
                } => {
                    id = if x <= threshold { left } else { right };
                    depth += 1.0;
                }
                Node::Leaf { size } => return depth + average_path_length(size),
            }
        }
    }
}

/// scikit-learn's `score_samples`: −2^(−E[h(x)] / c(max_samples)); lower = more anomalous.
pub fn isolation_scores(
    values: &[f64],
    config: &IsolationForestConfig,
) -> Result<Vec<f64>, CoreError> {
    config.validate()?;
    if values.iter().any(|v| !v.is_finite()) {
        return Err(CoreError::NonFinite(
            "isolation forest input contains NaN or infinity".into(),
        ));
    }
    let n = values.len();
    if n < 2 {
        return Ok(vec![-0.5; n]);
    }
    let psi = config.max_samples.min(n);
    let max_depth = (psi.max(2) as f64).log2().ceil() as usize;
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    let mut depth_sum = vec![0.0; n];
    let mut sub = vec![0.0; psi];
    for _ in 0..config.n_trees {
        for (slot, i) in sub.iter_mut().zip(sample(&mut rng, n, psi)) {
            *slot = values[i];
        }
        let tree = Tree::grow(&mut sub, max_depth, &mut rng);
        for (acc, &v) in depth_sum.iter_mut().zip(values) {
            *acc += tree.path_length(v);
        }
    }
    let norm = config.n_trees as f64 * average_path_length(psi);
    Ok(depth_sum.iter().map(|d| -(2f64.powf(-d / norm))).collect())
}

/// Flags (true = outlier): score strictly below the `contamination` percentile of the scores.
pub fn isolation_forest_flags(
    values: &[f64],
    config: &IsolationForestConfig,
) -> Result<Vec<bool>, CoreError> {
    let scores = isolation_scores(values, config)?;
    if scores.len() < 2 {
        return Ok(vec![false; scores.len()]);
    }
    let offset = crate::stats::percentile(&scores, 100.0 * config.contamination);
    Ok(scores.iter().map(|&s| s < offset).collect())
}

/// The official replacement (official-code.md §3.2): a flagged value becomes the mean of the
/// nearest unflagged neighbours on each side; at an edge, or with only one side, that side's value.
/// Neighbours are looked up in the original flags, so replaced values never feed each other.
/// With every value flagged, the series is returned unchanged.
pub fn replace_outliers(values: &[f64], flags: &[bool]) -> Vec<f64> {
    let n = values.len();
    let mut prev = vec![None; n];
    let mut last = None;
    for i in 0..n {
        prev[i] = last;
        if !flags[i] {
            last = Some(i);
        }
    }
    let mut next = None;
    let mut out = values.to_vec();
    for i in (0..n).rev() {
        if flags[i] {
            out[i] = match (prev[i], next) {
                (Some(p), Some(q)) => (values[p] + values[q]) / 2.0,
                (Some(p), None) => values[p],
                (None, Some(q)) => values[q],
                (None, None) => values[i],
            };
        } else {
            next = Some(i);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn path_length_constants() {
        assert_eq!(average_path_length(1), 0.0);
        assert_eq!(average_path_length(2), 1.0);
        // c(256) = 2(ln 255 + γ) − 2·255/256
        assert!((average_path_length(256) - 10.244_770_920_119_917).abs() < 1e-12);
    }

    #[test]
    fn flags_clear_spikes_and_is_seeded() {
        let mut v: Vec<f64> = (0..200).map(|i| ((i as f64) * 0.1).sin() * 0.5).collect();
        for &i in &[20, 77, 150] {
            v[i] = 6.0;
        }
        v[120] = -7.0;
        let cfg = IsolationForestConfig {
            seed: 3,
            ..Default::default()
        };
        let flags = isolation_forest_flags(&v, &cfg).unwrap();
        for &i in &[20, 77, 120, 150] {
            assert!(flags[i], "spike {i} not flagged");
        }
        let count = flags.iter().filter(|&&f| f).count();
        assert!((15..=25).contains(&count), "{count} flagged");
        assert_eq!(flags, isolation_forest_flags(&v, &cfg).unwrap());
        assert_eq!(
            isolation_scores(&v, &cfg).unwrap(),
            isolation_scores(&v, &cfg).unwrap()
        );
    }

    #[test]
    fn constant_series_flags_nothing() {
        let flags = isolation_forest_flags(&[1.5; 50], &IsolationForestConfig::default()).unwrap();
        assert!(flags.iter().all(|f| !f));
    }

    #[test]
    fn replacement_rule_by_hand() {
        let v = [9.0, 1.0, 9.0, 9.0, 3.0, 5.0, 9.0];
        let f = [true, false, true, true, false, false, true];
        assert_eq!(
            replace_outliers(&v, &f),
            vec![1.0, 1.0, 2.0, 2.0, 3.0, 5.0, 5.0]
        );
        assert_eq!(replace_outliers(&[4.0, 2.0], &[true, true]), vec![4.0, 2.0]);
    }

    #[test]
    fn rejects_bad_settings() {
        let bad = IsolationForestConfig {
            contamination: 0.0,
            ..Default::default()
        };
        assert!(isolation_forest_flags(&[1.0, 2.0], &bad).is_err());
        assert!(
            isolation_forest_flags(&[1.0, f64::NAN], &IsolationForestConfig::default()).is_err()
        );
    }
}
