//! Inverse kinematics of one ViperX arm: damped least squares on MuJoCo's Jacobian, solved on a
//! scratch `MjData` so the simulation is never touched.
//!
//! The end-effector point and frame are those ACT's end-effector environment welds its mocap
//! bodies to: a point 13.5 cm ahead of `gripper_link` (between the finger pads), with the mocap's
//! frame, whose relation to `gripper_link` is taken at the model's reference pose (qpos0), as
//! MuJoCo's weld does.

// Small fixed-size matrix code reads best with explicit indices.
#![allow(clippy::needless_range_loop)]

use mujoco_rs::prelude::*;

use crate::env::AlohaModel;

/// A 3×3 rotation matrix, row-major.
pub type Mat3 = [[f64; 3]; 3];

/// Unit quaternion (w, x, y, z) → rotation matrix.
pub fn quat_to_mat(q: [f64; 4]) -> Mat3 {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    let [w, x, y, z] = [q[0] / n, q[1] / n, q[2] / n, q[3] / n];
    [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
        ],
        [
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
        ],
        [
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ]
}

/// Rotation matrix → unit quaternion (w, x, y, z), w ≥ 0 (Shepperd's method).
pub fn mat_to_quat(m: &Mat3) -> [f64; 4] {
    let tr = m[0][0] + m[1][1] + m[2][2];
    let q = if tr > 0.0 {
        let s = (tr + 1.0).sqrt() * 2.0;
        [
            0.25 * s,
            (m[2][1] - m[1][2]) / s,
            (m[0][2] - m[2][0]) / s,
            (m[1][0] - m[0][1]) / s,
        ]
    } else if m[0][0] > m[1][1] && m[0][0] > m[2][2] {
        let s = (1.0 + m[0][0] - m[1][1] - m[2][2]).sqrt() * 2.0;
        [
            (m[2][1] - m[1][2]) / s,
            0.25 * s,
            (m[0][1] + m[1][0]) / s,
            (m[0][2] + m[2][0]) / s,
        ]
    } else if m[1][1] > m[2][2] {
        let s = (1.0 + m[1][1] - m[0][0] - m[2][2]).sqrt() * 2.0;
        [
            (m[0][2] - m[2][0]) / s,
            (m[0][1] + m[1][0]) / s,
            0.25 * s,
            (m[1][2] + m[2][1]) / s,
        ]
    } else {
        let s = (1.0 + m[2][2] - m[0][0] - m[1][1]).sqrt() * 2.0;
        [
            (m[1][0] - m[0][1]) / s,
            (m[0][2] + m[2][0]) / s,
            (m[1][2] + m[2][1]) / s,
            0.25 * s,
        ]
    };
    if q[0] < 0.0 {
        [-q[0], -q[1], -q[2], -q[3]]
    } else {
        q
    }
}

/// Quaternion of a rotation by `degrees` about `axis`.
pub fn axis_angle(axis: [f64; 3], degrees: f64) -> [f64; 4] {
    let n = (axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]).sqrt();
    let h = degrees.to_radians() / 2.0;
    [
        h.cos(),
        axis[0] / n * h.sin(),
        axis[1] / n * h.sin(),
        axis[2] / n * h.sin(),
    ]
}

/// Hamilton product a ⊗ b.
pub fn quat_mul(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    [
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    ]
}

/// Spherical interpolation between unit quaternions.
pub fn slerp(a: [f64; 4], b: [f64; 4], t: f64) -> [f64; 4] {
    let mut dot: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
    let b = if dot < 0.0 {
        dot = -dot;
        [-b[0], -b[1], -b[2], -b[3]]
    } else {
        b
    };
    if dot > 0.9995 {
        let q: Vec<f64> = a.iter().zip(&b).map(|(x, y)| x + t * (y - x)).collect();
        let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
        return [q[0] / n, q[1] / n, q[2] / n, q[3] / n];
    }
    let theta = dot.acos();
    let (sa, sb) = (
        ((1.0 - t) * theta).sin() / theta.sin(),
        (t * theta).sin() / theta.sin(),
    );
    [
        sa * a[0] + sb * b[0],
        sa * a[1] + sb * b[1],
        sa * a[2] + sb * b[2],
        sa * a[3] + sb * b[3],
    ]
}

fn mat_mul(a: &Mat3, b: &Mat3) -> Mat3 {
    let mut out = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            out[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    out
}

fn transpose(a: &Mat3) -> Mat3 {
    let mut out = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            out[i][j] = a[j][i];
        }
    }
    out
}

fn xmat(m: &[f64; 9]) -> Mat3 {
    [[m[0], m[1], m[2]], [m[3], m[4], m[5]], [m[6], m[7], m[8]]]
}

/// Which arm.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Arm {
    /// The arm at x = −0.469.
    Left,
    /// The arm at x = +0.469.
    Right,
}

