//! The acceleration plan: for each frame, the source frames of its accelerated target chunk
//! (paper Algorithm 1, `piecewise_downsample_actions`), and replicate-before-downsample.
//!
//! The `paper` walk starts at the virtual position t−1 (the frame before the observation) and
//! repeats: if the next r_high frames are all casual, advance r_high, else r_low; the landing
//! frame's action is the next target. Starting at t−1 makes one step of stride r reach the pose
//! the demonstration reaches after r steps (`a[t+r−1]` is the target that brings the robot to
//! frame t+r). The last step is shortened to end exactly on the final frame, so every frame has
//! at least one real target and the demonstration's final pose is reached; targets after that
//! are padding. The walk is Markov — the chunk of the frame after a target continues the chunk
//! — which is what makes replicate-before-downsample exact ([`replicate_before_downsample`]).
//!
//! The official index walks (`shared/reference/official-code.md` §5.1–5.2) are named options,
//! first-step quirks included. One deliberate difference: where the ALOHA walk runs out before K
//! targets (short episodes only), the official code trains on zero actions marked *unpadded*;
//! we mark them padded.

use serde::{Deserialize, Serialize};

use crate::error::CoreError;
use crate::segment::Phase;

/// Which index walk builds a chunk.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Walk {
    /// Algorithm 1 (see the module docs).
    Paper,
    /// `process_action_label` of the official ALOHA code.
    OfficialAloha,
    /// `downsample_action_with_labels` of the official BiGym code.
    OfficialBigym,
}

/// Settings of the plan stage.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct PlanConfig {
    /// Stride in precision phases (paper default 2).
    pub r_low: usize,
    /// Stride in casual phases (paper default 4).
    pub r_high: usize,
    /// Target chunk length K of the accelerated policy.
    pub chunk: usize,
    /// The index walk.
    pub walk: Walk,
    /// Frames before each precision phase that are also walked at r_low (paper walk only): the
    /// walk takes an r_high stride only when the next r_high + `lead` frames are all casual.
    /// Labels from the proxy's entropy start a precision phase late (~25 frames at 50 Hz on our
    /// demonstrations), and an arm that lags its commands must slow down before it arrives.
    #[serde(default, skip_serializing_if = "crate::is_default")]
    pub lead: usize,
}

impl PlanConfig {
    fn validate(&self) -> Result<(), CoreError> {
        if self.r_low == 0 || self.r_high < self.r_low {
            return Err(CoreError::Config(format!(
                "strides need 1 ≤ r_low ≤ r_high, found r_low {} and r_high {}",
                self.r_low, self.r_high
            )));
        }
        if self.chunk == 0 {
            return Err(CoreError::Config("chunk must be ≥ 1, found 0".into()));
        }
        if self.walk != Walk::Paper && (self.r_low, self.r_high) != (2, 4) {
            return Err(CoreError::Config(format!(
                "the official walks hard-code r_low 2 and r_high 4, found {} and {}; use the paper walk for other rates",
                self.r_low, self.r_high
            )));
        }
        if self.walk != Walk::Paper && self.lead != 0 {
            return Err(CoreError::Config(format!(
                "a precision lead ({} frames) needs the paper walk",
                self.lead
            )));
        }
        if self.walk == Walk::OfficialBigym && self.chunk < 3 {
            return Err(CoreError::Config(format!(
                "the BiGym walk needs chunk ≥ 3, found {}",
                self.chunk
            )));
        }
        Ok(())
    }
}

/// Source-frame targets of every frame's chunk; `indices[t * chunk + k]` is the k-th target of
/// frame t (clamped to the last frame where padded), `pad` marks targets past the episode's data.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct EpisodePlan {
    /// K.
    pub chunk: usize,
    /// `[T × K]` source frame indices.
    pub indices: Vec<usize>,
    /// `[T × K]` padding mask.
    pub pad: Vec<bool>,
}

impl EpisodePlan {
    /// Number of frames T.
    pub fn frames(&self) -> usize {
        self.indices.len() / self.chunk
    }
    /// Targets and pad mask of frame t.
    pub fn chunk_of(&self, t: usize) -> (&[usize], &[bool]) {
        let r = t * self.chunk..(t + 1) * self.chunk;
        (&self.indices[r.clone()], &self.pad[r])
    }

