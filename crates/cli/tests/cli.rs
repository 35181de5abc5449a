//! The binary end to end: the run directory, determinism, and error messages.

use std::path::{Path, PathBuf};
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_demospeedup"))
}

/// The task assets (scripts/fetch-mujoco.sh puts them in third_party/).
fn assets() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../third_party/aloha-assets")
}

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures")
}

/// `demospeedup inspect PATH --json`, parsed.
fn inspect_json(path: &Path) -> serde_json::Value {
    let o = bin()
        .arg("inspect")
        .arg(path)
        .arg("--json")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

/// A JSON file of a run directory, parsed.
fn read_json(path: &Path) -> serde_json::Value {
    serde_json::from_str(
        &std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display())),
    )
    .unwrap()
}

/// `demospeedup export --format lerobot` of a demo run's own dataset.
fn export_lerobot(run: &Path, out: &Path) -> std::process::Output {
    bin()
        .args(["export", "--format", "lerobot", "--run"])
        .arg(run)
        .arg("--dataset")
        .arg(run.join("dataset"))
        .arg("--out")
        .arg(out)
        .output()
        .unwrap()
}

fn demo(out: &Path) -> std::process::Output {
    bin()
        .args([
            "demo",
            "--episodes",
            "3",
            "--frames",
            "160",
            "--samples",
            "4",
            "--chunk",
            "12",
            "--seed",
            "5",
            "--out",
        ])
        .arg(out)
        .output()
        .unwrap()
}

#[test]
fn demo_writes_the_run_directory_and_is_deterministic() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    for d in [&a, &b] {
        let o = demo(d);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    for f in [
        "entropy.json",
        "labels.json",
        "plan.json",
        "config.toml",
        "metrics.json",
        "plots/episode_0.png",
        "accelerated/episode_0.hdf5",
    ] {
        assert!(a.join(f).is_file(), "{f} missing");
    }
    for f in ["entropy.json", "labels.json", "plan.json"] {
        assert_eq!(
            std::fs::read(a.join(f)).unwrap(),
            std::fs::read(b.join(f)).unwrap(),
            "{f} differs between runs with the same seed"
        );
    }
    let metrics = read_json(&a.join("metrics.json"));
    let f1 = metrics["segment"]["precision_f1_vs_truth"]
        .as_f64()
        .unwrap();
    assert!(f1 > 0.9, "precision F1 {f1}");
    // Where the labels fall: the synthetic demo's three precision segments are each found
    // (≥ 90 % of their frames) and no casual frame is labelled precision, so F1 < 1 is the
    // segments' missed edges.
    let cov = &metrics["segment"]["truth_coverage"];
    let segs: Vec<f64> = cov["precision_segments"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert_eq!(segs.len(), 3, "{cov}");
    assert!(segs.iter().all(|&s| (0.9..1.0).contains(&s)), "{cov}");
    assert_eq!(cov["casual_approach"], 0.0);
    assert_eq!(cov["casual_free"], 0.0);
    let speedup = metrics["plan"]["speedup"].as_f64().unwrap();
    assert!((2.0..=4.0).contains(&speedup), "speed-up {speedup}");
    let plan = read_json(&a.join("plan.json"));
    assert_eq!(
        plan["episodes"][0]["indices"].as_array().unwrap().len(),
        160
    );
    assert_eq!(plan["chunk"], plan["suggested_chunk"]);

    // A data-adaptive bandwidth is resolved once for the dataset and recorded for re-runs.
    let scott = tmp.path().join("scott");
    let o = bin()
        .args(["entropy", "--bandwidth", "scott", "--samples"])
        .arg(a.join("samples"))
        .arg("--out")
        .arg(&scott)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let e = read_json(&scott.join("entropy.json"));
    let h = e["bandwidth"].as_f64().unwrap();
    assert!(h > 0.0 && h < 1.0, "scott bandwidth {h}");
    assert!(std::fs::read_to_string(scott.join("config.toml"))
        .unwrap()
        .contains("resolved_bandwidth"));

    // The official walk's plan cannot be materialised: a clear error, nothing written.
    let o = bin()
        .args(["plan", "--walk", "official-aloha", "--chunk", "5", "--run"])
        .arg(&a)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = tmp.path().join("fast");
    let o = export_lerobot(&a, &out);
    assert!(!o.status.success());
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("needs the paper walk"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(!out.exists());

    // The official BiGym walk plans whole episodes: its speed-up is the walk's, not T / 3, and
    // the suggested K follows it (it once rounded to 1 and was refused).
    let o = bin()
        .args(["plan", "--walk", "official-bigym", "--run"])
        .arg(&a)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let bigym = read_json(&a.join("plan.json"));
    let s = bigym["summary"]["speedup"].as_f64().unwrap();
    assert!((1.9..=4.1).contains(&s), "BiGym speed-up {s}");
    let k = bigym["chunk"].as_u64().unwrap();
    assert_eq!(k, bigym["suggested_chunk"].as_u64().unwrap());
    assert_eq!(k, (12.0 / s).round() as u64, "K_proxy 12 / {s}");

    // The paper walk exports to LeRobot, which reads back with every source frame shown.
    let o = bin().args(["plan", "--run"]).arg(&a).output().unwrap();
    assert!(o.status.success());
    let o = export_lerobot(&a, &out);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report = inspect_json(&out);
    assert_eq!(report["format"], "lerobot-v30");
    assert!(report["total_frames"].as_u64().unwrap() >= 480);
}

#[test]
fn bad_samples_fail_with_file_and_field() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("samples");
    std::fs::create_dir(&dir).unwrap();
    demospeedup_data::npy::write_npy(&dir.join("episode_0.npy"), &[4, 2, 3], &[0.0; 24]).unwrap();
    let err = run_err(
        &["entropy"],
        &[("--samples", &dir), ("--out", &tmp.path().join("run"))],
    );
    assert!(
        err.contains("episode_0.npy") && err.contains("`shape`") && err.contains("[T, N, K, A]"),
        "{err}"
    );
    assert!(!tmp.path().join("run/entropy.json").exists());
    let o = bin()
        .args(["segment", "--run"])
        .arg(tmp.path().join("nothing"))
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&o.stderr).contains("run `demospeedup entropy`"));
}

#[test]
fn inspect_reads_every_fixture_format() {
    for (dir, format) in [
        ("act_hdf5", "act-hdf5"),
        ("act_hdf5_compressed", "act-hdf5"),
        ("lerobot_v30", "lerobot-v30"),
        ("lerobot_v21", "lerobot-v21"),
        ("robomimic.hdf5", "robomimic"),
    ] {
        let o = bin()
            .arg("inspect")
            .arg(fixtures().join(dir))
            .arg("--json")
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "{dir}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let report: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(report["format"], format, "{dir}");
    }
}

#[test]
fn record_then_replay_succeeds() {
    let tmp = tempfile::tempdir().unwrap();
    let assets = assets();
    let data = tmp.path().join("demos");
    let o = bin()
        .args([
            "record",
            "--task",
            "transfer_cube",
            "--episodes",
            "3",
            "--style",
            "human",
            "--seed",
            "4",
            "--assets",
        ])
        .arg(&assets)
        .arg("--out")
        .arg(&data)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary = read_json(&data.join("summary.json"));
    assert_eq!(summary["episodes"], 3);
    // The grippers' heading the demonstrations were recorded with (the default).
    assert_eq!(summary["heading"], "face");
    let run = tmp.path().join("eval");
    let o = bin()
        .args([
            "eval",
            "--task",
            "transfer_cube",
            "--policy",
            "replay",
            "--video",
            "1",
            "--video-size",
            "32x24",
            "--assets",
        ])
        .arg(&assets)
        .arg("--dataset")
        .arg(&data)
        .arg("--out")
        .arg(&run)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let m = read_json(&run.join("metrics.json"));
    assert_eq!(m["success_rate"], 1.0);
    assert_eq!(m["per_episode"].as_array().unwrap().len(), 3);
    let gif = std::fs::read(run.join("videos/episode_0.gif")).unwrap();
    assert_eq!(&gif[..6], b"GIF89a");
    // The scripted oracle on seeded poses succeeds too (insertion).
    let oracle = tmp.path().join("oracle");
    let o = bin()
        .args([
            "eval",
            "--task",
            "insertion",
            "--policy",
            "scripted",
            "--episodes",
            "2",
            "--seed",
            "9",
            "--assets",
        ])
        .arg(&assets)
        .arg("--out")
        .arg(&oracle)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let m = read_json(&oracle.join("metrics.json"));
    assert_eq!(
        (m["success_rate"].as_f64(), m["policy"].as_str()),
        (Some(1.0), Some("scripted"))
    );
    // The recorded demonstrations carry ground-truth phases for `segment --truth`.
    let report = inspect_json(&data);
    assert_eq!(report["phase_labels"], true);
    // With --render the demonstrations carry the `top` camera (EGL, installed by setup.sh --render).
    let cams = tmp.path().join("cams");
    let o = bin()
        .args([
            "record",
            "--task",
            "transfer_cube",
            "--episodes",
            "1",
            "--style",
            "scripted",
            "--render",
            "--quality",
            "fast",
            "--width",
            "32",
            "--height",
            "24",
            "--assets",
        ])
        .arg(&assets)
        .arg("--out")
        .arg(&cams)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report = inspect_json(&cams);
    assert_eq!(report["cameras"][0], "top 32x24");
}

/// The binary with `args`, then each flag and its path.
fn command(args: &[&str], paths: &[(&str, &Path)]) -> Command {
    let mut c = bin();
    c.args(args);
    for (flag, p) in paths {
        c.arg(flag).arg(p);
    }
    c
}

