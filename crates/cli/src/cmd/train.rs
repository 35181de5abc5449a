use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use demospeedup_core::tracking::lead_steps;
use demospeedup_data::read_any;
use demospeedup_policy::act::{ActConfig, ActSpec, Execution, Preset};
use demospeedup_policy::diffusion::{DiffusionConfig, VisionConfig};
use demospeedup_policy::host::Host;
use demospeedup_policy::model::Model;
use demospeedup_policy::normalize::{env_state_of, ActionNorm, Normalizer};
use demospeedup_policy::run::{
    checkpoints, normalization_json, policy_json, Family, FamilyConfig, PolicyFile,
};
use demospeedup_policy::train::{train, LrSchedule, TrainConfig, TrainingData};
use serde::Serialize;

use crate::run::{read_json, require, write_json, PlanFile};

#[derive(clap::Args, Clone)]
pub struct Args {
    /// Policy family: `act`, or `diffusion` (Diffusion Policy).
    #[arg(long, default_value = "act", value_parser = |s: &str| super::parse_kebab::<Family>(s, &super::FAMILIES))]
    pub policy: Family,
    /// Demonstrations (ACT HDF5, LeRobot, robomimic).
    #[arg(long)]
    pub dataset: PathBuf,
    /// A run holding `plan.json`: train on each frame's accelerated chunk (K defaults to the plan's).
    #[arg(long)]
    pub plan: Option<PathBuf>,
    /// Run directory for the policy.
    #[arg(long)]
    pub out: PathBuf,
    /// `cpu` (small, for this machine) or `paper`: ACT hidden 512, 4/7 layers, FFN 3200;
    /// Diffusion Policy U-Net 64/128/256 or 512/1024/2048.
    #[arg(long, default_value = "cpu", value_parser = |s: &str| super::parse_kebab::<Preset>(s, &["cpu", "paper"]))]
    pub preset: Preset,
    /// Chunk K, 1–1000 (default: ACT 50, Diffusion Policy 48; the plan's K with --plan).
    /// Diffusion Policy: its horizon, the window of actions from To − 1 steps back (with
    /// --plan: the plan's K + To − 1).
    #[arg(long, value_parser = |s: &str| super::usize_in(s, 1, 1000))]
    pub chunk: Option<usize>,
    /// KL weight of the loss.
    #[arg(long, allow_hyphen_values = true, value_parser = super::non_negative)]
    pub kl_weight: Option<f64>,
    /// Free bits λ: nats per latent dimension the KL term does not charge (0 = off, as ACT).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true, value_parser = super::non_negative)]
    pub kl_free_bits: f64,
    /// KL warm-up steps: the KL weight rises linearly from 0 over this many steps (0 = off).
    #[arg(long, default_value_t = 0)]
    pub kl_anneal_steps: usize,
    /// Gradient steps.
    #[arg(long, default_value_t = 4000, value_parser = super::steps)]
    pub steps: usize,
    /// Frames per batch.
    #[arg(long, default_value_t = 32, value_parser = |s: &str| super::usize_in(s, 1, 65536))]
    pub batch_size: usize,
    /// AdamW learning rate (default: ACT 3e-4, which suits the `cpu` preset's short schedule —
    /// ACT's paper setting is 1e-5 over ~100× more steps; Diffusion Policy 1e-3 with the `cpu`
    /// preset, whose 4000-step schedule LeRobot's 1e-4 is too slow for, and LeRobot's 1e-4 with
    /// `paper`).
    #[arg(long, allow_hyphen_values = true, value_parser = super::positive)]
    pub lr: Option<f64>,
    /// AdamW weight decay (default: ACT 1e-4, Diffusion Policy 1e-6).
    #[arg(long, allow_hyphen_values = true, value_parser = super::non_negative)]
    pub weight_decay: Option<f64>,
    /// Learning-rate schedule: `constant` (ACT's default) or `cosine` (linear warm-up, then half
    /// a cosine to 0; Diffusion Policy's default, as LeRobot).
    #[arg(long, value_parser = ["constant", "cosine"])]
    pub lr_schedule: Option<String>,
    /// Warm-up steps of the cosine schedule (default 500, LeRobot's; implies `cosine`).
    #[arg(long)]
    pub warmup_steps: Option<usize>,
    /// Diffusion Policy: use the trained weights themselves for validation and inference instead
    /// of their moving average (Chi et al.'s EMA, power 0.75, ceiling 0.9999).
    #[arg(long)]
    pub no_ema: bool,
    /// Share of episodes held out for validation, in [0, 1).
    #[arg(long, default_value_t = 0.2, value_parser = |s: &str| s.parse::<f64>().ok().filter(|v| (0.0..1.0).contains(v)).ok_or_else(|| format!("expected a share in [0, 1), found `{s}`")))]
    pub val_fraction: f64,
    /// Steps between validations.
    #[arg(long, default_value_t = 100, value_parser = super::steps)]
    pub val_every: usize,
    /// Steps between resumable checkpoints.
    #[arg(long, default_value_t = 500, value_parser = super::steps)]
    pub checkpoint_every: usize,
    /// `std` ((a − mean)/std, ACT's default), `two-std` (the official DemoSpeedup code's 2·std)
    /// or `min-max` (actions and state to [−1, 1] by their range; Diffusion Policy's default,
    /// as LeRobot). The entropy is computed in these units.
    #[arg(long, value_parser = |s: &str| super::parse_kebab::<ActionNorm>(s, &super::ACTION_NORMS))]
    pub action_norm: Option<ActionNorm>,
    /// Do not feed the environment (object) state even if the dataset has one.
    #[arg(long)]
    pub no_env_state: bool,
    /// A camera the policy sees through the ResNet18 backbone (repeat for several; e.g. `top`
    /// from `record --render`). Default: state observations only. Diffusion Policy encodes them
    /// as LeRobot does: ResNet18 with GroupNorm, a spatial soft-argmax, one encoder for all.
    #[arg(long = "camera")]
    pub cameras: Vec<String>,
    /// Resize the cameras to "WxH" for the policy (a video while it decodes; evaluation renders
    /// at the dataset's size and resizes the same way). Default: the dataset's size.
    #[arg(long, requires = "cameras")]
    pub image_size: Option<String>,
    #[command(flatten)]
    pub image_load: super::ImageLoad,
    /// Diffusion Policy: crop each image to this share of its rows and columns (LeRobot's
    /// `crop_ratio`, ⌊size·ratio⌋; at random places while training, centred otherwise; Chi et
    /// al. used ≈ 0.9). Default 1: no crop, LeRobot's default.
    #[arg(long, requires = "cameras", value_parser = |s: &str| s.parse::<f64>().ok().filter(|v| *v > 0.0 && *v <= 1.0).ok_or_else(|| format!("expected a ratio in (0, 1], found `{s}`")))]
    pub crop_ratio: Option<f64>,
    /// Diffusion Policy: observation steps the condition sees, the current one and To − 1
    /// before it (LeRobot's `n_obs_steps`; the paper and the official code: 1). Its window of
    /// `--chunk` actions then starts To − 1 steps back, and `--chunk` − To + 1 are executed.
    #[arg(long, default_value_t = 1, value_parser = |s: &str| super::usize_in(s, 1, 16))]
    pub n_obs_steps: usize,
    /// Diffusion Policy: the sampler `eval` and `label` use, `ddpm` (all 100 steps, the
    /// official code's), `ddim:S` (deterministic, the paper's S = 10) or `ddim:S:η`. Default
    /// `ddim:10:1`: deterministic DDIM fails in closed loop here where the same weights succeed
    /// with noise (BENCHMARKS.md "Diffusion Policy's sampler").
    #[arg(long, value_parser = super::sampler)]
    pub sampler: Option<demospeedup_policy::diffusion::Sampler>,
    /// Start the backbone from these torchvision `resnet18` weights (safetensors of its state
    /// dict); default: from scratch.
    #[arg(long)]
    pub backbone_weights: Option<PathBuf>,
    /// Learning rate of the backbone (LeRobot's `optimizer_lr_backbone`; default: --lr).
    #[arg(long, allow_hyphen_values = true, value_parser = super::positive)]
    pub lr_backbone: Option<f64>,
    /// With `--plan`: train only on the observations of the walk from frame 0 (one shorter
    /// episode per demonstration), without replicate-before-downsample — the paper's ablation.
    #[arg(long, requires = "plan")]
    pub no_rbd: bool,
    /// With `--plan`: `auto` leads each accelerated arm target by the arm's tracking lag,
    /// fitted on the demonstrations (DESIGN.md "The tracking lead"), so the fast arm trails its
    /// command no further than the demonstrator's did; `casual` leads only the targets whose
    /// frame the plan run's labels.json calls casual; `replay` (a dataset recorded by
    /// `demospeedup record`) is `auto` where the plan's walks, led everywhere, replay in the
    /// simulator within 4 points of the demonstrations, else `casual`; `off` trains the plan's
    /// targets as they are (the paper).
    #[arg(long, default_value = "off", value_parser = |s: &str| super::parse_kebab::<super::LagLead>(s, &super::LAG_LEADS), requires = "plan")]
    pub lag_lead: super::LagLead,
    /// With `--lag-lead replay`: the task assets the replays load.
    #[arg(long, default_value = "third_party/aloha-assets")]
    pub assets: PathBuf,
    /// Device of the training: `auto` (CUDA when libtorch sees a GPU, else the CPU), `cpu`, `cuda` or `cuda:N`.
    #[arg(long, default_value = "auto", value_parser = |s: &str| demospeedup_policy::run::parse_device(s))]
    pub device: demospeedup_policy::Device,
    /// Continue from `OUT/checkpoints/last` (after a kill).
    #[arg(long)]
    pub resume: bool,
    /// Seed of the initialisation, split, batches, latent noise and dropout.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// libtorch threads (default: all cores).
    #[arg(long, value_parser = super::threads)]
    pub threads: Option<i32>,
}

