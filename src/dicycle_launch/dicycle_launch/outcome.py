"""How a run ended and what its folder says of it: the outcome and its exit code (one table,
dicycle_common.exit_codes), the nodes' reasons, the start-up timeline, the stop problems, the
run's label and summary. Free of rclpy."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from dataclasses import dataclass

from dicycle_common.exit_codes import EXIT_CODES

from .paths import ROOT


@dataclass
class Outcome:
    kind: str  # a key of EXIT_CODES
    line: str  # the verdict line
    plant: dict | None = None  # the plant's result_json, when it wrote one

    @property
    def exit_code(self) -> int:
        if self.plant is not None and self.kind not in (
            "node died",
            "node hung",
            "record incomplete",
            "bad parameters",
            "stopped by signal",
        ):
            return self.plant["exit_code"]
        return EXIT_CODES[self.kind]


def stopped_outcome(signum: int, plant: dict | None) -> Outcome:
    """A run that a signal ended; with the plant's account (plant.json), how far it got."""
    where = (
        f" at t = {plant['t_end_s']:.3f} s" if plant and plant.get("verdict") == "stopped" else ""
    )
    return Outcome("stopped by signal", f"stopped by signal {signum}{where}", plant)


def state_rows(run_dir) -> int:
    """Rows the plant has written to the run's state.csv so far (0 before it exists)."""
    try:
        with open(os.path.join(run_dir, "state.csv")) as fh:
            lines = sum(1 for _ in fh)
    except OSError:
        return 0
    from dicycle_common.summary import CSV_HEADER_LINES

    return max(lines - CSV_HEADER_LINES, 0)


def failure_reason(log_path: str) -> str:
    """The line of a node's log that says why it stopped: a 'bad parameter' or error line, else
    the last line (e.g. a traceback's exception)."""
    try:
        with open(log_path, encoding="utf-8", errors="replace") as fh:
            lines = [ln.strip() for ln in fh if ln.strip()]
    except OSError:
        return ""
    for key in ("bad parameter", "Error", "ERROR", "error"):
        hits = [ln for ln in lines if key in ln]
        if hits:
            return hits[-1]
    return lines[-1] if lines else "(empty log)"


def how_it_exited(code: int) -> str:
    return f"killed by signal {-code}" if code < 0 else f"exit code {code}"


def read_result(path: str):
    try:
        with open(path, encoding="utf-8") as fh:
            return json.load(fh)
    except (OSError, ValueError):
        return None


def priority_lines(logs) -> list:
    """What each loop process said of its realtime priority (dicycle_common.realtime), from its
    log."""
    out = []
    for path in logs:
        name = os.path.basename(path).removesuffix(".log")
        try:
            with open(path, encoding="utf-8", errors="replace") as fh:
                out += [
                    f"{name}: realtime priority: "
                    f"{line.split(': realtime priority: ', 1)[1].strip()}"
                    for line in fh
                    if ": realtime priority: " in line
                ]
        except OSError:
            continue
    return out


def code_version() -> str:
    """git describe of this checkout (with -dirty), or 'unknown' outside git."""
    try:
        out = subprocess.run(
            ["git", "-C", ROOT, "describe", "--always", "--dirty"],
            capture_output=True,
            text=True,
            timeout=10,
        )
        return out.stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def start_up_timeline(launcher: dict, plant: dict) -> dict:
    """Where a multi-process run's wall time went [s], each span between consecutive events:
    launch -> (forked launch: the nodes' pure modules imported in the launcher) -> the plant's
    modules imported -> plant node built -> t = 0 published (every reader
    matched) -> the verdict -> the result written -> the plant's process gone -> every node
    gone."""
    if "launched" not in launcher:
        return {}
    events = [
        ("launched", launcher.get("launched")),
        ("preloaded", launcher.get("preloaded")),
        ("plant_imported", plant.get("imported")),
        ("plant_built", plant.get("built")),
        ("t0_published", plant.get("t0_published")),
        ("verdict", plant.get("verdict")),
        ("result_written", plant.get("result")),
        ("plant_exited", launcher.get("plant_exited")),
        ("all_exited", launcher.get("all_exited")),
    ]
    events = [(name, t) for name, t in events if t is not None]
    spans = {f"{a}->{b}": round(tb - ta, 4) for (a, ta), (b, tb) in zip(events, events[1:])}
    t0 = dict(events).get("t0_published")
    if t0 is not None:
        spans["start_up"] = round(t0 - launcher["launched"], 4)
    if "verdict" in dict(events) and "all_exited" in launcher:
        spans["shutdown"] = round(launcher["all_exited"] - dict(events)["verdict"], 4)
    return spans