fn run_ok(args: &[&str], paths: &[(&str, &Path)]) -> std::process::Output {
    let o = command(args, paths).output().unwrap();
    assert!(
        o.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

/// Runs the binary expecting it to fail; returns its standard error.
fn run_err(args: &[&str], paths: &[(&str, &Path)]) -> String {
    let o = command(args, paths).output().unwrap();
    assert!(!o.status.success(), "{args:?} succeeded");
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The ACT loop on a tiny recorded dataset: train a proxy, label (N prior samples → entropy →
/// labels → plan), train the fast policy on the plan, evaluate it in the simulator; then the
/// whole `run` twice with the same seed gives the same table.
#[test]
fn act_train_label_eval_and_run_are_deterministic() {
    let tmp = tempfile::tempdir().unwrap();
    let assets = assets();
    let data = tmp.path().join("demos");
    run_ok(
        &[
            "record",
            "--task",
            "transfer_cube",
            "--episodes",
            "3",
            "--style",
            "human",
            "--seed",
            "1",
        ],
        &[("--assets", &assets), ("--out", &data)],
    );
    let proxy = tmp.path().join("proxy");
    let tiny = [
        "--chunk",
        "10",
        "--steps",
        "20",
        "--batch-size",
        "8",
        "--val-every",
        "10",
    ];
    run_ok(
        &[&["train"][..], &tiny].concat(),
        &[("--dataset", &data), ("--out", &proxy)],
    );
    for f in [
        "policy.json",
        "normalization.json",
        "checkpoints/best/model.safetensors",
        "checkpoints/last/optimizer.safetensors",
        "plots/loss.png",
        "loss.json",
    ] {
        assert!(proxy.join(f).is_file(), "{f}");
    }
    // A second train into the same folder without --resume is refused.
    let err = run_err(
        &[&["train"][..], &tiny].concat(),
        &[("--dataset", &data), ("--out", &proxy)],
    );
    assert!(err.contains("--resume"), "{err}");

    let label = tmp.path().join("label");
    run_ok(
        &["label", "--samples", "3"],
        &[("--proxy", &proxy), ("--out", &label)],
    );
    let labels = read_json(&label.join("labels.json"));
    let plan = read_json(&label.join("plan.json"));
    assert_eq!(labels["episodes"].as_array().unwrap().len(), 3);
    for (i, e) in plan["episodes"].as_array().unwrap().iter().enumerate() {
        let frames = e["indices"].as_array().unwrap().len();
        assert_eq!(
            labels["episodes"][i]["labels"].as_array().unwrap().len(),
            frames
        );
        assert!(
            frames > 100,
            "a human-style transfer lasts > 100 steps, found {frames}"
        );
    }
    assert_eq!(
        read_json(&label.join("entropy.json"))["samples_per_frame"],
        3
    );
    assert!(label.join("plots/episode_0.png").is_file());
    // The entropy sees the arm joints only: ALOHA's grippers (6 and 13) are left out.
    let entropy = read_json(&label.join("entropy.json"));
    let arms: Vec<u64> = (0..6).chain(7..13).collect();
    assert_eq!(entropy["dims"], serde_json::json!(arms));
    // `--entropy-dims all` sees all 14 (the paper), and its saved samples keep them all: the
    // `entropy` command on them with the dims the default resolved to gives its curves.
    let all = tmp.path().join("label_all");
    run_ok(
        &[
            "label",
            "--samples",
            "3",
            "--entropy-dims",
            "all",
            "--save-samples",
        ],
        &[("--proxy", &proxy), ("--out", &all)],
    );
    let entropy_all = read_json(&all.join("entropy.json"));
    assert!(entropy_all.get("dims").is_none());
    assert_ne!(entropy_all["episodes"], entropy["episodes"]);
    // `entropy` on the saved samples with the dims the default resolved to (and `extra`).
    let entropy_on_saved = |name: &str, extra: &[&str]| {
        let out = tmp.path().join(name);
        let mut args = vec![
            "entropy",
            "--estimator",
            "relative",
            "--entropy-dims",
            "0-5,7-12",
        ];
        args.extend_from_slice(extra);
        run_ok(
            &args,
            &[("--samples", &all.join("samples")), ("--out", &out)],
        );
        read_json(&out.join("entropy.json"))
    };
    let same_curves = |a: &serde_json::Value, b: &serde_json::Value| {
        let (a, b) = (
            a["episodes"].as_array().unwrap(),
            b["episodes"].as_array().unwrap(),
        );
        assert_eq!(a.len(), b.len());
        for (a, b) in a.iter().zip(b) {
            assert_eq!(a["entropy"], b["entropy"]);
        }
    };
    let again = entropy_on_saved("entropy_arms", &[]);
    assert_eq!(again["dims"], entropy["dims"]);
    assert_eq!(again["bandwidth"], entropy["bandwidth"]);
    same_curves(&again, &entropy);
    // The default pools the chunks of the last 10 frames (`--pool-chunks auto` with
    // `relative`), recorded as such; with this proxy's K = 10 that is all of them, as above.
    // It uses no kernel, so no dataset-wide bandwidth is resolved.
    assert_eq!(entropy["estimator"], "relative");
    assert_eq!(entropy["bandwidth"], 1.0);
    let default_config = std::fs::read_to_string(label.join("config/label.toml")).unwrap();
    assert!(
        default_config.contains("pool_chunks = 10"),
        "{default_config}"
    );
    // With `relative` the `auto` segmentation is the paper's cut 0 (nothing recorded),
    // HDBSCAN clusters of at least 10 frames, the labels smoothed (gaps ≤ 10, runs ≥ 30) and
    // the gripper guard of 30 frames (ALOHA's dataset names its grippers).
    let segment_config = std::fs::read_to_string(label.join("config/segment.toml")).unwrap();
    assert!(
        !segment_config.contains("precision_cut")
            && segment_config.contains("min_cluster_size = 10")
            && segment_config.contains("smoothing = \"10,30\"")
            && segment_config.contains("gripper_guard = 30"),
        "{segment_config}"
    );
    // `--estimator paper` keeps the paper's pool of all K (nothing recorded), and `auto` gives
    // it the cut 0.2 and the paper's min cluster size 5.
    let paper = tmp.path().join("label_paper");
    run_ok(
        &["label", "--samples", "3", "--estimator", "paper"],
        &[("--proxy", &proxy), ("--out", &paper)],
    );
    let paper_config = std::fs::read_to_string(paper.join("config/label.toml")).unwrap();
    assert!(!paper_config.contains("pool_chunks"), "{paper_config}");
    let paper_segment = std::fs::read_to_string(paper.join("config/segment.toml")).unwrap();
    assert!(
        paper_segment.contains("precision_cut = 0.2")
            && paper_segment.contains("min_cluster_size = 5")
            && !paper_segment.contains("smoothing"),
        "{paper_segment}"
    );
    let err = run_err(
        &["label", "--samples", "3", "--pool-chunks", "0"],
        &[
            ("--proxy", &proxy),
            ("--out", &tmp.path().join("label_bad_pool")),
        ],
    );
    assert!(
        err.contains("--pool-chunks") && err.contains("`0`"),
        "{err}"
    );
    // `--pool-chunks 3`: the entropy pools only the chunks predicted at the last 3 frames,
    // exactly what `entropy --pool-chunks 3` makes of the same samples with the same h.
    let window = tmp.path().join("label_window");
    run_ok(
        &["label", "--samples", "3", "--pool-chunks", "3"],
        &[("--proxy", &proxy), ("--out", &window)],
    );
    let window_entropy = read_json(&window.join("entropy.json"));
    assert_eq!(window_entropy["bandwidth"], entropy["bandwidth"]);
    assert_ne!(window_entropy["episodes"], entropy["episodes"]);
    let label_config = std::fs::read_to_string(window.join("config/label.toml")).unwrap();
    assert!(label_config.contains("pool_chunks = 3"), "{label_config}");
    same_curves(
        &entropy_on_saved("entropy_window", &["--pool-chunks", "3"]),
        &window_entropy,
    );
    // `--gripper-guard 0`: the same entropy, the labels before the guard (what the guard and
    // the anticipation below are checked against).
    let unguarded = tmp.path().join("label_unguarded");
    run_ok(
        &["label", "--samples", "3", "--gripper-guard", "0"],
        &[("--proxy", &proxy), ("--out", &unguarded)],
    );
    assert_eq!(
        read_json(&unguarded.join("entropy.json"))["episodes"],
        entropy["episodes"]
    );
    let guarded_by_default = labels;
    let labels = read_json(&unguarded.join("labels.json"));
    // `--anticipate 5`: the same entropy, each precision phase started 5 frames earlier.
    let ahead = tmp.path().join("label_ahead");
    run_ok(
        &[
            "label",
            "--samples",
            "3",
            "--anticipate",
            "5",
            "--gripper-guard",
            "0",
        ],
        &[("--proxy", &proxy), ("--out", &ahead)],
    );
    assert_eq!(
        read_json(&ahead.join("entropy.json"))["episodes"],
        entropy["episodes"]
    );
    let ahead_labels = read_json(&ahead.join("labels.json"));
    for (a, b) in ahead_labels["episodes"]
        .as_array()
        .unwrap()
        .iter()
        .zip(labels["episodes"].as_array().unwrap())
    {
        let (a, b) = (
            a["labels"].as_array().unwrap(),
            b["labels"].as_array().unwrap(),
        );
        for t in 0..b.len() {
            let soon = b[t..(t + 6).min(b.len())].iter().any(|p| p == 0);
            assert_eq!(a[t] == 0, soon, "frame {t}");
        }
    }
    // `--gripper-guard 5`: the same labels, and precision from 5 frames before each closing of
    // a gripper (its command falling by > 1e-3 a frame; ALOHA's dimensions 6 and 13) to its end.
    // The default (`auto`) is the same with 30 frames.
    let guarded = tmp.path().join("label_guard");
    run_ok(
        &["label", "--samples", "3", "--gripper-guard", "5"],
        &[("--proxy", &proxy), ("--out", &guarded)],
    );
    let ds = demospeedup_data::read_any(&data).unwrap();
    let guard_labels = read_json(&guarded.join("labels.json"));
    let mut closings = 0;
    // Per closing, the share of its frames t..=u the unguarded labels mark precision.
    let mut shares: Vec<f64> = Vec::new();
    for (window, guard_labels) in [(30, &guarded_by_default), (5, &guard_labels)] {
        closings = 0;
        shares.clear();
        for (i, (a, b)) in guard_labels["episodes"]
            .as_array()
            .unwrap()
            .iter()
            .zip(labels["episodes"].as_array().unwrap())
            .enumerate()
        {
            let (a, b) = (
                a["labels"].as_array().unwrap(),
                b["labels"].as_array().unwrap(),
            );
            let actions = &ds.episodes[i].action;
            let mut want: Vec<bool> = b.iter().map(|p| p == 0).collect();
            for dim in [6, 13] {
                let c = |t: usize| f64::from(actions.row(t)[dim]);
                let falls = |t: usize| c(t + 1) - c(t) < -1e-3;
                let mut t = 0;
                while t + 1 < actions.rows {
                    if falls(t) {
                        let mut u = t;
                        while u + 1 < actions.rows && falls(u) {
                            u += 1;
                        }
                        for w in want.iter_mut().take(u + 1).skip(t.saturating_sub(window)) {
                            *w = true;
                        }
                        closings += 1;
                        shares.push(
                            b[t..=u].iter().filter(|p| **p == 0).count() as f64
                                / (u + 1 - t) as f64,
                        );
                        t = u;
                    } else {
                        t += 1;
                    }
                }
            }
            let got: Vec<bool> = a.iter().map(|p| p == 0).collect();
            assert_eq!(got, want, "episode {i}, guard {window}");
        }
    }
    assert!(
        closings >= 3,
        "the scripted demonstrations close their grippers"
    );
    assert_ne!(guard_labels["episodes"], labels["episodes"]);
    // Every labelling's metrics say how much of the closings the labels (before the guard) mark.
    let missed = shares.iter().filter(|&&c| c < 0.2).count();
    let labelled = shares.iter().sum::<f64>() / shares.len() as f64;
    for run in [&unguarded, &label, &guarded] {
        let found = &read_json(&run.join("metrics.json"))["segment"]["gripper_closings"];
        assert_eq!(found["closings"], closings, "{}", run.display());
        assert_eq!(found["missed_before_guard"], missed);
        let got = found["labelled_before_guard"].as_f64().unwrap();
        assert!((got - labelled).abs() < 1e-12, "{got} vs {labelled}");
    }
    let segment_config = std::fs::read_to_string(guarded.join("config/segment.toml")).unwrap();
    assert!(
        segment_config.contains("gripper_guard = 5"),
        "{segment_config}"
    );
    let err = run_err(
        &["label", "--samples", "3", "--entropy-dims", "0-14"],
        &[
            ("--proxy", &proxy),
            ("--out", &tmp.path().join("label_bad")),
        ],
    );
    assert!(
        err.contains("dimension 14") && err.contains("have 14"),
        "{err}"
    );

    let fast = tmp.path().join("fast");
    run_ok(
        &["train", "--steps", "20", "--batch-size", "8"],
        &[("--dataset", &data), ("--plan", &label), ("--out", &fast)],
    );
    let pf = read_json(&fast.join("policy.json"));
    assert_eq!(pf["config"]["chunk_size"], plan["chunk"]);
    assert_eq!(pf["high_gain_gripper"], true);
    // The tracking lead: fitted on the demonstrations' arm joints (not the grippers), printed,
    // recorded in policy.json; the paper's targets without it.
    // One tiny led training's argv per lead.
    let led_train = |lead| {
        [
            "train",
            "--steps",
            "20",
            "--batch-size",
            "8",
            "--lag-lead",
            lead,
        ]
    };
    let led = tmp.path().join("fast_led");
    let out = run_ok(
        &led_train("auto"),
        &[("--dataset", &data), ("--plan", &label), ("--out", &led)],
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("train: tracking lead on "), "{text}");
    let joints = read_json(&led.join("policy.json"))["lag_lead"].clone();
    let joints = joints.as_array().unwrap();
    let dims: Vec<u64> = joints.iter().map(|j| j["dim"].as_u64().unwrap()).collect();
    assert_eq!(dims, [0, 1, 2, 3, 4, 5, 7, 8, 9, 10, 11, 12]);
    assert!(
        joints
            .iter()
            .any(|j| j["lag_steps"].as_f64().unwrap() > 1.0),
        "{joints:?}"
    );
    assert!(pf.get("lag_lead").is_none());
    assert_ne!(
        std::fs::read(led.join("checkpoints/last/model.safetensors")).unwrap(),
        std::fs::read(fast.join("checkpoints/last/model.safetensors")).unwrap()
    );
    let err = run_err(
        &["train", "--lag-lead", "auto"],
        &[
            ("--dataset", &data),
            ("--out", &tmp.path().join("led_no_plan")),
        ],
    );
    assert!(err.contains("--plan"), "{err}");
    // `replay`: everywhere where the plan's walks, led everywhere, replay within 4 points of
    // the demonstrations replayed unaccelerated, else the casual frames. The test lands in the
    // training's metrics, and the weights are those of the lead it chose.
    let replayed = tmp.path().join("fast_replay");
    let replay_args = led_train("replay");
    let out = run_ok(
        &replay_args,
        &[
            ("--dataset", &data),
            ("--plan", &label),
            ("--out", &replayed),
            ("--assets", &assets),
        ],
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("train: --lag-lead replay: the plan's walks led everywhere replay "),
        "{text}"
    );
    let test = read_json(&replayed.join("metrics.json"))["train"]["lag_lead_test"].clone();
    let reference = test["reference_success"].as_f64().unwrap();
    let led_everywhere = test["led_everywhere_success"].as_f64().unwrap();
    for share in [reference, led_everywhere] {
        // Three demonstrations: a success share is a whole number of thirds.
        assert!(
            ((share * 3.0) - (share * 3.0).round()).abs() < 1e-9,
            "{test}"
        );
    }
    assert_eq!(test["margin"], 0.04);
    let chosen = test["chosen"].as_str().unwrap();
    assert_eq!(
        chosen,
        if led_everywhere >= reference - 0.04 {
            "auto"
        } else {
            "casual"
        },
        "{test}"
    );
    let same = if chosen == "auto" {
        led.clone()
    } else {
        let casual = tmp.path().join("fast_casual");
        run_ok(
            &led_train("casual"),
            &[("--dataset", &data), ("--plan", &label), ("--out", &casual)],
        );
        casual
    };
    assert_eq!(
        std::fs::read(replayed.join("checkpoints/last/model.safetensors")).unwrap(),
        std::fs::read(same.join("checkpoints/last/model.safetensors")).unwrap()
    );
    // Without the simulator's record of the dataset there is nothing to replay.
    let unrecorded = tmp.path().join("demos_unrecorded");
    std::fs::create_dir(&unrecorded).unwrap();
    for entry in std::fs::read_dir(&data).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "hdf5") {
            std::fs::copy(&path, unrecorded.join(path.file_name().unwrap())).unwrap();
        }
    }
    let err = run_err(
        &replay_args,
        &[
            ("--dataset", &unrecorded),
            ("--plan", &label),
            ("--out", &tmp.path().join("replay_unrecorded")),
        ],
    );
    assert!(
        err.contains("--lag-lead replay") && err.contains("not a dataset recorded by"),
        "{err}"
    );
    let ev = tmp.path().join("eval");
    run_ok(
        &[
            "eval",
            "--task",
            "transfer_cube",
            "--episodes",
            "2",
            "--max-steps",
            "30",
        ],
        &[("--policy", &fast), ("--assets", &assets), ("--out", &ev)],
    );
    let m = read_json(&ev.join("metrics.json"));
    assert_eq!(m["per_episode"].as_array().unwrap().len(), 2);
    assert_eq!(m["policy"], "act (accelerated)");

    // The main job, tiny, twice with one seed: the same table.
    let tiny_run = [
        "run",
        "--episodes",
        "3",
        "--style",
        "scripted",
        "--chunk",
        "10",
        "--proxy-steps",
        "20",
        "--fast-steps",
        "20",
        "--batch-size",
        "8",
        "--samples",
        "3",
        "--eval-episodes",
        "2",
    ];
    let a = run_ok(
        &tiny_run,
        &[("--assets", &assets), ("--out", &tmp.path().join("run_a"))],
    );
    let b = run_ok(
        &tiny_run,
        &[("--assets", &assets), ("--out", &tmp.path().join("run_b"))],
    );
    let table = |o: &std::process::Output| {
        String::from_utf8_lossy(&o.stdout)
            .lines()
            .filter(|l| {
                l.starts_with("Origin")
                    || l.starts_with("DemoSpeedup")
                    || l.starts_with("plan: r_low")
            })
            .map(str::to_string)
            .collect::<Vec<_>>()
    };
    assert_eq!(table(&a).len(), 3, "{}", String::from_utf8_lossy(&a.stdout));
    assert_eq!(table(&a), table(&b));
    let m = read_json(&tmp.path().join("run_a/metrics.json"));
    assert!(
        m["origin"]["success_rate"].is_number() && m["demospeedup"]["success_rate"].is_number()
    );
    assert!(tmp.path().join("run_a/report.html").is_file());
    // A re-run into the same folder keeps every stage and prints the same table; one with other
    // settings is refused before anything runs, naming what differs.
    let again = run_ok(
        &tiny_run,
        &[("--assets", &assets), ("--out", &tmp.path().join("run_a"))],
    );
    assert_eq!(table(&again), table(&a));
    let before = std::fs::read_to_string(tmp.path().join("run_a/config/run.toml")).unwrap();
    let err = run_err(
        &[&tiny_run[..], &["--pool-chunks", "all", "--r-high", "5"]].concat(),
        &[("--assets", &assets), ("--out", &tmp.path().join("run_a"))],
    );
    assert!(
        err.contains("pool_chunks: 10 → (unset)") && err.contains("r_high: 4 → 5"),
        "{err}"
    );
    let after = std::fs::read_to_string(tmp.path().join("run_a/config/run.toml")).unwrap();
    assert_eq!(before, after);

    // A second training of the fast policy (`--fast-seeds`): the re-run keeps every stage it
    // has, trains and evaluates seed 7 beside seed 0 on the same plan and poses, and pools them.
    let run_a = tmp.path().join("run_a");
    let two = run_ok(
        &[&tiny_run[..], &["--fast-seeds", "seed,7"]].concat(),
        &[("--assets", &assets), ("--out", &run_a)],
    );
    let stdout = String::from_utf8_lossy(&two.stdout);
    assert!(
        stdout.contains("run: train fast (seed 0): kept from an earlier run"),
        "{stdout}"
    );
    assert!(
        stdout.contains("2 trainings of the same plan pooled, 4 rollouts"),
        "{stdout}"
    );
    let seeds: Vec<&str> = stdout
        .lines()
        .filter(|l| l.starts_with("  seed "))
        .map(|l| l.split_whitespace().nth(1).unwrap())
        .collect();
    assert_eq!(seeds, ["0", "7"], "{stdout}");
    let m = read_json(&run_a.join("metrics.json"));
    let each: Vec<serde_json::Value> = ["eval_demospeedup", "eval_demospeedup-seed7"]
        .iter()
        .map(|d| read_json(&run_a.join(d).join("metrics.json")))
        .collect();
    let trainings = m["demospeedup_trainings"].as_array().unwrap();
    assert_eq!(trainings.len(), 2);
    assert_eq!(trainings[1]["seed"], 7);
    assert_eq!(trainings[1]["eval"], "eval_demospeedup-seed7");
    for (t, e) in trainings.iter().zip(&each) {
        assert_eq!(t["success_rate"], e["success_rate"]);
    }
    // The pool: both evaluations' rollouts in seed order, rated over all four.
    let pooled = &m["demospeedup"];
    assert_eq!(pooled["episodes"], 4);
    let rollouts: Vec<serde_json::Value> = each
        .iter()
        .flat_map(|e| e["per_episode"].as_array().unwrap().clone())
        .collect();
    assert_eq!(pooled["per_episode"].as_array().unwrap(), &rollouts);
    let k = rollouts.iter().filter(|r| r["success"] == true).count();
    assert_eq!(pooled["success_rate"].as_f64().unwrap(), k as f64 / 4.0);
    // Seed 7's policy is another training of the same plan: the same K, other weights.
    let policy = |d: &str| read_json(&run_a.join(d).join("policy.json"));
    assert_eq!(
        policy("fast")["config"]["chunk_size"],
        policy("fast-seed7")["config"]["chunk_size"]
    );
    let weights =
        |d: &str| std::fs::read(run_a.join(d).join("checkpoints/last/model.safetensors")).unwrap();
    assert_ne!(weights("fast"), weights("fast-seed7"));
    let toml = std::fs::read_to_string(run_a.join("config/run.toml")).unwrap();
    let flat: String = toml.split_whitespace().collect();
    assert!(flat.contains("fast_seeds=[0,7,]"), "{toml}");
    // A seed given twice (`seed` is 0 here) is refused before anything is written.
    let err = run_err(
        &[&tiny_run[..], &["--fast-seeds", "0,seed"]].concat(),
        &[("--assets", &assets), ("--out", &tmp.path().join("run_c"))],
    );
    assert!(
        err.contains("--fast-seeds: training seed 0 comes twice beside seed 0"),
        "{err}"
    );
    assert!(!tmp.path().join("run_c").exists());
}

/// The main job with Diffusion Policy as proxy and fast policy, tiny: its table, its fast
/// horizon (half the proxy's, a multiple of 8), a flag it cannot take refused up front, and the
/// same on the top camera (and `train --crop-ratio`).
#[test]
fn diffusion_run_end_to_end() {
    let tmp = tempfile::tempdir().unwrap();
    let assets = assets();
    let out = tmp.path().join("run");
    let tiny = [
        "run",
        "--policy",
        "diffusion",
        "--episodes",
        "3",
        "--style",
        "scripted",
        "--chunk",
        "16",
        "--proxy-steps",
        "4",
        "--fast-steps",
        "4",
        "--batch-size",
        "8",
        "--samples",
        "2",
        "--eval-episodes",
        "1",
    ];
    let o = run_ok(&tiny, &[("--assets", &assets), ("--out", &out)]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("Diffusion Policy"), "{stdout}");
    assert!(
        stdout.lines().any(|l| l.starts_with("DemoSpeedup")),
        "{stdout}"
    );
    let plan = read_json(&out.join("label/plan.json"));
    assert_eq!(
        (plan["proxy_chunk"].as_u64(), plan["chunk"].as_u64()),
        (Some(16), Some(8))
    );
    for d in ["proxy", "fast"] {
        let p = read_json(&out.join(d).join("policy.json"));
        assert_eq!(p["policy"], "diffusion", "{d}");
    }
    assert!(
        read_json(&out.join("fast/policy.json"))["high_gain_gripper"]
            .as_bool()
            .unwrap()
    );
    let err = run_err(
        &["run", "--policy", "diffusion", "--chunk", "20"],
        &[("--out", &tmp.path().join("bad"))],
    );
    assert!(err.contains("multiple of 8"), "{err}");
    assert!(!tmp.path().join("bad").exists());

    // On the top camera (LeRobot's encoder): both policies see qpos + the image, and the
    // evaluations render it every step.
    let cam = tmp.path().join("camera");
    let o = run_ok(
        &[&tiny[..], &["--image-size", "48x40"]].concat(),
        &[("--assets", &assets), ("--out", &cam)],
    );
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("on the top camera (48x40)"), "{stdout}");
    for d in ["proxy", "fast"] {
        let p = read_json(&cam.join(d).join("policy.json"));
        assert_eq!(p["spec"]["n_cameras"], 1, "{d}");
        assert_eq!(p["spec"]["env_state_dim"], 0, "{d}");
    }
    let m = read_json(&cam.join("eval_demospeedup/metrics.json"));
    assert_eq!(m["per_episode"].as_array().unwrap().len(), 1);
    // A crop (LeRobot's crop_ratio): ⌊40·0.9⌋ × ⌊48·0.9⌋; ACT has none.
    let crop = |policy: &str, out: &str| {
        bin()
            .args([
                "train",
                "--policy",
                policy,
                "--camera",
                "top",
                "--crop-ratio",
                "0.9",
            ])
            .args([
                "--steps",
                "2",
                "--batch-size",
                "4",
                "--chunk",
                "16",
                "--dataset",
            ])
            .arg(cam.join("demos"))
            .arg("--out")
            .arg(tmp.path().join(out))
            .output()
            .unwrap()
    };
    let o = crop("diffusion", "cropped");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let p = read_json(&tmp.path().join("cropped/policy.json"));
    assert_eq!(
        p["config"]["vision"]["crop_shape"],
        serde_json::json!([36, 43])
    );
    let o = crop("act", "bad-crop");
    assert!(String::from_utf8_lossy(&o.stderr).contains("--crop-ratio"));
    assert!(!tmp.path().join("bad-crop").exists());

    // Two observation steps (LeRobot's n_obs_steps): the proxy's window of 16 holds one past
    // action, so its samples and the plan's proxy K are 15; the fast policy's horizon 8 holds
    // the plan's K 7 after its past step, and executes those 7.
    let two = tmp.path().join("obs2");
    run_ok(
        &[&tiny[..], &["--n-obs-steps", "2"]].concat(),
        &[("--assets", &assets), ("--out", &two)],
    );
    let plan = read_json(&two.join("label/plan.json"));
    assert_eq!(
        (plan["proxy_chunk"].as_u64(), plan["chunk"].as_u64()),
        (Some(15), Some(7))
    );
    for (d, horizon) in [("proxy", 16), ("fast", 8)] {
        let p = read_json(&two.join(d).join("policy.json"));
        assert_eq!(p["config"]["n_obs_steps"], 2, "{d}");
        assert_eq!(p["config"]["horizon"], horizon, "{d}");
        assert_eq!(p["execution"]["n_action_steps"], horizon - 1, "{d}");
    }
    let m = read_json(&two.join("eval_demospeedup/metrics.json"));
    assert_eq!(m["per_episode"].as_array().unwrap().len(), 1);
    // ACT sees one step: refused before anything is written.
    for cmd in [&["run"][..], &["train", "--dataset", "x"][..]] {
        let bad = tmp.path().join("bad-obs");
        let o = bin()
            .args(cmd)
            .args(["--n-obs-steps", "2", "--out"])
            .arg(&bad)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            !o.status.success() && err.contains("--n-obs-steps"),
            "{err}"
        );
        assert!(!bad.exists());
    }
}

