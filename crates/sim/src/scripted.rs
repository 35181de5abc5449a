//! Scripted bimanual demonstrations: end-effector waypoints (ACT's `scripted_policy.py` plan)
//! turned into joint targets by inverse kinematics on the model, every control step.

use demospeedup_core::policy::{Observation, Policy};

use crate::env::AlohaModel;
use crate::ik::{axis_angle, mat_to_quat, quat_mul, slerp, Arm, ArmIk, EePose};
use crate::task::Task;
use demospeedup_core::Phase;
use serde::{Deserialize, Serialize};

/// Which way the demonstrator turns its grippers about the vertical.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Heading {
    /// Toward the target as seen from the arm's base, as a teleoperator grasps: the waist turns
    /// the gripper and the wrist only tilts it.
    #[default]
    Face,
    /// ACT's world-fixed orientations as they stand. With the waist turned toward an object the
    /// wrist must cancel the turn, and from the start pose's nearly straight wrist (a
    /// singularity) that spins forearm roll and wrist rotate by ±π in opposite directions, the
    /// sign set by which side of the arm the object lies on: the same physical motion is two
    /// joint-space modes 2π apart. Every result recorded before the heading existed used it.
    World,
}

/// ACT's joint start pose of one arm (its six joints).
const START_JOINTS: [f64; 6] = [0.0, -0.96, 1.16, 0.0, -0.3, 0.0];

/// One waypoint of an arm: reach `pose` with the gripper at `gripper` (1 open, 0 closed) at step `t`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Waypoint {
    /// Control step.
    pub t: f64,
    /// End-effector pose.
    pub pose: EePose,
    /// Normalised gripper command.
    pub gripper: f64,
}

/// Pose and gripper at step t: linear in position and gripper, slerp in orientation.
pub fn interpolate(traj: &[Waypoint], t: f64) -> (EePose, f64) {
    let Some(first) = traj.first() else {
        return (
            EePose {
                pos: [0.0; 3],
                quat: [1.0, 0.0, 0.0, 0.0],
            },
            0.0,
        );
    };
    if t <= first.t {
        return (first.pose, first.gripper);
    }
    for w in traj.windows(2) {
        let (a, b) = (w[0], w[1]);
        if t <= b.t {
            let u = if b.t > a.t {
                (t - a.t) / (b.t - a.t)
            } else {
                1.0
            };
            let pos = [0, 1, 2].map(|i| a.pose.pos[i] + u * (b.pose.pos[i] - a.pose.pos[i]));
            return (
                EePose {
                    pos,
                    quat: slerp(a.pose.quat, b.pose.quat, u),
                },
                a.gripper + u * (b.gripper - a.gripper),
            );
        }
    }
    let last = traj[traj.len() - 1];
    (last.pose, last.gripper)
}

/// A bimanual plan: both arms' waypoints and the plan-time intervals that are precision phases.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// Left arm.
    pub left: Vec<Waypoint>,
    /// Right arm.
    pub right: Vec<Waypoint>,
    /// Precision intervals [start, end) in plan time; the rest is casual.
    pub precision: Vec<(f64, f64)>,
    /// Named stages (start in plan time, name), in order; each lasts until the next one starts.
    /// They refine the two phases (e.g. `descend` and `grasp` make up the first precision
    /// interval of transfer cube), for measuring which moments limit speed.
    pub stages: Vec<(f64, &'static str)>,
    /// How the grippers' orientations are turned about the vertical.
    pub heading: Heading,
}

impl Plan {
    /// The plan for a task and initial object pose, from the arms' start poses.
    pub fn new(model: &AlohaModel, object_pose: &[f64], heading: Heading) -> Option<Self> {
        let start = |arm| {
            let mut ik = ArmIk::new(model, arm)?;
            let (pos, r) = ik.forward(&START_JOINTS);
            Some(EePose {
                pos,
                quat: mat_to_quat(&r),
            })
        };
        let (init_left, init_right) = (start(Arm::Left)?, start(Arm::Right)?);
        let build = match model.config().task {
            Task::TransferCube => transfer_cube_plan,
            Task::Insertion => insertion_plan,
        };
        Some(build(init_left, init_right, object_pose, heading))
    }
    /// Plan length (the last waypoint's time).
    pub fn duration(&self) -> f64 {
        let end = |v: &[Waypoint]| v.last().map_or(0.0, |w| w.t);
        end(&self.left).max(end(&self.right))
    }
    /// Phase at plan time t.
    pub fn phase(&self, t: f64) -> Phase {
        if self.precision.iter().any(|&(a, b)| t >= a && t < b) {
            Phase::Precision
        } else {
            Phase::Casual
        }
    }
    /// The stage at plan time t.
    pub fn stage(&self, t: f64) -> &'static str {
        self.stages
            .iter()
            .rev()
            .find(|&&(start, _)| t >= start)
            .or(self.stages.first())
            .map_or("", |&(_, name)| name)
    }
    /// Boundaries of the plan's phase segments: every waypoint time of either arm, sorted.
    pub fn breakpoints(&self) -> Vec<f64> {
        let mut b: Vec<f64> = self.left.iter().chain(&self.right).map(|w| w.t).collect();
        b.sort_by(f64::total_cmp);
        b.dedup();
        b
    }
}

