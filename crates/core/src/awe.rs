//! AWE* — the paper's waypoint baseline: AWE's dynamic-programming waypoint selection on a
//! joint trajectory with a per-frame error budget scaled by the proxy's entropy (the released
//! `awe_entropy.py::dp_entropy_waypoint_selection`). A segment k → i (at most `max_gap` frames)
//! is allowed when every frame j in [k, i] lies within τ_j of the straight segment x_k → x_i,
//! τ_j = η · scale · H_j with H min-max normalised per episode; the fewest allowed segments from
//! frame 0 to the last frame give the waypoints. η is bisected so that the waypoints shorten the
//! demonstrations by a target factor (2× in the paper). Each waypoint is one control step: the
//! targets of frame s are the next waypoints after s.

use crate::error::CoreError;
use crate::plan::EpisodePlan;

/// AWE*'s fixed settings (the released code's).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AweConfig {
    /// Longest segment in frames.
    pub max_gap: usize,
    /// τ_t = η · scale · H_t.
    pub scale: f64,
}

impl Default for AweConfig {
    fn default() -> Self {
        Self {
            max_gap: 4,
            scale: 0.4,
        }
    }
}

/// Euclidean distance of `p` to the segment a → b (the projection clipped to [0, 1]).
pub fn point_segment_distance(p: &[f64], a: &[f64], b: &[f64]) -> f64 {
    let ab: f64 = a.iter().zip(b).map(|(x, y)| (y - x) * (y - x)).sum();
    let t = if ab > 0.0 {
        let ap_ab: f64 = a
            .iter()
            .zip(b)
            .zip(p)
            .map(|((x, y), q)| (q - x) * (y - x))
            .sum();
        (ap_ab / ab).clamp(0.0, 1.0)
    } else {
        0.0
    };
    a.iter()
        .zip(b)
        .zip(p)
        .map(|((x, y), q)| {
            let d = q - (x + t * (y - x));
            d * d
        })
        .sum::<f64>()
        .sqrt()
}

/// Entropy min-max normalised to [0, 1] per episode (a constant curve gives zeros: no budget).
pub fn normalised_entropy(entropy: &[f64]) -> Vec<f64> {
    let (lo, hi) = entropy
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &v| {
            (l.min(v), h.max(v))
        });
    if !(hi - lo).is_finite() || hi <= lo {
        return vec![0.0; entropy.len()];
    }
    entropy.iter().map(|v| (v - lo) / (hi - lo)).collect()
}

/// The waypoints (frames > 0, ending at the last frame) of the fewest allowed segments from
/// frame 0, for per-frame budgets `tau`. Among equally short paths the longer last segment wins.
pub fn waypoints(
    trajectory: &[Vec<f64>],
    tau: &[f64],
    config: &AweConfig,
) -> Result<Vec<usize>, CoreError> {
    let t = trajectory.len();
    if tau.len() != t {
        return Err(CoreError::Shape(format!(
            "AWE: {} budgets for {t} frames",
            tau.len()
        )));
    }
    if config.max_gap == 0 {
        return Err(CoreError::Config("AWE: max_gap must be ≥ 1".into()));
    }
    if t < 2 {
        return Ok((t == 1).then_some(0).into_iter().collect());
    }
    let allowed = |k: usize, i: usize| {
        (k + 1..i).all(|j| {
            point_segment_distance(&trajectory[j], &trajectory[k], &trajectory[i]) <= tau[j]
        })
    };
    let mut cost = vec![usize::MAX; t];
    let mut from = vec![0usize; t];
    cost[0] = 0;
    for i in 1..t {
        // Farthest first, so a tie keeps the longer segment.
        for k in i.saturating_sub(config.max_gap)..i {
            if cost[k] != usize::MAX && cost[k] + 1 < cost[i] && allowed(k, i) {
                cost[i] = cost[k] + 1;
                from[i] = k;
            }
        }
    }
    let mut out = vec![t - 1];
    let mut i = t - 1;
    while from[i] != 0 {
        i = from[i];
        out.push(i);
    }
    out.reverse();
    Ok(out)
}

