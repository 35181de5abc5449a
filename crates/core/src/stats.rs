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
}
