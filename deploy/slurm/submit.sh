#!/usr/bin/env bash
# Sharded labelling on Slurm: an array of N shard tasks, then the merge once all succeeded.
#   PROXY=runs/proxy OUT=/scratch/label SHARDS=8 LABEL_FLAGS="--samples 10" deploy/slurm/submit.sh
# LABEL_FLAGS must be the same for the shards and the merge (the merge checks the manifests).
set -euo pipefail
: "${PROXY:?set PROXY}" "${OUT:?set OUT}" "${SHARDS:?set SHARDS}"
here="$(cd "$(dirname "$0")" && pwd)"
export PROXY OUT SHARDS LABEL_FLAGS="${LABEL_FLAGS:-}" DEMOSPEEDUP="${DEMOSPEEDUP:-demospeedup}"
array=$(sbatch --parsable --export=ALL --array=0-$((SHARDS - 1)) "$here/label.sbatch")
merge=$(sbatch --parsable --export=ALL --dependency=afterok:"$array" "$here/merge.sbatch")
echo "shards: job $array (tasks 0-$((SHARDS - 1))), merge: job $merge → $OUT"
