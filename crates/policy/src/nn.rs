//! The few layers ACT needs, written out so that their parameter names and initialisation are
//! PyTorch's (`nn.Linear`, `nn.MultiheadAttention`, `nn.LayerNorm`, `nn.Embedding`): tch's own
//! `nn::linear` initialises larger than PyTorch and tch has no attention module
//! (`../shared/reference/ml-stack.md`). Everything is batch-first: `[B, S, D]`.

use std::sync::{Arc, Mutex};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tch::nn::{Init, Path};
use tch::{Kind, Tensor};

/// Inverted dropout whose masks come from a seeded ChaCha8 stream shared by a model's layers.
/// libtorch's CPU Bernoulli draws ~60 M values/s on one thread, which made dropout half of an
/// ACT training step here; 16-bit uniforms from ChaCha8 are ~10× faster. A unit is kept when
/// its uniform u16 is ≥ round(p·65536), so the drop rate is p to within 2⁻¹⁷.
#[derive(Debug, Clone)]
pub struct Dropout {
    p: f64,
    rng: Arc<Mutex<ChaCha8Rng>>,
}

/// The generator a model's dropout layers share.
pub fn dropout_rng(seed: u64) -> Arc<Mutex<ChaCha8Rng>> {
    Arc::new(Mutex::new(ChaCha8Rng::seed_from_u64(seed)))
}

impl Dropout {
    /// Rate `p` drawing from `rng`.
    pub fn new(p: f64, rng: &Arc<Mutex<ChaCha8Rng>>) -> Self {
        Self {
            p,
            rng: rng.clone(),
        }
    }

    /// `x` with units zeroed at rate p and the rest scaled by 1/(1 − p) in training; `x` otherwise.
    pub fn apply(&self, x: &Tensor, train: bool) -> Tensor {
        if !train || self.p <= 0.0 {
            return x.shallow_clone();
        }
        let n = x.numel();
        let mut u = vec![0i16; n];
        self.rng
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .fill(&mut u[..]);
        let threshold = (self.p * 65536.0).round() as i64 - 32768;
        let keep = Tensor::from_slice(&u)
            .view(x.size().as_slice())
            .ge(threshold)
            .to_device(x.device());
        x * keep * (1.0 / (1.0 - self.p))
    }
}

/// PyTorch's `nn.Linear` default: weight and bias ~ U(±1/√fan_in) (kaiming-uniform with a = √5).
pub fn torch_default(fan_in: i64) -> Init {
    let b = 1.0 / (fan_in as f64).sqrt();
    Init::Uniform { lo: -b, up: b }
}

/// Glorot/Xavier uniform for a `[fan_out, fan_in]` matrix.
pub fn xavier(fan_out: i64, fan_in: i64) -> Init {
    let b = (6.0 / (fan_in + fan_out) as f64).sqrt();
    Init::Uniform { lo: -b, up: b }
}

/// `y = x Wᵀ + b`; `weight` is `[out, in]` as in PyTorch.
#[derive(Debug)]
pub struct Linear {
    /// `[out, in]`.
    pub weight: Tensor,
    /// `[out]`.
    pub bias: Tensor,
}

impl Linear {
    /// PyTorch's default initialisation.
    pub fn new(p: Path, fan_in: i64, fan_out: i64) -> Self {
        Self::with_init(p, fan_in, fan_out, torch_default(fan_in))
    }

    /// A given weight initialisation, PyTorch's default bias.
    pub fn with_init(p: Path, fan_in: i64, fan_out: i64, weight: Init) -> Self {
        Self {
            weight: p.var("weight", &[fan_out, fan_in], weight),
            bias: p.var("bias", &[fan_out], torch_default(fan_in)),
        }
    }

    /// `[.., in] → [.., out]`.
    pub fn forward(&self, x: &Tensor) -> Tensor {
        x.linear(&self.weight, Some(&self.bias))
    }
}

/// `nn.LayerNorm(d)` (eps 1e-5, weight 1, bias 0).
#[derive(Debug)]
pub struct LayerNorm {
    weight: Tensor,
    bias: Tensor,
    dim: i64,
}

impl LayerNorm {
    /// Over the last dimension, of size `dim`.
    pub fn new(p: Path, dim: i64) -> Self {
        Self {
            weight: p.var("weight", &[dim], Init::Const(1.0)),
            bias: p.var("bias", &[dim], Init::Const(0.0)),
            dim,
        }
    }

