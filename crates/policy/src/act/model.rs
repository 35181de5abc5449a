//! ACT — Action Chunking with Transformers (Zhao et al., RSS 2023), as LeRobot implements it
//! (`lerobot/policies/act/modeling_act.py`, lerobot 0.4.4): the same modules, parameter names,
//! initialisation and post-norm layers, so a LeRobot ACT `model.safetensors` of the same
//! configuration loads (`fixtures/act_lerobot`, `fixtures/act_lerobot_image`, checked by the
//! parity tests). Inputs: the robot state, optionally the environment state, optionally cameras
//! through a ResNet18 backbone (one token per feature-map pixel).
//!
//! ```text
//!  training only:  [CLS, state, a_1..a_K] → CVAE encoder → CLS → (μ, 2 log σ) → z = μ + σ·ε
//!  always:         [proj(z), proj(state), proj(env_state), proj(ResNet18(image)) per pixel]
//!                  + learned 1-D pos / fixed 2-D sinusoidal pos → encoder → memory
//!                  K zero queries + learned pos → decoder (self-attn, cross-attn on memory) → head → â_1..â_K
//! ```
//! At inference z is 0 (LeRobot) or drawn from the prior N(0, I) (DemoSpeedup's proxy samples).

use tch::nn::Path;
use tch::{Device, Kind, Tensor};

use super::config::{ActConfig, ActSpec, Activation};
use crate::error::PolicyError;
use crate::nn::{
    activation, dropout_rng, embedding, sinusoidal_table, torch_default, xavier, Dropout,
    LayerNorm, Linear, MultiheadAttention,
};
use crate::resnet::{self, ResNet18};

/// One post-norm encoder layer (LeRobot's `ACTEncoderLayer`, `pre_norm = False`).
#[derive(Debug)]
struct EncoderLayer {
    self_attn: MultiheadAttention,
    linear1: Linear,
    linear2: Linear,
    norm1: LayerNorm,
    norm2: LayerNorm,
    dropout: Dropout,
    act: Activation,
}

/// Feed-forward weights: ACT re-initialises the encoder's and decoder's matrices with xavier, the
/// CVAE encoder keeps PyTorch's defaults.
fn ff(p: &Path, d: i64, f: i64, xav: bool) -> (Linear, Linear) {
    if xav {
        (
            Linear::with_init(p / "linear1", d, f, xavier(f, d)),
            Linear::with_init(p / "linear2", f, d, xavier(d, f)),
        )
    } else {
        (
            Linear::new(p / "linear1", d, f),
            Linear::new(p / "linear2", f, d),
        )
    }
}

fn attn(p: Path, c: &ActConfig, xav: bool, rng: &DropRng) -> MultiheadAttention {
    let d = c.dim_model as i64;
    MultiheadAttention::new(
        p,
        d,
        c.n_heads as i64,
        Dropout::new(c.dropout, rng),
        xav.then(|| xavier(d, d)),
    )
}

type DropRng = std::sync::Arc<std::sync::Mutex<rand_chacha::ChaCha8Rng>>;

impl EncoderLayer {
    fn new(p: Path, c: &ActConfig, xav: bool, rng: &DropRng) -> Self {
        let (d, f) = (c.dim_model as i64, c.dim_feedforward as i64);
        let (linear1, linear2) = ff(&p, d, f, xav);
        Self {
            self_attn: attn(&p / "self_attn", c, xav, rng),
            linear1,
            linear2,
            norm1: LayerNorm::new(&p / "norm1", d),
            norm2: LayerNorm::new(&p / "norm2", d),
            dropout: Dropout::new(c.dropout, rng),
            act: c.feedforward_activation,
        }
    }

    fn forward(&self, x: &Tensor, pos: &Tensor, pad: Option<&Tensor>, train: bool) -> Tensor {
        let qk = x + pos;
        let a = self.self_attn.forward(&qk, &qk, x, pad, train);
        let x = self.norm1.forward(&(x + self.dropout.apply(&a, train)));
        let h = self
            .dropout
            .apply(&activation(self.linear1.forward(&x), self.act), train);
        let f = self.linear2.forward(&h);
        self.norm2.forward(&(&x + self.dropout.apply(&f, train)))
    }
}

