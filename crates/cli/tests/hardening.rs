//! Bad arguments, output folders, re-runs and episode ids (one test per kind of reproducer), and a
//! bounded fuzz of the run files (`entropy.json`, `labels.json`, `plan.json`) through the commands
//! that read them.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_demospeedup"))
}

fn assets() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../third_party/aloha-assets")
}

fn run(args: &[&str]) -> Output {
    bin().args(args).output().unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Fails (exit 1, not a panic's 101) with one `error:` line that contains every `needles`.
fn fails_with(o: &Output, needles: &[&str]) {
    let e = stderr(o);
    assert_eq!(o.status.code(), Some(1), "{e}");
    assert!(!e.contains("panicked"), "{e}");
    for n in needles {
        assert!(e.contains(n), "expected `{n}` in: {e}");
    }
}

fn ok(o: &Output) {
    assert!(o.status.success(), "{}", stderr(o));
}

/// A small policy-free run: `R/dataset`, `R/samples`, entropy → labels → plan → accelerated.
fn demo(dir: &Path) -> String {
    let s = dir.to_str().unwrap().to_string();
    ok(&run(&[
        "demo",
        "--episodes",
        "3",
        "--frames",
        "80",
        "--samples",
        "3",
        "--chunk",
        "8",
        "--out",
        &s,
    ]));
    s
}

/// Every file under `dir` with its bytes, to show nothing changed.
fn snapshot(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push((p.clone(), std::fs::read(&p).unwrap()));
            }
        }
    }
    out.sort();
    out
}

#[test]
fn demo_refuses_empty_sizes_before_writing_anything() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("x");
    let o = out.to_str().unwrap();
    for (flag, range) in [
        ("--frames", "10..=100000"),
        ("--episodes", "1..=10000"),
        ("--chunk", "1..=1000"),
        ("--samples", "1..=1000"),
    ] {
        let r = run(&["demo", "--out", o, flag, "0"]);
        assert_eq!(r.status.code(), Some(2), "{}", stderr(&r));
        assert!(stderr(&r).contains(flag) && stderr(&r).contains(range));
        assert!(!out.exists(), "{flag} 0 left {}", out.display());
    }
}

#[test]
fn output_folders_follow_one_rule() {
    let tmp = tempfile::tempdir().unwrap();
    let r = demo(&tmp.path().join("r"));
    let samples = format!("{r}/samples");
    let dataset = format!("{r}/dataset");

    // A user's folder (not made by demospeedup) is refused and left as it was.
    let user = tmp.path().join("u");
    std::fs::create_dir(&user).unwrap();
    std::fs::write(user.join("config.toml"), "name=\"mine\"\n").unwrap();
    let u = user.to_str().unwrap();
    let before = snapshot(&user);
    for args in [
        vec!["entropy", "--samples", &samples, "--out", u],
        vec!["demo", "--out", u],
        vec!["train", "--dataset", &dataset, "--out", u, "--steps", "1"],
        vec![
            "eval",
            "--task",
            "transfer_cube",
            "--policy",
            "scripted",
            "--out",
            u,
        ],
    ] {
        fails_with(
            &run(&args),
            &[u, "was not made by demospeedup", "config.toml"],
        );
    }
    assert_eq!(snapshot(&user), before);

    // Sources are only read: --out equal to or inside a source is refused, nothing created.
    fails_with(
        &run(&[
            "train",
            "--dataset",
            &dataset,
            "--out",
            &dataset,
            "--steps",
            "1",
        ]),
        &["which this command reads"],
    );
    fails_with(
        &run(&["entropy", "--samples", &samples, "--out", &samples]),
        &["which this command reads"],
    );
    let sub = format!("{dataset}/sub");
    let o = run(&[
        "export",
        "--run",
        &r,
        "--dataset",
        &dataset,
        "--format",
        "act-hdf5",
        "--out",
        &sub,
    ]);
    fails_with(&o, &["is inside", &dataset]);
    assert!(!Path::new(&sub).exists());
    let o = run(&[
        "export",
        "--run",
        &r,
        "--dataset",
        &dataset,
        "--format",
        "act-hdf5",
        "--drop-cameras",
        "--out",
        &format!("{r}/../e"),
    ]);
    fails_with(&o, &["--drop-cameras: only for --format lerobot"]);

    // A folder of another kind, a file, and a path under a file.
    fails_with(
        &run(&["train", "--dataset", &dataset, "--out", &r, "--steps", "1"]),
        &["a demospeedup run folder, not a policy folder"],
    );
    let file = tmp.path().join("f");
    std::fs::write(&file, "x").unwrap();
    let f = file.to_str().unwrap();
    fails_with(
        &run(&["entropy", "--samples", &samples, "--out", f]),
        &["is a file"],
    );
    let under = format!("{f}/sub");
    fails_with(
        &run(&["entropy", "--samples", &samples, "--out", &under]),
        &[&under, "cannot create the output folder"],
    );

    // An empty folder is used, and marked as the tool's.
    let empty = tmp.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    ok(&run(&[
        "entropy",
        "--samples",
        &samples,
        "--out",
        empty.to_str().unwrap(),
    ]));
    assert!(empty.join(".demospeedup").is_file());
}

