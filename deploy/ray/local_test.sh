#!/usr/bin/env bash
# The Ray path end to end on one machine: a venv with Ray from PyPI, a local head on 127.0.0.1,
# a tiny proxy on a generated dataset, an unsharded `label`, then three shard jobs and the merge
# through label_ray.py; the merged entropy.json, labels.json and plan.json must equal the
# unsharded ones byte for byte. Writes results/ray/local.json.
#   deploy/ray/local_test.sh            (build first: cargo build --release)
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
bin="${DEMOSPEEDUP:-$root/target/release/demospeedup}"
venv="${RAY_VENV:-$root/.venv-ray}"
ray_version="2.40.0"
work="$(mktemp -d)"
[ -x "$bin" ] || { echo "no binary at $bin (cargo build --release)"; exit 1; }
if [ ! -x "$venv/bin/ray" ]; then
    python3 -m venv "$venv"
    "$venv/bin/pip" install -q "ray[default]==$ray_version"
fi
cleanup() { "$venv/bin/ray" stop --force >/dev/null 2>&1 || true; rm -rf "$work"; }
trap cleanup EXIT
export RAY_ADDRESS= DEMOSPEEDUP_PROGRESS=none
"$venv/bin/ray" start --head --node-ip-address 127.0.0.1 --port 6399 --num-cpus 1 \
    --dashboard-host 127.0.0.1 --dashboard-port 8265 --include-dashboard true \
    --disable-usage-stats >/dev/null
started=$(date +%s)
"$bin" demo --episodes 6 --frames 120 --samples 3 --chunk 12 --out "$work/r" >/dev/null
"$bin" train --dataset "$work/r/dataset" --out "$work/proxy" --steps 20 --chunk 12 \
    --val-every 10 --checkpoint-every 10 >/dev/null
flags=(--samples 4 --threads 1)
"$bin" label --proxy "$work/proxy" --out "$work/whole" "${flags[@]}" >/dev/null
t0=$(date +%s)
"$venv/bin/python" "$root/deploy/ray/label_ray.py" --address http://127.0.0.1:8265 \
    --shards 3 --entrypoint-cpus 1 --proxy "$work/proxy" --out "$work/sharded" \
    --demospeedup "$bin" -- "${flags[@]}" > "$work/jobs.json"
t1=$(date +%s)
same=true
for f in entropy.json labels.json plan.json; do
    cmp -s "$work/whole/$f" "$work/sharded/$f" || { echo "$f differs"; same=false; }
done
mkdir -p "$root/results/ray"
"$venv/bin/python" - "$work/jobs.json" "$same" "$((t1 - t0))" "$((t1 - started))" \
    "$(git -C "$root" rev-parse --short HEAD)" > "$root/results/ray/local.json" <<'PY'
import json, sys
jobs = json.load(open(sys.argv[1]))
print(json.dumps({
    "commit": sys.argv[5], "ray": "2.40.0", "shards": 3,
    "identical_to_unsharded": sys.argv[2] == "true",
    "jobs": jobs, "ray_seconds": int(sys.argv[3]), "total_seconds": int(sys.argv[4]),
    "command": "deploy/ray/local_test.sh",
}, indent=1))
PY
cat "$root/results/ray/local.json"
$same
