//! One ALOHA environment: a shared, read-only model and per-rollout `MjData`.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};

use mujoco_rs::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::benchmark::Dynamics;
use crate::error::SimError;
use crate::task::{reward, RewardGeoms, Task};

/// Control period (50 Hz).
pub const CONTROL_DT: f64 = 0.02;
/// Physics steps per control step (MuJoCo's default 0.002 s timestep).
pub const SUBSTEPS: usize = 10;

/// ACT's `START_ARM_POSE`, per arm: 6 joints, left finger, right finger.
const START_ARM_POSE: [f64; 8] = [0.0, -0.96, 1.16, 0.0, -0.3, 0.0, 0.02239, -0.02239];
/// Finger joint positions of a closed / open gripper (ACT's puppet constants).
const GRIPPER_CLOSE: f64 = 0.01844;
const GRIPPER_OPEN: f64 = 0.05800;

/// The 14-D action that holds the start pose (grippers at the start finger position, normalised).
pub const START_ACTION: [f64; 14] = {
    let g = (START_ARM_POSE[6] - GRIPPER_CLOSE) / (GRIPPER_OPEN - GRIPPER_CLOSE);
    let a = START_ARM_POSE;
    [
        a[0], a[1], a[2], a[3], a[4], a[5], g, a[0], a[1], a[2], a[3], a[4], a[5], g,
    ]
};

/// Which task and variant to load.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnvConfig {
    /// The task.
    pub task: Task,
    /// Finger kp 400 instead of 200 (the paper's setting for accelerated policies).
    pub high_gain_gripper: bool,
    /// Actuation and perception of the benchmark setting ([`crate::Benchmark::dynamics`]).
    pub dynamics: Dynamics,
}

/// A loaded task model, shareable across threads (one [`AlohaEnv`] per thread).
pub struct AlohaModel {
    model: MjModel,
    config: EnvConfig,
    geoms: RewardGeoms,
    path: PathBuf,
}

// SAFETY: MjModel is read-only after loading here; MuJoCo allows concurrent reads of one mjModel
// from several threads, each with its own mjData (its documented multi-threading pattern).
unsafe impl Sync for AlohaModel {}
// SAFETY: the model owns its memory and has no thread affinity.
unsafe impl Send for AlohaModel {}

impl AlohaModel {
    /// Loads the task XML from `assets` (third_party/aloha-assets after scripts/fetch-mujoco.sh).
    pub fn load(assets: &Path, config: EnvConfig) -> Result<Self, SimError> {
        config.dynamics.validate().map_err(SimError::Input)?;
        let path = assets.join(config.task.xml(config.high_gain_gripper));
        let model = MjModel::from_xml(&path).map_err(|e| SimError::Model {
            path: path.clone(),
            detail: e.to_string(),
        })?;
        let geom = |name: &str| {
            model
                .name_to_id(MjtObjBase::mjOBJ_GEOM, name)
                .ok_or_else(|| SimError::Missing {
                    path: path.clone(),
                    kind: "geom",
                    name: name.to_string(),
                })
        };
        let geoms = match config.task {
            Task::TransferCube => RewardGeoms {
                left_finger: geom("vx300s_left/10_left_gripper_finger")?,
                right_finger: geom("vx300s_right/10_right_gripper_finger")?,
                table: geom("table")?,
                object: geom("red_box")?,
                sockets: Vec::new(),
                pin: None,
            },
            Task::Insertion => RewardGeoms {
                left_finger: geom("vx300s_left/10_left_gripper_finger")?,
                right_finger: geom("vx300s_right/10_right_gripper_finger")?,
                table: geom("table")?,
                object: geom("red_peg")?,
                sockets: (1..=4)
                    .map(|i| geom(&format!("socket-{i}")))
                    .collect::<Result<_, _>>()?,
                pin: Some(geom("pin")?),
            },
        };
        let nq = model.ffi().nq as usize;
        let want = 16 + config.task.env_state_dim();
        if nq != want || model.ffi().nu != 16 {
            return Err(SimError::Model {
                path,
                detail: format!(
                    "expected nq = {want} and 16 actuators, found nq = {nq} and {}",
                    model.ffi().nu
                ),
            });
        }
        Ok(Self {
            model,
            config,
            geoms,
            path,
        })
    }

