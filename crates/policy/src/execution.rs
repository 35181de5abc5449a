//! Chunk execution, for any policy family that predicts chunks: temporal ensembling (query every
//! step, average every prediction that covers the current step), open-loop chunks (execute k of
//! K, then query again), and the test-time stride — always at the dataset's control frequency.

use std::collections::VecDeque;

use serde::{Deserialize, Serialize};

/// How predicted chunks become executed actions.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", tag = "kind")]
pub enum Execution {
    /// Query every step; weights `exp(−coeff·m)`, m = 0 the oldest prediction (ACT uses 0.01).
    TemporalEnsemble {
        /// The decay.
        coeff: f64,
    },
    /// Query every `n_action_steps` steps and execute that many actions of the chunk.
    Chunk {
        /// Actions executed per query (1 ≤ k ≤ K).
        n_action_steps: usize,
    },
}

/// Every `stride`-th action of a `[K × A]` chunk, from the first (`chunk[0::stride]`): the
/// test-time speed-up, ⌈K / stride⌉ actions executed one per control step, no retraining.
pub fn stride_chunk(chunk: &[f32], action_dim: usize, stride: usize) -> Vec<f32> {
    chunk
        .chunks_exact(action_dim)
        .step_by(stride.max(1))
        .flatten()
        .copied()
        .collect()
}

/// Normalised ensemble weights for `n` predictions, oldest first: `exp(−coeff·m) / Σ`.
pub fn ensemble_weights(n: usize, coeff: f64) -> Vec<f64> {
    let w: Vec<f64> = (0..n).map(|m| (-coeff * m as f64).exp()).collect();
    let s: f64 = w.iter().sum();
    w.into_iter().map(|v| v / s).collect()
}

/// ACT's temporal ensemble: the chunks predicted at steps t−K+1..t all cover step t.
#[derive(Debug, Clone)]
pub struct TemporalEnsembler {
    coeff: f64,
    /// (step the chunk was predicted at, `[K × A]` actions), oldest first.
    chunks: VecDeque<(usize, Vec<f32>)>,
    chunk: usize,
    action_dim: usize,
}

impl TemporalEnsembler {
    /// For chunks of `chunk` × `action_dim`.
    pub fn new(coeff: f64, chunk: usize, action_dim: usize) -> Self {
        Self {
            coeff,
            chunks: VecDeque::new(),
            chunk,
            action_dim,
        }
    }

    /// Forgets every prediction.
    pub fn reset(&mut self) {
        self.chunks.clear();
    }

    /// Adds the chunk predicted at `step` and returns the ensembled action for `step`.
    pub fn update(&mut self, step: usize, chunk: Vec<f32>) -> Vec<f32> {
        self.chunks.push_back((step, chunk));
        while let Some(&(s, _)) = self.chunks.front() {
            if s + self.chunk <= step {
                self.chunks.pop_front();
            } else {
                break;
            }
        }
        let w = ensemble_weights(self.chunks.len(), self.coeff);
        let a = self.action_dim;
        let mut out = vec![0f64; a];
        for ((s, c), w) in self.chunks.iter().zip(w) {
            let row = &c[(step - s) * a..(step - s + 1) * a];
            for (o, v) in out.iter_mut().zip(row) {
                *o += w * *v as f64;
            }
        }
        out.into_iter().map(|v| v as f32).collect()
    }
}

/// How a policy's chunks become one action per control step: the execution mode, its ensembler
/// or queue, and the test-time stride. A family's policy asks it for the step's action and gives
/// it a way to predict a chunk when one is needed.
#[derive(Debug, Clone)]
pub struct ChunkExecutor {
    execution: Execution,
    ensembler: TemporalEnsembler,
    queue: VecDeque<Vec<f32>>,
    action_dim: usize,
    /// Every `stride`-th action of each predicted chunk (1: as trained).
    stride: usize,
}

impl ChunkExecutor {
    /// For chunks of `chunk` × `action_dim` executed as `execution`, strided by `stride`.
    pub fn new(execution: Execution, chunk: usize, action_dim: usize, stride: usize) -> Self {
        let stride = stride.max(1);
        let coeff = match execution {
            Execution::TemporalEnsemble { coeff } => coeff,
            Execution::Chunk { .. } => 0.0,
        };
        Self {
            execution,
            // With ensembling, a strided chunk fills the next ⌈K / stride⌉ steps.
            ensembler: TemporalEnsembler::new(coeff, chunk.div_ceil(stride), action_dim),
            queue: VecDeque::new(),
            action_dim,
            stride,
        }
    }

