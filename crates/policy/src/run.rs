//! The run directory of a trained policy: `policy.json` (configuration, widths, training
//! settings, deployment defaults), `normalization.json`, and `checkpoints/{best,last}/`.
//! Everything that uses a trained policy rebuilds it from these files alone.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use tch::nn::VarStore;
use tch::Device;

use crate::act::{Act, ActConfig, ActSpec, Execution, Preset};
use crate::checkpoint::load_weights;
use crate::diffusion::DiffusionConfig;
use crate::error::PolicyError;
use crate::model::Model;
use crate::normalize::{ActionNorm, Normalizer};
use crate::train::{CheckpointDir, EmaConfig, LrSchedule, TrainConfig};

/// A policy family, as `--policy` names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Family {
    /// ACT (Zhao et al.): a CVAE transformer.
    #[default]
    Act,
    /// Diffusion Policy (Chi et al.): a conditional 1-D U-Net denoiser.
    Diffusion,
}

/// What a family trains with unless told otherwise — kept beside the families, as LeRobot keeps
/// each policy's optimiser preset in its config.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FamilyDefaults {
    /// AdamW learning rate.
    pub lr: f64,
    /// AdamW weight decay.
    pub weight_decay: f64,
    /// AdamW (β₁, β₂).
    pub betas: [f64; 2],
    /// The learning rate's course.
    pub lr_schedule: LrSchedule,
    /// The weights' moving average used for inference.
    pub ema: Option<EmaConfig>,
    /// The scaling of actions (and state).
    pub action_norm: ActionNorm,
    /// The proxy's chunk K.
    pub chunk: usize,
}

impl Family {
    /// The family's training defaults: ACT's `cpu` preset (3e-4 suits its short schedule; ACT's
    /// paper setting is 1e-5 over ~100× more steps), and LeRobot's Diffusion Policy (AdamW 1e-4,
    /// β 0.95 / 0.999, wd 1e-6, cosine with 500 warm-up steps, min–max scaling) with Chi's EMA
    /// and the paper's proxy horizon 48 — except that the `cpu` preset's small U-Net trains at
    /// 1e-3: over its 4000-step schedule LeRobot's 1e-4 leaves the samples further from the
    /// recorded chunk than holding still (BENCHMARKS "Diffusion Policy's learning rate").
    pub fn defaults(self, preset: Preset) -> FamilyDefaults {
        match self {
            Family::Act => FamilyDefaults {
                lr: 3e-4,
                weight_decay: 1e-4,
                betas: [0.9, 0.999],
                lr_schedule: LrSchedule::Constant,
                ema: None,
                action_norm: ActionNorm::Std,
                chunk: 50,
            },
            Family::Diffusion => FamilyDefaults {
                lr: match preset {
                    Preset::Cpu => 1e-3,
                    Preset::Paper => 1e-4,
                },
                weight_decay: 1e-6,
                betas: [0.95, 0.999],
                lr_schedule: LrSchedule::Cosine { warmup_steps: 500 },
                ema: Some(EmaConfig::chi()),
                action_norm: ActionNorm::MinMax,
                chunk: 48,
            },
        }
    }
}

/// A policy family's network settings; `policy.json` tags them as `"policy": "act" |
/// "diffusion"` followed by `"config": {…}` (an ACT file reads exactly as before families).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "policy", content = "config", rename_all = "kebab-case")]
pub enum FamilyConfig {
    /// ACT.
    Act(ActConfig),
    /// Diffusion Policy.
    Diffusion(DiffusionConfig),
}

impl FamilyConfig {
    /// The family's name in `policy.json` and `--policy`.
    pub fn name(&self) -> &'static str {
        match self {
            FamilyConfig::Act(_) => "act",
            FamilyConfig::Diffusion(_) => "diffusion",
        }
    }

    /// The predicted chunk's length K from the current step on (Diffusion: its horizon less
    /// the To − 1 past steps of its window).
    pub fn chunk_size(&self) -> usize {
        match self {
            FamilyConfig::Act(c) => c.chunk_size,
            FamilyConfig::Diffusion(c) => c.chunk(),
        }
    }

    /// Past observation steps the policy sees (Diffusion's To − 1; ACT: none).
    pub fn history(&self) -> usize {
        match self {
            FamilyConfig::Act(_) => 0,
            FamilyConfig::Diffusion(c) => c.history(),
        }
    }
}