/// AWE*'s waypoints of one episode at a given η.
pub fn awe_star(
    trajectory: &[Vec<f64>],
    entropy: &[f64],
    eta: f64,
    config: &AweConfig,
) -> Result<Vec<usize>, CoreError> {
    if entropy.len() != trajectory.len() {
        return Err(CoreError::Shape(format!(
            "AWE: entropy of {} frames for a trajectory of {}",
            entropy.len(),
            trajectory.len()
        )));
    }
    let tau: Vec<f64> = normalised_entropy(entropy)
        .iter()
        .map(|h| eta * config.scale * h)
        .collect();
    waypoints(trajectory, &tau, config)
}

/// The smallest η (to a relative 1e-6) whose waypoints over all episodes number at most
/// frames / `speedup`, and those waypoints. Waypoints only get fewer as η grows (every budget
/// grows, so every allowed segment stays allowed).
pub fn bisect_eta(
    episodes: &[(Vec<Vec<f64>>, Vec<f64>)],
    speedup: f64,
    config: &AweConfig,
) -> Result<(f64, Vec<Vec<usize>>), CoreError> {
    if !speedup.is_finite() || speedup < 1.0 {
        return Err(CoreError::Config(format!(
            "AWE: target speed-up must be ≥ 1, found {speedup}"
        )));
    }
    let frames: usize = episodes.iter().map(|(x, _)| x.len()).sum();
    let target = frames as f64 / speedup;
    let solve = |eta: f64| -> Result<(usize, Vec<Vec<usize>>), CoreError> {
        let w = episodes
            .iter()
            .map(|(x, h)| awe_star(x, h, eta, config))
            .collect::<Result<Vec<_>, _>>()?;
        Ok((w.iter().map(Vec::len).sum(), w))
    };
    let (n0, w0) = solve(0.0)?;
    if n0 as f64 <= target {
        return Ok((0.0, w0));
    }
    let mut hi = 1e-3;
    let mut best = loop {
        let (n, w) = solve(hi)?;
        if n as f64 <= target {
            break w;
        }
        if hi > 1e9 {
            return Err(CoreError::Config(format!(
                "AWE: no η reaches {speedup}× (gaps of at most {} frames)",
                config.max_gap
            )));
        }
        hi *= 2.0;
    };
    let mut lo = 0.0;
    while hi - lo > 1e-6 * hi {
        let mid = 0.5 * (lo + hi);
        let (n, w) = solve(mid)?;
        if n as f64 <= target {
            hi = mid;
            best = w;
        } else {
            lo = mid;
        }
    }
    Ok((hi, best))
}