/// The main job on the `top` camera (ResNet18 from scratch, tiny): record with rendering, train
/// on images, label, train the fast policy, evaluate with a camera rendering every step; labels
/// from the image proxy are reproduced exactly.
#[test]
fn image_run_end_to_end() {
    let tmp = tempfile::tempdir().unwrap();
    let assets = assets();
    let out = tmp.path().join("run");
    let o = run_ok(
        &[
            "run",
            "--image-size",
            "64x48",
            "--episodes",
            "3",
            "--style",
            "scripted",
            "--chunk",
            "10",
            "--proxy-steps",
            "10",
            "--fast-steps",
            "10",
            "--batch-size",
            "4",
            "--samples",
            "2",
            "--eval-episodes",
            "2",
        ],
        &[("--assets", &assets), ("--out", &out)],
    );
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("on the top camera (64x48)"), "{stdout}");
    for policy in ["proxy", "fast"] {
        let pf = read_json(&out.join(policy).join("policy.json"));
        assert_eq!(
            (
                &pf["spec"]["n_cameras"],
                &pf["spec"]["image_height"],
                &pf["spec"]["image_width"]
            ),
            (&1.into(), &48.into(), &64.into()),
            "{policy}"
        );
        assert_eq!(
            pf["spec"]["env_state_dim"], 0,
            "the paper's observation: qpos + camera"
        );
        let norm = read_json(&out.join(policy).join("normalization.json"));
        assert_eq!(norm["images"]["cameras"][0], "top");
    }
    for eval in ["eval_origin", "eval_demospeedup"] {
        let m = read_json(&out.join(eval).join("metrics.json"));
        assert_eq!(m["per_episode"].as_array().unwrap().len(), 2, "{eval}");
    }
    // Labelling again from the image proxy gives the same entropy, bit for bit.
    let again = tmp.path().join("label_again");
    run_ok(
        &["label", "--samples", "2"],
        &[
            ("--proxy", &out.join("proxy")),
            ("--dataset", &out.join("demos")),
            ("--out", &again),
        ],
    );
    assert_eq!(
        read_json(&again.join("entropy.json"))["episodes"],
        read_json(&out.join("label/entropy.json"))["episodes"]
    );
}

