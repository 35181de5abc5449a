//! ACT with a camera: the ResNet18 backbone and the image tokens against LeRobot
//! (fixtures/act_lerobot_image, made by scripts/make_act_image_fixture.py with lerobot 0.4.4),
//! pretrained-weight loading, image normalisation, and training / sampling on images.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use demospeedup_policy::act::{Act, ActConfig, ActSpec, Preset};
use demospeedup_policy::checkpoint::{named_variables, read_tensors, save_tensors};
use demospeedup_policy::normalize::{ActionNorm, Normalizer};
use demospeedup_policy::resnet::ResNet18;
use demospeedup_policy::sample::sample_episode;
use demospeedup_policy::train::{train, CheckpointDir, TrainConfig, TrainingData};
mod common;
use common::{backbone_value, largest_gap, max_diff, tiny_config, torch_rng};
use tch::nn::VarStore;
use tch::{Device, Kind, Tensor};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../fixtures/act_lerobot_image")
        .join(name)
}

fn image_spec(state: usize, env: usize, action: usize, h: usize, w: usize) -> ActSpec {
    ActSpec {
        n_cameras: 1,
        image_height: h,
        image_width: w,
        ..ActSpec::state(state, env, action)
    }
}

fn lerobot_config() -> (ActConfig, ActSpec) {
    let c = ActConfig {
        chunk_size: 5,
        dim_model: 32,
        n_heads: 4,
        dim_feedforward: 64,
        n_encoder_layers: 1,
        n_decoder_layers: 1,
        n_vae_encoder_layers: 1,
        latent_dim: 8,
        dropout: 0.0,
        ..ActConfig::preset(Preset::Cpu)
    };
    (c, image_spec(14, 0, 14, 64, 96))
}

#[test]
fn image_parameter_names_and_shapes_are_lerobots() {
    let _rng = torch_rng();
    let (c, s) = lerobot_config();
    let vs = VarStore::new(Device::Cpu);
    let _act = Act::new(vs.root() / "model", &c, s).unwrap();
    let ours: BTreeMap<String, Vec<i64>> = named_variables(&vs)
        .into_iter()
        .map(|(n, t)| (n, t.size()))
        .collect();
    let text = std::fs::read_to_string(fixture("names.json")).unwrap();
    let theirs: BTreeMap<String, Vec<i64>> = serde_json::from_str(&text).unwrap();
    assert_eq!(ours, theirs);
    assert!(ours.contains_key("model.backbone.layer4.1.bn2.running_var"));
    assert!(ours.contains_key("model.encoder_img_feat_input_proj.weight"));
}

#[test]
fn image_forward_matches_lerobot() {
    let _rng = torch_rng();
    let dir = tempfile::tempdir().unwrap();
    let (c, s) = lerobot_config();
    let mut vs = VarStore::new(Device::Cpu);
    let act = Act::new(vs.root() / "model", &c, s).unwrap();
    common::load_hashed_weights(&mut vs, &fixture(""), "model.backbone.", dir.path());
    let io = read_tensors(&fixture("io.safetensors")).unwrap();
    let t = |k: &str| io[k].shallow_clone();
    let pad = t("action_is_pad").to_kind(Kind::Bool);
    let img = t("image");
    assert_eq!(img.size(), vec![2, 1, 3, 64, 96]);
    tch::no_grad(|| {
        let z = act.zero_latent(2, Device::Cpu);
        let chunk = act.decode(&t("state"), None, Some(&img), &z, false);
        assert_eq!(chunk.size(), vec![2, 5, 14]);
        let d = max_diff(&chunk, &t("chunk_eval"));
        assert!(d < 1e-4, "eval chunk differs from LeRobot's by {d}");
        let out = act.forward(
            &t("state"),
            None,
            Some(&img),
            &t("action"),
            &pad,
            &t("eps"),
            true,
        );
        assert!(max_diff(out.mu.as_ref().unwrap(), &t("mu")) < 1e-5);
        assert!(max_diff(out.log_sigma_x2.as_ref().unwrap(), &t("log_sigma_x2")) < 1e-5);
        let d = max_diff(&out.chunk, &t("chunk_train"));
        assert!(d < 1e-4, "train chunk differs by {d}");
        let l = act.loss(&out, &t("action"), &pad, 1.0);
        assert!((l.l1 - t("l1_loss").double_value(&[0])).abs() < 1e-4);
        assert!((l.kld - t("kld_loss").double_value(&[0])).abs() < 1e-4);
        assert!((l.loss.double_value(&[]) - t("loss").double_value(&[0])).abs() < 1e-3);

        // The image matters, and the shared-observation path (labelling) is the tiled one.
        let other = act.decode(&t("state"), None, Some(&(&img * 0.5)), &z, false);
        assert!(max_diff(&other, &chunk) > 1e-3);
        let obs = act.observe(&t("state"), None, Some(&img));
        let zs = Tensor::randn([6, 8], tch::kind::FLOAT_CPU);
        let shared = act.decode_observed(&obs, &zs, false);
        let tiled = act.decode(
            &t("state").repeat_interleave_self_int(3, 0, None),
            None,
            Some(&img.repeat_interleave_self_int(3, 0, None)),
            &zs,
            false,
        );
        assert!(max_diff(&shared, &tiled) < 1e-5);
    });
}

