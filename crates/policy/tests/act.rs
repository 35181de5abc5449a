//! ACT against LeRobot's own implementation (fixtures/act_lerobot, made by
//! scripts/make_act_fixture.py with lerobot 0.4.4), and the training / checkpoint / sampling
//! behaviour the pipeline relies on.

use std::path::{Path, PathBuf};

use demospeedup_policy::act::{Act, ActConfig, ActSpec, Activation, Preset};
use demospeedup_policy::checkpoint::{load_weights, named_variables, read_tensors, save_weights};
use demospeedup_policy::normalize::{ActionNorm, Normalizer};
use demospeedup_policy::sample::sample_episode;
use demospeedup_policy::train::{train, CheckpointDir, TrainConfig, TrainingData};
mod common;
use common::{largest_gap, max_diff, tiny_config, torch_rng, toy_dataset};
use tch::nn::VarStore;
use tch::{Device, Kind, Tensor};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../fixtures/act_lerobot")
        .join(name)
}

fn lerobot_config() -> (ActConfig, ActSpec) {
    let c = ActConfig {
        chunk_size: 6,
        dim_model: 32,
        n_heads: 4,
        dim_feedforward: 64,
        feedforward_activation: Activation::Relu,
        n_encoder_layers: 2,
        n_decoder_layers: 2,
        n_vae_encoder_layers: 2,
        use_vae: true,
        latent_dim: 8,
        dropout: 0.0,
        ..ActConfig::preset(Preset::Cpu)
    };
    (c, ActSpec::state(14, 7, 14))
}

#[test]
fn parameter_names_and_shapes_are_lerobots() {
    let _rng = torch_rng();
    let (c, s) = lerobot_config();
    let vs = VarStore::new(Device::Cpu);
    let _act = Act::new(vs.root() / "model", &c, s).unwrap();
    common::assert_names_and_shapes_match(&vs, &fixture("model.safetensors"));
}

#[test]
fn forward_matches_lerobot() {
    let _rng = torch_rng();
    let (c, s) = lerobot_config();
    let mut vs = VarStore::new(Device::Cpu);
    let act = Act::new(vs.root() / "model", &c, s).unwrap();
    load_weights(&mut vs, &fixture("model.safetensors")).unwrap();
    let io = read_tensors(&fixture("io.safetensors")).unwrap();
    let t = |k: &str| io[k].shallow_clone();
    let pad = t("action_is_pad").to_kind(Kind::Bool);
    tch::no_grad(|| {
        // Eval mode: latent 0.
        let z = act.zero_latent(3, Device::Cpu);
        let chunk = act.decode(&t("state"), Some(&t("env_state")), None, &z, false);
        assert_eq!(chunk.size(), vec![3, 6, 14]);
        assert!(
            max_diff(&chunk, &t("chunk_eval")) < 1e-5,
            "{}",
            max_diff(&chunk, &t("chunk_eval"))
        );
        // Training mode (dropout 0): the CVAE posterior, the chunk from z = μ + σ·ε, the loss.
        let out = act.forward(
            &t("state"),
            Some(&t("env_state")),
            None,
            &t("action"),
            &pad,
            &t("eps"),
            true,
        );
        assert!(max_diff(out.mu.as_ref().unwrap(), &t("mu")) < 1e-5);
        assert!(max_diff(out.log_sigma_x2.as_ref().unwrap(), &t("log_sigma_x2")) < 1e-5);
        assert!(max_diff(&out.chunk, &t("chunk_train")) < 1e-5);
        let l = act.loss(&out, &t("action"), &pad, 1.0);
        assert!((l.l1 - t("l1_loss").double_value(&[0])).abs() < 1e-5);
        assert!((l.kld - t("kld_loss").double_value(&[0])).abs() < 1e-4);
        assert!((l.loss.double_value(&[]) - t("loss").double_value(&[0])).abs() < 1e-3);
    });
}

#[test]
fn wrong_checkpoint_names_the_tensor() {
    let _rng = torch_rng();
    let (mut c, s) = lerobot_config();
    c.dim_model = 16;
    c.n_heads = 2;
    let mut vs = VarStore::new(Device::Cpu);
    let _act = Act::new(vs.root() / "model", &c, s).unwrap();
    let err = load_weights(&mut vs, &fixture("model.safetensors"))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("model.safetensors") && err.contains("expected shape"),
        "{err}"
    );
    let err = ActConfig { n_heads: 5, ..c }
        .validate()
        .unwrap_err()
        .to_string();
    assert!(err.contains("n_heads"), "{err}");
}

/// Callers hold `torch_rng()`.
fn tiny_train(dir: &Path, steps: usize, resume: bool) -> (VarStore, Act, Vec<f64>) {
    tch::manual_seed(0);
    let ds = toy_dataset(4, 30);
    let norm = Normalizer::from_dataset(&ds, true, ActionNorm::Std).unwrap();
    let data = TrainingData::new(&ds, &norm, 4, None).unwrap();
    let spec = ActSpec::state(3, 2, 2);
    let mut vs = VarStore::new(Device::Cpu);
    let act = Act::new(vs.root() / "model", &tiny_config(), spec).unwrap();
    let cfg = TrainConfig {
        steps,
        batch_size: 16,
        lr: 3e-3,
        val_every: 10,
        checkpoint_every: 20,
        ..TrainConfig::default()
    };
    let st = train(
        &act,
        &mut vs,
        &data,
        &cfg,
        &CheckpointDir(dir.join("checkpoints")),
        resume,
        &mut |_| {},
    )
    .unwrap();
    let losses = st.history.iter().map(|p| p.train_loss).collect();
    (vs, act, losses)
}