pub fn run(args: Args) -> Result<()> {
    let diffusion = args.policy == Family::Diffusion;
    let defaults = args.policy.defaults(args.preset);
    let action_norm = args.action_norm.unwrap_or(defaults.action_norm);
    if !diffusion && args.no_ema {
        bail!("--no-ema: ACT trains without a moving average; it is a Diffusion Policy setting");
    }
    if !diffusion && args.crop_ratio.is_some() {
        bail!("--crop-ratio: a Diffusion Policy setting (ACT does not crop)");
    }
    if !diffusion && args.n_obs_steps != 1 {
        bail!("--n-obs-steps: a Diffusion Policy setting (ACT sees the current observation only)");
    }
    if !diffusion && args.sampler.is_some() {
        bail!("--sampler: a Diffusion Policy setting (ACT's chunk is one pass of its decoder)");
    }
    if diffusion {
        if args.backbone_weights.is_some() {
            bail!("--backbone-weights: Diffusion Policy's backbone has GroupNorm in place of batch norm (as LeRobot's), so torchvision's pretrained weights do not fit; it trains from scratch");
        }
        if args.kl_weight.is_some() || args.kl_free_bits > 0.0 || args.kl_anneal_steps > 0 {
            bail!("--kl-weight / --kl-free-bits / --kl-anneal-steps: ACT's CVAE settings; Diffusion Policy has no KL term");
        }
    }
    if let Some(n) = args.threads {
        demospeedup_policy::set_threads(n);
    }
    let started = Instant::now();
    let mut sources: Vec<&Path> = vec![&args.dataset];
    sources.extend(args.plan.as_deref());
    sources.extend(args.backbone_weights.as_deref());
    crate::outdir::prepare(&args.out, crate::outdir::Kind::Policy, &sources)?;
    let ds = read_any(&args.dataset)?;
    let plans = match &args.plan {
        Some(run) => {
            let plan: PlanFile = read_json(&require(run, "plan.json", "plan")?)?;
            Some(plan)
        }
        None => None,
    };
    // Diffusion Policy's window (its horizon) holds To − 1 past actions before the chunk.
    let history = args.n_obs_steps - 1;
    let chunk = args
        .chunk
        .or(plans.as_ref().map(|p| p.chunk + history))
        .unwrap_or(if diffusion {
            defaults.chunk
        } else {
            ActConfig::preset(args.preset).chunk_size
        });
    if chunk <= history {
        bail!("--chunk {chunk}: the window must hold more than the n_obs_steps − 1 = {history} past actions");
    }
    if let Some(p) = &plans {
        if p.chunk + history != chunk {
            let past = match history {
                0 => String::new(),
                h => format!(" (the horizon less the {h} past steps of --n-obs-steps)"),
            };
            bail!(
                "--chunk {chunk}: the plan in {} was made for K = {}; re-run `demospeedup plan --chunk {}`{past} or drop --chunk",
                args.plan.as_deref().unwrap_or(Path::new("")).display(),
                p.chunk,
                chunk - history
            );
        }
    }
    ds.validate(1)?;
    let use_env = !args.no_env_state
        && ds
            .episodes
            .first()
            .is_some_and(|e| env_state_of(e).is_some());
    let mut norm =
        Normalizer::from_dataset(&ds, use_env, action_norm)?.with_cameras(&ds, &args.cameras)?;
    if let Some(text) = &args.image_size {
        let (w, h) = super::parse_size("--image-size", text)?;
        norm = norm.with_image_size((h, w))?;
    }
    if args.backbone_weights.is_some() && args.cameras.is_empty() {
        bail!("--backbone-weights: the policy has no cameras (add --camera NAME)");
    }
    let mut config = ActConfig {
        chunk_size: chunk,
        pretrained_backbone_weights: args.backbone_weights.clone(),
        ..ActConfig::preset(args.preset)
    };
    if let Some(w) = args.kl_weight {
        config.kl_weight = w;
    }
    config.kl_free_bits = args.kl_free_bits;
    let spec = ActSpec::of(&norm);
    let plan_vec: Option<Vec<demospeedup_core::EpisodePlan>> = match (&plans, &args.plan) {
        (Some(p), Some(run)) => Some(
            crate::run::match_episodes(&ds, &p.episodes, |e| e.episode, &run.join("plan.json"))?
                .into_iter()
                .map(|e| e.to_plan(p.chunk))
                .collect(),
        ),
        _ => None,
    };
    let walk_frames: Option<Vec<Vec<usize>>> = match (&plan_vec, args.no_rbd) {
        (Some(p), true) => Some(p.iter().map(|e| e.walk_observations()).collect()),
        _ => None,
    };
    let mut data = TrainingData::load(
        &ds,
        &norm,
        chunk - history,
        plan_vec,
        args.image_load.options(),
    )?
    .with_history(history);
    if let Some(f) = walk_frames {
        data = data.with_frames(f)?;
    }
    let mut lead_test = None;
    let lag_lead = match (args.lag_lead, &args.plan) {
        (super::LagLead::Off, _) | (_, None) => None,
        (which, Some(run)) => {
            let fits = super::tracking_fit(&ds)?;
            println!("train: {}", super::tracking_text(&fits));
            let steps = lead_steps(&fits, ds.action_dim());
            let which = if which == super::LagLead::Replay {
                let test =
                    super::replay::lead_by_replay(&ds, &args.dataset, run, &args.assets, &steps)?;
                println!(
                    "train: --lag-lead replay: the plan's walks led everywhere replay {:.2} (the demonstrations {:.2}) → {}",
                    test.led_everywhere_success,
                    test.reference_success,
                    super::kebab_name(test.chosen)
                );
                let chosen = test.chosen;
                lead_test = Some(test);
                chosen
            } else {
                which
            };
            let casual = match which {
                super::LagLead::Casual => Some(super::casual_frames(&ds, run)?),
                _ => None,
            };
            data = data.with_lead(&ds, &norm, &steps, casual)?;
            Some(fits)
        }
    };
    let train_cfg = TrainConfig {
        steps: args.steps,
        batch_size: args.batch_size,
        lr: args.lr.unwrap_or(defaults.lr),
        lr_backbone: args.lr_backbone,
        weight_decay: args.weight_decay.unwrap_or(defaults.weight_decay),
        val_fraction: args.val_fraction,
        val_every: args.val_every,
        checkpoint_every: args.checkpoint_every,
        seed: args.seed,
        kl_anneal_steps: args.kl_anneal_steps,
        betas: defaults.betas,
        lr_schedule: lr_schedule(&args, defaults.lr_schedule),
        ema: defaults.ema.filter(|_| !args.no_ema),
        ..TrainConfig::default()
    };
    let (family, execution) = if diffusion {
        let preset = DiffusionConfig::preset(args.preset);
        let dp = DiffusionConfig {
            horizon: chunk,
            // ±2σ either way: the official ALOHA code's (a − μ)/2σ actions are clipped at ±1.
            // ±2σ under std scaling (the official code's (a − μ)/2σ clipped at ±1); min–max
            // scaling clips at the demonstrations' range.
            clip_sample_range: Some(match action_norm {
                ActionNorm::Std => 2.0,
                ActionNorm::TwoStd | ActionNorm::MinMax => 1.0,
            }),
            vision: VisionConfig {
                crop_shape: norm.images.as_ref().and_then(|img| {
                    VisionConfig::crop_for((img.height, img.width), args.crop_ratio.unwrap_or(1.0))
                }),
                ..VisionConfig::default()
            },
            n_obs_steps: args.n_obs_steps,
            sampler: args.sampler.unwrap_or(preset.sampler),
            ..preset
        };
        dp.validate()?;
        // The official code executes the whole chunk open loop, then queries again.
        let n_action_steps = dp.chunk();
        (
            FamilyConfig::Diffusion(dp),
            Execution::Chunk { n_action_steps },
        )
    } else {
        (
            FamilyConfig::Act(config),
            Execution::TemporalEnsemble { coeff: 0.01 },
        )
    };
    let file = PolicyFile {
        family: family.clone(),
        spec,
        train: train_cfg.clone(),
        // Absolute, so `label --proxy` finds the demonstrations from any working directory.
        dataset: absolute(&args.dataset),
        plan: args.plan.as_deref().map(absolute),
        no_rbd: args.no_rbd,
        lag_lead,
        execution,
        high_gain_gripper: args.plan.is_some(),
        trained_on: demospeedup_policy::run::device_name(args.device),
        host: Some(Host::current()),
    };
    let ckpt = checkpoints(&args.out);
    // Without a checkpoint the folder holds only a start that failed or was killed before its
    // first one: it starts over rather than poisoning the folder.
    if policy_json(&args.out).exists() && ckpt.resumable() {
        let mut old: PolicyFile = read_json(&policy_json(&args.out))?;
        // Policies trained before paths were stored absolute.
        old.dataset = absolute(&old.dataset);
        old.plan = old.plan.as_deref().map(absolute);
        // A run may resume on another device.
        old.trained_on = file.trained_on.clone();
        old.host = file.host.clone();
        if !args.resume {
            bail!(
                "{}: already holds a trained policy; pass --resume to continue it, or choose another --out",
                args.out.display()
            );
        }
        if old != file {
            bail!(
                "{}: --resume with different settings than the run was started with (compare its policy.json)",
                args.out.display()
            );
        }
    }
    std::fs::create_dir_all(&args.out)?;
    // The configuration first, the weights last (a run directory always says what it holds).
    write_json(&policy_json(&args.out), &file)?;
    norm.save(&normalization_json(&args.out))?;
    crate::run::write_config(&args.out, "train", &TrainToml::from(&args))?;

    let (mut vs, model, params) = Model::for_training(&family, spec, args.device, args.seed)?;
    let pb = crate::progress::bar(args.steps as u64, "train");
    let t0 = Instant::now();
    let resumed_from = if args.resume && ckpt.resumable() {
        let s: demospeedup_policy::train::TrainState = read_json(&ckpt.last().join("state.json"))?;
        pb.set_position(s.step as u64);
        s.step
    } else {
        0
    };
    pb.reset_eta();
    let state = train(
        &model,
        &mut vs,
        &data,
        &train_cfg,
        &ckpt,
        args.resume,
        &mut |p| {
            pb.set_position(p.step as u64);
            pb.set_message(match p.val_loss {
                Some(v) => format!("loss {:.4} val {:.4}", p.loss, v),
                None => format!("loss {:.4}", p.loss),
            });
        },
    )
    .with_context(|| format!("training into {}", args.out.display()))?;
    pb.finish_and_clear();
    let secs = t0.elapsed().as_secs_f64();
    let steps_run = state.step - resumed_from;
    write_json(&args.out.join("loss.json"), &state.history)?;
    std::fs::create_dir_all(args.out.join("plots"))?;
    let points: Vec<_> = state
        .history
        .iter()
        .map(|p| (p.step, p.train_loss, p.val_loss))
        .collect();
    crate::plot::loss_plot(
        &args.out.join("plots/loss.png"),
        &format!(
            "{} ({}, K = {chunk}){}",
            if diffusion { "Diffusion Policy" } else { "ACT" },
            if diffusion {
                format!("U-Net {}, DDIM 10", dims(&family))
            } else {
                format!("{} preset", super::kebab_name(args.preset))
            },
            if args.plan.is_some() {
                ", accelerated"
            } else {
                ""
            }
        ),
        &points,
    )?;
    let last = state.history.last();
    super::record_metrics(
        &args.out,
        "train",
        serde_json::json!({
            "parameters": params,
            "steps": state.step,
            "steps_this_run": steps_run,
            "seconds": secs,
            "steps_per_second": steps_run as f64 / secs.max(1e-9),
            "final_train_loss": last.map(|p| p.train_loss),
            "final_val_loss": last.and_then(|p| p.val_loss),
            "best_val_loss": state.best.map(|b| b.0),
            "best_step": state.best.map(|b| b.1),
            "train_episodes": state.train_episodes.len(),
            "val_episodes": state.val_episodes.len(),
            "chunk": chunk,
            "accelerated": args.plan.is_some(),
            "lag_lead_test": lead_test,
            "wall_seconds": started.elapsed().as_secs_f64(),
        }),
    )?;
    println!(
        "train: {} ({params} parameters, K = {chunk}{}{}) {} steps in {secs:.0} s ({:.1} steps/s); loss {} (val {}, best {} at step {}) → {}",
        if diffusion {
            "Diffusion Policy".to_string()
        } else {
            format!("ACT {}", super::kebab_name(args.preset))
        },
        if use_env { ", env state" } else { "" },
        norm.images.as_ref().map_or(String::new(), |i| format!(
            ", cameras [{}] {}×{}{}",
            i.cameras.join(", "),
            i.height,
            i.width,
            i.stored
                .map_or(String::new(), |(h, w)| format!(" (resized from {h}×{w})"))
        )),
        steps_run,
        steps_run as f64 / secs.max(1e-9),
        last.map_or("-".into(), |p| format!("{:.4}", p.train_loss)),
        last.and_then(|p| p.val_loss).map_or("-".into(), |v| format!("{v:.4}")),
        state.best.map_or("-".into(), |b| format!("{:.4}", b.0)),
        state.best.map_or(0, |b| b.1),
        args.out.display()
    );
    Ok(())
}