    /// Forgets every prediction (a new rollout).
    pub fn reset(&mut self) {
        self.ensembler.reset();
        self.queue.clear();
    }

    /// The action of control step `step`; `predict` gives the `[K × A]` chunk for this step's
    /// observation and is called only when the mode needs a new chunk.
    pub fn act(
        &mut self,
        step: usize,
        predict: impl FnOnce() -> Result<Vec<f32>, String>,
    ) -> Result<Vec<f32>, String> {
        let a = self.action_dim;
        match self.execution {
            Execution::TemporalEnsemble { .. } => {
                let chunk = stride_chunk(&predict()?, a, self.stride);
                Ok(self.ensembler.update(step, chunk))
            }
            Execution::Chunk { n_action_steps } => {
                if self.queue.is_empty() {
                    let chunk = stride_chunk(&predict()?, a, self.stride);
                    let n = n_action_steps.clamp(1, chunk.len() / a);
                    self.queue
                        .extend(chunk.chunks_exact(a).take(n).map(<[f32]>::to_vec));
                }
                self.queue
                    .pop_front()
                    .ok_or_else(|| "empty action queue".into())
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weights_by_hand() {
        // exp(0), exp(-0.01), exp(-0.02) normalised.
        let w = ensemble_weights(3, 0.01);
        let e = [1.0, (-0.01f64).exp(), (-0.02f64).exp()];
        let s: f64 = e.iter().sum();
        for (a, b) in w.iter().zip(e) {
            assert!((a - b / s).abs() < 1e-15);
        }
        assert!((w[0] - 0.336_672_2).abs() < 1e-6, "{}", w[0]);
        assert_eq!(ensemble_weights(1, 0.01), vec![1.0]);
    }

    #[test]
    fn ensembler_averages_the_chunks_covering_now() {
        // K = 2, A = 1: step 0 predicts [1, 2], step 1 predicts [10, 20], step 2 predicts [100, 200].
        let mut e = TemporalEnsembler::new(0.5, 2, 1);
        assert_eq!(e.update(0, vec![1.0, 2.0]), vec![1.0]);
        let w = ensemble_weights(2, 0.5);
        let got = e.update(1, vec![10.0, 20.0])[0] as f64;
        assert!((got - (w[0] * 2.0 + w[1] * 10.0)).abs() < 1e-5);
        // The chunk from step 0 no longer covers step 2.
        let got = e.update(2, vec![100.0, 200.0])[0] as f64;
        assert!((got - (w[0] * 20.0 + w[1] * 100.0)).abs() < 1e-4);
        e.reset();
        assert_eq!(e.update(7, vec![5.0, 6.0]), vec![5.0]);
    }

    /// Test-time 2× with ensembling, by hand: K = 5, A = 1, so each strided chunk holds
    /// actions 0, 2, 4 of the prediction and covers the next ⌈5/2⌉ = 3 steps.
    #[test]
    fn strided_ensemble_fills_the_next_half_chunk() {
        let predict = |t: f32| (0..5).map(|j| 10.0 * t + j as f32).collect::<Vec<_>>();
        assert_eq!(stride_chunk(&predict(0.0), 1, 2), vec![0.0, 2.0, 4.0]);
        // A = 2: rows, not values, are strided.
        assert_eq!(
            stride_chunk(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0], 2, 2),
            vec![1.0, 2.0, 5.0, 6.0]
        );
        let mut e = TemporalEnsembler::new(0.0, 3, 1);
        let mut got = Vec::new();
        for t in 0..4 {
            got.push(e.update(t, stride_chunk(&predict(t as f32), 1, 2))[0]);
        }
        // Step t averages slot t − s of the chunks from s = t−2..t: slot j holds 10·s + 2j.
        // t 0: 0 · t 1: (2 + 10)/2 · t 2: (4 + 12 + 20)/3 · t 3: (14 + 22 + 30)/3.
        assert_eq!(got, vec![0.0, 6.0, 12.0, 22.0]);
    }
}
