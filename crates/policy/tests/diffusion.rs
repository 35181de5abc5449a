//! Diffusion Policy against LeRobot's own implementation (fixtures/diffusion_lerobot, made by
//! scripts/make_diffusion_fixture.py with lerobot 0.4.4), and on toy data: it trains through the
//! shared loop (loss falls, the curve carries its `mse` part), its samples follow their seeds,
//! and every sampler runs.

use std::path::{Path, PathBuf};

use std::collections::BTreeMap;

use demospeedup_policy::act::ActSpec;
use demospeedup_policy::checkpoint::{load_weights, named_variables, read_tensors};
use demospeedup_policy::diffusion::vision::Crop;
use demospeedup_policy::diffusion::{Diffusion, DiffusionConfig, Sampler, VisionConfig};
use demospeedup_policy::normalize::{ActionNorm, Normalizer};
use demospeedup_policy::sample::sample_diffusion_episode;
use demospeedup_policy::train::{
    train, CheckpointDir, EmaConfig, LrSchedule, TrainConfig, TrainingData,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tch::nn::VarStore;
use tch::{Device, Kind, Tensor};
mod common;
use common::{largest_gap, max_diff, torch_rng};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../fixtures/diffusion_lerobot")
        .join(name)
}

/// Both fixture scripts' U-Net: horizon 8, widths 16/32, kernel 5, 8 groups, step embedding 16,
/// FiLM scale, T 100, x̂₀ clipped to ±1, no crop.
fn lerobot_config(sampler: Sampler) -> DiffusionConfig {
    DiffusionConfig {
        horizon: 8,
        down_dims: vec![16, 32],
        kernel_size: 5,
        n_groups: 8,
        diffusion_step_embed_dim: 16,
        use_film_scale_modulation: true,
        num_train_timesteps: 100,
        sampler,
        clip_sample_range: Some(1.0),
        vision: Default::default(),
        n_obs_steps: 1,
    }
}

/// The fixture's network: state 14 + environment state 7, action 14, horizon 8, widths 16/32.
fn lerobot_model(sampler: Sampler) -> (VarStore, Diffusion) {
    let c = lerobot_config(sampler);
    let mut vs = VarStore::new(Device::Cpu);
    let dp = Diffusion::new(vs.root() / "diffusion", &c, ActSpec::state(14, 7, 14)).unwrap();
    load_weights(&mut vs, &fixture("model.safetensors")).unwrap();
    (vs, dp)
}

/// LeRobot 0.4.4's masked loss (the masked sum over every element of `pad`'s `[B, K]` × A)
/// rescaled to our divisor, the valid elements.
fn our_divisor(lerobot: &Tensor, pad: &Tensor) -> Tensor {
    let valid = pad.logical_not().to_kind(Kind::Float).sum(Kind::Float);
    lerobot * (pad.numel() as f64 / valid.double_value(&[]))
}

#[test]
fn parameter_names_and_shapes_are_lerobots() {
    let (vs, _dp) = lerobot_model(Sampler::Ddim {
        steps: 10,
        eta: 0.0,
    });
    common::assert_names_and_shapes_match(&vs, &fixture("model.safetensors"));
}

