//! Normalisation statistics, per feature dimension.

use serde::{Deserialize, Serialize};

use crate::{Dataset, Matrix};

/// Per-dimension statistics of one feature over all frames of a dataset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FeatureStats {
    /// Mean.
    pub mean: Vec<f64>,
    /// Population standard deviation, clipped to [1e-2, 10] as ACT does (a near-constant
    /// dimension must not blow up when normalised).
    pub std: Vec<f64>,
    /// Unclipped population standard deviation.
    pub std_raw: Vec<f64>,
    /// Minimum.
    pub min: Vec<f64>,
    /// Maximum.
    pub max: Vec<f64>,
    /// Number of frames.
    pub count: usize,
}

impl FeatureStats {
    /// Statistics over the rows of several matrices.
    pub fn compute<'a>(parts: impl IntoIterator<Item = &'a Matrix>) -> FeatureStats {
        let mut dims = 0;
        let (mut sum, mut sum_sq, mut min, mut max) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let mut count = 0usize;
        for m in parts {
            if dims == 0 {
                dims = m.cols;
                sum = vec![0.0f64; dims];
                sum_sq = vec![0.0f64; dims];
                min = vec![f64::INFINITY; dims];
                max = vec![f64::NEG_INFINITY; dims];
            }
            for row in m.data.chunks_exact(dims.max(1)) {
                for (d, &v) in row.iter().enumerate() {
                    let v = v as f64;
                    sum[d] += v;
                    sum_sq[d] += v * v;
                    min[d] = min[d].min(v);
                    max[d] = max[d].max(v);
                }
            }
            count += m.rows;
        }
        let n = count.max(1) as f64;
        let mean: Vec<f64> = sum.iter().map(|s| s / n).collect();
        let std_raw: Vec<f64> = sum_sq
            .iter()
            .zip(&mean)
            .map(|(s, m)| (s / n - m * m).max(0.0).sqrt())
            .collect();
        let std = std_raw.iter().map(|s| s.clamp(1e-2, 10.0)).collect();
        FeatureStats {
            mean,
            std,
            std_raw,
            min,
            max,
            count,
        }
    }
}

/// Statistics of state and action.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NormStats {
    /// Of the state vectors.
    pub state: FeatureStats,
    /// Of the actions.
    pub action: FeatureStats,
}

impl NormStats {
    /// Over all frames of all episodes.
    pub fn compute(ds: &Dataset) -> NormStats {
        NormStats {
            state: FeatureStats::compute(ds.episodes.iter().map(|e| &e.state)),
            action: FeatureStats::compute(ds.episodes.iter().map(|e| &e.action)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stats_by_hand_and_clipping() {
        let a = Matrix::new(2, 2, vec![1.0, 5.0, 3.0, 5.0]);
        let b = Matrix::new(1, 2, vec![5.0, 5.0]);
        let s = FeatureStats::compute([&a, &b]);
        assert_eq!(s.mean, vec![3.0, 5.0]);
        assert!((s.std_raw[0] - (8.0f64 / 3.0).sqrt()).abs() < 1e-12);
        assert_eq!(s.std[1], 1e-2);
        assert_eq!((s.min[0], s.max[0], s.count), (1.0, 5.0, 3));
    }
}
