//! Noise schedules and samplers of Diffusion Policy: the `squaredcos_cap_v2` β schedule, and a
//! [`Scheduler`] trait beside its DDPM (ancestral, all T steps — what the official ALOHA code runs)
//! and DDIM (S steps, "leading" spacing — the paper's 10 evaluation steps; η = 0 deterministic,
//! η > 0 adds diffusers' σ_t = η·√β̃ of fresh noise per step) samplers, with ε-prediction and x̂₀
//! clipped to ±`clip` as diffusers does.

use tch::Tensor;

/// ᾱ(t) of the cosine schedule at t ∈ [0, 1] (Nichol & Dhariwal, s = 0.008).
fn cosine_alpha_bar(t: f64) -> f64 {
    ((t + 0.008) / 1.008 * std::f64::consts::FRAC_PI_2)
        .cos()
        .powi(2)
}

/// The cumulative products ᾱ_0..ᾱ_{T−1} of `squaredcos_cap_v2`: β_i = min(1 − ᾱ((i+1)/T) /
/// ᾱ(i/T), 0.999), ᾱ_i = Π_{j≤i} (1 − β_j). Computed in f64, as diffusers computes the betas.
pub fn alphas_cumprod(train_steps: usize) -> Vec<f64> {
    let t = train_steps as f64;
    let mut acc = 1.0;
    (0..train_steps)
        .map(|i| {
            let beta = (1.0
                - cosine_alpha_bar((i + 1) as f64 / t) / cosine_alpha_bar(i as f64 / t))
            .min(0.999);
            acc *= 1.0 - beta;
            acc
        })
        .collect()
}

/// A sampler: the timesteps it visits and one denoising step.
pub trait Scheduler {
    /// The timesteps of one sampling run, from the noisiest.
    fn timesteps(&self) -> Vec<usize>;
    /// Whether [`Scheduler::step`] needs fresh noise (stochastic samplers).
    fn needs_noise(&self) -> bool;
    /// The sample after timestep `t`, from the current sample `x` and the model's noise
    /// prediction `eps` (same shape); `noise` is a standard normal of that shape when
    /// [`Scheduler::needs_noise`].
    fn step(&self, eps: &Tensor, t: usize, x: &Tensor, noise: Option<&Tensor>) -> Tensor;
}

/// x̂₀ = (x − √(1 − ᾱ_t)·ε) / √ᾱ_t, clipped to ±`clip` (no clipping when `clip` is none).
fn predicted_x0(x: &Tensor, eps: &Tensor, alpha_bar: f64, clip: Option<f64>) -> Tensor {
    let x0 = (x - eps * (1.0 - alpha_bar).sqrt()) / alpha_bar.sqrt();
    match clip {
        Some(c) => x0.clamp(-c, c),
        None => x0,
    }
}

/// Ancestral DDPM over every training timestep, with diffusers' "fixed_small" variance.
#[derive(Debug, Clone)]
pub struct Ddpm {
    alphas_cumprod: Vec<f64>,
    clip: Option<f64>,
}

impl Ddpm {
    /// Over `alphas_cumprod` (one per training timestep), x̂₀ clipped to ±`clip`.
    pub fn new(alphas_cumprod: Vec<f64>, clip: Option<f64>) -> Self {
        Self {
            alphas_cumprod,
            clip,
        }
    }

    /// (coefficient of x̂₀, coefficient of x_t, variance) of the posterior q(x_{t−1} | x_t, x̂₀).
    pub fn posterior(&self, t: usize) -> (f64, f64, f64) {
        let ab = self.alphas_cumprod[t];
        let ab_prev = if t == 0 {
            1.0
        } else {
            self.alphas_cumprod[t - 1]
        };
        let (beta_bar, beta_bar_prev) = (1.0 - ab, 1.0 - ab_prev);
        let alpha = ab / ab_prev;
        let beta = 1.0 - alpha;
        let c0 = ab_prev.sqrt() * beta / beta_bar;
        let ct = alpha.sqrt() * beta_bar_prev / beta_bar;
        let var = (beta_bar_prev / beta_bar * beta).max(1e-20);
        (c0, ct, var)
    }
}

impl Scheduler for Ddpm {
    fn timesteps(&self) -> Vec<usize> {
        (0..self.alphas_cumprod.len()).rev().collect()
    }

    fn needs_noise(&self) -> bool {
        true
    }

    fn step(&self, eps: &Tensor, t: usize, x: &Tensor, noise: Option<&Tensor>) -> Tensor {
        let x0 = predicted_x0(x, eps, self.alphas_cumprod[t], self.clip);
        let (c0, ct, var) = self.posterior(t);
        let mean = x0 * c0 + x * ct;
        match (t, noise) {
            (0, _) | (_, None) => mean,
            (_, Some(z)) => mean + z * var.sqrt(),
        }
    }
}