#[test]
fn rerunning_a_stage_removes_what_was_made_from_the_old_one() {
    let tmp = tempfile::tempdir().unwrap();
    let r = demo(&tmp.path().join("r"));
    let run_dir = Path::new(&r);
    for f in [
        "labels.json",
        "plan.json",
        "plots/episode_0.png",
        "accelerated",
    ] {
        assert!(run_dir.join(f).exists(), "{f}");
    }
    ok(&run(&[
        "entropy",
        "--samples",
        &format!("{r}/samples"),
        "--out",
        &r,
        "--bandwidth",
        "0.5",
    ]));
    for f in [
        "labels.json",
        "plan.json",
        "plots/episode_0.png",
        "accelerated",
    ] {
        assert!(!run_dir.join(f).exists(), "{f} is stale and still there");
    }
    let metrics: serde_json::Value =
        serde_json::from_slice(&std::fs::read(run_dir.join("metrics.json")).unwrap()).unwrap();
    assert!(metrics.get("entropy").is_some() && metrics.get("segment").is_none());
    let config = std::fs::read_to_string(run_dir.join("config.toml")).unwrap();
    assert!(
        config.contains("[entropy]") && !config.contains("[segment]"),
        "{config}"
    );
    fails_with(&run(&["plan", "--run", &r]), &["labels.json: missing"]);
    // segment → plan again, then a second segment drops the plan.
    ok(&run(&["segment", "--run", &r]));
    ok(&run(&["plan", "--run", &r]));
    assert!(run_dir.join("plan.json").exists());
    ok(&run(&["segment", "--run", &r, "--min-cluster-size", "7"]));
    assert!(!run_dir.join("plan.json").exists());
    // `--anticipate A`: a frame is precision when it or any of the A frames after it was.
    let labels = |run_dir: &Path| -> Vec<Vec<u64>> {
        let v: serde_json::Value =
            serde_json::from_slice(&std::fs::read(run_dir.join("labels.json")).unwrap()).unwrap();
        v["episodes"]
            .as_array()
            .unwrap()
            .iter()
            .map(|e| {
                e["labels"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|p| p.as_u64().unwrap())
                    .collect()
            })
            .collect()
    };
    let before = labels(run_dir);
    ok(&run(&[
        "segment",
        "--run",
        &r,
        "--min-cluster-size",
        "7",
        "--anticipate",
        "3",
    ]));
    let want: Vec<Vec<u64>> = before
        .iter()
        .map(|l| {
            (0..l.len())
                .map(|t| u64::from(!l[t..(t + 4).min(l.len())].contains(&0)))
                .collect()
        })
        .collect();
    assert_eq!(labels(run_dir), want);
    assert_ne!(
        want, before,
        "the demo's labels have a precision phase after frame 0"
    );
    let config = std::fs::read_to_string(run_dir.join("config.toml")).unwrap();
    assert!(config.contains("anticipate = 3"), "{config}");
    // `--precision-cut Z`: a cluster is precision when its mean z-entropy is below Z. At 10
    // every clustered frame is (noise stays casual); at −10 none is.
    ok(&run(&["segment", "--run", &r, "--precision-cut", "10"]));
    let file: serde_json::Value =
        serde_json::from_slice(&std::fs::read(run_dir.join("labels.json")).unwrap()).unwrap();
    for e in file["episodes"].as_array().unwrap() {
        let clusters = e["clusters"].as_array().unwrap();
        let want: Vec<u64> = clusters
            .iter()
            .map(|c| u64::from(c.as_i64().unwrap() < 0))
            .collect();
        assert_eq!(e["labels"].as_array().unwrap().len(), want.len());
        assert!(e["labels"]
            .as_array()
            .unwrap()
            .iter()
            .zip(&want)
            .all(|(l, w)| l.as_u64() == Some(*w)));
        assert!(want.contains(&0), "the demo's episodes have clusters");
    }
    let config = std::fs::read_to_string(run_dir.join("config.toml")).unwrap();
    assert!(config.contains("precision_cut = 10.0"), "{config}");
    ok(&run(&["segment", "--run", &r, "--precision-cut=-10"]));
    assert!(labels(run_dir).iter().flatten().all(|&p| p == 1));
}

