// Shared by crates/policy/build.rs and crates/cli/build.rs (`include!`): whether LIBTORCH is the
// CUDA-enabled set. Both sets come from the same torch wheel, so both hold libtorch_cuda.so; only
// the CUDA set also has cuBLAS (beside it in an official libtorch zip, or in the nvidia-* wheels'
// tree scripts/fetch-libtorch.sh --cuda lays out next to torch/).
fn libtorch_is_cuda_set(lib: &std::path::Path) -> bool {
    let has_cublas = |dir: std::path::PathBuf| {
        std::fs::read_dir(dir).is_ok_and(|entries| {
            entries
                .flatten()
                .any(|e| e.file_name().to_string_lossy().starts_with("libcublas.so"))
        })
    };
    lib.join("libtorch_cuda.so").exists()
        && (has_cublas(lib.to_path_buf()) || has_cublas(lib.join("../../nvidia/cu13/lib")))
}

// Keeps libtorch_cuda, which registers CUDA when it is loaded but whose symbols nothing calls,
// so the linker's default --as-needed would drop it and the binary would never see a GPU.
fn link_libtorch_cuda(lib: &std::path::Path) {
    println!(
        "cargo::rustc-link-arg=-Wl,-L{},--no-as-needed,-ltorch_cuda,--as-needed",
        lib.display()
    );
}
