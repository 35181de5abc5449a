//! Choosing r_low / r_high automatically — the paper's stated limitation ("needs to be manually
//! determined").
//!
//! The candidates are 1 ≤ r_low ≤ 3 < r_high ≤ 6 and the constant pairs k = 2…6 (with a
//! simulator, each pair r_low < r_high also at the precision leads of [`LEADS`]). Each is scored
//! by whoever can: with a simulator, by replaying every demonstration accelerated by the
//! candidate's walk open loop ([`Admission::Replay`]); without one, by the demonstrator's own
//! speeds ([`velocity_limits`]). The pick is the fastest admissible candidate, ties to the smaller
//! r_high ([`pick`]).

use serde::{Deserialize, Serialize};

use crate::segment::Phase;
use crate::stats::percentile;

/// The candidate (r_low, r_high) pairs, in a fixed order.
pub fn candidates() -> Vec<(usize, usize)> {
    let mut out: Vec<(usize, usize)> = (1..=3)
        .flat_map(|lo| (4..=6).map(move |hi| (lo, hi)))
        .collect();
    out.extend((2..=6).map(|k| (k, k)));
    out
}

/// The precision leads (frames, [`crate::PlanConfig::lead`]) the replay test tries with each
/// pair r_low < r_high: 0 to 0.8 s at 50 Hz. A constant pair has no phases to lead.
pub const LEADS: [usize; 5] = [0, 10, 20, 30, 40];

/// The candidates with a simulator: every pair of [`candidates`] at every lead of [`LEADS`]
/// (constant pairs at lead 0), as (r_low, r_high, lead).
pub fn candidates_with_leads() -> Vec<(usize, usize, usize)> {
    candidates()
        .into_iter()
        .flat_map(|(lo, hi)| {
            let leads: &[usize] = if lo < hi { &LEADS } else { &[0] };
            leads.iter().map(move |&l| (lo, hi, l))
        })
        .collect()
}

/// How a candidate was judged.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", tag = "by")]
pub enum Admission {
    /// Open-loop replays of the accelerated demonstrations: success rate and the 99th
    /// percentile of the arm tracking error over steps that target precision frames.
    Replay {
        /// Share of replays that succeeded.
        success: f64,
        /// 99th percentile of the arm tracking error (rad) over precision-target steps.
        tracking_p99: f64,
    },
    /// The demonstrator's speeds: the largest strides per phase that [`velocity_limits`] allows.
    Velocity {
        /// The largest precision stride allowed.
        max_r_low: usize,
        /// The largest casual stride allowed.
        max_r_high: usize,
    },
}

/// One candidate's score.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CandidateScore {
    /// Stride in precision phases.
    pub r_low: usize,
    /// Stride in casual phases.
    pub r_high: usize,
    /// Frames before each precision phase also walked at r_low.
    #[serde(default)]
    pub lead: usize,
    /// Source frames per executed step of the walk from frame 0 over every episode.
    pub speedup: f64,
    /// What the candidate was judged by.
    pub admission: Admission,
    /// Whether it passed the test.
    pub admissible: bool,
}

/// The replay test: success within `tolerance` (0.04 = 4 points) of the unaccelerated replay's,
/// and, with a `tracking_bound` f, precision tracking p99 no more than f × the unaccelerated
/// replay's 99th percentile over all steps (f = 1 is the rule as first specified). Without one
/// the tracking is reported, not tested: on a robot whose arm lags its commands, tracking
/// error grows with speed, so f = 1 turns away even r_low 1 (the arm enters each precision
/// phase still catching up from a rushed casual one) and the test admits nothing.
pub fn replay_admissible(
    success: f64,
    tracking_p99: f64,
    reference_success: f64,
    reference_tracking_p99: f64,
    tolerance: f64,
    tracking_bound: Option<f64>,
) -> bool {
    success >= reference_success - tolerance - 1e-12
        && tracking_bound.is_none_or(|f| tracking_p99 <= f * reference_tracking_p99)
}

