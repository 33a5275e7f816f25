"""One experiment of the paper's protocol: a subject (Table 1), a condition, a repeat -> a bag.

    python scripts/experiment.py --subject A --condition forward_bump --repeat 1 [--out
    runs/protocol]
                                 [--duration S] [--storage mcap|sqlite3] [--single-process]
                                 [--engine graph|batch]

The condition is config/scenarios/<condition>.yaml over config/scenarios/common.yaml over
config/graph.yaml. The repeat's seed (stable: crc32 of subject/condition/repeat) sets the sensor
noise and the rider's variability (common.yaml). The run goes to
<out>/<subject>_<condition>_r<repeat>/
with the bag in bag/, and the index entry (subject, condition, seed, parameters, outcome) is
printed as the last line (JSON) and written to entry.json.
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import functools
import json
import math
import os
import signal
import subprocess
import sys
import time
import zlib

import numpy as np
import yaml

from dicycle_common.atomic import write_json_atomic

from .paths import ROOT, RUNS, SCENARIOS

CONDITIONS = ("forward_flat", "backward_flat", "forward_bump", "backward_bump", "rapid_stop")
RIDERS = ("braced", "postural")  # config/scenarios/riders/<rider>.yaml
RIDER = "braced"  # the protocol's rider (docs/parameters.md, "The braced rider")
SUBJECTS = tuple("ABCDEFG")


def load_yaml(path):
    """The file's YAML (a fresh copy; parsed once per file version, as a protocol worker reads the
    same scenario and package files for every run)."""
    st = os.stat(path)
    return copy.deepcopy(_parsed(os.path.abspath(path), st.st_mtime_ns, st.st_size))


@functools.lru_cache(maxsize=64)
def _parsed(path, mtime_ns, size):
    with open(path, encoding="utf-8") as fh:
        return yaml.safe_load(fh) or {}


def seed_of(subject: str, condition: str, repeat: int) -> int:
    return zlib.crc32(f"{subject}/{condition}/{repeat}".encode()) % (2**31 - 1)


def plant_default(name: str) -> float:
    doc = load_yaml(os.path.join(ROOT, "src", "dicycle_plant", "config", "plant.yaml"))
    return float(next(iter(doc.values()))["ros__parameters"][name])


def overrides(
    subject: str, condition: str, repeat: int, base: dict | None = None, *, rider: str = RIDER
):
    """(seed, duration, {node: {name: value}}, variability draws) of one experiment: the
    condition's scenario over common.yaml, the rider's file (config/scenarios/riders/, its
    values and its own settings of this condition) over both; `base` ({node: {name: value}},
    e.g. calibrated values) goes over all, and the repeat's variability is drawn around the
    resulting value (the package default where none is set)."""
    if subject not in SUBJECTS:
        raise ValueError(f"subject must be one of {SUBJECTS}, got {subject!r}")
    if condition not in CONDITIONS:
        raise ValueError(f"condition must be one of {CONDITIONS}, got {condition!r}")
    if not 1 <= repeat <= 99:
        raise ValueError(f"repeat must be 1-99, got {repeat}")
    if rider not in RIDERS:
        raise ValueError(f"rider must be one of {RIDERS}, got {rider!r}")
    rider_doc = load_yaml(os.path.join(SCENARIOS, "riders", f"{rider}.yaml"))
    common = load_yaml(os.path.join(SCENARIOS, "common.yaml"))
    scen = load_yaml(os.path.join(SCENARIOS, f"{condition}.yaml"))
    seed = seed_of(subject, condition, repeat)
    rng = np.random.default_rng(seed)
    params = {}
    for src in (
        common,
        scen,
        rider_doc,
        rider_doc.get("conditions", {}).get(condition, {}),
        base or {},
    ):
        for node in ("plant", "controller", "estimator", "frame_imu", "rider_imu"):
            params.setdefault(node, {}).update(src.get(node, {}))
    params["plant"]["rider"] = subject
    draws = {}
    for name, spread in sorted(common.get("variability", {}).items()):
        centre = float(params["plant"].get(name, plant_default(name)))
        draws[name] = centre * (1.0 + rng.uniform(-spread, spread))
        params["plant"][name] = draws[name]
    return seed, float(scen.get("duration", 12.0)), params, draws, scen.get("description", "")


STOPPED_CODES = (-signal.SIGINT, -signal.SIGTERM, 128 + signal.SIGINT, 128 + signal.SIGTERM)


def interrupted_at_start(run_dir: str) -> bool:
    """Whether graph.py's output ends in a KeyboardInterrupt traceback: SIGINT came while the
    interpreter was still importing, before graph.py's own handler was in place."""
    try:
        with open(os.path.join(run_dir, "graph.out"), encoding="utf-8", errors="replace") as fh:
            lines = [line.strip() for line in fh if line.strip()]
    except OSError:
        return False
    return bool(lines) and lines[-1] == "KeyboardInterrupt"


