#!/usr/bin/env bash
# A venv with the reference Python packages, only for regenerating fixtures/ and for comparisons.
# Idempotent: re-running with the venv present only checks the pins.
set -euo pipefail
cd "$(dirname "$0")/.."
[ -x .venv-fixtures/bin/python ] || python3 -m venv .venv-fixtures
.venv-fixtures/bin/pip install -q "hdbscan==0.8.44" "scikit-learn==1.9.1" "numpy==2.4.6" "h5py==3.16.0" "pyarrow==26.0.1" "pillow==13.0.0"