#[test]
fn episodes_are_matched_by_id_and_ids_are_never_ambiguous() {
    let tmp = tempfile::tempdir().unwrap();
    let r = demo(&tmp.path().join("r"));
    let dataset = Path::new(&r).join("dataset");

    // Episodes 0 and 2 only: the labels of 0, 1, 2 do not fit by id.
    let gap = tmp.path().join("gap");
    std::fs::create_dir(&gap).unwrap();
    for i in [0, 2] {
        let name = format!("episode_{i}.hdf5");
        std::fs::copy(dataset.join(&name), gap.join(&name)).unwrap();
    }
    let o = run(&[
        "export",
        "--run",
        &r,
        "--dataset",
        gap.to_str().unwrap(),
        "--format",
        "act-hdf5",
        "--out",
        tmp.path().join("x").to_str().unwrap(),
    ]);
    fails_with(&o, &["labels.json", "episode 1 is not in"]);

    // episode_1 and episode_01 would both be episode 1.
    let dup = tmp.path().join("dup");
    std::fs::create_dir(&dup).unwrap();
    for (from, to) in [(0, "0"), (1, "1"), (1, "01")] {
        std::fs::copy(
            dataset.join(format!("episode_{from}.hdf5")),
            dup.join(format!("episode_{to}.hdf5")),
        )
        .unwrap();
    }
    fails_with(
        &run(&["inspect", dup.to_str().unwrap()]),
        &["episode id", "episode 1 again"],
    );
    let samples = tmp.path().join("samples");
    std::fs::create_dir(&samples).unwrap();
    for to in ["1", "01"] {
        std::fs::copy(
            Path::new(&r).join("samples/episode_1.npy"),
            samples.join(format!("episode_{to}.npy")),
        )
        .unwrap();
    }
    fails_with(
        &run(&[
            "entropy",
            "--samples",
            samples.to_str().unwrap(),
            "--out",
            tmp.path().join("e").to_str().unwrap(),
        ]),
        &["episode 1 twice"],
    );

    // segment --truth with other lengths is an error, not a missing score.
    let other = demo(&tmp.path().join("other"));
    let o = bin()
        .args(["demo", "--episodes", "3", "--frames", "90", "--out"])
        .arg(tmp.path().join("longer"))
        .output()
        .unwrap();
    ok(&o);
    fails_with(
        &run(&[
            "segment",
            "--run",
            &other,
            "--truth",
            tmp.path().join("longer/dataset").to_str().unwrap(),
        ]),
        &["episode 0: 90 frames, but entropy.json has 80"],
    );
}

