#!/usr/bin/env bash
# The benchmark-setting criterion (BENCHMARKS.md "A benchmark that can tell"), closed loop:
# for one task, training seed and benchmark setting, train Origin on the recorded demonstrations
# and fast policies on plans built from the *recorded* phases — phase-oracle (precision ×2,
# casual ×4), inverse-oracle (swapped), constant-4x and constant-3x (CONSTANT_3X=0 skips it) —
# plus the method itself, DemoSpeedup on Origin's entropy labels (Origin is `run`'s proxy;
# DEMOSPEEDUP=0 skips it), all with `run`'s training settings; then evaluate every arm on the
# same 50 poses (seed 1000). Resumable: finished stages are kept. Metrics (small JSON, no
# weights) are copied to results/benchmark/<setting>/<task>/seed<seed>/.
#
#   scripts/benchmark_criterion.sh TASK SEED [SETTING] [WORK_DIR]
#   e.g. scripts/benchmark_criterion.sh transfer_cube 0 servo-lag
set -euo pipefail
cd "$(dirname "$0")/.."
task=${1:?task}; seed=${2:?seed}; setting=${3:-servo-lag}; work=${4:-runs/criterion}
B=target/release/demospeedup
dir=$work/$setting/$task/seed$seed
res=results/benchmark/$setting/$task/seed$seed
mkdir -p "$dir" "$res"
train=(--preset cpu --steps 4000 --batch-size 32 --lr 3e-4 --seed "$seed" --resume)
[ -d "$dir/demos" ] || $B record --task "$task" --episodes 50 --style human --seed "$seed" --benchmark "$setting" --out "$dir/demos"
$B train --dataset "$dir/demos" --out "$dir/origin" --chunk 50 "${train[@]}"
plan() { # name, plan flags
  local name=$1; shift
  [ -f "$dir/plan_$name/plan.json" ] || { rm -rf "$dir/plan_$name"; $B plan --run "$dir/plan_$name" --phases-from "$dir/demos" --proxy-chunk 50 "$@"; }
  $B train --dataset "$dir/demos" --out "$dir/$name" --plan "$dir/plan_$name" "${train[@]}"
}
plan phase-oracle --r-low 2 --r-high 4
plan inverse-oracle --invert --r-low 2 --r-high 4
plan constant-4x --r-low 4 --r-high 4
arms=(origin phase-oracle inverse-oracle constant-4x)
if [ "${CONSTANT_3X:-1}" = 1 ]; then plan constant-3x --r-low 3 --r-high 3; arms+=(constant-3x); fi
if [ "${DEMOSPEEDUP:-1}" = 1 ]; then
  # The method itself: Origin is `run`'s proxy (same training); its entropy labels, 2/4 walk.
  [ -f "$dir/plan_demospeedup/plan.json" ] || { rm -rf "$dir/plan_demospeedup"; $B label --proxy "$dir/origin" --dataset "$dir/demos" --samples 10 --seed "$seed" --out "$dir/plan_demospeedup"; }
  $B train --dataset "$dir/demos" --out "$dir/demospeedup" --plan "$dir/plan_demospeedup" "${train[@]}"
  arms+=(demospeedup)
fi
for arm in "${arms[@]}"; do
  [ -f "$dir/eval_$arm/metrics.json" ] || $B eval --task "$task" --policy "$dir/$arm" --episodes 50 --seed 1000 --benchmark "$setting" --out "$dir/eval_$arm"
  cp "$dir/eval_$arm/metrics.json" "$res/$arm.json"
done
cp "$dir/demos/summary.json" "$res/demos_summary.json"
for arm in "${arms[@]:1}"; do cp "$dir/plan_$arm/metrics.json" "$res/plan_$arm.json"; done
printf '{"commit": "%s", "task": "%s", "seed": %s, "benchmark": "%s", "command": "scripts/benchmark_criterion.sh %s %s %s"}\n' \
  "$(git rev-parse --short HEAD)" "$task" "$seed" "$setting" "$task" "$seed" "$setting" > "$res/provenance.json"
python3 - "$res" <<'EOF'
import json, sys, pathlib
d = pathlib.Path(sys.argv[1])
for arm in ["origin", "phase-oracle", "inverse-oracle", "constant-4x", "constant-3x", "demospeedup"]:
    if not (d / f"{arm}.json").exists():
        continue
    m = json.loads((d / f"{arm}.json").read_text())
    print(f"{arm:15s} success {m['success_rate']:.2f} [{m['success_ci95'][0]:.2f}, {m['success_ci95'][1]:.2f}]  length {m['mean_success_len'] or float('nan'):.1f}")
EOF
