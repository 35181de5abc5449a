//! One model type over the families (LeRobot's policy registry, ripgrep's enum dispatch): what
//! the training loop and the commands hold, whichever family `policy.json` names.

use rand_chacha::ChaCha8Rng;
use tch::nn::VarStore;
use tch::Device;

use crate::act::{Act, ActSpec};
use crate::diffusion::Diffusion;
use crate::error::PolicyError;
use crate::run::FamilyConfig;
use crate::train::{Batch, FamilyLoss, Trainable};

/// A network of one of the families (one per process at a time: the size difference between
/// the variants does not matter).
#[derive(Debug)]
#[allow(clippy::large_enum_variant)]
pub enum Model {
    /// ACT.
    Act(Act),
    /// Diffusion Policy.
    Diffusion(Diffusion),
}

impl Model {
    /// A fresh network for training: libtorch's generator seeded with `seed`, a var store on
    /// `device`, the family's names (`model.…` for ACT, LeRobot's `diffusion.…` for DP).
    /// Returns the store, the network and its trainable parameter count.
    pub fn for_training(
        family: &FamilyConfig,
        spec: ActSpec,
        device: Device,
        seed: u64,
    ) -> Result<(VarStore, Self, i64), PolicyError> {
        if let FamilyConfig::Act(c) = family {
            // ACT also loads pretrained backbone weights.
            let (vs, act, params) = Act::for_training(c, spec, device, seed)?;
            return Ok((vs, Model::Act(act), params));
        }
        tch::manual_seed(seed as i64);
        let vs = VarStore::new(device);
        let model = Self::build(&vs, family, spec)?;
        let params = vs
            .trainable_variables()
            .iter()
            .map(|t| t.numel() as i64)
            .sum();
        Ok((vs, model, params))
    }

    /// The family's network in `vs`, under the family's names, without loading weights.
    pub fn build(vs: &VarStore, family: &FamilyConfig, spec: ActSpec) -> Result<Self, PolicyError> {
        match family {
            FamilyConfig::Act(c) => Ok(Model::Act(Act::new(vs.root() / "model", c, spec)?)),
            FamilyConfig::Diffusion(c) => Ok(Model::Diffusion(Diffusion::new(
                vs.root() / "diffusion",
                c,
                spec,
            )?)),
        }
    }
}

impl Trainable for Model {
    fn batch_loss(&self, b: &Batch, rng: &mut ChaCha8Rng, train: bool, warmup: f64) -> FamilyLoss {
        match self {
            Model::Act(m) => m.batch_loss(b, rng, train, warmup),
            Model::Diffusion(m) => m.batch_loss(b, rng, train, warmup),
        }
    }
}
