//! Demonstrations: scripted ones succeed; human-style ones succeed, are slower, and vary more in
//! casual than in precision phases.

use std::path::PathBuf;

use demospeedup_core::Phase;
use demospeedup_data::Episode;
use demospeedup_sim::rollout::{evaluate, metrics, EvalMetrics};
use demospeedup_sim::{
    record, record_many, AlohaModel, Benchmark, Demo, Demonstrator, EnvConfig, Heading,
    ReplayPolicy, Style, Task,
};
use rand::SeedableRng;

fn assets() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../third_party/aloha-assets")
}

fn model_of(task: Task) -> AlohaModel {
    AlohaModel::load(
        &assets(),
        EnvConfig {
            task,
            high_gain_gripper: false,
            dynamics: Default::default(),
        },
    )
    .unwrap()
}

fn model() -> AlohaModel {
    model_of(Task::TransferCube)
}

fn demos(model: &AlohaModel, style: Style, n: u64) -> Vec<Demo> {
    demos_by(model, style, Heading::default(), n)
}

/// `n` demonstrations from seeds 100, 101, …
fn demos_by(model: &AlohaModel, style: Style, heading: Heading, n: u64) -> Vec<Demo> {
    (0..n)
        .map(|i| {
            let who = Demonstrator {
                style,
                heading,
                ..Demonstrator::default()
            };
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(100 + i);
            record(model, &who, &mut rng, 5).unwrap()
        })
        .collect()
}

/// Lengths of the runs of equal phase, in order.
fn runs(phases: &[Phase]) -> Vec<(Phase, usize)> {
    let mut out: Vec<(Phase, usize)> = Vec::new();
    for &p in phases {
        match out.last_mut() {
            Some((q, n)) if *q == p => *n += 1,
            _ => out.push((p, 1)),
        }
    }
    out
}

fn variance(v: &[f64]) -> f64 {
    let m = v.iter().sum::<f64>() / v.len() as f64;
    v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len() as f64
}

#[test]
fn scripted_and_human_demos_succeed_and_differ_as_intended() {
    for task in [Task::TransferCube, Task::Insertion] {
        check_styles(&model_of(task), task);
    }
}

/// The largest |forearm roll| and |wrist rotate| (joints 3, 5 of each arm) over demonstrations.
fn max_wrist_twist(demos: &[Demo]) -> f64 {
    demos
        .iter()
        .flat_map(|d| &d.actions)
        .flat_map(|a| [a[3], a[5], a[10], a[12]])
        .fold(0.0, |m: f64, v| m.max(v.abs()))
}

#[test]
fn facing_turns_a_target_by_its_azimuth_around_the_arms_base() {
    use demospeedup_sim::ik::{axis_angle, Arm, ArmIk, EePose};
    let model = model();
    // The assets turn the right arm's base by 3.1416 rad, not π: 1e-4 absorbs it.
    let close = |a: [f64; 4], b: [f64; 4]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-4);
    let at = |pos| EePose {
        pos,
        quat: [1.0, 0.0, 0.0, 0.0],
    };
    // The right arm stands at (0.469, 0.5) facing −x: a target 0.2 m ahead and 0.2 m to +y
    // lies 45° clockwise seen from above (azimuth 135° against its forward 180°).
    let right = ArmIk::new(&model, Arm::Right).unwrap();
    let turned = right.facing(&at([0.269, 0.7, 0.1]));
    assert_eq!(turned.pos, [0.269, 0.7, 0.1]);
    assert!(
        close(turned.quat, axis_angle([0.0, 0.0, 1.0], -45.0)),
        "{:?}",
        turned.quat
    );
    // Straight ahead of either arm nothing turns; the left arm (at x = −0.469, facing +x) turns
    // the other way for the same side.
    assert!(close(
        right.facing(&at([0.0, 0.5, 0.3])).quat,
        [1.0, 0.0, 0.0, 0.0]
    ));
    let left = ArmIk::new(&model, Arm::Left).unwrap();
    assert!(close(
        left.facing(&at([0.1, 0.5, 0.3])).quat,
        [1.0, 0.0, 0.0, 0.0]
    ));
    let turned = left.facing(&at([-0.269, 0.7, 0.1]));
    assert!(
        close(turned.quat, axis_angle([0.0, 0.0, 1.0], 45.0)),
        "{:?}",
        turned.quat
    );
}

