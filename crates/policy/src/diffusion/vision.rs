//! Diffusion Policy's camera encoder as LeRobot writes it (`DiffusionRgbEncoder`, names under
//! `diffusion.rgb_encoder.`): an optional crop (random while training, centred otherwise), a
//! ResNet18 with GroupNorm ([`Variant::GroupNorm`]), a spatial soft-argmax over `num_kp` learned
//! keypoint maps (`pool`), then `Linear(2·num_kp, 2·num_kp)` → ReLU (`out`). One encoder serves
//! every camera (LeRobot's default, `use_separate_rgb_encoder_per_camera = False`).

use tch::nn::Path;
use tch::{Kind, Tensor};

use crate::nn::{torch_default, Linear};
use crate::resnet::{feature_size, ResNet18, Variant, CHANNELS};

/// Where a crop is cut from the image.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Crop {
    /// torchvision's `CenterCrop` (evaluation, labelling, validation).
    Centre,
    /// Rows from `top`, columns from `left` (one `RandomCrop` draw, for the whole batch as
    /// torchvision does on a batched tensor).
    At {
        /// First row.
        top: usize,
        /// First column.
        left: usize,
    },
}

/// torchvision's `CenterCrop` offset: `int(round((size − crop) / 2))`, Python's round (halves to
/// even), so 2.5 gives 2.
pub fn centre_offset(size: usize, crop: usize) -> usize {
    ((size - crop) as f64 / 2.0).round_ties_even() as usize
}

/// The image encoder: `[B, 3, H, W]` normalised images → `[B, 2·num_kp]` features.
#[derive(Debug)]
pub struct RgbEncoder {
    backbone: ResNet18,
    /// `pool.nets`: the 1×1 convolution to the keypoint maps.
    kp_weight: Tensor,
    kp_bias: Tensor,
    /// `pool.pos_grid` `[h·w, 2]`: each feature pixel's (x, y) in [−1, 1] (a buffer, saved).
    pos_grid: Tensor,
    out: Linear,
    num_kp: i64,
    /// The image's (rows, columns), and the crop's when there is one.
    image: (usize, usize),
    crop: Option<(usize, usize)>,
}

impl RgbEncoder {
    /// Builds it under `p` (`diffusion.rgb_encoder`) for `image` = (H, W) inputs, cropped to
    /// `crop` (rows, columns; at most the image) when given.
    pub fn new(
        p: Path,
        image: (usize, usize),
        crop: Option<(usize, usize)>,
        num_kp: usize,
    ) -> Self {
        let (h, w) = crop.unwrap_or(image);
        let (fh, fw) = feature_size(h, w);
        let pool = &p / "pool";
        let nets = &pool / "nets";
        let kp = num_kp as i64;
        // np.linspace(−1, 1, n) in f64, then f32, as LeRobot's buffer (a single point is −1).
        let line = |n: usize| -> Vec<f64> {
            (0..n)
                .map(|i| match n {
                    1 => -1.0,
                    _ => -1.0 + 2.0 * i as f64 / (n - 1) as f64,
                })
                .collect()
        };
        let (xs, ys) = (line(fw), line(fh));
        let grid: Vec<f32> = ys
            .iter()
            .flat_map(|&y| xs.iter().flat_map(move |&x| [x as f32, y as f32]))
            .collect();
        let grid = Tensor::from_slice(&grid)
            .view([(fh * fw) as i64, 2])
            .to_device(p.device());
        Self {
            backbone: ResNet18::with_variant(&p / "backbone", Variant::GroupNorm),
            kp_weight: nets.var("weight", &[kp, CHANNELS, 1, 1], torch_default(CHANNELS)),
            kp_bias: nets.var("bias", &[kp], torch_default(CHANNELS)),
            pos_grid: pool.add("pos_grid", grid, false),
            out: Linear::new(&p / "out", 2 * kp, 2 * kp),
            num_kp: kp,
            image,
            crop,
        }
    }

    /// Features per image: `2·num_kp`.
    pub fn feature_dim(&self) -> usize {
        2 * self.num_kp as usize
    }

    /// The crop's (rows, columns), when the encoder crops.
    pub fn crop(&self) -> Option<(usize, usize)> {
        self.crop
    }