#[test]
fn loss_decreases_and_resume_is_exact() {
    let _rng = torch_rng();
    let dir = tempfile::tempdir().unwrap();
    let (vs, _act, losses) = tiny_train(dir.path(), 60, false);
    assert!(losses.last().unwrap() < &(losses[0] * 0.5), "{losses:?}");
    assert!(dir
        .path()
        .join("checkpoints/best/model.safetensors")
        .is_file());
    // Train 40 steps, "kill", resume to 60: identical weights to the uninterrupted run.
    let dir2 = tempfile::tempdir().unwrap();
    let _ = tiny_train(dir2.path(), 40, false);
    let (vs2, _, losses2) = tiny_train(dir2.path(), 60, true);
    for ((n, a), (_, b)) in named_variables(&vs)
        .iter()
        .zip(named_variables(&vs2).iter())
    {
        assert!(a.equal(b), "{n} differs after resuming");
    }
    assert_eq!(losses, losses2);
}

#[test]
fn checkpoint_round_trip_gives_identical_outputs_and_samples_follow_z() {
    let _rng = torch_rng();
    let dir = tempfile::tempdir().unwrap();
    let (vs, act, _) = tiny_train(dir.path(), 10, false);
    let path = dir.path().join("copy.safetensors");
    save_weights(&vs, &path).unwrap();
    let mut vs2 = VarStore::new(Device::Cpu);
    let act2 = Act::new(vs2.root() / "model", act.config(), act.spec()).unwrap();
    load_weights(&mut vs2, &path).unwrap();
    let s = Tensor::randn([5, 3], (Kind::Float, Device::Cpu));
    let e = Tensor::randn([5, 2], (Kind::Float, Device::Cpu));
    let z = Tensor::randn([5, 4], (Kind::Float, Device::Cpu));
    tch::no_grad(|| {
        let a = act.decode(&s, Some(&e), None, &z, false);
        let b = act2.decode(&s, Some(&e), None, &z, false);
        assert!(a.equal(&b));
    });
    // Samples: different across z, identical for the same seed and batching, and another
    // batching draws the same latents (values equal to float rounding: libtorch's kernels
    // depend on the batch size on some CPUs).
    let ds = toy_dataset(2, 12);
    let norm = Normalizer::from_dataset(&ds, true, ActionNorm::Std).unwrap();
    let data = TrainingData::new(&ds, &norm, 4, None).unwrap();
    let a = sample_episode(&act, &data, 1, 5, 4, 7).unwrap();
    assert_eq!(
        (a.frames(), a.samples(), a.chunk(), a.action_dim()),
        (12, 5, 4, 2)
    );
    let again = sample_episode(&act, &data, 1, 5, 4, 7).unwrap();
    assert_eq!(a.as_slice(), again.as_slice(), "same seed, same batching");
    let b = sample_episode(&act, &data, 1, 5, 5, 7).unwrap();
    let d = largest_gap(a.as_slice(), b.as_slice());
    assert!(d < 1e-5, "frames per batch 4 vs 5: {d}");
    let c = sample_episode(&act, &data, 1, 5, 4, 8).unwrap();
    assert_ne!(a.as_slice(), c.as_slice());
    let per_sample = 4 * 2;
    let first = &a.as_slice()[..per_sample];
    let second = &a.as_slice()[per_sample..2 * per_sample];
    assert_ne!(
        first, second,
        "two samples of one frame must differ (different z)"
    );
    // In bf16 (label --precision bf16): the same latents, samples within bf16 rounding of f32's,
    // reproduced exactly.
    let mut vs_bf = VarStore::new(Device::Cpu);
    let act_bf = Act::new(vs_bf.root() / "model", act.config(), act.spec()).unwrap();
    load_weights(&mut vs_bf, &path).unwrap();
    vs_bf.bfloat16();
    assert_eq!(act_bf.kind(), Kind::BFloat16);
    let h = sample_episode(&act_bf, &data, 1, 5, 4, 7).unwrap();
    assert_eq!(
        h.as_slice(),
        sample_episode(&act_bf, &data, 1, 5, 3, 7)
            .unwrap()
            .as_slice()
    );
    let scale = a.as_slice().iter().fold(0f32, |m, v| m.max(v.abs()));
    let worst = a
        .as_slice()
        .iter()
        .zip(h.as_slice())
        .fold(0f32, |m, (x, y)| m.max((x - y).abs()));
    assert!(
        worst > 0.0 && worst < 0.05 * scale,
        "bf16 off by {worst} (scale {scale})"
    );
}

