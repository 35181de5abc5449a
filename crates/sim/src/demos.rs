//! Demonstrations with ground-truth phases: the brisk `scripted` demonstrator and the `human`
//! style, which plays the same plan the way a slow teleoperator would.
//!
//! Human style is a time warp of the plan plus spatial detours:
//! - casual segments (free-air approach, carry, retreat) run `casual_slowdown` times slower, drawn
//!   per segment and episode, with a short pause at a random point (probability
//!   `pause_probability`) and, per arm, a smooth detour through a random via-point;
//! - precision segments (pre-grasp alignment, closing, handover) run `precision_slowdown` times
//!   slower, the same in every episode, with no pause or detour: careful and consistent.
//!
//! Every frame is labelled with the phase of the plan time it aims at. Both styles turn the
//! grippers toward their targets by default ([`Heading`]).

use demospeedup_core::policy::Policy;
use demospeedup_core::Phase;
use demospeedup_data::{CameraSource, CameraStream, Episode, Feature, Matrix};
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::env::AlohaModel;
use crate::error::SimError;
use crate::render::Camera;
use crate::scripted::{Detour, Heading, Plan, ScriptedPolicy};
use crate::task::sample_object_pose;

/// How demonstrations move.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Style {
    /// Brisk, deterministic given the object pose.
    Scripted,
    /// Slow, varied casual phases; careful, consistent precision phases.
    #[default]
    Human,
}

/// Parameters of the human-style generator.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct HumanStyle {
    /// Range of the casual-segment slowdown (drawn per segment).
    pub casual_slowdown: (f64, f64),
    /// Precision-segment slowdown (fixed).
    pub precision_slowdown: f64,
    /// Chance of a pause inside each casual segment.
    pub pause_probability: f64,
    /// Pause length range, control steps.
    pub pause_steps: (usize, usize),
    /// Chance of a detour per arm and casual segment.
    pub detour_probability: f64,
    /// Detour peak distance range (m); detours never go down (z ≥ 0).
    pub detour_m: (f64, f64),
    /// Speed changes inside casual segments: the speed swings by ± this fraction along a slow
    /// sine of random period (0.5–2 segment lengths) and phase.
    pub speed_jitter: f64,
}

impl Default for HumanStyle {
    fn default() -> Self {
        Self {
            casual_slowdown: (2.0, 3.0),
            precision_slowdown: 1.3,
            pause_probability: 0.5,
            pause_steps: (5, 20),
            detour_probability: 0.7,
            detour_m: (0.02, 0.05),
            speed_jitter: 0.3,
        }
    }
}

/// Everything that decides how demonstrations move (besides the object poses they draw).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Demonstrator {
    /// Scripted or human-style timing.
    pub style: Style,
    /// The human style's randomness (unused by `Scripted`).
    pub human: HumanStyle,
    /// The grippers' heading.
    pub heading: Heading,
}

/// The feature holding the true object poses where the observed ones are perturbed.
pub const TRUE_ENV_STATE: &str = "true_env_state";

/// One recorded demonstration.
#[derive(Debug, Clone, PartialEq)]
pub struct Demo {
    /// Initial object pose.
    pub object_pose: Vec<f64>,
    /// Per frame: observation qpos (14).
    pub qpos: Vec<[f64; 14]>,
    /// Per frame: qvel (14).
    pub qvel: Vec<[f64; 14]>,
    /// Per frame: object poses as observed (the benchmark's perception: delayed, noisy).
    pub env_state: Vec<Vec<f64>>,
    /// Per frame: the true object poses (written as `true_env_state` where they differ from the
    /// observed ones, so replays start from the true pose).
    pub true_env_state: Vec<Vec<f64>>,
    /// Per frame: the action taken.
    pub actions: Vec<Vec<f64>>,
    /// Per frame: ground-truth phase.
    pub phases: Vec<Phase>,
    /// Per frame: the plan stage its action aims at (`approach`, `grasp`, …; [`Plan::stages`]).
    pub stages: Vec<&'static str>,
    /// First step (1-based count) at which reward 4 was reached.
    pub success_step: usize,
    /// Attempts it took (failed ones are redrawn).
    pub attempts: usize,
    /// Rendered `top` frames (`frames × height × width × 3`) with their size, if rendered.
    pub top: Option<(usize, usize, std::sync::Arc<Vec<u8>>)>,
}