#[test]
fn pretrained_backbone_loads_by_torchvision_names() {
    let _rng = torch_rng();
    let dir = tempfile::tempdir().unwrap();
    let vs = VarStore::new(Device::Cpu);
    let net = ResNet18::new(vs.root() / "backbone");
    // A torchvision-style file: bare names, an `fc` head and `num_batches_tracked` to ignore.
    let mut file: Vec<(String, Tensor)> = net
        .named_tensors()
        .iter()
        .enumerate()
        .map(|(k, (n, t))| (n.clone(), backbone_value(n, &t.size(), k as u64)))
        .collect();
    file.push((
        "fc.weight".into(),
        Tensor::zeros([1000, 512], tch::kind::FLOAT_CPU),
    ));
    file.push((
        "bn1.num_batches_tracked".into(),
        Tensor::from_slice(&[0i64]),
    ));
    let path = dir.path().join("resnet18.safetensors");
    save_tensors(&path, &file).unwrap();
    net.load_torchvision(&path).unwrap();
    for ((n, ours), (_, want)) in net.named_tensors().iter().zip(&file) {
        assert_eq!(max_diff(ours, want), 0.0, "{n}");
    }
    // A missing tensor and a wrong shape are named.
    let broken: Vec<(String, Tensor)> = file
        .iter()
        .filter(|(n, _)| n != "layer3.1.conv2.weight")
        .map(|(n, t)| (n.clone(), t.shallow_clone()))
        .collect();
    save_tensors(&path, &broken).unwrap();
    let err = net.load_torchvision(&path).unwrap_err().to_string();
    assert!(
        err.contains("layer3.1.conv2.weight") && err.contains("resnet18.safetensors"),
        "{err}"
    );
    let mut wrong = broken;
    wrong.push((
        "layer3.1.conv2.weight".into(),
        Tensor::zeros([3, 3], tch::kind::FLOAT_CPU),
    ));
    save_tensors(&path, &wrong).unwrap();
    let err = net.load_torchvision(&path).unwrap_err().to_string();
    assert!(err.contains("expected shape [256, 256, 3, 3]"), "{err}");
}

const H: usize = 32;
const W: usize = 32;

#[test]
fn images_are_normalised_with_imagenet_statistics() {
    let ds = common::image_dataset(H, W, 2, 6);
    let norm = Normalizer::from_dataset(&ds, false, ActionNorm::Std)
        .unwrap()
        .with_cameras(&ds, &["top".into()])
        .unwrap();
    let img = norm.images.as_ref().unwrap();
    assert_eq!((img.height, img.width), (H, W));
    assert_eq!(ActSpec::of(&norm), image_spec(2, 0, 2, H, W));
    // One 1×1 pixel (255, 0, 128): ((x/255) − mean) / std per channel, channel-first.
    let one = demospeedup_policy::normalize::ImageNorm {
        height: 1,
        width: 1,
        ..img.clone()
    };
    let t = one.tensor(&[255, 0, 128], 1);
    assert_eq!(t.size(), vec![1, 1, 3, 1, 1]);
    let v = Vec::<f32>::try_from(t.flatten(0, -1)).unwrap();
    let want = [
        (1.0 - 0.485) / 0.229,
        (0.0 - 0.456) / 0.224,
        (128.0 / 255.0 - 0.406) / 0.225,
    ];
    for (a, b) in v.iter().zip(want) {
        assert!((*a as f64 - b).abs() < 1e-5, "{v:?}");
    }
    // A camera that is not there is named, with the file and what the episodes have.
    let err = Normalizer::from_dataset(&ds, false, ActionNorm::Std)
        .unwrap()
        .with_cameras(&ds, &["wrist".into()])
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("episode_0.hdf5") && err.contains("`wrist`") && err.contains("[top]"),
        "{err}"
    );
}