#[test]
fn arguments_are_checked_where_they_are_parsed() {
    let tmp = tempfile::tempdir().unwrap();
    let r = demo(&tmp.path().join("r"));
    let samples = format!("{r}/samples");
    let e = tmp.path().join("e");
    let e = e.to_str().unwrap();
    for (args, needle) in [
        (
            vec![
                "entropy",
                "--samples",
                &samples,
                "--out",
                e,
                "--bandwidth",
                "-1",
            ],
            "expected a number > 0, scott or silverman, found `-1`",
        ),
        (
            vec![
                "entropy",
                "--samples",
                &samples,
                "--out",
                e,
                "--bandwidth=-1",
            ],
            "expected a number > 0",
        ),
        (
            vec![
                "entropy",
                "--samples",
                &samples,
                "--out",
                e,
                "--bandwidth",
                "NaN",
            ],
            "expected a number > 0",
        ),
        (
            vec!["train", "--dataset", &samples, "--out", e, "--steps", "0"],
            "--steps",
        ),
        (
            vec!["train", "--dataset", &samples, "--out", e, "--lr", "NaN"],
            "expected a finite number > 0",
        ),
        (
            vec!["train", "--dataset", &samples, "--out", e, "--lr", "-1e-3"],
            "expected a finite number > 0",
        ),
        (
            vec![
                "train",
                "--dataset",
                &samples,
                "--out",
                e,
                "--weight-decay",
                "inf",
            ],
            "expected a finite number ≥ 0",
        ),
        (
            vec![
                "train",
                "--dataset",
                &samples,
                "--out",
                e,
                "--batch-size",
                "0",
            ],
            "--batch-size",
        ),
        (
            vec![
                "train",
                "--dataset",
                &samples,
                "--out",
                e,
                "--device",
                "tpu",
            ],
            "expected auto, cpu, cuda or cuda:N",
        ),
        (
            vec!["label", "--proxy", &samples, "--out", e, "--device", "cuda"],
            "sees no GPU",
        ),
        (
            vec!["train", "--dataset", &samples, "--out", e, "--chunk", "0"],
            "1..=1000",
        ),
        (
            vec!["label", "--proxy", &samples, "--out", e, "--samples", "0"],
            "1..=1000",
        ),
        (
            vec![
                "eval",
                "--task",
                "insertion",
                "--policy",
                "scripted",
                "--out",
                e,
                "--episodes",
                "0",
            ],
            "1..=100000",
        ),
        (
            vec!["run", "--out", e, "--proxy-steps", "0"],
            "--proxy-steps",
        ),
        (vec!["run", "--out", e, "--episodes", "1"], "2..=10000"),
        (
            vec!["segment", "--run", e, "--contamination", "0.9"],
            "(0, 0.5]",
        ),
        (
            vec!["segment", "--run", e, "--min-cluster-size", "1"],
            "2..=100000",
        ),
        (
            vec!["segment", "--run", e, "--precision-cut", "11"],
            "[−10, 10]",
        ),
        (
            vec!["run", "--out", e, "--precision-cut", "high"],
            "expected `auto` or a number",
        ),
        (
            vec!["run", "--out", e, "--pool-chunks", "0"],
            "expected `auto`, `all` or a window",
        ),
        // One bound for `--anticipate` on every command that takes it.
        (
            vec!["segment", "--run", e, "--anticipate", "100001"],
            "0..=100000",
        ),
        (
            vec!["compare", "--out", e, "--anticipate", "100001"],
            "0..=100000",
        ),
    ] {
        let o = run(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(needle), "{args:?}: {}", stderr(&o));
        assert!(!Path::new(e).exists(), "{args:?} wrote {e}");
    }
}