/// One post-norm decoder layer (LeRobot's `ACTDecoderLayer`).
#[derive(Debug)]
struct DecoderLayer {
    self_attn: MultiheadAttention,
    multihead_attn: MultiheadAttention,
    linear1: Linear,
    linear2: Linear,
    norm1: LayerNorm,
    norm2: LayerNorm,
    norm3: LayerNorm,
    dropout: Dropout,
    act: Activation,
}

impl DecoderLayer {
    fn new(p: Path, c: &ActConfig, rng: &DropRng) -> Self {
        let (d, f) = (c.dim_model as i64, c.dim_feedforward as i64);
        let (linear1, linear2) = ff(&p, d, f, true);
        Self {
            self_attn: attn(&p / "self_attn", c, true, rng),
            multihead_attn: attn(&p / "multihead_attn", c, true, rng),
            linear1,
            linear2,
            norm1: LayerNorm::new(&p / "norm1", d),
            norm2: LayerNorm::new(&p / "norm2", d),
            norm3: LayerNorm::new(&p / "norm3", d),
            dropout: Dropout::new(c.dropout, rng),
            act: c.feedforward_activation,
        }
    }

    fn forward(
        &self,
        x: &Tensor,
        mem: &Tensor,
        pos: &Tensor,
        mem_pos: &Tensor,
        train: bool,
    ) -> Tensor {
        let qk = x + pos;
        let a = self.self_attn.forward(&qk, &qk, x, None, train);
        let x = self.norm1.forward(&(x + self.dropout.apply(&a, train)));
        let a = self
            .multihead_attn
            .forward(&(&x + pos), &(mem + mem_pos), mem, None, train);
        let x = self.norm2.forward(&(&x + self.dropout.apply(&a, train)));
        let h = self
            .dropout
            .apply(&activation(self.linear1.forward(&x), self.act), train);
        let f = self.linear2.forward(&h);
        self.norm3.forward(&(&x + self.dropout.apply(&f, train)))
    }
}

/// The CVAE encoder q(z | state, action chunk).
#[derive(Debug)]
struct VaeEncoder {
    cls_embed: Tensor,
    robot_state_input_proj: Linear,
    action_input_proj: Linear,
    latent_output_proj: Linear,
    layers: Vec<EncoderLayer>,
    /// `[1, K + 2, D]` fixed sinusoidal positions (a buffer in LeRobot's state dict).
    pos_enc: Tensor,
}

/// The network.
#[derive(Debug)]
pub struct Act {
    config: ActConfig,
    spec: ActSpec,
    vae: Option<VaeEncoder>,
    encoder: Vec<EncoderLayer>,
    decoder: Vec<DecoderLayer>,
    decoder_norm: LayerNorm,
    encoder_robot_state_input_proj: Linear,
    encoder_env_state_input_proj: Option<Linear>,
    encoder_latent_input_proj: Linear,
    encoder_1d_feature_pos_embed: Tensor,
    cameras: Option<Cameras>,
    decoder_pos_embed: Tensor,
    action_head: Linear,
    dropout_rng: DropRng,
}

/// The image path: backbone, 1×1 projection to the model width, and the fixed 2-D positions.
#[derive(Debug)]
struct Cameras {
    backbone: ResNet18,
    /// `encoder_img_feat_input_proj`, a 1×1 convolution `[D, 512, 1, 1]` with bias.
    proj_weight: Tensor,
    proj_bias: Tensor,
    /// `[n_cameras · h · w, D]`: every camera's pixels carry the same table.
    pos: Tensor,
}

/// What one forward pass returns.
#[derive(Debug)]
pub struct ActOutput {
    /// `[B, K, A]` predicted chunk (normalised action units).
    pub chunk: Tensor,
    /// `[B, latent]` posterior mean (only when the CVAE encoder ran).
    pub mu: Option<Tensor>,
    /// `[B, latent]` posterior 2·log σ.
    pub log_sigma_x2: Option<Tensor>,
}