    /// The observation frames of the single accelerated episode that starts at frame 0: frame
    /// 0, then one past each first target. Training on these alone is the ablation without
    /// replicate-before-downsample (every other observation of the source is never shown).
    pub fn walk_observations(&self) -> Vec<usize> {
        let mut out = Vec::new();
        let mut obs = 0;
        while obs < self.frames() {
            out.push(obs);
            let (idx, pad) = self.chunk_of(obs);
            if pad[0] || idx[0] < obs {
                break;
            }
            obs = idx[0] + 1;
        }
        out
    }
}

/// Plans every frame of one episode.
pub fn plan_episode(labels: &[Phase], config: &PlanConfig) -> Result<EpisodePlan, CoreError> {
    config.validate()?;
    if labels.is_empty() {
        return Err(CoreError::Shape(
            "cannot plan an episode with 0 frames".into(),
        ));
    }
    let t_len = labels.len();
    let k = config.chunk;
    let mut indices = Vec::with_capacity(t_len * k);
    let mut pad = Vec::with_capacity(t_len * k);
    for s in 0..t_len {
        let targets = walk_from(labels, s, config, k);
        for j in 0..k {
            match targets.get(j) {
                Some(&idx) if idx < t_len => {
                    indices.push(idx);
                    pad.push(false);
                }
                _ => {
                    indices.push(t_len - 1);
                    pad.push(true);
                }
            }
        }
    }
    Ok(EpisodePlan {
        chunk: k,
        indices,
        pad,
    })
}

/// Up to `max_len` absolute target frames of the walk for observation frame `s`; an index ≥ T
/// is padding (the official ALOHA walk runs into its padded label array).
pub fn walk_from(labels: &[Phase], s: usize, config: &PlanConfig, max_len: usize) -> Vec<usize> {
    match config.walk {
        Walk::Paper => paper_walk(labels, s, config, max_len),
        Walk::OfficialAloha => aloha_walk(labels, s, max_len),
        // BiGym's walk is defined by its chunk length (its last two targets are the stride-1
        // tail); the whole-episode walk (`usize::MAX`) is the chunk that reaches the end.
        Walk::OfficialBigym => bigym_walk(labels, s, max_len.max(3)),
    }
}

fn paper_walk(labels: &[Phase], s: usize, config: &PlanConfig, max_len: usize) -> Vec<usize> {
    let (r_low, r_high) = (config.r_low, config.r_high);
    let last = labels.len() - 1;
    let mut out = Vec::with_capacity(max_len.min(labels.len()));
    // `pos` is the virtual position + 1 (s − 1 + 1), to stay unsigned.
    let mut pos = s;
    while out.len() < max_len && pos <= last {
        let window = &labels[pos..(pos + r_high + config.lead).min(labels.len())];
        let stride = if window.iter().all(|&p| p == Phase::Casual) {
            r_high
        } else {
            r_low
        };
        let target = (pos + stride - 1).min(last);
        out.push(target);
        pos = target + 1;
    }
    out
}

/// The executed targets of a walk from frame 0 with a stride per frame (`rates[t]` ≥ 1): from
/// virtual position p the stride is the smallest rate among the next `rates[p]` frames, so a fast
/// stride never jumps over a frame that asks to be slower; the last step lands on the final
/// frame. With `r_low` on precision frames and `r_high` on casual ones (r_low ≤ r_high) this is
/// the paper walk from frame 0; other rate maps time-compress chosen phases only (the speed test).
pub fn walk_rates(rates: &[usize]) -> Result<Vec<usize>, CoreError> {
    if let Some(t) = rates.iter().position(|&r| r == 0) {
        return Err(CoreError::Config(format!(
            "walk rates must be ≥ 1, found 0 at frame {t}"
        )));
    }
    let last = match rates.len().checked_sub(1) {
        Some(l) => l,
        None => return Ok(Vec::new()),
    };
    let mut out = Vec::new();
    let mut pos = 0;
    while pos <= last {
        let window = &rates[pos..(pos + rates[pos]).min(rates.len())];
        let stride = window.iter().copied().min().unwrap_or(1);
        let target = (pos + stride - 1).min(last);
        out.push(target);
        pos = target + 1;
    }
    Ok(out)
}

