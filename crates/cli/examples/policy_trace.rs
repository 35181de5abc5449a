//! Diagnostic: where a trained policy's closed loop leaves its demonstrations (BENCHMARKS.md,
//! "The grippers' heading").
//!
//!     cargo run --release -p demospeedup --example policy_trace -- RUN DEMOS EPISODE [N_ACTION_STEPS]
//!
//! DEMOS is a folder from `demospeedup record` (its summary.json names task and setting).
//! 1. Teacher-forced: the deployed policy (`eval`'s code path) is fed the recorded observations
//!    of one demonstration; its actions are compared with the recorded ones.
//! 2. Closed loop from that demonstration's initial object pose: the visited qpos and object
//!    pose are compared with the recorded ones, every 10 steps.
use std::path::Path;

use demospeedup_core::policy::{Observation, Policy};
use demospeedup_policy::execution::Execution;
use demospeedup_policy::normalize::env_state_of;
use demospeedup_policy::run::{load_model, Which};
use demospeedup_sim::{AlohaModel, Benchmark, EnvConfig, ReplayPolicy, Task};

/// The policy as `eval` deploys it, with `n` actions per query instead of its own execution.
fn make(run: &Path, n: Option<usize>) -> Box<dyn Policy> {
    let l = load_model(run, Which::Last, demospeedup_policy::Device::Cpu).unwrap();
    let ex = n.map_or(l.file.execution, |n| Execution::Chunk { n_action_steps: n });
    let name = l.file.family.name().to_string();
    l.into_policy(ex, 1, name, 0)
}

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let run = Path::new(&a[1]);
    let ds = demospeedup_data::read_any(Path::new(&a[2])).unwrap();
    let e: usize = a[3].parse().unwrap();
    let n: Option<usize> = a.get(4).map(|s| s.parse().unwrap());
    let ep = ds.episodes.iter().find(|x| x.index == e).unwrap();
    let env = env_state_of(ep).unwrap();
    let t_len = ep.action.rows;
    let row = |m: &demospeedup_data::Matrix, t: usize| -> Vec<f64> {
        m.data[t * m.cols..(t + 1) * m.cols]
            .iter()
            .map(|&v| v as f64)
            .collect()
    };
    let arm = |x: &[f64], y: &[f64]| -> f64 {
        (0..14)
            .filter(|&j| j != 6 && j != 13)
            .map(|j| (x[j] - y[j]).abs())
            .sum::<f64>()
            / 12.0
    };
    // 1. Teacher-forced.
    let mut p = make(run, n);
    p.reset(0).unwrap();
    let mut acc = (0.0, 0.0, 0);
    println!("teacher-forced: mean |action − recorded| over the 12 arm joints (rad), grippers");
    for t in 0..t_len {
        let obs = Observation {
            step: t,
            qpos: row(&ep.state, t),
            qvel: vec![0.0; 14],
            env_state: row(env, t),
            images: vec![],
        };
        let act = p.act(&obs).unwrap();
        let rec = row(&ep.action, t);
        acc.0 += arm(&act, &rec);
        acc.1 += (act[6] - rec[6]).abs() + (act[13] - rec[13]).abs();
        acc.2 += 1;
        if (t + 1) % 25 == 0 {
            println!(
                "  steps {:3}–{:3}: arm {:.4}  grippers {:.3}",
                t + 1 - acc.2,
                t,
                acc.0 / acc.2 as f64,
                acc.1 / acc.2 as f64 / 2.0
            );
            acc = (0.0, 0.0, 0);
        }
    }
    // 2. Closed loop.
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(Path::new(&a[2]).join("summary.json")).unwrap())
            .unwrap();
    let task: Task = serde_json::from_value(summary["task"].clone()).unwrap();
    let benchmark: Benchmark = serde_json::from_value(summary["benchmark"].clone()).unwrap();
    let model = AlohaModel::load(
        Path::new("third_party/aloha-assets"),
        EnvConfig {
            task,
            high_gain_gripper: false,
            dynamics: benchmark.dynamics(),
        },
    )
    .unwrap();
    let pose = ReplayPolicy::initial_pose(ep).unwrap();
    let mut sim = model.env();
    let mut o = sim.reset(&pose).unwrap();
    let mut p = make(run, n);
    p.reset(0).unwrap();
    println!("closed loop: |qpos − recorded qpos| (arm mean), |action − recorded action|, reward");
    let mut max_r = 0;
    for t in 0..t_len.min(400) {
        let rec_q = row(&ep.state, t);
        let obs = Observation {
            step: t,
            qpos: o.qpos.to_vec(),
            qvel: o.qvel.to_vec(),
            env_state: o.env_state.clone(),
            images: vec![],
        };
        if t % 10 == 0 {
            let rec_e = row(env, t);
            let de: f64 = (0..3).map(|j| (o.env_state[j] - rec_e[j]).powi(2)).sum();
            print!(
                "  t {t:3}: qpos dev {:.4}  cube dev {:.4} m  grip q {:.2}/{:.2}",
                arm(&o.qpos, &rec_q),
                de.sqrt(),
                o.qpos[13],
                rec_q[13]
            );
        }
        let act = p.act(&obs).unwrap();
        if t % 10 == 0 {
            let rec = row(&ep.action, t);
            println!(
                "  action dev {:.4}  grip a {:.2}/{:.2}  reward {max_r}",
                arm(&act, &rec),
                act[13],
                rec[13]
            );
        }
        let s = sim.step(&act).unwrap();
        max_r = max_r.max(s.reward);
        o = s.observation;
    }
}