#[test]
fn network_loss_and_samplers_match_lerobot() {
    let io = read_tensors(&fixture("io.safetensors")).unwrap();
    let t = |k: &str| io[k].shallow_clone();
    let close = |what: &str, ours: &Tensor, theirs: &Tensor, tol: f64| {
        assert_eq!(ours.size(), theirs.size(), "{what}");
        let d = max_diff(ours, theirs);
        assert!(d < tol, "{what}: max |ours − LeRobot| = {d}");
    };
    let (_vs, dp) = lerobot_model(Sampler::Ddim {
        steps: 10,
        eta: 0.0,
    });
    let cond = dp.condition(&t("state"), Some(&t("env_state")), None, Crop::Centre);
    let ab: Vec<f32> = dp.alphas_cumprod().iter().map(|&v| v as f32).collect();
    close("ᾱ", &Tensor::from_slice(&ab), &t("alphas_cumprod"), 1e-6);
    tch::no_grad(|| {
        // unet(x, t, cond), one timestep per row (0, 37, 99).
        let eps = dp.denoise(&t("unet_x"), &t("unet_t"), &cond);
        close("unet", &eps, &t("unet_out"), 1e-5);
        // The loss with the noise and timesteps fixed.
        let steps: Vec<i64> = Vec::<i64>::try_from(&t("loss_t")).unwrap();
        let pad = t("action_is_pad").to_kind(Kind::Bool);
        let none = pad.zeros_like();
        let ours = dp.loss(&t("action"), &cond, &t("loss_eps"), &steps, &none);
        close("loss", &ours.view([1]), &t("loss_unmasked"), 1e-5);
        let ours = dp.loss(&t("action"), &cond, &t("loss_eps"), &steps, &pad);
        let rescaled = our_divisor(&t("loss_masked"), &pad);
        close("masked loss", &ours.view([1]), &rescaled, 1e-5);
        // A whole DDIM generation (10 steps) from a fixed x_T.
        let mut first = Some(t("ddim_xT"));
        let out = dp.sample(&cond, &mut |_| first.take().expect("DDIM draws only x_T"));
        close("DDIM", &out, &t("ddim_out"), 1e-5);
    });
    // A whole DDPM generation (100 steps), fed the noise LeRobot drew at each step.
    let (_vs, dp) = lerobot_model(Sampler::Ddpm);
    let mut draws = std::iter::once(t("ddpm_xT")).chain(t("ddpm_noise").unbind(0));
    let out = dp.sample(&cond, &mut |_| draws.next().expect("x_T and 100 draws"));
    close("DDPM", &out, &t("ddpm_out"), 1e-5);
}

#[test]
fn two_observation_steps_match_lerobot() {
    // fixtures/diffusion_lerobot_obs2: the same U-Net with n_obs_steps 2, LeRobot's own weights.
    let dir = fixture("").with_file_name("diffusion_lerobot_obs2");
    let io = read_tensors(&dir.join("io.safetensors")).unwrap();
    let t = |k: &str| io[k].shallow_clone();
    let c = DiffusionConfig {
        n_obs_steps: 2,
        ..lerobot_config(Sampler::Ddim {
            steps: 10,
            eta: 0.0,
        })
    };
    assert_eq!((c.history(), c.chunk()), (1, 7));
    let mut vs = VarStore::new(Device::Cpu);
    let dp = Diffusion::new(vs.root() / "diffusion", &c, ActSpec::state(14, 7, 14)).unwrap();
    common::assert_names_and_shapes_match(&vs, &dir.join("model.safetensors"));
    load_weights(&mut vs, &dir.join("model.safetensors")).unwrap();
    let step = |i: i64| demospeedup_policy::train::Obs {
        state: t("state").select(1, i),
        env_state: Some(t("env_state").select(1, i)),
        images: None,
    };
    let (before, now) = (step(0), step(1));
    let cond = dp.condition_window(&[&before, &now], Crop::Centre);
    assert!(max_diff(&cond, &t("cond")) < 1e-6, "the condition's order");
    tch::no_grad(|| {
        let eps = dp.denoise(&t("unet_x"), &t("unet_t"), &cond);
        assert!(max_diff(&eps, &t("unet_out")) < 1e-5);
        let steps: Vec<i64> = Vec::<i64>::try_from(&t("loss_t")).unwrap();
        let pad = t("action_is_pad").to_kind(Kind::Bool);
        let ours = dp.loss(&t("action"), &cond, &t("loss_eps"), &steps, &pad);
        assert!(max_diff(&ours.view([1]), &our_divisor(&t("loss_masked"), &pad)) < 1e-5);
        // `sample` keeps the window from the current step on, as `generate_actions` does.
        let mut first = Some(t("ddim_xT"));
        let out = dp.sample(&cond, &mut |shape| {
            assert_eq!(shape, [3, 8, 14], "noise for the whole window");
            first.take().expect("DDIM draws only x_T")
        });
        assert_eq!(out.size(), [3, 7, 14]);
        assert!(max_diff(&out, &t("ddim_actions")) < 1e-5);
        assert!(max_diff(&out, &t("ddim_out").narrow(1, 1, 7)) < 1e-5);
    });
}

fn image_fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../fixtures/diffusion_lerobot_image")
        .join(name)
}

