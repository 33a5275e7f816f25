"""Calibrate the protocol to the paper: fit the controller gains and the rider's postural
parameters (within Peterka 2002's ranges) so that the swing mode of every subject's loop lies in
the paper's measured 1.076-1.174 Hz, then check the fit on the node graph's protocol.

    python scripts/calibrate.py --fit                 # the fit (linear loop, in-process): prints
                                                      # the gains, per-subject residuals, sensitivities
    python scripts/calibrate.py --ground-truth --k1 ... [--subjects AG]   # in-process, true pitch
    python scripts/calibrate.py --check [--subjects AG] [--conditions forward_bump,rapid_stop]
                                        [--repeats 1] [--k1 A/rad --k3 A·s/rad ...]
                                      # the protocol at the calibrated scenario defaults through
                                      # the node graph, analysed: simulated vs paper per cell

The fit's inner loop is dicycle_analysis.closed_loop: the plant's linearisation with the
postural rider (its delay as a Pade approximant), k4 = 0 as in the paper's law. It predicts the
protocol's simulated bump swing within 3 % (docs/parameters.md). The rapid stop is not a
small-signal swing (the rider leans back hard for a second, then brakes by leaning), so the fit
cannot aim at it; --check measures it.

Ranges (docs/parameters.md, "Calibration"): controller k1 in [200, 1500] A/rad, k3 in
[5, 80] A·s/rad (torque_constant 2 N·m/A); the rider's K / (m g l) in [1.2, 1.5], B / (m g l) in
[0.3, 0.4] s and the delay in [0.1, 0.2] s (Peterka 2002's fits of quiet stance).
"""
from __future__ import annotations

import argparse
import itertools
import json
import os
import sys
import tempfile
import time

import numpy as np
import yaml

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "scripts"))
import experiment  # noqa: E402

BAND = (1.076, 1.174)           # paper 3.4.1, speed bump [Hz]
STOP = 0.881                    # paper 3.4.1, rapid stop [Hz]
MIN_ZETA = 0.10                 # the fitted loop must keep at least this damping in every subject
CONTROLLER = {"k1": (200.0, 1500.0), "k3": (5.0, 80.0)}
RIDER = {"rider_stiffness_ratio": (1.2, 1.5), "rider_damping_ratio": (0.3, 0.4), "rider_delay": (0.1, 0.2)}
FIT_NAMES = tuple(CONTROLLER) + tuple(RIDER)


def scenario_plant(subject: str) -> dict:
    """The protocol's plant parameters of a subject without the repeat's variability."""
    common = experiment.load_yaml(os.path.join(experiment.SCENARIOS, "common.yaml"))
    return {**(common.get("plant") or {}), "rider": subject}


def swing(values: dict, subject: str):
    """(damped frequency [Hz], damping ratio, stable) of the subject's loop at these values."""
    from dicycle_analysis.closed_loop import loop_margins
    plant = {**scenario_plant(subject), **{k: values[k] for k in RIDER}}
    m = loop_margins(plant, {"k1": values["k1"], "k3": values["k3"], "k4": 0.0}, with_frf=False)
    if m.swing is None:
        return float("nan"), float("nan"), False
    return m.swing.damped_frequency, m.swing.damping_ratio, m.stable


def cost(values: dict, subjects: str) -> float:
    """Distance of every subject's swing outside the band, plus missing damping, plus a small
    pull to the band's middle; infinite for an unstable loop."""
    total = 0.0
    mid = 0.5 * (BAND[0] + BAND[1])
    for s in subjects:
        f, zeta, stable = swing(values, s)
        if not stable or not np.isfinite(f):
            return float("inf")
        total += max(0.0, BAND[0] - f, f - BAND[1]) * 10.0 + max(0.0, MIN_ZETA - zeta) * 5.0 + 0.1 * abs(f - mid)
    return total