/// The loss terms (LeRobot's `ACTPolicy.forward`).
#[derive(Debug)]
pub struct ActLoss {
    /// `l1 + kl_weight · kld`, a scalar tensor with its graph.
    pub loss: Tensor,
    /// Mean masked L1.
    pub l1: f64,
    /// Mean KL divergence to N(0, I), summed over latent dimensions.
    pub kld: f64,
}

impl Act {
    /// Builds the network under `p` (use `vs.root() / "model"` for LeRobot's names).
    pub fn new(p: Path, config: &ActConfig, spec: ActSpec) -> Result<Self, PolicyError> {
        config.validate()?;
        if spec.state_dim == 0 || spec.action_dim == 0 {
            return Err(PolicyError::Config {
                field: "state_dim / action_dim".into(),
                value: format!("{} / {}", spec.state_dim, spec.action_dim),
                expected: "≥ 1 each (ACT needs a robot state and an action)".into(),
            });
        }
        let c = config;
        let rng = dropout_rng(0);
        let (d, k) = (c.dim_model as i64, c.chunk_size as i64);
        let (s, a, l) = (
            spec.state_dim as i64,
            spec.action_dim as i64,
            c.latent_dim as i64,
        );
        let vae = c.use_vae.then(|| {
            let table = sinusoidal_table(c.chunk_size + 2, c.dim_model).unsqueeze(0);
            VaeEncoder {
                layers: (0..c.n_vae_encoder_layers)
                    .map(|i| EncoderLayer::new(&p / "vae_encoder" / "layers" / i, c, false, &rng))
                    .collect(),
                cls_embed: embedding(&p / "vae_encoder_cls_embed", 1, d),
                robot_state_input_proj: Linear::new(
                    &p / "vae_encoder_robot_state_input_proj",
                    s,
                    d,
                ),
                action_input_proj: Linear::new(&p / "vae_encoder_action_input_proj", a, d),
                latent_output_proj: Linear::new(&p / "vae_encoder_latent_output_proj", d, 2 * l),
                pos_enc: p.add("vae_encoder_pos_enc", table.to_device(p.device()), false),
            }
        });
        let n1d = 2 + (spec.env_state_dim > 0) as i64;
        let cameras = if spec.n_cameras > 0 {
            if spec.image_height < 1 || spec.image_width < 1 {
                return Err(PolicyError::Config {
                    field: "image_height / image_width".into(),
                    value: format!("{} / {}", spec.image_height, spec.image_width),
                    expected: "≥ 1 each with cameras".into(),
                });
            }
            let (h, w) = resnet::feature_size(spec.image_height, spec.image_width);
            let table = resnet::sinusoidal_2d(h, w, c.dim_model);
            let fan_in = resnet::CHANNELS;
            Some(Cameras {
                backbone: ResNet18::new(&p / "backbone"),
                proj_weight: (&p / "encoder_img_feat_input_proj").var(
                    "weight",
                    &[d, fan_in, 1, 1],
                    torch_default(fan_in),
                ),
                proj_bias: (&p / "encoder_img_feat_input_proj").var(
                    "bias",
                    &[d],
                    torch_default(fan_in),
                ),
                pos: table
                    .repeat([spec.n_cameras as i64, 1])
                    .to_device(p.device()),
            })
        } else {
            None
        };
        Ok(Self {
            cameras,
            vae,
            encoder: (0..c.n_encoder_layers)
                .map(|i| EncoderLayer::new(&p / "encoder" / "layers" / i, c, true, &rng))
                .collect(),
            decoder: (0..c.n_decoder_layers)
                .map(|i| DecoderLayer::new(&p / "decoder" / "layers" / i, c, &rng))
                .collect(),
            decoder_norm: LayerNorm::new(&p / "decoder" / "norm", d),
            encoder_robot_state_input_proj: Linear::new(
                &p / "encoder_robot_state_input_proj",
                s,
                d,
            ),
            encoder_env_state_input_proj: (spec.env_state_dim > 0).then(|| {
                Linear::new(
                    &p / "encoder_env_state_input_proj",
                    spec.env_state_dim as i64,
                    d,
                )
            }),
            encoder_latent_input_proj: Linear::new(&p / "encoder_latent_input_proj", l, d),
            encoder_1d_feature_pos_embed: embedding(&p / "encoder_1d_feature_pos_embed", n1d, d),
            decoder_pos_embed: embedding(&p / "decoder_pos_embed", k, d),
            action_head: Linear::new(&p / "action_head", d, a),
            config: c.clone(),
            spec,
            dropout_rng: rng,
        })
    }

