#!/usr/bin/env bash
# DP vs ACT labels on transfer_cube (servo-lag, human, 50 demos, seed 100): both proxies trained on
# all 50, labelled on shard 0/5 (10 episodes), scored against the recorded phases.
set -euo pipefail
cd /work/main
B=/tmp/ds1
R=runs/dp
A=third_party/aloha-assets
export DEMOSPEEDUP_PROGRESS=plain
[ -d $R/demos ] || $B record --task transfer_cube --episodes 50 --style human --seed 100 --benchmark servo-lag --assets $A --out $R/demos
$B train --policy diffusion --dataset $R/demos --out $R/proxy_dp --seed 100 --resume
$B train --dataset $R/demos --out $R/proxy_act --seed 100 --resume
for p in dp act; do
  [ -d $R/label_$p/shards/0-of-5 ] || $B label --proxy $R/proxy_$p --out $R/label_$p --shard 0/5 --samples 10 --seed 100
  for est in "centred scott" "paper 1" "chunk-spread 1"; do
    set -- $est
    o=$R/score_${p}_$1
    rm -rf $o
    $B entropy --samples $R/label_$p/shards/0-of-5/samples --estimator $1 --bandwidth $2 --out $o
    $B segment --run $o --truth $R/demos
  done
done
echo EXP-DONE
