//! The ALOHA environments on the real MuJoCo models (assets from scripts/fetch-mujoco.sh).

use std::path::PathBuf;

use demospeedup_sim::{sample_object_pose, AlohaModel, EnvConfig, Task};
use rand::SeedableRng;

fn assets() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../third_party/aloha-assets")
}

fn load(task: Task, high_gain_gripper: bool) -> AlohaModel {
    AlohaModel::load(
        &assets(),
        EnvConfig {
            task,
            high_gain_gripper,
            dynamics: Default::default(),
        },
    )
    .unwrap()
}

const START: [f64; 14] = demospeedup_sim::START_ACTION;

#[test]
fn start_action_by_hand() {
    // (0.02239 − 0.01844) / (0.05800 − 0.01844) = 0.0998483…
    assert!((START[6] - 0.0998483).abs() < 1e-6 && START[6] == START[13]);
    assert_eq!(&START[..6], &[0.0, -0.96, 1.16, 0.0, -0.3, 0.0]);
}

#[test]
fn both_tasks_load_with_both_gains() {
    for task in [Task::TransferCube, Task::Insertion] {
        assert_eq!(load(task, false).finger_kp(), vec![200.0; 4]);
        assert_eq!(load(task, true).finger_kp(), vec![400.0; 4]);
    }
    let err = AlohaModel::load(
        &PathBuf::from("/nonexistent"),
        EnvConfig {
            task: Task::TransferCube,
            high_gain_gripper: false,
            dynamics: Default::default(),
        },
    )
    .err()
    .unwrap();
    assert!(
        err.to_string()
            .contains("/nonexistent/bimanual_viperx_transfer_cube.xml"),
        "{err}"
    );
}

#[test]
fn reset_gives_the_start_pose_and_object_pose() {
    let model = load(Task::Insertion, false);
    let mut env = model.env();
    let pose = sample_object_pose(
        Task::Insertion,
        &mut rand_chacha::ChaCha8Rng::seed_from_u64(3),
    );
    let obs = env.reset(&pose).unwrap();
    for (g, w) in obs.qpos.iter().zip(START) {
        assert!((g - w).abs() < 1e-6, "{:?}", obs.qpos);
    }
    assert_eq!(obs.env_state, pose);
    assert!(obs.qvel.iter().all(|&v| v == 0.0));
    assert_eq!(env.reward(), 0);
    assert!(env.reset(&pose[..7]).is_err());
    assert!(env.step(&[0.0; 13]).is_err());
}

#[test]
fn stepping_is_bit_deterministic_and_holds_the_pose() {
    let model = load(Task::TransferCube, false);
    let pose = sample_object_pose(
        Task::TransferCube,
        &mut rand_chacha::ChaCha8Rng::seed_from_u64(11),
    );
    let run = || {
        let mut env = model.env();
        env.reset(&pose).unwrap();
        let mut action = START;
        for t in 0..60 {
            action[0] = 0.2 * (t as f64 * 0.1).sin();
            action[6] = if t < 30 { 1.0 } else { 0.0 };
            env.step(&action).unwrap();
        }
        env.physics_state()
    };
    let a = run();
    let b = std::thread::scope(|s| s.spawn(run).join().unwrap());
    assert_eq!(a, b, "two runs with the same inputs differ");
    assert!((a.2 - 60.0 * 0.02).abs() < 1e-9, "simulated time {}", a.2);
    // Holding the start pose: the cube stays where it was put (on the table).
    let mut env = model.env();
    env.reset(&pose).unwrap();
    for _ in 0..25 {
        env.step(&START).unwrap();
    }
    let obs = env.observation();
    assert!((obs.env_state[0] - pose[0]).abs() < 1e-3 && (obs.env_state[1] - pose[1]).abs() < 1e-3);
    assert!(
        (obs.qpos[1] - START[1]).abs() < 0.05,
        "shoulder drifted to {}",
        obs.qpos[1]
    );
}

#[test]
fn rewards_fire_on_hand_placed_contacts() {
    // Transfer cube: cube in the air against the right arm's right finger → 2; against the left
    // arm's left finger → 4. (A geom's frame is its mesh's centre; 2 cm along +y the cube overlaps
    // that finger's pad and not its twin.)
    let model = load(Task::TransferCube, false);
    let mut env = model.env();
    env.reset(&[0.1, 0.5, 0.05, 1.0, 0.0, 0.0, 0.0]).unwrap();
    assert_eq!(env.reward(), 0, "cube resting on the table");
    let right = env
        .geom_position("vx300s_right/10_right_gripper_finger")
        .unwrap();
    env.place_objects(&[right[0], right[1] + 0.02, right[2], 1.0, 0.0, 0.0, 0.0])
        .unwrap();
    assert_eq!(env.reward(), 2, "cube touching the right finger in the air");
    let left = env
        .geom_position("vx300s_left/10_left_gripper_finger")
        .unwrap();
    env.place_objects(&[left[0], left[1] + 0.02, left[2], 1.0, 0.0, 0.0, 0.0])
        .unwrap();
    assert_eq!(env.reward(), 4, "cube touching the left finger in the air");

    // Insertion: the peg on the pin → 4; peg inside the socket, both in the air → 3.
    let model = load(Task::Insertion, false);
    let mut env = model.env();
    let rest = [
        0.15, 0.5, 0.05, 1.0, 0.0, 0.0, 0.0, -0.15, 0.5, 0.05, 1.0, 0.0, 0.0, 0.0,
    ];
    env.reset(&rest).unwrap();
    assert_eq!(env.reward(), 0);
    let air_socket = [0.0, 0.5, 0.3, 1.0, 0.0, 0.0, 0.0];
    let mut pose: Vec<f64> = [0.0, 0.5, 0.6, 1.0, 0.0, 0.0, 0.0]
        .iter()
        .chain(&air_socket)
        .copied()
        .collect();
    env.place_objects(&pose).unwrap();
    let pin = env.geom_position("pin").unwrap();
    pose[..3].copy_from_slice(&pin);
    env.place_objects(&pose).unwrap();
    assert_eq!(env.reward(), 4, "peg overlapping the pin");
    // Shifted along the socket past the pin's end and up into the top wall (socket-2).
    pose[..3].copy_from_slice(&[pin[0] + 0.105, pin[1], pin[2] + 0.012]);
    env.place_objects(&pose).unwrap();
    assert_eq!(
        env.reward(),
        3,
        "peg touching the socket wall, both in the air"
    );
}

