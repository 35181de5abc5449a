//! From an entropy curve to precision/casual labels (paper §3.2 "Entropy preprocessing" and
//! "Clustering for precision labeling").
//!
//! entropy → z-score → Isolation Forest flags → neighbour replacement → z-score again →
//! points (z(t), z(H)) → HDBSCAN → precision rule → [smoothing] → [anticipation] → one
//! [`Phase`] per frame.

use serde::{Deserialize, Serialize};

use crate::error::CoreError;
use crate::hdbscan::{hdbscan, HdbscanConfig, NOISE};
use crate::outliers::{isolation_forest_flags, replace_outliers, IsolationForestConfig};
use crate::stats::zscore;

/// The phase of a frame; stored as 0 (precision) / 1 (casual), as the official label files.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(into = "u8", try_from = "u8")]
pub enum Phase {
    /// Low entropy: grasping, inserting — down-sampled at r_low.
    Precision = 0,
    /// High entropy: free-air motion — down-sampled at r_high.
    Casual = 1,
}

impl From<Phase> for u8 {
    fn from(p: Phase) -> u8 {
        p as u8
    }
}

impl TryFrom<u8> for Phase {
    type Error = String;
    fn try_from(v: u8) -> Result<Self, String> {
        match v {
            0 => Ok(Phase::Precision),
            1 => Ok(Phase::Casual),
            other => Err(format!(
                "a phase label is 0 (precision) or 1 (casual), found {other}"
            )),
        }
    }
}

/// Which clusters become the precision set P.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PrecisionRule {
    /// The paper: clusters whose mean z-entropy < 0; noise and other clusters are casual.
    Paper,
    /// Official ALOHA code: frames 0–49 forced to noise, then clusters with *any* z-entropy < 0.
    OfficialAloha,
    /// Official BiGym code: clusters cut into ≤ 25-frame pieces in time order, then any z-entropy < 1.
    OfficialBigym,
}

impl PrecisionRule {
    /// Whether the code this rule reproduces cleans outliers first (ALOHA does not).
    pub fn default_outliers(self) -> bool {
        !matches!(self, PrecisionRule::OfficialAloha)
    }

    /// The z-entropy a cluster's mean (paper) or any member (official code) must fall below.
    pub fn default_cut(self) -> f64 {
        match self {
            PrecisionRule::Paper | PrecisionRule::OfficialAloha => 0.0,
            PrecisionRule::OfficialBigym => 1.0,
        }
    }

    /// The cut in force: `cut` where one is set ([`SegmentConfig::cut`]), else the rule's own.
    pub fn effective_cut(self, cut: Option<f64>) -> f64 {
        cut.unwrap_or(self.default_cut())
    }
}

/// Settings of the segmentation stage.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SegmentConfig {
    /// Outlier cleaning before clustering; `None` skips it.
    pub outliers: Option<IsolationForestConfig>,
    /// Clustering settings.
    pub hdbscan: HdbscanConfig,
    /// How clusters become precision.
    pub rule: PrecisionRule,
    /// Frames before each precision phase also labelled precision (0: the paper). The proxy's
    /// spread falls only once the gripper is near its target, so its precision phases start
    /// later than the slow-down that precedes a grasp; see [`anticipate`].
    #[serde(default, skip_serializing_if = "crate::is_default")]
    pub anticipation: usize,
    /// The rule's z-entropy cut (None: the rule's own, [`PrecisionRule::default_cut`]). Above
    /// 0 the paper's rule also takes clusters a little above the episode's mean entropy.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cut: Option<f64>,
    /// Temporal smoothing of the rule's labels (None: the paper's labels). HDBSCAN clusters
    /// (time, entropy) points, so one precision phase often comes out as several pieces split
    /// by a few casual frames, with short precision islands in free motion; see [`smooth`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub smoothing: Option<Smoothing>,
}

/// [`smooth`]'s two lengths, in frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Smoothing {
    /// Casual runs of at most this many frames between two precision frames become precision.
    pub close_gap: usize,
    /// Then precision runs shorter than this become casual.
    pub min_precision: usize,
}

