#!/usr/bin/env bash
# The CUDA path's check (README "GPUs"), for a machine with an NVIDIA GPU, its driver and network
# to PyPI (not a test; the suite stays CPU-only):
#
#   scripts/gpu_check.sh [OUT=runs/gpu_check]
#
# Fetches the CUDA-enabled libtorch (scripts/fetch-libtorch.sh --cuda, ~4.7 GB), builds the binary
# against it into target-cuda/, records 10 human-style transfer-cube demonstrations, and on each
# device in DEVICES (default "cpu cuda") trains an ACT `cpu` proxy for 300 steps and labels the
# demonstrations with it; then labels the GPU-trained proxy on the CPU (a checkpoint moves
# across devices). Writes OUT/gpu_check.json: the largest weight difference between the CPU- and
# GPU-trained proxies, the final losses, how many frames' labels agree, the entropy difference of
# one proxy labelled on both devices, and each stage's speed. GPU kernels differ from the CPU's,
# so the numbers are expected close, not equal. DEVICES=cpu runs the script's plumbing without a GPU.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-runs/gpu_check}
DEVICES=${DEVICES:-cpu cuda}
scripts/setup.sh
scripts/fetch-libtorch.sh --cuda
export LIBTORCH=$PWD/third_party/libtorch-2.13.0-cuda/torch
CARGO_TARGET_DIR=$PWD/target-cuda cargo build --release -p demospeedup
B=target-cuda/release/demospeedup
rm -rf "$OUT"
mkdir -p "$OUT"
command -v nvidia-smi >/dev/null && nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader > "$OUT/gpu.txt" || true
$B record --task transfer_cube --episodes 10 --style human --seed 0 --out "$OUT/demos"
for d in $DEVICES; do
  $B train --device "$d" --dataset "$OUT/demos" --out "$OUT/proxy_$d" --steps 300 --seed 0
  $B label --device "$d" --proxy "$OUT/proxy_$d" --out "$OUT/label_$d"
done
last=${DEVICES##* }
$B label --device cpu --proxy "$OUT/proxy_$last" --out "$OUT/label_${last}_on_cpu"
python3 - "$OUT" $DEVICES <<'PY'
import array, json, os, struct, sys
out, devices = sys.argv[1], sys.argv[2:]

def tensors(path):
    """safetensors, f32 only, read with the standard library."""
    with open(path, "rb") as f:
        n = struct.unpack("<Q", f.read(8))[0]
        header = json.loads(f.read(n))
        data = f.read()
    got = {}
    for name, t in header.items():
        if name == "__metadata__":
            continue
        a, b = t["data_offsets"]
        got[name] = array.array("f", data[a:b])
    return got

def entropies(label):
    return [v for e in json.load(open(f"{out}/{label}/entropy.json"))["episodes"] for v in e["entropy"]]

def labels(label):
    return [v for e in json.load(open(f"{out}/{label}/labels.json"))["episodes"] for v in e["labels"]]

report = {"devices": devices, "gpu": open(f"{out}/gpu.txt").read().strip() if os.path.exists(f"{out}/gpu.txt") else None}
for d in devices:
    train = json.load(open(f"{out}/proxy_{d}/metrics.json"))["train"]
    label = json.load(open(f"{out}/label_{d}/metrics.json"))["label"]
    report[d] = {"final_train_loss": train["final_train_loss"], "final_val_loss": train["final_val_loss"],
                 "train_steps_per_second": train["steps_per_second"], "label_frames_per_second": label["frames_per_second"],
                 "trained_on": json.load(open(f"{out}/proxy_{d}/policy.json")).get("trained_on", "cpu")}
first, last = devices[0], devices[-1]
wa = tensors(f"{out}/proxy_{first}/checkpoints/last/model.safetensors")
wb = tensors(f"{out}/proxy_{last}/checkpoints/last/model.safetensors")
report["largest_weight_difference"] = max(max((abs(x - y) for x, y in zip(wa[k], wb[k])), default=0.0) for k in wa)
la, lb = labels(f"label_{first}"), labels(f"label_{last}")
report["labels_agree"] = sum(x == y for x, y in zip(la, lb)) / len(la)
ea, eb = entropies(f"label_{last}"), entropies(f"label_{last}_on_cpu")
report["same_proxy_entropy_difference"] = max(abs(x - y) for x, y in zip(ea, eb))
json.dump(report, open(f"{out}/gpu_check.json", "w"), indent=2)
print(json.dumps(report, indent=2))
PY
