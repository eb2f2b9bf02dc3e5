#!/usr/bin/env python3
"""Episodes over ROS against the simulated Fetch versus the same scene and
seed in process, trial by trial; and the bridge's overhead per frame.
The figures of docs/results.md's ROS section come from this script.

    scripts/ros_compare.py --bin target/release/gpomcp --scenes hidden_1,hidden_2 \\
        --trials 20 [--sims 2000] [--out reports/ros-compare]

Starts its own rosmaster on 127.0.0.1 on a free port (stopped at the end),
one `gpomcp sim-ros --time-scale 0` per trial, then `gpomcp run --robot ros
--robot-profile sim` and `gpomcp run` in process with the same flags.
Prints one line per trial and a summary; writes OUT/compare.jsonl.
"""
import argparse
import json
import os
import socket
import subprocess
import sys
import time


def free_port():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    p = s.getsockname()[1]
    s.close()
    return p


def episode(d):
    with open(os.path.join(d, "episode.json")) as f:
        return json.load(f).get("log") or {}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", default="target/release/gpomcp")
    ap.add_argument("--scenes", default="hidden_1,hidden_2,hidden_3,hidden_4")
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--sims", default="2000")
    ap.add_argument("--out", default="reports/ros-compare")
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    port = free_port()
    uri = f"http://127.0.0.1:{port}"
    env = dict(os.environ, ROS_MASTER_URI=uri, ROS_IP="127.0.0.1",
               ROS_HOME=os.path.abspath(a.out), ROS_LOG_DIR=os.path.abspath(os.path.join(a.out, "log")))
    master = subprocess.Popen(["rosmaster", "--core", "-p", str(port)], env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    rows = []
    try:
        t0 = time.time()
        while True:
            try:
                socket.create_connection(("127.0.0.1", port), 1).close()
                break
            except OSError:
                if time.time() - t0 > 20:
                    sys.exit("rosmaster did not start")
                time.sleep(0.1)
        flags = ["--perception", "pointcloud", "--sims", a.sims, "--no-pictures", "--quiet"]
        out = open(os.path.join(a.out, "compare.jsonl"), "a")
        for scene in a.scenes.split(","):
            for seed in range(a.first_seed, a.first_seed + a.trials):
                sim = subprocess.Popen([a.bin, "sim-ros", "--scenario", scene, "--seed", str(seed),
                                        "--master-uri", uri, "--time-scale", "0"], env=env,
                                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                try:
                    d_ros = os.path.join(a.out, f"{scene}-{seed}-ros")
                    t = time.time()
                    r = subprocess.run([a.bin, "run", "--robot", "ros", "--robot-profile", "sim",
                                        "--master-uri", uri, "--scenario", scene, "--seed", str(seed),
                                        "--report", d_ros] + flags, env=env, capture_output=True, text=True)
                    t_ros = time.time() - t
                finally:
                    sim.kill()
                    sim.wait()
                timing = None
                for line in r.stdout.splitlines():
                    if line.startswith("bridge-timing-json: "):
                        timing = json.loads(line.split(": ", 1)[1])
                d_sim = os.path.join(a.out, f"{scene}-{seed}-sim")
                t = time.time()
                subprocess.run([a.bin, "run", "--scenario", scene, "--seed", str(seed), "--report", d_sim] + flags,
                               capture_output=True, text=True)
                t_sim = time.time() - t
                e_ros, e_sim = episode(d_ros), episode(d_sim)
                acts = lambda e: [s["action"] for s in e.get("steps", [])]
                row = {
                    "scene": scene, "seed": seed,
                    "ros_success": e_ros.get("success"), "sim_success": e_sim.get("success"),
                    "ros_steps": e_ros.get("n_steps"), "sim_steps": e_sim.get("n_steps"),
                    "ros_return": e_ros.get("discounted_return"), "sim_return": e_sim.get("discounted_return"),
                    "same_actions": acts(e_ros) == acts(e_sim), "ros_error": e_ros.get("error"),
                    "ros_exit": r.returncode, "ros_wall_s": round(t_ros, 2), "sim_wall_s": round(t_sim, 2),
                    "timing": timing,
                }
                rows.append(row)
                out.write(json.dumps(row) + "\n")
                out.flush()
                print(f"{scene} seed {seed}: ros {row['ros_success']} {row['ros_steps']} steps | "
                      f"in process {row['sim_success']} {row['sim_steps']} steps | same actions {row['same_actions']}"
                      f" | overhead {timing and timing['overhead_ms_mean']:.2f} ms/frame"
                      if timing else f"{scene} seed {seed}: ros run failed: {r.stderr.strip()[-300:]}", flush=True)
    finally:
        master.kill()
        master.wait()
    print("\nscene | trials | success over ROS | success in process | identical episodes | bridge overhead ms/frame (mean of means, max)")
    for scene in a.scenes.split(","):
        rs = [r for r in rows if r["scene"] == scene]
        if not rs:
            continue
        ov = [r["timing"]["overhead_ms_mean"] for r in rs if r["timing"]]
        mx = [r["timing"]["overhead_ms_max"] for r in rs if r["timing"]]
        print(f"{scene} | {len(rs)} | {sum(bool(r['ros_success']) for r in rs)} | "
              f"{sum(bool(r['sim_success']) for r in rs)} | {sum(r['same_actions'] for r in rs)} | "
              f"{(sum(ov) / len(ov)) if ov else float('nan'):.2f}, {max(mx) if mx else float('nan'):.2f}")


if __name__ == "__main__":
    main()
