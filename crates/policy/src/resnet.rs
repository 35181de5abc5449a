//! ResNet18 up to `layer4`, the image backbone of both families, with torchvision's
//! initialisation, in one of two [`Variant`]s:
//! - ACT's: torchvision's `resnet18(norm_layer=FrozenBatchNorm2d)` as LeRobot wraps it
//!   (`IntermediateLayerGetter(..., {"layer4": "feature_map"})`), torchvision's names under
//!   `model.backbone.`. Batch norms are frozen (weight, bias, running mean and variance are
//!   buffers, never trained), as in ACT and LeRobot: from scratch they are the identity up to
//!   1/√(1 + ε).
//! - Diffusion Policy's (LeRobot's `DiffusionRgbEncoder.backbone`): `nn.Sequential` of
//!   torchvision's children without pool and head, so the stem is `0` (conv1) / `1` (bn1) and the
//!   stages `4`–`7`; every batch norm replaced by a trained `GroupNorm(C/16, C)`, as Chi et al.
//!   train from scratch.

use std::collections::HashMap;
use std::path::Path as FsPath;

use tch::nn::{Init, Path};
use tch::Tensor;

use crate::checkpoint::{copy_checked, read_tensors};
use crate::error::PolicyError;

/// Channels of `layer4`'s feature map (torchvision's `fc.in_features`).
pub const CHANNELS: i64 = 512;

/// A bias-free 2-D convolution, kaiming-normal (fan-out, ReLU) initialised as torchvision's ResNet.
#[derive(Debug)]
struct Conv {
    weight: Tensor,
    stride: i64,
    padding: i64,
}

impl Conv {
    fn new(p: Path, cin: i64, cout: i64, k: i64, stride: i64, padding: i64) -> Self {
        let std = (2.0 / (cout * k * k) as f64).sqrt();
        Self {
            weight: p.var(
                "weight",
                &[cout, cin, k, k],
                Init::Randn {
                    mean: 0.0,
                    stdev: std,
                },
            ),
            stride,
            padding,
        }
    }

    fn forward(&self, x: &Tensor) -> Tensor {
        x.conv2d::<Tensor>(
            &self.weight,
            None,
            [self.stride, self.stride],
            [self.padding, self.padding],
            [1, 1],
            1,
        )
    }
}

/// Which backbone: its normalisation layers and its parameter names.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Variant {
    /// ACT's: frozen batch norms, torchvision's names (`conv1`, `bn1`, `layer1`…).
    FrozenBatchNorm,
    /// Diffusion Policy's: trained `GroupNorm(C/16, C)`, `nn.Sequential` names (`0`, `1`, `4`…).
    GroupNorm,
}

impl Variant {
    /// The names of the stem's convolution and norm.
    fn stem(self) -> (&'static str, &'static str) {
        match self {
            Variant::FrozenBatchNorm => ("conv1", "bn1"),
            Variant::GroupNorm => ("0", "1"),
        }
    }

    /// The name of stage `i` (0-based).
    fn stage(self, i: usize) -> String {
        match self {
            Variant::FrozenBatchNorm => format!("layer{}", i + 1),
            // conv1, bn1, relu, maxpool, then layer1…layer4.
            Variant::GroupNorm => (i + 4).to_string(),
        }
    }
}

/// A normalisation layer (ε = 1e-5).
#[derive(Debug)]
enum Norm {
    /// torchvision's `FrozenBatchNorm2d`: four buffers, no trainable parameters.
    Frozen {
        weight: Tensor,
        bias: Tensor,
        running_mean: Tensor,
        running_var: Tensor,
    },
    /// `nn.GroupNorm(C/16, C)`: trained weight (1) and bias (0).
    Group {
        weight: Tensor,
        bias: Tensor,
        groups: i64,
    },
}

