//! The arm's tracking lag, fitted on the demonstrations, and the feed-forward lead that
//! compensates an accelerated target for it (`train --lag-lead`).
//!
//! A position-controlled arm trails its command. At the demonstrator's pace the trail is small
//! and every observation shows it; an accelerated policy commands r× faster motion, its arm
//! trails r× further, and what it then observes is an arm behind any the demonstrations showed.
//! The paper names the problem ("if the controller is inaccurate, the control dynamics could
//! differ a lot between the original speed and speedup actions") and raises the gripper's gain;
//! an arm's servo cannot always be retuned, so this moves each accelerated arm target ahead by
//! the extra trail instead, from the demonstrations alone.
//!
//! Model, per joint, least squares over every frame of every demonstration:
//! `q[n+1] − q[n] = β (a[n] − q[n]) + γ (q[n] − q[n−1]) + b` (a servo with inertia). In steady
//! motion of v per control step the joint trails its command by `λ v`, `λ = (1 − γ) / β` control
//! steps (1 for an arm that reaches each command in one step, `a[i]` being the target that
//! brings it to frame i+1). So the demonstration's `a[i] ≈ q[i] + λ (q[i+1] − q[i])`, and the
//! command that moves an arm standing at frame x to frame i+1 in one step at the same trail is
//! `q[x] + λ (q[i+1] − q[x])`. Their difference is the lead:
//! `a[i] + (λ − 1) (q[i] − q[x])`, zero at stride 1 (x = i) and for an arm without lag (λ = 1).
//!
//! Assumes the state's joint d is the position the action's dimension d commands (ALOHA's
//! `qpos` and `action`), and a servo that stays linear at the accelerated speeds (no velocity
//! or torque limit). A joint the model does not fit (R² below [`MIN_R2`]: it barely moves, or its
//! state is not its command's position) gets no lead.

use serde::{Deserialize, Serialize};

use crate::error::CoreError;

/// A joint whose fit explains less of its motion than this gets no lead.
pub const MIN_R2: f64 = 0.9;
/// Leads longer than this many control steps are refused as implausible (a fit gone wrong).
pub const MAX_LAG_STEPS: f64 = 100.0;

/// One joint's fitted tracking.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct JointTracking {
    /// The state and action dimension.
    pub dim: usize,
    /// Gain on the command error per control step.
    pub beta: f64,
    /// Carry-over of the last step's motion.
    pub gamma: f64,
    /// Constant drift per step (gravity sag).
    pub drift: f64,
    /// Share of the joint's per-step motion the model explains.
    pub r2: f64,
    /// Steady-state trail behind the command, in control steps of motion, `(1 − γ) / β`; 0 where
    /// the joint gets no lead.
    pub lag_steps: f64,
}

/// Fits every joint in `dims`. `episodes` are (actions `[T × a_dim]`, states `[T × s_dim]`),
/// row-major; joint d reads action column d and state column d.
pub fn fit_tracking(
    episodes: &[(&[f32], &[f32])],
    a_dim: usize,
    s_dim: usize,
    dims: &[usize],
) -> Result<Vec<JointTracking>, CoreError> {
    if let Some(&d) = dims.iter().find(|&&d| d >= a_dim.min(s_dim)) {
        return Err(CoreError::Config(format!(
            "tracking dimension {d}: expected one below both the action's {a_dim} and the state's {s_dim} dimensions"
        )));
    }
    for (e, (a, s)) in episodes.iter().enumerate() {
        if a_dim == 0 || s_dim == 0 || a.len() % a_dim != 0 || a.len() / a_dim != s.len() / s_dim {
            return Err(CoreError::Config(format!(
                "tracking fit, episode {e}: {} action values and {} state values do not make the same frames of {a_dim} and {s_dim}",
                a.len(),
                s.len()
            )));
        }
    }
    Ok(dims
        .iter()
        .map(|&d| fit_joint(episodes, a_dim, s_dim, d))
        .collect())
}