/// `policy.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PolicyFile {
    /// Family and network configuration (`policy` and `config`).
    #[serde(flatten)]
    pub family: FamilyConfig,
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
    /// The arm's tracking fitted on the demonstrations, where the targets were led by it
    /// (`train --lag-lead auto`, [`demospeedup_core::tracking`]); absent where they were not.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lag_lead: Option<Vec<demospeedup_core::tracking::JointTracking>>,
    /// How `eval` executes it unless told otherwise.
    pub execution: Execution,
    /// Whether `eval` raises the gripper gain unless told otherwise (on for accelerated policies).
    pub high_gain_gripper: bool,
    /// Where it was trained (`cpu`, `cuda:0`); a record only — the checkpoints load on any
    /// device. Absent (CPU) in files written before devices.
    #[serde(default = "cpu", skip_serializing_if = "is_cpu")]
    pub trained_on: String,
    /// The machine of the (last) training run: the same seed trains other weights on another
    /// CPU. Absent in files written before it was recorded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub host: Option<crate::host::Host>,
}

fn cpu() -> String {
    "cpu".into()
}

fn is_cpu(d: &String) -> bool {
    d == "cpu"
}

/// Whether this build links the CUDA-enabled libtorch (crates/policy/build.rs).
const LIBTORCH_CUDA: bool = matches!(env!("DEMOSPEEDUP_LIBTORCH_CUDA").as_bytes(), b"1");

/// `--device`: `cpu`, `cuda` (= `cuda:0`), `cuda:i`, or `auto` (CUDA when libtorch sees a GPU).
/// Asking for a GPU that libtorch does not see is an error, never a silent CPU run.
pub fn parse_device(text: &str) -> Result<Device, String> {
    let gpus = tch::Cuda::device_count() as usize;
    let cuda = |i: usize| {
        if i < gpus {
            Ok(Device::Cuda(i))
        } else if gpus == 0 {
            Err(if LIBTORCH_CUDA {
                format!("`{text}`: this binary has the CUDA libtorch, but it sees no GPU (no NVIDIA driver or no visible device: check nvidia-smi and CUDA_VISIBLE_DEVICES), or pass --device cpu")
            } else {
                format!("`{text}`: this binary has the CPU libtorch (the default build), which sees no GPU; build with scripts/fetch-libtorch.sh --cuda (README \"GPUs\"), or pass --device cpu")
            })
        } else {
            Err(format!(
                "`{text}`: libtorch sees {gpus} GPU(s), cuda:0..cuda:{}",
                gpus - 1
            ))
        }
    };
    match text {
        "auto" => Ok(if gpus > 0 {
            Device::Cuda(0)
        } else {
            Device::Cpu
        }),
        "cpu" => Ok(Device::Cpu),
        "cuda" => cuda(0),
        t => match t.strip_prefix("cuda:").and_then(|i| i.parse().ok()) {
            Some(i) => cuda(i),
            None => Err(format!(
                "expected auto, cpu, cuda or cuda:N, found `{text}`"
            )),
        },
    }
}

/// A device as `policy.json` records it.
pub fn device_name(d: Device) -> String {
    match d {
        Device::Cuda(i) => format!("cuda:{i}"),
        Device::Mps => "mps".into(),
        Device::Vulkan => "vulkan".into(),
        Device::Cpu => "cpu".into(),
    }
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
    serde_json::from_str(&text).map_err(|e| {
        PolicyError::file(
            &p,
            format!("not a policy file (field `policy`: expected `act` or `diffusion` with its `config`): {e}"),
        )
    })
}

/// Rebuilds the policy of `run` with the weights of checkpoint `which`, on the CPU.
pub fn load(run: &Path, which: Which) -> Result<Loaded, PolicyError> {
    load_on(run, which, Device::Cpu)
}

/// [`load`] onto `device` (weights are copied there whatever device trained them); ACT only
/// (what `eval` runs).
pub fn load_on(run: &Path, which: Which, device: Device) -> Result<Loaded, PolicyError> {
    let l = load_model(run, which, device)?;
    match l.model {
        Model::Act(act) => Ok(Loaded {
            act,
            vs: l.vs,
            norm: l.norm,
            file: l.file,
        }),
        _ => Err(PolicyError::file(
            policy_json(run),
            format!(
                "field `policy`: `{}` policies can be trained and label a dataset but not yet be evaluated",
                l.file.family.name()
            ),
        )),
    }
}

