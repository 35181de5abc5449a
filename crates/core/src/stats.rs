//! Small numeric helpers shared by the stages.

/// Per-episode z-score with the population standard deviation (ddof 0), as the official code.
/// A constant series maps to all zeros (numpy would give NaN; zeros keep the pipeline defined).
pub fn zscore(values: &[f64]) -> Vec<f64> {
    let n = values.len() as f64;
    if values.is_empty() {
        return Vec::new();
    }
    let mean = values.iter().sum::<f64>() / n;
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
    let std = var.sqrt();
    if std == 0.0 || !std.is_finite() {
        return vec![0.0; values.len()];
    }
    values.iter().map(|v| (v - mean) / std).collect()
}

/// numpy's default `percentile` (linear interpolation between closest ranks), q in [0, 100].
pub fn percentile(values: &[f64], q: f64) -> f64 {
    let mut sorted = values.to_vec();
    sorted.sort_by(f64::total_cmp);
    let pos = q / 100.0 * (sorted.len() - 1) as f64;
    let lo = pos.floor() as usize;
    let hi = pos.ceil() as usize;
    let frac = pos - lo as f64;
    sorted[lo] + (sorted[hi] - sorted[lo]) * frac
}

/// Exact two-sided McNemar test of paired binary outcomes: `b` pairs where only the first
/// succeeded, `c` where only the second did. The p-value of the binomial test of b against
/// Binomial(b + c, ½), doubled and capped at 1 (no discordant pair: p = 1).
pub fn mcnemar_exact(b: usize, c: usize) -> f64 {
    let n = b + c;
    if n == 0 {
        return 1.0;
    }
    // Σ_{i ≤ min(b, c)} C(n, i) / 2^n, in logs so that n in the thousands stays finite.
    let ln_choose = |k: usize| ln_factorial(n) - ln_factorial(k) - ln_factorial(n - k);
    let tail: f64 = (0..=b.min(c))
        .map(|i| (ln_choose(i) - n as f64 * std::f64::consts::LN_2).exp())
        .sum();
    (2.0 * tail).min(1.0)
}

fn ln_factorial(n: usize) -> f64 {
    (2..=n).map(|i| (i as f64).ln()).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zscore_uses_population_std() {
        let z = zscore(&[1.0, 2.0, 3.0, 4.0]);
        let s = (1.25f64).sqrt();
        assert!((z[0] + 1.5 / s).abs() < 1e-12 && (z[3] - 1.5 / s).abs() < 1e-12);
        assert_eq!(zscore(&[2.0, 2.0]), vec![0.0, 0.0]);
    }

    #[test]
    fn percentile_matches_numpy() {
        // np.percentile([1, 2, 3, 4, 10], 10) == 1.4 ; 50 → 3 ; 95 → 8.8
        let v = [10.0, 1.0, 3.0, 2.0, 4.0];
        assert!((percentile(&v, 10.0) - 1.4).abs() < 1e-12);
        assert_eq!(percentile(&v, 50.0), 3.0);
        assert!((percentile(&v, 95.0) - 8.8).abs() < 1e-12);
    }

    #[test]
    fn mcnemar_against_hand_values() {
        // b 1, c 9: 2 · (C(10,0) + C(10,1)) / 2^10 = 22/1024.
        assert!((mcnemar_exact(1, 9) - 22.0 / 1024.0).abs() < 1e-12);
        assert!((mcnemar_exact(9, 1) - 22.0 / 1024.0).abs() < 1e-12);
        // b 0, c 5: 2 / 32; equal counts give 1; no discordant pair gives 1.
        assert!((mcnemar_exact(0, 5) - 0.0625).abs() < 1e-12);
        assert_eq!(mcnemar_exact(3, 3), 1.0);
        assert_eq!(mcnemar_exact(0, 0), 1.0);
        // 2 · Σ_{i ≤ 10} C(40, i) / 2^40 = 0.0022214337732… (exact integer sum).
        assert!((mcnemar_exact(10, 30) - 0.002_221_433_773_229_364).abs() < 1e-12);
    }
}
