//! The evaluation runner: M seeded rollouts in parallel (one `MjData` per rollout, one shared
//! model), the official metrics, and the `replay` policy that proves the runner.

use demospeedup_core::policy::{CameraImage, Observation as PolicyObservation, Policy};
use demospeedup_data::Episode;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::env::{AlohaModel, Observation};
use crate::error::SimError;
use crate::task::{sample_object_pose, Task};

/// One rollout's outcome (read back from `metrics.json` to pool several evaluations).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeResult {
    /// Rollout index.
    pub episode: usize,
    /// The object pose it started from.
    pub object_pose: Vec<f64>,
    /// Reached reward 4.
    pub success: bool,
    /// Control steps executed until success (ours; `None` without success).
    pub steps_to_success: Option<usize>,
    /// The official code's length: the 0-based loop index at the break (= steps − 1).
    pub official_len: Option<usize>,
    /// Highest reward seen.
    pub max_reward: u8,
    /// Per executed step, the largest |qpos − commanded target| over the 12 arm joints after
    /// the step (rad): how far the arms lag what they were told (not written to metrics.json).
    #[serde(skip)]
    pub tracking_error: Vec<f64>,
}

/// The arm joints of the 14-wide qpos / action (the grippers are 6 and 13).
const ARM_JOINTS: [usize; 12] = [0, 1, 2, 3, 4, 5, 7, 8, 9, 10, 11, 12];

/// `metrics.json` of an evaluation.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EvalMetrics {
    /// Task name.
    pub task: String,
    /// Policy name.
    pub policy: String,
    /// Rollouts.
    pub episodes: usize,
    /// Share of successful rollouts.
    pub success_rate: f64,
    /// Wilson score 95 % interval of the success rate.
    pub success_ci95: [f64; 2],
    /// Mean executed steps of successful rollouts (`None` without any).
    pub mean_success_len: Option<f64>,
    /// Median executed steps of successful rollouts.
    pub median_success_len: Option<f64>,
    /// Mean of the official 0-based break index over successes.
    pub mean_success_len_official: Option<f64>,
    /// Every rollout.
    pub per_episode: Vec<EpisodeResult>,
}

/// Object poses of M rollouts: drawn in order from one generator seeded with `seed`, so they do
/// not depend on how rollouts are spread over threads.
pub fn object_poses(task: Task, episodes: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..episodes)
        .map(|_| sample_object_pose(task, &mut rng))
        .collect()
}

/// What a policy sees of an environment observation at control step `step`.
pub(crate) fn to_policy_observation(o: &Observation, step: usize) -> PolicyObservation {
    PolicyObservation {
        step,
        qpos: o.qpos.to_vec(),
        qvel: o.qvel.to_vec(),
        env_state: o.env_state.clone(),
        images: Vec::new(),
    }
}

/// The camera an image policy observes through: the `top` camera at the training images' size
/// and the recording's quality.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CameraSpec {
    /// Image columns.
    pub width: usize,
    /// Image rows.
    pub height: usize,
    /// Rendering quality (as recorded).
    pub quality: crate::render::Quality,
}

impl CameraSpec {
    /// An offscreen `top` camera of this size and quality on `model`.
    pub fn open(&self, model: &AlohaModel) -> Result<crate::render::Camera, SimError> {
        crate::render::Camera::top(model, self.width, self.height, self.quality)
    }
}

/// Rolls out one episode: reset to `pose`, act until reward 4 (stop early, as the official
/// evaluation) or `max_steps`.
pub fn rollout(
    model: &AlohaModel,
    policy: &mut dyn Policy,
    episode: usize,
    pose: &[f64],
    max_steps: usize,
) -> Result<EpisodeResult, SimError> {
    Ok(run_episode(model, policy, episode, pose, max_steps, None, None)?.0)
}