/// A policy of any family rebuilt from its run directory.
pub struct LoadedModel {
    /// The network.
    pub model: Model,
    /// Its weights.
    pub vs: VarStore,
    /// Its normalisation.
    pub norm: Normalizer,
    /// `policy.json`.
    pub file: PolicyFile,
}

impl LoadedModel {
    /// A Diffusion Policy sampling with `sampler` instead of its own (recorded in `file` too);
    /// an error for ACT, which has no sampler.
    pub fn with_sampler(mut self, sampler: crate::diffusion::Sampler) -> Result<Self, PolicyError> {
        match (&mut self.model, &mut self.file.family) {
            (Model::Diffusion(dp), FamilyConfig::Diffusion(c)) => {
                dp.set_sampler(sampler)?;
                c.sampler = sampler;
                Ok(self)
            }
            _ => Err(PolicyError::Config {
                field: "sampler".into(),
                value: format!("a policy of family `{}`", self.file.family.name()),
                expected: "a Diffusion Policy (ACT draws its chunk in one pass, no noise chain)"
                    .into(),
            }),
        }
    }

    /// The controller `eval` deploys: the family's policy executing chunks by `execution`
    /// with test-time `stride` (1: as trained); `seed` seeds Diffusion Policy's sampling noise
    /// (ACT's deployment draws none).
    pub fn into_policy(
        self,
        execution: Execution,
        stride: usize,
        name: String,
        seed: u64,
    ) -> Box<dyn demospeedup_core::policy::Policy> {
        match self.model {
            Model::Act(act) => Box::new(
                crate::act::ActPolicy::new(act, self.vs, self.norm, execution, name)
                    .with_test_time_stride(stride),
            ),
            Model::Diffusion(dp) => Box::new(crate::diffusion::DiffusionPolicy::new(
                dp,
                self.vs,
                self.norm,
                (execution, stride),
                name,
                seed,
            )),
        }
    }
}

/// Rebuilds the policy of `run`, whichever family, with the weights of checkpoint `which` on
/// `device`.
pub fn load_model(run: &Path, which: Which, device: Device) -> Result<LoadedModel, PolicyError> {
    let file = read_policy_file(run)?;
    let norm = Normalizer::load(&normalization_json(run))?;
    let mut vs = VarStore::new(device);
    let model = Model::build(&vs, &file.family, file.spec)?;
    let dir = checkpoints(run);
    let weights = match which {
        Which::Best => dir.best(),
        Which::Last => dir.last(),
    }
    .join("model.safetensors");
    load_weights(&mut vs, &weights)?;
    vs.freeze();
    Ok(LoadedModel {
        model,
        vs,
        norm,
        file,
    })
}

#[cfg(test)]
mod device_tests {
    use super::*;

    #[test]
    fn devices_parse_and_a_missing_gpu_is_an_error() {
        assert_eq!(parse_device("cpu"), Ok(Device::Cpu));
        assert!(parse_device("cuda:x")
            .unwrap_err()
            .contains("expected auto, cpu, cuda"));
        assert!(parse_device("gpu").is_err());
        if tch::Cuda::device_count() == 0 {
            // No GPU: the CPU set (the default build) says how to get the CUDA set; the CUDA
            // set on a machine without a driver says what to check.
            assert_eq!(parse_device("auto"), Ok(Device::Cpu));
            let e = parse_device("cuda").unwrap_err();
            let hint = if LIBTORCH_CUDA {
                "nvidia-smi"
            } else {
                "fetch-libtorch.sh --cuda"
            };
            assert!(e.contains("sees no GPU") && e.contains(hint), "{e}");
        } else {
            assert_eq!(parse_device("auto"), Ok(Device::Cuda(0)));
        }
        assert_eq!(device_name(Device::Cuda(1)), "cuda:1");
        // CPU-trained files do not carry the field, so they stay byte-identical to older ones.
        assert!(is_cpu(&device_name(Device::Cpu)));
    }
}

#[cfg(test)]
mod defaults_tests {
    use super::*;

    #[test]
    fn diffusion_trains_faster_on_the_cpu_preset_only() {
        // The small U-Net's 4000-step schedule at 1e-3; the paper's network at LeRobot's 1e-4.
        assert_eq!(Family::Diffusion.defaults(Preset::Cpu).lr, 1e-3);
        assert_eq!(Family::Diffusion.defaults(Preset::Paper).lr, 1e-4);
        for p in [Preset::Cpu, Preset::Paper] {
            assert_eq!(Family::Act.defaults(p).lr, 3e-4);
        }
    }
}