    /// The image's (rows, columns).
    pub fn image(&self) -> (usize, usize) {
        self.image
    }

    /// `[B, 3, H, W]` → `[B, 2·num_kp]`: crop, backbone, keypoints (x, y per map), linear, ReLU.
    pub fn forward(&self, x: &Tensor, crop: Crop) -> Tensor {
        let x = match self.crop {
            Some((ch, cw)) => {
                let (top, left) = match crop {
                    Crop::Centre => (
                        centre_offset(self.image.0, ch),
                        centre_offset(self.image.1, cw),
                    ),
                    Crop::At { top, left } => (top, left),
                };
                x.narrow(2, top as i64, ch as i64)
                    .narrow(3, left as i64, cw as i64)
            }
            None => x.shallow_clone(),
        };
        let f = self.backbone.forward(&x).conv2d(
            &self.kp_weight,
            Some(&self.kp_bias),
            [1, 1],
            [0, 0],
            [1, 1],
            1,
        );
        let b = f.size()[0];
        // [B, K, h, w] → [B·K, h·w] → softmax → expected (x, y) → [B, 2K].
        let attention = f.view([b * self.num_kp, -1]).softmax(-1, Kind::Float);
        let keypoints = attention.matmul(&self.pos_grid).view([b, 2 * self.num_kp]);
        self.out.forward(&keypoints).relu()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn centre_offsets_round_halves_to_even_as_python() {
        assert_eq!(centre_offset(75, 70), 2); // round(2.5) = 2
        assert_eq!(centre_offset(52, 45), 4); // round(3.5) = 4
        assert_eq!(centre_offset(10, 10), 0);
        assert_eq!(centre_offset(11, 8), 2); // round(1.5) = 2
    }

    #[test]
    fn keypoints_are_the_soft_argmax_of_each_map() {
        let vs = tch::nn::VarStore::new(tch::Device::Cpu);
        // 64×96 → a 2×3 feature map: grid x ∈ {−1, 0, 1}, y ∈ {−1, 1}.
        let enc = RgbEncoder::new(vs.root(), (64, 96), None, 4);
        let g = Vec::<f32>::try_from(enc.pos_grid.flatten(0, -1)).unwrap();
        assert_eq!(g, [-1., -1., 0., -1., 1., -1., -1., 1., 0., 1., 1., 1.]);
        let one = RgbEncoder::new(vs.root() / "one", (32, 32), None, 4);
        // 32×32 → 1×1: np.linspace(−1, 1, 1) = [−1].
        assert_eq!(
            Vec::<f32>::try_from(one.pos_grid.flatten(0, -1)).unwrap(),
            [-1., -1.]
        );
        let _g = tch::no_grad_guard();
        let out = enc.forward(
            &Tensor::randn([2, 3, 64, 96], tch::kind::FLOAT_CPU),
            Crop::Centre,
        );
        assert_eq!(out.size(), [2, 8]);
        assert!(out.min().double_value(&[]) >= 0.0, "after a ReLU");
    }

    #[test]
    fn a_crop_at_an_offset_sees_only_that_window() {
        let vs = tch::nn::VarStore::new(tch::Device::Cpu);
        let enc = RgbEncoder::new(vs.root(), (40, 50), Some((32, 40)), 4);
        // The same weights, for images already cut to 32×40.
        let mut plain_vs = tch::nn::VarStore::new(tch::Device::Cpu);
        let uncropped = RgbEncoder::new(plain_vs.root(), (32, 40), None, 4);
        plain_vs.copy(&vs).unwrap();
        let _g = tch::no_grad_guard();
        let x = Tensor::randn([1, 3, 40, 50], tch::kind::FLOAT_CPU);
        let values = |t: Tensor| Vec::<f32>::try_from(t.flatten(0, -1)).unwrap();
        let at = enc.forward(&x, Crop::At { top: 3, left: 7 });
        let window = uncropped.forward(&x.narrow(2, 3, 32).narrow(3, 7, 40), Crop::Centre);
        assert_eq!(values(at), values(window));
        // The centre crop: rows from 4, columns from 5.
        let centre = enc.forward(&x, Crop::Centre);
        let window = uncropped.forward(&x.narrow(2, 4, 32).narrow(3, 5, 40), Crop::Centre);
        assert_eq!(values(centre), values(window));
    }
}