#[test]
fn training_on_images_learns_and_samples() {
    let _rng = torch_rng();
    let dir = tempfile::tempdir().unwrap();
    let ds = common::image_dataset(H, W, 3, 12);
    let norm = Normalizer::from_dataset(&ds, false, ActionNorm::Std)
        .unwrap()
        .with_cameras(&ds, &["top".into()])
        .unwrap();
    let data = TrainingData::new(&ds, &norm, 4, None).unwrap();
    let b = data.batch(&[(0, 3), (2, 11)]);
    assert_eq!(
        b.obs.images.as_ref().unwrap().size(),
        vec![2, 1, 3, H as i64, W as i64]
    );
    let spec = image_spec(2, 0, 2, H, W);
    tch::manual_seed(0);
    let mut vs = VarStore::new(Device::Cpu);
    let act = Act::new(vs.root() / "model", &tiny_config(), spec).unwrap();
    let before: HashMap<String, Tensor> = named_variables(&vs)
        .into_iter()
        .map(|(n, t)| (n, t.detach().copy()))
        .collect();
    // The backbone's learning rate is its own: at 0 it does not move, the rest does.
    let cfg = TrainConfig {
        steps: 12,
        batch_size: 8,
        lr: 1e-3,
        lr_backbone: Some(0.0),
        weight_decay: 0.0,
        val_fraction: 0.0,
        val_every: 4,
        checkpoint_every: 6,
        seed: 3,
        ..TrainConfig::default()
    };
    let ck = CheckpointDir(dir.path().join("ck"));
    let state = train(&act, &mut vs, &data, &cfg, &ck, false, &mut |_| {}).unwrap();
    let losses: Vec<f64> = state.history.iter().map(|p| p.train_loss).collect();
    assert!(losses.last() < losses.first(), "{losses:?}");
    for (n, t) in named_variables(&vs) {
        let moved = max_diff(&t, &before[&n]) > 0.0;
        if n.starts_with("model.backbone.") {
            assert!(!moved, "{n} moved with lr_backbone 0");
        } else if n.ends_with("encoder_img_feat_input_proj.weight") {
            assert!(moved, "{n} did not train");
        }
    }
    // Samples: [T, N, K, A], the same again with the same seed, different across latents;
    // another batching changes them by float rounding only (libtorch's convolution and GEMM
    // kernels depend on the batch size on some CPUs).
    let s1 = sample_episode(&act, &data, 1, 3, 5, 7).unwrap();
    let s2 = sample_episode(&act, &data, 1, 3, 2, 7).unwrap();
    assert_eq!(
        (s1.frames(), s1.samples(), s1.chunk(), s1.action_dim()),
        (12, 3, 4, 2)
    );
    assert_eq!(
        s1.as_slice(),
        sample_episode(&act, &data, 1, 3, 5, 7).unwrap().as_slice(),
        "same seed and batching, same samples"
    );
    let d = largest_gap(s1.as_slice(), s2.as_slice());
    assert!(d < 1e-5, "batching moved the samples by {d}");
    let first = &s1.as_slice()[..8];
    assert_ne!(
        first,
        &s1.as_slice()[8..16],
        "two latents of one frame must differ"
    );
    // Frames differ only by their image, so their samples differ through the backbone.
    assert_ne!(first, &s1.as_slice()[3 * 8..4 * 8]);
}