impl Norm {
    fn new(p: Path, c: i64, variant: Variant) -> Self {
        match variant {
            Variant::FrozenBatchNorm => {
                let buffer = |name: &str, v: f64| {
                    p.add(
                        name,
                        Tensor::full([c], v, (tch::Kind::Float, p.device())),
                        false,
                    )
                };
                Norm::Frozen {
                    weight: buffer("weight", 1.0),
                    bias: buffer("bias", 0.0),
                    running_mean: buffer("running_mean", 0.0),
                    running_var: buffer("running_var", 1.0),
                }
            }
            Variant::GroupNorm => Norm::Group {
                weight: p.var("weight", &[c], Init::Const(1.0)),
                bias: p.var("bias", &[c], Init::Const(0.0)),
                groups: c / 16,
            },
        }
    }

    fn forward(&self, x: &Tensor) -> Tensor {
        match self {
            Norm::Frozen {
                weight,
                bias,
                running_mean,
                running_var,
            } => {
                let scale = weight * (running_var + 1e-5).rsqrt();
                let shift = bias - running_mean * &scale;
                x * scale.view([1, -1, 1, 1]) + shift.view([1, -1, 1, 1])
            }
            Norm::Group {
                weight,
                bias,
                groups,
            } => x.group_norm(*groups, Some(weight), Some(bias), 1e-5, false),
        }
    }

    /// Its tensors under their state-dict suffixes.
    fn tensors(&self) -> Vec<(&'static str, &Tensor)> {
        match self {
            Norm::Frozen {
                weight,
                bias,
                running_mean,
                running_var,
            } => vec![
                ("weight", weight),
                ("bias", bias),
                ("running_mean", running_mean),
                ("running_var", running_var),
            ],
            Norm::Group { weight, bias, .. } => vec![("weight", weight), ("bias", bias)],
        }
    }
}

/// torchvision's `BasicBlock`: two 3×3 convolutions and a (projected, when the shape changes)
/// shortcut.
#[derive(Debug)]
struct BasicBlock {
    conv1: Conv,
    bn1: Norm,
    conv2: Conv,
    bn2: Norm,
    downsample: Option<(Conv, Norm)>,
}

impl BasicBlock {
    fn new(p: Path, cin: i64, cout: i64, stride: i64, v: Variant) -> Self {
        let downsample = (stride != 1 || cin != cout).then(|| {
            (
                Conv::new(&p / "downsample" / 0, cin, cout, 1, stride, 0),
                Norm::new(&p / "downsample" / 1, cout, v),
            )
        });
        Self {
            conv1: Conv::new(&p / "conv1", cin, cout, 3, stride, 1),
            bn1: Norm::new(&p / "bn1", cout, v),
            conv2: Conv::new(&p / "conv2", cout, cout, 3, 1, 1),
            bn2: Norm::new(&p / "bn2", cout, v),
            downsample,
        }
    }

    fn forward(&self, x: &Tensor) -> Tensor {
        let h = self.bn1.forward(&self.conv1.forward(x)).relu_();
        let h = self.bn2.forward(&self.conv2.forward(&h));
        let shortcut = match &self.downsample {
            Some((conv, bn)) => bn.forward(&conv.forward(x)),
            None => x.shallow_clone(),
        };
        (h + shortcut).relu_()
    }
}

/// The backbone: stem (7×7 stride-2 convolution, max-pool) and four stages of two blocks.
#[derive(Debug)]
pub struct ResNet18 {
    conv1: Conv,
    bn1: Norm,
    layers: Vec<Vec<BasicBlock>>,
    variant: Variant,
    /// State-dict name → tensor, for loading pretrained weights.
    named: Vec<(String, Tensor)>,
}

impl ResNet18 {
    /// ACT's backbone under `p` (LeRobot: `model.backbone`).
    pub fn new(p: Path) -> Self {
        Self::with_variant(p, Variant::FrozenBatchNorm)
    }

    /// The given variant under `p` (Diffusion Policy: `diffusion.rgb_encoder.backbone`).
    pub fn with_variant(p: Path, variant: Variant) -> Self {
        let widths = [64, 128, 256, 512];
        let mut cin = 64;
        let layers = widths
            .iter()
            .enumerate()
            .map(|(i, &w)| {
                let stride = if i == 0 { 1 } else { 2 };
                let lp = &p / variant.stage(i);
                let blocks = vec![
                    BasicBlock::new(&lp / 0, cin, w, stride, variant),
                    BasicBlock::new(&lp / 1, w, w, 1, variant),
                ];
                cin = w;
                blocks
            })
            .collect();
        let (conv, norm) = variant.stem();
        let mut net = Self {
            conv1: Conv::new(&p / conv, 3, 64, 7, 2, 3),
            bn1: Norm::new(&p / norm, 64, variant),
            layers,
            variant,
            named: Vec::new(),
        };
        net.named = net.tensors();
        net
    }

