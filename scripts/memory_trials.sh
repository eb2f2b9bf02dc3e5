#!/usr/bin/env bash
# Issue 17's long-budget case: hidden_3 (gpomcp_m, oracle perception) at two
# time budgets per step, the same seeds, one process per episode so that each
# has its own peak RSS (GNU time). Two episodes at a time (two cores).
#   scripts/memory_trials.sh BIN OUT "1000 10000" 1 20 [extra run flags...]
#   scripts/memory_trials.py OUT        # the paired table
set -euo pipefail
[ $# -ge 5 ] || { echo "usage: $0 BIN OUT \"MS...\" FIRST_SEED LAST_SEED [run flags]" >&2; exit 2; }
bin=$1 out=$2 budgets=$3 first=$4 last=$5
shift 5
mkdir -p "$out"
for seed in $(seq "$first" "$last"); do
  for ms in $budgets; do
    echo "$seed $ms"
  done
done | xargs -P 2 -L 1 bash -c '
  seed=$0 ms=$1 dir='"$out"'/ms$ms-seed$seed
  [ -f "$dir/episode.json" ] && [ -f "$dir/time.txt" ] && exit 0
  /usr/bin/time -v -o "$dir.time" '"$bin"' run --scenario hidden_3 --planner gpomcp_m \
    --perception oracle --seed "$seed" --time-ms "$ms" --no-pictures --quiet \
    --report "$dir" '"$*"' >/dev/null && mv "$dir.time" "$dir/time.txt"'
echo "episodes in $out"
