//! Chi et al.'s ConditionalUnet1D as LeRobot writes it (`DiffusionConditionalUnet1d`), with
//! LeRobot's parameter names under the path it is built at (`diffusion.unet.…`): the diffusion
//! step's sinusoidal embedding → MLP, FiLM residual blocks (Conv1d → GroupNorm → Mish, scale and
//! bias from the condition), a down path with stride-2 convolutions, two middle blocks, an up path
//! with transposed convolutions over the concatenated skips, and a final block + 1×1 convolution.
//! Initialisation is PyTorch's default (U(±1/√fan_in) for weights and biases, GroupNorm 1 / 0).

use tch::nn::{Init, Path};
use tch::{Kind, Tensor};

use crate::nn::{torch_default, Linear};

/// `nn.Conv1d` / `nn.ConvTranspose1d` weights and bias.
#[derive(Debug)]
struct Conv1d {
    weight: Tensor,
    bias: Tensor,
    stride: i64,
    padding: i64,
    transposed: bool,
}

impl Conv1d {
    fn new(p: Path, cin: i64, cout: i64, k: i64, stride: i64, padding: i64) -> Self {
        let fan_in = cin * k;
        Self {
            weight: p.var("weight", &[cout, cin, k], torch_default(fan_in)),
            bias: p.var("bias", &[cout], torch_default(fan_in)),
            stride,
            padding,
            transposed: false,
        }
    }

    /// `ConvTranspose1d(c, c, 4, 2, 1)`: weight `[in, out, k]`; PyTorch's fan-in is `out·k`.
    fn transposed(p: Path, c: i64) -> Self {
        let fan_in = c * 4;
        Self {
            weight: p.var("weight", &[c, c, 4], torch_default(fan_in)),
            bias: p.var("bias", &[c], torch_default(fan_in)),
            stride: 2,
            padding: 1,
            transposed: true,
        }
    }

    fn forward(&self, x: &Tensor) -> Tensor {
        if self.transposed {
            x.conv_transpose1d(
                &self.weight,
                Some(&self.bias),
                [self.stride],
                [self.padding],
                [0],
                1,
                [1],
            )
        } else {
            x.conv1d(
                &self.weight,
                Some(&self.bias),
                [self.stride],
                [self.padding],
                [1],
                1,
            )
        }
    }
}

/// `DiffusionConv1dBlock`: `block.0` Conv1d (same padding) → `block.1` GroupNorm → Mish.
#[derive(Debug)]
struct ConvBlock {
    conv: Conv1d,
    norm_weight: Tensor,
    norm_bias: Tensor,
    groups: i64,
}

impl ConvBlock {
    fn new(p: Path, cin: i64, cout: i64, k: i64, groups: i64) -> Self {
        let b = &p / "block";
        let norm = &b / 1;
        Self {
            conv: Conv1d::new(&b / 0, cin, cout, k, 1, k / 2),
            norm_weight: norm.var("weight", &[cout], Init::Const(1.0)),
            norm_bias: norm.var("bias", &[cout], Init::Const(0.0)),
            groups,
        }
    }

    fn forward(&self, x: &Tensor) -> Tensor {
        self.conv
            .forward(x)
            .group_norm(
                self.groups,
                Some(&self.norm_weight),
                Some(&self.norm_bias),
                1e-5,
                false,
            )
            .mish()
    }
}

/// `DiffusionConditionalResidualBlock1d`: `conv1`, FiLM from `cond_encoder.1` (after a Mish),
/// `conv2`, and `residual_conv` (1×1) when the widths differ.
#[derive(Debug)]
struct ResBlock {
    conv1: ConvBlock,
    cond: Linear,
    conv2: ConvBlock,
    residual: Option<Conv1d>,
    out: i64,
    film_scale: bool,
}

impl ResBlock {
    fn new(p: Path, cin: i64, cout: i64, c: &UnetShape) -> Self {
        let cond_channels = if c.film_scale { 2 * cout } else { cout };
        Self {
            conv1: ConvBlock::new(&p / "conv1", cin, cout, c.kernel, c.groups),
            cond: Linear::new(&p / "cond_encoder" / 1, c.cond_dim, cond_channels),
            conv2: ConvBlock::new(&p / "conv2", cout, cout, c.kernel, c.groups),
            residual: (cin != cout).then(|| Conv1d::new(&p / "residual_conv", cin, cout, 1, 1, 0)),
            out: cout,
            film_scale: c.film_scale,
        }
    }

    /// `x` `[B, C_in, T]`, `cond` `[B, cond_dim]` → `[B, C_out, T]`.
    fn forward(&self, x: &Tensor, cond: &Tensor) -> Tensor {
        let h = self.conv1.forward(x);
        let film = self.cond.forward(&cond.mish()).unsqueeze(-1);
        let h = if self.film_scale {
            &h * film.narrow(1, 0, self.out) + film.narrow(1, self.out, self.out)
        } else {
            &h + film
        };
        let h = self.conv2.forward(&h);
        match &self.residual {
            Some(r) => h + r.forward(x),
            None => h + x,
        }
    }
}