    /// The configuration this model was loaded with.
    pub fn config(&self) -> EnvConfig {
        self.config
    }
    /// The XML it came from.
    pub fn path(&self) -> &Path {
        &self.path
    }
    /// The underlying MuJoCo model.
    pub fn mj_model(&self) -> &MjModel {
        &self.model
    }
    /// Finger actuator gains (kp) of the loaded model, for checks.
    pub fn finger_kp(&self) -> Vec<f64> {
        [6, 7, 14, 15]
            .iter()
            .map(|&a| self.model.actuator_gainprm()[a][0])
            .collect()
    }

    /// A fresh environment on this model.
    pub fn env(&self) -> AlohaEnv<'_> {
        AlohaEnv {
            model: self,
            data: self.model.make_data(),
            steps: 0,
            setpoint: [0.0; 16],
            perception: None,
        }
    }
}

/// What a policy sees after each step (ACT's observation, state part).
#[derive(Debug, Clone, PartialEq)]
pub struct Observation {
    /// 14: per arm 6 joint angles and the normalised gripper opening.
    pub qpos: [f64; 14],
    /// 14: joint velocities, gripper velocity normalised by the same range.
    pub qvel: [f64; 14],
    /// The objects' free-joint qpos (7 per object).
    pub env_state: Vec<f64>,
}

/// One control step's outcome.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    /// Observation after the step.
    pub observation: Observation,
    /// Contact reward 0–4.
    pub reward: u8,
}

/// A running episode.
pub struct AlohaEnv<'m> {
    model: &'m AlohaModel,
    data: MjData<&'m MjModel>,
    steps: usize,
    /// The servos' current set-points (rate-limited actuation only).
    setpoint: [f64; 16],
    /// The perceived object pose's state (perturbed perception only).
    perception: Option<Perception>,
}

/// Per-episode perception state: its own random stream, the bias, and the true poses of the
/// last `latency + 1` steps.
struct Perception {
    rng: ChaCha8Rng,
    bias: Vec<f64>,
    history: VecDeque<Vec<f64>>,
    seen: Vec<f64>,
}