/// [`rollout`] with cameras: `observe` renders the `top` image the policy sees at every step;
/// `video` renders frames for a video (every observation and the final state), returned as
/// `height × width × 3` bytes.
pub fn rollout_rendered(
    model: &AlohaModel,
    policy: &mut dyn Policy,
    episode: usize,
    pose: &[f64],
    max_steps: usize,
    observe: Option<&mut crate::render::Camera>,
    video: Option<&mut crate::render::Camera>,
) -> Result<(EpisodeResult, Vec<Vec<u8>>), SimError> {
    run_episode(model, policy, episode, pose, max_steps, observe, video)
}

fn run_episode(
    model: &AlohaModel,
    policy: &mut dyn Policy,
    episode: usize,
    pose: &[f64],
    max_steps: usize,
    mut observe: Option<&mut crate::render::Camera>,
    mut video: Option<&mut crate::render::Camera>,
) -> Result<(EpisodeResult, Vec<Vec<u8>>), SimError> {
    let mut env = model.env();
    let mut obs = env.reset(pose)?;
    policy
        .reset(episode)
        .map_err(|e| SimError::Input(format!("policy {}: reset: {e}", policy.name())))?;
    let (mut max_reward, mut frames) = (0, Vec::new());
    let mut result = EpisodeResult {
        episode,
        object_pose: pose.to_vec(),
        success: false,
        steps_to_success: None,
        official_len: None,
        max_reward: 0,
        tracking_error: Vec::new(),
    };
    for t in 0..max_steps {
        if let Some(c) = video.as_deref_mut() {
            frames.push(c.capture(&mut env)?);
        }
        let mut seen = to_policy_observation(&obs, t);
        if let Some(c) = observe.as_deref_mut() {
            seen.images.push(CameraImage {
                name: "top".into(),
                height: c.height(),
                width: c.width(),
                rgb: c.capture(&mut env)?,
            });
        }
        let action = policy
            .act(&seen)
            .map_err(|e| SimError::Input(format!("policy {} at step {t}: {e}", policy.name())))?;
        let step = env.step(&action)?;
        max_reward = max_reward.max(step.reward);
        obs = step.observation;
        if action.len() == 14 {
            result.tracking_error.push(
                ARM_JOINTS
                    .iter()
                    .map(|&j| (obs.qpos[j] - action[j]).abs())
                    .fold(0.0, f64::max),
            );
        }
        if step.reward == 4 {
            result = EpisodeResult {
                success: true,
                steps_to_success: Some(t + 1),
                official_len: Some(t),
                ..result
            };
            break;
        }
    }
    if let Some(c) = video {
        frames.push(c.capture(&mut env)?);
    }
    Ok((
        EpisodeResult {
            max_reward,
            ..result
        },
        frames,
    ))
}

/// Evaluates a policy on the given poses, rollouts in parallel; `make_policy` builds one policy
/// per rollout (policies carry per-episode state). With `camera`, every rollout renders the
/// `top` image the policy observes through its own offscreen camera.
pub fn evaluate<'p>(
    model: &AlohaModel,
    make_policy: &(dyn Fn(usize) -> Result<Box<dyn Policy + 'p>, String> + Sync),
    poses: &[Vec<f64>],
    max_steps: usize,
    camera: Option<CameraSpec>,
) -> Result<Vec<EpisodeResult>, SimError> {
    evaluate_with_progress(model, make_policy, poses, max_steps, camera, &|| {})
}

/// [`evaluate`], calling `done` as each rollout finishes (from the worker threads).
pub fn evaluate_with_progress<'p>(
    model: &AlohaModel,
    make_policy: &(dyn Fn(usize) -> Result<Box<dyn Policy + 'p>, String> + Sync),
    poses: &[Vec<f64>],
    max_steps: usize,
    camera: Option<CameraSpec>,
    done: &(dyn Fn() + Sync),
) -> Result<Vec<EpisodeResult>, SimError> {
    poses
        .par_iter()
        .enumerate()
        .map(|(i, pose)| {
            let mut policy = make_policy(i).map_err(SimError::Input)?;
            let mut cam = camera.map(|c| c.open(model)).transpose()?;
            let r = run_episode(
                model,
                policy.as_mut(),
                i,
                pose,
                max_steps,
                cam.as_mut(),
                None,
            )?
            .0;
            done();
            Ok(r)
        })
        .collect()
}

