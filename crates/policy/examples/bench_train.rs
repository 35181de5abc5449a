//! Training steps/s of our ACT or Diffusion Policy through the real training loop (batch
//! assembly, AdamW, clipping; DP with its EMA and cosine schedule), on random data shaped as
//! ALOHA's (state 14, env state 7, action 14, K 50 — DP 48; with `--image HxW` one `top` camera of
//! that size instead of the env state) — compare with `scripts/bench_act_torch.py` and
//! `scripts/bench_dp_torch.py` (BENCHMARKS.md).
//!
//!     cargo run --release -p demospeedup-policy --example bench_train -- --preset cpu --batch 32 --steps 30 [--image 96x128] [--policy diffusion]

use std::time::Instant;

use demospeedup_data::{CameraSource, CameraStream, Dataset, Episode, Feature, Format, Matrix};
use demospeedup_policy::act::{ActConfig, Preset};
use demospeedup_policy::diffusion::DiffusionConfig;
use demospeedup_policy::model::Model;
use demospeedup_policy::normalize::Normalizer;
use demospeedup_policy::run::{Family, FamilyConfig};
use demospeedup_policy::train::{train, CheckpointDir, TrainConfig, TrainingData};
use rand::{Rng, SeedableRng};

fn main() {
    // As the binary does (allocator settings).
    demospeedup_policy::keep_freed_memory();
    let argv: Vec<String> = std::env::args().collect();
    let get = |k: &str, d: &str| -> String {
        argv.iter()
            .position(|a| a == k)
            .and_then(|i| argv.get(i + 1))
            .cloned()
            .unwrap_or(d.into())
    };
    let preset = match get("--preset", "cpu").as_str() {
        "paper" => Preset::Paper,
        _ => Preset::Cpu,
    };
    let family = match get("--policy", "act").as_str() {
        "diffusion" => Family::Diffusion,
        _ => Family::Act,
    };
    let batch: usize = get("--batch", "32").parse().unwrap_or(32);
    let steps: usize = get("--steps", "30").parse().unwrap_or(30);
    let image: Option<(usize, usize)> = argv
        .iter()
        .position(|a| a == "--image")
        .and_then(|i| argv.get(i + 1))
        .and_then(|s| s.split_once('x'))
        .and_then(|(h, w)| Some((h.parse().ok()?, w.parse().ok()?)));
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let mut m = |rows: usize, cols: usize| {
        Matrix::new(
            rows,
            cols,
            (0..rows * cols).map(|_| rng.gen::<f32>()).collect(),
        )
    };
    let mut pixel_rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let mut pixels = |n: usize| -> std::sync::Arc<Vec<u8>> {
        let mut v = vec![0u8; n];
        pixel_rng.fill(&mut v[..]);
        std::sync::Arc::new(v)
    };
    let cameras = |px: std::sync::Arc<Vec<u8>>| match image {
        Some((h, w)) => vec![CameraStream {
            name: "top".into(),
            height: h,
            width: w,
            frames: 400,
            source: CameraSource::Memory { pixels: px },
            frame_map: None,
        }],
        None => vec![],
    };
    let px: Vec<_> = (0..10)
        .map(|_| pixels(image.map_or(0, |(h, w)| 400 * h * w * 3)))
        .collect();
    let episodes = (0..10)
        .map(|i| Episode {
            index: i,
            state: m(400, 14),
            action: m(400, 14),
            extra: vec![Feature {
                name: "env_state".into(),
                values: m(400, 7),
            }],
            cameras: cameras(px[i].clone()),
            phases: None,
            source: "random".into(),
            provenance: None,
        })
        .collect();
    let ds = Dataset {
        root: "random".into(),
        format: Format::ActHdf5,
        fps: 50.0,
        robot: None,
        tasks: vec![],
        action_names: None,
        episodes,
    };
    let cams: Vec<String> = image.iter().map(|_| "top".to_string()).collect();
    let defaults = family.defaults(preset);
    let norm = Normalizer::from_dataset(&ds, image.is_none(), defaults.action_norm)
        .and_then(|n| n.with_cameras(&ds, &cams))
        .expect("stats");
    let chunk = match family {
        Family::Act => 50,
        Family::Diffusion => 48,
    };
    let data = TrainingData::new(&ds, &norm, chunk, None).expect("data");
    let spec = demospeedup_policy::act::ActSpec::of(&norm);
    let mut vs = tch::nn::VarStore::new(tch::Device::Cpu);
    let config = match family {
        Family::Act => FamilyConfig::Act(ActConfig::preset(preset)),
        Family::Diffusion => {
            assert!(image.is_none(), "--image: Diffusion Policy is state-only");
            FamilyConfig::Diffusion(DiffusionConfig {
                horizon: chunk,
                ..DiffusionConfig::preset(preset)
            })
        }
    };
    let model = Model::build(&vs, &config, spec).expect("model");
    let n: i64 = vs
        .trainable_variables()
        .iter()
        .map(|t| t.numel() as i64)
        .sum();
    let dir = tempfile::tempdir().expect("tempdir");
    let cfg = |steps: usize, seed: u64| TrainConfig {
        steps,
        batch_size: batch,
        val_fraction: 0.0,
        val_every: 1_000_000,
        checkpoint_every: 1_000_000,
        seed,
        lr: defaults.lr,
        weight_decay: defaults.weight_decay,
        betas: defaults.betas,
        lr_schedule: defaults.lr_schedule,
        ema: defaults
            .ema
            .filter(|_| !argv.iter().any(|a| a == "--no-ema")),
        ..TrainConfig::default()
    };
    let ck = |name: &str| CheckpointDir(dir.path().join(name));
    // Warm-up (allocator, libtorch's first-call paths), then three timed rounds; each round ends
    // with one `last` checkpoint write, which is part of the loop.
    train(
        &model,
        &mut vs,
        &data,
        &cfg(3, 99),
        &ck("warm"),
        false,
        &mut |_| {},
    )
    .expect("train");
    let mut rates = Vec::new();
    for round in 0..3 {
        let t = Instant::now();
        train(
            &model,
            &mut vs,
            &data,
            &cfg(steps, round),
            &ck(&format!("r{round}")),
            false,
            &mut |_| {},
        )
        .expect("train");
        rates.push(steps as f64 / t.elapsed().as_secs_f64());
    }
    rates.sort_by(f64::total_cmp);
    println!(
        "tch {} threads {} {:?}{}: {n} parameters, batch {batch}: {:.2} steps/s (rounds {})",
        tch::get_num_threads(),
        config.name(),
        preset,
        image.map_or(String::new(), |(h, w)| format!(" image {h}x{w}")),
        rates[rates.len() / 2],
        rates
            .iter()
            .map(|r| format!("{r:.2}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
}