/// The image fixture's network (scripts/make_diffusion_image_fixture.py): state 14, two 52×75
/// cameras cropped to 45×70, 4 keypoints, environment state 7, action 14, horizon 8.
fn lerobot_image_model(scratch: &Path) -> (VarStore, Diffusion) {
    let c = DiffusionConfig {
        vision: VisionConfig {
            crop_shape: Some((45, 70)),
            crop_is_random: true,
            spatial_softmax_num_keypoints: 4,
        },
        ..lerobot_config(Sampler::Ddim {
            steps: 10,
            eta: 0.0,
        })
    };
    let spec = ActSpec {
        n_cameras: 2,
        image_height: 52,
        image_width: 75,
        ..ActSpec::state(14, 7, 14)
    };
    let mut vs = VarStore::new(Device::Cpu);
    let dp = Diffusion::new(vs.root() / "diffusion", &c, spec).unwrap();
    common::load_hashed_weights(
        &mut vs,
        &image_fixture(""),
        "diffusion.rgb_encoder.backbone.",
        scratch,
    );
    (vs, dp)
}

#[test]
fn image_parameter_names_and_shapes_are_lerobots() {
    let _rng = torch_rng();
    let dir = tempfile::tempdir().unwrap();
    let (vs, _dp) = lerobot_image_model(dir.path());
    let ours: BTreeMap<String, Vec<i64>> = named_variables(&vs)
        .into_iter()
        .map(|(n, t)| (n, t.size()))
        .collect();
    let theirs: BTreeMap<String, Vec<i64>> =
        serde_json::from_str(&std::fs::read_to_string(image_fixture("names.json")).unwrap())
            .unwrap();
    assert_eq!(ours, theirs);
    // GroupNorm in the backbone (no running statistics), the keypoint grid saved as a buffer.
    assert!(ours.contains_key("diffusion.rgb_encoder.backbone.7.1.bn2.weight"));
    assert!(!ours.contains_key("diffusion.rgb_encoder.backbone.7.1.bn2.running_var"));
    assert_eq!(ours["diffusion.rgb_encoder.pool.pos_grid"], [6, 2]);
}

#[test]
fn camera_encoder_condition_loss_and_sampler_match_lerobot() {
    let _rng = torch_rng();
    let dir = tempfile::tempdir().unwrap();
    let (_vs, dp) = lerobot_image_model(dir.path());
    let io = read_tensors(&image_fixture("io.safetensors")).unwrap();
    let t = |k: &str| io[k].shallow_clone();
    let close = |what: &str, ours: &Tensor, theirs: &Tensor, tol: f64| {
        assert_eq!(ours.size(), theirs.size(), "{what}");
        let d = max_diff(ours, theirs);
        assert!(d < tol, "{what}: max |ours − LeRobot| = {d}");
    };
    tch::no_grad(|| {
        // LeRobot's eval mode: the centre crop (rows 4.., columns 2..: round(2.5) = 2).
        let cond = dp.condition(
            &t("state"),
            Some(&t("env_state")),
            Some(&t("images")),
            Crop::Centre,
        );
        // [state 14 | top 8 | left 8 | env 7].
        close(
            "camera features",
            &cond.narrow(1, 14, 16),
            &t("features").view([2, 16]),
            1e-5,
        );
        close("condition", &cond, &t("cond"), 1e-5);
        let eps = dp.denoise(&t("unet_x"), &t("unet_t"), &cond);
        close("unet", &eps, &t("unet_out"), 1e-5);
        let steps: Vec<i64> = Vec::<i64>::try_from(&t("loss_t")).unwrap();
        let none = Tensor::zeros([2, 8], (Kind::Bool, Device::Cpu));
        let loss = dp.loss(&t("action"), &cond, &t("loss_eps"), &steps, &none);
        close("loss", &loss.view([1]), &t("loss"), 1e-5);
        let mut first = Some(t("ddim_xT"));
        let out = dp.sample(&cond, &mut |_| first.take().expect("DDIM draws only x_T"));
        close("DDIM", &out, &t("ddim_out"), 1e-5);
    });
}

fn tiny(sampler: Sampler) -> DiffusionConfig {
    DiffusionConfig {
        horizon: 8,
        down_dims: vec![16, 32],
        kernel_size: 3,
        n_groups: 8,
        diffusion_step_embed_dim: 16,
        num_train_timesteps: 20,
        sampler,
        ..DiffusionConfig::cpu()
    }
}

