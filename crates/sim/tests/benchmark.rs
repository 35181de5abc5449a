//! Benchmark settings: the actuation limits and the perceived object pose are applied exactly as
//! documented, are deterministic and leave `standard` untouched (replays in a setting: demos.rs).

use std::path::PathBuf;

use demospeedup_sim::{AlohaModel, Benchmark, Dynamics, EnvConfig, Task, START_ACTION};

fn load(task: Task, dynamics: Dynamics) -> AlohaModel {
    let assets = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../third_party/aloha-assets");
    AlohaModel::load(
        &assets,
        EnvConfig {
            task,
            high_gain_gripper: false,
            dynamics,
        },
    )
    .unwrap()
}

const POSE: [f64; 7] = [0.1, 0.5, 0.05, 1.0, 0.0, 0.0, 0.0];

#[test]
fn standard_is_the_idealised_simulator() {
    assert_eq!(Benchmark::Standard.dynamics(), Dynamics::default());
    let d = Benchmark::Realistic.dynamics();
    assert!(d.limits_actuation() && d.perturbs_perception());
    // Same physics whether the limits are absent or too loose to bind.
    let loose = Dynamics {
        arm_velocity: Some(1e9),
        gripper_velocity: Some(1e9),
        ..Default::default()
    };
    let (a, b) = (
        load(Task::TransferCube, Dynamics::default()),
        load(Task::TransferCube, loose),
    );
    let (mut ea, mut eb) = (a.env(), b.env());
    assert_eq!(ea.reset(&POSE).unwrap(), eb.reset(&POSE).unwrap());
    let mut action = START_ACTION;
    action[0] = 0.4;
    action[6] = 1.0;
    for _ in 0..20 {
        assert_eq!(ea.step(&action).unwrap(), eb.step(&action).unwrap());
    }
    assert_eq!(ea.physics_state(), eb.physics_state());
}

#[test]
fn set_points_move_at_the_limited_speed() {
    let d = Dynamics {
        arm_velocity: Some(2.0),
        gripper_velocity: Some(4.0),
        ..Default::default()
    };
    let model = load(Task::TransferCube, d);
    let mut env = model.env();
    env.reset(&POSE).unwrap();
    let mut action = START_ACTION;
    action[0] = 1.0; // left waist: 1 rad away
    action[6] = 1.0; // left gripper: fully open
    action[9] = 1.16 + 0.01; // right elbow: within one step's reach
    env.step(&action).unwrap();
    let ctrl = env.data_mut().ctrl().to_vec();
    // 10 physics steps of 0.002 s: 2 rad/s → 0.04 rad; 4 openings/s → 0.08 of 0.03956 m.
    assert!((ctrl[0] - 0.04).abs() < 1e-12, "{}", ctrl[0]);
    let finger0 = 0.02239;
    assert!(
        (ctrl[6] - (finger0 + 0.08 * 0.03956)).abs() < 1e-12,
        "{}",
        ctrl[6]
    );
    assert!((ctrl[7] + ctrl[6]).abs() < 1e-15);
    assert!((ctrl[10] - 1.17).abs() < 1e-12, "{}", ctrl[10]);
    for _ in 0..30 {
        env.step(&action).unwrap();
    }
    assert!(
        (env.data_mut().ctrl()[0] - 1.0).abs() < 1e-12,
        "reaches the command"
    );
}

#[test]
fn servo_lag_is_a_first_order_filter_of_the_command() {
    let model = load(Task::TransferCube, Benchmark::ServoLag.dynamics());
    let mut env = model.env();
    env.reset(&POSE).unwrap();
    let mut action = START_ACTION;
    action[0] = 1.0;
    action[6] = 1.0;
    env.step(&action).unwrap();
    let ctrl = env.data_mut().ctrl().to_vec();
    // τ = 0.1 s over one 20 ms step: 1 − e^(−0.2) of the way; the gripper is not lagged.
    assert!(
        (ctrl[0] - (1.0 - (-0.2f64).exp())).abs() < 1e-12,
        "{}",
        ctrl[0]
    );
    assert!((ctrl[6] - 0.05800).abs() < 1e-12, "{}", ctrl[6]);
    for _ in 0..9 {
        env.step(&action).unwrap();
    }
    assert!((env.data_mut().ctrl()[0] - (1.0 - (-2.0f64).exp())).abs() < 1e-12);
}

#[test]
fn perceived_pose_is_delayed_biased_noisy_and_seeded() {
    let d = Dynamics {
        pose_noise_m: 0.002,
        pose_bias_m: 0.003,
        pose_latency_steps: 3,
        ..Default::default()
    };
    let model = load(Task::TransferCube, d);
    let run = || {
        let mut env = model.env();
        let mut seen = vec![env.reset(&POSE).unwrap().env_state];
        let mut truth = vec![env.true_object_pose()];
        for t in 1..=200 {
            if t == 100 {
                // Move the cube by 10 cm: the policy sees it 3 steps later.
                let mut p = env.true_object_pose();
                p[0] += 0.1;
                env.place_objects(&p).unwrap();
            }
            seen.push(env.step(&START_ACTION).unwrap().observation.env_state);
            truth.push(env.true_object_pose());
        }
        (seen, truth)
    };
    let (seen, truth) = run();
    assert_eq!(run().0, seen, "same pose, same perception");
    // Orientation is the true one 3 steps ago, exactly; positions carry bias + noise.
    for t in 0..seen.len() {
        assert_eq!(seen[t][3..], truth[t.saturating_sub(3)][3..], "step {t}");
    }
    let x: Vec<f64> = seen.iter().map(|s| s[0]).collect();
    let before = &x[20..100];
    let mean = before.iter().sum::<f64>() / before.len() as f64;
    let sd = (before.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / before.len() as f64).sqrt();
    assert!((0.0012..0.0030).contains(&sd), "per-step noise σ {sd}");
    assert!(
        (mean - 0.1).abs() > 1e-4 && (mean - 0.1).abs() < 0.012,
        "bias {}",
        mean - 0.1
    );
    // Step 100 moved it; observations after steps 100–102 still show the old pose.
    assert!(
        x[100..103].iter().all(|v| (v - mean).abs() < 0.02),
        "{:?}",
        &x[98..106]
    );
    assert!(
        x[103..].iter().all(|v| (v - mean - 0.1).abs() < 0.02),
        "{:?}",
        &x[98..106]
    );
    // Another initial pose draws another bias.
    let mut env = model.env();
    let mut other = POSE;
    other[1] = 0.55;
    let o = env.reset(&other).unwrap().env_state;
    assert!(((o[0] - 0.1) - (seen[0][0] - 0.1)).abs() > 1e-6);
}
