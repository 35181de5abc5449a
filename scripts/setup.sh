#!/usr/bin/env bash
# Installs what building and testing needs on a fresh Debian machine (idempotent):
# the HDF5 C library headers for the `hdf5-metno` crate, libmujoco + the ALOHA assets from
# their PyPI wheels (scripts/fetch-mujoco.sh), and CPU libtorch 2.13.0 for `tch` from the PyPI
# torch wheel (scripts/fetch-libtorch.sh, ~530 MB download, 1.1 GB on disk), and Debian's FFmpeg 5.1
# libraries (libdav1d, libsvtav1, libx264 inside; GPL) with libclang for the `ffmpeg-sys-next` bindings. Python is NOT needed for the tests
# (the golden fixtures are committed); scripts/setup-fixtures-env.sh is for regenerating them.
# --render also installs Mesa's EGL (libegl1 libegl-mesa0 libgl1-mesa-dri) for offscreen camera
# rendering; without it everything runs state-only and asking for images is a clear error.
set -euo pipefail
cd "$(dirname "$0")/.."
pkgs=(libhdf5-dev pkg-config libavcodec-dev libavformat-dev libavutil-dev libswscale-dev libclang-dev)
[ "${1:-}" = "--render" ] && pkgs+=(libegl1 libegl-mesa0 libgl1-mesa-dri)
need=()
for p in "${pkgs[@]}"; do dpkg -s "$p" >/dev/null 2>&1 || need+=("$p"); done
if [ ${#need[@]} -gt 0 ]; then
  SUDO=""; [ "$(id -u)" -eq 0 ] || SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need[@]}"
fi
scripts/fetch-mujoco.sh
scripts/fetch-libtorch.sh