def fit(subjects: str) -> dict:
    """Grid over the ranges, then a local refinement around the best point."""
    grids = {"k1": np.arange(300.0, 1501.0, 200.0), "k3": np.arange(10.0, 81.0, 20.0),
             "rider_stiffness_ratio": np.linspace(1.2, 1.5, 2), "rider_damping_ratio": np.linspace(0.3, 0.4, 3),
             "rider_delay": np.linspace(0.1, 0.2, 3)}
    best, best_cost = None, float("inf")
    for combo in itertools.product(*grids.values()):
        values = dict(zip(grids, (float(v) for v in combo)))
        c = cost(values, "AG")                       # the extremes of Table 1 first: cheap screen
        if c < best_cost * 3 + 1.0:
            c = cost(values, subjects)
            if c < best_cost:
                best, best_cost = values, c
    step = {"k1": 50.0, "k3": 5.0, "rider_stiffness_ratio": 0.05, "rider_damping_ratio": 0.025, "rider_delay": 0.0125}
    bounds = {**CONTROLLER, **RIDER}
    for _ in range(6):                               # coordinate descent, halving the steps
        improved = True
        while improved:
            improved = False
            for name in FIT_NAMES:
                for sign in (-1.0, 1.0):
                    trial = dict(best)
                    trial[name] = float(np.clip(best[name] + sign * step[name], *bounds[name]))
                    c = cost(trial, subjects)
                    if c < best_cost - 1e-9:
                        best, best_cost, improved = trial, c, True
        step = {k: v / 2 for k, v in step.items()}
    return {"values": best, "cost": best_cost}


def sensitivities(values: dict, subjects: str) -> dict:
    """d f / d p per subject and fitted parameter, by central differences of the linear loop [Hz per unit]."""
    out = {}
    for s in subjects:
        row = {}
        for name in FIT_NAMES:
            h = 1e-3 * max(1.0, abs(values[name]))
            up, down = dict(values), dict(values)
            up[name] += h
            down[name] -= h
            row[name] = (swing(up, s)[0] - swing(down, s)[0]) / (2 * h)
        out[s] = row
    return out


def print_fit(result: dict, subjects: str) -> None:
    v = result["values"]
    print("fitted (linear loop, k4 = 0, torque_constant 2 N·m/A):")
    print(f"  controller k1 = {v['k1']:.1f} A/rad, k3 = {v['k3']:.2f} A·s/rad "
          f"(k1' = {2 * v['k1']:.0f} N·m/rad, k3' = {2 * v['k3']:.1f} N·m·s/rad); k4 not needed (0)")
    print(f"  rider K/(m g l) = {v['rider_stiffness_ratio']:.3f}, B/(m g l) = {v['rider_damping_ratio']:.3f} s, "
          f"delay = {v['rider_delay']:.4f} s")
    print("subject | swing mode damped [Hz] | zeta | residual to the band [Hz] | " +
          " | ".join(f"df/d{n}" for n in FIT_NAMES))
    sens = sensitivities(v, subjects)
    for s in subjects:
        f, zeta, stable = swing(v, s)
        residual = max(0.0, BAND[0] - f, f - BAND[1])
        print(f"{s} | {f:.3f} | {zeta:.3f} | {residual:.3f} | " + " | ".join(f"{sens[s][n]:.3g}" for n in FIT_NAMES))


def check(values: dict, subjects: str, conditions, repeats: int, out: str) -> int:
    """The protocol at `values` through the node graph, analysed; the table simulated vs paper."""
    from dicycle_analysis.report import analyse_protocol
    base = {"controller": {k: values[k] for k in CONTROLLER}, "plant": {k: values[k] for k in RIDER}}
    start = time.monotonic()
    entries = []
    for s in subjects:
        for c in conditions:
            for r in range(1, repeats + 1):
                entries.append(experiment.run(s, c, r, out, single_process=True, base=base))
    with open(os.path.join(out, "index.jsonl"), "w", encoding="utf-8") as fh:
        fh.writelines(json.dumps(e) + "\n" for e in entries)
    report = analyse_protocol(out, out + "-report", figures=False)
    wall = time.monotonic() - start
    print(f"protocol at the given values: {len(entries)} runs through the node graph in {wall:.0f} s wall")
    print("condition | subject | simulated [Hz] mean ± sd (n/runs, balanced) | paper [Hz] | inside")
    bad = 0
    falls = sum(e["outcome"].get("verdict") != "balanced" for e in entries)
    for cond, row in report["swing_cells"].items():
        for subj, cell in row.items():
            lo, hi = (BAND if "bump" in cond else (STOP * 0.9, STOP * 1.1) if cond == "rapid_stop" else (None, None))
            f = cell["mean_hz"]
            inside = "-" if lo is None else ("yes" if f is not None and lo <= f <= hi else "NO")
            bad += inside == "NO"
            sd = f" ± {cell['sd_hz']:.3f}" if cell["sd_hz"] is not None else ""
            paper = "-" if lo is None else (f"{BAND[0]}-{BAND[1]}" if "bump" in cond else f"{STOP} ± 10 %")
            print(f"{cond} | {subj} | {'no clear swing' if f is None else format(f, '.3f')}{sd} "
                  f"({cell['n']}/{cell['runs']}, {cell['balanced']} bal.) | {paper} | {inside}")
    print(f"goal (every cell inside the paper's band, rapid stop +-10 %, 0 falls): "
          f"{'met' if not bad and not falls else f'NOT met: {bad} cells outside, {falls} runs not balanced'}")
    return 0