    /// Restarts the dropout masks' generator (training seeds it every step).
    pub fn seed_dropout(&self, seed: u64) {
        *self.dropout_rng.lock().unwrap_or_else(|e| e.into_inner()) =
            <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(seed);
    }

    /// The element type of its weights (`Float`, or `BFloat16` after `VarStore::bfloat16`):
    /// inputs must come in this kind.
    pub fn kind(&self) -> Kind {
        self.action_head.weight.kind()
    }

    /// A fresh network for training: libtorch's generator seeded with `seed` (initialisation),
    /// its own var store on `device`, the backbone from `config`'s pretrained weights if any.
    /// Returns the store, the network and its trainable parameter count.
    pub fn for_training(
        config: &ActConfig,
        spec: ActSpec,
        device: Device,
        seed: u64,
    ) -> Result<(tch::nn::VarStore, Self, i64), PolicyError> {
        tch::manual_seed(seed as i64);
        let vs = tch::nn::VarStore::new(device);
        let act = Act::new(vs.root() / "model", config, spec)?;
        if let Some(w) = &config.pretrained_backbone_weights {
            act.load_pretrained_backbone(w)?;
        }
        let params = vs
            .trainable_variables()
            .iter()
            .map(|t| t.numel() as i64)
            .sum();
        Ok((vs, act, params))
    }

    /// Where its weights live (`VarStore::new`'s device): inputs are moved there on entry, so
    /// callers build batches on the CPU whatever the device.
    pub fn device(&self) -> Device {
        self.action_head.weight.device()
    }

    /// `t` on the model's device (on the same device, a shallow handle: no copy).
    fn on(&self, t: &Tensor) -> Tensor {
        t.to_device(self.device())
    }

    /// The configuration it was built from.
    pub fn config(&self) -> &ActConfig {
        &self.config
    }

    /// Input and output widths.
    pub fn spec(&self) -> ActSpec {
        self.spec
    }

    /// The CVAE posterior `(μ, 2 log σ)`, each `[B, latent]`.
    ///
    /// # Shapes
    /// `state` `[B, S]`, `action` `[B, K, A]`, `action_is_pad` `[B, K]` bool.
    pub fn encode_latent(
        &self,
        state: &Tensor,
        action: &Tensor,
        action_is_pad: &Tensor,
        train: bool,
    ) -> Option<(Tensor, Tensor)> {
        let vae = self.vae.as_ref()?;
        let (state, action, action_is_pad) =
            (&self.on(state), &self.on(action), &self.on(action_is_pad));
        let b = state.size()[0];
        let d = self.config.dim_model as i64;
        let cls = vae.cls_embed.unsqueeze(0).expand([b, 1, d], false);
        let st = vae.robot_state_input_proj.forward(state).unsqueeze(1);
        let ac = vae.action_input_proj.forward(action);
        let mut x = Tensor::cat(&[cls, st, ac], 1);
        let unpadded = Tensor::zeros([b, 2], (Kind::Bool, state.device()));
        let pad = Tensor::cat(&[unpadded, action_is_pad.to_kind(Kind::Bool)], 1);
        for layer in &vae.layers {
            x = layer.forward(&x, &vae.pos_enc, Some(&pad), train);
        }
        let params = vae.latent_output_proj.forward(&x.select(1, 0));
        let l = self.config.latent_dim as i64;
        Some((params.narrow(1, 0, l), params.narrow(1, l, l)))
    }