def outcome(run_dir: str, code: int) -> dict:
    """The run's verdict (summary.json, docs/verdicts.md) and the figures of its state.csv;
    `completed` is true only for a run that ended balanced."""
    try:
        with open(os.path.join(run_dir, "summary.json"), encoding="utf-8") as fh:
            summary = json.load(fh)
    except (OSError, ValueError):  # graph.py ended before it wrote one
        if code in STOPPED_CODES or interrupted_at_start(
            run_dir
        ):  # Ctrl-C before graph.py's own handler
            summary = {
                "verdict": "stopped by signal",
                "verdict_line": "stopped by a signal before the run wrote a summary (exit code "
                f"{code})",
            }
        else:
            summary = {
                "verdict": "node died" if code else "unknown",
                "verdict_line": f"no summary (exit code {code})",
            }
    out = {
        "completed": code == 0 and summary.get("verdict") == "balanced",
        "exit_code": code,
        "verdict": summary.get("verdict"),
        "verdict_line": summary.get("verdict_line"),
        "fell": summary.get("verdict") == "fell",
    }
    path = os.path.join(run_dir, "state.csv")
    rows = []
    if os.path.exists(path):
        from dicycle_common.summary import read_state_csv

        rows = read_state_csv(path)
    if rows:
        out.update(
            {
                "peak_abs_pitch_deg": math.degrees(max(abs(r["pitch"]) for r in rows)),
                "pitch_range_deg": math.degrees(
                    max(r["pitch"] for r in rows) - min(r["pitch"] for r in rows)
                ),
                "peak_speed_m_s": max(abs(r["x_dot"]) for r in rows),
                "final_speed_m_s": rows[-1]["x_dot"],
                "distance_m": rows[-1]["x"] - rows[0]["x"],
                "samples": len(rows),
            }
        )
    return out


def graph_argv(subject, condition, repeat, duration=None, base=None, *, rider=RIDER):
    """(graph.py arguments of the experiment's parameters, seed, duration [s], params, draws,
    description): what every engine runs for it."""
    seed, scen_duration, params, draws, description = overrides(
        subject, condition, repeat, base, rider=rider
    )
    duration = scen_duration if duration is None else duration
    argv = ["--duration", str(duration), "--seed", str(seed % 100000)]
    for node, values in params.items():
        for name, value in values.items():
            argv += [
                "-p",
                f"{node}.{name}:={json.dumps(value) if isinstance(value, str) else value}",
            ]
    return argv, seed, duration, params, draws, description


def graph_document(subject, condition, repeat, duration=None, base=None, *, rider=RIDER):
    """(the effective-parameters document graph.py builds for the experiment, seed): a batch
    engine's input without bag or CSV (the sweep's)."""
    from . import graph

    argv, seed, *_ = graph_argv(subject, condition, repeat, duration, base, rider=rider)
    return graph.document(argv), seed