/// `config/train.toml`: the command's arguments.
#[derive(Serialize)]
struct TrainToml {
    #[serde(skip_serializing_if = "Option::is_none")]
    policy: Option<String>,
    dataset: PathBuf,
    plan: Option<PathBuf>,
    preset: String,
    chunk: Option<usize>,
    kl_weight: Option<f64>,
    #[serde(skip_serializing_if = "demospeedup_core::is_default")]
    kl_free_bits: f64,
    #[serde(skip_serializing_if = "demospeedup_core::is_default")]
    kl_anneal_steps: usize,
    steps: usize,
    batch_size: usize,
    lr: f64,
    weight_decay: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    lr_schedule: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    warmup_steps: Option<usize>,
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    no_ema: bool,
    val_fraction: f64,
    val_every: usize,
    checkpoint_every: usize,
    action_norm: String,
    no_env_state: bool,
    cameras: Vec<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    image_size: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    crop_ratio: Option<f64>,
    #[serde(skip_serializing_if = "crate::cells::is_one")]
    n_obs_steps: usize,
    #[serde(skip_serializing_if = "Option::is_none")]
    sampler: Option<String>,
    backbone_weights: Option<PathBuf>,
    lr_backbone: Option<f64>,
    no_rbd: bool,
    #[serde(skip_serializing_if = "demospeedup_core::is_default")]
    lag_lead: super::LagLead,
    seed: u64,
}

