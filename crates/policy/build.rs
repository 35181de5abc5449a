//! libtorch is linked dynamically from `third_party/` (scripts/fetch-libtorch.sh); an rpath lets the
//! tests find it without LD_LIBRARY_PATH.
include!("libtorch_cuda.rs");

fn main() {
    println!("cargo::rerun-if-env-changed=LIBTORCH");
    let Ok(dir) = std::env::var("LIBTORCH") else {
        panic!("LIBTORCH is not set (it comes from .cargo/config.toml)");
    };
    let lib = std::path::Path::new(&dir).join("lib");
    if !lib.join("libtorch_cpu.so").exists() {
        panic!("{}/libtorch_cpu.so is missing: run scripts/setup.sh (it fetches libtorch 2.13.0 from PyPI)", lib.display());
    }
    println!("cargo::rustc-link-arg=-Wl,-rpath,{}", lib.display());
    // The CUDA-enabled set (fetch-libtorch.sh --cuda): link libtorch_cuda for this crate's tests
    // and examples (the binary's crates/cli/build.rs does the same), and tell `parse_device`.
    let cuda = libtorch_is_cuda_set(&lib);
    if cuda {
        link_libtorch_cuda(&lib);
    }
    println!(
        "cargo::rustc-env=DEMOSPEEDUP_LIBTORCH_CUDA={}",
        u8::from(cuda)
    );
    // The version results record as where they ran (`host::Host`).
    let version_py = std::path::Path::new(&dir).join("version.py");
    println!("cargo::rerun-if-changed={}", version_py.display());
    let version = std::fs::read_to_string(&version_py)
        .ok()
        .and_then(|t| {
            t.lines().find_map(|l| {
                let v = l.strip_prefix("__version__")?.trim().strip_prefix('=')?;
                Some(v.trim().trim_matches(|c| c == '\'' || c == '"').to_string())
            })
        })
        .unwrap_or_else(|| "unknown".into());
    println!("cargo::rustc-env=DEMOSPEEDUP_LIBTORCH={version}");
}