/// Benchmark settings end to end: `record`/`eval --benchmark` record and apply the setting,
/// `plan --phases-from [--invert]` builds the oracle plans from recorded phases, and
/// `speed-test` replays time-compressed demonstrations deterministically.
#[test]
fn benchmark_settings_oracle_plans_and_speed_test() {
    let tmp = tempfile::tempdir().unwrap();
    let assets = assets();
    let data = tmp.path().join("demos");
    run_ok(
        &[
            "record",
            "--task",
            "transfer_cube",
            "--episodes",
            "2",
            "--seed",
            "3",
            "--benchmark",
            "realistic",
        ],
        &[("--assets", &assets), ("--out", &data)],
    );
    let summary = read_json(&data.join("summary.json"));
    assert_eq!(summary["benchmark"], "realistic");
    assert_eq!(summary["dynamics"]["arm_lag_s"], 0.1);
    assert_eq!(summary["dynamics"]["pose_latency_steps"], 3);
    // The recorded demonstrations replay to success in their own setting, which `eval` takes
    // from the dataset's summary.json when --benchmark is not given.
    let ev = tmp.path().join("eval");
    let o = run_ok(
        &["eval", "--task", "transfer_cube", "--policy", "replay"],
        &[("--assets", &assets), ("--dataset", &data), ("--out", &ev)],
    );
    assert!(String::from_utf8_lossy(&o.stdout).contains("(realistic)"));
    let m = read_json(&ev.join("metrics.json"));
    assert_eq!(m["success_rate"], 1.0);
    // Throughput: the rollouts' wall time and the rate it gives for the 2 rollouts.
    let seconds = m["seconds"].as_f64().unwrap();
    assert!(seconds > 0.0);
    assert!((m["rollouts_per_second"].as_f64().unwrap() - 2.0 / seconds).abs() < 1e-9);
    assert!(std::fs::read_to_string(ev.join("config.toml"))
        .unwrap()
        .contains("benchmark = \"realistic\""));

    // Oracle plans: the recorded phases, and swapped.
    let (oracle, inverse) = (tmp.path().join("oracle"), tmp.path().join("inverse"));
    for (dir, extra) in [(&oracle, &[][..]), (&inverse, &["--invert"][..])] {
        run_ok(
            &[&["plan", "--proxy-chunk", "50"][..], extra].concat(),
            &[("--run", dir), ("--phases-from", &data)],
        );
    }
    let (lo, li) = (
        read_json(&oracle.join("labels.json")),
        read_json(&inverse.join("labels.json")),
    );
    assert_eq!(
        (lo["rule"].as_str(), li["rule"].as_str()),
        (Some("recorded-phases"), Some("inverse-recorded-phases"))
    );
    for (a, b) in lo["episodes"]
        .as_array()
        .unwrap()
        .iter()
        .zip(li["episodes"].as_array().unwrap())
    {
        let (a, b) = (
            a["labels"].as_array().unwrap(),
            b["labels"].as_array().unwrap(),
        );
        assert!(!a.is_empty() && a.iter().zip(b).all(|(x, y)| x != y));
    }
    let share = |d: &Path| {
        read_json(&d.join("plan.json"))["summary"]["precision_share"]
            .as_f64()
            .unwrap()
    };
    assert!((share(&oracle) + share(&inverse) - 1.0).abs() < 1e-9);
    assert!((share(&oracle) - summary["precision_share_mean"].as_f64().unwrap()).abs() < 0.05);
    let o = bin()
        .args(["plan", "--run"])
        .arg(tmp.path().join("x"))
        .arg("--phases-from")
        .arg(&data)
        .output()
        .unwrap();
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("--proxy-chunk"));
    let o = bin()
        .args(["plan", "--proxy-chunk", "50", "--run"])
        .arg(&oracle)
        .arg("--phases-from")
        .arg(&data)
        .output()
        .unwrap();
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("not empty"));

    // speed-test: the uncompressed replay succeeds; same seed, same table.
    let (s1, s2) = (tmp.path().join("s1"), tmp.path().join("s2"));
    for s in [&s1, &s2] {
        run_ok(
            &[
                "speed-test",
                "--task",
                "transfer_cube",
                "--style",
                "scripted",
                "--episodes",
                "2",
                "--rates",
                "3",
                "--benchmark",
                "servo-lag",
            ],
            &[("--assets", &assets), ("--out", s)],
        );
    }
    let speed = read_json(&s1.join("speed.json"));
    assert_eq!(speed, read_json(&s2.join("speed.json")));
    let rows = speed["rows"].as_array().unwrap();
    let origin = rows.iter().find(|r| r["scope"] == "origin").unwrap();
    assert_eq!(
        (origin["successes"].as_u64(), origin["episodes"].as_u64()),
        (Some(2), Some(2))
    );
    let scopes: Vec<&str> = rows.iter().filter_map(|r| r["scope"].as_str()).collect();
    for s in [
        "all",
        "precision",
        "casual",
        "grasp",
        "handover",
        "phase-oracle",
        "inverse-oracle",
    ] {
        assert!(scopes.contains(&s), "{s} missing from {scopes:?}");
    }
    // 3× everywhere commands a third of the steps (the last one lands on the final frame).
    let all3 = rows
        .iter()
        .find(|r| r["scope"] == "all" && r["rate"] == 3)
        .unwrap();
    let len = origin["mean_commanded_len"].as_f64().unwrap();
    assert!((all3["mean_commanded_len"].as_f64().unwrap() - (len / 3.0).ceil()).abs() <= 1.0);
    assert!(std::fs::read_to_string(s1.join("speed.md"))
        .unwrap()
        .contains("| grasp |"));
    let o = bin()
        .args(["speed-test", "--task", "transfer_cube", "--out"])
        .arg(&s1)
        .arg("--assets")
        .arg(&assets)
        .output()
        .unwrap();
    assert!(
        !o.status.success() && String::from_utf8_lossy(&o.stderr).contains("does not exist yet")
    );
}