impl From<&Args> for TrainToml {
    fn from(a: &Args) -> Self {
        let defaults = a.policy.defaults(a.preset);
        Self {
            policy: (a.policy != Family::Act).then(|| super::kebab_name(a.policy)),
            dataset: absolute(&a.dataset),
            plan: a.plan.as_deref().map(absolute),
            preset: super::kebab_name(a.preset),
            chunk: a.chunk,
            kl_weight: a.kl_weight,
            kl_free_bits: a.kl_free_bits,
            kl_anneal_steps: a.kl_anneal_steps,
            steps: a.steps,
            batch_size: a.batch_size,
            lr: a.lr.unwrap_or(defaults.lr),
            weight_decay: a.weight_decay.unwrap_or(defaults.weight_decay),
            lr_schedule: a.lr_schedule.clone(),
            warmup_steps: a.warmup_steps,
            no_ema: a.no_ema,
            val_fraction: a.val_fraction,
            val_every: a.val_every,
            checkpoint_every: a.checkpoint_every,
            action_norm: super::kebab_name(a.action_norm.unwrap_or(defaults.action_norm)),
            no_env_state: a.no_env_state,
            cameras: a.cameras.clone(),
            image_size: a.image_size.clone(),
            crop_ratio: a.crop_ratio,
            n_obs_steps: a.n_obs_steps,
            sampler: a.sampler.map(super::sampler_text),
            backbone_weights: a.backbone_weights.clone(),
            lr_backbone: a.lr_backbone,
            no_rbd: a.no_rbd,
            lag_lead: a.lag_lead,
            seed: a.seed,
        }
    }
}

/// A path made absolute against the working directory (not canonicalised: symlinks stay).
fn absolute(p: &Path) -> PathBuf {
    std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf())
}

/// A U-Net's widths, `64/128/256`.
fn dims(family: &FamilyConfig) -> String {
    match family {
        FamilyConfig::Diffusion(c) => c
            .down_dims
            .iter()
            .map(|d| d.to_string())
            .collect::<Vec<_>>()
            .join("/"),
        FamilyConfig::Act(_) => String::new(),
    }
}

/// `--lr-schedule` / `--warmup-steps` over the family's default.
fn lr_schedule(args: &Args, default: LrSchedule) -> LrSchedule {
    let default_warmup = match default {
        LrSchedule::Cosine { warmup_steps } => warmup_steps,
        LrSchedule::Constant => 500,
    };
    let cosine = LrSchedule::Cosine {
        warmup_steps: args.warmup_steps.unwrap_or(default_warmup),
    };
    match (args.lr_schedule.as_deref(), args.warmup_steps) {
        (Some("constant"), _) => LrSchedule::Constant,
        (Some(_), _) | (None, Some(_)) => cosine,
        (None, None) => default,
    }
}
