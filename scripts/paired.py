#!/usr/bin/env python3
"""Paired comparison of two arms of `gpomcp experiment` folders.

Usage: scripts/paired.py DIR_A:PLANNER_A DIR_B:PLANNER_B [--scenes a,b,...]
       scripts/paired.py A_SEED1+A_SEED2:PLANNER B_SEED1+B_SEED2:PLANNER   (runs of several seeds pooled)

Rows of the two arms are matched by (scene, trial), which fixes the trial
seed, so the difference of each pair removes the scene's and the seed's share
of the variance. Prints per scene and pooled: pairs, successes of each arm,
the success difference A - B with its 95 % interval (normal approximation of
the paired differences), the mean return and steps difference with 95 %
intervals, and the count of wrong declares (a declare that was not a success).
"""
import json
import math
import sys


def rows(spec):
    """`DIR:PLANNER`, or `DIR1+DIR2+...:PLANNER` to pool runs of other
    seeds: the i-th folder's trials are numbered from i * TRIAL_OFFSET, so
    give both arms their folders in the same order."""
    dirs, planner = spec.rsplit(":", 1)
    out = {}
    for i, d in enumerate(dirs.split("+")):
        with open(f"{d}/trials.jsonl", "rb") as f:
            for line in f:
                try:
                    r = json.loads(line)
                except ValueError:
                    continue
                if r.get("planner") != planner or r.get("error"):
                    continue
                out.setdefault((r["scene"], r["trial"] + i * TRIAL_OFFSET), r)
    return out


# Above any --trials a run may have, so that pooled folders never collide.
TRIAL_OFFSET = 1_000_000


def ci(xs):
    n = len(xs)
    if n < 2:
        return (sum(xs) / max(n, 1), float("nan"))
    m = sum(xs) / n
    sd = math.sqrt(sum((x - m) ** 2 for x in xs) / (n - 1))
    return (m, 1.96 * sd / math.sqrt(n))


def wrong(r):
    return r.get("declared") is not None and not r["success"]


def line(name, pairs):
    a = [p[0] for p in pairs]
    b = [p[1] for p in pairs]
    ds = ci([float(x["success"]) - float(y["success"]) for x, y in pairs])
    dr = ci([x["discounted_return"] - y["discounted_return"] for x, y in pairs])
    dn = ci([x["steps"] - y["steps"] for x, y in pairs])
    sa = sum(x["success"] for x in a)
    sb = sum(y["success"] for y in b)
    same = sum(1 for x, y in pairs if x["discounted_return"] == y["discounted_return"] and x["steps"] == y["steps"])
    print(
        f"| {name} | {len(pairs)} | {sa} / {sb} | {100*ds[0]:+.1f} ± {100*ds[1]:.1f} | "
        f"{dr[0]:+.0f} ± {dr[1]:.0f} | {dn[0]:+.2f} ± {dn[1]:.2f} | "
        f"{sum(map(wrong, a))} / {sum(map(wrong, b))} | {same} |"
    )


def main():
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    scenes = None
    if "--scenes" in sys.argv:
        scenes = sys.argv[sys.argv.index("--scenes") + 1].split(",")
        args = [a for a in args if a != sys.argv[sys.argv.index("--scenes") + 1]]
    if len(args) != 2:
        sys.exit(__doc__)
    a, b = rows(args[0]), rows(args[1])
    keys = sorted(set(a) & set(b))
    names = []
    for s, _ in keys:
        if s not in names and (scenes is None or s in scenes):
            names.append(s)
    print(f"A = {args[0]}, B = {args[1]}")
    print("| scene | pairs | successes A / B | success A - B (points) | return A - B | steps A - B | wrong declares A / B | identical pairs |")
    print("|---|---|---|---|---|---|---|---|")
    pooled = []
    for n in names:
        pairs = [(a[k], b[k]) for k in keys if k[0] == n]
        pooled += pairs
        line(n, pairs)
    line("**pooled**", pooled)


if __name__ == "__main__":
    main()