def stop_problems(children) -> dict:
    """{node: what went wrong as it stopped}: killed after the grace, or its stop watchdog's
    report (a teardown or a stop past its limit); {} when every node stopped cleanly."""
    from dicycle_common.stop_watch import watchdog_lines

    problems = {}
    for c in children:
        lines = watchdog_lines(c.log.name)
        if c.killed:
            lines.append(
                "did not end after SIGINT: killed with SIGKILL (its Python stacks are in "
                f"{os.path.basename(c.log.name)})"
            )
        elif c.code not in (0, None) and not lines:  # e.g. faulthandler ended a teardown
            lines.append(  # that held the GIL: its stacks, but no watchdog line, in the log
                f"ended with {how_it_exited(c.code)}, not 0 (see {os.path.basename(c.log.name)})"
            )
        if lines:
            problems[c.spec.name] = lines
    return problems


def refusals(named_logs) -> dict:
    """{node: {topic: {reason: count}}} of the loop messages each node refused (its log's
    dicycle_common.auth report line); `named_logs` is [(node, log path)]."""
    from dicycle_common.auth import parse_report

    out = {}
    for node, path in named_logs:
        try:
            with open(path, encoding="utf-8", errors="replace") as fh:
                for line in fh:
                    report = parse_report(line)
                    if report is not None:
                        name = node or line.split(":", 1)[0].strip()
                        out.setdefault(name, {}).update(report)
        except OSError:
            continue
    return out


def refusal_lines(refused: dict) -> list:
    """'estimator: /imu/data_raw 12 unsigned', one line per node and topic."""
    return [
        f"{node}: {topic} " + ", ".join(f"{n} {reason}" for reason, n in sorted(reasons.items()))
        for node, topics in sorted(refused.items())
        for topic, reasons in sorted(topics.items())
    ]


def run_label(args, default: str = "graph") -> str:
    """A run folder's name after what the command line changed: 'rider=G_k3=30.0_bump' for
    -p plant.rider:=G -p controller.k3:=30.0 -p plant.terrain:=bump; `default` when nothing."""
    parts = []
    for override in args.p or ():
        key, _, value = override.partition(":=")
        name = key.rsplit(".", 1)[-1]
        parts.append(value if name == "terrain" else f"{name}={value}")
    if args.mode == "realtime":
        parts.append(args.mode)
    if args.engine != "graph":
        parts.append(args.engine)
    label = "_".join(parts) or default
    return "".join(c if c.isalnum() or c in "=._+-" else "-" for c in label)[:80]


def run_summary(run_dir: str, outcome: Outcome, nodes, wall: float, stop, args, argv) -> dict:
    summary = {
        "verdict": outcome.kind,
        "verdict_line": outcome.line,
        "exit_code": outcome.exit_code,
        "nodes": [n.name for n in nodes],
        "engine": args.engine,
        "single_process": args.single_process,
        "network": args.network,
        "launch": stop.launch or None,
        "wall_time_s": wall,
        "signal": stop.signal,
        "children": {c.spec.name: c.code for c in stop.children},
        "stop_problems": stop_problems(stop.children),
        "live_changes": stop.live_changes,
        "argv": sys.argv[1:] if argv is None else argv,
        "plant": outcome.plant,
    }
    summary["timeline_s"] = start_up_timeline(
        stop.timeline, (outcome.plant or {}).get("wall_timeline") or {}
    )
    csv_path = os.path.join(run_dir, "state.csv")
    if os.path.exists(csv_path):
        try:
            from dicycle_common.summary import SETTLE_BAND_DEG, SUMMARY_KEYS, summarize

            summary["state"] = summarize(csv_path)
            summary["state"]["settle_band_deg"] = SETTLE_BAND_DEG
            summary["state_keys"] = {
                k: {"unit": u, "definition": d} for k, (u, d) in SUMMARY_KEYS.items()
            }
        except (ImportError, ValueError) as err:
            summary["state"] = {"error": str(err)}
    return summary
