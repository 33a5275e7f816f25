#!/usr/bin/env python3
"""Realtime benchmark (issue 15, point 3): does the 100 Hz loop keep its deadlines?

Runs the default graph in realtime for --duration s (60 by default) four times: idle and under
two busy loops (one `while True: pass` process per core), each without and with
--realtime-priority (SCHED_FIFO 50 and locked memory for plant, frame IMU, estimator and
controller). For each it prints the plant's deadline account: periods on their own torque, late
(the torque came after its tick) and missed (none came), and the on-time latency state publish ->
torque arrival, median / p99 / max. Goals: 0 periods without their own torque idle; <= 0.5 %
with two busy loops and the priority option; p99 <= 3 ms idle. Not a test: the machine is shared.
"""
from __future__ import annotations

import workspace_env  # noqa: F401,I001  (runs this script in the workspace's environment)

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
BUSY = "while True:\n    pass\n"


def realtime_run(run_dir: str, duration: float, priority: bool) -> dict:
    cmd = [sys.executable, os.path.join(HERE, "graph.py"), "--mode", "realtime", "--duration", str(duration),
           "--run-dir", run_dir] + (["--realtime-priority"] if priority else [])
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=duration * 3 + 120)
    with open(os.path.join(run_dir, "summary.json"), encoding="utf-8") as fh:
        summary = json.load(fh)
    plant = summary.get("plant") or {}
    said = [ln for ln in out.stdout.splitlines() if "realtime priority:" in ln]
    return {"verdict": summary.get("verdict"), "deadlines": plant.get("deadlines"), "priority_said": said}


def row(label: str, r: dict) -> str:
    d = r["deadlines"]
    if not d:
        return f"{label:<34} no deadline account (verdict {r['verdict']})"
    without = d["periods"] - d["on_time"]
    lat = d["latency"]
    figures = (f"median {lat['median_ms']:.2f}  p99 {lat['p99_ms']:.2f}  max {lat['max_ms']:.2f} ms"
               if lat["median_ms"] is not None else "none on time")
    return (f"{label:<34} {d['on_time']:>5} of {d['periods']:>5} on own torque, {d['late']:>4} late, "
            f"{d['missed']:>4} missed ({100.0 * without / d['periods']:.2f} % without); latency {figures}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--duration", type=float, default=60.0, help="simulated (= wall) time of each run [s]")
    args = ap.parse_args()
    results = {}
    started, runs = time.monotonic(), 4
    with tempfile.TemporaryDirectory() as tmp:
        for load in ("idle", "two busy loops"):
            hogs = [subprocess.Popen([sys.executable, "-c", BUSY]) for _ in range(2)] if load != "idle" else []
            try:
                for priority in (False, True):
                    label = f"{load}, {'SCHED_FIFO 50 + mlock' if priority else 'normal priority'}"
                    done = len(results)
                    eta = ((time.monotonic() - started) / done * (runs - done)) if done else runs * (args.duration + 5)
                    print(f"run {done + 1} of {runs}: {label} ({args.duration:g} s; all done in about {eta:.0f} s)",
                          file=sys.stderr, flush=True)
                    run_dir = os.path.join(tmp, label.replace(" ", "_").replace(",", "").replace("+", ""))
                    results[label] = realtime_run(run_dir, args.duration, priority)
                    print(row(label, results[label]), flush=True)
                    for line in results[label]["priority_said"][:1]:
                        print(f"{'':<34} {line}", flush=True)
            finally:
                for h in hogs:
                    h.kill()
                    h.wait()
    idle = results["idle, normal priority"]["deadlines"]
    loaded = results["two busy loops, SCHED_FIFO 50 + mlock"]["deadlines"]
    if idle and loaded:
        idle_without = idle["periods"] - idle["on_time"]
        loaded_share = 100.0 * (loaded["periods"] - loaded["on_time"]) / loaded["periods"]
        p99 = idle["latency"]["p99_ms"]
        print(f"goals: idle 0 periods without their own torque: {idle_without} "
              f"({'met' if idle_without == 0 else 'not met'}); two busy loops with priority <= 0.5 %: "
              f"{loaded_share:.2f} % ({'met' if loaded_share <= 0.5 else 'not met'}); idle p99 <= 3 ms: "
              f"{p99:.2f} ms ({'met' if p99 is not None and p99 <= 3.0 else 'not met'})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