/// Wilson score interval (z = 1.96) for `k` successes in `n` trials.
pub fn wilson_ci95(k: usize, n: usize) -> [f64; 2] {
    if n == 0 {
        return [0.0, 1.0];
    }
    let (n_f, p) = (n as f64, k as f64 / n as f64);
    let z = 1.959_963_984_540_054_f64;
    let denom = 1.0 + z * z / n_f;
    let centre = (p + z * z / (2.0 * n_f)) / denom;
    let half = z * (p * (1.0 - p) / n_f + z * z / (4.0 * n_f * n_f)).sqrt() / denom;
    [(centre - half).max(0.0), (centre + half).min(1.0)]
}

/// Aggregates rollouts into the metrics file.
pub fn metrics(task: Task, policy: &str, results: Vec<EpisodeResult>) -> EvalMetrics {
    let n = results.len();
    let mut lens: Vec<f64> = results
        .iter()
        .filter_map(|r| r.steps_to_success)
        .map(|v| v as f64)
        .collect();
    lens.sort_by(f64::total_cmp);
    let k = lens.len();
    let mean = |v: &[f64]| (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64);
    let median = (k > 0).then(|| {
        if k % 2 == 1 {
            lens[k / 2]
        } else {
            (lens[k / 2 - 1] + lens[k / 2]) / 2.0
        }
    });
    let official: Vec<f64> = results
        .iter()
        .filter_map(|r| r.official_len)
        .map(|v| v as f64)
        .collect();
    EvalMetrics {
        task: task.name().to_string(),
        policy: policy.to_string(),
        episodes: n,
        success_rate: if n == 0 { 0.0 } else { k as f64 / n as f64 },
        success_ci95: wilson_ci95(k, n),
        mean_success_len: mean(&lens),
        median_success_len: median,
        mean_success_len_official: mean(&official),
        per_episode: results,
    }
}

/// Where a recorded demonstration's object contacts change: its actions replayed from its
/// recorded initial pose, `changes[t]` true where the contact set at frame t (before action t)
/// differs from frame t − 1's (never at frame 0). The contact oracle's events.
pub fn contact_changes(model: &AlohaModel, episode: &Episode) -> Result<Vec<bool>, SimError> {
    let pose = ReplayPolicy::initial_pose(episode).ok_or_else(|| {
        SimError::Input(format!(
            "{}: field `env_state`: expected the recorded object poses, found none",
            episode.source.display()
        ))
    })?;
    let mut env = model.env();
    env.reset(&pose)?;
    let mut changes = Vec::with_capacity(episode.len());
    let mut previous: Option<Vec<(usize, usize)>> = None;
    for t in 0..episode.len() {
        let now = env.object_contacts();
        changes.push(previous.as_ref().is_some_and(|p| *p != now));
        previous = Some(now);
        let action: Vec<f64> = episode.action.row(t).iter().map(|&v| v as f64).collect();
        env.step(&action)?;
    }
    Ok(changes)
}

/// Replays an episode's recorded actions (after the last one, it holds it). With the recorded
/// initial object pose (`env_state` of frame 0) a demonstration recorded in this simulator must
/// succeed again: stepping is deterministic.
#[derive(Debug, Clone)]
pub struct ReplayPolicy {
    actions: Vec<Vec<f64>>,
}

impl ReplayPolicy {
    /// From an episode's action matrix.
    pub fn new(episode: &Episode) -> Self {
        Self {
            actions: (0..episode.len())
                .map(|t| episode.action.row(t).iter().map(|&v| v as f64).collect())
                .collect(),
        }
    }

