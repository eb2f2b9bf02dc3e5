#!/usr/bin/env bash
# One array task = one shard of a gpomcp experiment (submitted by submit.sh).
#   sbatch --array=0-(N-1) shard.sbatch N OUT [EXPERIMENT FLAGS...]
# Task I runs `gpomcp experiment --shard I/N` into OUT/shard-I-of-N/; its
# output file gets one line per finished trial (no progress bar in a log).
#SBATCH --job-name=gpomcp-shard
set -euo pipefail
n=$1 out=$2
shift 2
: "${SLURM_ARRAY_TASK_ID:?shard.sbatch runs as an array job: sbatch --array=0-$((n - 1)) ...}"
exec "${GPOMCP:-gpomcp}" experiment --shard "$SLURM_ARRAY_TASK_ID/$n" \
    --jobs "${SLURM_CPUS_PER_TASK:-1}" --out "$out" "$@"