/// What every block needs to know.
struct UnetShape {
    cond_dim: i64,
    kernel: i64,
    groups: i64,
    film_scale: bool,
}

/// The network's sizes.
#[derive(Debug, Clone, PartialEq)]
pub struct UnetConfig {
    /// Action width A (input and output channels).
    pub action_dim: usize,
    /// Global condition width (the observation features).
    pub global_cond_dim: usize,
    /// Channels per level (LeRobot: 512, 1024, 2048).
    pub down_dims: Vec<usize>,
    /// Convolution kernel (LeRobot: 5).
    pub kernel_size: usize,
    /// GroupNorm groups of the residual blocks (LeRobot: 8; the final block always uses 8).
    pub n_groups: usize,
    /// Width of the diffusion-step embedding (LeRobot: 128).
    pub step_embed_dim: usize,
    /// FiLM modulates scale as well as bias (LeRobot's default: true).
    pub film_scale: bool,
}

/// A down or up level: two residual blocks and the resampling convolution (none on the last
/// down level).
#[derive(Debug)]
struct Level {
    res1: ResBlock,
    res2: ResBlock,
    resample: Option<Conv1d>,
}

/// ConditionalUnet1D.
#[derive(Debug)]
pub struct Unet {
    step_mlp: (Linear, Linear),
    step_embed_dim: usize,
    down: Vec<Level>,
    mid: Vec<ResBlock>,
    up: Vec<Level>,
    final_block: ConvBlock,
    final_conv: Conv1d,
}

impl Unet {
    /// Builds the network under `p` (LeRobot: `diffusion.unet`).
    pub fn new(p: Path, c: &UnetConfig) -> Self {
        let d = c.step_embed_dim as i64;
        let shape = UnetShape {
            cond_dim: d + c.global_cond_dim as i64,
            kernel: c.kernel_size as i64,
            groups: c.n_groups as i64,
            film_scale: c.film_scale,
        };
        let enc = &p / "diffusion_step_encoder";
        let step_mlp = (
            Linear::new(&enc / 1, d, 4 * d),
            Linear::new(&enc / 3, 4 * d, d),
        );
        let dims: Vec<i64> = c.down_dims.iter().map(|&v| v as i64).collect();
        let mut in_out = vec![(c.action_dim as i64, dims[0])];
        in_out.extend(dims.windows(2).map(|w| (w[0], w[1])));
        let down = in_out
            .iter()
            .enumerate()
            .map(|(i, &(cin, cout))| {
                let q = &p / "down_modules" / i;
                Level {
                    res1: ResBlock::new(&q / 0, cin, cout, &shape),
                    res2: ResBlock::new(&q / 1, cout, cout, &shape),
                    resample: (i + 1 < in_out.len())
                        .then(|| Conv1d::new(&q / 2, cout, cout, 3, 2, 1)),
                }
            })
            .collect();
        let last = *dims.last().unwrap_or(&1);
        let mid = (0..2)
            .map(|i| ResBlock::new(&p / "mid_modules" / i, last, last, &shape))
            .collect();
        let up = in_out[1..]
            .iter()
            .rev()
            .enumerate()
            .map(|(i, &(cout, cin))| {
                let q = &p / "up_modules" / i;
                Level {
                    res1: ResBlock::new(&q / 0, 2 * cin, cout, &shape),
                    res2: ResBlock::new(&q / 1, cout, cout, &shape),
                    resample: Some(Conv1d::transposed(&q / 2, cout)),
                }
            })
            .collect();
        let fc = &p / "final_conv";
        Self {
            step_mlp,
            step_embed_dim: c.step_embed_dim,
            down,
            mid,
            up,
            final_block: ConvBlock::new(&fc / 0, dims[0], dims[0], c.kernel_size as i64, 8),
            final_conv: Conv1d::new(&fc / 1, dims[0], c.action_dim as i64, 1, 1, 0),
        }
    }

    /// Where its weights live.
    pub fn device(&self) -> tch::Device {
        self.final_conv.weight.device()
    }

    /// The noise prediction for noisy chunks `x` `[B, T, A]` at diffusion timesteps `t` `[B]`
    /// (int64 or float) with observation features `global_cond` `[B, G]` → `[B, T, A]`.
    pub fn forward(&self, x: &Tensor, t: &Tensor, global_cond: &Tensor) -> Tensor {
        let emb = step_embedding(t, self.step_embed_dim);
        let emb = self
            .step_mlp
            .1
            .forward(&self.step_mlp.0.forward(&emb).mish());
        let cond = Tensor::cat(&[emb, global_cond.to_kind(Kind::Float)], -1);
        let mut h = x.transpose(1, 2);
        let mut skips = Vec::with_capacity(self.down.len());
        for l in &self.down {
            h = l.res2.forward(&l.res1.forward(&h, &cond), &cond);
            skips.push(h.shallow_clone());
            if let Some(r) = &l.resample {
                h = r.forward(&h);
            }
        }
        for m in &self.mid {
            h = m.forward(&h, &cond);
        }
        for l in &self.up {
            // The first level's skip is never used (as in Chi's and LeRobot's code).
            let skip = skips.pop().expect("one skip per down level");
            h = Tensor::cat(&[h, skip], 1);
            h = l.res2.forward(&l.res1.forward(&h, &cond), &cond);
            if let Some(r) = &l.resample {
                h = r.forward(&h);
            }
        }
        let h = self.final_conv.forward(&self.final_block.forward(&h));
        h.transpose(1, 2)
    }
}

