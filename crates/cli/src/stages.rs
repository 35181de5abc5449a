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

/// Casual frames this close before a recorded precision segment count as its approach in
/// [`TruthCoverage`]: labelling them precision slows the approach (the anticipation a fast
/// policy may need), unlike a false positive in free motion.
pub const APPROACH_FRAMES: usize = 20;

/// How the labels cover each kind of recorded frame, pooled over episodes. F1 alone hides
/// *which* phase is missed (insertion's grasp, a third of its precision frames, was labelled
/// 10 % precision at F1 0.62), so `segment` reports each recorded precision segment by its
/// order in the episode (transfer: grasp, handover; insertion: grasp, insertion) and splits
/// the casual false positives into approach and free motion.
#[derive(Debug, Default, Clone, PartialEq)]
pub struct TruthCoverage {
    /// Per segment order: (frames labelled precision, frames).
    segments: Vec<(usize, usize)>,
    /// Casual frames within [`APPROACH_FRAMES`] before a precision segment.
    approach: (usize, usize),
    /// The other casual frames.
    free: (usize, usize),
}

impl TruthCoverage {
    /// Adds one episode (ignored when the lengths differ, as F1 is).
    pub fn add(&mut self, pred: &[Phase], truth: &[Phase]) {
        if pred.len() != truth.len() {
            return;
        }
        let precise = |t: usize| truth[t] == Phase::Precision;
        let mut segment = 0;
        let mut next_start = (0..truth.len()).find(|&t| precise(t));
        for (t, &p) in pred.iter().enumerate() {
            let hit = usize::from(p == Phase::Precision);
            let cell = if precise(t) {
                if self.segments.len() <= segment {
                    self.segments.push((0, 0));
                }
                &mut self.segments[segment]
            } else if next_start.is_some_and(|s| s - t <= APPROACH_FRAMES) {
                &mut self.approach
            } else {
                &mut self.free
            };
            cell.0 += hit;
            cell.1 += 1;
            if precise(t) && truth.get(t + 1) != Some(&Phase::Precision) {
                segment += 1;
                next_start = (t + 1..truth.len()).find(|&u| precise(u));
            }
        }
    }

    /// The shares labelled precision (null where there were no such frames).
    pub fn to_json(&self) -> serde_json::Value {
        let share = |(hit, n): (usize, usize)| (n > 0).then(|| hit as f64 / n as f64);
        serde_json::json!({
            "precision_segments": self.segments.iter().map(|&c| share(c)).collect::<Vec<_>>(),
            "casual_approach": share(self.approach),
            "casual_free": share(self.free),
            "approach_frames": APPROACH_FRAMES,
        })
    }

    /// One line for the terminal: `segments 82 % / 95 %, casual 40 % approach / 6 % free`.
    pub fn summary(&self) -> Option<String> {
        if self.segments.is_empty() {
            return None;
        }
        let pct =
            |(hit, n): (usize, usize)| format!("{:.0} %", 100.0 * hit as f64 / n.max(1) as f64);
        let segs: Vec<String> = self.segments.iter().map(|&c| pct(c)).collect();
        Some(format!(
            "recorded precision segments labelled {}, casual {} approach / {} free",
            segs.join(" / "),
            pct(self.approach),
            pct(self.free)
        ))
    }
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

    #[test]
    fn truth_coverage_by_hand() {
        // Truth: 25 casual, 4 precision (segment 1), 2 casual, 2 precision (segment 2), 1 casual.
        let mut truth = vec![C; 25];
        truth.extend([P; 4]);
        truth.extend([C; 2]);
        truth.extend([P; 2]);
        truth.push(C);
        // Labels: frames 0 (free) and 24 (approach) precision; segment 1 half; segment 2 all;
        // the two casual frames between (approach of segment 2) one; the last (free) casual.
        let mut pred = vec![C; truth.len()];
        for t in [0, 24, 25, 26, 29, 31, 32] {
            pred[t] = P;
        }
        let mut c = TruthCoverage::default();
        c.add(&pred, &truth);
        // Approach: frames 5–24 before segment 1 (those within 20) and 29–30: 20 + 2 = 22
        // frames, 2 labelled (24, 29). Free: frames 0–4 and 33: 6 frames, 1 labelled.
        assert_eq!(c.segments, vec![(2, 4), (2, 2)]);
        assert_eq!(c.approach, (2, 22));
        assert_eq!(c.free, (1, 6));
        // A second episode pools; a mismatched one is ignored.
        c.add(&[P, C], &[P, C]);
        c.add(&[P], &[P, C]);
        assert_eq!(c.segments, vec![(3, 5), (2, 2)]);
        assert_eq!(c.free, (1, 7));
        let j = c.to_json();
        assert_eq!(j["precision_segments"][0], 0.6);
        assert_eq!(j["casual_approach"], 2.0 / 22.0);
        assert_eq!(
            c.summary().unwrap(),
            "recorded precision segments labelled 60 % / 100 %, casual 9 % approach / 14 % free"
        );
        assert_eq!(TruthCoverage::default().summary(), None);
    }
}
