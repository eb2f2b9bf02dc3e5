#!/usr/bin/env bash
# The merge step of a sharded gpomcp experiment (submitted by submit.sh with
# --dependency=afterok on the shard array):
#   sbatch merge.sbatch N OUT
# Combines OUT/shard-0-of-N .. OUT/shard-(N-1)-of-N into OUT (trials.jsonl,
# experiment.json, table.md, table.csv). gpomcp refuses missing shards and
# shards of different configurations.
#SBATCH --job-name=gpomcp-merge
set -euo pipefail
n=$1 out=$2
dirs=()
for ((i = 0; i < n; i++)); do dirs+=("$out/shard-$i-of-$n"); done
exec "${GPOMCP:-gpomcp}" experiment merge --out "$out" "${dirs[@]}"
