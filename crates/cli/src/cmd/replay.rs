//! Open-loop replays of a recorded dataset's accelerated walks in the simulator: what `plan
//! --auto` scores each candidate plan by, and what `--lag-lead replay` decides where to lead by.

use std::path::Path;

use anyhow::{Context, Result};
use demospeedup_core::Phase;
use demospeedup_sim::{AlohaModel, EpisodeResult, ReplayPolicy};

/// The arm's tracking lead applied to each replayed walk: per action dimension the lead in
/// control steps, each episode's states and, for `casual`, which frames are led.
pub struct WalkLead {
    pub steps: Vec<f64>,
    pub states: Vec<Vec<Vec<f64>>>,
    pub only: Option<Vec<Vec<bool>>>,
}

/// A dataset recorded by `demospeedup record`, ready to replay from each episode's recorded
/// object pose, with the normal and the high-gain gripper.
pub struct Replays {
    pub normal: AlohaModel,
    pub high: AlohaModel,
    poses: Vec<Vec<f64>>,
    actions: Vec<Vec<Vec<f64>>>,
    budget: usize,
}

impl Replays {
    /// `flag` names the option that needs the simulator, for the error on other datasets.
    pub fn load(
        ds: &demospeedup_data::Dataset,
        dataset: &Path,
        assets: &Path,
        flag: &str,
    ) -> Result<Self> {
        let (task, benchmark) = super::recorded_task(dataset, flag)?;
        let dynamics = benchmark.dynamics();
        let poses = ds
            .episodes
            .iter()
            .map(|e| {
                ReplayPolicy::initial_pose(e).with_context(|| {
                    format!(
                        "{}: episode {}: field `env_state`: expected the recorded object pose",
                        dataset.display(),
                        e.index
                    )
                })
            })
            .collect::<Result<_>>()?;
        Ok(Self {
            normal: super::load_model(assets, task, false, dynamics)?,
            high: super::load_model(assets, task, true, dynamics)?,
            poses,
            actions: ds.episodes.iter().map(|e| super::rows(&e.action)).collect(),
            budget: task.episode_len(),
        })
    }

    /// Every episode replayed once from frame 0 at its own pace: the reference.
    pub fn identity(&self) -> Vec<Vec<usize>> {
        self.actions
            .iter()
            .map(|a| (0..a.len()).collect())
            .collect()
    }

    /// Each episode's walk (target frames, one per control step) replayed open loop, led where
    /// `lead` says.
    pub fn replay(
        &self,
        model: &AlohaModel,
        walks: &[Vec<usize>],
        lead: Option<&WalkLead>,
    ) -> Result<Vec<EpisodeResult>> {
        let policies: Vec<ReplayPolicy> = walks
            .iter()
            .enumerate()
            .zip(&self.actions)
            .map(|((e, w), a)| match lead {
                Some(l) => ReplayPolicy::at_targets(
                    &demospeedup_core::tracking::led_walk(
                        a,
                        &l.states[e],
                        w,
                        &l.steps,
                        l.only.as_ref().map(|m| m[e].as_slice()),
                    ),
                    &(0..w.len()).collect::<Vec<_>>(),
                ),
                None => ReplayPolicy::at_targets(a, w),
            })
            .collect::<Result<_, _>>()?;
        let make = |i: usize| -> Result<Box<dyn demospeedup_core::policy::Policy>, String> {
            Ok(Box::new(policies[i].clone()))
        };
        Ok(demospeedup_sim::rollout::evaluate(
            model,
            &make,
            &self.poses,
            self.budget,
            None,
        )?)
    }
}

/// The share of rollouts that succeeded.
pub fn success_rate(results: &[EpisodeResult]) -> f64 {
    results.iter().filter(|r| r.success).count() as f64 / results.len().max(1) as f64
}

/// The 99th percentile of the tracking errors of the steps whose target is precision (every
/// step with `precision_only` false); 0 without steps.
pub fn tracking_p99(
    results: &[EpisodeResult],
    walks: &[Vec<usize>],
    phases: &[Vec<Phase>],
    precision_only: bool,
) -> f64 {
    let errors: Vec<f64> = results
        .iter()
        .zip(walks.iter().zip(phases))
        .flat_map(|(r, (w, p))| {
            r.tracking_error
                .iter()
                .zip(w)
                .filter(move |(_, &t)| !precision_only || p[t] == Phase::Precision)
                .map(|(e, _)| *e)
        })
        .collect();
    if errors.is_empty() {
        0.0
    } else {
        demospeedup_core::stats::percentile(&errors, 99.0)
    }
}

/// The margin `plan --auto` and `--lag-lead replay` allow below the unaccelerated replay's
/// success (4 points).
pub const REPLAY_MARGIN: f64 = 0.04;

/// What `--lag-lead replay` measured: the unaccelerated replay's success, the plan's walks led
/// everywhere, and the lead it chose.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize, PartialEq)]
pub struct LeadTest {
    pub reference_success: f64,
    pub led_everywhere_success: f64,
    pub margin: f64,
    pub chosen: super::LagLead,
}

/// `--lag-lead replay`: lead every arm target (`auto`) where the plan's walks from frame 0, led
/// everywhere and replayed open loop with the high-gain gripper, succeed within
/// [`REPLAY_MARGIN`] of the demonstrations replayed unaccelerated (normal gripper, as `plan
/// --auto`'s reference); otherwise lead only the casual frames (`casual`). Leading everywhere
/// is what realises the plan's speed on `servo-lag`'s transfer, and what rushes insertion's
/// final insertion; the replay tells the two apart (BENCHMARKS.md "Where to lead, by replay").
pub fn lead_by_replay(
    ds: &demospeedup_data::Dataset,
    dataset: &Path,
    plan_run: &Path,
    assets: &Path,
    steps: &[f64],
) -> Result<LeadTest> {
    let plan_path = crate::run::require(plan_run, "plan.json", "plan")
        .context("--lag-lead replay replays the plan's walks")?;
    let plan: crate::run::PlanFile = crate::run::read_json(&plan_path)?;
    let replays = Replays::load(ds, dataset, assets, "--lag-lead replay")?;
    let walks: Vec<Vec<usize>> = plan
        .episodes
        .iter()
        .map(|e| {
            let p = e.to_plan(plan.chunk);
            p.walk_observations()
                .into_iter()
                .filter_map(|obs| {
                    let (idx, pad) = p.chunk_of(obs);
                    (!pad[0]).then_some(idx[0])
                })
                .collect()
        })
        .collect();
    if walks.len() != ds.episodes.len() {
        anyhow::bail!(
            "{}: {} episodes, the dataset {}",
            plan_path.display(),
            walks.len(),
            ds.episodes.len()
        );
    }
    let lead = WalkLead {
        steps: steps.to_vec(),
        states: ds.episodes.iter().map(|e| super::rows(&e.state)).collect(),
        only: None,
    };
    let reference_success =
        success_rate(&replays.replay(&replays.normal, &replays.identity(), None)?);
    let led_everywhere_success =
        success_rate(&replays.replay(&replays.high, &walks, Some(&lead))?);
    // `plan --auto`'s admission, without its optional tracking bound.
    let admitted = demospeedup_core::rates::replay_admissible(
        led_everywhere_success,
        0.0,
        reference_success,
        0.0,
        REPLAY_MARGIN,
        None,
    );
    let chosen = if admitted {
        super::LagLead::Auto
    } else {
        super::LagLead::Casual
    };
    Ok(LeadTest {
        reference_success,
        led_everywhere_success,
        margin: REPLAY_MARGIN,
        chosen,
    })
}