/// Closes casual gaps of at most `close_gap` frames that lie between two precision frames,
/// then turns precision runs shorter than `min_precision` frames casual. Casual runs at the
/// episode's ends are never gaps, so a phase is not extended to frame 0 or the last frame.
pub fn smooth(labels: &mut [Phase], s: Smoothing) {
    let runs = |labels: &[Phase]| {
        let mut out = Vec::new();
        let mut start = 0;
        for t in 1..=labels.len() {
            if t == labels.len() || labels[t] != labels[start] {
                out.push((labels[start], start, t));
                start = t;
            }
        }
        out
    };
    for (p, a, b) in runs(labels) {
        if p == Phase::Casual && a > 0 && b < labels.len() && b - a <= s.close_gap {
            labels[a..b].fill(Phase::Precision);
        }
    }
    for (p, a, b) in runs(labels) {
        if p == Phase::Precision && b - a < s.min_precision {
            labels[a..b].fill(Phase::Casual);
        }
    }
}

impl Default for SegmentConfig {
    fn default() -> Self {
        Self {
            outliers: Some(IsolationForestConfig::default()),
            hdbscan: HdbscanConfig::default(),
            rule: PrecisionRule::Paper,
            anticipation: 0,
            cut: None,
            smoothing: None,
        }
    }
}

/// Labels precision every frame within `frames` before a precision frame: each precision phase
/// starts `frames` earlier (clipped at frame 0); ends and casual phases further away stay.
pub fn anticipate(labels: &mut [Phase], frames: usize) {
    if frames == 0 {
        return;
    }
    // Walking backwards, `left` counts the frames still to mark before the last precision seen.
    let mut left = 0usize;
    for p in labels.iter_mut().rev() {
        if *p == Phase::Precision {
            left = frames;
        } else if left > 0 {
            *p = Phase::Precision;
            left -= 1;
        }
    }
}

/// Which way a gripper's command moves as the gripper closes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum GripperCloses {
    /// ALOHA's normalised command (1 open, 0 closed), LeRobot's ALOHA sets.
    Falls,
    /// robosuite's (−1 open, +1 closed), robomimic's.
    Rises,
}

/// A command step smaller than this does not count as moving: holding still, or the
/// rounding of a recorded command.
pub const GRIPPER_STEP: f64 = 1e-3;

/// The closings of one gripper: maximal `[first, end)` frame ranges over which its command
/// moves the closing way by more than [`GRIPPER_STEP`] every frame (`end` is the frame after
/// the last that moved, so a closing of steps t → t+1 … u−1 → u spans t..=u).
pub fn gripper_closings(command: &[f64], closes: GripperCloses) -> Vec<(usize, usize)> {
    let sign = match closes {
        GripperCloses::Falls => -1.0,
        GripperCloses::Rises => 1.0,
    };
    let moving = |t: usize| sign * (command[t + 1] - command[t]) > GRIPPER_STEP;
    let mut out = Vec::new();
    let mut t = 0;
    while t + 1 < command.len() {
        if moving(t) {
            let mut u = t;
            while u + 1 < command.len() && moving(u) {
                u += 1;
            }
            out.push((t, u + 1));
            t = u;
        } else {
            t += 1;
        }
    }
    out
}

/// The gripper guard: every frame from `window` frames before each closing of a gripper to
/// its last frame becomes precision (the other labels stay). A grasp is the canonical
/// precision phase, and the entropy labels miss some outright (transfer's reported seed 2
/// left 20 of 50 grasps almost unlabelled); the gripper's command says where they are
/// without a simulator.
pub fn guard_closings(labels: &mut [Phase], closings: &[(usize, usize)], window: usize) {
    for &(first, end) in closings {
        let end = end.min(labels.len());
        labels[first.saturating_sub(window).min(end)..end].fill(Phase::Precision);
    }
}

/// A closing whose frames are labelled precision less often than this is one the labels miss.
pub const MISSED_CLOSING: f64 = 0.2;