/// Python slice `v[start:end]` with negative indices counted from the end.
fn py_slice(v: &[Phase], start: isize, end: isize) -> &[Phase] {
    let len = v.len() as isize;
    let norm = |i: isize| if i < 0 { (i + len).max(0) } else { i.min(len) };
    let (a, b) = (norm(start), norm(end));
    if a >= b {
        &[]
    } else {
        &v[a as usize..b as usize]
    }
}

fn aloha_walk(labels: &[Phase], s: usize, max_len: usize) -> Vec<usize> {
    // The official arrays are the episode's length T, left-aligned from s, pad slots precision.
    let h = labels.len() as isize;
    let slot: Vec<Phase> = (0..labels.len())
        .map(|i| labels.get(s + i).copied().unwrap_or(Phase::Precision))
        .collect();
    let at = |i: isize| slot[if i < 0 { (i + h) as usize } else { i as usize }];
    let mut i: isize = -1;
    let mut idx = Vec::new();
    while i < h && idx.len() < max_len {
        match at(i) {
            Phase::Precision if i + 2 < h => {
                i += 2;
                idx.push(i);
            }
            Phase::Casual => {
                if i + 4 < h
                    && py_slice(&slot, i, i + 4)
                        .iter()
                        .all(|&p| p == Phase::Casual)
                {
                    i += 4;
                    idx.push(i);
                } else if let Some(z) =
                    ((i + 1).max(0)..h).find(|&z| slot[z as usize] == Phase::Precision)
                {
                    i = z;
                    idx.push(i);
                } else {
                    break;
                }
            }
            Phase::Precision => i += 1,
        }
    }
    idx.into_iter().map(|i| s + i as usize).collect()
}

fn bigym_walk(labels: &[Phase], s: usize, chunk: usize) -> Vec<usize> {
    let rest = &labels[s..];
    let h = rest.len() as isize;
    // More than h + 2 targets never fit: the loop below ends at the episode's end first.
    let chunk = chunk.min(rest.len() + 2);
    if h <= 2 {
        return Vec::new();
    }
    let mut i: isize = -2;
    let mut idx: Vec<isize> = Vec::new();
    while (idx.len() as isize) < chunk as isize - 2 && i < h {
        if i + 4 < h && py_slice(rest, i, i + 4).iter().all(|&p| p == Phase::Casual) {
            i += 4;
            idx.push(i);
        } else if i + 2 < h {
            i += 2;
            idx.push(i);
        } else {
            i += 1;
        }
    }
    let Some(&last) = idx.last() else {
        return Vec::new();
    };
    if last + 3 < h {
        idx.extend([last + 2, last + 3]);
    } else if last + 2 < h {
        idx.extend([last + 1, last + 2]);
    } else if last + 1 < h {
        idx.push(last + 1);
    } else if last + 1 == h {
        if let Some(l) = idx.last_mut() {
            *l = h - 2;
        }
        idx.push(h - 1);
    }
    idx.into_iter().map(|i| s + i as usize).collect()
}

/// What a plan does to an episode, for the summary.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PlanSummary {
    /// Frames T.
    pub frames: usize,
    /// Target steps of the walk from frame 0 to the end (what a policy executes).
    pub steps: usize,
    /// Realised speed-up: source frames per executed target step, T / steps.
    pub speedup: f64,
    /// Mean stride between consecutive real targets over all frames' chunks.
    pub mean_stride: f64,
    /// Share of frames labelled precision.
    pub precision_share: f64,
}

/// Target steps a policy executes from frame 0 to the end of the episode (at least 1); T / steps
/// is the realised speed-up. Independent of K, so it can choose K.
pub fn walk_steps(labels: &[Phase], config: &PlanConfig) -> usize {
    walk_from(labels, 0, config, usize::MAX)
        .iter()
        .filter(|&&i| i < labels.len())
        .count()
        .max(1)
}

