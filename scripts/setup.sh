#!/usr/bin/env bash
# Installs what building and testing needs on a fresh Debian machine (idempotent):
# the HDF5 C library headers for the `hdf5-metno` crate, and libmujoco + the ALOHA assets from
# their PyPI wheels (scripts/fetch-mujoco.sh). Python is NOT needed for the tests
# (the golden fixtures are committed); scripts/setup-fixtures-env.sh is for regenerating them.
set -euo pipefail
cd "$(dirname "$0")/.."
need=()
dpkg -s libhdf5-dev >/dev/null 2>&1 || need+=(libhdf5-dev)
dpkg -s pkg-config >/dev/null 2>&1 || need+=(pkg-config)
if [ ${#need[@]} -gt 0 ]; then
  SUDO=""; [ "$(id -u)" -eq 0 ] || SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need[@]}"
fi
scripts/fetch-mujoco.sh