    /// The observation's encoder tokens, without the latent: `[B, T_obs, D]` = [state,
    /// env_state?, camera pixels…]. They do not depend on z, so labelling computes them once per
    /// frame for all N samples.
    ///
    /// # Shapes
    /// `state` `[B, S]`, `env_state` `[B, E]` (when the spec has one), `images` `[B, n_cameras,
    /// 3, H, W]` normalised (when the spec has cameras).
    ///
    /// # Panics
    /// When the spec has cameras and `images` is none.
    pub fn observe(
        &self,
        state: &Tensor,
        env_state: Option<&Tensor>,
        images: Option<&Tensor>,
    ) -> Tensor {
        let mut tokens = vec![self
            .encoder_robot_state_input_proj
            .forward(&self.on(state))
            .unsqueeze(1)];
        if let (Some(proj), Some(e)) = (&self.encoder_env_state_input_proj, env_state) {
            tokens.push(proj.forward(&self.on(e)).unsqueeze(1));
        }
        if let Some(cams) = &self.cameras {
            let img = &self.on(images.expect("a policy with cameras needs images"));
            let b = img.size()[0];
            let feat = cams.backbone.forward(&img.flatten(0, 1));
            let feat = feat.conv2d(
                &cams.proj_weight,
                Some(&cams.proj_bias),
                [1, 1],
                [0, 0],
                [1, 1],
                1,
            );
            // [B·n, D, h, w] → [B, n·h·w, D], cameras in order, pixels row-major (LeRobot's order).
            let d = feat.size()[1];
            tokens.push(feat.flatten(2, 3).transpose(1, 2).reshape([b, -1, d]));
        }
        Tensor::cat(&tokens, 1)
    }

    /// The chunk for given latents.
    ///
    /// # Shapes
    /// `state` `[B, S]`, `env_state` `[B, E]`, `images` `[B, n_cameras, 3, H, W]` (as the spec
    /// says), `latent` `[B, latent]` → `[B, K, A]`.
    pub fn decode(
        &self,
        state: &Tensor,
        env_state: Option<&Tensor>,
        images: Option<&Tensor>,
        latent: &Tensor,
        train: bool,
    ) -> Tensor {
        self.decode_observed(&self.observe(state, env_state, images), latent, train)
    }

    /// The chunks for `[B·n, latent]` latents from `[B, T_obs, D]` observation tokens
    /// ([`Act::observe`]): rows `i·n .. (i+1)·n` of the latents share observation `i`.
    pub fn decode_observed(&self, obs: &Tensor, latent: &Tensor, train: bool) -> Tensor {
        let latent = &self.on(latent);
        let (b_obs, b) = (obs.size()[0], latent.size()[0]);
        let obs = if b == b_obs {
            obs.shallow_clone()
        } else {
            obs.repeat_interleave_self_int(b / b_obs, 0, None)
        };
        let z = self.encoder_latent_input_proj.forward(latent).unsqueeze(1);
        let mut mem = Tensor::cat(&[z, obs], 1);
        let pos = match &self.cameras {
            Some(c) => Tensor::cat(
                &[
                    self.encoder_1d_feature_pos_embed.shallow_clone(),
                    c.pos.to_kind(latent.kind()),
                ],
                0,
            ),
            None => self.encoder_1d_feature_pos_embed.shallow_clone(),
        }
        .unsqueeze(0);
        for layer in &self.encoder {
            mem = layer.forward(&mem, &pos, None, train);
        }
        let (k, d) = (self.config.chunk_size as i64, self.config.dim_model as i64);
        let dpos = self.decoder_pos_embed.unsqueeze(0);
        // The decoder's input is zeros, so at inference (no dropout) everything before the
        // first cross-attention is the same for every batch row: compute it once, as a batch of
        // one that broadcasts at the cross-attention (~40 % of a 1-layer decoder's work). In
        // training, dropout masks must differ per row, so the batch is materialised.
        let rows = if train { b } else { 1 };
        let mut x = Tensor::zeros([rows, k, d], (latent.kind(), latent.device()));
        for layer in &self.decoder {
            x = layer.forward(&x, &mem, &dpos, &pos, train);
        }
        self.action_head.forward(&self.decoder_norm.forward(&x))
    }