/// Summarises a plan against its labels.
pub fn summarize(labels: &[Phase], plan: &EpisodePlan, config: &PlanConfig) -> PlanSummary {
    let t = labels.len();
    let steps = walk_steps(labels, config);
    let (mut stride_sum, mut strides) = (0usize, 0usize);
    for f in 0..plan.frames() {
        let (idx, pad) = plan.chunk_of(f);
        let mut prev = f as isize - 1;
        for (&i, &p) in idx.iter().zip(pad) {
            if p {
                break;
            }
            stride_sum += (i as isize - prev).unsigned_abs();
            strides += 1;
            prev = i as isize;
        }
    }
    PlanSummary {
        frames: t,
        steps,
        speedup: t as f64 / steps as f64,
        mean_stride: if strides == 0 {
            0.0
        } else {
            stride_sum as f64 / strides as f64
        },
        precision_share: labels.iter().filter(|&&p| p == Phase::Precision).count() as f64
            / t.max(1) as f64,
    }
}

/// Geometric consistency (paper §3.2): the fast chunk covers about the distance of a proxy chunk,
/// K_fast = round(K_proxy / speed-up), at least 1.
pub fn suggested_chunk(proxy_chunk: usize, speedup: f64) -> usize {
    if !(speedup.is_finite() && speedup > 0.0) {
        return proxy_chunk.max(1);
    }
    ((proxy_chunk as f64 / speedup).round() as usize).max(1)
}

/// One materialised accelerated episode: position p shows observation frame `observations[p]`
/// and carries the action of source frame `actions[p]`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct AcceleratedEpisode {
    /// Source frame of each position's observation.
    pub observations: Vec<usize>,
    /// Source frame of each position's action.
    pub actions: Vec<usize>,
}