def ground_truth(values: dict, subjects: str, conditions, repeats: int) -> None:
    """The scenarios in-process on the pure cores, the law on the true pitch (no estimator, no
    graph), with and without the repeat's variability: where a gap between the linear fit and
    the graph's protocol comes from."""
    from dicycle_analysis.spectrum import swing_frequency
    from dicycle_plant.config import PARAMETERS, PlantConfig
    from dicycle_plant.defaults import package_defaults
    from dicycle_plant.loop import PlantLoop
    base = {"controller": {k: values[k] for k in CONTROLLER}, "plant": {k: values[k] for k in RIDER}}
    print("subject | condition | repeat | linear swing [Hz] | ground-truth loop, nominal rider [Hz] | "
          "with the repeat's variability [Hz]")
    for s in subjects:
        for c in conditions:
            for r in range(1, repeats + 1):
                _, duration, params, _, _ = experiment.overrides(s, c, r, base)
                freqs = []
                for plant in ({**params["plant"], **base["plant"]}, params["plant"]):
                    v = dict(package_defaults("dicycle_plant", "plant.yaml"), **plant)
                    v = {k: float(x) if PARAMETERS[k][0] is float else x for k, x in v.items()}
                    loop = PlantLoop(PlantConfig.from_values(v))
                    t, pitch = [], []
                    while loop.stamp_ns < duration * 1e9:
                        o = loop.sim.outputs()
                        t.append(loop.stamp_ns / 1e9)
                        pitch.append(o["pitch"])
                        tau = 2.0 * (values["k1"] * o["pitch"] + values["k3"] * o["pitch_rate"])
                        loop.step(max(-150.0, min(150.0, tau)))
                    freqs.append(swing_frequency(t, pitch, segment=10.0, bootstrap=0).frequency)
                print(f"{s} | {c} | {r} | {swing(values, s)[0]:.3f} | {freqs[0]:.3f} | {freqs[1]:.3f}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--fit", action="store_true")
    parser.add_argument("--check", action="store_true")
    parser.add_argument("--ground-truth", action="store_true",
                        help="the scenarios in-process with the law on the true pitch (where a gap comes from)")
    parser.add_argument("--subjects", default="ABCDEFG")
    parser.add_argument("--conditions", default=",".join(experiment.CONDITIONS))
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--out")
    for name in FIT_NAMES:
        parser.add_argument(f"--{name.replace('_', '-')}", dest=name, type=float)
    args = parser.parse_args(argv)
    if not (args.fit or args.check or args.ground_truth):
        parser.error("give --fit, --check and/or --ground-truth")
    values = {name: getattr(args, name) for name in FIT_NAMES}
    if args.fit:
        t0 = time.monotonic()
        result = fit(args.subjects)
        print(f"fit over {args.subjects} in {time.monotonic() - t0:.0f} s")
        print_fit(result, args.subjects)
        values = {k: (values[k] if values[k] is not None else v) for k, v in result["values"].items()}
    if args.ground_truth:
        if any(v is None for v in values.values()):
            parser.error("--ground-truth needs every fitted value (--k1 --k3 --rider-...) or --fit")
        ground_truth(values, args.subjects, [c for c in args.conditions.split(",") if c], args.repeats)
    if args.check:
        missing = [k for k, v in values.items() if v is None]
        if missing:
            common = experiment.load_yaml(os.path.join(experiment.SCENARIOS, "common.yaml"))
            for k in missing:
                node = "controller" if k in CONTROLLER else "plant"
                values[k] = float((common.get(node) or {}).get(k, experiment.plant_default(k) if node == "plant"
                                                                else yaml.safe_load(open(os.path.join(
                                                                    ROOT, "src", "dicycle_controller", "config",
                                                                    "controller.yaml")))["/**"]["ros__parameters"][k]))
        out = args.out or tempfile.mkdtemp(prefix="calibrate-")
        return check(values, args.subjects, [c for c in args.conditions.split(",") if c], args.repeats, out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