    /// Normalises the last dimension.
    pub fn forward(&self, x: &Tensor) -> Tensor {
        x.layer_norm([self.dim], Some(&self.weight), Some(&self.bias), 1e-5, true)
    }
}

/// `nn.MultiheadAttention(d, heads, dropout)` with its packed `in_proj_weight`/`in_proj_bias`
/// and `out_proj`, initialised as PyTorch does (xavier in-projection, zero biases).
#[derive(Debug)]
pub struct MultiheadAttention {
    in_proj_weight: Tensor,
    in_proj_bias: Tensor,
    out_proj: Linear,
    heads: i64,
    dim: i64,
    dropout: Dropout,
}

impl MultiheadAttention {
    /// `dim` must be divisible by `heads` (checked by the config). `out_init` overrides the
    /// output projection's default weight initialisation.
    pub fn new(p: Path, dim: i64, heads: i64, dropout: Dropout, out_init: Option<Init>) -> Self {
        let in_proj_weight = p.var("in_proj_weight", &[3 * dim, dim], xavier(3 * dim, dim));
        let in_proj_bias = p.var("in_proj_bias", &[3 * dim], Init::Const(0.0));
        let op = &p / "out_proj";
        let out_proj = Linear {
            weight: op.var(
                "weight",
                &[dim, dim],
                out_init.unwrap_or(torch_default(dim)),
            ),
            bias: op.var("bias", &[dim], Init::Const(0.0)),
        };
        Self {
            in_proj_weight,
            in_proj_bias,
            out_proj,
            heads,
            dim,
            dropout,
        }
    }

    fn project(&self, x: &Tensor, part: i64) -> Tensor {
        let w = self.in_proj_weight.narrow(0, part * self.dim, self.dim);
        let b = self.in_proj_bias.narrow(0, part * self.dim, self.dim);
        x.linear(&w, Some(&b))
    }

    /// `[B, S, D] → [B, H, S, D/H]`.
    fn split(&self, x: Tensor) -> Tensor {
        let (b, s, _) = x.size3().unwrap_or((0, 0, 0));
        x.view([b, s, self.heads, self.dim / self.heads])
            .transpose(1, 2)
    }

    /// Attention of `query` `[B, Sq, D]` over `key` / `value` `[B, Sk, D]`. `key_padding` is
    /// `[B, Sk]` bool, true where a key is padding (PyTorch's `key_padding_mask`). Attention
    /// weights are dropped out in training, as in PyTorch's module.
    pub fn forward(
        &self,
        query: &Tensor,
        key: &Tensor,
        value: &Tensor,
        key_padding: Option<&Tensor>,
        train: bool,
    ) -> Tensor {
        let mut q = self.split(self.project(query, 0));
        let k = self.split(self.project(key, 1));
        let v = self.split(self.project(value, 2));
        // A batch-1 query shared by every key batch (ACT's first decoder layer at inference).
        let (bq, bk) = (q.size()[0], k.size()[0]);
        if bq == 1 && bk > 1 {
            let s = q.size();
            q = q.expand([bk, s[1], s[2], s[3]], false);
        }
        let o = if train && self.dropout.p > 0.0 {
            // Written out to drop attention weights with our masks.
            let scale = 1.0 / ((self.dim / self.heads) as f64).sqrt();
            let mut scores = (&q * scale).matmul(&k.transpose(-2, -1));
            if let Some(m) = key_padding {
                scores = scores.masked_fill(&m.unsqueeze(1).unsqueeze(1), f64::NEG_INFINITY);
            }
            self.dropout
                .apply(&scores.softmax(-1, Kind::Float), true)
                .matmul(&v)
        } else {
            // SDPA's boolean mask is true where attention is allowed.
            let mask = key_padding.map(|m| m.logical_not().unsqueeze(1).unsqueeze(1));
            Tensor::scaled_dot_product_attention(&q, &k, &v, mask, 0.0, false, None, false)
        };
        let (b, _, sq, _) = o.size4().unwrap_or((0, 0, 0, 0));
        let o = o.transpose(1, 2).reshape([b, sq, self.dim]);
        self.out_proj.forward(&o)
    }
}

/// `nn.Embedding(n, d).weight` ~ N(0, 1).
pub fn embedding(p: Path, n: i64, dim: i64) -> Tensor {
    p.var(
        "weight",
        &[n, dim],
        Init::Randn {
            mean: 0.0,
            stdev: 1.0,
        },
    )
}

