"""Plant benchmark: physics steps/s per model in-process, and the lockstep node's real-time factor.

Baselines measured in the same run: a bare RK4 loop on a 2-state oscillator in Python (the
integrator's own overhead), each model's Python reference (model.py) beside its compiled kernel
(fast.py, the Simulator's default), and the in-process simulation of the same 20 s that the node
runs over DDS.
"""
import os
import subprocess
import sys
import time

import numpy as np

from dicycle_plant.model import FullModelParams, SimplifiedModelParams
from dicycle_plant.simulation import Simulator, initial_state, rk4_step
from dicycle_plant.terrain import make_terrain

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def steps_per_second(fn, steps):
    best = 0.0
    for _ in range(3):
        t0 = time.perf_counter()
        fn(steps)
        best = max(best, steps / (time.perf_counter() - t0))
    return best


def bare_rk4(steps):
    f = lambda t, x, u, p: np.array([x[1], -x[0]])  # noqa: E731
    x = np.array([1.0, 0.0])
    for k in range(steps):
        x = rk4_step(f, k * 1e-3, x, None, None, 1e-3)


def model_run(params, compiled=True):
    def run(steps):
        sim = Simulator(params, initial_state(params, pitch=0.0873, speed=1.0), compiled=compiled)
        for _ in range(steps // 10):
            sim.advance(10, (680.0 * sim.x[1] + 80.0 * sim.x[sim.n + 1], 0.0, 0.0))
    return run


def node_rtf(duration):
    env = dict(os.environ, ROS_DOMAIN_ID=str(60 + os.getpid() % 40))
    lib = os.path.join(ROOT, "install")
    driver = subprocess.Popen([f"{lib}/dicycle_controller/lib/dicycle_controller/scripted_torque"],
                              env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        out = subprocess.run([f"{lib}/dicycle_plant/lib/dicycle_plant/plant", "--ros-args",
                              "-p", f"duration:={duration}"], env=env, capture_output=True,
                             text=True, timeout=600)
    finally:
        driver.terminate()
        driver.wait(timeout=10)
    lines = [ln for ln in out.stderr.splitlines() + out.stdout.splitlines() if "[plant]" in ln]
    stamps = [float(ln.split("[")[2].split("]")[0]) for ln in lines[:1] + lines[-1:]]
    return duration / (stamps[1] - stamps[0])    # first log line (start) to "finished"


def main():
    steps = 20000
    base = steps_per_second(bare_rk4, steps)
    print(f"bare RK4 on a 2-state oscillator (baseline): {base:10.0f} steps/s")
    full = FullModelParams()
    cases = {
        "full, flat": full,
        "full, bump": FullModelParams(terrain=make_terrain("bump", bump_start=0.5, wheel_radius=0.2413)),
        "simplified, flat": SimplifiedModelParams.from_full(full),
    }
    rates = {}
    for name, params in cases.items():
        python = steps_per_second(model_run(params, compiled=False), steps // 4)
        rates[name] = steps_per_second(model_run(params), steps * 10)
        print(f"{name:18s}: compiled {rates[name]:10.0f} steps/s ({rates[name] / python:6.1f} x its Python "
              f"reference, {python:7.0f} steps/s; {rates[name] / base:6.2f} x bare RK4); "
              f"in-process real-time factor at 1 kHz {rates[name] / 1000:.1f}")
    duration = 20.0
    rtf = node_rtf(duration)
    inproc = rates["full, flat"] / 1000.0
    print(f"plant node, lockstep vs scripted_torque over DDS, {duration:g} s: real-time factor {rtf:.2f} "
          f"({rtf / inproc:.3f} x the in-process full model)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