/// `compare` at tiny size: every arm's row (origin and demospeedup at both checkpoints), pooled
/// statistics, the plot, the report with its GIFs, result files that `--report` turns back into
/// the same table, a re-run that only reads, and clear errors for arms that do not exist.
#[test]
fn compare_every_arm_tiny_resumes_and_reports() {
    let tmp = tempfile::tempdir().unwrap();
    let assets = assets();
    let out = tmp.path().join("cmp");
    let tiny = [
        "compare",
        "--episodes",
        "3",
        "--style",
        "scripted",
        "--chunk",
        "10",
        "--proxy-steps",
        "12",
        "--fast-steps",
        "12",
        "--batch-size",
        "8",
        "--samples",
        "3",
        "--eval-episodes",
        "2",
        "--videos",
        "1",
    ];
    let first = run_ok(&tiny, &[("--assets", &assets), ("--out", &out)]);
    let table = read_json(&out.join("table.json"));
    let rows = table["rows"].as_array().unwrap();
    let arms = [
        "origin",
        "origin-high-gain",
        "test-time-2x",
        "constant-2x",
        "constant-3x",
        "constant-4x",
        "awe",
        "contact-oracle",
        "phase-oracle",
        "inverse-oracle",
        "demospeedup",
        "no-rbd",
        "no-geometric",
        "no-high-gain",
    ];
    for arm in arms {
        let r: Vec<_> = rows.iter().filter(|r| r["arm"] == arm).collect();
        let want = if arm == "origin" || arm == "demospeedup" {
            2
        } else {
            1
        };
        assert_eq!(r.len(), want, "{arm}");
        assert_eq!(r[0]["checkpoint"], "last");
        assert_eq!(r[0]["lengths"].as_array().unwrap().len(), 2, "{arm}");
        assert_eq!(r[0]["benchmark"], "servo-lag", "compare's default setting");
    }
    assert_eq!(rows.len(), 16);
    // A constant rate k realises about k× on the plan (replicate-before-downsample keeps every
    // observation; only an episode's last frames walk less).
    for (arm, k) in [
        ("constant-2x", 2.0),
        ("constant-3x", 3.0),
        ("constant-4x", 4.0),
    ] {
        let r = rows.iter().find(|r| r["arm"] == arm).unwrap();
        let s = r["plan_speedup"].as_f64().unwrap();
        assert!(s > k - 0.2 && s <= k + 1e-9, "{arm}: {s}");
    }
    // Arms that share a policy share its cell.
    let dir_of = |arm: &str| rows.iter().find(|r| r["arm"] == arm).unwrap()["policy_dir"].clone();
    assert_eq!(dir_of("origin"), dir_of("origin-high-gain"));
    assert_eq!(dir_of("origin"), dir_of("test-time-2x"));
    assert_ne!(dir_of("demospeedup"), dir_of("no-rbd"));
    assert_eq!(dir_of("demospeedup"), dir_of("no-high-gain"));
    assert_ne!(dir_of("demospeedup"), dir_of("no-geometric"));
    let pooled = table["pooled"].as_array().unwrap();
    assert_eq!(pooled.len(), 16);
    // AWE* is bisected to halve the demonstrations.
    let awe = rows.iter().find(|r| r["arm"] == "awe").unwrap();
    let s = awe["plan_speedup"].as_f64().unwrap();
    assert!((1.9..=2.0).contains(&s), "AWE* speed-up {s}");
    // No replicate-before-downsample: the policy saw one shorter episode per demonstration.
    let no_rbd = std::path::PathBuf::from(dir_of("no-rbd").as_str().unwrap());
    assert_eq!(read_json(&no_rbd.join("policy.json"))["no_rbd"], true);
    let test_time = rows.iter().find(|r| r["arm"] == "test-time-2x").unwrap();
    let cell = out
        .join("cells")
        .join(test_time["config_hash"].as_str().unwrap());
    assert!(std::fs::read_to_string(cell.join("config.toml"))
        .unwrap()
        .contains("test_time_stride = 2"));
    assert!(pooled.iter().all(
        |p| p["mcnemar_p_vs_origin"].is_number() && p["mcnemar_p_vs_phase_oracle"].is_number()
    ));
    assert!(out.join("pareto.png").is_file());
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    for arm in ["origin", "constant-3x", "demospeedup"] {
        let gif = format!("videos/{arm}/videos/episode_0.gif");
        assert!(html.contains(&gif) && out.join(&gif).is_file(), "{gif}");
    }
    // Each result file says where its policy was trained and evaluated (one libtorch thread per
    // rollout), since the same seed is another sample on another CPU.
    let result = read_json(&out.join("results/servo-lag/transfer_cube/act/origin/seed0-last.json"));
    let (train_host, eval_host) = (&result["train_host"], &result["eval_host"]);
    assert!(train_host["cpu"].is_string() && train_host["features"].is_array());
    assert_eq!(train_host["cpu"], eval_host["cpu"]);
    assert_eq!(eval_host["threads"], 1);
    assert!(train_host["libtorch"]
        .as_str()
        .unwrap()
        .starts_with("2.13.0"));
    let policy = read_json(
        &std::path::PathBuf::from(dir_of("origin").as_str().unwrap()).join("policy.json"),
    );
    assert_eq!(&policy["host"], train_host);
    // The result files give back the same table.
    let md = std::fs::read_to_string(out.join("table.md")).unwrap();
    let report = run_ok(&["compare"], &[("--report", &out.join("results"))]);
    assert_eq!(String::from_utf8_lossy(&report.stdout).trim(), md.trim());
    // A re-run finds every cell done and writes the same table.
    let again = run_ok(&tiny, &[("--assets", &assets), ("--out", &out)]);
    let stdout = String::from_utf8_lossy(&again.stdout);
    let cells = stdout
        .lines()
        .filter(|l| l.starts_with("compare: cell "))
        .count();
    let done = stdout
        .lines()
        .filter(|l| l.starts_with("compare: cell ") && l.contains("(done)"))
        .count();
    assert!(cells > 20 && done == cells, "{stdout}");
    assert_eq!(read_json(&out.join("table.json")), table);
    assert!(String::from_utf8_lossy(&first.stdout).contains("Premise test: the phase oracle"));
    // The contact oracle's window matches DemoSpeedup's precision share (as near as whole
    // frames allow).
    let share = |arm: &str| {
        rows.iter().find(|r| r["arm"] == arm).unwrap()["precision_share"]
            .as_f64()
            .unwrap()
    };
    assert!(
        (share("contact-oracle") - share("demospeedup")).abs() < 0.15,
        "{} vs {}",
        share("contact-oracle"),
        share("demospeedup")
    );
    // The opt-in arm with automatic rates: its own label cell, plan.json carrying the pick.
    let auto = [&tiny[..], &["--arms", "demospeedup-auto"]].concat();
    run_ok(&auto, &[("--assets", &assets), ("--out", &out)]);
    let t = read_json(&out.join("table.json"));
    let row = &t["rows"].as_array().unwrap()[0];
    assert_eq!(row["arm"], "demospeedup-auto");
    let plan = read_json(&Path::new(row["plan_dir"].as_str().unwrap()).join("plan.json"));
    assert_eq!(plan["auto"]["by"], "sim");
    assert_eq!(plan["r_low"], plan["auto"]["r_low"]);
    // Two trainings of every fast policy (`--fast-seeds`): the seed's own is the cell made
    // above, training seed 5 adds one per arm with a plan, and each arm's row pools both.
    let twice = [
        &tiny[..],
        &[
            "--arms",
            "origin,phase-oracle,demospeedup",
            "--fast-seeds",
            "seed,5",
        ],
    ]
    .concat();
    let o = run_ok(&twice, &[("--assets", &assets), ("--out", &out)]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("train demospeedup seed 0 (done)")
            && stdout.contains("train demospeedup seed 0 (training seed 5) ·"),
        "{stdout}"
    );
    let t = read_json(&out.join("table.json"));
    let rows2 = t["rows"].as_array().unwrap();
    let count = |arm: &str| rows2.iter().filter(|r| r["arm"] == arm).count();
    assert_eq!(
        (count("origin"), count("phase-oracle"), count("demospeedup")),
        (2, 2, 4)
    );
    let own = rows2
        .iter()
        .find(|r| r["arm"] == "demospeedup" && r.get("fast_seed").is_none())
        .unwrap();
    assert_eq!(own["policy_dir"], dir_of("demospeedup"));
    let other = read_json(
        &out.join("results/servo-lag/transfer_cube/act/demospeedup/seed0-training5-last.json"),
    );
    assert_eq!(other["row"]["fast_seed"], 5);
    assert_ne!(other["row"]["policy_dir"], dir_of("demospeedup"));
    let pooled = t["pooled"].as_array().unwrap();
    let fast = pooled
        .iter()
        .find(|p| p["arm"] == "demospeedup" && p["checkpoint"] == "last")
        .unwrap();
    assert_eq!(
        (fast["trainings"].as_u64(), fast["rollouts"].as_u64()),
        (Some(2), Some(4))
    );
    let md = std::fs::read_to_string(out.join("table.md")).unwrap();
    assert!(md.contains("| demospeedup (2 trainings) | last |"), "{md}");
    let err = run_err(
        &[&tiny[..], &["--fast-seeds", "0,seed"]].concat(),
        &[
            ("--assets", &assets),
            ("--out", &tmp.path().join("bad-seeds")),
        ],
    );
    assert!(
        err.contains("training seed 0 comes twice beside seed 0"),
        "{err}"
    );
    assert!(!tmp.path().join("bad-seeds").exists());
    for (arms, msg) in [
        ("origin,nope", "unknown arm `nope`"),
        ("diffusion", "unknown arm `diffusion`"),
        ("demospeedup-2-21", "unknown arm `demospeedup-2-21`"),
        ("constant-0x", "demospeedup-L-H (strides 1–20)"),
    ] {
        let o = bin()
            .args(["compare", "--arms", arms])
            .arg("--out")
            .arg(tmp.path().join("bad"))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains(msg), "{err}");
        assert!(
            !tmp.path().join("bad").exists(),
            "nothing written on a refused argument"
        );
    }
}