impl Demo {
    /// As a dataset episode: state = qpos; extras `qvel`, `env_state` (and `true_env_state` where
    /// perception is perturbed); phase labels.
    pub fn to_episode(&self, index: usize) -> Episode {
        let t = self.actions.len();
        let flat = |rows: &mut dyn Iterator<Item = &[f64]>| {
            rows.flat_map(|r| r.iter().map(|&v| v as f32))
                .collect::<Vec<f32>>()
        };
        let dim = self.env_state.first().map_or(0, Vec::len);
        let mut extra = vec![
            Feature {
                name: "qvel".into(),
                values: Matrix::new(t, 14, flat(&mut self.qvel.iter().map(|r| r.as_slice()))),
            },
            Feature {
                name: "env_state".into(),
                values: Matrix::new(
                    t,
                    dim,
                    flat(&mut self.env_state.iter().map(|r| r.as_slice())),
                ),
            },
        ];
        if self.true_env_state != self.env_state {
            extra.push(Feature {
                name: TRUE_ENV_STATE.into(),
                values: Matrix::new(
                    t,
                    dim,
                    flat(&mut self.true_env_state.iter().map(|r| r.as_slice())),
                ),
            });
        }
        Episode {
            index,
            state: Matrix::new(t, 14, flat(&mut self.qpos.iter().map(|r| r.as_slice()))),
            action: Matrix::new(t, 14, flat(&mut self.actions.iter().map(|r| r.as_slice()))),
            extra,
            cameras: self
                .top
                .iter()
                .map(|(h, w, pixels)| CameraStream {
                    name: "top".into(),
                    height: *h,
                    width: *w,
                    frames: t,
                    source: CameraSource::Memory {
                        pixels: pixels.clone(),
                    },
                    frame_map: None,
                })
                .collect(),
            phases: Some(self.phases.clone()),
            source: Default::default(),
            provenance: None,
        }
    }
}

/// The human-style time warp and detours of one episode.
pub fn human_warp<R: Rng>(
    plan: &Plan,
    style: &HumanStyle,
    rng: &mut R,
) -> (Vec<f64>, Vec<Detour>, Vec<Detour>) {
    let bp = plan.breakpoints();
    let segments: Vec<(f64, f64)> = bp.windows(2).map(|w| (w[0], w[1])).collect();
    struct Seg {
        slowdown: f64,
        pause_at: Option<f64>,
        pause_len: usize,
        /// (cycles over the segment, phase) of the speed swing; none in precision segments.
        swing: Option<(f64, f64)>,
    }
    let mut left = Vec::new();
    let mut right = Vec::new();
    let segs: Vec<Seg> = segments
        .iter()
        .map(|&(a, b)| {
            if plan.phase((a + b) / 2.0) == Phase::Precision {
                return Seg {
                    slowdown: style.precision_slowdown,
                    pause_at: None,
                    pause_len: 0,
                    swing: None,
                };
            }
            let detour = |rng: &mut R| {
                let r = rng.gen_range(style.detour_m.0..=style.detour_m.1);
                let (th, ph) = (
                    rng.gen_range(0.0..std::f64::consts::TAU),
                    rng.gen_range(0.0..std::f64::consts::FRAC_PI_2),
                );
                Detour {
                    from: a,
                    to: b,
                    offset: [
                        r * ph.cos() * th.cos(),
                        r * ph.cos() * th.sin(),
                        r * ph.sin(),
                    ],
                }
            };
            if rng.gen_bool(style.detour_probability) {
                left.push(detour(rng));
            }
            if rng.gen_bool(style.detour_probability) {
                right.push(detour(rng));
            }
            let pause = rng.gen_bool(style.pause_probability);
            Seg {
                slowdown: rng.gen_range(style.casual_slowdown.0..=style.casual_slowdown.1),
                pause_at: pause.then(|| rng.gen_range(a..b)),
                pause_len: if pause {
                    rng.gen_range(style.pause_steps.0..=style.pause_steps.1)
                } else {
                    0
                },
                swing: (style.speed_jitter > 0.0).then(|| {
                    (
                        rng.gen_range(0.5..2.0),
                        rng.gen_range(0.0..std::f64::consts::TAU),
                    )
                }),
            }
        })
        .collect();
    let end = plan.duration();
    let mut warp = vec![0.0];
    let mut t: f64 = 0.0;
    let mut paused = vec![false; segs.len()];
    while t < end {
        let k = segments
            .iter()
            .position(|&(a, b)| t >= a && t < b)
            .unwrap_or(segs.len() - 1);
        let s = &segs[k];
        if let Some(at) = s.pause_at {
            if !paused[k] && t >= at {
                paused[k] = true;
                warp.extend(std::iter::repeat_n(t, s.pause_len));
            }
        }
        let mut rate = 1.0 / s.slowdown;
        if let Some((cycles, phase)) = s.swing {
            let (a, b) = segments[k];
            let u = (t - a) / (b - a).max(1e-9);
            rate *= 1.0 + style.speed_jitter * (std::f64::consts::TAU * cycles * u + phase).sin();
        }
        t = (t + rate.max(0.05 / s.slowdown)).min(end);
        warp.push(t);
    }
    (warp, left, right)
}

