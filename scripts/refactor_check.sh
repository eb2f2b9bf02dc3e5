#!/usr/bin/env bash
# The episodes a refactoring must leave unchanged: 4 scenes x 2 seeds x both
# perceptions at 300 simulations, written under OUT by the binary BIN.
#   scripts/refactor_check.sh /tmp/gpomcp-before /tmp/before
#   scripts/refactor_check.sh target/release/gpomcp /tmp/after
#   scripts/same_episodes.py /tmp/before /tmp/after
set -euo pipefail
[ $# -eq 2 ] || { echo "usage: $0 BIN OUT" >&2; exit 2; }
bin=$1 out=$2
rm -rf "$out"
for scene in hidden_1 hidden_3 graspable_target two_deep; do
  for seed in 1 2; do
    for perception in oracle pointcloud; do
      "$bin" run --scenario "$scene" --seed "$seed" --sims 300 --perception "$perception" \
        --no-pictures --quiet --report "$out/$scene-$seed-$perception" >/dev/null
    done
  done
done
echo "16 episodes in $out"
