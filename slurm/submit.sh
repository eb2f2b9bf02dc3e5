#!/usr/bin/env bash
# Submits a gpomcp experiment to SLURM as an array of N shards plus a merge
# job that runs only once every shard has succeeded (--dependency=afterok).
#
#   slurm/submit.sh [-n SHARDS] [-c CPUS] [-t TIME] [-p PARTITION] OUT [EXPERIMENT FLAGS...]
#
#   -n SHARDS     array tasks, one shard each (default 4)
#   -c CPUS       cores per shard, passed to gpomcp as --jobs (default 1)
#   -t TIME       time limit per shard, as sbatch --time (default: the partition's)
#   -p PARTITION  partition (default: the cluster's default)
#   OUT           a folder every node can see: shard I writes OUT/shard-I-of-N/,
#                 the merge writes OUT/trials.jsonl and OUT/table.md
#   FLAGS         anything `gpomcp experiment` takes except --out, --shard, --jobs
#
# Environment: GPOMCP, the gpomcp binary to run (default: `gpomcp` on PATH);
# SBATCH_EXTRA, further sbatch options for both jobs (word-split).
# Prints "ARRAY_JOB_ID MERGE_JOB_ID" on stdout. Resubmitting with the same
# OUT resumes: each shard skips the trials its folder already holds.
set -euo pipefail

shards=4 cpus=1 time_limit= partition=
while getopts "n:c:t:p:h" opt; do
    case $opt in
        n) shards=$OPTARG ;;
        c) cpus=$OPTARG ;;
        t) time_limit=$OPTARG ;;
        p) partition=$OPTARG ;;
        h) sed -n '2,20p' "$0"; exit 0 ;;
        *) echo "usage: $0 [-n SHARDS] [-c CPUS] [-t TIME] [-p PARTITION] OUT [EXPERIMENT FLAGS...]" >&2; exit 2 ;;
    esac
done
shift $((OPTIND - 1))
[[ $# -ge 1 ]] || { echo "$0: OUT folder missing (see $0 -h)" >&2; exit 2; }
[[ $shards =~ ^[1-9][0-9]*$ ]] || { echo "$0: -n must be a positive integer, got '$shards'" >&2; exit 2; }
[[ $cpus =~ ^[1-9][0-9]*$ ]] || { echo "$0: -c must be a positive integer, got '$cpus'" >&2; exit 2; }
out=$1; shift
for a in "$@"; do
    case $a in --out|--out=*|--shard|--shard=*|--jobs|--jobs=*)
        echo "$0: $a is set by the script (OUT, -n, -c)" >&2; exit 2 ;;
    esac
done
gpomcp=${GPOMCP:-$(command -v gpomcp || true)}
[[ -n $gpomcp && -x $gpomcp ]] || { echo "$0: no gpomcp binary: put it on PATH or set GPOMCP" >&2; exit 2; }
here=$(cd "$(dirname "$0")" && pwd)
mkdir -p "$out"
out=$(cd "$out" && pwd) # absolute: jobs start in another working directory

common=(--parsable --export=ALL,GPOMCP="$gpomcp")
[[ -n $partition ]] && common+=(--partition="$partition")
# shellcheck disable=SC2206 # word splitting of SBATCH_EXTRA is the point
[[ -n ${SBATCH_EXTRA:-} ]] && common+=($SBATCH_EXTRA)
shard_opts=(--array="0-$((shards - 1))" --cpus-per-task="$cpus" --job-name=gpomcp-shard
            --output="$out/slurm-%A_%a.out")
[[ -n $time_limit ]] && shard_opts+=(--time="$time_limit")

array=$(sbatch "${common[@]}" "${shard_opts[@]}" "$here/shard.sbatch" "$shards" "$out" "$@")
array=${array%%;*} # --parsable prints "ID[;CLUSTER]"
merge=$(sbatch "${common[@]}" --dependency="afterok:$array" --job-name=gpomcp-merge \
    --output="$out/slurm-merge-%j.out" "$here/merge.sbatch" "$shards" "$out")
merge=${merge%%;*}
echo "submitted $shards shards as array job $array and the merge as job $merge (runs after all shards succeed); results in $out" >&2
echo "$array $merge"
