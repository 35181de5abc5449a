//! ACT's hyper-parameters, named as LeRobot's `ACTConfig` so that configs translate one to one.

use serde::{Deserialize, Serialize};

use crate::error::PolicyError;

pub use crate::nn::Activation;

/// Named configurations.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Preset {
    /// The ACT/DemoSpeedup paper: hidden 512, 4 encoder / 7 decoder layers, FFN 3200, 8 heads, K 50.
    Paper,
    /// Small enough that `demospeedup run` trains two policies within its 30-minute budget on 2 CPU cores.
    Cpu,
}

/// The network and its loss (LeRobot's `ACTConfig` field names).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActConfig {
    /// K: actions predicted per query.
    pub chunk_size: usize,
    /// Transformer width.
    pub dim_model: usize,
    /// Attention heads (divides `dim_model`).
    pub n_heads: usize,
    /// Hidden width of the feed-forward blocks.
    pub dim_feedforward: usize,
    /// Feed-forward activation.
    pub feedforward_activation: Activation,
    /// Layers of the transformer encoder.
    pub n_encoder_layers: usize,
    /// Layers of the decoder (the original ACT code has 7 but, through a bug, uses only the first;
    /// LeRobot defaults to 1 — we build and use all of them).
    pub n_decoder_layers: usize,
    /// Layers of the CVAE encoder.
    pub n_vae_encoder_layers: usize,
    /// Train with the CVAE objective (otherwise the latent is always 0).
    pub use_vae: bool,
    /// Dimension of the style latent z.
    pub latent_dim: usize,
    /// Dropout in the transformer layers (attention weights and residual branches).
    pub dropout: f64,
    /// Weight of the KL term of the loss.
    pub kl_weight: f64,
    /// Free bits λ (nats per latent dimension, Kingma et al. 2016): the loss's KL term is
    /// `Σ_d max(λ, KL_d)` with KL_d the batch mean of dimension d, so the first λ nats a
    /// dimension carries cost nothing and the latent is not pushed to collapse. 0 = off (ACT).
    #[serde(default, skip_serializing_if = "demospeedup_core::is_default")]
    pub kl_free_bits: f64,
    /// Image backbone (only `resnet18` is built).
    #[serde(default = "resnet18")]
    pub vision_backbone: String,
    /// torchvision's dilated last stage; ResNet18's blocks have no dilation (torchvision raises
    /// too), so it must stay false.
    #[serde(default)]
    pub replace_final_stride_with_dilation: bool,
    /// The torchvision `resnet18` weights (safetensors) the backbone started from; none = from
    /// scratch. Read once when training starts; the checkpoint holds the trained weights.
    #[serde(default)]
    pub pretrained_backbone_weights: Option<std::path::PathBuf>,
}

fn resnet18() -> String {
    "resnet18".into()
}

impl ActConfig {
    /// A preset with K = `chunk_size`.
    pub fn preset(preset: Preset) -> Self {
        match preset {
            Preset::Paper => Self {
                chunk_size: 50,
                dim_model: 512,
                n_heads: 8,
                dim_feedforward: 3200,
                feedforward_activation: Activation::Relu,
                n_encoder_layers: 4,
                n_decoder_layers: 7,
                n_vae_encoder_layers: 4,
                use_vae: true,
                latent_dim: 32,
                dropout: 0.1,
                kl_weight: 10.0,
                kl_free_bits: 0.0,
                vision_backbone: resnet18(),
                replace_final_stride_with_dilation: false,
                pretrained_backbone_weights: None,
            },
            // The encoder sees only 2–3 tokens, so its 4 layers cost little; the decoder (K
            // queries) and the CVAE encoder (K + 2 tokens) dominate, so they get one layer each
            // (LeRobot's default decoder depth).
            Preset::Cpu => Self {
                dim_model: 128,
                n_heads: 8,
                dim_feedforward: 512,
                n_encoder_layers: 4,
                n_decoder_layers: 1,
                n_vae_encoder_layers: 1,
                ..Self::preset(Preset::Paper)
            },
        }
    }

    /// Checks the fields that the network's shapes depend on.
    pub fn validate(&self) -> Result<(), PolicyError> {
        let bad = |field: &str, value: String, expected: &str| {
            Err(PolicyError::Config {
                field: field.into(),
                value,
                expected: expected.into(),
            })
        };
        if self.chunk_size == 0 {
            return bad("chunk_size", "0".into(), "≥ 1");
        }
        if self.dim_model == 0 || self.n_heads == 0 || !self.dim_model.is_multiple_of(self.n_heads)
        {
            return bad(
                "n_heads",
                format!("{} (dim_model {})", self.n_heads, self.dim_model),
                "a divisor of dim_model",
            );
        }
        if self.n_encoder_layers == 0 || self.n_decoder_layers == 0 {
            return bad(
                "n_encoder_layers / n_decoder_layers",
                format!("{} / {}", self.n_encoder_layers, self.n_decoder_layers),
                "≥ 1 each",
            );
        }
        if self.use_vae && self.n_vae_encoder_layers == 0 {
            return bad("n_vae_encoder_layers", "0".into(), "≥ 1 with use_vae");
        }
        if self.latent_dim == 0 {
            return bad("latent_dim", "0".into(), "≥ 1");
        }
        if !(0.0..1.0).contains(&self.dropout) {
            return bad("dropout", self.dropout.to_string(), "in [0, 1)");
        }
        if self.vision_backbone != "resnet18" {
            return bad(
                "vision_backbone",
                self.vision_backbone.clone(),
                "`resnet18`",
            );
        }
        if self.replace_final_stride_with_dilation {
            return bad(
                "replace_final_stride_with_dilation",
                "true".into(),
                "false (ResNet18's BasicBlock has no dilation)",
            );
        }
        Ok(())
    }
}

/// What the dataset fixes: the input and output widths.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ActSpec {
    /// `observation.state` (qpos) width.
    pub state_dim: usize,
    /// `observation.environment_state` width (0: not an input).
    pub env_state_dim: usize,
    /// Action width.
    pub action_dim: usize,
    /// Cameras (each `[3, image_height, image_width]` through the ResNet18 backbone; 0: none).
    #[serde(default)]
    pub n_cameras: usize,
    /// Image rows of every camera.
    #[serde(default)]
    pub image_height: usize,
    /// Image columns of every camera.
    #[serde(default)]
    pub image_width: usize,
}

impl ActSpec {
    /// The network's input and output widths, as a normalisation sees the data.
    pub fn of(norm: &crate::normalize::Normalizer) -> Self {
        let img = norm.images.as_ref();
        Self {
            state_dim: norm.state.mean.len(),
            env_state_dim: norm.env_state.as_ref().map_or(0, |n| n.mean.len()),
            action_dim: norm.action.mean.len(),
            n_cameras: img.map_or(0, |i| i.cameras.len()),
            image_height: img.map_or(0, |i| i.height),
            image_width: img.map_or(0, |i| i.width),
        }
    }

    /// A state-only policy.
    pub fn state(state_dim: usize, env_state_dim: usize, action_dim: usize) -> Self {
        Self {
            state_dim,
            env_state_dim,
            action_dim,
            n_cameras: 0,
            image_height: 0,
            image_width: 0,
        }
    }
}