/// The fastest admissible candidate; ties (speed-ups within 1e-9) go to the smaller r_high,
/// then the smaller r_low, then the shorter lead. None when nothing is admissible.
pub fn pick(scores: &[CandidateScore]) -> Option<usize> {
    let mut best: Option<usize> = None;
    for (i, s) in scores.iter().enumerate().filter(|(_, s)| s.admissible) {
        best = match best {
            None => Some(i),
            Some(b) => {
                let o = &scores[b];
                let faster = s.speedup > o.speedup + 1e-9;
                let tie = (s.speedup - o.speedup).abs() <= 1e-9;
                if faster || (tie && (s.r_high, s.r_low, s.lead) < (o.r_high, o.r_low, o.lead)) {
                    Some(i)
                } else {
                    Some(b)
                }
            }
        };
    }
    best
}

/// [`pick`], or when nothing is admissible the candidate whose replays succeeded most (ties to
/// the faster), flagged `true` as a fallback. None only without candidates or replay scores.
pub fn pick_or_closest(scores: &[CandidateScore]) -> Option<(usize, bool)> {
    if let Some(i) = pick(scores) {
        return Some((i, false));
    }
    let success = |s: &CandidateScore| match s.admission {
        Admission::Replay { success, .. } => Some(success),
        Admission::Velocity { .. } => None,
    };
    scores
        .iter()
        .enumerate()
        .filter_map(|(i, s)| success(s).map(|v| (i, v, s.speedup)))
        .max_by(|a, b| a.1.total_cmp(&b.1).then(a.2.total_cmp(&b.2)))
        .map(|(i, _, _)| (i, true))
}

/// Without a simulator: the largest stride per phase whose accelerated *median* speed stays
/// within the speeds the demonstrator produced in that phase (its `quantile`-th percentile, e.g.
/// 95). Speed = the Euclidean norm of the per-frame action change. Assumption: a speed the
/// demonstrator reached in a phase is safe throughout that phase, so an accelerated motion that
/// is typically no faster than that is too. Returns (max r_low, max r_high), each ≥ 1.
pub fn velocity_limits(
    actions: &[Vec<Vec<f64>>],
    labels: &[Vec<Phase>],
    quantile: f64,
) -> (usize, usize) {
    let mut speeds = [Vec::new(), Vec::new()];
    for (a, l) in actions.iter().zip(labels) {
        for t in 0..a.len().saturating_sub(1) {
            let v = a[t + 1]
                .iter()
                .zip(&a[t])
                .map(|(x, y)| (x - y) * (x - y))
                .sum::<f64>()
                .sqrt();
            speeds[usize::from(l[t] == Phase::Casual)].push(v);
        }
    }
    let limit = |v: &Vec<f64>| {
        if v.is_empty() {
            return 1;
        }
        let median = percentile(v, 50.0);
        if median <= 0.0 {
            return 6;
        }
        let r = (percentile(v, quantile) / median).floor() as usize;
        r.clamp(1, 6)
    };
    (limit(&speeds[0]), limit(&speeds[1]))
}