/// A smooth detour added to an arm's target during one plan interval: `offset · sin(π u)`,
/// zero at both ends so the path stays continuous.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Detour {
    /// Plan-time interval.
    pub from: f64,
    /// End of the interval.
    pub to: f64,
    /// Peak offset (m).
    pub offset: [f64; 3],
}

fn detour_at(detours: &[Detour], t: f64) -> [f64; 3] {
    let mut d = [0.0; 3];
    for x in detours.iter().filter(|x| t > x.from && t < x.to) {
        let bump = (std::f64::consts::PI * (t - x.from) / (x.to - x.from)).sin();
        for (di, oi) in d.iter_mut().zip(x.offset) {
            *di += oi * bump;
        }
    }
    d
}

/// Plays a [`Plan`] through a time warp (the plan time reached at each control step) and
/// optional detours, turning end-effector targets into joint targets by IK every step.
pub struct ScriptedPolicy<'m> {
    plan: Plan,
    warp: Vec<f64>,
    left_detours: Vec<Detour>,
    right_detours: Vec<Detour>,
    ik_left: ArmIk<'m>,
    ik_right: ArmIk<'m>,
    q_left: [f64; 6],
    q_right: [f64; 6],
}

impl<'m> ScriptedPolicy<'m> {
    /// The brisk scripted demonstrator: plan time = control step.
    pub fn new(model: &'m AlohaModel, plan: Plan) -> Option<Self> {
        let steps = plan.duration().ceil() as usize + 1;
        Self::with_warp(
            model,
            plan,
            (0..=steps).map(|s| s as f64).collect(),
            Vec::new(),
            Vec::new(),
        )
    }

    /// A plan played through `warp[step]` = plan time, with detours per arm.
    pub fn with_warp(
        model: &'m AlohaModel,
        plan: Plan,
        warp: Vec<f64>,
        left_detours: Vec<Detour>,
        right_detours: Vec<Detour>,
    ) -> Option<Self> {
        Some(Self {
            plan,
            warp,
            left_detours,
            right_detours,
            ik_left: ArmIk::new(model, Arm::Left)?,
            ik_right: ArmIk::new(model, Arm::Right)?,
            q_left: START_JOINTS,
            q_right: START_JOINTS,
        })
    }

    /// Control steps this demonstration takes.
    pub fn steps(&self) -> usize {
        self.warp.len().saturating_sub(1)
    }

    /// Ground-truth phase of control step `step` (of the plan time its action aims at).
    pub fn phase(&self, step: usize) -> Phase {
        self.plan.phase(self.plan_time(step + 1))
    }

    /// The plan stage control step `step` aims at.
    pub fn stage(&self, step: usize) -> &'static str {
        self.plan.stage(self.plan_time(step + 1))
    }

    fn plan_time(&self, step: usize) -> f64 {
        self.warp
            .get(step)
            .or(self.warp.last())
            .copied()
            .unwrap_or(0.0)
    }
}

fn offset(p: [f64; 3], d: [f64; 3]) -> [f64; 3] {
    [p[0] + d[0], p[1] + d[1], p[2] + d[2]]
}

/// The transfer-cube plan: ACT's `PickAndTransferPolicy` poses (mocap frame, world-aligned at
/// the model's qpos0; pick tilted 60°, left gripper rolled 90° to close across the right one's
/// fingers) on a brisker timeline with clear phases. Precision: descend and close on the cube
/// (40–75), meet and hand over (105–145); casual: approach, carry, retreat.
fn transfer_cube_plan(
    init_left: EePose,
    init_right: EePose,
    object_pose: &[f64],
    heading: Heading,
) -> Plan {
    let cube = [object_pose[0], object_pose[1], object_pose[2]];
    let meet = [0.0, 0.5, 0.25];
    let identity = [1.0, 0.0, 0.0, 0.0];
    let pick = quat_mul(identity, axis_angle([0.0, 1.0, 0.0], -60.0));
    let meet_left = axis_angle([1.0, 0.0, 0.0], 90.0);
    let w = |t: f64, pos: [f64; 3], quat: [f64; 4], gripper: f64| Waypoint {
        t,
        pose: EePose { pos, quat },
        gripper,
    };
    let wait_left = offset(meet, [-0.1, 0.0, -0.02]);
    let grasp_left = offset(meet, [0.02, 0.0, -0.02]);
    let left = vec![
        w(0.0, init_left.pos, init_left.quat, 0.0),
        w(60.0, wait_left, meet_left, 1.0),
        w(105.0, wait_left, meet_left, 1.0),
        w(130.0, grasp_left, meet_left, 1.0),
        w(145.0, grasp_left, meet_left, 0.0),
        w(175.0, wait_left, identity, 0.0),
    ];
    let right = vec![
        w(0.0, init_right.pos, init_right.quat, 0.0),
        w(40.0, offset(cube, [0.0, 0.0, 0.08]), pick, 1.0),
        w(60.0, offset(cube, [0.0, 0.0, -0.015]), pick, 1.0),
        w(75.0, offset(cube, [0.0, 0.0, -0.015]), pick, 0.0),
        w(105.0, offset(meet, [0.05, 0.0, 0.0]), pick, 0.0),
        w(115.0, meet, pick, 0.0),
        w(145.0, meet, pick, 1.0),
        w(175.0, offset(meet, [0.1, 0.0, 0.0]), pick, 1.0),
    ];
    Plan {
        left,
        right,
        precision: vec![(40.0, 75.0), (105.0, 145.0)],
        stages: vec![
            (0.0, "approach"),
            (40.0, "descend"),
            (60.0, "grasp"),
            (75.0, "carry"),
            (105.0, "meet"),
            (130.0, "handover"),
            (145.0, "retreat"),
        ],
        heading,
    }
}

