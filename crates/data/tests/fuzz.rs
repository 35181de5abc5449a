//! A bounded fuzz of the readers: valid fixtures (ACT/ALOHA HDF5, robomimic, LeRobot v3.0 and
//! v2.1 parquet + JSON, `.npy`) mutated by truncation, byte flips, changed shapes and dtypes and
//! inserted NaN. Each read must return — within seconds, without a panic, without one allocation
//! beyond a bound — either a dataset or an error that names the mutated file's folder.
//!
//! `DEMOSPEEDUP_FUZZ_CASES=N` runs N mutations per fixture file (default 200, a few seconds in
//! all), `DEMOSPEEDUP_FUZZ_ONLY=a,b` only the fixtures whose names contain a or b, and
//! `DEMOSPEEDUP_FUZZ_VERBOSE=1` names each case on stderr before it runs (the last line names a
//! case that crashed the process). BENCHMARKS.md records longer runs.

use std::alloc::{GlobalAlloc, Layout, System};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use demospeedup_data::{npy, read_any};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// One allocation larger than this fails (and aborts the test binary, which fails the test): a
/// reader must check a size it read from a file before allocating it.
const MAX_ALLOCATION: usize = 1 << 30;

struct Bounded;

static LARGEST: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Bounded {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        LARGEST.fetch_max(layout.size(), Ordering::Relaxed);
        if layout.size() > MAX_ALLOCATION {
            return std::ptr::null_mut();
        }
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        LARGEST.fetch_max(new_size, Ordering::Relaxed);
        if new_size > MAX_ALLOCATION {
            return std::ptr::null_mut();
        }
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOC: Bounded = Bounded;

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures")
}

fn copy_tree(src: &Path, dst: &Path) {
    if src.is_file() {
        std::fs::copy(src, dst).unwrap();
        return;
    }
    std::fs::create_dir_all(dst).unwrap();
    for e in std::fs::read_dir(src).unwrap() {
        let e = e.unwrap();
        copy_tree(&e.path(), &dst.join(e.file_name()));
    }
}

fn files(root: &Path) -> Vec<PathBuf> {
    if root.is_file() {
        return vec![root.to_path_buf()];
    }
    let mut out = Vec::new();
    for e in std::fs::read_dir(root).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(files(&p));
        } else {
            out.push(p);
        }
    }
    out.sort();
    out
}

/// The ways a file is damaged.
#[derive(Debug, Clone, Copy)]
enum Mutation {
    Truncate,
    FlipBytes,
    /// A run of bytes set to 0x00 or 0xFF (lengths and offsets become 0 or huge).
    Smear,
    /// JSON, JSONL and `.npy` headers: a number replaced by a hostile one.
    Number,
}

const MUTATIONS: [Mutation; 4] = [
    Mutation::Truncate,
    Mutation::FlipBytes,
    Mutation::Smear,
    Mutation::Number,
];

const HOSTILE: [&str; 9] = [
    "0",
    "-1",
    "1e308",
    "NaN",
    "18446744073709551615",
    "4294967296",
    "99999999999",
    "\"x\"",
    "null",
];

fn mutate(bytes: &mut Vec<u8>, m: Mutation, rng: &mut ChaCha8Rng) {
    let n = bytes.len().max(1);
    match m {
        Mutation::Truncate => bytes.truncate(rng.gen_range(0..n)),
        Mutation::FlipBytes => {
            for _ in 0..rng.gen_range(1..=8) {
                let i = rng.gen_range(0..n).min(bytes.len().saturating_sub(1));
                if let Some(b) = bytes.get_mut(i) {
                    *b ^= 1 << rng.gen_range(0..8);
                }
            }
        }
        Mutation::Smear => {
            let at = rng.gen_range(0..n);
            let len = rng.gen_range(1..=16);
            let v = if rng.gen_bool(0.5) { 0x00 } else { 0xFF };
            for b in bytes.iter_mut().skip(at).take(len) {
                *b = v;
            }
        }
        Mutation::Number => {
            // The digit runs of the first 4 KiB (JSON text, the .npy header's shape).
            let head = &bytes[..bytes.len().min(4096)];
            let mut runs = Vec::new();
            let mut i = 0;
            while i < head.len() {
                if head[i].is_ascii_digit() {
                    let s = i;
                    while i < head.len() && (head[i].is_ascii_digit() || head[i] == b'.') {
                        i += 1;
                    }
                    runs.push((s, i));
                } else {
                    i += 1;
                }
            }
            if runs.is_empty() {
                return;
            }
            let (s, e) = runs[rng.gen_range(0..runs.len())];
            let with = HOSTILE[rng.gen_range(0..HOSTILE.len())].as_bytes();
            bytes.splice(s..e, with.iter().copied());
        }
    }
}