/// The share of each closing's frames labelled precision. It says whether the labels find the
/// grasps without any recorded phase: on our benchmark the closed loop lost most where many
/// closings were missed (BENCHMARKS.md, "The gripper guard's selection closed loop").
pub fn closing_coverage(labels: &[Phase], closings: &[(usize, usize)]) -> Vec<f64> {
    closings
        .iter()
        .filter_map(|&(first, end)| {
            let frames = labels.get(first..end.min(labels.len()))?;
            (!frames.is_empty()).then(|| {
                frames.iter().filter(|&&p| p == Phase::Precision).count() as f64
                    / frames.len() as f64
            })
        })
        .collect()
}

/// Everything segmentation derives for one episode (kept for plots and inspection).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Segmentation {
    /// Frames the Isolation Forest replaced.
    pub outliers: Vec<bool>,
    /// The cleaned, re-z-scored entropy that clustering saw (column 1 of the points).
    pub z_entropy: Vec<f64>,
    /// HDBSCAN labels (−1 noise), before the precision rule.
    pub clusters: Vec<i32>,
    /// One phase per frame.
    pub labels: Vec<Phase>,
}

/// Segments one episode's entropy curve.
pub fn segment(entropy: &[f64], config: &SegmentConfig) -> Result<Segmentation, CoreError> {
    if let Some(i) = entropy.iter().position(|v| !v.is_finite()) {
        return Err(CoreError::NonFinite(format!(
            "entropy[{i}] is {}",
            entropy[i]
        )));
    }
    let t = entropy.len();
    let z = zscore(entropy);
    let (outliers, z_entropy) = match &config.outliers {
        Some(cfg) => {
            let flags = isolation_forest_flags(&z, cfg)?;
            let cleaned = replace_outliers(&z, &flags);
            (flags, zscore(&cleaned))
        }
        None => (vec![false; t], z),
    };
    let time: Vec<f64> = zscore(&(0..t).map(|i| i as f64).collect::<Vec<_>>());
    let points: Vec<f64> = time
        .iter()
        .zip(&z_entropy)
        .flat_map(|(&a, &b)| [a, b])
        .collect();
    let mut clusters = hdbscan(&points, 2, &config.hdbscan)?;
    let cut = config.rule.effective_cut(config.cut);
    let mut labels = apply_rule(&mut clusters, &z_entropy, config.rule, cut);
    if let Some(s) = config.smoothing {
        smooth(&mut labels, s);
    }
    anticipate(&mut labels, config.anticipation);
    Ok(Segmentation {
        outliers,
        z_entropy,
        clusters,
        labels,
    })
}

/// Applies a precision rule with its z-entropy `cut` ([`PrecisionRule::default_cut`] is the
/// paper's and the code's). The official rules edit the cluster labels first (ALOHA: frames
/// 0–49 become noise; BiGym: clusters are split), and those edits are kept in `clusters`.
pub fn apply_rule(
    clusters: &mut [i32],
    z_entropy: &[f64],
    rule: PrecisionRule,
    cut: f64,
) -> Vec<Phase> {
    match rule {
        PrecisionRule::OfficialAloha => {
            for c in clusters.iter_mut().take(50) {
                *c = NOISE;
            }
        }
        PrecisionRule::OfficialBigym => split_large_clusters(clusters, 25),
        PrecisionRule::Paper => {}
    }
    let n_clusters = clusters
        .iter()
        .copied()
        .max()
        .map_or(0, |m| (m + 1).max(0) as usize);
    let mut sum = vec![0.0; n_clusters];
    let mut count = vec![0usize; n_clusters];
    let mut min = vec![f64::INFINITY; n_clusters];
    for (&c, &z) in clusters.iter().zip(z_entropy) {
        if c >= 0 {
            let c = c as usize;
            sum[c] += z;
            count[c] += 1;
            min[c] = min[c].min(z);
        }
    }
    let precise: Vec<bool> = (0..n_clusters)
        .map(|c| match rule {
            PrecisionRule::Paper => count[c] > 0 && sum[c] / (count[c] as f64) < cut,
            PrecisionRule::OfficialAloha | PrecisionRule::OfficialBigym => min[c] < cut,
        })
        .collect();
    clusters
        .iter()
        .map(|&c| {
            if c >= 0 && precise[c as usize] {
                Phase::Precision
            } else {
                Phase::Casual
            }
        })
        .collect()
}

