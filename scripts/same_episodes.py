#!/usr/bin/env python3
"""Do two builds give the same episodes? Compares the episode.json logs of
report folders pairwise, field by field, with wall-clock timings left out.
Used to show that a refactoring changed no result (issue 16).

    scripts/same_episodes.py reports/before reports/after [--log-only]

With --log-only only each file's `log` (the steps and the outcome) is
compared, for a change that adds a setting to the recorded configuration;
with --ignore KEY[,KEY...] those keys are left out wherever they appear, for
a change that adds a recorded measurement (say, tree_bytes).

Each argument is a folder of report folders (as `gpomcp run --report` or
`gpomcp experiment --out` write them) or one report folder; folders are paired
by their relative path. Exits 1 when any pair differs or has no partner.
"""
import json
import os
import sys

# Keys whose values are wall-clock measurements, not results.
TIMING = ("_ms", "ms_", "wall", "elapsed", "seconds", "time", "timing", "per_s", "date", "commit")


IGNORED = set()


def timing_key(k):
    if k in IGNORED:
        return True
    k = k.lower()
    return any(t in k for t in TIMING)


def strip(v):
    if isinstance(v, dict):
        return {k: strip(x) for k, x in v.items() if not timing_key(k)}
    if isinstance(v, list):
        return [strip(x) for x in v]
    return v


def logs(root):
    found = {}
    for d, _, files in os.walk(root):
        for f in files:
            if f == "episode.json" or (f.endswith(".jsonl") and "episode" in f):
                p = os.path.join(d, f)
                found[os.path.relpath(p, root)] = p
    return found


def load(p):
    with open(p) as f:
        if p.endswith(".jsonl"):
            return [strip(json.loads(line)) for line in f if line.strip()]
        return strip(json.load(f))


def first_difference(a, b, path=""):
    if type(a) is not type(b):
        return f"{path}: {a!r} vs {b!r}"
    if isinstance(a, dict):
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                return f"{path}.{k}: only on one side"
            d = first_difference(a[k], b[k], f"{path}.{k}")
            if d:
                return d
        return None
    if isinstance(a, list):
        if len(a) != len(b):
            return f"{path}: {len(a)} vs {len(b)} entries"
        for i, (x, y) in enumerate(zip(a, b)):
            d = first_difference(x, y, f"{path}[{i}]")
            if d:
                return d
        return None
    return None if a == b else f"{path}: {a!r} vs {b!r}"


def main():
    argv = sys.argv[1:]
    if "--ignore" in argv:
        k = argv.index("--ignore")
        if k + 1 >= len(argv):
            sys.exit(__doc__)
        IGNORED.update(argv[k + 1].split(","))
        del argv[k : k + 2]
    args = [x for x in argv if x != "--log-only"]
    log_only = len(args) != len(argv)
    if len(args) != 2:
        sys.exit(__doc__)
    a, b = logs(args[0]), logs(args[1])
    bad = 0
    for k in sorted(set(a) | set(b)):
        if k not in a or k not in b:
            print(f"{k}: only in {'first' if k in a else 'second'}")
            bad += 1
            continue
        x, y = load(a[k]), load(b[k])
        if log_only and isinstance(x, dict) and isinstance(y, dict):
            x, y = x.get("log"), y.get("log")
        d = first_difference(x, y)
        if d:
            print(f"{k}: differs at {d}")
            bad += 1
    print(f"{len(set(a) & set(b))} logs compared, {bad} differ or unpaired")
    sys.exit(1 if bad else 0)


if __name__ == "__main__":
    main()