/// What a case does: read a dataset folder / file, or one `.npy`.
#[derive(Clone, Copy)]
enum Reader {
    Dataset,
    Npy,
}

/// Runs `read` on a worker thread; a panic, a hang (10 s) or an error that does not name `root`
/// fails the case.
fn check(reader: Reader, root: &Path, case: &str) -> Result<(), String> {
    let (tx, rx) = mpsc::channel();
    let path = root.to_path_buf();
    std::thread::spawn(move || {
        let r = std::panic::catch_unwind(|| match reader {
            Reader::Dataset => read_any(&path)
                .and_then(|d| d.validate(1))
                .map_err(|e| e.to_string()),
            Reader::Npy => npy::read_npy(&path).map(|_| ()).map_err(|e| e.to_string()),
        });
        let _ = tx.send(r);
    });
    match rx.recv_timeout(Duration::from_secs(10)) {
        Err(_) => Err(format!("{case}: no answer within 10 s")),
        Ok(Err(_)) => Err(format!("{case}: panicked")),
        Ok(Ok(Ok(()))) => Ok(()),
        Ok(Ok(Err(msg))) => {
            let name = root.display().to_string();
            if msg.contains(&name) {
                Ok(())
            } else {
                Err(format!(
                    "{case}: the error names no file under {name}: {msg}"
                ))
            }
        }
    }
}

/// A small valid `.npy` of samples, [T, N, K, A] float32.
fn npy_fixture(path: &Path) {
    let shape = [6, 3, 4, 2];
    let data: Vec<f32> = (0..shape.iter().product::<usize>())
        .map(|i| (i as f32 * 0.37).sin())
        .collect();
    npy::write_npy(path, &shape, &data).unwrap();
}

