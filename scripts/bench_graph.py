"""Graph benchmark: the transport's limit on this machine beside the real closed loop.

(a) a bare ring of 4 echo processes over DDS passing one PlantState token around (4 hops, the
    same QoS as the graph): round trips per second = the fastest a 4-hop lockstep loop can go;
(b) the real closed loop plant -> frame IMU -> estimator -> controller -> plant in lockstep
    at the default control rate (plus the rider IMU): the plant's steady rate after period 1
    (whose wall time holds every node's start-up) and the real-time factor since t = 0;
Both with the graph's LeanExecutor and with rclpy's SingleThreadedExecutor, each against a ring
on the same executor.
(c) the closed loop in realtime: the plant's state-publish -> torque-arrival latency for the
    same stamp (the IMU samples the state the moment it arrives), median and p99.

Prints both loop rates, their ratio and the real-time factor. Not a test: numbers depend on load.
"""
from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
RING = 4


def echo(index: int, seconds: float) -> int:
    import rclpy
    from dicycle_msgs.msg import PlantState
    from dicycle_plant.executors import make_executor
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    rclpy.init()
    node = Node(f"ring_{index}")
    qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
    pub = node.create_publisher(PlantState, f"ring/hop_{(index + 1) % RING}", qos)
    laps = {"n": 0, "seq": 0, "first": None}

    def on_token(msg):
        if index != 0:
            pub.publish(msg)
            return
        if msg.step != laps["seq"]:
            return                       # an older probe still circling
        now = time.monotonic()
        laps["first"] = laps["first"] or now
        laps["n"] += 1
        laps["seq"] += 1
        msg.step = laps["seq"]
        pub.publish(msg)

    node.create_subscription(PlantState, f"ring/hop_{index}", on_token, qos)
    executor = make_executor()
    executor.add_node(node)
    if index == 0:
        last_probe = 0.0
        deadline = time.monotonic() + 60.0
        while laps["first"] is None and time.monotonic() < deadline:      # until the ring is matched
            if time.monotonic() - last_probe > 0.5:
                laps["seq"] += 1
                pub.publish(PlantState(step=laps["seq"], model="ring"))
                last_probe = time.monotonic()
            executor.spin_once(timeout_sec=0.05)
        start, n0 = time.monotonic(), laps["n"]
        while time.monotonic() - start < seconds:
            executor.spin_once(timeout_sec=0.05)
        print(f"RING {(laps['n'] - n0) / (time.monotonic() - start):.1f}", flush=True)
    else:
        try:
            executor.spin()
        except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
            pass
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def ring_rate(seconds: float, executor: str) -> float:
    env = {**os.environ, "DICYCLE_EXECUTOR": executor}
    procs = [subprocess.Popen([sys.executable, __file__, "--echo", str(i), "--seconds", str(seconds)],
                              stdout=subprocess.PIPE, text=True, env=env) for i in range(RING)]
    out, _ = procs[0].communicate(timeout=seconds + 90)
    for p in procs[1:]:
        p.send_signal(2)
        p.wait(timeout=10)
    match = re.search(r"RING ([\d.]+)", out)
    if not match:
        raise RuntimeError(f"ring gave no rate: {out}")
    return float(match.group(1))


def graph_run(mode: str, duration: float, run_dir: str, executor: str) -> str:
    env = {**os.environ, "DICYCLE_EXECUTOR": executor}
    out = subprocess.run([sys.executable, os.path.join(HERE, "graph.py"), "--mode", mode, "--duration",
                          str(duration), "--run-dir", run_dir], capture_output=True, text=True, timeout=600,
                         env=env)
    if out.returncode != 0:
        raise RuntimeError(f"graph run failed: {out.stdout}{out.stderr}")
    with open(os.path.join(run_dir, "plant.log"), encoding="utf-8") as fh:
        return fh.read()


def lockstep(duration: float, run_dir: str, executor: str):
    """(steady periods/s, real-time factor since t = 0) of one lockstep run."""
    log = graph_run("lockstep", duration, run_dir, executor)
    rtf = re.search(r"real-time factor ([\d.]+)", log)
    rate = re.search(r"steady loop rate ([\d.]+) periods/s", log)
    if not (rtf and rate):
        raise RuntimeError(f"plant log without timing: {log}")
    return float(rate.group(1)), float(rtf.group(1))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--echo", type=int, help=argparse.SUPPRESS)
    parser.add_argument("--seconds", type=float, default=10.0, help="ring measuring time [s wall]")
    parser.add_argument("--duration", type=float, default=20.0, help="closed-loop simulated time [s]")
    args = parser.parse_args()
    if args.echo is not None:
        return echo(args.echo, args.seconds)

    rows = {}
    with tempfile.TemporaryDirectory() as tmp:
        for executor in ("lean", "single"):
            ring = ring_rate(args.seconds, executor)
            loop, rtf = lockstep(args.duration, os.path.join(tmp, f"lockstep-{executor}"), executor)
            rows[executor] = (ring, loop, rtf)
        rt_log = graph_run("realtime", min(args.duration, 10.0), os.path.join(tmp, "realtime"), "lean")
        lat = re.search(r"latency over (\d+) periods: median ([\d.]+) ms, p99 ([\d.]+) ms", rt_log)
    print(f"{'executor':<34} {'bare ring of 4 [trips/s]':>25} {'closed loop [periods/s]':>24} "
          f"{'ratio':>6} {'real-time factor':>17}")
    for executor, (ring, loop, rtf) in rows.items():
        name = {"lean": "LeanExecutor (the graph's)", "single": "rclpy SingleThreadedExecutor"}[executor]
        print(f"{name:<34} {ring:>25.1f} {loop:>24.1f} {loop / ring:>6.3f} {rtf:>17.2f}")
    print("goal: ratio >= 0.8 (closed loop: plant -> frame IMU -> estimator -> controller -> plant in "
          "lockstep at 100 Hz, steady rate after period 1; real-time factor since t = 0)")
    if lat:
        print(f"realtime state -> torque latency (LeanExecutor): median {float(lat.group(2)):.3f} ms, "
              f"p99 {float(lat.group(3)):.3f} ms over {lat.group(1)} periods (goal p99 <= 2 ms)")
    else:
        print("realtime latency: not found in the plant log")
    return 0


if __name__ == "__main__":
    sys.exit(main())
