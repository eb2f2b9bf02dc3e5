#!/usr/bin/env python3
"""What tree reuse carries across growths, from `gpomcp run` report folders.

Usage: scripts/reuse_stats.py REPORT_DIR...

For every growth (a step whose perception reported new objects), prints per
scene: growths, the mean histories replayed into the grown tree, their share
of the previous step's simulation budget, the mean share of replayed steps
whose two-way replay observed differently (the belief-difference input), and
the share of steps where the real branch was found in the tree (re-rooted).
"""
import collections
import json
import sys

by = collections.defaultdict(lambda: {"growths": 0, "replayed": 0, "budget": 0, "differs": [], "steps": 0, "rerooted": 0})
for d in sys.argv[1:]:
    ep = json.load(open(f"{d}/episode.json"))
    log = ep["log"]
    s = by[log["scene"]]
    steps = log["steps"]
    for k, st in enumerate(steps):
        s["steps"] += 1
        s["rerooted"] += bool(st.get("reused_branch"))
        if st.get("grow_replayed") is not None:
            s["growths"] += 1
            s["replayed"] += st["grow_replayed"]
            s["budget"] += st["sims"] + st.get("replayed", 0)
            s["differs"].append(st.get("grow_differs") or 0.0)
print("| scene | steps | re-rooted | growths | histories replayed per growth | share of a step's budget | two-way replay differs |")
print("|---|---|---|---|---|---|---|")
for sc, s in sorted(by.items()):
    g = max(s["growths"], 1)
    print(
        f"| {sc} | {s['steps']} | {100*s['rerooted']/max(s['steps'],1):.0f} % | {s['growths']} | "
        f"{s['replayed']/g:.0f} | {100*s['replayed']/max(s['budget'],1):.1f} % | "
        f"{100*sum(s['differs'])/g:.2f} % |"
    )