/// `steps` steps of batch 16 at lr 3e-3 through the shared loop, validated three times,
/// checkpoints under `dir`.
fn fit(
    dp: &Diffusion,
    vs: &mut VarStore,
    data: &TrainingData,
    steps: usize,
    dir: &Path,
) -> demospeedup_policy::train::TrainState {
    let cfg = TrainConfig {
        steps,
        batch_size: 16,
        lr: 3e-3,
        val_every: steps / 3,
        checkpoint_every: 60,
        ..TrainConfig::default()
    };
    let ck = CheckpointDir(dir.join("checkpoints"));
    train(dp, vs, data, &cfg, &ck, false, &mut |_| {}).unwrap()
}

#[test]
fn trains_through_the_shared_loop() {
    let _rng = torch_rng();
    tch::manual_seed(0);
    let ds = common::toy_dataset(4, 40);
    let norm = Normalizer::from_dataset(&ds, true, ActionNorm::Std).unwrap();
    let data = TrainingData::new(&ds, &norm, 8, None).unwrap();
    let mut vs = VarStore::new(Device::Cpu);
    let dp = Diffusion::new(
        vs.root() / "diffusion",
        &tiny(Sampler::Ddim { steps: 5, eta: 0.0 }),
        ActSpec::of(&norm),
    )
    .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let st = fit(&dp, &mut vs, &data, 120, dir.path());
    let first = st.history.first().unwrap();
    let last = st.history.last().unwrap();
    assert!(last.train_loss < first.train_loss * 0.7, "{:?}", st.history);
    // The curve carries the family's own part, and it is the total (MSE is the whole loss).
    assert_eq!(last.part("mse"), Some(last.train_loss));
    assert!(last.part("kld").is_none());
    assert!(dir
        .path()
        .join("checkpoints/last/model.safetensors")
        .is_file());
}

#[test]
fn samples_follow_their_noise_for_every_sampler() {
    let _rng = torch_rng();
    for sampler in [Sampler::Ddim { steps: 4, eta: 0.0 }, Sampler::Ddpm] {
        tch::manual_seed(1);
        let vs = VarStore::new(Device::Cpu);
        let dp = Diffusion::new(
            vs.root() / "diffusion",
            &tiny(sampler),
            ActSpec::state(5, 0, 2),
        )
        .unwrap();
        let cond = Tensor::randn([3, 5], (Kind::Float, Device::Cpu));
        let draw = |seed: u64| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let mut noise = |shape: &[i64]| {
                let n: i64 = shape.iter().product();
                demospeedup_policy::train::normals(&mut rng, n as usize, 1).view(shape)
            };
            dp.sample(&cond, &mut noise)
        };
        let (a, b, c) = (draw(7), draw(7), draw(8));
        assert_eq!(a.size(), vec![3, 8, 2]);
        assert!(a.equal(&b), "{sampler:?}: same noise, other samples");
        assert!(!a.equal(&c), "{sampler:?}: other noise, same samples");
        // x̂₀ is clipped to ±1 at every step, and the last step returns x̂₀.
        assert!(a.abs().max().double_value(&[]) <= 1.0 + 1e-6);
    }
}

#[test]
fn settings_the_network_cannot_run_are_refused() {
    let vs = VarStore::new(Device::Cpu);
    for (c, field) in [
        (
            DiffusionConfig {
                horizon: 6,
                ..tiny(Sampler::Ddpm)
            },
            "horizon",
        ),
        (
            DiffusionConfig {
                down_dims: vec![12],
                ..tiny(Sampler::Ddpm)
            },
            "down_dims",
        ),
        (
            tiny(Sampler::Ddim {
                steps: 50,
                eta: 0.0,
            }),
            "sampler.steps",
        ),
    ] {
        let e = Diffusion::new(vs.root() / "d", &c, ActSpec::state(5, 0, 2))
            .unwrap_err()
            .to_string();
        assert!(e.contains(field), "{e}");
    }
    // Cameras: a crop larger than the image, and images ResNet18 shrinks to one pixel.
    let camera = |h, w| ActSpec {
        n_cameras: 1,
        image_height: h,
        image_width: w,
        ..ActSpec::state(5, 0, 2)
    };
    let cropped = |crop| DiffusionConfig {
        vision: VisionConfig {
            crop_shape: Some(crop),
            ..VisionConfig::default()
        },
        ..tiny(Sampler::Ddpm)
    };
    for (c, s, needle) in [
        (
            cropped((50, 10)),
            camera(48, 64),
            "at most the images' 48×64",
        ),
        (tiny(Sampler::Ddpm), camera(24, 32), "1×1 feature map"),
        (cropped((30, 30)), camera(48, 64), "1×1 feature map"),
    ] {
        let e = Diffusion::new(vs.root() / "c", &c, s)
            .unwrap_err()
            .to_string();
        assert!(e.contains(needle), "{e}");
    }
    assert!(Diffusion::new(vs.root() / "ok", &tiny(Sampler::Ddpm), camera(24, 40)).is_ok());
}