#[test]
fn plan_targets_are_the_planned_frames() {
    let _rng = torch_rng();
    use demospeedup_core::EpisodePlan;
    let ds = toy_dataset(1, 5);
    let norm = Normalizer::from_dataset(&ds, false, ActionNorm::Std).unwrap();
    // K = 2: frame t targets t+2 and t+4 (padded past the end).
    let (mut indices, mut pad) = (Vec::new(), Vec::new());
    for t in 0..5usize {
        for k in [2, 4] {
            indices.push((t + k).min(4));
            pad.push(t + k > 4);
        }
    }
    let plan = EpisodePlan {
        chunk: 2,
        indices,
        pad,
    };
    let data = TrainingData::new(&ds, &norm, 2, Some(vec![plan])).unwrap();
    let b = data.batch(&[(0, 1)]);
    let want: Vec<f32> = [3usize, 4]
        .iter()
        .flat_map(|&i| norm.action.apply(&ds.episodes[0].action.select_rows(&[i])))
        .collect();
    assert_eq!(Vec::<f32>::try_from(b.action.flatten(0, -1)).unwrap(), want);
    let pads: Vec<u8> = Vec::try_from(b.action_is_pad.to_kind(Kind::Uint8).flatten(0, -1)).unwrap();
    assert_eq!(pads, vec![0, 1]);
    let wrong = EpisodePlan {
        chunk: 3,
        indices: vec![0; 15],
        pad: vec![false; 15],
    };
    let err = TrainingData::new(&ds, &norm, 2, Some(vec![wrong]))
        .unwrap_err()
        .to_string();
    assert!(err.contains("K = 2"), "{err}");
}

#[test]
fn a_tracking_lead_moves_each_target_by_lag_times_the_skipped_motion() {
    let _rng = torch_rng();
    use demospeedup_core::EpisodePlan;
    let ds = toy_dataset(1, 8);
    let norm = Normalizer::from_dataset(&ds, false, ActionNorm::Std).unwrap();
    // K = 2, stride 3: frame t targets t+2 and t+5 (the paper walk from t − 1), padded at 7.
    let (mut indices, mut pad) = (Vec::new(), Vec::new());
    for t in 0..8usize {
        for k in [2, 5] {
            indices.push((t + k).min(7));
            pad.push(t + k > 7);
        }
    }
    let plan = EpisodePlan {
        chunk: 2,
        indices,
        pad,
    };
    let lag = [4.0, 0.0];
    let data = TrainingData::new(&ds, &norm, 2, Some(vec![plan.clone()]))
        .unwrap()
        .with_lead(&ds, &norm, &lag, None)
        .unwrap();
    let b = data.batch(&[(0, 1)]);
    // Frame 1: target 3 with the arm at 1, target 6 with the arm at 4 (one past target 3).
    let e = &ds.episodes[0];
    let q = |t: usize, d: usize| e.state.row(t)[d] as f64;
    let want: Vec<f32> = [(3usize, 1usize), (6, 4)]
        .iter()
        .flat_map(|&(i, x)| {
            let a = e.action.row(i);
            let led = [a[0] as f64 + 4.0 * (q(i, 0) - q(x, 0)), a[1] as f64];
            norm.action.apply_f64(&led)
        })
        .collect();
    let got = Vec::<f32>::try_from(b.action.flatten(0, -1)).unwrap();
    assert!(largest_gap(&got, &want) < 1e-5, "{got:?} vs {want:?}");
    // Dimension 1 (lag 0) is the plan's target unchanged; a lag of 0 everywhere is no lead.
    let plain = TrainingData::new(&ds, &norm, 2, Some(vec![plan.clone()])).unwrap();
    let unled = Vec::<f32>::try_from(plain.batch(&[(0, 1)]).action.flatten(0, -1)).unwrap();
    assert_eq!((got[1], got[3]), (unled[1], unled[3]));
    assert_ne!(got[0], unled[0]);
    let zero = TrainingData::new(&ds, &norm, 2, Some(vec![plan.clone()]))
        .unwrap()
        .with_lead(&ds, &norm, &[0.0, 0.0], None)
        .unwrap();
    let z = Vec::<f32>::try_from(zero.batch(&[(0, 1)]).action.flatten(0, -1)).unwrap();
    assert_eq!(z, unled);
    // Only frames 0–4 led (`casual`): target 3 led, target 6 as planned.
    let only = vec![(0..8).map(|t| t < 5).collect()];
    let some = TrainingData::new(&ds, &norm, 2, Some(vec![plan.clone()]))
        .unwrap()
        .with_lead(&ds, &norm, &lag, Some(only))
        .unwrap();
    let s = Vec::<f32>::try_from(some.batch(&[(0, 1)]).action.flatten(0, -1)).unwrap();
    assert_eq!(
        (s[0], s[1], s[2], s[3]),
        (got[0], got[1], unled[2], unled[3])
    );
    // A lead needs a plan and one lag per action dimension.
    let err = TrainingData::new(&ds, &norm, 2, None)
        .unwrap()
        .with_lead(&ds, &norm, &lag, None)
        .unwrap_err()
        .to_string();
    assert!(err.contains("needs a plan"), "{err}");
}
