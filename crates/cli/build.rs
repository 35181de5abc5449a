//! The binary links libmujoco (through demospeedup-sim) and libtorch (through demospeedup-policy)
//! dynamically from `third_party/`; rpaths let it start without LD_LIBRARY_PATH (the same rules
//! as crates/sim/build.rs and crates/policy/build.rs).
fn main() {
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
}