fn fit_joint(episodes: &[(&[f32], &[f32])], a_dim: usize, s_dim: usize, d: usize) -> JointTracking {
    // Normal equations of y = β x + γ v + b over (x, v, 1).
    let (mut m, mut r) = ([[0.0f64; 3]; 3], [0.0f64; 3]);
    let (mut sy, mut syy, mut n) = (0.0f64, 0.0f64, 0.0f64);
    for (a, s) in episodes {
        let t = a.len() / a_dim;
        let q = |k: usize| s[k * s_dim + d] as f64;
        for k in 1..t.saturating_sub(1) {
            let f = [a[k * a_dim + d] as f64 - q(k), q(k) - q(k - 1), 1.0];
            let y = q(k + 1) - q(k);
            for i in 0..3 {
                for j in 0..3 {
                    m[i][j] += f[i] * f[j];
                }
                r[i] += f[i] * y;
            }
            sy += y;
            syy += y * y;
            n += 1.0;
        }
    }
    let none = JointTracking {
        dim: d,
        beta: 0.0,
        gamma: 0.0,
        drift: 0.0,
        r2: 0.0,
        lag_steps: 0.0,
    };
    let Some([beta, gamma, drift]) = solve3(m, r) else {
        return none;
    };
    let total = syy - sy * sy / n.max(1.0);
    // Residual sum of squares from the normal equations: yᵀy − cᵀ(Xᵀy).
    let rss = syy - (beta * r[0] + gamma * r[1] + drift * r[2]);
    let r2 = if total > 0.0 { 1.0 - rss / total } else { 0.0 };
    let lag = (1.0 - gamma) / beta;
    let fits =
        r2 >= MIN_R2 && beta > 0.0 && lag.is_finite() && (0.0..=MAX_LAG_STEPS).contains(&lag);
    JointTracking {
        beta,
        gamma,
        drift,
        r2,
        lag_steps: if fits { lag } else { 0.0 },
        ..none
    }
}