/// A test double: holds the start pose forever.
struct Hold;

impl demospeedup_core::policy::Policy for Hold {
    fn name(&self) -> String {
        "hold".into()
    }
    fn reset(&mut self, _episode: usize) -> Result<(), String> {
        Ok(())
    }
    fn act(&mut self, _o: &demospeedup_core::policy::Observation) -> Result<Vec<f64>, String> {
        Ok(START.to_vec())
    }
}

#[test]
fn runner_is_parallel_deterministic_and_reports_failures() {
    use demospeedup_sim::rollout::rollout;
    let model = load(Task::TransferCube, true);
    let poses = demospeedup_sim::object_poses(Task::TransferCube, 4, 7);
    let make = |_: usize| -> Result<Box<dyn demospeedup_core::policy::Policy>, String> {
        Ok(Box::new(Hold))
    };
    let results = demospeedup_sim::evaluate(&model, &make, &poses, 40, None).unwrap();
    let sequential: Vec<_> = poses
        .iter()
        .enumerate()
        .map(|(i, p)| rollout(&model, &mut Hold, i, p, 40).unwrap())
        .collect();
    assert_eq!(results, sequential);
    assert!(results
        .iter()
        .all(|r| !r.success && r.max_reward == 0 && r.steps_to_success.is_none()));
    let m = demospeedup_sim::metrics(Task::TransferCube, "hold", results);
    assert_eq!((m.success_rate, m.mean_success_len), (0.0, None));
    assert!(m.success_ci95[1] > 0.0 && m.success_ci95[0] == 0.0);
}

/// The end-effector point sits between the finger pads, mirrored between the arms, and IK reaches
/// poses the arm can take.
#[test]
fn ik_end_effector_is_symmetric_and_converges() {
    use demospeedup_sim::ik::{mat_to_quat, Arm, ArmIk, EePose};
    let model = load(Task::TransferCube, false);
    let start = [0.0, -0.96, 1.16, 0.0, -0.3, 0.0];
    let left = ArmIk::new(&model, Arm::Left).unwrap().forward(&start).0;
    let right = ArmIk::new(&model, Arm::Right).unwrap().forward(&start).0;
    assert!(
        (left[0] + right[0]).abs() < 1e-5
            && (left[1] - right[1]).abs() < 1e-5
            && (left[2] - right[2]).abs() < 1e-5,
        "{left:?} vs {right:?}"
    );
    // 13.5 cm ahead of gripper_link: at the start pose the point is ~0.18 m from the centre line.
    assert!(
        (left[0] + 0.183).abs() < 0.01 && (left[2] - 0.307).abs() < 0.01,
        "{left:?}"
    );
    for arm in [Arm::Left, Arm::Right] {
        let mut ik = ArmIk::new(&model, arm).unwrap();
        // Reach a pose 5 cm away from a perturbed start.
        let target_q = [0.1, -0.7, 0.9, 0.05, -0.2, 0.1];
        let (tp, tr) = ik.forward(&target_q);
        let quat = mat_to_quat(&tr);
        let (q, err) = ik.solve(&EePose { pos: tp, quat }, start);
        assert!(err < 1e-3, "{arm:?}: position error {err}");
        let (p2, _) = ik.forward(&q);
        assert!((0..3).all(|i| (p2[i] - tp[i]).abs() < 1e-3));
    }
}

/// The `top` camera through EGL: the image changes as the arm moves, and the red cube is in view.
#[test]
fn renders_the_top_camera() {
    use demospeedup_sim::render::{Camera, Quality};
    let model = load(Task::TransferCube, false);
    let mut env = model.env();
    env.reset(&[0.1, 0.5, 0.05, 1.0, 0.0, 0.0, 0.0]).unwrap();
    let mut cam = Camera::top(&model, 80, 60, Quality::Fast).unwrap();
    let before = cam.capture(&mut env).unwrap();
    assert_eq!(before.len(), 80 * 60 * 3);
    let red = before
        .chunks_exact(3)
        .filter(|p| p[0] > 150 && p[1] < 60 && p[2] < 60)
        .count();
    assert!(red > 0, "no red cube pixels in view");
    let mut action = START;
    action[0] = 0.6;
    action[7] = -0.6;
    for _ in 0..30 {
        env.step(&action).unwrap();
    }
    let after = cam.capture(&mut env).unwrap();
    let changed = before.iter().zip(&after).filter(|(a, b)| a != b).count();
    assert!(
        changed > 100,
        "only {changed} bytes changed after moving both waists"
    );
    // Rendering leaves the physics alone.
    let state = env.physics_state();
    cam.capture(&mut env).unwrap();
    assert_eq!(env.physics_state(), state);
}