/// The plan of an episode from its waypoints: frame s targets the next K waypoints after s
/// (padded with the last frame); the last frame targets itself.
pub fn waypoint_plan(frames: usize, waypoints: &[usize], chunk: usize) -> EpisodePlan {
    let mut indices = Vec::with_capacity(frames * chunk);
    let mut pad = Vec::with_capacity(frames * chunk);
    for s in 0..frames {
        let first = waypoints.partition_point(|&w| w <= s);
        let mut next: Vec<usize> = waypoints[first..].iter().copied().take(chunk).collect();
        if next.is_empty() {
            next.push(frames - 1);
        }
        for j in 0..chunk {
            match next.get(j) {
                Some(&w) => {
                    indices.push(w);
                    pad.push(false);
                }
                None => {
                    indices.push(frames - 1);
                    pad.push(true);
                }
            }
        }
    }
    EpisodePlan {
        chunk,
        indices,
        pad,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distance_to_a_segment_by_hand() {
        // (1, 1) to the segment (0,0)–(2,0): 1; beyond the end (3, 0): 1; degenerate segment.
        assert_eq!(
            point_segment_distance(&[1.0, 1.0], &[0.0, 0.0], &[2.0, 0.0]),
            1.0
        );
        assert_eq!(
            point_segment_distance(&[3.0, 0.0], &[0.0, 0.0], &[2.0, 0.0]),
            1.0
        );
        assert_eq!(
            point_segment_distance(&[3.0, 4.0], &[0.0, 0.0], &[0.0, 0.0]),
            5.0
        );
    }

    /// A 1-D path, straight up for frames 0–5, a corner at 5, straight down 5–10:
    /// x = 0 1 2 3 4 5 4 3 2 1 0.
    fn corner() -> Vec<Vec<f64>> {
        [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 4.0, 3.0, 2.0, 1.0, 0.0]
            .iter()
            .map(|&v| vec![v])
            .collect()
    }

    #[test]
    fn waypoints_of_a_hand_worked_trajectory() {
        let x = corner();
        let c = AweConfig::default();
        // No budget: no segment may have the corner inside, so 5 is a waypoint; 0→5 and 5→10
        // take two segments of ≤ 4 frames each. Ties keep the farthest start: 5 comes from 1,
        // 10 from 6.
        assert_eq!(waypoints(&x, &[0.0; 11], &c).unwrap(), vec![1, 5, 6, 10]);
        // A budget at the corner (1 at frames 4 and 6, 2 at 5) lets a segment cut it: 2→6
        // (x 2 → 4) leaves frame 5 at distance 1. Three segments: 0→2→6→10.
        let mut tau = vec![0.0; 11];
        tau[4] = 1.0;
        tau[5] = 2.0;
        tau[6] = 1.0;
        assert_eq!(waypoints(&x, &tau, &c).unwrap(), vec![2, 6, 10]);
        // Gaps of at most 2 frames: 5 segments whatever the budget.
        let c2 = AweConfig {
            max_gap: 2,
            scale: 0.4,
        };
        assert_eq!(
            waypoints(&x, &[f64::INFINITY; 11], &c2).unwrap(),
            vec![2, 4, 6, 8, 10]
        );
        assert!(waypoints(&x, &[0.0; 3], &c).is_err());
    }

    #[test]
    fn entropy_scales_the_budget_and_bisection_halves_the_length() {
        // A noisy line: every interior frame 0.1 off it.
        let x: Vec<Vec<f64>> = (0..40)
            .map(|t| vec![t as f64, if t % 2 == 1 { 0.1 } else { 0.0 }])
            .collect();
        let c = AweConfig::default();
        let flat = vec![1.0; 40];
        // Constant entropy normalises to zeros: no budget, and no two frames of the zig-zag
        // have the ones between them on their segment, so every frame is a waypoint.
        assert_eq!(awe_star(&x, &flat, 10.0, &c).unwrap().len(), 39);
        // High entropy in the first half gives budget there only.
        let h: Vec<f64> = (0..40).map(|t| if t < 20 { 1.0 } else { 0.0 }).collect();
        let w = awe_star(&x, &h, 1.0, &c).unwrap();
        assert!(w.iter().filter(|&&i| i < 20).count() <= 6, "{w:?}");
        assert!(w.iter().filter(|&&i| i >= 20).count() >= 19, "{w:?}");
        // Bisection: the smallest η giving at most 40 / 2 waypoints.
        let h: Vec<f64> = (0..40).map(|t| (t % 7) as f64).collect();
        let (eta, ws) = bisect_eta(&[(x.clone(), h.clone())], 2.0, &c).unwrap();
        assert!(ws[0].len() <= 20, "{}", ws[0].len());
        let below = awe_star(&x, &h, eta * 0.99, &c).unwrap();
        assert!(below.len() > 20, "η is the smallest: {}", below.len());
    }

    #[test]
    fn waypoint_plan_targets_the_next_waypoints() {
        let p = waypoint_plan(9, &[2, 6, 8], 2);
        assert_eq!(p.chunk_of(0), (&[2, 6][..], &[false, false][..]));
        assert_eq!(p.chunk_of(2), (&[6, 8][..], &[false, false][..]));
        assert_eq!(p.chunk_of(7), (&[8, 8][..], &[false, true][..]));
        assert_eq!(p.chunk_of(8), (&[8, 8][..], &[false, true][..]));
        // The walk from frame 0 shows 0, 3, 7.
        assert_eq!(p.walk_observations(), vec![0, 3, 7]);
    }
}