/// A standard normal draw (Box–Muller), so the stream is ours and stable across crate versions.
fn gaussian(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = 1.0 - rng.gen::<f64>();
    let u2: f64 = rng.gen();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

impl Perception {
    /// Seeded by the episode's initial object pose, so the same rollout perceives the same noise
    /// whatever thread or order runs it.
    fn new(d: &Dynamics, pose: &[f64]) -> Self {
        let seed = pose.iter().fold(0x0005_eed0_bec7_u64, |h, v| {
            h.rotate_left(7) ^ v.to_bits().wrapping_mul(0x9e37_79b9_7f4a_7c15)
        });
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let bias = (0..pose.len())
            .map(|i| {
                if i % 7 < 3 {
                    d.pose_bias_m * gaussian(&mut rng)
                } else {
                    0.0
                }
            })
            .collect();
        let mut p = Self {
            rng,
            bias,
            history: VecDeque::new(),
            seen: Vec::new(),
        };
        p.observe(d, pose);
        p
    }

    /// Records the true pose of this step and draws what the policy sees: the pose `latency`
    /// steps ago (the first one before that), plus bias and noise on positions.
    fn observe(&mut self, d: &Dynamics, truth: &[f64]) {
        self.history.push_back(truth.to_vec());
        while self.history.len() > d.pose_latency_steps + 1 {
            self.history.pop_front();
        }
        let old = &self.history[0];
        self.seen = old
            .iter()
            .enumerate()
            .map(|(i, &v)| {
                if i % 7 < 3 {
                    v + self.bias[i] + d.pose_noise_m * gaussian(&mut self.rng)
                } else {
                    v
                }
            })
            .collect();
    }
}

fn normalize_gripper(q: f64) -> f64 {
    (q - GRIPPER_CLOSE) / (GRIPPER_OPEN - GRIPPER_CLOSE)
}

/// Finger position for a normalised gripper command.
pub fn unnormalize_gripper(g: f64) -> f64 {
    g * (GRIPPER_OPEN - GRIPPER_CLOSE) + GRIPPER_CLOSE
}

impl<'m> AlohaEnv<'m> {
    /// Resets arms and controls to the start pose and the objects to `object_pose`
    /// (7 values per object: position, quaternion), then `mj_forward`.
    pub fn reset(&mut self, object_pose: &[f64]) -> Result<Observation, SimError> {
        let dim = self.model.config.task.env_state_dim();
        if object_pose.len() != dim || object_pose.iter().any(|v| !v.is_finite()) {
            return Err(SimError::Input(format!(
                "object pose: expected {dim} finite values, found {:?}",
                object_pose
            )));
        }
        self.data.reset();
        let start: Vec<f64> = START_ARM_POSE
            .iter()
            .chain(START_ARM_POSE.iter())
            .copied()
            .collect();
        self.data.qpos_mut()[..16].copy_from_slice(&start);
        self.data.qpos_mut()[16..].copy_from_slice(object_pose);
        self.data.ctrl_mut().copy_from_slice(&start);
        self.setpoint.copy_from_slice(&start);
        self.data.forward();
        self.steps = 0;
        let d = self.model.config.dynamics;
        self.perception = d
            .perturbs_perception()
            .then(|| Perception::new(&d, object_pose));
        Ok(self.observation())
    }

    /// One 50 Hz control step: 14-D joint-position action (per arm 6 joints + normalised
    /// gripper), 10 physics steps in dm_control's order (`mj_step2`, `mj_step` × 9, `mj_step1`).
    pub fn step(&mut self, action: &[f64]) -> Result<Step, SimError> {
        if action.len() != 14 || action.iter().any(|v| !v.is_finite()) {
            return Err(SimError::Input(format!(
                "action: expected 14 finite values, found {} values",
                action.len()
            )));
        }
        let mut target = [0.0; 16];
        for arm in 0..2 {
            let (a, c) = (
                &action[7 * arm..7 * arm + 7],
                &mut target[8 * arm..8 * arm + 8],
            );
            c[..6].copy_from_slice(&a[..6]);
            let f = unnormalize_gripper(a[6]);
            c[6] = f;
            c[7] = -f;
        }
        let d = self.model.config.dynamics;
        if d.limits_actuation() {
            // Each physics step the set-points move toward the command by at most v·dt.
            let dt = self.model.model.ffi().opt.timestep;
            let arm = d.arm_velocity.map_or(f64::INFINITY, |v| v * dt);
            let finger = d
                .gripper_velocity
                .map_or(f64::INFINITY, |v| v * (GRIPPER_OPEN - GRIPPER_CLOSE) * dt);
            // First-order lag, exact for a command held over the physics step.
            let gain = |tau: Option<f64>| tau.map_or(1.0, |t| 1.0 - (-dt / t).exp());
            let (arm_gain, finger_gain) = (gain(d.arm_lag_s), gain(d.gripper_lag_s));
            for sub in 0..SUBSTEPS {
                for (j, (sp, &t)) in self.setpoint.iter_mut().zip(&target).enumerate() {
                    let (lim, g) = if j % 8 < 6 {
                        (arm, arm_gain)
                    } else {
                        (finger, finger_gain)
                    };
                    *sp += (g * (t - *sp)).clamp(-lim, lim);
                }
                self.data.ctrl_mut().copy_from_slice(&self.setpoint);
                if sub == 0 {
                    self.data.step2();
                } else {
                    self.data.step();
                }
            }
        } else {
            self.data.ctrl_mut().copy_from_slice(&target);
            self.data.step2();
            for _ in 1..SUBSTEPS {
                self.data.step();
            }
        }
        self.data.step1();
        self.steps += 1;
        if let Some(p) = self.perception.as_mut() {
            p.observe(&d, &self.data.qpos()[16..]);
        }
        Ok(Step {
            observation: self.observation(),
            reward: self.reward(),
        })
    }

    /// Control steps since the reset.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// The current observation.
    pub fn observation(&self) -> Observation {
        let (q, v) = (self.data.qpos(), self.data.qvel());
        let mut qpos = [0.0; 14];
        let mut qvel = [0.0; 14];
        for arm in 0..2 {
            qpos[7 * arm..7 * arm + 6].copy_from_slice(&q[8 * arm..8 * arm + 6]);
            qpos[7 * arm + 6] = normalize_gripper(q[8 * arm + 6]);
            qvel[7 * arm..7 * arm + 6].copy_from_slice(&v[8 * arm..8 * arm + 6]);
            qvel[7 * arm + 6] = v[8 * arm + 6] / (GRIPPER_OPEN - GRIPPER_CLOSE);
        }
        Observation {
            qpos,
            qvel,
            env_state: match &self.perception {
                Some(p) => p.seen.clone(),
                None => q[16..].to_vec(),
            },
        }
    }

    /// The objects' true free-joint qpos (what [`Observation::env_state`] shows only in the
    /// `standard` setting).
    pub fn true_object_pose(&self) -> Vec<f64> {
        self.data.qpos()[16..].to_vec()
    }

    /// The contact reward of the current state.
    pub fn reward(&self) -> u8 {
        let contacts: Vec<(usize, usize)> = self
            .data
            .contact()
            .iter()
            .map(|c| (c.geom[0] as usize, c.geom[1] as usize))
            .collect();
        reward(self.model.config.task, &self.model.geoms, |a, b| {
            contacts
                .iter()
                .any(|&(x, y)| (x == a && y == b) || (x == b && y == a))
        })
    }

    /// The contact pairs that involve a task object (the cube; the peg, socket walls and pin)
    /// with a finger, the table or another object — what the rewards look at — as sorted
    /// (low, high) geom ids, each pair once.
    pub fn object_contacts(&self) -> Vec<(usize, usize)> {
        let g = &self.model.geoms;
        let objects: Vec<usize> = std::iter::once(g.object)
            .chain(g.sockets.iter().copied())
            .chain(g.pin)
            .collect();
        let relevant = |x: usize| {
            x == g.left_finger || x == g.right_finger || x == g.table || objects.contains(&x)
        };
        let mut pairs: Vec<(usize, usize)> = self
            .data
            .contact()
            .iter()
            .map(|c| (c.geom[0] as usize, c.geom[1] as usize))
            .filter(|&(a, b)| {
                relevant(a) && relevant(b) && (objects.contains(&a) || objects.contains(&b))
            })
            .map(|(a, b)| (a.min(b), a.max(b)))
            .collect();
        pairs.sort_unstable();
        pairs.dedup();
        pairs
    }

    /// World position of a geom (for placing objects in tests and scripted demonstrations).
    pub fn geom_position(&self, name: &str) -> Option<[f64; 3]> {
        let id = self.model.model.name_to_id(MjtObjBase::mjOBJ_GEOM, name)?;
        Some(self.data.geom_xpos()[id])
    }

    /// Sets the objects' free-joint qpos directly and recomputes contacts (`mj_forward`); for
    /// hand-placed configurations.
    pub fn place_objects(&mut self, object_pose: &[f64]) -> Result<(), SimError> {
        let dim = self.model.config.task.env_state_dim();
        if object_pose.len() != dim {
            return Err(SimError::Input(format!(
                "object pose: expected {dim} values, found {}",
                object_pose.len()
            )));
        }
        self.data.qpos_mut()[16..].copy_from_slice(object_pose);
        self.data.forward();
        Ok(())
    }

    /// The MuJoCo data (for the renderer).
    pub fn data_mut(&mut self) -> &mut MjData<&'m MjModel> {
        &mut self.data
    }

    /// Full physics state (qpos, qvel, time) for determinism checks.
    pub fn physics_state(&self) -> (Vec<f64>, Vec<f64>, f64) {
        (
            self.data.qpos().to_vec(),
            self.data.qvel().to_vec(),
            self.data.time(),
        )
    }
}