/// `compare --policy diffusion` at tiny size: every arm runs with Diffusion Policy as proxy and
/// fast policy, the fast policies' horizon half the proxy's (a multiple of 8) wherever
/// geometric consistency would pick K, the proxy's K for `no-geometric`.
#[test]
fn compare_diffusion_every_arm_tiny() {
    let tmp = tempfile::tempdir().unwrap();
    let assets = assets();
    let out = tmp.path().join("cmp");
    run_ok(
        &[
            "compare",
            "--policy",
            "diffusion",
            "--episodes",
            "3",
            "--style",
            "scripted",
            "--chunk",
            "16",
            "--proxy-steps",
            "4",
            "--fast-steps",
            "4",
            "--batch-size",
            "8",
            "--samples",
            "2",
            "--eval-episodes",
            "1",
            "--videos",
            "0",
        ],
        &[("--assets", &assets), ("--out", &out)],
    );
    let table = read_json(&out.join("table.json"));
    let rows = table["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 16);
    assert!(rows.iter().all(|r| r["policy"] == "diffusion"));
    for r in rows {
        let dir = Path::new(r["policy_dir"].as_str().unwrap());
        let p = read_json(&dir.join("policy.json"));
        assert_eq!(p["policy"], "diffusion", "{}", r["arm"]);
        let k = p["config"]["horizon"].as_u64().unwrap();
        let want = match r["arm"].as_str().unwrap() {
            "origin" | "origin-high-gain" | "test-time-2x" | "no-geometric" => 16,
            _ => 8,
        };
        assert_eq!(k, want, "{}", r["arm"]);
    }
    let md = std::fs::read_to_string(out.join("table.md")).unwrap();
    assert!(md.contains("· Diffusion Policy ·"), "{md}");
}

/// `study labels` at tiny size: every proxy variant asked for (ACT's and Diffusion Policy's) is
/// trained once, sampled once, and scored under every estimator and segmentation; a re-run
/// keeps every cell; a run with fewer proxies keeps the others' rows in the seed's file.
#[test]
fn study_labels_tiny_scores_every_variant() {
    let tmp = tempfile::tempdir().unwrap();
    let assets = assets();
    let out = tmp.path().join("study");
    let tiny = [
        "study",
        "labels",
        "--seeds",
        "7",
        "--proxies",
        "default,free-bits,camera,dp",
        "--checkpoints",
        "last",
        "--episodes",
        "2",
        "--style",
        "scripted",
        "--chunk",
        "8",
        "--proxy-steps",
        "6",
        "--batch-size",
        "4",
        "--samples",
        "3",
        "--max-samples",
        "5",
    ];
    run_ok(&tiny, &[("--assets", &assets), ("--out", &out)]);
    let study = read_json(&out.join("study.json"));
    let rows = study["rows"].as_array().unwrap();
    // 4 proxies × 1 checkpoint × 18 estimators (6 + 6 without the grippers at N = 3, 3 + 3
    // at N = 5) × 11 segmentations.
    assert_eq!(rows.len(), 4 * 18 * 11);
    // Smoothing only merges and drops whole runs of the unsmoothed labels: with gaps ≤ 10
    // closed and runs < 30 dropped, it differs from `paper-mcs10` somewhere in the study.
    let seg_row = |r: &serde_json::Value, seg: &str| {
        rows.iter()
            .find(|o| {
                o["proxy"] == r["proxy"]
                    && o["estimator"] == r["estimator"]
                    && o["segmentation"] == seg
            })
            .unwrap()
            .clone()
    };
    let smoothed: Vec<_> = rows
        .iter()
        .filter(|r| r["segmentation"] == "paper-mcs10")
        .map(|r| (r.clone(), seg_row(r, "paper-mcs10-smooth")))
        .collect();
    assert_eq!(smoothed.len(), 4 * 18);
    assert!(
        smoothed
            .iter()
            .any(|(a, b)| a["precision_share"] != b["precision_share"]),
        "smoothing changed no labels"
    );
    // A pool window of 20 chunks is all K = 8 of them: the same curve, the same labels.
    for r in rows
        .iter()
        .filter(|r| r["estimator"] == "centred-scott-arms")
    {
        let w20 = rows
            .iter()
            .find(|o| {
                o["proxy"] == r["proxy"]
                    && o["segmentation"] == r["segmentation"]
                    && o["estimator"] == "centred-scott-arms-window20"
            })
            .unwrap();
        for k in [
            "auc",
            "precision_f1",
            "precision_share",
            "best_threshold_f1",
        ] {
            assert_eq!(r[k], w20[k], "{k}: {r} vs {w20}");
        }
    }
    // A higher cut keeps every precision cluster of a lower one: the share never falls.
    let share = |p: &serde_json::Value, e: &serde_json::Value, seg: &str| {
        rows.iter()
            .find(|r| r["proxy"] == *p && r["estimator"] == *e && r["segmentation"] == seg)
            .and_then(|r| r["precision_share"].as_f64())
            .unwrap()
    };
    for r in rows.iter().filter(|r| r["segmentation"] == "paper") {
        let (p, e) = (&r["proxy"], &r["estimator"]);
        let (s0, s2, s4) = (
            share(p, e, "paper"),
            share(p, e, "paper-cut0.2"),
            share(p, e, "paper-cut0.4"),
        );
        assert!(s0 <= s2 && s2 <= s4, "{p} {e}: {s0} {s2} {s4}");
    }
    for r in rows {
        let f1 = r["precision_f1"].as_f64().unwrap();
        let share = r["precision_share"].as_f64().unwrap();
        assert!(
            (0.0..=1.0).contains(&f1) && (0.0..=1.0).contains(&share),
            "{r}"
        );
        let auc = r["auc"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&auc), "{r}");
        let best = r["best_threshold_f1"].as_f64().unwrap();
        assert!(best > 0.0 && best <= 1.0, "{r}");
        let t = r["true_share"].as_f64().unwrap();
        assert!(t > 0.0 && t < 1.0, "the recorder marks both phases: {r}");
        assert!(r["planned_speedup"].as_f64().unwrap() >= 2.0 - 1e-9, "{r}");
        assert!(r["sample_spread"].as_f64().unwrap() > 0.0, "{r}");
        // Diffusion Policy has no latent, so no KL.
        let dp = r["proxy"] == "dp";
        assert_eq!(r["proxy_kl"].as_f64().is_some(), !dp, "{r}");
    }
    let names: std::collections::BTreeSet<&str> = rows
        .iter()
        .map(|r| r["estimator"].as_str().unwrap())
        .collect();
    for n in [
        "pooled",
        "centred-scott-n5",
        "chunk-spread",
        "official",
        "centred-scott-arms",
        "centred-scott-arms-n5",
        "relative-arms-window10",
        "relative-arms-window10-n5",
    ] {
        assert!(names.contains(n), "{names:?}");
    }
    // Without the grippers the KDE sees 12 dims: another curve, another Scott bandwidth.
    let row = |est: &str| {
        rows.iter()
            .find(|r| {
                r["proxy"] == "default" && r["estimator"] == est && r["segmentation"] == "paper"
            })
            .unwrap()
    };
    assert_ne!(
        row("centred-scott")["bandwidth"],
        row("centred-scott-arms")["bandwidth"]
    );
    // Starting each precision phase earlier only adds precision frames: the share grows with
    // the anticipation, for every proxy and estimator.
    let share = |r: &serde_json::Value, seg: &str| {
        rows.iter()
            .find(|o| {
                o["proxy"] == r["proxy"]
                    && o["estimator"] == r["estimator"]
                    && o["segmentation"] == seg
            })
            .unwrap()["precision_share"]
            .as_f64()
            .unwrap()
    };
    let mut grew = false;
    for r in rows.iter().filter(|r| r["segmentation"] == "paper") {
        let s: Vec<f64> = ["paper", "paper-ahead10", "paper-ahead20", "paper-ahead30"]
            .iter()
            .map(|seg| share(r, seg))
            .collect();
        assert!(s.windows(2).all(|w| w[0] <= w[1] + 1e-12), "{s:?}: {r}");
        grew |= s[3] > s[0];
    }
    assert!(grew, "some labels have a precision phase after frame 0");
    let seed_json = read_json(&out.join("results/servo-lag/transfer_cube/seed7.json"));
    let arms = seed_json["estimators"]
        .as_array()
        .unwrap()
        .iter()
        .find(|e| e["name"] == "centred-scott-arms")
        .unwrap();
    let want: Vec<u64> = (0..6).chain(7..13).collect();
    assert_eq!(arms["dims"], serde_json::json!(want));
    // The cells whose folder name starts with `prefix`.
    let cells = |prefix: &str| -> Vec<PathBuf> {
        std::fs::read_dir(out.join("cells"))
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.file_name().unwrap().to_string_lossy().starts_with(prefix))
            .collect()
    };
    // The free-bits proxy is its own training cell with the floor in its policy.json.
    let trains: Vec<serde_json::Value> = cells("train-")
        .iter()
        .map(|t| read_json(&t.join("policy.json")))
        .collect();
    assert_eq!(trains.len(), 4);
    let families: Vec<String> = trains.iter().map(|p| p["policy"].to_string()).collect();
    assert_eq!(
        families.iter().filter(|f| *f == "\"diffusion\"").count(),
        1,
        "{families:?}"
    );
    let floors: Vec<f64> = trains
        .iter()
        .map(|p| p["config"]["kl_free_bits"].as_f64().unwrap_or(0.0))
        .collect();
    assert!(
        floors.contains(&0.25) && floors.contains(&0.0),
        "{floors:?}"
    );
    // The camera proxy sees qpos and the top camera, no object state, trained on the same
    // episodes recorded again with the camera.
    let cams: Vec<&serde_json::Value> = trains
        .iter()
        .map(|p| &p["spec"])
        .filter(|s| s["n_cameras"] == 1)
        .collect();
    assert_eq!(cams.len(), 1, "{cams:?}");
    assert_eq!(cams[0]["env_state_dim"], 0);
    let demos = cells("demos-").len();
    assert_eq!(demos, 2);
    let seed_file = out.join("results/servo-lag/transfer_cube/seed7.json");
    assert_eq!(read_json(&seed_file)["rows"], study["rows"]);
    let md = std::fs::read_to_string(out.join("study.md")).unwrap();
    assert!(md.contains("| free-bits | last | chunk-spread |"), "{md}");
    let again = run_ok(&tiny, &[("--assets", &assets), ("--out", &out)]);
    let text = String::from_utf8_lossy(&again.stdout);
    assert!(text.contains("kept from an earlier run"), "{text}");
    assert_eq!(
        read_json(&out.join("study.json")),
        study,
        "a re-run scores the same"
    );

    // Re-scoring one proxy keeps the others' rows in the seed's file, and names the run that
    // made them.
    let mut dp_only = tiny.to_vec();
    dp_only[5] = "dp";
    dp_only[21] = "3";
    run_ok(&dp_only, &[("--assets", &assets), ("--out", &out)]);
    let merged = read_json(&seed_file);
    // The ACT rows kept (18 estimators each), dp's re-scored at N = 3 (12); 11 segmentations.
    assert_eq!(merged["rows"].as_array().unwrap().len(), (3 * 18 + 12) * 11);
    // The distinct values of `field` over the entries of list `list`.
    let values = |list: &str, field: &str| -> std::collections::BTreeSet<String> {
        merged[list]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| r[field].as_str().unwrap().to_string())
            .collect()
    };
    let proxies = values("rows", "proxy");
    assert_eq!(
        proxies,
        ["camera", "default", "dp", "free-bits"]
            .map(String::from)
            .into()
    );
    // The first run drew N = 5 as well: its estimators stay described beside the kept rows.
    let described = values("estimators", "name");
    assert!(described.contains("centred-scott-n5"), "{described:?}");
    let earlier = merged["earlier"].as_array().unwrap();
    assert_eq!(earlier.len(), 1, "{merged}");
    assert!(earlier[0]["command"]
        .as_str()
        .unwrap()
        .contains("--proxies default,free-bits,camera,dp"));
    assert!(merged["command"]
        .as_str()
        .unwrap()
        .contains("--proxies dp "));
    // `--install` merges the seed file into a results tree: a first install copies it; a row
    // that differs there is refused with nothing written; the earlier file's other rows stay.
    let repo = tmp.path().join("repo");
    let installed = repo.join("servo-lag/transfer_cube/seed7.json");
    let install = [
        ("--assets", assets.as_path()),
        ("--out", &out),
        ("--install", &repo),
    ];
    run_ok(&dp_only, &install);
    let first = read_json(&installed);
    assert_eq!(first["rows"], merged["rows"]);
    assert!(
        first["note"]
            .as_str()
            .unwrap()
            .ends_with(": no earlier file"),
        "{first}"
    );
    let mut extra = first["rows"][0].clone();
    extra["checkpoint"] = "best".into();
    let mut earlier = first.clone();
    earlier["commit"] = "0123abc".into();
    earlier["rows"].as_array_mut().unwrap().push(extra.clone());
    let mut tampered = earlier.clone();
    tampered["rows"][3]["precision_f1"] = 0.123.into();
    std::fs::write(&installed, tampered.to_string()).unwrap();
    let err = run_err(&dp_only, &install);
    assert!(
        err.contains(&installed.display().to_string())
            && err.contains("field `precision_f1` (0.123 there")
            && err.contains("bit for bit"),
        "{err}"
    );
    assert_eq!(read_json(&installed), tampered, "nothing written");
    std::fs::write(&installed, earlier.to_string()).unwrap();
    run_ok(&dp_only, &install);
    let after = read_json(&installed);
    let rows = after["rows"].as_array().unwrap();
    assert_eq!(rows.len(), merged["rows"].as_array().unwrap().len() + 1);
    assert_eq!(rows.last(), Some(&extra));
    let note = after["note"].as_str().unwrap();
    assert!(
        note.ends_with(&format!(
            ": {} rows shared with the earlier file (commit 0123abc) reproduced bit for bit, 1 of its rows kept",
            rows.len() - 1
        )),
        "{note}"
    );
    assert!(after["earlier"]
        .as_array()
        .unwrap()
        .iter()
        .any(|e| e["commit"] == "0123abc"));

    // The report says over how many seeds a proxy's means are.
    let one_seed = tmp.path().join("report/servo-lag/transfer_cube");
    std::fs::create_dir_all(&one_seed).unwrap();
    std::fs::copy(&seed_file, one_seed.join("seed7.json")).unwrap();
    let mut other = merged.clone();
    let rows8: Vec<serde_json::Value> = merged["rows"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|r| r["proxy"] != "dp")
        .map(|r| {
            let mut r = r.clone();
            r["seed"] = 8.into();
            r
        })
        .collect();
    other["rows"] = rows8.into();
    std::fs::write(one_seed.join("seed8.json"), other.to_string()).unwrap();
    // A world-heading seed file sits in its own setting folder and gets its own table.
    let world = tmp.path().join("report/servo-lag-world/transfer_cube");
    std::fs::create_dir_all(&world).unwrap();
    std::fs::copy(&seed_file, world.join("seed7.json")).unwrap();
    let o = run_ok(
        &["study", "labels"],
        &[("--report", &tmp.path().join("report"))],
    );
    let md = String::from_utf8_lossy(&o.stdout);
    assert!(
        md.contains("#### Labels study · transfer_cube · `servo-lag` · heading face · seeds 7, 8"),
        "{md}"
    );
    assert!(
        md.contains("#### Labels study · transfer_cube · `servo-lag` · heading world · seeds 7 "),
        "{md}"
    );
    assert!(md.contains("| dp (1 of 2 seeds) | last | pooled |"), "{md}");
    assert!(md.contains("| free-bits | last | pooled |"), "{md}");

    // Diffusion Policy's horizon is checked before anything runs.
    let mut bad = tiny.to_vec();
    bad[13] = "6";
    let bad_out = tmp.path().join("bad");
    let err = run_err(&bad, &[("--assets", &assets), ("--out", &bad_out)]);
    assert!(
        err.contains("--proxies dp") && err.contains("multiple of 8"),
        "{err}"
    );
    assert!(!tmp.path().join("bad").exists());
}

