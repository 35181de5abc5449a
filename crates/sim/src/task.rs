//! The two tasks: their XMLs, object randomisation and contact rewards (ACT `sim_env.py`).

use rand::Rng;
use serde::{Deserialize, Serialize};

/// An ALOHA simulation task.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Task {
    /// The right arm picks up a cube and hands it to the left arm.
    TransferCube,
    /// The arms pick up a peg and a socket and insert the peg.
    Insertion,
}

impl Task {
    /// The joint-controlled XML file name (high gain: finger kp 200 → 400).
    pub fn xml(self, high_gain_gripper: bool) -> &'static str {
        match (self, high_gain_gripper) {
            (Task::TransferCube, false) => "bimanual_viperx_transfer_cube.xml",
            (Task::TransferCube, true) => "bimanual_viperx_transfer_cube_high_gain.xml",
            (Task::Insertion, false) => "bimanual_viperx_insertion.xml",
            (Task::Insertion, true) => "bimanual_viperx_insertion_high_gain.xml",
        }
    }
    /// Control steps per episode (ACT's budgets for the human datasets).
    pub fn episode_len(self) -> usize {
        match self {
            Task::TransferCube => 400,
            Task::Insertion => 500,
        }
    }
    /// Length of `env_state`: the free joints' qpos (7 per object).
    pub fn env_state_dim(self) -> usize {
        match self {
            Task::TransferCube => 7,
            Task::Insertion => 14,
        }
    }
    /// Name used on the command line and in files.
    pub fn name(self) -> &'static str {
        match self {
            Task::TransferCube => "transfer_cube",
            Task::Insertion => "insertion",
        }
    }
}

/// Object poses for a reset, uniform in ACT's ranges (z = 0.05, identity quaternions):
/// cube x ∈ [0, 0.2], y ∈ [0.4, 0.6]; peg x ∈ [0.1, 0.2], socket x ∈ [−0.2, −0.1], y ∈ [0.4, 0.6].
/// Drawn from our seeded generator, so poses do not match gym-aloha's numpy stream seed for seed.
pub fn sample_object_pose(task: Task, rng: &mut impl Rng) -> Vec<f64> {
    let mut pose = |x: (f64, f64)| {
        vec![
            rng.gen_range(x.0..x.1),
            rng.gen_range(0.4..0.6),
            0.05,
            1.0,
            0.0,
            0.0,
            0.0,
        ]
    };
    match task {
        Task::TransferCube => pose((0.0, 0.2)),
        Task::Insertion => {
            let mut p = pose((0.1, 0.2));
            p.extend(pose((-0.2, -0.1)));
            p
        }
    }
}

/// The geom ids the rewards look at.
#[derive(Debug, Clone)]
pub(crate) struct RewardGeoms {
    pub left_finger: usize,
    pub right_finger: usize,
    pub table: usize,
    /// Transfer cube: the box. Insertion: the peg.
    pub object: usize,
    /// Insertion only: socket-1..4 and the pin.
    pub sockets: Vec<usize>,
    pub pin: Option<usize>,
}

/// ACT's contact rewards, higher overriding lower. Contact pairs are matched in either order.
pub(crate) fn reward(task: Task, g: &RewardGeoms, touching: impl Fn(usize, usize) -> bool) -> u8 {
    let on_table = |a: usize| touching(a, g.table);
    match task {
        Task::TransferCube => {
            let right = touching(g.object, g.right_finger);
            let left = touching(g.object, g.left_finger);
            let table = on_table(g.object);
            if left && !table {
                4
            } else if left {
                3
            } else if right && !table {
                2
            } else if right {
                1
            } else {
                0
            }
        }
        Task::Insertion => {
            let left = g.sockets.iter().any(|&s| touching(g.left_finger, s));
            let right = touching(g.object, g.right_finger);
            let peg_table = on_table(g.object);
            let socket_table = g.sockets.iter().any(|&s| on_table(s));
            let peg_socket = g.sockets.iter().any(|&s| touching(g.object, s));
            let pin = g.pin.is_some_and(|p| touching(g.object, p));
            if pin {
                4
            } else if peg_socket && !peg_table && !socket_table {
                3
            } else if left && right && !peg_table && !socket_table {
                2
            } else if left && right {
                1
            } else {
                0
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn geoms() -> RewardGeoms {
        RewardGeoms {
            left_finger: 1,
            right_finger: 2,
            table: 3,
            object: 4,
            sockets: vec![5, 6],
            pin: Some(7),
        }
    }

    fn pairs(p: &'static [(usize, usize)]) -> impl Fn(usize, usize) -> bool {
        move |a, b| p.iter().any(|&(x, y)| (x, y) == (a, b) || (y, x) == (a, b))
    }

    #[test]
    fn transfer_rewards_by_hand() {
        let g = geoms();
        assert_eq!(reward(Task::TransferCube, &g, pairs(&[(4, 3)])), 0);
        assert_eq!(reward(Task::TransferCube, &g, pairs(&[(4, 2), (4, 3)])), 1);
        assert_eq!(reward(Task::TransferCube, &g, pairs(&[(2, 4)])), 2);
        assert_eq!(reward(Task::TransferCube, &g, pairs(&[(4, 1), (4, 3)])), 3);
        assert_eq!(reward(Task::TransferCube, &g, pairs(&[(4, 1), (4, 2)])), 4);
    }

    #[test]
    fn insertion_rewards_by_hand() {
        let g = geoms();
        assert_eq!(
            reward(Task::Insertion, &g, pairs(&[(1, 5), (4, 2), (4, 3)])),
            1
        );
        assert_eq!(reward(Task::Insertion, &g, pairs(&[(1, 6), (4, 2)])), 2);
        assert_eq!(reward(Task::Insertion, &g, pairs(&[(4, 5)])), 3);
        assert_eq!(reward(Task::Insertion, &g, pairs(&[(4, 5), (6, 3)])), 0);
        assert_eq!(reward(Task::Insertion, &g, pairs(&[(4, 7), (4, 3)])), 4);
    }

    #[test]
    fn poses_in_range_and_seeded() {
        use rand::SeedableRng;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        for _ in 0..200 {
            let p = sample_object_pose(Task::Insertion, &mut rng);
            assert!(
                (0.1..0.2).contains(&p[0])
                    && (0.4..0.6).contains(&p[1])
                    && p[2] == 0.05
                    && p[3] == 1.0
            );
            assert!((-0.2..-0.1).contains(&p[7]) && (0.4..0.6).contains(&p[8]));
        }
        let a = sample_object_pose(
            Task::TransferCube,
            &mut rand_chacha::ChaCha8Rng::seed_from_u64(9),
        );
        let b = sample_object_pose(
            Task::TransferCube,
            &mut rand_chacha::ChaCha8Rng::seed_from_u64(9),
        );
        assert_eq!(a, b);
    }
}