/// Replicate-before-downsample for loaders that read a chunk as K consecutive frames.
///
/// A walk is laid out as an episode: position 0 shows frame s with the walk's first target; the
/// next position shows the frame right after that target (where the robot is once the target is
/// reached) with the next target, and so on to the final frame. Because the paper walk is
/// Markov, the K actions after any position are exactly that observation's planned chunk, and
/// the loader's end-of-episode padding falls exactly where the plan pads. A new walk starts from
/// every frame no earlier walk showed, so every source observation appears (paper: "retains all
/// the observation frames"); walks that merge repeat frames, never drop them.
pub fn replicate_before_downsample(
    labels: &[Phase],
    config: &PlanConfig,
) -> Result<Vec<AcceleratedEpisode>, CoreError> {
    config.validate()?;
    if config.walk != Walk::Paper {
        return Err(CoreError::Config(
            "replicate-before-downsample export needs the paper walk: the official walks' first-step quirks make a frame's chunk differ from the continuation of the chunk before it, so no sequence of consecutive frames reproduces them; train from plan.json instead".into(),
        ));
    }
    let t = labels.len();
    let mut shown = vec![false; t];
    let mut out = Vec::new();
    for s in 0..t {
        if shown[s] {
            continue;
        }
        let targets = walk_from(labels, s, config, usize::MAX);
        let mut observations = Vec::with_capacity(targets.len());
        let mut obs = s;
        for &a in &targets {
            observations.push(obs);
            shown[obs] = true;
            obs = a + 1;
        }
        out.push(AcceleratedEpisode {
            observations,
            actions: targets,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use Phase::{Casual as C, Precision as P};

    #[test]
    fn rate_walk_is_the_paper_walk_for_two_rates_and_compresses_one_phase_alone() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for _ in 0..300 {
            let n = rng.gen_range(1..60);
            let labels: Vec<Phase> = (0..n)
                .map(|_| if rng.gen_bool(0.5) { P } else { C })
                .collect();
            for (lo, hi) in [(2, 4), (1, 3), (3, 3), (2, 6)] {
                let config = PlanConfig {
                    r_low: lo,
                    r_high: hi,
                    chunk: 1,
                    walk: Walk::Paper,
                    lead: 0,
                };
                let rates: Vec<usize> = labels
                    .iter()
                    .map(|&p| if p == P { lo } else { hi })
                    .collect();
                assert_eq!(
                    walk_rates(&rates).unwrap(),
                    walk_from(&labels, 0, &config, usize::MAX)
                );
            }
        }
        // Only the middle (precision) frames at 3×: by hand, 0 1 | 2 3 4 | 5 6 7 | 8 9.
        let rates = [1, 1, 3, 3, 3, 3, 3, 3, 1, 1];
        assert_eq!(walk_rates(&rates).unwrap(), vec![0, 1, 4, 7, 8, 9]);
        // A fast stride stops before a slower frame: 6× casual then 1× at frame 4.
        assert_eq!(
            walk_rates(&[6, 6, 6, 6, 1, 1]).unwrap(),
            vec![0, 1, 2, 3, 4, 5]
        );
        assert_eq!(walk_rates(&[6, 6, 6, 6, 6, 6, 6]).unwrap(), vec![5, 6]);
        assert!(walk_rates(&[]).unwrap().is_empty());
        assert!(walk_rates(&[2, 0])
            .unwrap_err()
            .to_string()
            .contains("frame 1"));
    }

    fn pattern() -> Vec<Phase> {
        // official-code.md §5.1 example: 20 C, 10 P, 15 C, 15 P (T = 60).
        [(C, 20), (P, 10), (C, 15), (P, 15)]
            .iter()
            .flat_map(|&(p, n)| std::iter::repeat_n(p, n))
            .collect()
    }

    fn cfg(walk: Walk, chunk: usize) -> PlanConfig {
        PlanConfig {
            r_low: 2,
            r_high: 4,
            chunk,
            walk,
            lead: 0,
        }
    }

    #[test]
    fn a_lead_slows_the_walk_before_each_precision_phase() {
        // 8 casual, 2 precision, 2 casual; r_low 1, r_high 4.
        let mut l = vec![C; 8];
        l.extend([P, P, C, C]);
        let mut c = PlanConfig {
            r_low: 1,
            r_high: 4,
            ..cfg(Walk::Paper, 4)
        };
        assert_eq!(walk_from(&l, 0, &c, usize::MAX), vec![3, 7, 8, 9, 11]);
        // Lead 2: from 4 the next 4 + 2 frames reach the precision frame 8, so frames 4–7
        // are walked at r_low; after the phase the walk speeds up at once.
        c.lead = 2;
        assert_eq!(
            walk_from(&l, 0, &c, usize::MAX),
            vec![3, 4, 5, 6, 7, 8, 9, 11]
        );
        assert_eq!(walk_steps(&l, &c), 8);
        // The same as walking labels whose precision phases start `lead` frames earlier.
        let mut led = l.clone();
        led[6] = P;
        led[7] = P;
        let plain = PlanConfig { lead: 0, ..c };
        assert_eq!(
            plan_episode(&l, &c).unwrap(),
            plan_episode(&led, &plain).unwrap()
        );
        let err = plan_episode(
            &l,
            &PlanConfig {
                lead: 2,
                ..cfg(Walk::OfficialAloha, 4)
            },
        );
        assert!(err.unwrap_err().to_string().contains("paper walk"));
        // A zero lead is not written, so every earlier plan.json reads and writes as before.
        let json = serde_json::to_string(&plain).unwrap();
        assert!(!json.contains("lead"), "{json}");
        let back: PlanConfig = serde_json::from_str(&json).unwrap();
        assert_eq!(back, plain);
    }

    #[test]
    fn aloha_walk_matches_the_worked_examples() {
        let l = pattern();
        let c = cfg(Walk::OfficialAloha, 17);
        assert_eq!(
            walk_from(&l, 0, &c, 17),
            vec![1, 5, 9, 13, 17, 20, 22, 24, 26, 28, 30, 34, 38, 42, 45, 47, 49]
        );
        let rel: Vec<usize> = walk_from(&l, 14, &c, 13).iter().map(|i| i - 14).collect();
        assert_eq!(rel, vec![1, 5, 6, 8, 10, 12, 14, 16, 20, 24, 28, 31, 33]);
        let rel: Vec<usize> = walk_from(&l, 55, &c, 5).iter().map(|i| i - 55).collect();
        assert_eq!(rel, vec![1, 3, 5, 7, 9]);
        let all_c = vec![C; 60];
        assert_eq!(walk_from(&all_c, 0, &c, 4), vec![3, 7, 11, 15]);
        let rel: Vec<usize> = walk_from(&all_c, 3, &c, 4).iter().map(|i| i - 3).collect();
        assert_eq!(rel, vec![1, 5, 9, 13]);
        assert_eq!(walk_from(&[P; 60], 0, &c, 4), vec![1, 3, 5, 7]);
    }

    #[test]
    fn bigym_walk_matches_the_worked_examples() {
        let l = pattern();
        let c = cfg(Walk::OfficialBigym, 12);
        assert_eq!(
            walk_from(&l, 0, &c, 12),
            vec![2, 6, 10, 14, 18, 20, 22, 24, 26, 28, 30, 31]
        );
        let rel: Vec<usize> = walk_from(&l, 18, &c, 12).iter().map(|i| i - 18).collect();
        assert_eq!(rel, vec![2, 4, 6, 8, 10, 12, 16, 20, 24, 26, 28, 29]);
        let all_c = vec![C; 60];
        let w: Vec<usize> = walk_from(&all_c, 0, &c, 12);
        assert_eq!(w, vec![2, 6, 10, 14, 18, 22, 26, 30, 34, 38, 40, 41]);
        assert_eq!(
            walk_from(&[P; 60], 0, &c, 12),
            vec![2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22, 23]
        );
    }

    /// The whole-episode BiGym walk runs to the end whatever K is (it once stopped after the
    /// probe chunk of 3, so every speed-up read T / 3).
    #[test]
    fn bigym_whole_episode_walk_and_speedup() {
        for k in [3, 12, 50] {
            let c = cfg(Walk::OfficialBigym, k);
            // Casual: 2, 6, …, 398 (100 targets) and the tail 399.
            assert_eq!(walk_steps(&[C; 400], &c), 101);
            // Precision: 2 (the official first target, a Python slice quirk), 4, …, 398 (199
            // targets) and the tail 399.
            assert_eq!(walk_steps(&[P; 400], &c), 200);
        }
        let c = cfg(Walk::OfficialBigym, 12);
        assert_eq!(walk_from(&[C; 400], 0, &c, usize::MAX).last(), Some(&399));
        assert_eq!(suggested_chunk(50, 400.0 / 101.0), 13);
        // Per-frame chunks still have K targets.
        let plan = plan_episode(&[C; 60], &c).unwrap();
        assert_eq!(plan.chunk_of(0).0.len(), 12);
    }

    #[test]
    fn walk_observations_follow_the_walk_from_frame_0() {
        let l = pattern();
        let c = cfg(Walk::Paper, 12);
        let plan = plan_episode(&l, &c).unwrap();
        // The walk from 0 targets 3, 7, 11, 15, 19, 21, …; it shows 0, 4, 8, 12, 16, 20, 22, ….
        let obs = plan.walk_observations();
        assert_eq!(&obs[..7], &[0, 4, 8, 12, 16, 20, 22]);
        let walk = walk_from(&l, 0, &c, usize::MAX);
        assert_eq!(obs.len(), walk.len());
        for (o, w) in obs.iter().skip(1).zip(&walk) {
            assert_eq!(*o, w + 1);
        }
    }

    #[test]
    fn paper_walk_by_hand() {
        let l = pattern();
        let c = cfg(Walk::Paper, 12);
        // From 0: virtual −1; 4 casual ahead → 3, 7, 11, 15; at 16 the window 16..20 is casual → 19;
        // window 20.. precision → 21, 23, 25, 27, 29; window 30..34 casual → 33, ...
        assert_eq!(
            walk_from(&l, 0, &c, 12),
            vec![3, 7, 11, 15, 19, 21, 23, 25, 27, 29, 33, 37]
        );
        // From 18: window 18..22 holds precision → 19, then 21, ...
        assert_eq!(walk_from(&l, 18, &c, 4), vec![19, 21, 23, 25]);
        // End of the episode: the last step lands on frame 59, then padding.
        let plan = plan_episode(&l, &c).unwrap();
        let (idx, pad) = plan.chunk_of(55);
        assert_eq!(&idx[..4], &[56, 58, 59, 59]);
        assert_eq!(&pad[..4], &[false, false, false, true]);
        let (idx, pad) = plan.chunk_of(59);
        assert_eq!((idx[0], pad[0], pad[1]), (59, false, true));
    }

    #[test]
    fn uniform_strides_and_speedup() {
        let c = cfg(Walk::Paper, 5);
        let all_c = vec![C; 400];
        let plan = plan_episode(&all_c, &c).unwrap();
        let s = summarize(&all_c, &plan, &c);
        assert_eq!(s.steps, 100);
        assert!((s.speedup - 4.0).abs() < 1e-12);
        let all_p = vec![P; 400];
        let s = summarize(&all_p, &plan_episode(&all_p, &c).unwrap(), &c);
        assert!((s.speedup - 2.0).abs() < 1e-12 && s.precision_share == 1.0);
        assert_eq!(suggested_chunk(50, 2.0), 25);
        assert_eq!(suggested_chunk(50, 3.1), 16);
    }

    #[test]
    fn rejects_bad_configs() {
        let l = pattern();
        assert!(plan_episode(
            &l,
            &PlanConfig {
                r_low: 3,
                r_high: 2,
                chunk: 4,
                walk: Walk::Paper,
                lead: 0,
            }
        )
        .is_err());
        assert!(plan_episode(
            &l,
            &PlanConfig {
                r_low: 1,
                r_high: 3,
                chunk: 4,
                walk: Walk::OfficialAloha,
                lead: 0,
            }
        )
        .is_err());
        assert!(plan_episode(&l, &cfg(Walk::Paper, 0)).is_err());
        assert!(replicate_before_downsample(&l, &cfg(Walk::OfficialAloha, 4)).is_err());
    }

    /// The replicate-before-downsample property on random label sequences: every frame appears as
    /// an observation, and for every position the next K actions of its exported episode are
    /// exactly its planned chunk, with the loader's end padding where the plan pads.
    #[test]
    fn rbd_reproduces_every_plan_on_random_labels() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(42);
        for trial in 0..300 {
            let t = rng.gen_range(1..120);
            let run = rng.gen_range(1..12);
            let mut labels = Vec::with_capacity(t);
            while labels.len() < t {
                let p = if rng.gen_bool(0.5) { P } else { C };
                let n = rng.gen_range(1..=run);
                labels.extend(std::iter::repeat_n(p, n));
            }
            labels.truncate(t);
            let (r_low, r_high) = [(2, 4), (1, 3), (2, 3), (1, 1), (3, 5)][trial % 5];
            let c = PlanConfig {
                r_low,
                r_high,
                chunk: rng.gen_range(1..30),
                walk: Walk::Paper,
                lead: 0,
            };
            let plan = plan_episode(&labels, &c).unwrap();
            let episodes = replicate_before_downsample(&labels, &c).unwrap();
            let mut seen = vec![false; t];
            for ep in &episodes {
                let len = ep.actions.len();
                assert_eq!(ep.observations.len(), len);
                for p in 0..len {
                    seen[ep.observations[p]] = true;
                    let (idx, pad) = plan.chunk_of(ep.observations[p]);
                    for k in 0..c.chunk {
                        if p + k < len {
                            assert!(
                                !pad[k],
                                "trial {trial}: frame {} target {k} padded but exported",
                                ep.observations[p]
                            );
                            assert_eq!(
                                ep.actions[p + k],
                                idx[k],
                                "trial {trial}: frame {} target {k}",
                                ep.observations[p]
                            );
                        } else {
                            assert!(
                                pad[k],
                                "trial {trial}: frame {} target {k} real but past the episode",
                                ep.observations[p]
                            );
                        }
                    }
                }
            }
            assert!(seen.iter().all(|&s| s), "trial {trial}: a frame is missing");
        }
    }
}