/// `plan --auto` on a tiny recorded set: every candidate scored by replaying its accelerated
/// demonstrations, the fastest admissible one picked and written into plan.json; `--auto-by
/// demos` uses the demonstrator's speeds only.
#[test]
fn plan_auto_scores_candidates_and_picks_the_fastest_admissible() {
    let tmp = tempfile::tempdir().unwrap();
    let assets = assets();
    let data = tmp.path().join("demos");
    run_ok(
        &[
            "record",
            "--task",
            "transfer_cube",
            "--episodes",
            "2",
            "--seed",
            "5",
            "--benchmark",
            "servo-lag",
        ],
        &[("--assets", &assets), ("--out", &data)],
    );
    let sim = tmp.path().join("sim");
    run_ok(
        &["plan", "--proxy-chunk", "50", "--auto"],
        &[
            ("--run", &sim),
            ("--phases-from", &data),
            ("--dataset", &data),
            ("--assets", &assets),
        ],
    );
    let auto = read_json(&sim.join("auto.json"));
    let plan = read_json(&sim.join("plan.json"));
    assert_eq!(plan["auto"], auto, "plan.json carries the same scores");
    assert_eq!(auto["by"], "sim");
    assert_eq!(
        auto["reference"]["success"], 1.0,
        "the demos replay unaccelerated"
    );
    // 9 phased pairs at 5 leads each, and the 5 constant pairs.
    let c = auto["candidates"].as_array().unwrap();
    assert_eq!(c.len(), 9 * 5 + 5);
    let key = |s: &serde_json::Value| {
        (
            s["r_low"].as_u64().unwrap(),
            s["r_high"].as_u64().unwrap(),
            s["lead"].as_u64().unwrap_or(0),
        )
    };
    let (lo, hi, lead) = key(&auto);
    assert_eq!(key(&plan), (lo, hi, lead), "plan.json walks the pick");
    let picked = c.iter().find(|s| key(s) == (lo, hi, lead)).unwrap();
    // A longer lead walks more frames at r_low: never faster.
    for (l, h) in [(1, 4), (2, 4), (2, 6), (3, 5)] {
        let speed: Vec<f64> = [0, 10, 20, 30, 40]
            .iter()
            .map(|&d| {
                c.iter().find(|s| key(s) == (l, h, d)).unwrap()["speedup"]
                    .as_f64()
                    .unwrap()
            })
            .collect();
        assert!(speed.windows(2).all(|w| w[1] <= w[0]), "{l}/{h}: {speed:?}");
    }
    // With the lead the replays are of the led targets: recorded, and they replay otherwise.
    let led = tmp.path().join("sim_led");
    run_ok(
        &[
            "plan",
            "--proxy-chunk",
            "50",
            "--auto",
            "--lag-lead",
            "auto",
        ],
        &[
            ("--run", &led),
            ("--phases-from", &data),
            ("--dataset", &data),
            ("--assets", &assets),
        ],
    );
    let led_auto = read_json(&led.join("auto.json"));
    assert_eq!(led_auto["reference"]["lag_lead"], "auto");
    assert_eq!(auto["reference"]["lag_lead"], "off");
    // Unaccelerated, the lead is zero: the same reference replay.
    assert_eq!(
        led_auto["reference"]["success"],
        auto["reference"]["success"]
    );
    let lc = led_auto["candidates"].as_array().unwrap();
    assert_eq!(lc.len(), c.len());
    assert!(
        lc.iter()
            .zip(c)
            .any(|(a, b)| a["admission"]["tracking_p99"] != b["admission"]["tracking_p99"]),
        "the lead changes the replays"
    );
    let err = run_err(
        &[
            "plan",
            "--proxy-chunk",
            "50",
            "--auto",
            "--auto-by",
            "demos",
            "--lag-lead",
            "auto",
        ],
        &[
            ("--run", &tmp.path().join("demos_led")),
            ("--phases-from", &data),
            ("--dataset", &data),
        ],
    );
    assert!(err.contains("--auto-by sim"), "{err}");
    assert_eq!(picked["admissible"], true);
    let fastest = c
        .iter()
        .filter(|s| s["admissible"] == true)
        .map(|s| s["speedup"].as_f64().unwrap())
        .fold(0.0, f64::max);
    assert_eq!(picked["speedup"].as_f64().unwrap(), fastest);
    // By default replay success alone admits: within 4 points of the unaccelerated replay.
    assert!(auto["reference"]["tracking_bound"].is_null());
    assert!(auto.get("fallback").is_none(), "something replays as well");
    for s in c {
        let ok = s["admission"]["success"].as_f64().unwrap() >= 1.0 - 0.04 - 1e-12;
        assert_eq!(s["admissible"], ok, "{s}");
    }
    // The tracking bound at 1× the reference's p99 (the rule as first specified) admits none
    // of these face-heading candidates under servo lag, and `--auto` falls back to the most
    // successful (README "How good the labels are, and choosing the rates").
    let strict = tmp.path().join("strict");
    run_ok(
        &[
            "plan",
            "--proxy-chunk",
            "50",
            "--auto",
            "--auto-tracking",
            "1",
        ],
        &[
            ("--run", &strict),
            ("--phases-from", &data),
            ("--dataset", &data),
            ("--assets", &assets),
        ],
    );
    let bounded = read_json(&strict.join("auto.json"));
    assert_eq!(bounded["reference"]["tracking_bound"], 1.0);
    let reference_p99 = bounded["reference"]["tracking_p99"].as_f64().unwrap();
    for s in bounded["candidates"].as_array().unwrap() {
        let tracks = s["admission"]["tracking_p99"].as_f64().unwrap() <= reference_p99;
        let succeeds = s["admission"]["success"].as_f64().unwrap() >= 1.0 - 0.04 - 1e-12;
        assert_eq!(s["admissible"], tracks && succeeds, "{s}");
        // Without a lead, every candidate enters its precision phases lagging.
        if s["lead"] == 0 {
            assert!(!tracks, "{s}");
        }
    }
    let none = !bounded["candidates"]
        .as_array()
        .unwrap()
        .iter()
        .any(|s| s["admissible"] == true);
    assert_eq!(bounded.get("fallback").is_some(), none);
    // Under servo lag, rushing every frame tracks worse and worse: constant 2× … 6×.
    let tracking: Vec<f64> = (2..=6)
        .map(|k| {
            c.iter()
                .find(|s| s["r_low"] == k && s["r_high"] == k)
                .unwrap()["admission"]["tracking_p99"]
                .as_f64()
                .unwrap()
        })
        .collect();
    assert!(tracking.windows(2).all(|w| w[0] < w[1]), "{tracking:?}");
    let demos = tmp.path().join("demos-rule");
    run_ok(
        &[
            "plan",
            "--proxy-chunk",
            "50",
            "--auto",
            "--auto-by",
            "demos",
        ],
        &[
            ("--run", &demos),
            ("--phases-from", &data),
            ("--dataset", &data),
        ],
    );
    let auto = read_json(&demos.join("auto.json"));
    assert_eq!(auto["by"], "demos");
    let (max_lo, max_hi) = (
        auto["reference"]["max_r_low"].as_u64().unwrap(),
        auto["reference"]["max_r_high"].as_u64().unwrap(),
    );
    let (lo, hi) = (
        auto["r_low"].as_u64().unwrap(),
        auto["r_high"].as_u64().unwrap(),
    );
    assert!(lo <= max_lo && hi <= max_hi && lo <= hi, "{auto}");
    // A run folder holding only the marker a failed call left is taken as empty.
    let retry = tmp.path().join("retry");
    std::fs::create_dir(&retry).unwrap();
    std::fs::copy(demos.join(".demospeedup"), retry.join(".demospeedup")).unwrap();
    run_ok(
        &["plan", "--proxy-chunk", "50"],
        &[("--run", &retry), ("--phases-from", &data)],
    );
    assert!(retry.join("plan.json").exists());
}

/// Out-of-range numbers are refused where they are parsed, naming the flag and the range
/// (issue 10: `--r-low 0` used to loop forever, `--chunk` had no bound, `--threads 0` panicked).
#[test]
fn numeric_flags_are_range_checked() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("r");
    let r = run.to_str().unwrap();
    for (args, flag, range) in [
        (
            &["plan", "--run", r, "--r-low", "0"][..],
            "--r-low",
            "1..=20",
        ),
        (
            &["plan", "--run", r, "--r-high", "21"][..],
            "--r-high",
            "1..=20",
        ),
        (
            &["plan", "--run", r, "--chunk", "100000"][..],
            "--chunk",
            "1..=1000",
        ),
        (
            &["plan", "--run", r, "--chunk", "18446744073709551615"][..],
            "--chunk",
            "1..=1000",
        ),
        (
            &["plan", "--run", r, "--proxy-chunk", "0"][..],
            "--proxy-chunk",
            "1..=1000",
        ),
        (
            &["train", "--dataset", "d", "--out", r, "--threads", "0"][..],
            "--threads",
            "1..=1024",
        ),
        (
            &["label", "--proxy", "p", "--out", r, "--threads", "0"][..],
            "--threads",
            "1..=1024",
        ),
        (
            &["train", "--dataset", "d", "--out", r, "--val-fraction", "1"][..],
            "--val-fraction",
            "[0, 1)",
        ),
        (
            &["run", "--out", r, "--r-low", "0"][..],
            "--r-low",
            "1..=20",
        ),
    ] {
        let o = bin().args(args).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{args:?}");
        assert!(err.contains(flag) && err.contains(range), "{args:?}: {err}");
        assert!(!run.exists(), "{args:?} wrote {}", run.display());
    }
}

#[test]
fn progress_is_plain_lines_off_a_terminal() {
    // Under a scheduler stderr is a file: each stage prints plain lines (every 5 % or 30 s), not
    // a bar's escape codes.
    let tmp = tempfile::tempdir().unwrap();
    let o = demo(&tmp.path().join("r"));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(!e.contains('\x1b'), "escape codes in a log: {e:?}");
    for line in [
        "samples: 1/3 (33 %) · ",
        "samples: 3/3 (100 %) · ",
        "samples: 3/3 done in ",
        "entropy: 3/3 done in ",
        "plots: 3/3 done in ",
    ] {
        assert!(e.contains(line), "expected `{line}` in:\n{e}");
    }
    let quiet = bin()
        .env("DEMOSPEEDUP_PROGRESS", "none")
        .args(["demo", "--episodes", "2", "--frames", "40", "--out"])
        .arg(tmp.path().join("q"))
        .output()
        .unwrap();
    assert!(quiet.status.success() && quiet.stderr.is_empty());
    // Rollouts report as they finish.
    let o = bin()
        .args([
            "eval",
            "--task",
            "transfer_cube",
            "--policy",
            "scripted",
            "--episodes",
            "2",
            "--max-steps",
            "40",
            "--out",
        ])
        .arg(tmp.path().join("ev"))
        .arg("--assets")
        .arg(assets())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stderr).contains("eval: 2/2 done in "));
}