    fn tensors(&self) -> Vec<(String, Tensor)> {
        let mut out = Vec::new();
        let mut bn = |prefix: &str, b: &Norm| {
            for (n, t) in b.tensors() {
                out.push((format!("{prefix}.{n}"), t.shallow_clone()));
            }
        };
        let (conv, norm) = self.variant.stem();
        let mut convs = vec![(format!("{conv}.weight"), self.conv1.weight.shallow_clone())];
        bn(norm, &self.bn1);
        for (i, layer) in self.layers.iter().enumerate() {
            for (j, block) in layer.iter().enumerate() {
                let pre = format!("{}.{j}", self.variant.stage(i));
                convs.push((
                    format!("{pre}.conv1.weight"),
                    block.conv1.weight.shallow_clone(),
                ));
                convs.push((
                    format!("{pre}.conv2.weight"),
                    block.conv2.weight.shallow_clone(),
                ));
                bn(&format!("{pre}.bn1"), &block.bn1);
                bn(&format!("{pre}.bn2"), &block.bn2);
                if let Some((c, b)) = &block.downsample {
                    convs.push((
                        format!("{pre}.downsample.0.weight"),
                        c.weight.shallow_clone(),
                    ));
                    bn(&format!("{pre}.downsample.1"), b);
                }
            }
        }
        out.extend(convs);
        out.sort_by(|a, b| a.0.cmp(&b.0));
        out
    }

    /// `[B, 3, H, W]` normalised images → `[B, 512, h, w]` with h = ⌈H/32⌉, w = ⌈W/32⌉ (for
    /// the usual sizes; [`feature_size`] is exact).
    pub fn forward(&self, x: &Tensor) -> Tensor {
        let mut x = self.bn1.forward(&self.conv1.forward(x)).relu_().max_pool2d(
            [3, 3],
            [2, 2],
            [1, 1],
            [1, 1],
            false,
        );
        for block in self.layers.iter().flatten() {
            x = block.forward(&x);
        }
        x
    }

    /// The tensors under their state-dict names (ACT's: torchvision's, `conv1.weight`,
    /// `layer1.0.bn1.running_mean`, …).
    pub fn named_tensors(&self) -> &[(String, Tensor)] {
        &self.named
    }

    /// Copies weights from a safetensors file of a torchvision `resnet18` state dict (names as
    /// `resnet18().state_dict()`, optionally under `model.backbone.` or `backbone.`; `fc.*` and
    /// `num_batches_tracked` are ignored). Every backbone tensor must be there with its shape.
    pub fn load_torchvision(&self, path: &FsPath) -> Result<(), PolicyError> {
        let file: HashMap<String, Tensor> = read_tensors(path)?;
        let _g = tch::no_grad_guard();
        for (name, t) in &self.named {
            let found = ["", "model.backbone.", "backbone."]
                .iter()
                .find_map(|pre| file.get(&format!("{pre}{name}")));
            copy_checked(path, name, t, found, "expected a torchvision resnet18 weight (state-dict names, e.g. `conv1.weight`, `layer1.0.bn1.running_mean`), not found")?;
        }
        Ok(())
    }
}

/// The feature map's (h, w) for an `H × W` input: five halvings of ⌊(x − 1)/2⌋ + 1 (stem
/// convolution, max-pool, and the first blocks of layers 2–4).
pub fn feature_size(height: usize, width: usize) -> (usize, usize) {
    let half = |x: usize| (0..5).fold(x, |v, _| (v.max(1) - 1) / 2 + 1);
    (half(height), half(width))
}