#[test]
fn facing_grippers_keep_the_wrists_untwisted() {
    // World-fixed orientations (ACT's poses as they stand) make the wrist cancel the waist's
    // turn from a nearly straight start: forearm roll and wrist rotate spin to about ±π on both
    // tasks. Turned toward its target, each gripper is only tilted by the wrist.
    for task in [Task::TransferCube, Task::Insertion] {
        let model = model_of(task);
        let (face, world) = (
            demos_by(&model, Style::Scripted, Heading::Face, 4),
            demos_by(&model, Style::Scripted, Heading::World, 4),
        );
        assert!(
            max_wrist_twist(&world) > 2.5,
            "{task:?}: {}",
            max_wrist_twist(&world)
        );
        // Transfer's left gripper is rolled 90° by its plan to close across the right one's fingers.
        let allowed = match task {
            Task::TransferCube => std::f64::consts::FRAC_PI_2 + 0.05,
            Task::Insertion => 0.05,
        };
        assert!(
            max_wrist_twist(&face) < allowed,
            "{task:?}: {}",
            max_wrist_twist(&face)
        );
        assert!(
            face.iter().all(|d| d.attempts == 1),
            "{task:?}: every face demonstration succeeds at once"
        );
    }
}

fn check_styles(model: &AlohaModel, task: Task) {
    let scripted = demos(model, Style::Scripted, 4);
    let human = demos(model, Style::Human, 6);
    for d in scripted.iter().chain(&human) {
        assert!(
            d.success_step > 0 && d.actions.len() <= task.episode_len(),
            "{task:?}"
        );
        assert_eq!(d.phases.len(), d.actions.len());
        assert!(d.phases.contains(&Phase::Precision) && d.phases.contains(&Phase::Casual));
    }
    // Scripted demonstrations are deterministic given the pose: different poses, same timeline.
    assert!(scripted
        .windows(2)
        .all(|w| w[0].actions.len() == w[1].actions.len() && w[0].object_pose != w[1].object_pose));
    let mean_len =
        |d: &[Demo]| d.iter().map(|x| x.actions.len() as f64).sum::<f64>() / d.len() as f64;
    let ratio = mean_len(&human) / mean_len(&scripted);
    assert!(ratio >= 1.8, "human / scripted mean length {ratio:.2}");

    // Phase durations: the k-th run of each episode, variance across episodes.
    let all_runs: Vec<Vec<(Phase, usize)>> = human.iter().map(|d| runs(&d.phases)).collect();
    let k = all_runs[0].len();
    assert!(
        all_runs.iter().all(|r| r.len() == k),
        "episodes differ in their phase structure"
    );
    let (mut var_c, mut var_p) = (Vec::new(), Vec::new());
    for j in 0..k {
        let durations: Vec<f64> = all_runs.iter().map(|r| r[j].1 as f64).collect();
        if all_runs[0][j].0 == Phase::Casual {
            var_c.push(variance(&durations))
        } else {
            var_p.push(variance(&durations))
        }
    }
    let (vc, vp) = (
        var_c.iter().sum::<f64>() / var_c.len() as f64,
        var_p.iter().sum::<f64>() / var_p.len() as f64,
    );
    assert!(
        vc > 10.0 * vp.max(0.1),
        "duration variance casual {vc:.1} vs precision {vp:.1}"
    );

    // Paths: per phase run, how much longer the action path is than its straight line (detours),
    // variance of that excess across episodes; object poses move both phases alike.
    let excess = |d: &Demo, from: usize, len: usize| -> f64 {
        let seg = &d.actions[from..from + len];
        let l1 = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum::<f64>();
        let path: f64 = seg.windows(2).map(|w| l1(&w[0], &w[1])).sum();
        path / l1(&seg[0], &seg[len - 1]).max(1e-6)
    };
    let (mut ex_c, mut ex_p) = (Vec::new(), Vec::new());
    for j in 0..k {
        let values: Vec<f64> = human
            .iter()
            .zip(&all_runs)
            .map(|(d, r)| {
                let from: usize = r[..j].iter().map(|x| x.1).sum();
                excess(d, from, r[j].1)
            })
            .collect();
        if all_runs[0][j].0 == Phase::Casual {
            ex_c.push(variance(&values))
        } else {
            ex_p.push(variance(&values))
        }
    }
    let (ec, ep) = (
        ex_c.iter().sum::<f64>() / ex_c.len() as f64,
        ex_p.iter().sum::<f64>() / ex_p.len() as f64,
    );
    assert!(
        ec > ep,
        "{task:?}: path-excess variance casual {ec:.4} vs precision {ep:.4}"
    );
}

