#!/usr/bin/env bash
# The merge after every shard succeeded: entropy.json, labels.json, plan.json, plots and
# metrics in $OUT, identical to an unsharded `demospeedup label` with the same flags.
#SBATCH --job-name=demospeedup-merge
#SBATCH --cpus-per-task=2
#SBATCH --mem=16G
#SBATCH --time=00:30:00
#SBATCH --output=%x-%j.log
set -euo pipefail
: "${DEMOSPEEDUP:=demospeedup}" "${PROXY:?set PROXY}" "${OUT:?set OUT}"
exec "$DEMOSPEEDUP" label --proxy "$PROXY" --out "$OUT" --merge ${LABEL_FLAGS:-}
