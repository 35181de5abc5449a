#!/usr/bin/env bash
# Called by scripts/setup.sh: libtorch 2.13.0 for `tch = "=0.26.0"`,
# CPU-only, from PyPI (shared/reference/ml-stack.md): the torch wheel without its dependencies plus
# the two small CUDA wheels libtorch_cpu.so links even on CPU (cudart, cupti). Extracted side by
# side into third_party/libtorch-2.13.0/ so torch's $ORIGIN rpaths find nvidia/cu13/lib.
# Pinned by sha256; idempotent. Use with LIBTORCH=third_party/libtorch-2.13.0/torch.
#
# --cuda: the CUDA-enabled set instead, into third_party/libtorch-2.13.0-cuda/: the same torch
# wheel with every nvidia-* wheel it requires (cuBLAS, cuDNN, NCCL, …; ~4.7 GB), versions as
# torch's metadata pins them. Build for a GPU machine with
#   LIBTORCH=$PWD/third_party/libtorch-2.13.0-cuda/torch cargo build --release
# (torch-sys links libtorch_cuda.so when it is there; `--device auto` then finds the GPU).
set -euo pipefail
cd "$(dirname "$0")/.."
cuda=false
[ "${1:-}" = "--cuda" ] && cuda=true
if $cuda; then
  DEST=third_party/libtorch-2.13.0-cuda
  if [ -e "$DEST/torch/lib/libtorch_cuda.so" ]; then exit 0; fi
else
  DEST=third_party/libtorch-2.13.0
  if [ -e "$DEST/torch/lib/libtorch_cpu.so" ] && [ -e "$DEST/nvidia/cu13/lib/libcudart.so.13" ]; then
    exit 0
  fi
fi
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
if $cuda; then
  # With its dependencies: pip resolves the nvidia-* wheels torch 2.13.0 names.
  # The nvidia wheels carry older manylinux tags than torch's, each its own (NCCL's is
  # manylinux_2_18 only): offer every glibc from torch's 2.28 down to 2.17.
  plat=()
  for minor in $(seq 28 -1 17); do plat+=(--platform "manylinux_2_${minor}_x86_64"); done
  plat+=(--platform manylinux2014_x86_64 --platform any)
  python3 -m pip download -q --only-binary=:all: "${plat[@]}" \
    --python-version 3.11 --implementation cp torch==2.13.0 -d "$tmp"
else
  python3 -m pip download -q --no-deps --only-binary=:all: --platform manylinux_2_28_x86_64 \
    --python-version 3.11 --implementation cp torch==2.13.0 -d "$tmp"
  python3 -m pip download -q --no-deps --only-binary=:all: "nvidia-cuda-runtime==13.0.96" "nvidia-cuda-cupti==13.0.85" -d "$tmp"
  sha256sum -c --quiet <<SUMS
7f82250d7782aa23b6cfe765ecc7db554bd3c2870c43f3d1821f1d18aebf0548  $tmp/nvidia_cuda_runtime-13.0.96-py3-none-manylinux2014_x86_64.manylinux_2_17_x86_64.whl
4eb01c08e859bf924d222250d2e8f8b8ff6d3db4721288cf35d14252a4d933c8  $tmp/nvidia_cuda_cupti-13.0.85-py3-none-manylinux_2_25_x86_64.whl
SUMS
fi
sha256sum -c --quiet <<SUMS
60fcdcb2f3876e21146cb4524ef06397d727ca9ad5f020818547e25075fe3cb7  $tmp/torch-2.13.0-cp311-cp311-manylinux_2_28_x86_64.whl
SUMS
python3 - "$tmp" "$DEST" <<'PY'
import glob, os, shutil, sys, zipfile
tmp, dest = sys.argv[1:3]
part = dest + ".part"
shutil.rmtree(part, ignore_errors=True)
os.makedirs(part)
for wheel in glob.glob(os.path.join(tmp, "*.whl")):
    with zipfile.ZipFile(wheel) as z:
        for info in z.infolist():
            if info.filename.startswith(("torch/", "nvidia/")) and not info.is_dir():
                z.extract(info, part)
                mode = (info.external_attr >> 16) & 0o777
                if mode:
                    os.chmod(os.path.join(part, info.filename), mode)
shutil.rmtree(dest, ignore_errors=True)
os.rename(part, dest)
PY
if $cuda; then
  echo "fetched libtorch 2.13.0 (CUDA set) into $DEST; build with LIBTORCH=$PWD/$DEST/torch"
else
  echo "fetched libtorch 2.13.0 (CPU set) into $DEST"
fi