    /// Loads torchvision `resnet18` weights into the backbone (see
    /// [`ResNet18::load_torchvision`]).
    pub fn load_pretrained_backbone(&self, path: &std::path::Path) -> Result<(), PolicyError> {
        match &self.cameras {
            Some(c) => c.backbone.load_torchvision(path),
            None => Err(PolicyError::Input(format!(
                "backbone weights {}: this policy has no cameras",
                path.display()
            ))),
        }
    }

    /// Training/validation pass: with the CVAE, z = μ + σ·`noise` (`noise` ~ N(0, I), `[B,
    /// latent]`); without it, z = 0. `train` switches dropout.
    #[allow(clippy::too_many_arguments)]
    pub fn forward(
        &self,
        state: &Tensor,
        env_state: Option<&Tensor>,
        images: Option<&Tensor>,
        action: &Tensor,
        action_is_pad: &Tensor,
        noise: &Tensor,
        train: bool,
    ) -> ActOutput {
        match self.encode_latent(state, action, action_is_pad, train) {
            Some((mu, ls)) => {
                let z = &mu + (&ls / 2.0).exp() * self.on(noise);
                ActOutput {
                    chunk: self.decode(state, env_state, images, &z, train),
                    mu: Some(mu),
                    log_sigma_x2: Some(ls),
                }
            }
            None => ActOutput {
                chunk: self.decode(
                    state,
                    env_state,
                    images,
                    &self.zero_latent(state.size()[0], self.device()),
                    train,
                ),
                mu: None,
                log_sigma_x2: None,
            },
        }
    }

    /// `[B, latent]` zeros: LeRobot's inference latent.
    pub fn zero_latent(&self, b: i64, device: Device) -> Tensor {
        Tensor::zeros([b, self.config.latent_dim as i64], (Kind::Float, device))
    }

    /// LeRobot's loss: L1 over unpadded targets averaged over every element, plus
    /// `kl_scale · kl_weight` × the batch-mean KL divergence (summed over latent dimensions;
    /// with free bits, each dimension's batch mean floored at λ first). `kl_scale` is the KL
    /// warm-up factor of the step (1 = none). [`ActLoss::kld`] is the raw KL either way.
    pub fn loss(
        &self,
        out: &ActOutput,
        action: &Tensor,
        action_is_pad: &Tensor,
        kl_scale: f64,
    ) -> ActLoss {
        let (action, action_is_pad) = (&self.on(action), &self.on(action_is_pad));
        let keep = action_is_pad
            .to_kind(Kind::Bool)
            .logical_not()
            .unsqueeze(-1)
            .to_kind(Kind::Float);
        let l1 = ((action - &out.chunk).abs() * keep).mean(Kind::Float);
        let weight = self.config.kl_weight * kl_scale;
        let (loss, kld) = match (&out.mu, &out.log_sigma_x2) {
            (Some(mu), Some(ls)) => {
                let per_dim = (ls + 1.0 - mu.pow_tensor_scalar(2) - ls.exp()) * -0.5;
                let kld = per_dim
                    .sum_dim_intlist(-1, false, Kind::Float)
                    .mean(Kind::Float);
                let penalty = if self.config.kl_free_bits > 0.0 {
                    per_dim
                        .mean_dim(0, false, Kind::Float)
                        .clamp_min(self.config.kl_free_bits)
                        .sum(Kind::Float)
                } else {
                    kld.shallow_clone()
                };
                (&l1 + &penalty * weight, kld.double_value(&[]))
            }
            _ => (l1.shallow_clone(), 0.0),
        };
        ActLoss {
            l1: l1.double_value(&[]),
            kld,
            loss,
        }
    }
}
