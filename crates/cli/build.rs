//! The binary links libmujoco (through demospeedup-sim) and libtorch (through demospeedup-policy)
//! dynamically from `third_party/`; rpaths let it start without LD_LIBRARY_PATH (the same rules
//! as crates/sim/build.rs and crates/policy/build.rs). It also records the commit the binary is
//! built from, for the result files `compare` writes.
include!("../policy/libtorch_cuda.rs");

fn main() {
    let commit = std::process::Command::new("git")
        .args(["rev-parse", "--short=12", "HEAD"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_else(|| "unknown".into());
    println!("cargo::rustc-env=DEMOSPEEDUP_COMMIT={commit}");
    println!("cargo::rerun-if-changed=../../.git/HEAD");
    println!("cargo::rerun-if-changed=../../.git/refs/heads");
    for (var, lib, fetch) in [
        ("MUJOCO_DYNAMIC_LINK_DIR", "libmujoco.so", "MuJoCo 3.17.0"),
        ("LIBTORCH", "lib/libtorch_cpu.so", "libtorch 2.13.0"),
    ] {
        println!("cargo::rerun-if-env-changed={var}");
        let Ok(dir) = std::env::var(var) else {
            panic!("{var} is not set (it comes from .cargo/config.toml)");
        };
        let file = std::path::Path::new(&dir).join(lib);
        if !file.exists() {
            panic!(
                "{} is missing: run scripts/setup.sh (it fetches {fetch} from PyPI)",
                file.display()
            );
        }
        let libdir = file
            .parent()
            .map(|p| p.display().to_string())
            .unwrap_or(dir);
        println!("cargo::rustc-link-arg=-Wl,-rpath,{libdir}");
    }
    // The CUDA-enabled libtorch (scripts/fetch-libtorch.sh --cuda) must stay linked.
    let torch = std::env::var("LIBTORCH").unwrap_or_default();
    let lib = std::path::Path::new(&torch).join("lib");
    if libtorch_is_cuda_set(&lib) {
        link_libtorch_cuda(&lib);
    }
}