/// Trains the tiny network on toy data with `cfg` into `dir`.
fn tiny_dp_run(
    dir: &Path,
    cfg: &TrainConfig,
    resume: bool,
) -> demospeedup_policy::train::TrainState {
    tch::manual_seed(3);
    let ds = common::toy_dataset(4, 30);
    let norm = Normalizer::from_dataset(&ds, true, ActionNorm::MinMax).unwrap();
    let data = TrainingData::new(&ds, &norm, 8, None).unwrap();
    let mut vs = VarStore::new(Device::Cpu);
    let dp = Diffusion::new(
        vs.root() / "diffusion",
        &tiny(Sampler::Ddim { steps: 4, eta: 0.0 }),
        ActSpec::of(&norm),
    )
    .unwrap();
    let ck = CheckpointDir(dir.join("checkpoints"));
    train(&dp, &mut vs, &data, cfg, &ck, resume, &mut |_| {}).unwrap()
}

/// `steps` with Diffusion Policy's optimiser (β 0.95, cosine with 4 warm-up steps, EMA). The
/// warm-up does not depend on the run's length, so a 4-step run is the first half of an 8-step
/// one: a stand-in for a kill at step 4.
fn tiny_dp_train(dir: &Path, steps: usize, resume: bool) -> demospeedup_policy::train::TrainState {
    let cfg = TrainConfig {
        steps,
        batch_size: 8,
        lr: 1e-3,
        weight_decay: 1e-6,
        betas: [0.95, 0.999],
        lr_schedule: LrSchedule::Cosine { warmup_steps: 4 },
        ema: Some(EmaConfig::chi()),
        val_every: 2,
        checkpoint_every: 2,
        ..TrainConfig::default()
    };
    tiny_dp_run(dir, &cfg, resume)
}

fn weights(path: &Path) -> Vec<(String, Tensor)> {
    let mut v: Vec<_> = read_tensors(path).unwrap().into_iter().collect();
    v.sort_by(|a, b| a.0.cmp(&b.0));
    v
}

#[test]
fn the_moving_average_is_chis_and_resumes_exactly() {
    let _rng = torch_rng();
    // Three updates with a constant rate: the average is w₂ after the first two (decay 0),
    // then d·w₂ + (1 − d)·w₃ with d = 1 − 2^−0.75.
    let two = tempfile::tempdir().unwrap();
    let three = tempfile::tempdir().unwrap();
    let run = |dir: &Path, steps: usize| {
        let cfg = TrainConfig {
            steps,
            batch_size: 8,
            lr: 1e-2,
            ema: Some(EmaConfig::chi()),
            val_every: 1,
            checkpoint_every: 1,
            ..TrainConfig::default()
        };
        tiny_dp_run(dir, &cfg, false);
    };
    run(two.path(), 2);
    run(three.path(), 3);
    let last = |d: &Path, f: &str| weights(&d.join("checkpoints/last").join(f));
    let w2 = last(two.path(), "train.safetensors");
    assert_eq!(
        w2.iter().map(|p| &p.0).collect::<Vec<_>>(),
        last(two.path(), "model.safetensors")
            .iter()
            .map(|p| &p.0)
            .collect::<Vec<_>>()
    );
    for ((_, a), (_, b)) in w2.iter().zip(last(two.path(), "model.safetensors")) {
        assert!(a.equal(&b), "after two updates the average is the weights");
    }
    let d = 1.0 - 2f64.powf(-0.75);
    let w3 = last(three.path(), "train.safetensors");
    let avg = last(three.path(), "model.safetensors");
    let mut moved = false;
    for (((name, a2), (_, a3)), (_, e)) in w2.iter().zip(&w3).zip(&avg) {
        let want = a2 * d + a3 * (1.0 - d);
        assert!(max_diff(e, &want) < 1e-6, "{name}: {}", max_diff(e, &want));
        moved |= !a2.equal(a3);
    }
    assert!(moved, "the third update changed the weights");

    // Killed after 4 of 8 steps and resumed: the weights, the average, the optimiser and the
    // curve are those of one uninterrupted run.
    let whole = tempfile::tempdir().unwrap();
    let parts = tempfile::tempdir().unwrap();
    let a = tiny_dp_train(whole.path(), 8, false);
    tiny_dp_train(parts.path(), 4, false);
    let b = tiny_dp_train(parts.path(), 8, true);
    assert_eq!(a, b);
    for f in [
        "train.safetensors",
        "model.safetensors",
        "optimizer.safetensors",
    ] {
        let (x, y) = (last(whole.path(), f), last(parts.path(), f));
        assert_eq!(x.len(), y.len());
        for ((n, p), (_, q)) in x.iter().zip(&y) {
            assert!(p.equal(q), "{f} {n}");
        }
    }
    for ((n, p), (_, q)) in weights(&whole.path().join("checkpoints/best/model.safetensors"))
        .iter()
        .zip(weights(
            &parts.path().join("checkpoints/best/model.safetensors"),
        ))
    {
        assert!(p.equal(&q), "best {n}");
    }
}