/// LeRobot's `ACTSinusoidalPositionEmbedding2d(dim / 2)` for an `h × w` feature map, as
/// `[h·w, dim]` tokens (row-major pixels): channels are [y-embedding, x-embedding], each
/// interleaving sin and cos, positions 1..=h scaled to (0, 2π].
pub fn sinusoidal_2d(h: usize, w: usize, dim: usize) -> Tensor {
    let half = (dim / 2) as i64;
    let opts = tch::kind::FLOAT_CPU;
    let not_mask = Tensor::ones([1, h as i64, w as i64], opts);
    let two_pi = 2.0 * std::f64::consts::PI;
    let y = not_mask.cumsum(1, tch::Kind::Float);
    let x = not_mask.cumsum(2, tch::Kind::Float);
    let y = &y / (y.narrow(1, h as i64 - 1, 1) + 1e-6) * two_pi;
    let x = &x / (x.narrow(2, w as i64 - 1, 1) + 1e-6) * two_pi;
    let idx = Tensor::arange(half, opts).floor_divide_scalar(2);
    let inv_freq = Tensor::pow_scalar(10000f64, &(idx * 2.0 / half as f64));
    let embed = |r: Tensor| {
        let r = r.unsqueeze(-1) / &inv_freq;
        let sin = r.slice(3, 0, None, 2).sin();
        let cos = r.slice(3, 1, None, 2).cos();
        Tensor::stack(&[sin, cos], -1).flatten(3, -1)
    };
    // (1, h, w, dim) → (h·w, dim)
    Tensor::cat(&[embed(y), embed(x)], 3).view([(h * w) as i64, 2 * half])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn feature_sizes_match_the_convolution_arithmetic() {
        // torchvision resnet18: 224 → 7, 480×640 → 15×20, 96×128 → 3×4, 64×96 → 2×3.
        assert_eq!(feature_size(224, 224), (7, 7));
        assert_eq!(feature_size(480, 640), (15, 20));
        assert_eq!(feature_size(96, 128), (3, 4));
        assert_eq!(feature_size(64, 96), (2, 3));
        let vs = tch::nn::VarStore::new(tch::Device::Cpu);
        let net = ResNet18::new(vs.root());
        let _g = tch::no_grad_guard();
        let out = net.forward(&Tensor::zeros([1, 3, 50, 70], tch::kind::FLOAT_CPU));
        let (h, w) = feature_size(50, 70);
        assert_eq!(out.size(), vec![1, CHANNELS, h as i64, w as i64]);
    }

    #[test]
    fn torchvision_names_and_sizes() {
        let vs = tch::nn::VarStore::new(tch::Device::Cpu);
        let net = ResNet18::new(vs.root());
        // torchvision's state dict without `fc`: 100 entries, 11 186 112 values (buffers included).
        assert_eq!(net.named_tensors().len(), 100);
        let n: i64 = net
            .named_tensors()
            .iter()
            .map(|(_, t)| t.numel() as i64)
            .sum();
        assert_eq!(n, 11_186_112);
        assert_eq!(
            vs.trainable_variables().len(),
            20,
            "only the convolutions train"
        );
    }

    #[test]
    fn position_table_by_hand() {
        // h = 1, w = 2, dim = 4 → half = 2, inverse frequencies [1, 1]:
        // y = 2π/(1+1e-6); x ∈ {π, 2π}/(1 + 0.5e-6)·… channels [sin y, cos y, sin x, cos x].
        let t = sinusoidal_2d(1, 2, 4);
        let v = Vec::<f32>::try_from(t.flatten(0, -1)).unwrap();
        let two_pi = 2.0 * std::f64::consts::PI;
        let y = 1.0 / (1.0 + 1e-6) * two_pi;
        let x = [1.0 / (2.0 + 1e-6) * two_pi, 2.0 / (2.0 + 1e-6) * two_pi];
        let want = [
            y.sin(),
            y.cos(),
            x[0].sin(),
            x[0].cos(),
            y.sin(),
            y.cos(),
            x[1].sin(),
            x[1].cos(),
        ];
        for (a, b) in v.iter().zip(want) {
            assert!((*a as f64 - b).abs() < 1e-5, "{v:?}");
        }
    }
}