def run(
    subject,
    condition,
    repeat,
    out,
    duration=None,
    storage="mcap",
    single_process=False,
    env=None,
    base=None,
    engine="graph",
    in_process=False,
    rider=RIDER,
) -> dict:
    """Run one experiment through the launcher (dicycle_launch.graph); in_process (the batch
    engine, or the graph in
    one process) calls it in this process instead of a new interpreter: the protocol's warm
    workers reuse theirs across runs. The multi-process graph always starts its node processes."""
    argv, seed, duration, params, draws, description = graph_argv(
        subject, condition, repeat, duration, base, rider=rider
    )
    run_dir = os.path.join(out, f"{subject}_{condition}_r{repeat}")
    bag = os.path.join(run_dir, "bag")
    if os.path.exists(bag):
        raise FileExistsError(f"{bag} exists: remove it or choose another --out")
    meta = {
        "scenario": condition,
        "description": description,
        "subject": subject,
        "repeat": repeat,
        "seed": seed,
        "rider": rider,
        "rider_variability": draws,
    }
    cmd = [
        sys.executable,
        "-m",
        "dicycle_launch.graph",
        "--run-dir",
        run_dir,
        "--state-csv",
        "--record",
        bag,
        "--storage",
        storage,
        "--metadata",
        json.dumps(meta),
    ] + argv
    if engine == "batch":
        cmd += ["--engine", "batch"]
    elif single_process:
        cmd.append("--single-process")
    start = time.monotonic()
    os.makedirs(run_dir, exist_ok=True)
    with open(os.path.join(run_dir, "graph.out"), "w", encoding="utf-8") as log:
        if in_process and (engine == "batch" or single_process):
            from . import graph

            with contextlib.redirect_stdout(log), contextlib.redirect_stderr(log):
                code = graph.main(cmd[3:])
        else:
            code = subprocess.call(cmd, stdout=log, stderr=subprocess.STDOUT, env=env)
    entry = {
        "subject": subject,
        "condition": condition,
        "repeat": repeat,
        "seed": seed,
        "rider": rider,
        "duration_s": duration,
        "bag": os.path.relpath(bag, out),
        "storage": storage,
        "parameters": params,
        "rider_variability": draws,
        "engine": engine,
        "wall_time_s": time.monotonic() - start,
        "outcome": outcome(run_dir, code),
    }
    write_json_atomic(os.path.join(run_dir, "entry.json"), entry)
    return entry


def add_rider_argument(parser) -> None:
    """--rider, as the experiment, the protocol and the calibration take it."""
    parser.add_argument(
        "--rider",
        choices=RIDERS,
        default=RIDER,
        help="braced (default: the equilibrium-point rider of the paper's calibration) or "
        "postural (the earlier protocol's rider, its runs unchanged); config/scenarios/riders/",
    )


def add_engine_argument(parser) -> None:
    """--engine, as the experiment and the protocol take it."""
    parser.add_argument(
        "--engine",
        choices=("graph", "batch"),
        default="graph",
        help="graph (default, the reference) or batch "
        "(the same cores in one process, bit for bit)",
    )


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--subject", required=True, choices=SUBJECTS)
    parser.add_argument("--condition", required=True, choices=CONDITIONS)
    parser.add_argument("--repeat", type=int, default=1)
    parser.add_argument("--out", default=os.path.join(RUNS, "experiments"))
    parser.add_argument("--duration", type=float)
    parser.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap")
    parser.add_argument("--single-process", action="store_true")
    add_engine_argument(parser)
    add_rider_argument(parser)
    args = parser.parse_args(argv)
    try:
        entry = run(
            args.subject,
            args.condition,
            args.repeat,
            args.out,
            args.duration,
            args.storage,
            args.single_process,
            engine=args.engine,
            rider=args.rider,
        )
    except FileExistsError as err:
        print(f"experiment: {err}", file=sys.stderr)
        return 2
    print(json.dumps(entry))
    return (
        entry["outcome"]["exit_code"]
        if not entry["outcome"]["completed"] and entry["outcome"]["exit_code"]
        else (0 if entry["outcome"]["completed"] else 1)
    )


if __name__ == "__main__":
    sys.exit(main())