/// The demonstrations as dataset episodes, replayed from their recorded initial poses.
fn replay(model: &AlohaModel, task: Task, recorded: &[Demo]) -> (Vec<Episode>, EvalMetrics) {
    let episodes: Vec<Episode> = recorded
        .iter()
        .enumerate()
        .map(|(i, d)| d.to_episode(i))
        .collect();
    let poses: Vec<Vec<f64>> = episodes
        .iter()
        .map(|e| ReplayPolicy::initial_pose(e).unwrap())
        .collect();
    for (p, d) in poses.iter().zip(recorded) {
        for (a, b) in p.iter().zip(&d.object_pose) {
            assert!(
                (a - b).abs() < 1e-6,
                "the replay does not start from the drawn pose"
            );
        }
    }
    let make = |i: usize| -> Result<Box<dyn demospeedup_core::policy::Policy>, String> {
        Ok(Box::new(ReplayPolicy::new(&episodes[i])))
    };
    let m = metrics(
        task,
        "replay",
        evaluate(model, &make, &poses, task.episode_len(), None).unwrap(),
    );
    (episodes, m)
}

#[test]
fn replaying_recorded_demonstrations_succeeds() {
    let model = model();
    let (_, m) = replay(&model, Task::TransferCube, &demos(&model, Style::Human, 3));
    assert_eq!(m.success_rate, 1.0, "{:?}", m.per_episode);
}

#[test]
fn realistic_demonstrations_replay_at_their_own_speed() {
    for task in [Task::TransferCube, Task::Insertion] {
        let model = AlohaModel::load(
            &assets(),
            EnvConfig {
                task,
                high_gain_gripper: false,
                dynamics: Benchmark::Realistic.dynamics(),
            },
        )
        .unwrap();
        let recorded = record_many(&model, &Demonstrator::default(), 7, 3, 20, &|| ()).unwrap();
        let (episodes, m) = replay(&model, task, &recorded);
        assert_eq!(m.success_rate, 1.0, "{task:?}: {:?}", m.per_episode);
        for (e, d) in episodes.iter().zip(&recorded) {
            // The observed pose is perturbed; the replay starts from the true one.
            assert!(e.extra.iter().any(|f| f.name == "true_env_state"));
            assert_ne!(d.env_state[0], d.object_pose);
            assert_eq!(d.true_env_state[0], d.object_pose);
            // Stages cover every frame.
            assert_eq!(d.stages.len(), d.actions.len());
        }
    }
}

/// The contact oracle's events on a recorded demonstration, against the simulator's own contact
/// list replayed step by step: a change wherever the set of object contacts changes, so at
/// least wherever the contact reward changes (the reward reads a subset of those contacts).
#[test]
fn contact_changes_follow_the_simulators_contacts() {
    for task in [Task::TransferCube, Task::Insertion] {
        let model = model_of(task);
        let demo = &demos(&model, Style::Scripted, 1)[0];
        let episode = demo.to_episode(0);
        let changes = demospeedup_sim::contact_changes(&model, &episode).unwrap();
        assert_eq!(changes.len(), episode.len());
        assert!(!changes[0]);
        let mut env = model.env();
        env.reset(&ReplayPolicy::initial_pose(&episode).unwrap())
            .unwrap();
        let (mut sets, mut rewards) = (Vec::new(), Vec::new());
        for t in 0..episode.len() {
            let c = env.object_contacts();
            assert!(c.windows(2).all(|w| w[0] < w[1]), "sorted, each pair once");
            assert!(c.iter().all(|&(a, b)| a < b));
            sets.push(c);
            rewards.push(env.reward());
            let a: Vec<f64> = episode.action.row(t).iter().map(|&v| v as f64).collect();
            env.step(&a).unwrap();
        }
        for t in 1..episode.len() {
            assert_eq!(changes[t], sets[t] != sets[t - 1], "{task:?} frame {t}");
            if rewards[t] != rewards[t - 1] {
                assert!(
                    changes[t],
                    "{task:?}: the reward changes at {t} without a contact change"
                );
            }
        }
        let n = changes.iter().filter(|&&c| c).count();
        assert!(
            rewards.windows(2).any(|w| w[0] != w[1]) && n >= 2,
            "{task:?}: a grasp changes the contacts ({n} changes)"
        );
    }
}