/// The speed rule's own (r_low, r_high) from its limits: each phase's largest stride, except
/// that precision never goes faster than casual, so when casual has the less headroom both take
/// its stride (face-heading insertion: limits 3 and 1 → constant 1). Within both limits by
/// construction.
pub fn velocity_pair(max_r_low: usize, max_r_high: usize) -> (usize, usize) {
    (max_r_low.min(max_r_high), max_r_high)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn score(r_low: usize, r_high: usize, speedup: f64, admissible: bool) -> CandidateScore {
        CandidateScore {
            r_low,
            r_high,
            lead: 0,
            speedup,
            admission: Admission::Velocity {
                max_r_low: 0,
                max_r_high: 0,
            },
            admissible,
        }
    }

    #[test]
    fn candidates_are_the_grid_and_constants() {
        let c = candidates();
        assert_eq!(c.len(), 9 + 5);
        assert!(c.contains(&(1, 4)) && c.contains(&(3, 6)) && c.contains(&(4, 4)));
        assert!(c.iter().all(|&(lo, hi)| lo == hi || (lo <= 3 && hi > 3)));
    }

    #[test]
    fn leads_go_with_the_phased_pairs_only() {
        let c = candidates_with_leads();
        assert_eq!(c.len(), 9 * LEADS.len() + 5);
        assert!(c.contains(&(2, 4, 30)) && c.contains(&(4, 4, 0)));
        assert!(!c.iter().any(|&(lo, hi, l)| lo == hi && l > 0));
        // Equal speed-ups: the shorter lead wins.
        let led = |lead| CandidateScore {
            lead,
            ..score(2, 4, 2.5, true)
        };
        assert_eq!(pick(&[led(20), led(10)]), Some(1));
    }

    #[test]
    fn pick_is_fastest_admissible_ties_to_smaller_r_high() {
        let s = [
            score(2, 4, 2.5, true),
            score(3, 6, 3.5, false),
            score(2, 6, 2.8, true),
            score(1, 5, 2.8, true),
        ];
        // (2,6) and (1,5) tie at 2.8: the smaller r_high wins.
        assert_eq!(pick(&s), Some(3));
        assert_eq!(pick(&[score(2, 4, 2.0, false)]), None);
    }

    #[test]
    fn fallback_is_the_most_successful_replay() {
        let replay = |r_low, r_high, speedup, success| CandidateScore {
            admission: Admission::Replay {
                success,
                tracking_p99: 1.0,
            },
            ..score(r_low, r_high, speedup, false)
        };
        let s = [
            replay(1, 4, 2.0, 0.5),
            replay(2, 4, 3.0, 0.7),
            replay(1, 6, 2.5, 0.7),
        ];
        assert_eq!(pick_or_closest(&s), Some((1, true)));
        let mut ok = s.clone();
        ok[0].admissible = true;
        assert_eq!(pick_or_closest(&ok), Some((0, false)));
    }

    #[test]
    fn replay_test_by_hand() {
        let strict = Some(1.0);
        assert!(replay_admissible(0.90, 0.10, 0.94, 0.12, 0.04, strict));
        assert!(!replay_admissible(0.88, 0.10, 0.94, 0.12, 0.04, strict));
        assert!(!replay_admissible(0.94, 0.13, 0.94, 0.12, 0.04, strict));
        // A looser bound, 2 × 0.12 = 0.24: 0.23 passes, 0.25 does not.
        assert!(replay_admissible(0.94, 0.23, 0.94, 0.12, 0.04, Some(2.0)));
        assert!(!replay_admissible(0.94, 0.25, 0.94, 0.12, 0.04, Some(2.0)));
        // No bound: success alone decides, however far the tracking is.
        assert!(replay_admissible(0.94, 9.0, 0.94, 0.12, 0.04, None));
        assert!(!replay_admissible(0.89, 0.01, 0.94, 0.12, 0.04, None));
    }

    #[test]
    fn velocity_pair_stays_within_both_limits() {
        assert_eq!(velocity_pair(1, 3), (1, 3));
        assert_eq!(velocity_pair(3, 5), (3, 5));
        assert_eq!(velocity_pair(3, 1), (1, 1));
        assert_eq!(velocity_pair(2, 2), (2, 2));
    }

    #[test]
    fn velocity_limits_by_hand() {
        // Precision frames move 1, 1, 1, 3 per frame (median 1, p100 3 → stride 3); casual
        // frames 2, 2, 2, 2 (median = max → stride 1).
        let a: Vec<Vec<f64>> = [0.0, 1.0, 2.0, 3.0, 6.0, 8.0, 10.0, 12.0, 14.0]
            .iter()
            .map(|&x| vec![x])
            .collect();
        let mut l = vec![Phase::Precision; 4];
        l.extend(vec![Phase::Casual; 5]);
        assert_eq!(velocity_limits(&[a], &[l], 100.0), (3, 1));
    }
}
