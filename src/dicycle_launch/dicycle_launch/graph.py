"""Start the dicycle closed-loop node graph: plant, frame and rider IMUs, estimator, controller.

    python scripts/graph.py [--params config/graph.yaml] [--mode lockstep|realtime]
                            [--duration S] [--seed N] [--single-process] [--run-dir DIR]
                            [--without NODE] [--with NODE] [--record BAG]
                            [--network local|open] [--peers HOST,HOST] [--token N]
                            [-p NODE.NAME:=VALUE ...]

Every node gets the same YAML parameter file (one section per node name; the effective file,
with the command-line overrides applied, is written to the run folder). An unknown section or
parameter name, or a value of the wrong type, is refused before anything starts. Each node is
its own process logging to <run>/<node>.log; --single-process puts the same node classes on
one executor in this process instead (<run>/graph.log).

The run is one system: t = 0 is published once every node of the run is connected (the
plant's start gate, the recorder's wait topics) and the loop answered the first state; a
required node that exits or fails to start ends the run (its reason is printed); a node
process dies with the launcher (PR_SET_PDEATHSIG), so a killed launcher leaves no orphan.
Only the controller commands the wheels: the launcher draws a per-run token for the plant and
the controller (--token sets it, for a graph split over hosts). DDS stays on this machine
unless --network open (dicycle_launch/network.py, docs/network.md).

Every run ends with one verdict line and <run>/summary.json (docs/verdicts.md). Exit codes:
0 balanced, 3 fell, 4 safe-stopped, 5 stalled, 6 a node died, 8 a node hung, 2 bad parameters (the
launcher's check or a node's), 1 internal error, 130 stopped by a signal.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import time

import yaml

from dicycle_common.atomic import write_json_atomic, write_text_atomic
from dicycle_common.audit import LogTail
from dicycle_common.auth import ENV as AUTH_ENV
from dicycle_common.auth import AuthError, new_key_file, read_key
from dicycle_common.exit_codes import EXIT_CODES

from .in_process import run_batch, run_single_process
from .network import MODES, network_env
from .outcome import (
    Outcome,
    code_version,
    priority_lines,
    refusal_lines,
    refusals,
    run_label,
    run_summary,
)
from .outputs import OutputRefused, check_outputs, clear_run, unused_folder
from .parameters import effective_parameters
from .paths import ROOT, RUNS
from .processes import LIVE_NODE, Stop, audit_changes, run_processes
from .specs import FOXGLOVE_LAYOUT, NODES, OPTIONAL, SPECS, node_defaults


def make_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--params", default=os.path.join(ROOT, "config", "graph.yaml"))
    parser.add_argument("--mode", choices=("lockstep", "realtime"))
    parser.add_argument(
        "--realtime-priority",
        type=int,
        nargs="?",
        const=50,
        metavar="PRIO",
        help="realtime mode: SCHED_FIFO at PRIO (1-99, default 50) and locked memory for the "
        "loop's nodes (plant, frame_imu, estimator, controller); where not permitted they run "
        "at normal priority and the run says why",
    )
    parser.add_argument("--duration", type=float, help="simulated time [s]")
    parser.add_argument("--seed", type=int, help="sensor noise seed (frame 2N, rider 2N+1)")
    parser.add_argument("--single-process", action="store_true")
    parser.add_argument(
        "--launch",
        choices=("fork", "spawn"),
        default="fork",
        help="how each node's own process starts: fork (default) from this launcher once it has "
        "imported the nodes' pure modules (numpy, messages, the cores), or spawn a new "
        "interpreter per node; the same runs either way (docs/performance.md)",
    )
    parser.add_argument(
        "--engine",
        choices=("graph", "batch"),
        default="graph",
        help="graph (default, the reference): the nodes over DDS; batch: the same cores in this "
        "process, bit for bit the lockstep graph's run (dicycle_batch.engine)",
    )
    parser.add_argument("--run-dir")
    parser.add_argument("--without", action="append", default=[], help="leave this node out")
    parser.add_argument(
        "--with",
        dest="extra",
        action="append",
        default=[],
        help=f"add an optional node: {[n.name for n in OPTIONAL]}",
    )
    parser.add_argument(
        "--record", metavar="BAG", help="record a bag (the recorder node) to this new folder"
    )
    parser.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap")
    parser.add_argument("--metadata", default="{}", help="JSON object added to the bag's metadata")
    parser.add_argument(
        "--state-csv", action="store_true", help="the plant writes <run>/state.csv"
    )
    parser.add_argument(
        "--network",
        choices=MODES,
        default="local",
        help="local (default): DDS on this machine only; open: every interface (docs/network.md)",
    )
    parser.add_argument(
        "--peers",
        default="",
        help="with --network open: hosts for ROS_STATIC_PEERS, comma-separated",
    )
    parser.add_argument(
        "--token",
        type=int,
        help="the commander token (default: a random one per run); "
        "give the same one to every launcher of a graph split over hosts",
    )
    parser.add_argument(
        "--loop-key",
        metavar="FILE",
        help="the run's secret (32 bytes, mode 0600) that every loop message's code is made "
        "with (default: a new one per run, <run>/loop.key); give the same file to every "
        "launcher of a graph split over hosts",
    )
    parser.add_argument("-p", action="append", default=[], metavar="NODE.NAME:=VALUE")
    parser.add_argument(
        "--no-live-tuning",
        action="store_true",
        help="the controller refuses every live parameter change (controller.live_tuning "
        "false); without it each accepted change is printed and kept in summary.json and the "
        "bag's metadata (live_changes)",
    )
    parser.add_argument(
        "--run-label",
        default="graph",
        help="without --run-dir: runs/<time>-<what -p, --mode and --engine changed>, "
        "or this label",
    )
    parser.add_argument(
        "--print-run-dir", action="store_true", help="print the run folder it would use, and exit"
    )
    parser.add_argument(
        "--overwrite",
        action="store_true",
        help="--run-dir may be a folder of an earlier run: its files are removed first "
        "(without it, a folder that holds anything is refused)",
    )
    return parser


def document(argv) -> dict:
    """The effective parameters (params.yaml's content) graph.py would run with these arguments
    (the graph's own nodes; --with adds optional ones); ValueError when they are refused."""
    args = make_parser().parse_args(argv)
    nodes = [n for n in NODES if n.name not in args.without] + [
        n for n in OPTIONAL if n.name in args.extra
    ]
    return effective_parameters(args.params, args, nodes)


def main(argv=None) -> int:
    parser = make_parser()
    args = parser.parse_args(argv)

    unknown = set(args.without) - {n.name for n in NODES}
    if unknown:
        parser.error(f"--without takes one of {[n.name for n in NODES]}")
    if args.token is not None and args.token <= 0:
        parser.error("--token must be a positive integer: 0 would turn the wheels' check off")
    if args.without and not args.loop_key and args.engine == "graph":
        parser.error(
            "a graph split over hosts (--without) needs the same --loop-key FILE on every "
            "launcher: without it no loop message of the other side would be accepted"
        )
    if "plant" in args.without and args.network != "open":
        parser.error("--without plant is for a graph split over hosts: it needs --network open")
    if args.record:
        args.extra.append("recorder")
    unknown = set(args.extra) - {n.name for n in OPTIONAL}
    if unknown:
        parser.error(f"--with takes one of {[n.name for n in OPTIONAL]}")
    if args.single_process and "plant" in args.without:
        parser.error("--single-process needs the plant")
    if args.engine == "batch" and (args.single_process or args.without or args.mode == "realtime"):
        parser.error(
            "--engine batch runs the whole graph in lockstep in this process: "
            "not with --single-process, --without or --mode realtime"
        )
    if args.realtime_priority is not None:
        from dicycle_common.realtime import PriorityError, check_priority

        try:
            check_priority(args.realtime_priority)
        except PriorityError as err:
            parser.error(f"--realtime-priority: {err}")
        if args.mode != "realtime":
            parser.error(
                "--realtime-priority needs --mode realtime (a lockstep loop waits for its "
                "messages, "
                "it has no deadlines to keep)"
            )
    if args.engine == "batch" and "foxglove" in args.extra:
        parser.error(
            "--with foxglove serves the graph's DDS topics; the batch engine has none (use "
            "--engine graph)"
        )
    try:
        env = network_env(args.network, args.peers)
    except ValueError as err:
        parser.error(str(err))
    nodes = [n for n in NODES if n.name not in args.without] + [
        n for n in OPTIONAL if n.name in args.extra
    ]
    run_dir = args.run_dir or unused_folder(
        os.path.join(RUNS, time.strftime("%Y%m%d-%H%M%S") + "-" + run_label(args, args.run_label))
    )
    if args.print_run_dir:
        print(run_dir)
        return 0
    try:  # before anything is written: a refusal changes nothing on disk
        check_outputs(run_dir, args.record, args.overwrite)
    except OutputRefused as err:
        print(f"[graph] refused: {err}", file=sys.stderr, flush=True)
        return 2
    from dicycle_common.shm_clean import remove_zombie_segments

    # what killed DDS processes left in /dev/shm (dicycle_common/shm_clean.py)
    remove_zombie_segments()
    try:
        return _prepare_and_run(args, argv, nodes, run_dir, env)
    except OSError as err:  # a full disk, a folder made read-only meanwhile: one line, no trace
        print(
            f"[graph] verdict: cannot write the run's files: {err} (exit code "
            f"{EXIT_CODES['cannot write']})",
            flush=True,
        )
        return EXIT_CODES["cannot write"]


def _prepare_and_run(args, argv, nodes, run_dir, env) -> int:
    if args.overwrite and os.path.isdir(run_dir):
        removed = clear_run(run_dir)
        if removed:
            print(f"[graph] --overwrite: removed {', '.join(removed)} from {run_dir}", flush=True)
    os.makedirs(run_dir, exist_ok=True)
    if args.engine == "graph":  # the run's secret: every loop message carries its code
        try:
            env[AUTH_ENV] = args.loop_key or new_key_file(os.path.join(run_dir, "loop.key"))
            if args.loop_key:
                read_key(args.loop_key)
        except AuthError as err:
            print(f"[graph] verdict: bad parameters: --loop-key: {err} (exit code 2)", flush=True)
            return 2
    try:
        doc = effective_parameters(args.params, args, nodes)
    except (OSError, ValueError, yaml.YAMLError) as err:
        print(f"[graph] bad parameters: {err}", file=sys.stderr, flush=True)
        write_json_atomic(
            os.path.join(run_dir, "summary.json"),
            {
                "verdict": "bad parameters",
                "verdict_line": f"bad parameters: {err}",
                "exit_code": 2,
                "nodes": [n.name for n in nodes],
                "argv": sys.argv[1:] if argv is None else argv,
                "plant": None,
            },
        )
        print(f"[graph] verdict: bad parameters: {err} (exit code 2)", flush=True)
        return 2
    if "plant" in doc and any(n.name == "plant" for n in nodes):
        plant = doc["plant"]["ros__parameters"]
        plant["result_json"] = os.path.join(run_dir, "plant.json")
        if args.state_csv:
            plant["record_csv"] = os.path.join(run_dir, "state.csv")
    else:
        plant = {}
    if args.record:
        try:
            extra = json.loads(args.metadata)
        except ValueError as err:
            print(f"[graph] --metadata is not JSON: {err}", file=sys.stderr)
            return 2
        rec = doc["recorder"]["ros__parameters"]
        rec["bag_path"] = os.path.abspath(args.record)
        rec["storage"] = args.storage
        rec["metadata_json"] = json.dumps(
            {
                "parameters": {k: v["ros__parameters"] for k, v in doc.items() if k != "recorder"},
                "code_version": code_version(),
                **extra,
            }
        )
    params_file = os.path.join(run_dir, "params.yaml")
    write_text_atomic(params_file, yaml.safe_dump(doc, sort_keys=False))

    stop = Stop()

    def on_signal(signum, _frame):
        stop.signal = signum

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        return _run(args, argv, doc, nodes, run_dir, params_file, plant, env, stop)
    finally:  # an in-process caller (a warm protocol worker) gets its own back
        for s, handler in previous.items():
            signal.signal(s, handler)


def account_of_recording(bag, outcome: Outcome) -> tuple:
    """(the outcome, the bag's account: dicycle_analysis.record_account): a balanced run whose
    bag misses stamps of its period grid ends "record incomplete" (exit code 9); any other
    verdict keeps its code and the line says what is missing too."""
    if not bag or not outcome.plant or not os.path.exists(os.path.join(bag, "metadata.yaml")):
        return outcome, None
    from dicycle_analysis.bags import BagError, custom_data
    from dicycle_analysis.record_account import account, incomplete_line

    try:
        recorded = custom_data(bag).get("recorded_stamps")
    except BagError:
        recorded = None
    if not isinstance(recorded, dict):
        return outcome, None
    acc = account(
        recorded["runs"],
        recorded["period_s"],
        outcome.plant["t_end_s"],
        outcome.plant.get("mode", "lockstep") != "realtime",
        answered=outcome.plant.get("verdict") != "stopped",  # a signal or the launcher ended it
    )
    line = incomplete_line(acc)
    if not line:
        return outcome, acc
    if outcome.kind == "balanced":
        return Outcome("record incomplete", f"{outcome.line}; {line}", outcome.plant), acc
    return Outcome(outcome.kind, f"{outcome.line}; {line}", outcome.plant), acc


def _run(args, argv, doc, nodes, run_dir, params_file, plant, env, stop) -> int:
    duration = plant.get("duration", node_defaults(SPECS["plant"])["duration"]) if plant else 0.0
    print(
        f"[graph] run folder {run_dir}: {', '.join(n.name for n in nodes)}; "
        f"{plant.get('mode', 'lockstep')}, {duration:g} s, "
        if plant
        else f"[graph] run folder {run_dir}: {', '.join(n.name for n in nodes)} (no plant here), ",
        end="",
    )
    if args.engine == "batch":
        how = "batch engine"
    else:
        how = "one process" if args.single_process else "one process per node"
    print(
        f"{how}, ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', '0')}, network {args.network}",
        flush=True,
    )
    if "foxglove" in doc:
        fox = {**node_defaults(SPECS["foxglove"]), **doc["foxglove"]["ros__parameters"]}
        print(
            f"[graph] Foxglove: connect to ws://{fox['host']}:{fox['port']} (Foxglove WebSocket) "
            "and import "
            f"the layout {FOXGLOVE_LAYOUT}"
            + (
                ""
                if plant.get("mode") == "realtime"
                else "; a person pushing on rider_torque needs --mode realtime (lockstep runs "
                "faster than real time)"
            ),
            flush=True,
        )
    start = time.monotonic()
    if args.engine == "batch":
        outcome = run_batch(doc)
        logs = []
    elif args.single_process:
        os.environ.clear()
        os.environ.update(env)  # before rclpy starts its DDS participant
        log_path = os.path.join(run_dir, "graph.log")
        saved = os.dup(1), os.dup(2)
        with open(log_path, "w", encoding="utf-8") as log:
            os.dup2(log.fileno(), 1)
            os.dup2(log.fileno(), 2)
            try:
                outcome = run_single_process(
                    nodes, params_file, run_dir, stop, args.realtime_priority
                )
            except (
                ValueError
            ) as err:  # ParameterError, SensorError, ...: a node refused its parameters
                print(f"[graph] bad parameter: {err}", flush=True)
                outcome = Outcome("bad parameters", f"a node refused its parameters: {err}")
            finally:
                sys.stdout.flush()
                os.dup2(saved[0], 1)
                os.dup2(saved[1], 2)
                os.close(saved[0])
                os.close(saved[1])
        logs = [log_path]
        audit_changes([(LIVE_NODE, LogTail(log_path))], stop.live_changes)
    else:
        outcome = run_processes(
            nodes, params_file, run_dir, stop, env, args.realtime_priority, args.launch, plant
        )
        logs = [c.log.name for c in stop.children]
    wall = time.monotonic() - start
    outcome, record_account = account_of_recording(args.record, outcome)
    summary = run_summary(run_dir, outcome, nodes, wall, stop, args, argv)
    summary["record_account"] = record_account
    named_logs = [(None, logs[0])] if args.single_process else [
        (c.spec.name, c.log.name) for c in stop.children
    ]  # fmt: skip
    summary["refused_messages"] = refusals(named_logs) if args.engine == "graph" else {}
    write_json_atomic(os.path.join(run_dir, "summary.json"), summary)
    write_json_atomic(  # kept for older tools
        os.path.join(run_dir, "graph.json"),
        {
            k: summary[k]
            for k in ("nodes", "single_process", "exit_code", "wall_time_s", "signal", "children")
        }
        | {"argv": summary["argv"]},
    )
    if args.record and os.path.exists(os.path.join(args.record, "metadata.yaml")):
        try:
            from dicycle_analysis.bags import annotate

            annotate(
                args.record,
                "dicycle_result",
                {k: summary[k] for k in ("verdict", "verdict_line", "exit_code")}
                | {"plant": outcome.plant},
            )
            annotate(args.record, "live_parameter_changes", stop.live_changes)
            annotate(args.record, "record_account", record_account)
            annotate(args.record, "refused_messages", summary["refused_messages"])
        except (ImportError, ValueError, OSError) as err:
            print(f"[graph] could not add the verdict to the bag's metadata: {err}", flush=True)
    rate = (
        f" ({duration / wall:.2f} x real time incl. start-up)"
        if outcome.plant and outcome.plant["t_end_s"] >= duration and wall
        else ""
    )
    print(
        "[graph] "
        f"{'stopped by signal' if stop.signal is not None else f'exit code {outcome.exit_code}'} "
        f"after {wall:.1f} s wall{rate}; logs in {run_dir}: "
        f"{', '.join(os.path.basename(p) for p in logs)}",
        flush=True,
    )
    if args.realtime_priority:
        for line in priority_lines(logs):
            print(f"[graph] {line}", flush=True)
    if (
        outcome.plant
        and outcome.plant.get("mode") == "realtime"
        and outcome.plant.get("deadlines")
    ):
        from dicycle_plant.verdict import deadline_line

        print(f"[graph] {deadline_line(outcome.plant['deadlines'])}", flush=True)
    for note in (outcome.plant or {}).get("notes", []):
        print(f"[graph] note: {note}", flush=True)
    for line in refusal_lines(summary["refused_messages"]):
        print(f"[graph] refused (no valid code of this run): {line}", flush=True)
    for name, lines in summary["stop_problems"].items():
        for line in lines:
            print(f"[graph] warning: {name}: {line}", flush=True)
    print(f"[graph] verdict: {outcome.line} (exit code {outcome.exit_code})", flush=True)
    return outcome.exit_code


if __name__ == "__main__":
    sys.exit(main())