/// DDIM over `steps` timesteps t_k = k·⌊T/S⌋, from the noisiest; ᾱ before the first timestep is
/// 1 (`set_alpha_to_one`). η = 0 is deterministic given x_T; η > 0 draws σ_t = η·√β̃_t of noise
/// per step, β̃_t = (1 − ᾱ_prev)/(1 − ᾱ_t)·(1 − ᾱ_t/ᾱ_prev) (diffusers' `eta`; η = 1 over all
/// T steps is DDPM's posterior variance).
#[derive(Debug, Clone)]
pub struct Ddim {
    alphas_cumprod: Vec<f64>,
    steps: usize,
    clip: Option<f64>,
    eta: f64,
}

impl Ddim {
    /// `steps` (1 ≤ S ≤ T) sampling steps over `alphas_cumprod`, x̂₀ clipped to ±`clip`, noise
    /// scale `eta` (0: deterministic).
    pub fn new(alphas_cumprod: Vec<f64>, steps: usize, clip: Option<f64>, eta: f64) -> Self {
        let steps = steps.clamp(1, alphas_cumprod.len().max(1));
        Self {
            alphas_cumprod,
            steps,
            clip,
            eta,
        }
    }

    fn stride(&self) -> usize {
        self.alphas_cumprod.len() / self.steps
    }

    /// σ_t of the step from `t` (ᾱ_t = `ab`) to ᾱ_prev = `ab_prev`.
    fn sigma(&self, ab: f64, ab_prev: f64) -> f64 {
        self.eta
            * ((1.0 - ab_prev) / (1.0 - ab) * (1.0 - ab / ab_prev))
                .max(0.0)
                .sqrt()
    }
}

impl Scheduler for Ddim {
    fn timesteps(&self) -> Vec<usize> {
        (0..self.steps).rev().map(|k| k * self.stride()).collect()
    }

    fn needs_noise(&self) -> bool {
        self.eta > 0.0
    }