/// Cramer's rule; None for a singular system (a joint that never moves).
fn solve3(m: [[f64; 3]; 3], r: [f64; 3]) -> Option<[f64; 3]> {
    let det = |m: [[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let d = det(m);
    let scale: f64 = m.iter().flatten().map(|v| v.abs()).fold(0.0, f64::max);
    if !d.is_finite() || d.abs() <= 1e-12 * scale.powi(3) {
        return None;
    }
    let mut out = [0.0; 3];
    for (c, o) in out.iter_mut().enumerate() {
        let mut mc = m;
        for i in 0..3 {
            mc[i][c] = r[i];
        }
        *o = det(mc) / d;
    }
    Some(out)
}

/// Per action dimension, the lead's factor `λ − 1` (0 where the joint is not led, or trails by
/// no more than the one step every target takes): the trained target is
/// `a[i] + lead[d] · (q[i] − q[x])`.
pub fn lead_steps(fits: &[JointTracking], a_dim: usize) -> Vec<f64> {
    let mut out = vec![0.0; a_dim];
    for f in fits {
        out[f.dim] = (f.lag_steps - 1.0).max(0.0);
    }
    out
}

/// The target `a[i]` led for an arm standing at frame x: `a[i] + lead · (q[i] − q[x])` per
/// dimension (`lead` from [`lead_steps`]; states indexed like actions).
pub fn led_target(action_i: &[f64], state_i: &[f64], state_x: &[f64], lead: &[f64]) -> Vec<f64> {
    action_i
        .iter()
        .enumerate()
        .map(|(d, &a)| a + lead[d] * (state_i[d] - state_x[d]))
        .collect()
}

/// A walk from frame 0 (`targets`, one per control step) as led targets: step k's arm stands at
/// frame 0 for k = 0, else one past the previous target. States indexed like actions. With
/// `only`, a target is led only where `only[i]` (`--lag-lead casual`: its frame is casual).
pub fn led_walk(
    actions: &[Vec<f64>],
    states: &[Vec<f64>],
    targets: &[usize],
    lead: &[f64],
    only: Option<&[bool]>,
) -> Vec<Vec<f64>> {
    let last = states.len().saturating_sub(1);
    let mut at = 0;
    targets
        .iter()
        .map(|&i| {
            let led = match only {
                Some(m) if !m[i] => actions[i].clone(),
                _ => led_target(&actions[i], &states[i], &states[at], lead),
            };
            at = (i + 1).min(last);
            led
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A joint simulated by the model itself, driven by a ramp with pauses.
    fn simulate(beta: f64, gamma: f64, drift: f64, t: usize) -> (Vec<f32>, Vec<f32>) {
        let a: Vec<f64> = (0..t)
            .map(|k| (k as f64 * 0.013).sin() + if k % 97 < 20 { 0.0 } else { 0.002 * k as f64 })
            .collect();
        let mut q = vec![0.0f64; t];
        for k in 1..t - 1 {
            q[k + 1] = q[k] + beta * (a[k] - q[k]) + gamma * (q[k] - q[k - 1]) + drift;
        }
        // Two dimensions: the joint, and one that never moves.
        let act = a.iter().flat_map(|&v| [v as f32, 0.5]).collect();
        let st = q.iter().flat_map(|&v| [v as f32, 0.5]).collect();
        (act, st)
    }

    #[test]
    fn recovers_the_model_and_its_lag() {
        let (a, s) = simulate(0.06, 0.58, 1e-4, 400);
        let fit = fit_tracking(&[(&a, &s)], 2, 2, &[0, 1]).unwrap();
        let j = fit[0];
        assert!((j.beta - 0.06).abs() < 1e-3, "{j:?}");
        assert!((j.gamma - 0.58).abs() < 1e-3, "{j:?}");
        assert!(j.r2 > 0.999, "{j:?}");
        // (1 − 0.58) / 0.06 = 7 steps.
        assert!((j.lag_steps - 7.0).abs() < 0.1, "{j:?}");
        // The still joint: singular, no lead.
        assert_eq!(fit[1].lag_steps, 0.0);
        assert_eq!(lead_steps(&fit, 3), vec![j.lag_steps - 1.0, 0.0, 0.0]);
        // An arm that reaches each command in one step (q[n+1] = a[n]) trails by exactly the
        // step every target takes: λ 1, no lead.
        let (a, _) = simulate(0.06, 0.58, 0.0, 300);
        let s: Vec<f32> = (0..300)
            .flat_map(|k| [if k == 0 { a[0] } else { a[2 * (k - 1)] }, 0.5])
            .collect();
        let one = fit_tracking(&[(&a, &s)], 2, 2, &[0]).unwrap()[0];
        assert!(
            (one.beta - 1.0).abs() < 1e-6 && one.gamma.abs() < 1e-6,
            "{one:?}"
        );
        assert!((one.lag_steps - 1.0).abs() < 1e-6, "{one:?}");
        assert_eq!(lead_steps(&[one], 1), vec![0.0]);
    }

    #[test]
    fn the_lead_is_the_extra_trail_and_zero_at_stride_one() {
        let lag = [7.0, 0.0];
        // Stride 4: the arm at q[x] = 1.0, target frame i with q[i] = 1.25: 1.5 + 7 · 0.25.
        assert_eq!(
            led_target(&[1.5, 0.2], &[1.25, 9.0], &[1.0, 1.0], &lag),
            vec![3.25, 0.2]
        );
        assert_eq!(
            led_target(&[1.5, 0.2], &[1.25, 9.0], &[1.25, 1.0], &lag),
            vec![1.5, 0.2]
        );
    }

    #[test]
    fn a_led_walk_stands_one_past_each_target() {
        // One dimension, q[t] = t², a[t] = 10 t; walk 2, 5, 6 from frame 0; lead 3.
        let a: Vec<Vec<f64>> = (0..7).map(|t| vec![10.0 * t as f64]).collect();
        let q: Vec<Vec<f64>> = (0..7).map(|t| vec![(t * t) as f64]).collect();
        let w = led_walk(&a, &q, &[2, 5, 6], &[3.0], None);
        // 2 from 0: 20 + 3·(4 − 0); 5 from 3: 50 + 3·(25 − 9); 6 from 6: 60 + 0.
        assert_eq!(w, vec![vec![32.0], vec![98.0], vec![60.0]]);
        // Only frames 0–4 led (casual): target 5 keeps its action.
        let only = [true, true, true, true, true, false, false];
        let w = led_walk(&a, &q, &[2, 5, 6], &[3.0], Some(&only));
        assert_eq!(w, vec![vec![32.0], vec![50.0], vec![60.0]]);
    }

    #[test]
    fn a_noisy_or_unrelated_state_gets_no_lead() {
        let (a, _) = simulate(0.06, 0.58, 0.0, 300);
        // State unrelated to the command: a fixed pseudo-random walk.
        let mut x = 0.0f64;
        let s: Vec<f32> = (0..300)
            .flat_map(|k| {
                x += ((k * 7919 % 13) as f64 - 6.0) * 1e-3;
                [x as f32, 0.0]
            })
            .collect();
        let fit = fit_tracking(&[(&a, &s)], 2, 2, &[0]).unwrap();
        assert!(fit[0].r2 < MIN_R2, "{:?}", fit[0]);
        assert_eq!(fit[0].lag_steps, 0.0);
    }

    #[test]
    fn rejects_bad_shapes() {
        let e = fit_tracking(&[(&[0.0; 6], &[0.0; 4])], 2, 2, &[0]).unwrap_err();
        assert!(e.to_string().contains("do not make the same frames"), "{e}");
        let e = fit_tracking(&[(&[0.0; 4], &[0.0; 4])], 2, 2, &[2]).unwrap_err();
        assert!(e.to_string().contains("tracking dimension 2"), "{e}");
    }
}