impl Arm {
    /// First qpos / dof index of the arm's six joints.
    pub fn offset(self) -> usize {
        match self {
            Arm::Left => 0,
            Arm::Right => 8,
        }
    }
    fn prefix(self) -> &'static str {
        match self {
            Arm::Left => "vx300s_left",
            Arm::Right => "vx300s_right",
        }
    }
    /// Where ACT's end-effector XML puts this arm's mocap body at qpos0.
    fn mocap_at_qpos0(self) -> [f64; 3] {
        match self {
            Arm::Left => [0.095, 0.50, 0.425],
            Arm::Right => [-0.095, 0.50, 0.425],
        }
    }
}

/// End-effector pose: point and orientation (the mocap frame), world coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EePose {
    /// Position.
    pub pos: [f64; 3],
    /// Orientation quaternion (w, x, y, z).
    pub quat: [f64; 4],
}

/// IK for one arm on its own scratch data.
pub struct ArmIk<'m> {
    arm: Arm,
    body: usize,
    /// mocap point in gripper_link coordinates.
    rel_pos: [f64; 3],
    /// gripper_link orientation in the mocap frame (R_mocapᵀ R_gripper at qpos0).
    rel_rot: Mat3,
    lower: [f64; 6],
    upper: [f64; 6],
    /// The arm's base: its (x, y) and the azimuth of its forward (x) axis.
    base: ([f64; 2], f64),
    data: MjData<&'m MjModel>,
}

impl<'m> ArmIk<'m> {
    /// Prepares IK for `arm` on `model`.
    pub fn new(model: &'m AlohaModel, arm: Arm) -> Option<Self> {
        let m = model.mj_model();
        let body = m.name_to_id(
            MjtObjBase::mjOBJ_BODY,
            &format!("{}/gripper_link", arm.prefix()),
        )?;
        let root = m.name_to_id(MjtObjBase::mjOBJ_BODY, arm.prefix())?;
        let mut data = m.make_data();
        data.qpos_mut().fill(0.0);
        data.kinematics();
        let (xb, rb) = (data.xpos()[root], xmat(&data.xmat()[root]));
        let base = ([xb[0], xb[1]], rb[1][0].atan2(rb[0][0]));
        let (xg, rg) = (data.xpos()[body], xmat(&data.xmat()[body]));
        let mocap = arm.mocap_at_qpos0();
        let d = [mocap[0] - xg[0], mocap[1] - xg[1], mocap[2] - xg[2]];
        let rt = transpose(&rg);
        let rel_pos = [0, 1, 2].map(|i| (0..3).map(|k| rt[i][k] * d[k]).sum());
        // The mocap frame at qpos0 is the world frame (identity quaternion).
        let rel_rot = rg;
        let (mut lower, mut upper) = ([0.0; 6], [0.0; 6]);
        for j in 0..6 {
            let jid = arm.offset() + j;
            let r = m.jnt_range()[jid];
            lower[j] = r[0];
            upper[j] = r[1];
        }
        Some(Self {
            arm,
            body,
            rel_pos,
            rel_rot,
            lower,
            upper,
            base,
            data,
        })
    }