/// The insertion plan: ACT's `InsertionPolicy` poses (right arm picks the peg, left the socket,
/// both tilted 60°, meet at (0, 0.5, 0.15) and push together) on a brisker timeline. Precision:
/// descend and close on the objects (60–110), align and insert (150–200); casual: approach, carry.
fn insertion_plan(
    init_left: EePose,
    init_right: EePose,
    object_pose: &[f64],
    heading: Heading,
) -> Plan {
    let peg = [object_pose[0], object_pose[1], object_pose[2]];
    let socket = [object_pose[7], object_pose[8], object_pose[9]];
    let meet = [0.0, 0.5, 0.15];
    let lift_right = 0.00715;
    let pick_right = axis_angle([0.0, 1.0, 0.0], -60.0);
    let pick_left = axis_angle([0.0, 1.0, 0.0], 60.0);
    let w = |t: f64, pos: [f64; 3], quat: [f64; 4], gripper: f64| Waypoint {
        t,
        pose: EePose { pos, quat },
        gripper,
    };
    let left = vec![
        w(0.0, init_left.pos, init_left.quat, 0.0),
        w(60.0, offset(socket, [0.0, 0.0, 0.08]), pick_left, 1.0),
        w(90.0, offset(socket, [0.0, 0.0, -0.03]), pick_left, 1.0),
        w(110.0, offset(socket, [0.0, 0.0, -0.03]), pick_left, 0.0),
        w(150.0, offset(meet, [-0.1, 0.0, 0.0]), pick_left, 0.0),
        w(185.0, offset(meet, [-0.035, 0.0, 0.0]), pick_left, 0.0),
        w(200.0, offset(meet, [-0.035, 0.0, 0.0]), pick_left, 0.0),
    ];
    let right = vec![
        w(0.0, init_right.pos, init_right.quat, 0.0),
        w(60.0, offset(peg, [0.0, 0.0, 0.08]), pick_right, 1.0),
        w(90.0, offset(peg, [0.0, 0.0, -0.03]), pick_right, 1.0),
        w(110.0, offset(peg, [0.0, 0.0, -0.03]), pick_right, 0.0),
        w(150.0, offset(meet, [0.1, 0.0, lift_right]), pick_right, 0.0),
        w(
            185.0,
            offset(meet, [0.035, 0.0, lift_right]),
            pick_right,
            0.0,
        ),
        w(
            200.0,
            offset(meet, [0.035, 0.0, lift_right]),
            pick_right,
            0.0,
        ),
    ];
    Plan {
        left,
        right,
        precision: vec![(60.0, 110.0), (150.0, 200.0)],
        stages: vec![
            (0.0, "approach"),
            (60.0, "descend"),
            (90.0, "grasp"),
            (110.0, "carry"),
            (150.0, "align"),
            (185.0, "insert"),
        ],
        heading,
    }
}

impl Policy for ScriptedPolicy<'_> {
    fn name(&self) -> String {
        "scripted".into()
    }
    fn reset(&mut self, _episode: usize) -> Result<(), String> {
        self.q_left = START_JOINTS;
        self.q_right = START_JOINTS;
        Ok(())
    }
    fn act(&mut self, observation: &Observation) -> Result<Vec<f64>, String> {
        // The target of step s is the pose the plan reaches at the next step's plan time.
        let t = self.plan_time(observation.step + 1);
        let (mut pl, gl) = interpolate(&self.plan.left, t);
        let (mut pr, gr) = interpolate(&self.plan.right, t);
        let (dl, dr) = (
            detour_at(&self.left_detours, t),
            detour_at(&self.right_detours, t),
        );
        for i in 0..3 {
            pl.pos[i] += dl[i];
            pr.pos[i] += dr[i];
        }
        if self.plan.heading == Heading::Face {
            (pl, pr) = (self.ik_left.facing(&pl), self.ik_right.facing(&pr));
        }
        self.q_left = self.ik_left.solve(&pl, self.q_left).0;
        self.q_right = self.ik_right.solve(&pr, self.q_right).0;
        let mut action = Vec::with_capacity(14);
        action.extend_from_slice(&self.q_left);
        action.push(gl);
        action.extend_from_slice(&self.q_right);
        action.push(gr);
        Ok(action)
    }
}
