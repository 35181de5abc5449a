#!/usr/bin/env bash
# Policy-in-the-loop evaluation throughput against LeRobot 0.4.4 on gym-aloha (BENCHMARKS.md
# "Evaluation throughput"; not a test). Needs `target/release/demospeedup` and the venv
#   python3 -m venv .venv-lerobot && .venv-lerobot/bin/pip install "lerobot[aloha]==0.4.4" h5py
#
#   scripts/benchmark_eval.sh [OUT=runs/evalbench] [ROLLOUTS=50] [CAMERA_ROLLOUTS=10] [LEROBOT_ROLLOUTS=4]
#
# Records 20 scripted transfer-cube demonstrations with the `top` camera (64×48, `scene`
# quality: MuJoCo's default scene, as gym-aloha renders), trains two ACT `cpu` policies: joints +
# object pose (1500 steps; gym-aloha's observation gains the pose through a wrapper) and joints +
# camera (400 steps), then evaluates each (transfer cube, 400 steps, temporal ensembling 0.01),
# one after the other, nothing else running: ROLLOUTS (state) or CAMERA_ROLLOUTS (camera: ~0.2 s
# per `scene` frame, two rollouts side by side) rollouts here, and LEROBOT_ROLLOUTS (one batch)
# through LeRobot. gym-aloha renders three 640×480 cameras per step (~0.25 s here), so 50
# LeRobot rollouts would take ~70 min; the rates are per rollout and per env step.
# Existing demonstrations and policies in OUT are reused. Writes OUT/eval.json.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-runs/evalbench}
ROLLOUTS=${2:-50}
CAMERA_ROLLOUTS=${3:-10}
LEROBOT_ROLLOUTS=${4:-4}
B=target/release/demospeedup
PY=.venv-lerobot/bin/python
export MUJOCO_GL=${MUJOCO_GL:-egl}  # gym-aloha renders offscreen through EGL (Mesa), as ours does
mkdir -p "$OUT"
[ -e "$OUT/demos/summary.json" ] || $B record --task transfer_cube --episodes 20 --style scripted --seed 0 \
  --render --quality scene --width 64 --height 48 --out "$OUT/demos"
train() { # name, extra flags
  [ -e "$OUT/$1/checkpoints/last/model.safetensors" ] && return 0
  $B train --dataset "$OUT/demos" --out "$OUT/$1" --seed 0 "${@:2}"
}
train act_state --steps 1500
train act_cam --camera top --no-env-state --steps 400
for p in act_state act_cam; do
  n=$ROLLOUTS
  [ $p = act_cam ] && n=$CAMERA_ROLLOUTS
  rm -rf "$OUT/eval_$p"
  $B eval --task transfer_cube --policy "$OUT/$p" --episodes "$n" --quality scene --out "$OUT/eval_$p"
  $PY scripts/bench_eval_lerobot.py "$OUT/$p" --rollouts "$LEROBOT_ROLLOUTS" --batch-size "$LEROBOT_ROLLOUTS" --out "$OUT/lerobot_$p.json"
done
python3 - "$OUT" "$(git rev-parse --short HEAD)$(git diff --quiet HEAD -- crates scripts || echo +dirty)" <<'PY'
import json, sys
out, commit = sys.argv[1:3]
rows = {}
for p in ["act_state", "act_cam"]:
    ours = json.load(open(f"{out}/eval_{p}/metrics.json"))
    theirs = json.load(open(f"{out}/lerobot_{p}.json"))
    steps = sum(e["steps_to_success"] or 400 for e in ours["per_episode"])  # transfer: 400 steps
    rows[p] = {
        "ours": {"seconds": ours["seconds"], "rollouts_per_s": ours["rollouts_per_second"], "env_steps": steps,
                 "env_steps_per_s": steps / ours["seconds"], "success": ours["success_rate"], "host": ours.get("host")},
        "lerobot": theirs,
        "ratio_rollouts_per_s": ours["rollouts_per_second"] / theirs["rollouts_per_s"],
    }
    print(f"{p}: ours {ours['rollouts_per_second']:.3f} rollouts/s ({steps / ours['seconds']:.0f} steps/s, success {ours['success_rate']:.2f}); "
          f"lerobot {theirs['rollouts_per_s']:.3f} rollouts/s ({theirs['env_steps_per_s']:.0f} steps/s, success {theirs['success']:.2f}); "
          f"{rows[p]['ratio_rollouts_per_s']:.1f}x")
json.dump({"commit": commit, "command": f"scripts/benchmark_eval.sh {out}", "rows": rows}, open(f"{out}/eval.json", "w"), indent=2)
PY