#[test]
fn samples_do_not_depend_on_the_batching() {
    let _rng = torch_rng();
    tch::manual_seed(4);
    let ds = common::toy_dataset(2, 40);
    let norm = Normalizer::from_dataset(&ds, true, ActionNorm::MinMax).unwrap();
    let data = TrainingData::new(&ds, &norm, 8, None).unwrap();
    let vs = VarStore::new(Device::Cpu);
    let dp = Diffusion::new(
        vs.root() / "diffusion",
        &tiny(Sampler::Ddim { steps: 4, eta: 0.0 }),
        ActSpec::of(&norm),
    )
    .unwrap();
    let one = sample_diffusion_episode(&dp, &data, 1, 3, 1, 9).unwrap();
    let many = sample_diffusion_episode(&dp, &data, 1, 3, 32, 9).unwrap();
    let again = sample_diffusion_episode(&dp, &data, 1, 3, 32, 9).unwrap();
    let other = sample_diffusion_episode(&dp, &data, 1, 3, 32, 10).unwrap();
    assert_eq!(one.as_slice().len(), 40 * 3 * 8 * 2);
    let d = largest_gap(one.as_slice(), many.as_slice());
    assert!(d < 1e-5, "frames per batch 1 vs 32: {d}");
    assert_eq!(many.as_slice(), again.as_slice(), "same seed, same samples");
    assert_ne!(many.as_slice(), other.as_slice());
}

