//! The run directory of a trained policy: `policy.json` (configuration, widths, training
//! settings, deployment defaults), `normalization.json`, and `checkpoints/{best,last}/`.
//! Everything that uses a trained policy rebuilds it from these files alone.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use tch::nn::VarStore;
use tch::Device;

use crate::act::{Act, ActConfig, ActSpec, Execution};
use crate::checkpoint::load_weights;
use crate::error::PolicyError;
use crate::normalize::Normalizer;
use crate::train::{CheckpointDir, TrainConfig};

/// `policy.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PolicyFile {
    /// Policy family (`act`).
    pub policy: String,
    /// Network configuration.
    pub config: ActConfig,
    /// Input/output widths.
    pub spec: ActSpec,
    /// Training settings.
    pub train: TrainConfig,
    /// The demonstrations it was trained on.
    pub dataset: PathBuf,
    /// The plan run it was trained on (accelerated policies).
    pub plan: Option<PathBuf>,
    /// Trained on the plan's walk from frame 0 only, without replicate-before-downsample (the
    /// ablation); absent from files where false.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub no_rbd: bool,
    /// How `eval` executes it unless told otherwise.
    pub execution: Execution,
    /// Whether `eval` raises the gripper gain unless told otherwise (on for accelerated policies).
    pub high_gain_gripper: bool,
}

/// Which checkpoint.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Which {
    /// Minimum validation loss (the official proxy for labelling).
    Best,
    /// After the last step (the official choice for evaluation).
    Last,
}

/// A policy rebuilt from its run directory.
pub struct Loaded {
    /// The network.
    pub act: Act,
    /// Its weights.
    pub vs: VarStore,
    /// Its normalisation.
    pub norm: Normalizer,
    /// `policy.json`.
    pub file: PolicyFile,
}

/// Paths inside a policy run.
pub fn policy_json(run: &Path) -> PathBuf {
    run.join("policy.json")
}
/// `normalization.json`.
pub fn normalization_json(run: &Path) -> PathBuf {
    run.join("normalization.json")
}
/// `checkpoints/`.
pub fn checkpoints(run: &Path) -> CheckpointDir {
    CheckpointDir(run.join("checkpoints"))
}

/// Reads `policy.json`.
pub fn read_policy_file(run: &Path) -> Result<PolicyFile, PolicyError> {
    let p = policy_json(run);
    let text = std::fs::read_to_string(&p).map_err(|e| {
        PolicyError::file(
            &p,
            format!(
                "{e} (is {} a run written by `demospeedup train`?)",
                run.display()
            ),
        )
    })?;
    let f: PolicyFile = serde_json::from_str(&text)
        .map_err(|e| PolicyError::file(&p, format!("not a policy file: {e}")))?;
    if f.policy != "act" {
        return Err(PolicyError::file(
            &p,
            format!("field `policy`: expected `act`, found `{}`", f.policy),
        ));
    }
    Ok(f)
}

/// Rebuilds the policy of `run` with the weights of checkpoint `which`.
pub fn load(run: &Path, which: Which) -> Result<Loaded, PolicyError> {
    let file = read_policy_file(run)?;
    let norm = Normalizer::load(&normalization_json(run))?;
    let mut vs = VarStore::new(Device::Cpu);
    let act = Act::new(vs.root() / "model", &file.config, file.spec)?;
    let dir = checkpoints(run);
    let weights = match which {
        Which::Best => dir.best(),
        Which::Last => dir.last(),
    }
    .join("model.safetensors");
    load_weights(&mut vs, &weights)?;
    vs.freeze();
    Ok(Loaded {
        act,
        vs,
        norm,
        file,
    })
}