/// Records one successful demonstration: draws object poses (and human-style randomness) until a
/// rollout reaches reward 4 within the task budget, at most `max_attempts` times.
pub fn record(
    model: &AlohaModel,
    demonstrator: &Demonstrator,
    rng: &mut impl Rng,
    max_attempts: usize,
) -> Result<Demo, SimError> {
    let task = model.config().task;
    let budget = task.episode_len();
    for attempt in 1..=max_attempts {
        let pose = sample_object_pose(task, rng);
        let plan = Plan::new(model, &pose, demonstrator.heading)
            .ok_or_else(|| SimError::Input(format!("no scripted plan for {} yet", task.name())))?;
        let mut policy = match demonstrator.style {
            Style::Scripted => ScriptedPolicy::new(model, plan),
            Style::Human => {
                let (warp, l, r) = human_warp(&plan, &demonstrator.human, rng);
                ScriptedPolicy::with_warp(model, plan, warp, l, r)
            }
        }
        .ok_or_else(|| SimError::Input("the model lacks the arms' gripper links".into()))?;
        let steps = policy.steps();
        if steps > budget {
            continue;
        }
        if let Some(demo) = play(model, &mut policy, &pose, steps, attempt)? {
            return Ok(demo);
        }
    }
    Err(SimError::Input(format!(
        "no successful {} demonstration in {max_attempts} attempts",
        task.name()
    )))
}

/// Records `episodes` demonstrations in parallel; demonstration i draws from `seed + i`, so the
/// set does not depend on the thread count. `done` is called after each one (progress).
pub fn record_many(
    model: &AlohaModel,
    demonstrator: &Demonstrator,
    seed: u64,
    episodes: usize,
    max_attempts: usize,
    done: &(dyn Fn() + Sync),
) -> Result<Vec<Demo>, SimError> {
    use rand::SeedableRng;
    use rayon::prelude::*;
    (0..episodes)
        .into_par_iter()
        .map(|i| {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed.wrapping_add(i as u64));
            let d = record(model, demonstrator, &mut rng, max_attempts);
            done();
            d
        })
        .collect()
}

fn play(
    model: &AlohaModel,
    policy: &mut ScriptedPolicy,
    pose: &[f64],
    steps: usize,
    attempt: usize,
) -> Result<Option<Demo>, SimError> {
    let mut env = model.env();
    let mut obs = env.reset(pose)?;
    policy.reset(0).map_err(SimError::Input)?;
    let mut demo = Demo {
        object_pose: pose.to_vec(),
        qpos: Vec::new(),
        qvel: Vec::new(),
        env_state: Vec::new(),
        true_env_state: Vec::new(),
        actions: Vec::new(),
        phases: Vec::new(),
        stages: Vec::new(),
        success_step: 0,
        attempts: attempt,
        top: None,
    };
    for step in 0..steps {
        let po = crate::rollout::to_policy_observation(&obs, step);
        let action = policy.act(&po).map_err(SimError::Input)?;
        demo.qpos.push(obs.qpos);
        demo.qvel.push(obs.qvel);
        demo.env_state.push(obs.env_state.clone());
        demo.true_env_state.push(env.true_object_pose());
        demo.phases.push(policy.phase(step));
        demo.stages.push(policy.stage(step));
        let s = env.step(&action)?;
        demo.actions.push(action);
        if s.reward == 4 && demo.success_step == 0 {
            demo.success_step = step + 1;
        }
        obs = s.observation;
    }
    Ok((demo.success_step > 0).then_some(demo))
}

/// Renders a recorded demonstration's `top` camera: replays its actions from its object pose
/// (stepping is deterministic, and rendering does not touch the physics) and captures the frame
/// each action was taken from. Fails if the replay leaves the recorded trajectory.
pub fn render_demo(
    model: &AlohaModel,
    demo: &mut Demo,
    camera: &mut Camera,
) -> Result<(), SimError> {
    let mut env = model.env();
    env.reset(&demo.object_pose)?;
    let mut pixels = Vec::new();
    for (t, action) in demo.actions.iter().enumerate() {
        if env.observation().qpos != demo.qpos[t] {
            return Err(SimError::Render(format!(
                "replay left the recorded trajectory at frame {t}"
            )));
        }
        pixels.extend(camera.capture(&mut env)?);
        env.step(action)?;
    }
    demo.top = Some((camera.height(), camera.width(), std::sync::Arc::new(pixels)));
    Ok(())
}