/// `n_obs_steps` 2: each frame's batch carries the step before it (frame 0 stands in for the
/// step before frame 0, whose target is padding), the targets start one step back, the
/// condition is twice as wide, the loss falls, and labelling sees the window and returns chunks
/// of H − 1 from each frame on, whatever the batching.
#[test]
fn two_observation_steps_train_and_label() {
    let _rng = torch_rng();
    tch::manual_seed(5);
    let ds = common::toy_dataset(3, 30);
    let norm = Normalizer::from_dataset(&ds, true, ActionNorm::MinMax).unwrap();
    let data = TrainingData::new(&ds, &norm, 7, None)
        .unwrap()
        .with_history(1);
    let b = data.batch(&[(0, 0), (1, 3), (2, 29)]);
    assert_eq!(b.history.len(), 1);
    assert_eq!(b.action.size(), [3, 8, 2]);
    let now = TrainingData::new(&ds, &norm, 8, None).unwrap();
    let raw = now.batch(&[(0, 0), (1, 2), (2, 28), (1, 3)]);
    let row = |t: &Tensor, i: i64| t.get(i);
    // The history's observations: frame 0 for frame 0, else the frame before.
    assert_eq!(b.history[0].state.get(0), raw.obs.state.get(0));
    assert_eq!(b.history[0].state.get(1), raw.obs.state.get(1));
    assert_eq!(b.history[0].state.get(2), raw.obs.state.get(2));
    assert_eq!(b.obs.state.get(1), raw.obs.state.get(3));
    // The window of targets: the step before (padding before frame 0), then 7 from now.
    let pad: Vec<u8> = Vec::try_from(b.action_is_pad.to_kind(Kind::Uint8).flatten(0, -1)).unwrap();
    assert_eq!(&pad[..8], &[1, 0, 0, 0, 0, 0, 0, 0]);
    assert_eq!(&pad[8..16], &[0; 8]);
    assert_eq!(
        &pad[16..24],
        &[0, 0, 1, 1, 1, 1, 1, 1],
        "frame 29 of 30: a 28, a 29, then padding"
    );
    assert_eq!(
        row(&b.action, 1),
        row(&raw.action, 1),
        "frame 3's window is frame 2's chunk"
    );
    assert_eq!(
        row(&b.action, 2).narrow(0, 0, 2),
        row(&raw.action, 2).narrow(0, 0, 2)
    );

    // On a plan (stride 4 from frames 0–3, then 2): the step before frame 6 is frame 2, the
    // earliest whose walk reaches 6; on the walk alone (0, 4, 6, …) it is the walk's frame 4.
    let plan = |_| {
        let (mut indices, mut pad) = (Vec::new(), Vec::new());
        for s in 0..30 {
            let r = if s < 4 { 4 } else { 2 };
            for j in 0..7 {
                indices.push((s + r - 1 + j * r).min(29));
                pad.push(s + r - 1 + j * r > 29);
            }
        }
        demospeedup_core::EpisodePlan {
            chunk: 7,
            indices,
            pad,
        }
    };
    let plans: Vec<_> = (0..3).map(plan).collect();
    let walk = plans[0].walk_observations();
    assert_eq!(&walk[..4], &[0, 4, 6, 8]);
    let planned = TrainingData::new(&ds, &norm, 7, Some(plans.clone())).unwrap();
    let on_plan = planned.with_history(1).batch(&[(0, 6)]);
    let on_walk = TrainingData::new(&ds, &norm, 7, Some(plans))
        .unwrap()
        .with_frames(vec![walk; 3])
        .unwrap()
        .with_history(1)
        .batch(&[(0, 6)]);
    let raw_frames = now.batch(&[(0, 2), (0, 4)]);
    let raw_at = |t: i64| raw_frames.obs.state.get(t);
    assert_eq!(on_plan.history[0].state.get(0), raw_at(0));
    assert_eq!(on_walk.history[0].state.get(0), raw_at(1));
    // Both past targets are the first of the step's own chunk: frame 5 (2 + 4 − 1, 4 + 2 − 1).
    let first = |b: &demospeedup_policy::train::Batch| b.action.get(0).get(0);
    assert_eq!(first(&on_plan), now.batch(&[(0, 5)]).action.get(0).get(0));
    assert_eq!(first(&on_plan), first(&on_walk));

    let config = DiffusionConfig {
        n_obs_steps: 2,
        ..tiny(Sampler::Ddim { steps: 4, eta: 0.0 })
    };
    let mut vs = VarStore::new(Device::Cpu);
    let dp = Diffusion::new(vs.root() / "diffusion", &config, ActSpec::of(&norm)).unwrap();
    let widths: BTreeMap<String, Vec<i64>> = named_variables(&vs)
        .into_iter()
        .map(|(n, t)| (n, t.size()))
        .collect();
    let film = "diffusion.unet.mid_modules.0.cond_encoder.1.weight";
    // FiLM sees the step embedding (16) and two steps of state 3 + environment state 2.
    assert_eq!(widths[film][1], 16 + 2 * (3 + 2), "{:?}", widths[film]);
    let dir = tempfile::tempdir().unwrap();
    let st = fit(&dp, &mut vs, &data, 60, dir.path());
    let (first, last) = (st.history.first().unwrap(), st.history.last().unwrap());
    assert!(last.train_loss < first.train_loss, "{:?}", st.history);

    let one = sample_diffusion_episode(&dp, &data, 1, 2, 1, 3).unwrap();
    let many = sample_diffusion_episode(&dp, &data, 1, 2, 32, 3).unwrap();
    assert_eq!((one.frames(), one.samples(), one.chunk()), (30, 2, 7));
    assert!(largest_gap(one.as_slice(), many.as_slice()) < 1e-5);
    // Labelling data without the history is refused, not misread.
    let err = sample_diffusion_episode(&dp, &now, 1, 2, 32, 3).unwrap_err();
    assert!(err.to_string().contains("2 observation steps"), "{err}");
}