    fn step(&self, eps: &Tensor, t: usize, x: &Tensor, noise: Option<&Tensor>) -> Tensor {
        let ab = self.alphas_cumprod[t];
        let ab_prev = t
            .checked_sub(self.stride())
            .map_or(1.0, |p| self.alphas_cumprod[p]);
        let x0 = predicted_x0(x, eps, ab, self.clip);
        let sigma = self.sigma(ab, ab_prev);
        // ε as the model predicted it (diffusers' default: not re-derived from the clipped x̂₀).
        let mean = x0 * ab_prev.sqrt() + eps * (1.0 - ab_prev - sigma * sigma).max(0.0).sqrt();
        match noise {
            Some(z) if sigma > 0.0 => mean + z * sigma,
            _ => mean,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scalar(v: f64) -> Tensor {
        Tensor::from_slice(&[v as f32])
    }

    fn value(t: &Tensor) -> f64 {
        t.double_value(&[0])
    }

    #[test]
    fn cosine_schedule_by_hand() {
        let ab = alphas_cumprod(100);
        assert_eq!(ab.len(), 100);
        // ᾱ_0 = 1 − β_0 = ᾱ(1/100) / ᾱ(0).
        let f = |t: f64| {
            ((t + 0.008) / 1.008 * std::f64::consts::FRAC_PI_2)
                .cos()
                .powi(2)
        };
        assert!((ab[0] - f(0.01) / f(0.0)).abs() < 1e-15);
        // Python (math, f64) gives 0.9993687184016583, ᾱ_50 0.4782646329454781.
        assert!((ab[0] - 0.999_368_718_401_658_3).abs() < 1e-14, "{}", ab[0]);
        assert!(
            (ab[50] - 0.478_264_632_945_478_1).abs() < 1e-14,
            "{}",
            ab[50]
        );
        // Decreasing to (nearly) zero; the last β is capped at 0.999.
        assert!(ab.windows(2).all(|w| w[1] < w[0]));
        assert!(ab[99] < 1e-4);
        let last_beta = 1.0 - ab[99] / ab[98];
        assert!((last_beta - 0.999).abs() < 1e-12, "{last_beta}");
    }

    #[test]
    fn ddpm_step_by_hand() {
        let ab = vec![0.9, 0.5, 0.2];
        let s = Ddpm::new(ab.clone(), Some(1.0));
        assert_eq!(s.timesteps(), vec![2, 1, 0]);
        // t = 2: x̂₀ = (x − √0.8·ε)/√0.2, posterior with ᾱ_prev = 0.5.
        let (x, eps, z) = (0.3, 0.1, 0.7);
        let x0 = ((x - 0.8f64.sqrt() * eps) / 0.2f64.sqrt()).clamp(-1.0, 1.0);
        let alpha = 0.2 / 0.5;
        let c0 = 0.5f64.sqrt() * (1.0 - alpha) / 0.8;
        let ct = alpha.sqrt() * 0.5 / 0.8;
        let var = 0.5 / 0.8 * (1.0 - alpha);
        let want = c0 * x0 + ct * x + var.sqrt() * z;
        let got = value(&s.step(&scalar(eps), 2, &scalar(x), Some(&scalar(z))));
        assert!((got - want).abs() < 1e-6, "{got} vs {want}");
        // t = 0 adds no noise and returns x̂₀ (ᾱ_prev = 1: c0 = 1, ct = 0).
        let got = value(&s.step(&scalar(eps), 0, &scalar(x), Some(&scalar(z))));
        let x0 = (x - 0.1f64.sqrt() * eps) / 0.9f64.sqrt();
        assert!((got - x0).abs() < 1e-6, "{got} vs {x0}");
    }

    #[test]
    fn ddim_step_by_hand_and_its_timesteps() {
        let ab = alphas_cumprod(100);
        let s = Ddim::new(ab.clone(), 10, Some(1.0), 0.0);
        assert_eq!(s.timesteps(), vec![90, 80, 70, 60, 50, 40, 30, 20, 10, 0]);
        assert!(!s.needs_noise());
        let (x, eps) = (0.4, -0.2);
        let x0 = (x - (1.0 - ab[50]).sqrt() * eps) / ab[50].sqrt();
        let want = ab[40].sqrt() * x0.clamp(-1.0, 1.0) + (1.0 - ab[40]).sqrt() * eps;
        let got = value(&s.step(&scalar(eps), 50, &scalar(x), None));
        assert!((got - want).abs() < 1e-6, "{got} vs {want}");
        // The last step lands on x̂₀ (ᾱ before the first timestep is 1).
        let got = value(&s.step(&scalar(eps), 0, &scalar(x), None));
        let x0 = (x - (1.0 - ab[0]).sqrt() * eps) / ab[0].sqrt();
        assert!((got - x0).abs() < 1e-6);
    }

    #[test]
    fn denoising_the_true_noise_recovers_the_sample() {
        // With ε the exact noise of x_t = √ᾱ x₀ + √(1−ᾱ) ε, both samplers return x₀ at the end.
        let ab = alphas_cumprod(100);
        let x0 = 0.35;
        for s in [
            Box::new(Ddim::new(ab.clone(), 10, Some(1.0), 0.0)) as Box<dyn Scheduler>,
            Box::new(Ddpm::new(ab.clone(), Some(1.0))),
        ] {
            let eps_true = 0.8;
            let ts = s.timesteps();
            let mut x = ab[ts[0]].sqrt() * x0 + (1.0 - ab[ts[0]]).sqrt() * eps_true;
            for &t in &ts {
                // The noise that takes x₀ to the current x at t.
                let eps = (x - ab[t].sqrt() * x0) / (1.0 - ab[t]).sqrt();
                x = value(&s.step(&scalar(eps), t, &scalar(x), None));
            }
            assert!((x - x0).abs() < 1e-4, "{x}");
        }
    }

    #[test]
    fn stochastic_ddim_step_by_hand() {
        let ab = alphas_cumprod(100);
        let s = Ddim::new(ab.clone(), 10, Some(1.0), 1.0);
        assert!(s.needs_noise());
        let (x, eps, z) = (0.4, -0.2, 0.7);
        let (a, p) = (ab[50], ab[40]);
        let sigma = ((1.0 - p) / (1.0 - a) * (1.0 - a / p)).sqrt();
        let x0 = ((x - (1.0 - a).sqrt() * eps) / a.sqrt()).clamp(-1.0, 1.0);
        let want = p.sqrt() * x0 + (1.0 - p - sigma * sigma).sqrt() * eps + sigma * z;
        let got = value(&s.step(&scalar(eps), 50, &scalar(x), Some(&scalar(z))));
        assert!((got - want).abs() < 1e-6, "{got} vs {want}");
        // Half the noise at η = 0.5; no noise on the last step (σ = 0 where ᾱ_prev is 1).
        let half = Ddim::new(ab.clone(), 10, Some(1.0), 0.5);
        let want = p.sqrt() * x0 + (1.0 - p - sigma * sigma / 4.0).sqrt() * eps + sigma / 2.0 * z;
        let got = value(&half.step(&scalar(eps), 50, &scalar(x), Some(&scalar(z))));
        assert!((got - want).abs() < 1e-6, "{got} vs {want}");
        let last = value(&s.step(&scalar(eps), 0, &scalar(x), Some(&scalar(z))));
        let x0 = (x - (1.0 - ab[0]).sqrt() * eps) / ab[0].sqrt();
        assert!((last - x0).abs() < 1e-6, "{last} vs {x0}");
        // η = 1 over all T steps is DDPM's step where x̂₀ is not clipped.
        let (full, ddpm) = (
            Ddim::new(ab.clone(), 100, None, 1.0),
            Ddpm::new(ab.clone(), None),
        );
        for t in [1, 37, 99] {
            let d = value(&full.step(&scalar(eps), t, &scalar(x), Some(&scalar(z))));
            let q = value(&ddpm.step(&scalar(eps), t, &scalar(x), Some(&scalar(z))));
            assert!((d - q).abs() < 1e-5, "t {t}: {d} vs {q}");
        }
    }
}
