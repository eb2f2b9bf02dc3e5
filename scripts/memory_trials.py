#!/usr/bin/env python3
"""Paired table of scripts/memory_trials.sh's episodes: per time budget the
success count, mean steps, peak RSS (max and median over episodes) and the
trees' own peak bytes; then each budget against the first, over the seeds
both finished (difference in success and in steps, with 95 % intervals).

    scripts/memory_trials.py OUT
"""
import json
import math
import os
import re
import statistics
import sys


def t975(n):
    table = {1: 12.71, 2: 4.30, 3: 3.18, 4: 2.78, 5: 2.57, 6: 2.45, 7: 2.36, 8: 2.31, 9: 2.26,
             10: 2.23, 12: 2.18, 14: 2.14, 16: 2.12, 19: 2.09, 24: 2.06, 29: 2.05}
    if n > 30:
        return 1.96
    return table[max(k for k in table if k <= n)]


def ci(xs):
    if len(xs) < 2:
        return float("nan")
    return t975(len(xs) - 1) * statistics.stdev(xs) / math.sqrt(len(xs))


def load(out):
    runs = {}
    for d in sorted(os.listdir(out)):
        m = re.fullmatch(r"ms(\d+)-seed(\d+)", d)
        p = os.path.join(out, d)
        if not m or not os.path.exists(os.path.join(p, "time.txt")):
            continue
        log = json.load(open(os.path.join(p, "episode.json")))["log"]
        rss = int(re.search(r"Maximum resident set size \(kbytes\): (\d+)",
                            open(os.path.join(p, "time.txt")).read()).group(1)) * 1024
        runs[(int(m.group(1)), int(m.group(2)))] = {
            "success": bool(log["success"]),
            "steps": log["n_steps"],
            "rss": rss,
            "tree": max((s.get("tree_bytes", 0) for s in log["steps"]), default=0),
            "sims": statistics.median(s["sims"] for s in log["steps"]),
        }
    return runs


def main():
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    runs = load(sys.argv[1])
    budgets = sorted({ms for ms, _ in runs})
    mib = 1 << 20
    print("| ms per step | episodes | successes | mean steps | median sims per step | peak RSS, max / median (MiB) | trees' peak, max (MiB) |")
    print("|---:|---:|---:|---:|---:|---:|---:|")
    for ms in budgets:
        rs = [r for (b, _), r in runs.items() if b == ms]
        steps = [r["steps"] for r in rs]
        print(f"| {ms} | {len(rs)} | {sum(r['success'] for r in rs)} | {statistics.mean(steps):.1f} ± {ci(steps):.1f} | "
              f"{statistics.median(r['sims'] for r in rs):.0f} | {max(r['rss'] for r in rs) / mib:.0f} / "
              f"{statistics.median(r['rss'] for r in rs) / mib:.0f} | {max(r['tree'] for r in rs) / mib:.0f} |")
    base = budgets[0]
    for ms in budgets[1:]:
        seeds = sorted(s for b, s in runs if b == ms and (base, s) in runs)
        ds = [runs[(ms, s)]["success"] - runs[(base, s)]["success"] for s in seeds]
        dt = [runs[(ms, s)]["steps"] - runs[(base, s)]["steps"] for s in seeds]
        print(f"\n{ms} ms against {base} ms, {len(seeds)} paired seeds: success {statistics.mean(ds) * 100:+.1f} ± "
              f"{ci(ds) * 100:.1f} points, steps {statistics.mean(dt):+.2f} ± {ci(dt):.2f}")


if __name__ == "__main__":
    main()
