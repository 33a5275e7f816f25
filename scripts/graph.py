#!/usr/bin/env python3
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
unless --network open (scripts/network.py, docs/network.md).

Every run ends with one verdict line and <run>/summary.json (docs/verdicts.md). Exit codes:
0 balanced, 3 fell, 4 safe-stopped, 5 stalled, 6 a node died, 2 bad parameters (the
launcher's check or a node's), 1 internal error, 130 stopped by a signal.
"""
from __future__ import annotations

import workspace_env  # noqa: F401,I001  (runs this script in the workspace's environment)

import argparse
import difflib
import functools
import json
import os
import secrets
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field

import yaml

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RUNS = workspace_env.RUNS
sys.path.insert(0, os.path.join(ROOT, "scripts"))
from network import MODES, network_env  # noqa: E402

EXIT_CODES = {"balanced": 0, "fell": 3, "safe-stopped": 4, "stalled": 5, "node died": 6,
              "bad parameters": 2, "internal error": 1, "stopped by signal": 130}
STOP_GRACE = 5.0        # s: SIGINT, then SIGKILL, at a normal end
FAULT_GRACE = 1.0       # s: the same after a fault (the run must end within 2 s of it)
KILL_LOOK = 0.2         # s between SIGUSR1 (a node prints its stacks) and SIGKILL


@dataclass(frozen=True)
class NodeSpec:
    name: str                  # node name = section of the parameter file
    package: str
    executable: str
    node_class: str            # module:Class for --single-process
    defaults: tuple = ()       # the package's config files that hold this node's parameters
    remaps: tuple = ()
    reads_state: bool = False  # the plant waits for these before publishing t = 0
    publishes: tuple = ()      # topics (as recorded) the recorder waits for before t = 0
    subscribes: tuple = ()     # topics (as recorded) this node reads: the writers' wait_readers count it
    outputs: tuple = ()        # publisher names as the node creates them, gated by wait_readers


IMU = ("dicycle_estimator", "imu", "dicycle_estimator.imu_node:ImuNode", ("sensors.yaml", "imu.yaml"))
NODES = (
    NodeSpec("plant", "dicycle_plant", "plant", "dicycle_plant.plant_node:PlantNode", ("plant.yaml",),
             publishes=("/clock", "/diagnostics"), subscribes=("/wheel_torque", "/rider_torque"),
             outputs=("/clock", "diagnostics")),
    NodeSpec("frame_imu", *IMU, reads_state=True, publishes=("/imu/data_raw", "/wheel_encoder"),
             outputs=("imu/data_raw", "wheel_encoder")),
    NodeSpec("rider_imu", *IMU,
             remaps=(("imu/data_raw", "rider/imu/data_raw"), ("wheel_encoder", "rider/wheel_encoder")),
             reads_state=True, publishes=("/rider/imu/data_raw",), outputs=("imu/data_raw", "wheel_encoder")),
    NodeSpec("estimator", "dicycle_estimator", "estimator", "dicycle_estimator.estimator_node:EstimatorNode",
             ("sensors.yaml", "estimator.yaml"), publishes=("/tilt", "/imu/data"),
             subscribes=("/imu/data_raw", "/wheel_encoder"), outputs=("tilt", "imu/data")),
    NodeSpec("controller", "dicycle_controller", "controller", "dicycle_controller.controller_node:ControllerNode",
             ("controller.yaml",), publishes=("/wheel_torque", "/controller_status"),
             subscribes=("/tilt", "/wheel_encoder"), outputs=("wheel_torque", "controller_status")),
)
OPTIONAL = (     # added with --with NAME (the recorder also with --record BAG)
    NodeSpec("recorder", "dicycle_analysis", "recorder", "dicycle_analysis.recorder_node:RecorderNode",
             ("recorder.yaml",), reads_state=True),
    NodeSpec("rider_profile", "dicycle_controller", "rider_profile",
             "dicycle_controller.rider_profile_node:RiderProfileNode", ("rider_profile.yaml",),
             publishes=("/rider_torque",)),
    NodeSpec("analysis", "dicycle_analysis", "analysis", "dicycle_analysis.analysis_node:AnalysisNode",
             ("analysis.yaml",), publishes=("/swing_frequency", "/resonance_margin")),
    NodeSpec("foxglove", "dicycle_foxglove", "foxglove_bridge", "dicycle_foxglove.bridge_node:FoxgloveBridgeNode",
             ("foxglove.yaml",), publishes=("/rider_torque",)),
)
SPECS = {spec.name: spec for spec in NODES + OPTIONAL}
LOOP_NODES = ("plant", "frame_imu", "estimator", "controller")   # the critical path: --realtime-priority
FOXGLOVE_LAYOUT = os.path.join("src", "dicycle_foxglove", "config", "dicycle_layout.json")


def parse_override(text: str):
    """'node.name:=value' -> (node, name, value) with the value parsed as YAML (the raw text is
    kept where the parameter is a string, so rider_schedule:=0:0 stays '0:0')."""
    if ":=" not in text or "." not in text.split(":=", 1)[0]:
        raise ValueError(f"override {text!r} must look like NODE.NAME:=VALUE")
    key, raw = text.split(":=", 1)
    node, name = key.split(".", 1)
    try:
        value = yaml.safe_load(raw)
    except yaml.YAMLError as err:
        raise ValueError(f"override {text!r}: the value is not YAML: {err}") from err
    if node in SPECS and isinstance(node_defaults(SPECS[node]).get(name), str) and not isinstance(value, str):
        value = raw
    return node, name, value


def node_defaults(spec: NodeSpec) -> dict:
    """The node's declared parameters with their defaults: its package config files merged
    (the files the node itself reads; src/<package>/config/). A copy of a cached read."""
    return dict(_node_defaults(spec))


@functools.lru_cache(maxsize=None)
def _node_defaults(spec: NodeSpec) -> dict:
    merged = {"use_sim_time": False}
    for fname in spec.defaults:
        with open(os.path.join(ROOT, "src", spec.package, "config", fname), encoding="utf-8") as fh:
            doc = yaml.safe_load(fh) or {}
        merged.update(next(iter(doc.values()))["ros__parameters"])
    return merged


def did_you_mean(name, known) -> str:
    match = difflib.get_close_matches(name, list(known), n=1)
    return f" (did you mean {match[0]!r}?)" if match else ""


def check_parameters(doc: dict) -> None:
    """Refuse unknown sections and names (naming the close match) and values of the wrong type;
    pass integers given for float parameters on as floats (ROS refuses an int for a double)."""
    for section in doc:
        if section not in SPECS:
            raise ValueError(f"unknown node section {section!r}{did_you_mean(section, SPECS)}; "
                             f"nodes: {', '.join(SPECS)}")
    for section, body in doc.items():
        if not isinstance(body, dict) or not isinstance(body.get("ros__parameters", {}), dict):
            raise ValueError(f"section {section!r} must hold a 'ros__parameters' mapping")
        extra = set(body) - {"ros__parameters"}
        if extra:
            raise ValueError(f"section {section!r}: unknown key(s) {sorted(extra)}; only 'ros__parameters'")
        known = node_defaults(SPECS[section])
        params = body.setdefault("ros__parameters", {})
        for name, value in params.items():
            if name not in known:
                raise ValueError(f"unknown parameter {section}.{name}{did_you_mean(name, known)}; "
                                 f"see src/{SPECS[section].package}/config/ for {section}'s parameters")
            params[name] = typed_value(f"{section}.{name}", value, known[name])


def typed_value(label: str, value, default):
    kind = type(default)
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if kind is float and isinstance(value, str):     # YAML 1.1 reads 1e12 (no dot) as a string
        try:
            return float(value)
        except ValueError:
            pass
    if kind is bool and not isinstance(value, bool) or kind is not bool and isinstance(value, bool) \
            or kind in (int, float, str) and not isinstance(value, kind):
        raise ValueError(f"{label} must be a {kind.__name__} like its default {default!r}, got {value!r} "
                         f"({type(value).__name__})")
    return value


def effective_parameters(path: str, args, nodes) -> dict:
    with open(path, encoding="utf-8") as fh:
        doc = yaml.safe_load(fh) or {}
    if not isinstance(doc, dict):
        raise ValueError(f"{path} must map node names to sections")
    for spec in nodes:
        doc.setdefault(spec.name, {}).setdefault("ros__parameters", {})
    names = {spec.name for spec in nodes}
    for text in args.p:
        node, name, value = parse_override(text)
        if node not in SPECS:
            raise ValueError(f"override {text!r}: no node {node!r}{did_you_mean(node, SPECS)}")
        if node not in names:
            raise ValueError(f"override {text!r}: node {node!r} is not in this run (add it with --with {node})")
        doc[node]["ros__parameters"][name] = value
    check_parameters(doc)
    plant = doc["plant"]["ros__parameters"] if "plant" in names else {}
    if args.mode and "plant" in names:
        plant["mode"] = args.mode
    if args.duration is not None and "plant" in names:
        plant["duration"] = float(args.duration)
    if args.seed is not None:
        for offset, name in enumerate(("frame_imu", "rider_imu")):
            if name in doc:
                doc[name]["ros__parameters"]["seed"] = args.seed * 2 + offset
    if "plant" in names and "controller" in names:
        # the controller then knows when the run is over, however long the shutdown takes
        doc["controller"]["ros__parameters"].setdefault(
            "run_end", float(plant.get("duration", node_defaults(SPECS["plant"])["duration"])))
    token = args.token if args.token is not None else secrets.randbelow(2 ** 63 - 2) + 1
    for name in ("plant", "controller"):
        if name in names:
            doc[name]["ros__parameters"].setdefault("command_token", token)
    if "plant" in names:
        plant.setdefault("start_subscribers", sum(reads_state(spec, doc) for spec in nodes))
        if "rider_profile" in names:       # a deterministic external rider in lockstep, declared
            plant.setdefault("wait_for_rider", True)
        declared = (["profile:*", "csv:*"] if "rider_profile" in names else []) + \
            (["foxglove:*"] if "foxglove" in names else [])   # a person in Foxglove (bridge_node.py)
        if declared:
            plant.setdefault("rider_sources", ",".join(declared))
        duration = plant.get("duration", node_defaults(SPECS["plant"])["duration"])
        if duration <= 0.0:
            raise ValueError("plant.duration must be > 0 s for a graph run")
    if "recorder" in names:
        doc["recorder"]["ros__parameters"].setdefault("wait_topics", ",".join(
            topic for spec in nodes for topic in publishes(spec, doc)))
    for spec in nodes:
        if spec.outputs:
            doc[spec.name]["ros__parameters"].setdefault("wait_readers", wait_readers(spec, nodes, doc))
    if "analysis" in names:          # the margins of the loop that runs, from this run's parameters
        doc["analysis"]["ros__parameters"].setdefault("run_parameters", json.dumps(
            {n: doc[n]["ros__parameters"] for n in ("plant", "controller") if n in names}))
    return doc


def subscribes(spec: NodeSpec, doc: dict) -> tuple:
    """The recorded topics this node of the run reads: the analysis node's by its `source`, so the
    run starts only once it is matched (else it may miss the run's start, or a short run whole)."""
    if spec.name == "analysis":
        from dicycle_analysis.sources import SOURCES
        source = {**node_defaults(spec), **doc[spec.name]["ros__parameters"]}.get("source")
        return ("/" + SOURCES[source][0],) if source in SOURCES else ()
    return spec.subscribes


def reads_state(spec: NodeSpec, doc: dict) -> bool:
    """Whether the plant waits for this node's state reader before t = 0."""
    return spec.reads_state or "/state" in subscribes(spec, doc)


def readers_of(topic: str, nodes, doc) -> int:
    """How many nodes of the run read this topic (the recorder: every topic it records)."""
    count = sum(topic in subscribes(spec, doc) for spec in nodes)
    if any(spec.name == "recorder" for spec in nodes):
        from dicycle_analysis.bags import DICYCLE_TOPICS
        wanted = [t.strip() for t in doc["recorder"]["ros__parameters"].get("topics", "").split(",") if t.strip()]
        count += topic in (wanted or DICYCLE_TOPICS)
    return count


def wait_readers(spec: NodeSpec, nodes, doc) -> str:
    """The node's 'output:readers' list (dicycle_common.output_gate): it opens its inputs (the
    plant: publishes t = 0) only when every reader of its outputs in this run is matched on the
    writer's side, so nothing it publishes is lost to a reader still matching."""
    remap = dict(spec.remaps)
    items = []
    for output in spec.outputs:
        name = output.lstrip("/")
        recorded = "/" + remap.get(name, name)
        if recorded not in publishes(spec, doc):
            continue
        n = readers_of(recorded, nodes, doc)
        if n:
            items.append(f"{output}:{n}")
    return ",".join(items)


def publishes(spec: NodeSpec, doc: dict) -> tuple:
    """The recorded topics this node of the run will publish (an IMU without its encoder
    publishes no wheel_encoder)."""
    if spec.executable == "imu":
        params = {**node_defaults(spec), **doc[spec.name]["ros__parameters"]}
        if not params["publish_encoder"]:
            return tuple(t for t in spec.publishes if not t.endswith("wheel_encoder"))
    return spec.publishes


def priority_lines(logs) -> list:
    """What each loop process said of its realtime priority (dicycle_common.realtime), from its log."""
    out = []
    for path in logs:
        name = os.path.basename(path).removesuffix(".log")
        try:
            with open(path, encoding="utf-8", errors="replace") as fh:
                out += [f"{name}: realtime priority: {line.split(': realtime priority: ', 1)[1].strip()}"
                        for line in fh if ": realtime priority: " in line]
        except OSError:
            continue
    return out


def code_version() -> str:
    """git describe of this checkout (with -dirty), or 'unknown' outside git."""
    try:
        out = subprocess.run(["git", "-C", ROOT, "describe", "--always", "--dirty"], capture_output=True,
                             text=True, timeout=10)
        return out.stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def ros_args(spec: NodeSpec, params_file: str) -> list:
    out = ["--ros-args", "--params-file", params_file, "-r", f"__node:={spec.name}"]
    for src, dst in spec.remaps:
        out += ["-r", f"{src}:={dst}"]
    return out


@dataclass
class Child:
    spec: NodeSpec
    proc: subprocess.Popen
    log: object
    code: int | None = None
    killed: bool = False       # still there `grace` s after SIGINT: SIGKILL


@dataclass
class Stop:
    signal: int | None = None
    children: list = field(default_factory=list)
    timeline: dict = field(default_factory=dict)     # launcher events [monotonic s]
    launch: str = ""           # how the node processes were started: fork, spawn, spawn (why)


@dataclass
class Outcome:
    kind: str                  # a key of EXIT_CODES
    line: str                  # the verdict line
    plant: dict | None = None  # the plant's result_json, when it wrote one

    @property
    def exit_code(self) -> int:
        if self.plant is not None and self.kind not in ("node died", "bad parameters", "stopped by signal"):
            return self.plant["exit_code"]
        return EXIT_CODES[self.kind]


def stopped_outcome(signum: int, plant: dict | None) -> Outcome:
    """A run that a signal ended; with the plant's account (plant.json), how far it got."""
    where = f" at t = {plant['t_end_s']:.3f} s" if plant and plant.get("verdict") == "stopped" else ""
    return Outcome("stopped by signal", f"stopped by signal {signum}{where}", plant)


def die_with_launcher(sig: int):
    """preexec_fn: the child gets `sig` when the launcher dies, however it dies (even SIGKILL)."""
    from dicycle_common.forked import die_with_launcher as set_death_signal
    launcher = os.getpid()

    def setup():
        if not set_death_signal(sig, launcher):    # the launcher died before prctl took effect
            os._exit(1)
    return setup


def stop_children(children, grace: float = STOP_GRACE):
    """SIGINT every node, the recorder last (it drains what the others still sent), SIGKILL
    what is left after `grace` seconds, SIGUSR1 first (a node prints its threads' Python
    stacks to its log: stop_watch.py)."""
    first = [c for c in children if c.spec.name != "recorder"]
    last = [c for c in children if c.spec.name == "recorder"]
    _stop(first, grace)
    _stop(last, grace)


def _stop(children, grace):
    for c in children:
        if c.proc.poll() is None:
            c.proc.send_signal(signal.SIGINT)
    deadline = time.monotonic() + grace
    for c in children:
        try:
            c.proc.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            c.killed = True
            c.proc.send_signal(signal.SIGUSR1)
            try:
                c.proc.wait(timeout=KILL_LOOK)
            except subprocess.TimeoutExpired:
                pass
            os.killpg(c.proc.pid, signal.SIGKILL)
            c.proc.wait(timeout=5.0)
        c.code = c.proc.returncode
        c.log.close()


def process_alive(pid: int) -> bool:
    """Whether process `pid` still runs (a zombie has ended) [Linux /proc]."""
    try:
        with open(f"/proc/{pid}/status") as fh:
            return "zombie" not in fh.read().lower()
    except OSError:
        return False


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


# A node process runs its module's main() (the function its executable in install/ calls) without
# that console-script wrapper, which first scans every installed distribution for its entry point
# (importlib.metadata: 35 ms of CPU per node while five nodes start at once on 2 cores). -P: no
# working directory on sys.path.
NODE_RUNNER = "import importlib, sys; sys.exit(importlib.import_module(sys.argv.pop(1)).main())"
# numpy's OpenBLAS starts a thread per core when it loads (0.1 s of CPU per node process). A node's
# products are 2x2 to 4x4, which OpenBLAS computes on the calling thread at any thread count: the
# same bits. A value the caller set is kept.
NODE_ENV = {"OPENBLAS_NUM_THREADS": "1"}


def node_command(spec: NodeSpec, params_file: str) -> list:
    return [sys.executable, "-P", "-c", NODE_RUNNER, node_module(spec)] + ros_args(spec, params_file)


def node_environment(env: dict) -> dict:
    """A node process's environment: NODE_ENV under the caller's `env`."""
    return {**NODE_ENV, **env}


def node_module(spec: NodeSpec) -> str:
    return spec.node_class.split(":")[0]


def start_nodes(nodes, params_file, run_dir, stop: Stop, env: dict, priority: int | None, launch: str) -> str:
    """Start each node as its own process: forked from this launcher after it has imported the
    nodes' pure modules once (launch "fork", dicycle_common/forked.py), or as a new interpreter
    ("spawn"; also when this process cannot fork safely). Returns how they were started."""
    from dicycle_common import forked
    from dicycle_common.realtime import ENV as PRIORITY_ENV
    how = "spawn"
    if launch == "fork":
        safe, why = forked.fork_safe()
        if safe:
            forked.preload([node_module(spec) for spec in nodes], env=node_environment(env))
            safe, why = forked.fork_safe()          # a preloaded module that started a thread
        if safe:
            how = "fork"
            stop.timeline["preloaded"] = time.monotonic()
        else:
            how = f"spawn ({why})"
            print(f"[graph] nodes start as new interpreters, not forked: {why}", flush=True)
    for spec in nodes:
        node_env = node_environment(env)
        if priority and spec.name in LOOP_NODES:
            node_env[PRIORITY_ENV] = str(priority)
        log = open(os.path.join(run_dir, f"{spec.name}.log"), "w", encoding="utf-8")
        # the recorder closes its bag on SIGTERM; the others may simply die with the launcher
        sig = signal.SIGTERM if spec.name == "recorder" else signal.SIGKILL
        if how == "fork":
            proc = forked.start(node_module(spec), ros_args(spec, params_file), node_env, log.fileno(), sig)
        else:
            proc = subprocess.Popen(node_command(spec, params_file), stdout=log, stderr=subprocess.STDOUT,
                                    start_new_session=True, env=node_env, preexec_fn=die_with_launcher(sig))
        stop.children.append(Child(spec, proc, log))
    return how


def run_processes(nodes, params_file, run_dir, stop: Stop, env: dict, priority: int | None = None,
                  launch: str = "fork") -> Outcome:
    stop.timeline["launched"] = time.monotonic()
    stop.launch = start_nodes(nodes, params_file, run_dir, stop, env, priority, launch)
    with open(os.path.join(run_dir, "pids.json"), "w", encoding="utf-8") as fh:
        json.dump({c.spec.name: c.proc.pid for c in stop.children}, fh)
    plant = next((c for c in stop.children if c.spec.name == "plant"), None)
    dead = None
    while stop.signal is None and dead is None:
        if plant is not None and plant.proc.poll() is not None:
            break
        dead = next((c for c in stop.children if c is not plant and c.proc.poll() is not None), None)
        if dead is None:
            time.sleep(0.02)
    stop.timeline["plant_exited" if dead is None and plant is not None else "first_exit"] = time.monotonic()
    stop_children(stop.children, STOP_GRACE if dead is None and stop.signal is None else FAULT_GRACE)
    stop.timeline["all_exited"] = time.monotonic()
    result = read_result(os.path.join(run_dir, "plant.json"))
    if stop.signal is not None:
        return stopped_outcome(stop.signal, result)
    if dead is None and plant is not None and plant.code == 2:
        dead = plant
    if dead is not None:
        reason = failure_reason(dead.log.name) if dead.code > 0 else f"see {dead.log.name}"
        if dead.code == 2:
            return Outcome("bad parameters", f"node {dead.spec.name} refused its parameters: {reason}", result)
        return Outcome("node died", f"node {dead.spec.name} died ({how_it_exited(dead.code)}): {reason}", result)
    if result is None:
        return Outcome("node died", f"node plant died ({how_it_exited(plant.code)}) without a verdict: "
                                    f"{failure_reason(plant.log.name)}")
    return Outcome(result["verdict"], result["verdict_line"], result)


DRAIN_LIMIT = 0.3       # s: the single-process graph's spin after the run, at most


def drain(executor, nodes, stop: Stop, limit: float = DRAIN_LIMIT) -> None:
    """Spin until every message the nodes sent is taken: each publisher's reliable readers have
    acknowledged what it sent, and then two spins in a row take nothing. In one process DDS
    delivers a message into its readers as it is published, so that takes a few spins (it was
    0.3 s of spinning, 16 s of a 105-run warm protocol on 2 jobs); at most `limit` s. An
    executor that does not count its takes (rclpy's own) spins the whole `limit`, and so does a
    spin that the LeanExecutor hands to rclpy's implementation."""
    from rclpy.duration import Duration
    end = time.monotonic() + limit
    idle, lean = 0, True
    while stop.signal is None and idle < 2:
        left = end - time.monotonic()
        if left <= 0.0:
            return
        if not hasattr(executor, "taken"):
            executor.spin_once(timeout_sec=min(left, 0.05))
            continue
        for node in nodes:
            for pub in node.publishers:
                left = end - time.monotonic()
                if left <= 0.0 or not pub.wait_for_all_acked(Duration(seconds=left)):
                    return
        taken, waits = executor.taken, executor.waits
        executor.spin_once(timeout_sec=0.0 if lean else min(left, 0.02))
        # idle: its own path waited (not rclpy's, which it hands futures and clients) and took nothing
        lean = executor.waits > waits
        idle = idle + 1 if lean and executor.taken == taken else 0


def run_single_process(nodes, params_file, run_dir, stop: Stop, priority: int | None = None) -> Outcome:
    import importlib

    import rclpy
    from dicycle_common.executors import make_executor
    from rclpy.signals import SignalHandlerOptions

    if priority:                          # one process: the whole graph gets it, before DDS starts
        from dicycle_common.realtime import apply
        print(f"graph: realtime priority: {apply(priority).message}", flush=True)
    # SIGINT and SIGTERM stay with main()'s handler (stop.signal, checked every 0.1 s), as in a
    # node process (node_main): rclpy's own would shut the context down, and a Ctrl-C while the
    # nodes are being built then failed their construction ("context is invalid") with no verdict
    rclpy.init(args=None, signal_handler_options=SignalHandlerOptions.NO)
    executor = make_executor()
    instances = []
    try:
        for spec in nodes:
            module, cls = spec.node_class.split(":")
            node = getattr(importlib.import_module(module), cls)(
                cli_args=ros_args(spec, params_file), use_global_arguments=False)
            instances.append(node)
            executor.add_node(node)
        plant = instances[0]
        while rclpy.ok() and stop.signal is None and not plant.done:
            executor.spin_once(timeout_sec=0.1)
        drain(executor, instances, stop)            # the last period's messages reach the recorder
        if stop.signal is not None:
            return stopped_outcome(stop.signal, plant.stopped_result())
        if not plant.failed:
            plant.get_logger().info(plant.finish_summary())
        result = plant.write_result()
        return Outcome(result["verdict"] if not plant.failed else "internal error",
                       result["verdict_line"], result)
    finally:
        for node in instances:
            if getattr(node, "csv", None):
                node.csv.close()
            if hasattr(node, "close"):
                node.close()
            executor.remove_node(node)
            node.destroy_node()
        rclpy.try_shutdown()


def preload(names=("plant", "frame_imu", "estimator", "controller", "recorder", "rider_profile")) -> None:
    """Import these nodes' modules and load the plant's compiled code (numba's on-disk cache) in
    this process, without starting rclpy: a process that then runs many single-process graphs
    (a warm protocol worker) pays for them once, not per run."""
    import importlib

    for name in dict.fromkeys(names):
        importlib.import_module(SPECS[name].node_class.split(":")[0])
    from dicycle_plant import equations
    equations.warm()


def run_batch(doc: dict) -> Outcome:
    """The run in this process by the batch engine (lockstep only)."""
    from dicycle_batch.engine import run
    try:
        result = run(doc)
    except ValueError as err:            # ParameterError, SensorError, ...: refused as the node refuses it
        return Outcome("bad parameters", f"a node refused its parameters: {err}")
    return Outcome(result["verdict"] if not result["internal_error"] else "internal error",
                   result["verdict_line"], result)


def start_up_timeline(launcher: dict, plant: dict) -> dict:
    """Where a multi-process run's wall time went [s], each span between consecutive events:
    launch -> (forked launch: the nodes' pure modules imported in the launcher) -> the plant's
    modules imported -> plant node built -> t = 0 published (every reader
    matched) -> the verdict -> the result written -> the plant's process gone -> every node gone."""
    if "launched" not in launcher:
        return {}
    events = [("launched", launcher.get("launched")), ("preloaded", launcher.get("preloaded")),
              ("plant_imported", plant.get("imported")),
              ("plant_built", plant.get("built")), ("t0_published", plant.get("t0_published")),
              ("verdict", plant.get("verdict")), ("result_written", plant.get("result")),
              ("plant_exited", launcher.get("plant_exited")), ("all_exited", launcher.get("all_exited"))]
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
            lines.append("did not end after SIGINT: killed with SIGKILL (its Python stacks are in "
                         f"{os.path.basename(c.log.name)})")
        if lines:
            problems[c.spec.name] = lines
    return problems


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


def run_summary(run_dir: str, outcome: Outcome, nodes, wall: float, stop: Stop, args, argv) -> dict:
    summary = {"verdict": outcome.kind, "verdict_line": outcome.line, "exit_code": outcome.exit_code,
               "nodes": [n.name for n in nodes], "engine": args.engine, "single_process": args.single_process,
               "network": args.network, "launch": stop.launch or None,
               "wall_time_s": wall, "signal": stop.signal,
               "children": {c.spec.name: c.code for c in stop.children},
               "stop_problems": stop_problems(stop.children),
               "argv": sys.argv[1:] if argv is None else argv, "plant": outcome.plant}
    summary["timeline_s"] = start_up_timeline(stop.timeline, (outcome.plant or {}).get("wall_timeline") or {})
    csv_path = os.path.join(run_dir, "state.csv")
    if os.path.exists(csv_path):
        try:
            from dicycle_common.summary import SETTLE_BAND_DEG, SUMMARY_KEYS, summarize
            summary["state"] = summarize(csv_path)
            summary["state"]["settle_band_deg"] = SETTLE_BAND_DEG
            summary["state_keys"] = {k: {"unit": u, "definition": d} for k, (u, d) in SUMMARY_KEYS.items()}
        except (ImportError, ValueError) as err:
            summary["state"] = {"error": str(err)}
    return summary


def make_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--params", default=os.path.join(ROOT, "config", "graph.yaml"))
    parser.add_argument("--mode", choices=("lockstep", "realtime"))
    parser.add_argument("--realtime-priority", type=int, nargs="?", const=50, metavar="PRIO",
                        help="realtime mode: SCHED_FIFO at PRIO (1-99, default 50) and locked memory for the "
                             "loop's nodes (plant, frame_imu, estimator, controller); where not permitted they run "
                             "at normal priority and the run says why")
    parser.add_argument("--duration", type=float, help="simulated time [s]")
    parser.add_argument("--seed", type=int, help="sensor noise seed (frame 2N, rider 2N+1)")
    parser.add_argument("--single-process", action="store_true")
    parser.add_argument("--launch", choices=("fork", "spawn"), default="fork",
                        help="how each node's own process starts: fork (default) from this launcher once it has "
                             "imported the nodes' pure modules (numpy, messages, the cores), or spawn a new "
                             "interpreter per node; the same runs either way (docs/performance.md)")
    parser.add_argument("--engine", choices=("graph", "batch"), default="graph",
                        help="graph (default, the reference): the nodes over DDS; batch: the same cores in this "
                             "process, bit for bit the lockstep graph's run (dicycle_batch.engine)")
    parser.add_argument("--run-dir")
    parser.add_argument("--without", action="append", default=[], help="leave this node out")
    parser.add_argument("--with", dest="extra", action="append", default=[],
                        help=f"add an optional node: {[n.name for n in OPTIONAL]}")
    parser.add_argument("--record", metavar="BAG", help="record a bag (the recorder node) to this new folder")
    parser.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap")
    parser.add_argument("--metadata", default="{}", help="JSON object added to the bag's metadata")
    parser.add_argument("--state-csv", action="store_true", help="the plant writes <run>/state.csv")
    parser.add_argument("--network", choices=MODES, default="local",
                        help="local (default): DDS on this machine only; open: every interface (docs/network.md)")
    parser.add_argument("--peers", default="", help="with --network open: hosts for ROS_STATIC_PEERS, comma-separated")
    parser.add_argument("--token", type=int, help="the commander token (default: a random one per run); "
                        "give the same one to every launcher of a graph split over hosts")
    parser.add_argument("-p", action="append", default=[], metavar="NODE.NAME:=VALUE")
    parser.add_argument("--run-label", default="graph",
                        help="without --run-dir: runs/<time>-<what -p, --mode and --engine changed>, or this label")
    parser.add_argument("--print-run-dir", action="store_true", help="print the run folder it would use, and exit")
    return parser


def document(argv) -> dict:
    """The effective parameters (params.yaml's content) graph.py would run with these arguments
    (the graph's own nodes; --with adds optional ones); ValueError when they are refused."""
    args = make_parser().parse_args(argv)
    nodes = [n for n in NODES if n.name not in args.without] + [n for n in OPTIONAL if n.name in args.extra]
    return effective_parameters(args.params, args, nodes)


def main(argv=None) -> int:
    parser = make_parser()
    args = parser.parse_args(argv)

    unknown = set(args.without) - {n.name for n in NODES}
    if unknown:
        parser.error(f"--without takes one of {[n.name for n in NODES]}")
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
        parser.error("--engine batch runs the whole graph in lockstep in this process: "
                     "not with --single-process, --without or --mode realtime")
    if args.realtime_priority is not None:
        from dicycle_common.realtime import PriorityError, check_priority
        try:
            check_priority(args.realtime_priority)
        except PriorityError as err:
            parser.error(f"--realtime-priority: {err}")
        if args.mode != "realtime":
            parser.error("--realtime-priority needs --mode realtime (a lockstep loop waits for its messages, "
                         "it has no deadlines to keep)")
    if args.engine == "batch" and "foxglove" in args.extra:
        parser.error("--with foxglove serves the graph's DDS topics; the batch engine has none (use --engine graph)")
    try:
        env = network_env(args.network, args.peers)
    except ValueError as err:
        parser.error(str(err))
    from dicycle_common.shm_clean import remove_zombie_segments
    remove_zombie_segments()            # what killed DDS processes left in /dev/shm (dicycle_common/shm_clean.py)
    nodes = [n for n in NODES if n.name not in args.without] + [n for n in OPTIONAL if n.name in args.extra]
    run_dir = args.run_dir or os.path.join(RUNS, time.strftime("%Y%m%d-%H%M%S") + "-" + run_label(args, args.run_label))
    if args.print_run_dir:
        print(run_dir)
        return 0
    os.makedirs(run_dir, exist_ok=True)
    try:
        doc = effective_parameters(args.params, args, nodes)
    except (OSError, ValueError, yaml.YAMLError) as err:
        print(f"[graph] bad parameters: {err}", file=sys.stderr, flush=True)
        with open(os.path.join(run_dir, "summary.json"), "w", encoding="utf-8") as fh:
            json.dump({"verdict": "bad parameters", "verdict_line": f"bad parameters: {err}", "exit_code": 2,
                       "nodes": [n.name for n in nodes], "argv": sys.argv[1:] if argv is None else argv,
                       "plant": None}, fh, indent=2)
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
        rec["metadata_json"] = json.dumps({"parameters": {k: v["ros__parameters"] for k, v in doc.items()
                                                          if k != "recorder"},
                                           "code_version": code_version(), **extra})
    params_file = os.path.join(run_dir, "params.yaml")
    with open(params_file, "w", encoding="utf-8") as fh:
        yaml.safe_dump(doc, fh, sort_keys=False)

    stop = Stop()

    def on_signal(signum, _frame):
        stop.signal = signum

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        return _run(args, argv, doc, nodes, run_dir, params_file, plant, env, stop)
    finally:                             # an in-process caller (a warm protocol worker) gets its own back
        for s, handler in previous.items():
            signal.signal(s, handler)


def _run(args, argv, doc, nodes, run_dir, params_file, plant, env, stop) -> int:
    duration = plant.get("duration", node_defaults(SPECS["plant"])["duration"]) if plant else 0.0
    print(f"[graph] run folder {run_dir}: {', '.join(n.name for n in nodes)}; "
          f"{plant.get('mode', 'lockstep')}, {duration:g} s, " if plant else
          f"[graph] run folder {run_dir}: {', '.join(n.name for n in nodes)} (no plant here), ", end="")
    print(f"{'batch engine' if args.engine == 'batch' else 'one process' if args.single_process else 'one process per node'}, "
          f"ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', '0')}, network {args.network}", flush=True)
    if "foxglove" in doc:
        fox = {**node_defaults(SPECS["foxglove"]), **doc["foxglove"]["ros__parameters"]}
        print(f"[graph] Foxglove: connect to ws://{fox['host']}:{fox['port']} (Foxglove WebSocket) and import "
              f"the layout {FOXGLOVE_LAYOUT}" + ("" if plant.get("mode") == "realtime" else
              "; a person pushing on rider_torque needs --mode realtime (lockstep runs faster than real time)"),
              flush=True)
    start = time.monotonic()
    if args.engine == "batch":
        outcome = run_batch(doc)
        logs = []
    elif args.single_process:
        os.environ.clear()
        os.environ.update(env)                 # before rclpy starts its DDS participant
        log_path = os.path.join(run_dir, "graph.log")
        saved = os.dup(1), os.dup(2)
        with open(log_path, "w", encoding="utf-8") as log:
            os.dup2(log.fileno(), 1)
            os.dup2(log.fileno(), 2)
            try:
                outcome = run_single_process(nodes, params_file, run_dir, stop, args.realtime_priority)
            except ValueError as err:        # ParameterError, SensorError, ...: a node refused its parameters
                print(f"[graph] bad parameter: {err}", flush=True)
                outcome = Outcome("bad parameters", f"a node refused its parameters: {err}")
            finally:
                sys.stdout.flush()
                os.dup2(saved[0], 1)
                os.dup2(saved[1], 2)
                os.close(saved[0])
                os.close(saved[1])
        logs = [log_path]
    else:
        outcome = run_processes(nodes, params_file, run_dir, stop, env, args.realtime_priority, args.launch)
        logs = [c.log.name for c in stop.children]
    wall = time.monotonic() - start
    summary = run_summary(run_dir, outcome, nodes, wall, stop, args, argv)
    with open(os.path.join(run_dir, "summary.json"), "w", encoding="utf-8") as fh:
        json.dump(summary, fh, indent=2)
    with open(os.path.join(run_dir, "graph.json"), "w", encoding="utf-8") as fh:   # kept for older tools
        json.dump({k: summary[k] for k in ("nodes", "single_process", "exit_code", "wall_time_s", "signal",
                                            "children", "argv")}, fh, indent=2)
    if args.record and os.path.exists(os.path.join(args.record, "metadata.yaml")):
        try:
            from dicycle_analysis.bags import annotate
            annotate(args.record, "dicycle_result", {k: summary[k] for k in ("verdict", "verdict_line", "exit_code")}
                     | {"plant": outcome.plant})
        except (ImportError, ValueError, OSError) as err:
            print(f"[graph] could not add the verdict to the bag's metadata: {err}", flush=True)
    rate = (f" ({duration / wall:.2f} x real time incl. start-up)"
            if outcome.plant and outcome.plant["t_end_s"] >= duration and wall else "")
    print(f"[graph] {'stopped by signal' if stop.signal is not None else f'exit code {outcome.exit_code}'} "
          f"after {wall:.1f} s wall{rate}; logs in {run_dir}: {', '.join(os.path.basename(p) for p in logs)}",
          flush=True)
    if args.realtime_priority:
        for line in priority_lines(logs):
            print(f"[graph] {line}", flush=True)
    if outcome.plant and outcome.plant.get("mode") == "realtime" and outcome.plant.get("deadlines"):
        from dicycle_plant.verdict import deadline_line
        print(f"[graph] {deadline_line(outcome.plant['deadlines'])}", flush=True)
    for note in (outcome.plant or {}).get("notes", []):
        print(f"[graph] note: {note}", flush=True)
    for name, lines in summary["stop_problems"].items():
        for line in lines:
            print(f"[graph] warning: {name}: {line}", flush=True)
    print(f"[graph] verdict: {outcome.line} (exit code {outcome.exit_code})", flush=True)
    return outcome.exit_code


if __name__ == "__main__":
    sys.exit(main())