    /// A demonstration time-compressed by a stride per frame: the actions at the targets of
    /// [`demospeedup_core::walk_rates`], one per control step — what a perfect imitation of the
    /// accelerated demonstration executes.
    pub fn time_compressed(actions: &[Vec<f64>], rates: &[usize]) -> Result<Self, SimError> {
        if rates.len() != actions.len() {
            return Err(SimError::Input(format!(
                "time compression: {} rates for {} actions",
                rates.len(),
                actions.len()
            )));
        }
        let targets =
            demospeedup_core::walk_rates(rates).map_err(|e| SimError::Input(e.to_string()))?;
        Self::at_targets(actions, &targets)
    }

    /// The actions at the given source frames, one per control step (an accelerated walk).
    pub fn at_targets(actions: &[Vec<f64>], targets: &[usize]) -> Result<Self, SimError> {
        if let Some(&t) = targets.iter().find(|&&t| t >= actions.len()) {
            return Err(SimError::Input(format!(
                "replay target {t} past the episode's {} actions",
                actions.len()
            )));
        }
        Ok(Self {
            actions: targets.iter().map(|&t| actions[t].clone()).collect(),
        })
    }

    /// Control steps until the last action (after that it holds).
    pub fn len(&self) -> usize {
        self.actions.len()
    }

    /// Whether there is nothing to replay.
    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }

    /// The recorded initial object pose: the `true_env_state` feature at frame 0 where
    /// perception was perturbed, else `env_state`.
    pub fn initial_pose(episode: &Episode) -> Option<Vec<f64>> {
        let f = [crate::demos::TRUE_ENV_STATE, "env_state"]
            .iter()
            .find_map(|name| episode.extra.iter().find(|f| f.name == *name))?;
        (f.values.rows > 0).then(|| f.values.row(0).iter().map(|&v| v as f64).collect())
    }
}

impl Policy for ReplayPolicy {
    fn name(&self) -> String {
        "replay".into()
    }
    fn reset(&mut self, _episode: usize) -> Result<(), String> {
        Ok(())
    }
    fn act(&mut self, observation: &PolicyObservation) -> Result<Vec<f64>, String> {
        let last = self
            .actions
            .len()
            .checked_sub(1)
            .ok_or("the episode has no actions")?;
        Ok(self.actions[observation.step.min(last)].clone())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_by_hand() {
        // statsmodels proportion_confint(8, 10, method="wilson") = (0.4902, 0.9433)
        let [lo, hi] = wilson_ci95(8, 10);
        assert!(
            (lo - 0.4902).abs() < 1e-4 && (hi - 0.9433).abs() < 1e-4,
            "{lo} {hi}"
        );
        assert_eq!(wilson_ci95(0, 0), [0.0, 1.0]);
        let [lo, hi] = wilson_ci95(50, 50);
        assert!(
            (hi - 1.0).abs() < 1e-12 && (lo - 0.9287).abs() < 1e-4,
            "{lo}"
        );
    }

    #[test]
    fn metrics_by_hand() {
        let r = |episode, steps: Option<usize>| EpisodeResult {
            episode,
            object_pose: vec![],
            success: steps.is_some(),
            steps_to_success: steps,
            official_len: steps.map(|s| s - 1),
            max_reward: if steps.is_some() { 4 } else { 2 },
            tracking_error: vec![],
        };
        let m = metrics(
            Task::TransferCube,
            "p",
            vec![
                r(0, Some(100)),
                r(1, None),
                r(2, Some(300)),
                r(3, Some(200)),
            ],
        );
        assert_eq!(m.success_rate, 0.75);
        assert_eq!(m.mean_success_len, Some(200.0));
        assert_eq!(m.median_success_len, Some(200.0));
        assert_eq!(m.mean_success_len_official, Some(199.0));
        assert_eq!(
            object_poses(Task::Insertion, 3, 5),
            object_poses(Task::Insertion, 3, 5)
        );
    }
}