/// BiGym's `split_large_clusters`: members of each cluster with more than `max_size` frames, in
/// time order, are cut into consecutive groups of `max_size`, each given a new id.
fn split_large_clusters(clusters: &mut [i32], max_size: usize) {
    let original_max = clusters.iter().copied().max().unwrap_or(NOISE);
    let mut next = original_max + 1;
    for k in 0..=original_max {
        let members: Vec<usize> = (0..clusters.len()).filter(|&i| clusters[i] == k).collect();
        if members.len() <= max_size {
            continue;
        }
        for group in members.chunks(max_size) {
            for &i in group {
                clusters[i] = next;
            }
            next += 1;
        }
    }
}

/// Precision within ±`window` frames of every event, casual elsewhere (the contact oracle's
/// labels, with the frames where the object contacts change as events).
pub fn window_labels(events: &[bool], window: usize) -> Vec<Phase> {
    let n = events.len();
    let mut out = vec![Phase::Casual; n];
    for (t, _) in events.iter().enumerate().filter(|(_, &e)| e) {
        for p in &mut out[t.saturating_sub(window)..(t + window + 1).min(n)] {
            *p = Phase::Precision;
        }
    }
    out
}

/// The smallest window whose labels' precision share over all episodes is closest to `share`
/// (searched up to the longest episode).
pub fn window_for_share(events: &[Vec<bool>], share: f64) -> usize {
    let frames: usize = events.iter().map(Vec::len).sum();
    let longest = events.iter().map(Vec::len).max().unwrap_or(0);
    let share_of = |w: usize| {
        let p: usize = events
            .iter()
            .map(|e| {
                window_labels(e, w)
                    .iter()
                    .filter(|&&p| p == Phase::Precision)
                    .count()
            })
            .sum();
        p as f64 / frames.max(1) as f64
    };
    let mut best = (f64::INFINITY, 0);
    for w in 0..=longest {
        let d = (share_of(w) - share).abs();
        if d < best.0 {
            best = (d, w);
        }
    }
    best.1
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn anticipation_starts_each_precision_phase_earlier() {
        use Phase::{Casual as C, Precision as P};
        let mut l = vec![C, C, C, C, P, P, C, C, C, P, C];
        anticipate(&mut l, 2);
        // Frames 2–3 before the phase at 4–5, 7–8 before frame 9; the ends (6, 10) stay casual.
        assert_eq!(l, vec![C, C, P, P, P, P, C, P, P, P, C]);
        let mut l = vec![C, C, P, C];
        anticipate(&mut l, 5);
        assert_eq!(l, vec![P, P, P, C], "clipped at frame 0");
        let before = vec![C, P, C];
        let mut l = before.clone();
        anticipate(&mut l, 0);
        assert_eq!(l, before);
        // A gap shorter than the anticipation is filled: the two phases merge.
        let mut l = vec![P, C, C, P];
        anticipate(&mut l, 3);
        assert_eq!(l, vec![P, P, P, P]);
    }

    #[test]
    fn gripper_guard_by_hand() {
        use Phase::{Casual as C, Precision as P};
        // Opens 0 → 1 (frames 0–2), holds, closes 1 → 0 over steps 5→6→7, holds; a step of
        // 5e-4 (frame 8 → 9) is rounding, not a closing.
        let cmd = [
            0.0, 0.5, 1.0, 1.0, 1.0, 1.0, 0.5, 0.0, 0.0, -0.0005, -0.0005,
        ];
        assert_eq!(gripper_closings(&cmd, GripperCloses::Falls), vec![(5, 8)]);
        assert_eq!(gripper_closings(&cmd, GripperCloses::Rises), vec![(0, 3)]);
        let mut l = vec![C; cmd.len()];
        guard_closings(&mut l, &[(5, 8)], 2);
        // Frames 3–4 (the window) and 5–7 (the closing).
        assert_eq!(l, vec![C, C, C, P, P, P, P, P, C, C, C]);
        // Clipped at frame 0 and at the end; precision elsewhere stays.
        let mut l = vec![C, C, C, P];
        guard_closings(&mut l, &[(1, 9)], 5);
        assert_eq!(l, vec![P, P, P, P]);
        let mut l = vec![P, C, C, C];
        guard_closings(&mut l, &[], 5);
        assert_eq!(l, vec![P, C, C, C]);
        // A closing still moving at the last frame ends there.
        assert_eq!(
            gripper_closings(&[1.0, 1.0, 0.6, 0.2], GripperCloses::Falls),
            vec![(1, 4)]
        );
        // Coverage: 2 of closing 1's 4 frames, none of closing 2's, clipped at the end; a
        // closing past the labels counts nothing.
        let l = vec![C, P, P, C, C, C, C, C, P];
        assert_eq!(
            closing_coverage(&l, &[(0, 4), (4, 6), (7, 20), (12, 14)]),
            vec![0.5, 0.0, 0.5]
        );
        assert!(closing_coverage(&l, &[]).is_empty());
    }

    #[test]
    fn smoothing_closes_gaps_then_drops_short_runs() {
        use Phase::{Casual as C, Precision as P};
        let s = |close_gap, min_precision| Smoothing {
            close_gap,
            min_precision,
        };
        // Runs: C×2 | P×3 | C×2 (gap) | P×2 | C×4 | P×1 (island) | C×1.
        let before = vec![C, C, P, P, P, C, C, P, P, C, C, C, C, P, C];
        // Gap 2 closes 5–6 (not the 4-frame one, nor the ends); islands < 3 frames go: frame 13.
        let mut l = before.clone();
        smooth(&mut l, s(2, 3));
        assert_eq!(l, vec![C, C, P, P, P, P, P, P, P, C, C, C, C, C, C]);
        // Without closing, the 2-frame piece is an island too.
        let mut l = before.clone();
        smooth(&mut l, s(0, 3));
        assert_eq!(l, vec![C, C, P, P, P, C, C, C, C, C, C, C, C, C, C]);
        // Gap 4 merges 2–13 into one phase, which survives min 12 (12 frames) but not 13.
        let mut l = before.clone();
        smooth(&mut l, s(4, 12));
        assert_eq!(&l[2..14], &[P; 12]);
        assert_eq!((l[1], l[14]), (C, C));
        let mut l = before.clone();
        smooth(&mut l, s(4, 13));
        assert_eq!(l, vec![C; 15]);
        // (0, 0) and (0, 1) change nothing; an all-casual or empty episode stays as it is.
        for k in [s(0, 0), s(0, 1)] {
            let mut l = before.clone();
            smooth(&mut l, k);
            assert_eq!(l, before);
        }
        let mut l = vec![C; 4];
        smooth(&mut l, s(10, 10));
        assert_eq!(l, vec![C; 4]);
        smooth(&mut [], s(10, 10));
    }

    #[test]
    fn window_labels_by_hand() {
        use Phase::{Casual as C, Precision as P};
        let mut e = vec![false; 10];
        e[3] = true;
        e[9] = true;
        assert_eq!(window_labels(&e, 1), vec![C, C, P, P, P, C, C, C, P, P]);
        assert_eq!(window_labels(&e, 0), vec![C, C, C, P, C, C, C, C, C, P]);
        // Shares: W 0 → 2/10, W 1 → 5/10, W 2 → 8/10 (frames 1–5 and 7–9).
        assert_eq!(window_for_share(&[e.clone()], 0.5), 1);
        assert_eq!(window_for_share(&[e.clone()], 0.75), 2);
        assert_eq!(window_for_share(&[e], 0.0), 0);
    }

    #[test]
    fn paper_rule_uses_the_mean() {
        // Cluster 0: z = [-1, 0.5] (mean −0.25 → precision); cluster 1: z = [-0.1, 0.5] (mean 0.2).
        let mut c = vec![0, 0, 1, 1, NOISE];
        let z = [-1.0, 0.5, -0.1, 0.5, -3.0];
        let labels = apply_rule(&mut c, &z, PrecisionRule::Paper, 0.0);
        use Phase::*;
        assert_eq!(labels, vec![Precision, Precision, Casual, Casual, Casual]);
        // A cut of 0.25 also takes cluster 1 (mean 0.2); noise stays casual at any cut.
        let mut c = vec![0, 0, 1, 1, NOISE];
        let labels = apply_rule(&mut c, &z, PrecisionRule::Paper, 0.25);
        assert_eq!(
            labels,
            vec![Precision, Precision, Precision, Precision, Casual]
        );
        // Below −0.25 neither cluster qualifies.
        let labels = apply_rule(&mut c, &z, PrecisionRule::Paper, -0.3);
        assert_eq!(labels, vec![Casual; 5]);
        // Official ALOHA: any point < 0 → both clusters precision (no frame ≥ 50 here is forced).
        let mut c2: Vec<i32> = std::iter::repeat_n(NOISE, 50)
            .chain([0, 0, 1, 1, NOISE])
            .collect();
        let z2: Vec<f64> = std::iter::repeat_n(-5.0, 50).chain(z).collect();
        let l2 = apply_rule(&mut c2, &z2, PrecisionRule::OfficialAloha, 0.0);
        assert_eq!(
            &l2[50..],
            &[Precision, Precision, Precision, Precision, Casual]
        );
        assert!(l2[..50].iter().all(|&p| p == Casual));
    }

    #[test]
    fn aloha_forces_first_50_frames_to_noise() {
        let mut c = vec![0; 60];
        let z = vec![-1.0; 60];
        let labels = apply_rule(&mut c, &z, PrecisionRule::OfficialAloha, 0.0);
        assert!(labels[..50].iter().all(|&p| p == Phase::Casual));
        assert!(labels[50..].iter().all(|&p| p == Phase::Precision));
        assert!(c[..50].iter().all(|&x| x == NOISE));
    }

    #[test]
    fn bigym_splits_then_thresholds_at_one() {
        // 30 frames of cluster 0: the first 25 have z ≥ 1 except none; the last 5 contain 0.9.
        let mut c = vec![0; 30];
        let mut z = vec![2.0; 30];
        z[27] = 0.9;
        let labels = apply_rule(&mut c, &z, PrecisionRule::OfficialBigym, 1.0);
        assert!(labels[..25].iter().all(|&p| p == Phase::Casual));
        assert!(labels[25..].iter().all(|&p| p == Phase::Precision));
        assert_eq!((c[0], c[29]), (1, 2));
    }

    #[test]
    fn segments_a_planted_low_entropy_window() {
        // 300 frames: entropy 3 ± noise, with a low plateau 0.5 on frames 120..180 and two spikes.
        let mut h: Vec<f64> = (0..300)
            .map(|i| 3.0 + 0.2 * ((i as f64) * 1.7).sin())
            .collect();
        for v in &mut h[120..180] {
            *v = 0.5 + 0.05 * (*v - 3.0);
        }
        h[30] = 12.0;
        h[250] = -6.0;
        let seg = segment(&h, &SegmentConfig::default()).unwrap();
        assert!(seg.outliers[30] && seg.outliers[250]);
        let precision: Vec<usize> = (0..300)
            .filter(|&i| seg.labels[i] == Phase::Precision)
            .collect();
        let inside = precision
            .iter()
            .filter(|&&i| (120..180).contains(&i))
            .count();
        assert!(inside >= 55, "only {inside} of 60 planted frames found");
        assert!(
            precision.len() - inside <= 5,
            "{} false precision frames",
            precision.len() - inside
        );
    }

    #[test]
    fn phase_serialises_as_int() {
        assert_eq!(
            serde_json::to_string(&vec![Phase::Precision, Phase::Casual]).unwrap(),
            "[0,1]"
        );
        assert!(serde_json::from_str::<Phase>("2").is_err());
    }
}