    /// `target` turned about the vertical by the azimuth of its point around the arm's base
    /// (0 straight ahead): the heading the waist alone gives a gripper reaching out toward it,
    /// so the wrist only has to tilt it.
    pub fn facing(&self, target: &EePose) -> EePose {
        let ([bx, by], forward) = self.base;
        let az = (target.pos[1] - by).atan2(target.pos[0] - bx) - forward;
        let az =
            (az + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
        EePose {
            pos: target.pos,
            quat: quat_mul(axis_angle([0.0, 0.0, 1.0], az.to_degrees()), target.quat),
        }
    }

    /// Forward kinematics: the end-effector pose for six joint angles.
    pub fn forward(&mut self, q: &[f64; 6]) -> ([f64; 3], Mat3) {
        let o = self.arm.offset();
        self.data.qpos_mut()[o..o + 6].copy_from_slice(q);
        self.data.kinematics();
        self.data.com_pos();
        let (xg, rg) = (
            self.data.xpos()[self.body],
            xmat(&self.data.xmat()[self.body]),
        );
        let p = [0, 1, 2].map(|i| xg[i] + (0..3).map(|k| rg[i][k] * self.rel_pos[k]).sum::<f64>());
        // R_mocap = R_gripper · rel_rotᵀ
        (p, mat_mul(&rg, &transpose(&self.rel_rot)))
    }

    /// Joint angles reaching `target` from `q` (warm start): damped least squares, up to 60
    /// iterations, joint limits enforced. Returns the angles and the remaining position error (m).
    pub fn solve(&mut self, target: &EePose, q: [f64; 6]) -> ([f64; 6], f64) {
        let rt = quat_to_mat(target.quat);
        let mut q = q;
        let mut pos_err = f64::INFINITY;
        for _ in 0..60 {
            let (p, r) = self.forward(&q);
            let ep = [
                target.pos[0] - p[0],
                target.pos[1] - p[1],
                target.pos[2] - p[2],
            ];
            // Orientation error: ½ Σ_k r_k × rt_k over the frames' columns.
            let mut er = [0.0; 3];
            for k in 0..3 {
                let (a, b) = ([r[0][k], r[1][k], r[2][k]], [rt[0][k], rt[1][k], rt[2][k]]);
                er[0] += 0.5 * (a[1] * b[2] - a[2] * b[1]);
                er[1] += 0.5 * (a[2] * b[0] - a[0] * b[2]);
                er[2] += 0.5 * (a[0] * b[1] - a[1] * b[0]);
            }
            pos_err = (ep[0] * ep[0] + ep[1] * ep[1] + ep[2] * ep[2]).sqrt();
            let rot_err = (er[0] * er[0] + er[1] * er[1] + er[2] * er[2]).sqrt();
            if pos_err < 1e-4 && rot_err < 1e-3 {
                break;
            }
            let (jp, jr) = self.data.jac(true, true, &p, self.body);
            let nv = jp.len() / 3;
            let o = self.arm.offset();
            let mut jac = [[0.0; 6]; 6];
            for c in 0..6 {
                for r in 0..3 {
                    jac[r][c] = jp[r * nv + o + c];
                    jac[r + 3][c] = jr[r * nv + o + c] * 0.3;
                }
            }
            let e = [ep[0], ep[1], ep[2], er[0] * 0.3, er[1] * 0.3, er[2] * 0.3];
            let dq = dls(&jac, &e, 0.02);
            for j in 0..6 {
                q[j] = (q[j] + dq[j].clamp(-0.2, 0.2)).clamp(self.lower[j], self.upper[j]);
            }
        }
        (q, pos_err)
    }
}

/// Δq = Jᵀ (J Jᵀ + λ² I)⁻¹ e for a 6×6 J.
fn dls(j: &[[f64; 6]; 6], e: &[f64; 6], lambda: f64) -> [f64; 6] {
    let mut a = [[0.0; 7]; 6];
    for r in 0..6 {
        for c in 0..6 {
            a[r][c] = (0..6).map(|k| j[r][k] * j[c][k]).sum::<f64>()
                + if r == c { lambda * lambda } else { 0.0 };
        }
        a[r][6] = e[r];
    }
    // Gaussian elimination with partial pivoting (the matrix is symmetric positive definite).
    for col in 0..6 {
        let pivot = (col..6)
            .max_by(|&x, &y| a[x][col].abs().total_cmp(&a[y][col].abs()))
            .unwrap_or(col);
        a.swap(col, pivot);
        let d = a[col][col];
        for r in 0..6 {
            if r != col {
                let f = a[r][col] / d;
                for c in col..7 {
                    a[r][c] -= f * a[col][c];
                }
            }
        }
    }
    let y: Vec<f64> = (0..6).map(|r| a[r][6] / a[r][r]).collect();
    let mut dq = [0.0; 6];
    for c in 0..6 {
        dq[c] = (0..6).map(|r| j[r][c] * y[r]).sum();
    }
    dq
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quaternion_helpers() {
        let q = axis_angle([0.0, 0.0, 1.0], 90.0);
        let m = quat_to_mat(q);
        assert!((m[0][1] + 1.0).abs() < 1e-12 && (m[1][0] - 1.0).abs() < 1e-12);
        let half = slerp([1.0, 0.0, 0.0, 0.0], q, 0.5);
        let want = axis_angle([0.0, 0.0, 1.0], 45.0);
        assert!(half.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-12));
        let back = mat_to_quat(&m);
        assert!(back.iter().zip(q).all(|(a, b)| (a - b).abs() < 1e-12));
        let qq = quat_mul(q, q);
        let w180 = axis_angle([0.0, 0.0, 1.0], 180.0);
        assert!(qq.iter().zip(w180).all(|(a, b)| (a - b).abs() < 1e-12));
    }

    #[test]
    fn dls_solves_a_well_conditioned_system() {
        let mut j = [[0.0; 6]; 6];
        for (i, row) in j.iter_mut().enumerate() {
            row[i] = 2.0;
            row[(i + 1) % 6] = 0.5;
        }
        let e = [1.0, 0.0, -1.0, 0.5, 0.0, 2.0];
        let dq = dls(&j, &e, 1e-6);
        for r in 0..6 {
            let got: f64 = (0..6).map(|c| j[r][c] * dq[c]).sum();
            assert!((got - e[r]).abs() < 1e-6);
        }
    }
}