#[test]
fn mutated_fixtures_never_panic_hang_or_over_allocate() {
    let cases: usize = std::env::var("DEMOSPEEDUP_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(200);
    let verbose = std::env::var_os("DEMOSPEEDUP_FUZZ_VERBOSE").is_some();
    let tmp = tempfile::tempdir().unwrap();
    let npy_src = tmp.path().join("samples.npy");
    npy_fixture(&npy_src);
    let sources: Vec<(PathBuf, Reader)> = vec![
        (fixtures().join("act_hdf5"), Reader::Dataset),
        (fixtures().join("act_hdf5_compressed"), Reader::Dataset),
        (fixtures().join("robomimic.hdf5"), Reader::Dataset),
        (fixtures().join("lerobot_v30"), Reader::Dataset),
        (fixtures().join("lerobot_v21"), Reader::Dataset),
        (npy_src, Reader::Npy),
    ];
    let started = Instant::now();
    let mut failures = Vec::new();
    let (mut total, mut read_ok) = (0, 0);
    // In a child (below): only the source it was given.
    let child: Option<usize> = std::env::var("DEMOSPEEDUP_FUZZ_CHILD")
        .ok()
        .and_then(|v| v.parse().ok());
    // `DEMOSPEEDUP_FUZZ_ONLY=lerobot,samples`: only the fixtures whose name contains one of these.
    let only: Option<Vec<String>> = std::env::var("DEMOSPEEDUP_FUZZ_ONLY")
        .ok()
        .map(|v| v.split(',').map(str::to_string).collect());
    for (si, (src, reader)) in sources.iter().enumerate() {
        let name = src.file_name().unwrap().to_string_lossy();
        if only
            .as_ref()
            .is_some_and(|o| !o.iter().any(|w| name.contains(w.as_str())))
        {
            continue;
        }
        if child.is_some_and(|c| c != si) {
            continue;
        }
        if child.is_none() && is_hdf5(src) {
            match in_child(si, cases) {
                Ok((n, ok)) => (total, read_ok) = (total + n, read_ok + ok),
                Err(e) => failures.push(e),
            }
            continue;
        }
        let n_files = files(src).len();
        for fi in 0..n_files {
            for c in 0..cases {
                let seed = ((si * 1000 + fi) * 100_000 + c) as u64;
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                let m = MUTATIONS[rng.gen_range(0..MUTATIONS.len())];
                let root = tmp.path().join(format!("case-{seed}"));
                let root = match src.extension() {
                    Some(e) => root.with_extension(e),
                    None => root,
                };
                copy_tree(src, &root);
                let target = files(&root).swap_remove(fi);
                let mut bytes = std::fs::read(&target).unwrap();
                mutate(&mut bytes, m, &mut rng);
                std::fs::write(&target, &bytes).unwrap();
                let case = format!(
                    "{} · {} · {m:?} · seed {seed}",
                    src.file_name().unwrap().to_string_lossy(),
                    target.strip_prefix(&root).unwrap_or(&target).display()
                );
                total += 1;
                if verbose {
                    // Unbuffered and uncaptured: the last line names the case a crash stopped on.
                    use std::io::Write;
                    let _ = std::io::stderr().write_all(format!("case {case}\n").as_bytes());
                }
                match check(*reader, &root, &case) {
                    Ok(()) => read_ok += 1,
                    Err(e) => failures.push(e),
                }
                let _ = std::fs::remove_dir_all(&root);
                let _ = std::fs::remove_file(&root);
            }
        }
    }
    eprintln!(
        "fuzz: {total} cases in {:.1} s ({read_ok} answered as expected), largest allocation {} MiB",
        started.elapsed().as_secs_f64(),
        LARGEST.load(Ordering::Relaxed) >> 20
    );
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// True for the HDF5 fixtures (a folder of `.hdf5` episodes, or one `.hdf5` file).
fn is_hdf5(src: &Path) -> bool {
    src.extension().is_some_and(|e| e == "hdf5") || src.to_string_lossy().contains("act_hdf5")
}

/// Runs source `si`'s cases in a child process of this test binary. Debian 12's libhdf5 1.10.8
/// reads past its buffers on some corrupt object headers (BENCHMARKS.md, "Reader fuzzing"); that
/// segfaults only when the read crosses into an unmapped page, which depends on the heap's
/// layout, so one run of the same cases may crash where the next does not (seen once in CI, not
/// in 31 runs since). A child killed by a signal is run once more: a second crash, a failed case
/// or a hang fails the test, naming the case; a crash that does not repeat is reported and passes.
fn in_child(si: usize, cases: usize) -> Result<(usize, usize), String> {
    let run = || {
        std::process::Command::new(std::env::current_exe().unwrap())
            .args([
                "mutated_fixtures_never_panic_hang_or_over_allocate",
                "--exact",
                "--nocapture",
                "--test-threads=1",
            ])
            .env("DEMOSPEEDUP_FUZZ_CHILD", si.to_string())
            .env("DEMOSPEEDUP_FUZZ_CASES", cases.to_string())
            .env("DEMOSPEEDUP_FUZZ_VERBOSE", "1")
            .output()
            .expect("the test binary runs again")
    };
    let last_case = |o: &std::process::Output| {
        String::from_utf8_lossy(&o.stderr)
            .lines()
            .rev()
            .find(|l| l.starts_with("case "))
            .unwrap_or("before any case")
            .to_string()
    };
    // The child's summary line: "fuzz: N cases in … (M answered as expected) …".
    let counts = |o: &std::process::Output| {
        let text = String::from_utf8_lossy(&o.stderr);
        let line = text.lines().find(|l| l.starts_with("fuzz: "))?;
        let n = line
            .strip_prefix("fuzz: ")?
            .split(' ')
            .next()?
            .parse()
            .ok()?;
        let ok = line.split('(').nth(1)?.split(' ').next()?.parse().ok()?;
        let mib: usize = line.rsplit(' ').nth(1)?.parse().ok()?;
        LARGEST.fetch_max(mib << 20, Ordering::Relaxed);
        Some((n, ok))
    };
    let first = run();
    if first.status.success() {
        return counts(&first).ok_or_else(|| format!("source {si} (child): no summary line"));
    }
    let stderr = |o: &std::process::Output| {
        let text = String::from_utf8_lossy(&o.stderr);
        let lines: Vec<&str> = text.lines().filter(|l| !l.starts_with("case ")).collect();
        lines[lines.len().saturating_sub(20)..].join("\n")
    };
    if first.status.code().is_some() {
        return Err(format!("source {si} (child): {}", stderr(&first)));
    }
    let second = run();
    if second.status.success() {
        eprintln!(
            "fuzz: source {si}: the child crashed ({}) on {} and passed when run again: libhdf5's layout-dependent fault",
            first.status,
            last_case(&first)
        );
        return counts(&second).ok_or_else(|| format!("source {si} (child): no summary line"));
    }
    Err(format!(
        "source {si} (child): {} on {}, then {} on {}: {}",
        first.status,
        last_case(&first),
        second.status,
        last_case(&second),
        stderr(&second)
    ))
}

/// An in-place edit of one episode file.
type Edit = fn(&hdf5::File);

#[test]
fn nan_and_shape_changes_inside_valid_hdf5_are_named() {
    // Structured mutations the byte-level fuzz rarely reaches: a dataset rewritten with another
    // shape, another dtype, or NaN values, in an otherwise valid file.
    let tmp = tempfile::tempdir().unwrap();
    let variants: [(&str, Edit); 4] = [
        ("action with an extra column", |f| {
            let (t, a) = shape2(f, "action");
            f.unlink("action").unwrap();
            let v = vec![0.0f32; t * (a + 1)];
            f.new_dataset_builder()
                .with_data(&ndarray::Array2::from_shape_vec((t, a + 1), v).unwrap())
                .create("action")
                .unwrap();
        }),
        ("action in three dimensions", |f| {
            // (Integer actions are read as floats, as h5py users store them.)
            let (t, a) = shape2(f, "action");
            f.unlink("action").unwrap();
            let v = vec![1.0f64; t * a];
            f.new_dataset_builder()
                .with_data(&ndarray::Array3::from_shape_vec((t, a, 1), v).unwrap())
                .create("action")
                .unwrap();
        }),
        ("qpos with NaN", |f| {
            let ds = f.dataset("observations/qpos").unwrap();
            let mut v: ndarray::Array2<f32> = ds.read_2d().unwrap();
            v[[1, 0]] = f32::NAN;
            f.unlink("observations/qpos").unwrap();
            f.new_dataset_builder()
                .with_data(&v)
                .create("observations/qpos")
                .unwrap();
        }),
        ("qpos one row short", |f| {
            let ds = f.dataset("observations/qpos").unwrap();
            let v: ndarray::Array2<f32> = ds.read_2d().unwrap();
            let short = v.slice(ndarray::s![..v.nrows() - 1, ..]).to_owned();
            f.unlink("observations/qpos").unwrap();
            f.new_dataset_builder()
                .with_data(&short)
                .create("observations/qpos")
                .unwrap();
        }),
    ];
    for (i, (what, edit)) in variants.iter().enumerate() {
        let root = tmp.path().join(format!("v{i}"));
        copy_tree(&fixtures().join("act_hdf5"), &root);
        let file = root.join("episode_1.hdf5");
        edit(&hdf5::File::open_rw(&file).unwrap());
        let e = match read_any(&root).and_then(|d| d.validate(1)) {
            Ok(()) => panic!("{what}: read and validated without an error"),
            Err(e) => e.to_string(),
        };
        assert!(
            e.contains(&file.display().to_string()),
            "{what}: the error names another file: {e}"
        );
    }
}

fn shape2(f: &hdf5::File, name: &str) -> (usize, usize) {
    let s = f.dataset(name).unwrap().shape();
    (s[0], s[1])
}
