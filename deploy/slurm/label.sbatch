#!/usr/bin/env bash
# One shard of a sharded labelling, as a Slurm array task (submit with submit.sh, which also
# queues the merge). Each task labels whole episodes, balanced by frames, and writes
# $OUT/shards/<i>-of-<n>/ atomically; a re-run of a finished task keeps its shard.
#SBATCH --job-name=demospeedup-label
#SBATCH --cpus-per-task=8
#SBATCH --mem=16G
#SBATCH --time=02:00:00
#SBATCH --output=%x-%A_%a.log
set -euo pipefail
: "${DEMOSPEEDUP:=demospeedup}" "${PROXY:?set PROXY}" "${OUT:?set OUT}" "${SHARDS:?set SHARDS}"
# Stderr is the log file, not a terminal: progress comes as plain lines every 5 % or 30 s.
exec "$DEMOSPEEDUP" label --proxy "$PROXY" --out "$OUT" --shard "auto/$SHARDS" \
    --threads "${SLURM_CPUS_PER_TASK:-1}" ${LABEL_FLAGS:-}
