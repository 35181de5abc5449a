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

/// ROC AUC of `scores` for the frames flagged `positive`: the probability that a random
/// positive scores higher than a random negative, ties counting ½ (the Mann–Whitney U statistic
/// over n₊·n₋, from mid-ranks). None when either class is empty.
pub fn roc_auc(scores: &[f64], positive: &[bool]) -> Option<f64> {
    assert_eq!(scores.len(), positive.len(), "one flag per score");
    let n_pos = positive.iter().filter(|&&p| p).count();
    let n_neg = positive.len() - n_pos;
    if n_pos == 0 || n_neg == 0 {
        return None;
    }
    let mut order: Vec<usize> = (0..scores.len()).collect();
    order.sort_by(|&a, &b| scores[a].total_cmp(&scores[b]));
    let mut rank_sum = 0.0;
    let mut i = 0;
    while i < order.len() {
        let mut j = i;
        while j + 1 < order.len() && scores[order[j + 1]] == scores[order[i]] {
            j += 1;
        }
        // Ranks i+1 ..= j+1 share their mean.
        let mid = (i + j) as f64 / 2.0 + 1.0;
        rank_sum += mid * order[i..=j].iter().filter(|&&k| positive[k]).count() as f64;
        i = j + 1;
    }
    let u = rank_sum - (n_pos * (n_pos + 1)) as f64 / 2.0;
    Some(u / (n_pos * n_neg) as f64)
}

/// The highest F1 of the `positive` frames over every rule "positive iff score ≥ θ": what any
/// labeller that thresholds this score could reach, so it tells a weak score from a weak
/// segmentation of it. Thresholds fall between distinct scores (tied frames share a side). None
/// without positives.
pub fn best_threshold_f1(scores: &[f64], positive: &[bool]) -> Option<f64> {
    assert_eq!(scores.len(), positive.len(), "one flag per score");
    let n_pos = positive.iter().filter(|&&p| p).count();
    if n_pos == 0 {
        return None;
    }
    let mut order: Vec<usize> = (0..scores.len()).collect();
    order.sort_by(|&a, &b| scores[b].total_cmp(&scores[a]));
    // Predicting the k highest scores positive: F1 = 2·tp / (k + n₊).
    let (mut k, mut tp, mut best) = (0usize, 0usize, 0.0f64);
    let mut i = 0;
    while i < order.len() {
        let mut j = i;
        while j + 1 < order.len() && scores[order[j + 1]] == scores[order[i]] {
            j += 1;
        }
        k += j + 1 - i;
        tp += order[i..=j].iter().filter(|&&f| positive[f]).count();
        best = best.max(2.0 * tp as f64 / (k + n_pos) as f64);
        i = j + 1;
    }
    Some(best)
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

    #[test]
    fn best_threshold_f1_by_hand() {
        // Descending: 0.9 (pos) → k 1, tp 1: 2/3; 0.5 → 2/4; the tied 0.4s (pos, neg) →
        // k 4, tp 2: 4/6; 0.1 → 4/7. Best 2/3.
        let s = [0.9, 0.5, 0.4, 0.1, 0.4];
        let p = [true, false, true, false, false];
        assert!((best_threshold_f1(&s, &p).unwrap() - 2.0 / 3.0).abs() < 1e-12);
        // A perfect ranking reaches 1; ties that mix the classes cannot be split.
        assert_eq!(
            best_threshold_f1(&[3.0, 2.0, 1.0], &[true, true, false]),
            Some(1.0)
        );
        assert_eq!(
            best_threshold_f1(&[1.0, 1.0], &[true, false]),
            Some(2.0 / 3.0)
        );
        assert_eq!(best_threshold_f1(&[1.0, 2.0], &[false, false]), None);
    }

    #[test]
    fn roc_auc_by_hand() {
        // Positives 0.9, 0.4; negatives 0.5, 0.1, 0.4: pairs (0.9>0.5, 0.9>0.1, 0.9>0.4,
        // 0.4<0.5, 0.4>0.1, 0.4=0.4 → ½) = 4.5 of 6.
        let s = [0.9, 0.5, 0.4, 0.1, 0.4];
        let p = [true, false, true, false, false];
        assert!((roc_auc(&s, &p).unwrap() - 0.75).abs() < 1e-12);
        assert_eq!(roc_auc(&[1.0, 2.0], &[true, false]), Some(0.0));
        assert_eq!(roc_auc(&[1.0, 1.0], &[true, false]), Some(0.5));
        assert_eq!(roc_auc(&[1.0, 2.0], &[true, true]), None);
    }
}