/// The 1-D sinusoidal table of "Attention is all you need" `[n, d]` (LeRobot's
/// `create_sinusoidal_pos_embedding`: sin on even, cos on odd dimensions, computed in f64).
pub fn sinusoidal_table(n: usize, dim: usize) -> Tensor {
    let mut v = Vec::with_capacity(n * dim);
    for pos in 0..n {
        for j in 0..dim {
            let angle = pos as f64 / 10000f64.powf((2 * (j / 2)) as f64 / dim as f64);
            v.push(if j % 2 == 0 { angle.sin() } else { angle.cos() } as f32);
        }
    }
    Tensor::from_slice(&v).view([n as i64, dim as i64])
}

/// `relu` (ACT's default feed-forward activation) — kept as a function so a config can pick others.
/// Feed-forward activation of transformer layers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Activation {
    /// ACT's choice.
    Relu,
    /// Offered by LeRobot.
    Gelu,
}

/// `kind` applied to `x`.
pub fn activation(x: Tensor, kind: Activation) -> Tensor {
    match kind {
        // In place: `x` is a fresh linear output, and ReLU's backward needs only its output.
        Activation::Relu => {
            let mut x = x;
            let _ = x.relu_();
            x
        }
        Activation::Gelu => x.gelu("none"),
    }
}

/// A `[B, S]` bool tensor from row-major flags.
pub fn bool_tensor(flags: &[bool], shape: [i64; 2]) -> Tensor {
    let v: Vec<u8> = flags.iter().map(|&f| f as u8).collect();
    Tensor::from_slice(&v).view(shape).to_kind(Kind::Bool)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dropout_rate_scale_and_seed() {
        let x = Tensor::ones([200_000], (Kind::Float, tch::Device::Cpu));
        let d = Dropout::new(0.1, &dropout_rng(3));
        let y = d.apply(&x, true);
        let zeros = y.eq(0.0).sum(Kind::Int64).int64_value(&[]) as f64 / 200_000.0;
        assert!((zeros - 0.1).abs() < 0.005, "{zeros}");
        // Kept units are scaled so the mean is preserved.
        assert!((y.mean(Kind::Float).double_value(&[]) - 1.0).abs() < 0.01);
        assert!(y.max().double_value(&[]) - 1.0 / 0.9 < 1e-6);
        // Same seed, same mask; eval is the identity.
        assert!(Dropout::new(0.1, &dropout_rng(3)).apply(&x, true).equal(&y));
        assert!(!Dropout::new(0.1, &dropout_rng(4)).apply(&x, true).equal(&y));
        assert!(d.apply(&x, false).equal(&x));
    }

    #[test]
    fn sinusoid_matches_hand_values() {
        let t = sinusoidal_table(3, 4);
        let v: Vec<f32> = Vec::try_from(t.flatten(0, -1)).unwrap();
        // pos 1, dims: sin(1), cos(1), sin(1/100), cos(1/100)
        let want = [1f64.sin(), 1f64.cos(), 0.01f64.sin(), 0.01f64.cos()];
        for (a, b) in v[4..8].iter().zip(want) {
            assert!((*a as f64 - b).abs() < 1e-6);
        }
        assert_eq!(&v[0..4], &[0.0, 1.0, 0.0, 1.0]);
    }

    #[test]
    fn attention_padding_is_ignored() {
        let vs = tch::nn::VarStore::new(tch::Device::Cpu);
        tch::manual_seed(0);
        let mha = MultiheadAttention::new(
            vs.root() / "a",
            8,
            2,
            Dropout::new(0.0, &dropout_rng(0)),
            None,
        );
        let q = Tensor::randn([1, 2, 8], (Kind::Float, tch::Device::Cpu));
        let kv = Tensor::randn([1, 3, 8], (Kind::Float, tch::Device::Cpu));
        let pad = bool_tensor(&[false, false, true], [1, 3]);
        let a = mha.forward(&q, &kv, &kv, Some(&pad), false);
        // Changing the padded key must not change the output.
        let kv2 = kv.copy();
        let _ = kv2.narrow(1, 2, 1).fill_(100.0);
        let b = mha.forward(&q, &kv2, &kv2, Some(&pad), false);
        assert!(a.allclose(&b, 1e-6, 1e-6, false));
        // …while changing an unpadded one does.
        let _ = kv2.narrow(1, 0, 1).fill_(3.0);
        let c = mha.forward(&q, &kv2, &kv2, Some(&pad), false);
        assert!(!a.allclose(&c, 1e-3, 1e-3, false));
    }
}
