#!/usr/bin/env python3
"""Sorts the failed trials of a `gpomcp experiment` folder by what their episode shows.

Usage: scripts/failure_census.py DIR [--bin PATH] [--scenes a,b,...] [--planner gpomcp_m] [--keep FOLDER]

Each failed trial of DIR/trials.jsonl (its planner `gpomcp_m`, the only one
`gpomcp eval episode` replays) is replayed with
`gpomcp eval episode --scene SCENE --seed SEED --as-run --sims SIMS` (with
`--oracle` for an oracle trial). The replay prints, per step, the reports
beside the true objects they belong to, so each failure falls in one of:

- `wrong declare`: the episode declared an object that is not the target;
- `never reported`: no report of the target in the whole episode (a time-out);
- `reported, not declared`: the target was reported, and the episode timed out
  without declaring it (the highest score it got is printed).

A replay that ends otherwise than its trial (steps or declare) is flagged:
the replay must play the trial's episode for the census to mean anything.
`eval episode` plans with the defaults of the perception it is given, so a
folder run with other planner flags (`--target-weights`, `--rollout`, ...)
replays as other episodes and every row says so.
Prints a table per cause and a line per failure; `--keep` keeps each replay's
text. Scene targets are read from the scene files (`scenarios/NAME.toml` for
a built-in name, or the path the trial names).
"""
import json
import os
import re
import subprocess
import tempfile
import sys
import tomllib

STEP = re.compile(r"^ *(\d+) (move|declare|remove)\S*")
REPORT = re.compile(r'"#(\d+)=([^@"]+)@[0-9.]+ s([0-9.]+) m[0-9.]+ c[01]+"')
END = re.compile(r"^success (\w+) steps (\d+) declared (\S+)")


def target_name(scene, root):
    path = scene if scene.endswith(".toml") else os.path.join(root, "scenarios", scene + ".toml")
    with open(path, "rb") as f:
        d = tomllib.load(f)
    for o in d.get("objects", []):
        if o.get("target"):
            return o["name"]
    raise SystemExit(f"{path}: no object is the target")


def replay(binary, trial):
    cmd = [binary, "eval", "episode", "--scene", trial["scenario"], "--seed", str(trial["seed"]),
           "--as-run", "--sims", str(trial["sims"] or 2000)]
    if trial.get("perception") == "oracle":
        cmd.append("--oracle")
    # A folder of its own: one under reports/eval may be cleaned away mid-run.
    with tempfile.TemporaryDirectory(prefix="census-") as folder:
        out = subprocess.run(cmd + ["--out", folder], capture_output=True, text=True, check=False)
    if out.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)}: exit {out.returncode}\n{out.stderr}")
    return out.stdout


def classify(text, target):
    """(cause, highest target score, replay steps, replay declare)."""
    best = None
    steps, declared = None, None
    for line in text.splitlines():
        if STEP.match(line):
            for m in REPORT.finditer(line):
                if m.group(2) == target:
                    s = float(m.group(3))
                    best = s if best is None else max(best, s)
        e = END.match(line)
        if e:
            steps, declared = int(e.group(2)), e.group(3)
    if declared not in (None, "None"):
        cause = "wrong declare"
    elif best is None:
        cause = "never reported"
    else:
        cause = "reported, not declared"
    return cause, best, steps, declared


def main(argv):
    args = {"--bin": "target/release/gpomcp", "--planner": "gpomcp_m"}
    rest = []
    it = iter(argv)
    for a in it:
        if a in ("--bin", "--scenes", "--planner", "--keep"):
            args[a] = next(it, None)
        else:
            rest.append(a)
    if len(rest) != 1:
        raise SystemExit(__doc__)
    folder = rest[0]
    scenes = set(args["--scenes"].split(",")) if args.get("--scenes") else None
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    failures = []
    with open(os.path.join(folder, "trials.jsonl"), "rb") as f:
        for line in f:
            try:
                t = json.loads(line)
            except ValueError:
                continue  # a line cut short by an interrupted run
            if t.get("planner") != args["--planner"] or t.get("success") or t.get("error"):
                continue
            if scenes and t["scene"] not in scenes:
                continue
            failures.append(t)
    failures.sort(key=lambda t: (t["scene"], t["trial"]))
    rows, by_cause = [], {}
    for t in failures:
        text = replay(args["--bin"], t)
        if args.get("--keep"):
            os.makedirs(args["--keep"], exist_ok=True)
            with open(os.path.join(args["--keep"], f"{t['scene']}_{t['trial']}.txt"), "w") as out:
                out.write(text)
        cause, best, steps, declared = classify(text, target_name(t["scenario"], root))
        same = steps == t["steps"] and str(declared) in (str(t["declared"]), f"Some({t['declared']})")
        by_cause.setdefault(cause, {}).setdefault(t["scene"], 0)
        by_cause[cause][t["scene"]] += 1
        rows.append((t, cause, best, same))
        print(f"{t['scene']} trial {t['trial']} (--seed {t['seed']}): {cause}"
              + (f", target best {best:.2f}" if best is not None else "")
              + ("" if same else f"  [replay differs: {steps} steps, declared {declared}]"),
              file=sys.stderr, flush=True)
    print(f"{len(failures)} failures of `{args['--planner']}` in {folder}\n")
    print("| cause | episodes | scenes |\n|---|---|---|")
    for cause in ("never reported", "reported, not declared", "wrong declare"):
        per = by_cause.get(cause, {})
        listed = ", ".join(f"{s} {n}" for s, n in sorted(per.items()))
        print(f"| {cause} | {sum(per.values())} | {listed} |")
    differ = [t for t, _, _, same in rows if not same]
    if differ:
        print(f"\n{len(differ)} replays ended otherwise than their trials: "
              + ", ".join(f"{t['scene']} {t['trial']}" for t in differ))


if __name__ == "__main__":
    main(sys.argv[1:])
