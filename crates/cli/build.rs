//! The binary links libmujoco (through demospeedup-sim) dynamically from `third_party/`; the rpath
//! lets it start without LD_LIBRARY_PATH (same rule as crates/sim/build.rs).
fn main() {
    println!("cargo::rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    let Ok(dir) = std::env::var("MUJOCO_DYNAMIC_LINK_DIR") else {
        panic!("MUJOCO_DYNAMIC_LINK_DIR is not set (it comes from .cargo/config.toml)");
    };
    if !std::path::Path::new(&dir).join("libmujoco.so").exists() {
        panic!("{dir}/libmujoco.so is missing: run scripts/setup.sh (it fetches MuJoCo 3.17.0 from PyPI)");
    }
    println!("cargo::rustc-link-arg=-Wl,-rpath,{dir}");
}