#[test]
fn label_shards_merge_to_the_unsharded_files_byte_for_byte() {
    let tmp = tempfile::tempdir().unwrap();
    let r = tmp.path().join("r");
    assert!(demo(&r).status.success());
    let proxy = tmp.path().join("proxy");
    let o = bin()
        .args([
            "train",
            "--steps",
            "6",
            "--chunk",
            "12",
            "--val-every",
            "3",
            "--checkpoint-every",
            "3",
            "--dataset",
        ])
        .arg(r.join("dataset"))
        .arg("--out")
        .arg(&proxy)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // Fixed h (scored in the shards) and Scott's h (the merge scores the shards' samples).
    for bandwidth in ["1", "scott"] {
        let label = |out: &Path, extra: &[&str]| {
            bin()
                .args([
                    "label",
                    "--samples",
                    "3",
                    "--estimator",
                    "centred",
                    "--bandwidth",
                    bandwidth,
                    "--proxy",
                ])
                .arg(&proxy)
                .arg("--out")
                .arg(out)
                .args(extra)
                .output()
                .unwrap()
        };
        let whole = tmp.path().join(format!("whole-{bandwidth}"));
        let o = label(&whole, &[]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let sharded = tmp.path().join(format!("sharded-{bandwidth}"));
        // Shard 1 of 2 and a merge before shard 0 exists: the merge names what is missing.
        assert!(label(&sharded, &["--shard", "1/2"]).status.success());
        let o = label(&sharded, &["--merge"]);
        assert!(!o.status.success());
        assert!(String::from_utf8_lossy(&o.stderr).contains("shard(s) 0-of-2 missing"));
        // Shard 0 through the scheduler's variable; a re-run of a finished shard keeps it.
        let o = bin()
            .env("SLURM_ARRAY_TASK_ID", "0")
            .args([
                "label",
                "--samples",
                "3",
                "--estimator",
                "centred",
                "--bandwidth",
                bandwidth,
                "--shard",
                "auto/2",
                "--proxy",
            ])
            .arg(&proxy)
            .arg("--out")
            .arg(&sharded)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let again = label(&sharded, &["--shard", "1/2"]);
        assert!(String::from_utf8_lossy(&again.stdout).contains("kept"));
        // A merge with other sampling settings is refused.
        let o = bin()
            .args([
                "label",
                "--samples",
                "4",
                "--estimator",
                "centred",
                "--bandwidth",
                bandwidth,
                "--merge",
                "--proxy",
            ])
            .arg(&proxy)
            .arg("--out")
            .arg(&sharded)
            .output()
            .unwrap();
        assert!(String::from_utf8_lossy(&o.stderr).contains("other sampling or entropy settings"));
        let o = label(&sharded, &["--merge"]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        for f in ["entropy.json", "labels.json", "plan.json"] {
            assert_eq!(
                std::fs::read(whole.join(f)).unwrap(),
                std::fs::read(sharded.join(f)).unwrap(),
                "{f} ({bandwidth})"
            );
        }
        // Both name the machine that sampled: the merge from its shards' parts.
        let hosts =
            |d: &Path| read_json(&d.join("metrics.json"))["label"]["sampling_hosts"].clone();
        let (a, b) = (hosts(&whole), hosts(&sharded));
        assert_eq!(a.as_array().map(Vec::len), Some(1), "{a}");
        assert!(a[0]["cpu"].as_str().is_some_and(|c| !c.is_empty()), "{a}");
        assert_eq!(a, b, "one machine sampled both");
    }
}

#[test]
fn diffusion_policy_trains_from_the_command_line() {
    let tmp = tempfile::tempdir().unwrap();
    let r = tmp.path().join("r");
    assert!(demo(&r).status.success());
    let train = |out: &str, extra: &[&str]| {
        bin()
            .args([
                "train",
                "--policy",
                "diffusion",
                "--steps",
                "4",
                "--val-every",
                "2",
            ])
            .args(["--checkpoint-every", "2", "--dataset"])
            .arg(r.join("dataset"))
            .arg("--out")
            .arg(tmp.path().join(out))
            .args(extra)
            .output()
            .unwrap()
    };
    let o = train("dp", &["--chunk", "16"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let policy = read_json(&tmp.path().join("dp/policy.json"));
    assert_eq!(policy["policy"], "diffusion");
    assert_eq!(policy["config"]["horizon"], 16);
    assert_eq!(policy["execution"]["kind"], "chunk");
    // LeRobot's optimiser and scaling, Chi's EMA (the family's defaults), at the `cpu`
    // preset's learning rate.
    assert_eq!(policy["train"]["lr"], 1e-3);
    assert_eq!(policy["train"]["weight_decay"], 1e-6);
    assert_eq!(policy["train"]["betas"], serde_json::json!([0.95, 0.999]));
    assert_eq!(
        policy["train"]["lr_schedule"],
        serde_json::json!({"kind": "cosine", "warmup_steps": 500})
    );
    assert_eq!(policy["train"]["ema"]["power"], 0.75);
    assert_eq!(policy["config"]["clip_sample_range"], 1.0);
    // DDIM's 10 steps with fresh noise at each (η = 1), the family's default sampler.
    assert_eq!(
        policy["config"]["sampler"],
        serde_json::json!({"kind": "ddim", "steps": 10, "eta": 1.0})
    );
    let norm = read_json(&tmp.path().join("dp/normalization.json"));
    assert_eq!(norm["action_norm"], "min-max");
    assert!(tmp
        .path()
        .join("dp/checkpoints/last/train.safetensors")
        .is_file());
    let loss = read_json(&tmp.path().join("dp/loss.json"));
    assert!(loss[1]["train_mse"].as_f64().is_some() && loss[1]["train_kld"].is_null());
    // It labels: N samples per frame from DDIM, each sample's noise seeded by (episode, frame,
    // sample). The same run twice is identical; another batching draws the same noise, and the
    // values agree to float rounding (libtorch picks convolution kernels by batch size).
    let label = |out: &str, fpb: &str| {
        bin()
            .args([
                "label",
                "--samples",
                "3",
                "--frames-per-batch",
                fpb,
                "--proxy",
            ])
            .arg(tmp.path().join("dp"))
            .arg("--out")
            .arg(tmp.path().join(out))
            .output()
            .unwrap()
    };
    for (out, fpb) in [("l1", "32"), ("l1b", "32"), ("l2", "5")] {
        let o = label(out, fpb);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let bytes = |d: &str| std::fs::read(tmp.path().join(d).join("entropy.json")).unwrap();
    assert!(bytes("l1") == bytes("l1b"), "same seed, other entropy");
    let curves = |d: &str| -> Vec<f64> {
        read_json(&tmp.path().join(d).join("entropy.json"))["episodes"]
            .as_array()
            .unwrap()
            .iter()
            .flat_map(|e| e["entropy"].as_array().unwrap().clone())
            .map(|v| v.as_f64().unwrap())
            .collect()
    };
    let (a, b) = (curves("l1"), curves("l2"));
    assert_eq!(a.len(), b.len());
    let worst = a
        .iter()
        .zip(&b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max);
    assert!(worst < 1e-5, "batching moved the entropy by {worst}");
    assert_eq!(read_json(&tmp.path().join("l1/entropy.json"))["chunk"], 16);
    // It runs in the simulator: chunks sampled per query, executed open loop; a rollout repeats.
    let eval = |out: &str| {
        bin()
            .args([
                "eval",
                "--task",
                "transfer_cube",
                "--episodes",
                "2",
                "--max-steps",
                "40",
            ])
            .arg("--policy")
            .arg(tmp.path().join("dp"))
            .arg("--out")
            .arg(tmp.path().join(out))
            .arg("--assets")
            .arg(assets())
            .output()
            .unwrap()
    };
    for out in ["ev1", "ev2"] {
        let o = eval(out);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let (m1, m2) = (
        read_json(&tmp.path().join("ev1/metrics.json")),
        read_json(&tmp.path().join("ev2/metrics.json")),
    );
    assert_eq!(m1["policy"], "diffusion");
    assert_eq!(m1["per_episode"], m2["per_episode"]);
    // What it can never do is refused.
    let o = bin()
        .args(["train", "--no-ema", "--steps", "2", "--dataset"])
        .arg(r.join("dataset"))
        .arg("--out")
        .arg(tmp.path().join("bad-act"))
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&o.stderr).contains("Diffusion Policy setting"));
    for (extra, needle) in [
        (&["--chunk", "12"][..], "horizon"),
        (&["--kl-weight", "1"][..], "no KL term"),
    ] {
        let o = train("bad", extra);
        assert!(!o.status.success());
        assert!(
            String::from_utf8_lossy(&o.stderr).contains(needle),
            "{needle}"
        );
    }
}

/// LeRobot camera datasets end to end at tiny size (64×48, H.264; AV1 needs 64×64 in Debian's
/// SVT-AV1): `record --format lerobot --render` → `train --camera observation.images.top` →
/// `label` → `export --format lerobot` with the camera re-encoded, whose every frame decodes.
#[test]
fn lerobot_video_record_train_label_export() {
    let tmp = tempfile::tempdir().unwrap();
    let assets = assets();
    let data = tmp.path().join("lr");
    let small = ["--width", "64", "--height", "48", "--quality", "fast"];
    run_ok(
        &[
            &[
                "record",
                "--task",
                "transfer_cube",
                "--episodes",
                "2",
                "--style",
                "scripted",
            ][..],
            &["--render", "--format", "lerobot", "--vcodec", "h264"],
            &small,
        ]
        .concat(),
        &[("--assets", &assets), ("--out", &data)],
    );
    let info = read_json(&data.join("meta/info.json"));
    let cam = &info["features"]["observation.images.top"];
    assert_eq!(cam["dtype"], "video");
    assert_eq!(cam["info"]["video.codec"], "h264");
    assert_eq!(cam["info"]["video.pix_fmt"], "yuv420p");
    assert_eq!(info["features"]["phase"]["dtype"], "int64");
    let report = inspect_json(&data);
    assert_eq!(report["cameras"][0], "observation.images.top 64x48");
    assert_eq!(report["phase_labels"], true);
    assert!(!tmp.path().read_dir().unwrap().any(|e| e
        .unwrap()
        .file_name()
        .to_string_lossy()
        .contains("staging")));

    let tiny = [
        "--chunk",
        "10",
        "--steps",
        "4",
        "--batch-size",
        "4",
        "--val-every",
        "2",
    ];
    let proxy = tmp.path().join("proxy");
    run_ok(
        &[
            &[
                "train",
                "--camera",
                "observation.images.top",
                "--image-size",
                "32x24",
            ][..],
            &tiny,
        ]
        .concat(),
        &[("--dataset", &data), ("--out", &proxy)],
    );
    let label = tmp.path().join("label");
    run_ok(
        &["label", "--samples", "2"],
        &[("--proxy", &proxy), ("--out", &label)],
    );
    // AV1 refuses frames under 64×64 with a pointer to H.264, and leaves nothing behind.
    let refused = tmp.path().join("refused");
    let err = run_err(
        &["export", "--format", "lerobot"],
        &[("--run", &label), ("--dataset", &data), ("--out", &refused)],
    );
    assert!(
        err.contains("at least 64×64") && err.contains("H.264"),
        "{err}"
    );
    assert!(!refused.exists());

    let fast = tmp.path().join("fast");
    run_ok(
        &["export", "--format", "lerobot", "--vcodec", "h264"],
        &[("--run", &label), ("--dataset", &data), ("--out", &fast)],
    );
    let plan = read_json(&label.join("plan.json"));
    let shown: usize = plan["episodes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["indices"].as_array().unwrap().len())
        .sum();
    let report = inspect_json(&fast);
    assert_eq!(report["cameras"][0], "observation.images.top 64x48");
    assert!(report["total_frames"].as_u64().unwrap() as usize >= shown);
    let eps = read_json(&fast.join("meta/info.json"))["total_episodes"]
        .as_u64()
        .unwrap();
    assert!(eps >= 2);
    // Every exported frame decodes: training on the export reads them all (short name this
    // time), resized to 32×24 while decoding, on two decoders.
    let fast_policy = tmp.path().join("fast_policy");
    run_ok(
        &[
            "train",
            "--camera",
            "top",
            "--image-size",
            "32x24",
            "--decode-threads",
            "2",
            "--chunk",
            "4",
            "--steps",
            "1",
            "--batch-size",
            "2",
            "--val-every",
            "1",
        ],
        &[("--dataset", &fast), ("--out", &fast_policy)],
    );
    let pf = read_json(&fast_policy.join("policy.json"));
    assert_eq!(
        (&pf["spec"]["image_height"], &pf["spec"]["image_width"]),
        (&serde_json::json!(24), &serde_json::json!(32))
    );
    let images = &read_json(&fast_policy.join("normalization.json"))["images"];
    assert_eq!(images["stored"], serde_json::json!([48, 64]));
    // Evaluation renders at the dataset's 64×48 and resizes as training did.
    let ev = tmp.path().join("fast_eval");
    run_ok(
        &[
            "eval",
            "--task",
            "transfer_cube",
            "--episodes",
            "1",
            "--max-steps",
            "5",
            "--quality",
            "fast",
        ],
        &[
            ("--policy", &fast_policy),
            ("--assets", &assets),
            ("--out", &ev),
        ],
    );
    assert_eq!(
        read_json(&ev.join("metrics.json"))["per_episode"]
            .as_array()
            .unwrap()
            .len(),
        1
    );
    // A cap below what the frames take is one error naming the size and the way out.
    let err = run_err(
        &["train", "--camera", "top", "--max-image-gib", "0.0001"],
        &[("--dataset", &fast), ("--out", &tmp.path().join("capped"))],
    );
    assert!(
        err.contains("more than the cap of") && err.contains("--image-size"),
        "{err}"
    );
    // Nothing but the folder's marker was written.
    assert!(!tmp.path().join("capped").join("policy.json").exists());
    assert!(!tmp
        .path()
        .join("capped")
        .join("normalization.json")
        .exists());
}
