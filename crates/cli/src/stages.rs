//! Stage bodies shared by the subcommands, `demo` and `bench`: plain data in, plain data out.

use anyhow::Result;
use demospeedup_core::plan::{suggested_chunk, summarize, walk_from};
use demospeedup_core::{
    plan_episode, segment, EpisodePlan, Phase, PlanConfig, PlanSummary, SegmentConfig, Segmentation,
};
use rayon::prelude::*;

/// Segments every episode (episodes in parallel; each HDBSCAN is single-threaded). The Isolation
/// Forest seed of episode i is `seed + i`, so results do not depend on thread scheduling.
pub fn segment_all(entropy: &[Vec<f64>], config: &SegmentConfig) -> Result<Vec<Segmentation>> {
    entropy
        .par_iter()
        .enumerate()
        .map(|(i, h)| {
            let mut c = *config;
            if let Some(o) = c.outliers.as_mut() {
                o.seed = o.seed.wrapping_add(i as u64);
            }
            Ok(segment(h, &c)?)
        })
        .collect()
}

/// Plans every episode and summarises.
pub fn plan_all(
    labels: &[Vec<Phase>],
    config: &PlanConfig,
) -> Result<Vec<(EpisodePlan, PlanSummary)>> {
    labels
        .par_iter()
        .map(|l| {
            let p = plan_episode(l, config)?;
            let s = summarize(l, &p, config);
            Ok((p, s))
        })
        .collect()
}

/// The dataset-wide speed-up (source frames per executed step over all episodes) — independent
/// of K, so it can choose K.
pub fn overall_speedup(labels: &[Vec<Phase>], config: &PlanConfig) -> f64 {
    let (frames, steps) = labels.iter().fold((0usize, 0usize), |(f, s), l| {
        let w = walk_from(l, 0, config, usize::MAX);
        (
            f + l.len(),
            s + w.iter().filter(|&&i| i < l.len()).count().max(1),
        )
    });
    frames as f64 / steps.max(1) as f64
}

/// K_fast for a proxy chunk (geometric consistency).
pub fn fast_chunk(labels: &[Vec<Phase>], config: &PlanConfig, proxy_chunk: usize) -> usize {
    suggested_chunk(proxy_chunk, overall_speedup(labels, config))
}

/// −entropy (low entropy scores high) and the recorded precision flags of one episode; None
/// when their lengths differ.
fn precision_scores(entropy: &[f64], truth: &[Phase]) -> Option<(Vec<f64>, Vec<bool>)> {
    (entropy.len() == truth.len()).then(|| {
        (
            entropy.iter().map(|h| -h).collect(),
            truth.iter().map(|&p| p == Phase::Precision).collect(),
        )
    })
}

/// ROC AUC of −entropy for the truly precision frames of one episode (None: one class only).
pub fn precision_auc(entropy: &[f64], truth: &[Phase]) -> Option<f64> {
    let (neg, pos) = precision_scores(entropy, truth)?;
    demospeedup_core::stats::roc_auc(&neg, &pos)
}

/// The best precision F1 a threshold on the entropy of one episode reaches (low entropy =
/// precision; None without precision frames).
pub fn precision_best_threshold_f1(entropy: &[f64], truth: &[Phase]) -> Option<f64> {
    let (neg, pos) = precision_scores(entropy, truth)?;
    demospeedup_core::stats::best_threshold_f1(&neg, &pos)
}

/// Precision-class F1 of predicted labels against ground truth.
pub fn precision_f1(pred: &[Phase], truth: &[Phase]) -> f64 {
    let tp = pred
        .iter()
        .zip(truth)
        .filter(|(p, t)| **p == Phase::Precision && **t == Phase::Precision)
        .count() as f64;
    let fp = pred
        .iter()
        .zip(truth)
        .filter(|(p, t)| **p == Phase::Precision && **t == Phase::Casual)
        .count() as f64;
    let fneg = pred
        .iter()
        .zip(truth)
        .filter(|(p, t)| **p == Phase::Casual && **t == Phase::Precision)
        .count() as f64;
    if tp == 0.0 {
        return if fp == 0.0 && fneg == 0.0 { 1.0 } else { 0.0 };
    }
    2.0 * tp / (2.0 * tp + fp + fneg)
}

#[cfg(test)]
mod tests {
    use super::*;
    use Phase::{Casual as C, Precision as P};

    #[test]
    fn f1_by_hand() {
        // tp 1, fp 1, fn 1 → 2/(2+1+1) = 0.5
        assert_eq!(precision_f1(&[P, P, C, C], &[P, C, P, C]), 0.5);
        assert_eq!(precision_f1(&[C, C], &[C, C]), 1.0);
    }
}