/// `DiffusionSinusoidalPosEmb(dim)`: [sin(t·f_k), cos(t·f_k)], f_k = exp(−ln(10⁴)·k/(dim/2 − 1)).
pub fn step_embedding(t: &Tensor, dim: usize) -> Tensor {
    let half = (dim / 2) as i64;
    let scale = (10000f64).ln() / (half - 1).max(1) as f64;
    let freq = (Tensor::arange(half, (Kind::Float, t.device())) * -scale).exp();
    let arg = t.to_kind(Kind::Float).unsqueeze(-1) * freq.unsqueeze(0);
    Tensor::cat(&[arg.sin(), arg.cos()], -1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::nn::VarStore;
    use tch::Device;

    fn tiny() -> UnetConfig {
        UnetConfig {
            action_dim: 3,
            global_cond_dim: 5,
            down_dims: vec![8, 16],
            kernel_size: 3,
            n_groups: 4,
            step_embed_dim: 8,
            film_scale: true,
        }
    }

    #[test]
    fn lerobots_parameter_names_and_shapes() {
        let vs = VarStore::new(Device::Cpu);
        let _u = Unet::new(vs.root() / "diffusion" / "unet", &tiny());
        let vars = vs.variables();
        let shape = |n: &str| {
            vars.get(&format!("diffusion.unet.{n}"))
                .unwrap_or_else(|| panic!("no {n}"))
                .size()
        };
        assert_eq!(shape("diffusion_step_encoder.1.weight"), vec![32, 8]);
        assert_eq!(shape("diffusion_step_encoder.3.weight"), vec![8, 32]);
        assert_eq!(
            shape("down_modules.0.0.conv1.block.0.weight"),
            vec![8, 3, 3]
        );
        assert_eq!(shape("down_modules.0.0.conv1.block.1.weight"), vec![8]);
        // FiLM scale and bias: 2 × 8 from the condition (8 step + 5 observation).
        assert_eq!(
            shape("down_modules.0.0.cond_encoder.1.weight"),
            vec![16, 13]
        );
        assert_eq!(
            shape("down_modules.0.0.residual_conv.weight"),
            vec![8, 3, 1]
        );
        assert_eq!(shape("down_modules.0.2.weight"), vec![8, 8, 3]);
        assert!(!vars.contains_key("diffusion.unet.down_modules.1.2.weight"));
        assert!(!vars.contains_key("diffusion.unet.down_modules.0.1.residual_conv.weight"));
        assert_eq!(shape("mid_modules.1.conv2.block.0.weight"), vec![16, 16, 3]);
        assert_eq!(shape("up_modules.0.0.conv1.block.0.weight"), vec![8, 32, 3]);
        assert_eq!(shape("up_modules.0.0.residual_conv.weight"), vec![8, 32, 1]);
        assert_eq!(shape("up_modules.0.2.weight"), vec![8, 8, 4]);
        assert_eq!(shape("final_conv.0.block.0.weight"), vec![8, 8, 3]);
        assert_eq!(shape("final_conv.1.weight"), vec![3, 8, 1]);
        // By hand: step MLP 4; down 0: 12 + 10 + 2; down 1: 12 + 10; mid 2 × 10; up 0: 12 + 10 + 2;
        // final 4 + 2 → 100 tensors.
        assert_eq!(vars.len(), 100, "{:?}", {
            let mut k: Vec<_> = vars.keys().collect();
            k.sort();
            k
        });
    }

    #[test]
    fn forward_shapes_and_step_embedding_by_hand() {
        let vs = VarStore::new(Device::Cpu);
        let u = Unet::new(vs.root() / "diffusion" / "unet", &tiny());
        let x = Tensor::randn([2, 8, 3], (Kind::Float, Device::Cpu));
        let t = Tensor::from_slice(&[3i64, 70]);
        let g = Tensor::randn([2, 5], (Kind::Float, Device::Cpu));
        let y = u.forward(&x, &t, &g);
        assert_eq!(y.size(), vec![2, 8, 3]);
        assert!(y.isfinite().all().int64_value(&[]) == 1);
        // dim 4: half 2, f = [1, e^{−ln 1e4}] = [1, 1e-4].
        let e = step_embedding(&Tensor::from_slice(&[2.0f32]), 4);
        let v: Vec<f32> = Vec::try_from(e.flatten(0, -1)).unwrap();
        let want = [2f32.sin(), (2e-4f32).sin(), 2f32.cos(), (2e-4f32).cos()];
        for (a, b) in v.iter().zip(want) {
            assert!((a - b).abs() < 1e-6, "{v:?}");
        }
    }
}