#[test]
fn a_failed_training_does_not_poison_its_folder_and_paths_are_absolute() {
    let tmp = tempfile::tempdir().unwrap();
    demo(&tmp.path().join("r"));
    let p = tmp.path().join("p");
    let tiny = |lr: &str| {
        bin()
            .current_dir(tmp.path())
            .args([
                "train",
                "--dataset",
                "r/dataset",
                "--out",
                "p",
                "--steps",
                "4",
                "--chunk",
                "8",
                "--val-every",
                "2",
                "--checkpoint-every",
                "2",
                "--lr",
                lr,
            ])
            .output()
            .unwrap()
    };
    fails_with(&tiny("1e12"), &["diverged"]);
    assert!(p.join("policy.json").is_file());
    // The next training into the same folder starts over (no checkpoint was written).
    ok(&tiny("1e-3"));
    let policy: serde_json::Value =
        serde_json::from_slice(&std::fs::read(p.join("policy.json")).unwrap()).unwrap();
    let ds = PathBuf::from(policy["dataset"].as_str().unwrap());
    assert!(ds.is_absolute() && ds.ends_with("r/dataset"), "{ds:?}");
    // Now it holds a trained policy: refused without --resume.
    fails_with(&tiny("1e-3"), &["already holds a trained policy"]);
    // `label` from another working directory finds the proxy's dataset.
    let o = bin()
        .current_dir("/")
        .args(["label", "--samples", "2", "--proxy"])
        .arg(&p)
        .arg("--out")
        .arg(tmp.path().join("l"))
        .output()
        .unwrap();
    ok(&o);
}

#[test]
fn eval_names_a_task_that_does_not_match_the_demonstrations() {
    let tmp = tempfile::tempdir().unwrap();
    let rec = tmp.path().join("rec");
    let o = bin()
        .args([
            "record",
            "--task",
            "transfer_cube",
            "--episodes",
            "1",
            "--style",
            "scripted",
            "--seed",
            "3",
            "--out",
        ])
        .arg(&rec)
        .arg("--assets")
        .arg(assets())
        .output()
        .unwrap();
    ok(&o);
    let o = bin()
        .args([
            "eval",
            "--task",
            "insertion",
            "--policy",
            "replay",
            "--dataset",
        ])
        .arg(&rec)
        .arg("--out")
        .arg(tmp.path().join("ev"))
        .arg("--assets")
        .arg(assets())
        .output()
        .unwrap();
    fails_with(&o, &["--task insertion", "recorded for transfer_cube"]);
}

/// Replaces one number of a JSON text by a hostile value, or truncates it.
fn mutate_json(text: &str, rng: &mut ChaCha8Rng) -> String {
    const HOSTILE: [&str; 10] = [
        "0",
        "-1",
        "2",
        "1e308",
        "-0.5",
        "18446744073709551615",
        "99999999",
        "\"x\"",
        "null",
        "[]",
    ];
    if rng.gen_bool(0.15) {
        let cut = rng.gen_range(0..text.len());
        return text[..cut].to_string();
    }
    let b = text.as_bytes();
    let mut runs = Vec::new();
    let mut i = 0;
    while i < b.len() {
        if b[i].is_ascii_digit() || b[i] == b'-' {
            let s = i;
            i += 1;
            while i < b.len() && (b[i].is_ascii_digit() || b".eE-+".contains(&b[i])) {
                i += 1;
            }
            runs.push((s, i));
        } else {
            i += 1;
        }
    }
    let (s, e) = runs[rng.gen_range(0..runs.len())];
    let with = HOSTILE[rng.gen_range(0..HOSTILE.len())];
    format!("{}{with}{}", &text[..s], &text[e..])
}