/// On a camera (48×64, cropped to 43×57 at a random place per training batch): it trains through
/// the shared loop with the backbone's GroupNorm and convolutions moving, validation uses the
/// centre crop, and its samples see the image (frames differ only by it), whatever the batching.
#[test]
fn trains_and_samples_on_images() {
    let _rng = torch_rng();
    tch::manual_seed(5);
    let dir = tempfile::tempdir().unwrap();
    let ds = common::image_dataset(48, 64, 3, 12);
    let norm = Normalizer::from_dataset(&ds, false, ActionNorm::MinMax)
        .unwrap()
        .with_cameras(&ds, &["top".into()])
        .unwrap();
    let data = TrainingData::new(&ds, &norm, 8, None).unwrap();
    let spec = ActSpec::of(&norm);
    assert_eq!(
        (spec.n_cameras, spec.image_height, spec.image_width),
        (1, 48, 64)
    );
    let c = DiffusionConfig {
        vision: VisionConfig {
            crop_shape: VisionConfig::crop_for((48, 64), 0.9),
            spatial_softmax_num_keypoints: 4,
            ..VisionConfig::default()
        },
        ..tiny(Sampler::Ddim { steps: 3, eta: 0.0 })
    };
    assert_eq!(c.vision.crop_shape, Some((43, 57)));
    let mut vs = VarStore::new(Device::Cpu);
    let dp = Diffusion::new(vs.root() / "diffusion", &c, spec).unwrap();
    let before: BTreeMap<String, Tensor> = named_variables(&vs)
        .into_iter()
        .map(|(n, t)| (n, t.detach().copy()))
        .collect();
    let vars = vs.variables();
    // The image reaches the condition and the chunk, at the initial weights (the keypoint logits
    // start small, so the soft-argmax is near uniform; this toy's 30 fast steps flatten it
    // more): the same frame with other pixels (noise) changes the camera's features, not the
    // state's columns, and the chunk from the same x_T.
    let o = data.observation_window(0, 0..1).pop().unwrap();
    let images = o.images.unwrap();
    let cond =
        |img: &Tensor| tch::no_grad(|| dp.condition(&o.state, None, Some(img), Crop::Centre));
    let (first, last) = (cond(&images), cond(&images.randn_like()));
    assert!(
        first.narrow(1, 0, 2).equal(&last.narrow(1, 0, 2)),
        "same state"
    );
    assert!(max_diff(&first, &last) > 1e-3, "the image features differ");
    let x_t = Tensor::randn([1, 8, 2], (Kind::Float, Device::Cpu));
    let chunk = |c: &Tensor| dp.sample(c, &mut |_| x_t.shallow_clone());
    assert!(max_diff(&chunk(&first), &chunk(&last)) > 1e-5);
    let cfg = TrainConfig {
        steps: 30,
        batch_size: 8,
        lr: 3e-3,
        val_fraction: 0.0,
        val_every: 10,
        checkpoint_every: 30,
        seed: 2,
        ..TrainConfig::default()
    };
    let ck = CheckpointDir(dir.path().join("ck"));
    let st = train(&dp, &mut vs, &data, &cfg, &ck, false, &mut |_| {}).unwrap();
    let losses: Vec<f64> = st.history.iter().map(|p| p.train_loss).collect();
    assert!(losses.last() < losses.first(), "{losses:?}");
    for name in [
        "diffusion.rgb_encoder.backbone.0.weight",
        "diffusion.rgb_encoder.backbone.4.0.bn1.weight",
        "diffusion.rgb_encoder.pool.nets.weight",
        "diffusion.rgb_encoder.out.weight",
    ] {
        assert!(
            max_diff(&vars[name], &before[name]) > 0.0,
            "{name} did not train"
        );
    }
    let grid = "diffusion.rgb_encoder.pool.pos_grid";
    assert!(
        vars[grid].equal(&before[grid]),
        "the keypoint grid is a buffer"
    );
    let one = sample_diffusion_episode(&dp, &data, 0, 2, 1, 4).unwrap();
    let many = sample_diffusion_episode(&dp, &data, 0, 2, 12, 4).unwrap();
    let d = largest_gap(one.as_slice(), many.as_slice());
    assert!(d < 1e-5, "frames per batch 1 vs 12: {d}");
}
