#!/usr/bin/env bash
# The benchmark-setting criterion (BENCHMARKS.md "A benchmark that can tell"), closed loop, for
# one task, training seed and benchmark setting: `demospeedup compare` with the criterion's arms —
# origin, the phase and inverse oracles, constant 4× and 3× (CONSTANT_3X=0 skips it) and
# demospeedup (DEMOSPEEDUP=0 skips it), all with `run`'s settings on the same 50 poses — then the
# evaluation and plan metrics (small JSON, no weights) copied to
# results/benchmark/<setting>/<task>/seed<seed>/ for scripts/benchmark_tables.py. Resumable.
#
#   scripts/benchmark_criterion.sh TASK SEED [SETTING] [COMPARE_DIR]
#   e.g. scripts/benchmark_criterion.sh transfer_cube 0 servo-lag
# COMPARE_DIR (default runs/criterion/SETTING/TASK) may be a fuller comparison's folder: the
# criterion's cells are then the ones it already has.
set -euo pipefail
cd "$(dirname "$0")/.."
task=${1:?task}; seed=${2:?seed}; setting=${3:-servo-lag}; dir=${4:-runs/criterion/$setting/$task}
B=${DEMOSPEEDUP_BIN:-target/release/demospeedup}
res=results/benchmark/$setting/$task/seed$seed
arms=origin,phase-oracle,inverse-oracle,constant-4x
[ "${CONSTANT_3X:-1}" = 1 ] && arms+=,constant-3x
[ "${DEMOSPEEDUP:-1}" = 1 ] && arms+=,demospeedup
# The recorded criterion used the paper's estimator (the default until 2026-12-16).
$B compare --task "$task" --seeds "$seed" --benchmark "$setting" --arms "$arms" --videos 0 \
    --estimator "${ESTIMATOR:-paper}" --bandwidth "${BANDWIDTH:-1}" --out "$dir"
python3 - "$dir" "$res" "$seed" "$setting" <<'PY'
import json, os, pathlib, shutil, subprocess, sys
dir, res, seed, setting = pathlib.Path(sys.argv[1]), pathlib.Path(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
res.mkdir(parents=True, exist_ok=True)
rows = [r for r in json.loads((dir / "table.json").read_text())["rows"] if r["seed"] == seed and r["checkpoint"] == "last"]
for r in rows:
    shutil.copy(dir / "cells" / r["config_hash"] / "metrics.json", res / f"{r['arm']}.json")
    if r["plan_dir"]:
        shutil.copy(pathlib.Path(r["plan_dir"]) / "metrics.json", res / f"plan_{r['arm']}.json")
    demos = pathlib.Path(json.loads((pathlib.Path(r["policy_dir"]) / "policy.json").read_text())["dataset"])
shutil.copy(demos / "summary.json", res / "demos_summary.json")
commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
task = rows[0]["task"]
# The environment switches that change the arms or the labeller belong to the command.
env = "".join(f"{k}={os.environ[k]} " for k in ("DEMOSPEEDUP", "CONSTANT_3X", "ESTIMATOR", "BANDWIDTH") if k in os.environ)
(res / "provenance.json").write_text(json.dumps({"commit": commit, "task": task, "seed": seed, "benchmark": setting, "command": f"{env}scripts/benchmark_criterion.sh {task} {seed} {setting}"}) + "\n")
for r in rows:
    ci = r["success_ci95"]
    print(f"{r['arm']:15s} success {r['success_rate']:.2f} [{ci[0]:.2f}, {ci[1]:.2f}]  length {r['mean_success_len'] or float('nan'):.1f}")
PY