#[test]
fn mutated_run_files_give_errors_not_panics() {
    let tmp = tempfile::tempdir().unwrap();
    let r = demo(&tmp.path().join("r"));
    let src = Path::new(&r);
    let dataset = src.join("dataset");
    let cases: usize = std::env::var("DEMOSPEEDUP_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .map_or(25, |n: usize| n.max(1));
    let started = Instant::now();
    let mut failures = Vec::new();
    for (fi, file) in ["entropy.json", "labels.json", "plan.json"]
        .iter()
        .enumerate()
    {
        let text = std::fs::read_to_string(src.join(file)).unwrap();
        for c in 0..cases {
            let mut rng = ChaCha8Rng::seed_from_u64((fi * 100_000 + c) as u64);
            let case = tmp.path().join(format!("case-{fi}-{c}"));
            std::fs::create_dir(&case).unwrap();
            for f in ["entropy.json", "labels.json", "plan.json"] {
                std::fs::copy(src.join(f), case.join(f)).unwrap();
            }
            std::fs::write(case.join(file), mutate_json(&text, &mut rng)).unwrap();
            let cs = case.to_str().unwrap();
            let out = case.join("out");
            let commands: Vec<Vec<&str>> = match *file {
                "entropy.json" => vec![vec!["segment", "--run", cs]],
                "labels.json" => vec![
                    vec!["plan", "--run", cs],
                    vec![
                        "export",
                        "--run",
                        cs,
                        "--dataset",
                        dataset.to_str().unwrap(),
                        "--format",
                        "act-hdf5",
                        "--out",
                        out.to_str().unwrap(),
                    ],
                ],
                _ => vec![vec![
                    "export",
                    "--run",
                    cs,
                    "--dataset",
                    dataset.to_str().unwrap(),
                    "--format",
                    "act-hdf5",
                    "--out",
                    out.to_str().unwrap(),
                ]],
            };
            for args in commands {
                let mut child = bin()
                    .args(&args)
                    .stdout(std::process::Stdio::null())
                    .stderr(std::process::Stdio::piped())
                    .spawn()
                    .unwrap();
                let t0 = Instant::now();
                let status = loop {
                    if let Some(s) = child.try_wait().unwrap() {
                        break Some(s);
                    }
                    if t0.elapsed() > Duration::from_secs(20) {
                        let _ = child.kill();
                        break None;
                    }
                    std::thread::sleep(Duration::from_millis(5));
                };
                let e = child.wait_with_output().unwrap();
                let e = String::from_utf8_lossy(&e.stderr).into_owned();
                let what = format!("{file} case {c}: {}", args[0]);
                match status.and_then(|s| s.code()) {
                    None => failures.push(format!("{what}: hung or killed")),
                    Some(0) => {}
                    Some(1) if !e.contains("panicked") && e.contains(cs) => {}
                    Some(1) if !e.contains("panicked") && e.contains(dataset.to_str().unwrap()) => {
                    }
                    Some(code) => failures.push(format!("{what}: exit {code}: {e}")),
                }
            }
        }
    }
    eprintln!(
        "run-file fuzz: {} cases in {:.1} s",
        3 * cases,
        started.elapsed().as_secs_f64()
    );
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// The gripper guard on a dataset that does not say which action dimensions command a gripper
/// (LeRobot names `a0`…`a13`) is refused before anything is sampled or written; by default the
/// same dataset labels without it.
#[test]
fn the_gripper_guard_needs_a_dataset_that_names_its_grippers() {
    let tmp = tempfile::tempdir().unwrap();
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/lerobot_v30");
    let p = tmp.path().join("p");
    ok(&bin()
        .args(["train", "--steps", "2", "--chunk", "4", "--val-every", "1"])
        .args(["--checkpoint-every", "1", "--dataset"])
        .arg(&data)
        .arg("--out")
        .arg(&p)
        .output()
        .unwrap());
    let label = |out: &Path, extra: &[&str]| {
        bin()
            .args(["label", "--samples", "2", "--proxy"])
            .arg(&p)
            .arg("--out")
            .arg(out)
            .args(extra)
            .output()
            .unwrap()
    };
    let l5 = tmp.path().join("l5");
    fails_with(
        &label(&l5, &["--gripper-guard", "5"]),
        &["lerobot_v30", "--gripper-guard 5", "command a gripper"],
    );
    assert!(!l5.join("entropy.json").exists() && !l5.join("labels.json").exists());
    // The default (`auto`) labels it without the guard, and says so.
    let l = tmp.path().join("l");
    let out = label(&l, &[]);
    ok(&out);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("the gripper guard is off") && stdout.contains("lerobot_v30"),
        "{stdout}"
    );
    assert!(l.join("labels.json").is_file());
    let segment = std::fs::read_to_string(l.join("config/segment.toml")).unwrap();
    assert!(!segment.contains("gripper_guard"), "{segment}");
}
