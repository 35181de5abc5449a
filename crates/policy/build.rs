//! libtorch is linked dynamically from `third_party/` (scripts/fetch-libtorch.sh); an rpath lets the
//! tests find it without LD_LIBRARY_PATH.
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
}
