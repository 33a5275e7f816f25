"""The node processes of a run: start (forked after one preload, or new interpreters), watch,
stop (SIGINT, then SIGKILL), and die with the launcher (no orphans). Free of rclpy."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field

from dicycle_common.atomic import write_json_atomic
from dicycle_common.audit import LogTail, describe, parse_change
from dicycle_common.progress import ENV as PROGRESS_ENV
from dicycle_common.progress import NAMES_ENV as PROGRESS_NAMES_ENV
from dicycle_common.progress import Board

from .liveness import Watch, plant_bound, process_stopped
from .outcome import Outcome, failure_reason, how_it_exited, read_result, stopped_outcome
from .specs import LOOP_NODES, NodeSpec

STOP_GRACE = 5.0  # s: SIGINT, then SIGKILL, at a normal end
FAULT_GRACE = 1.0  # s: the same after a fault (the run must end within 2 s of it)
KILL_LOOK = 0.2  # s between SIGUSR1 (a node prints its stacks) and SIGKILL
CATCH_UP_QUIET = 0.2  # s: a stopped recorder let run again has caught up when it writes no more
CATCH_UP_MAX = 3.0  # s: ... or after this long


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
    killed: bool = False  # still there `grace` s after SIGINT: SIGKILL


@dataclass
class Stop:
    signal: int | None = None
    children: list = field(default_factory=list)
    timeline: dict = field(default_factory=dict)  # launcher events [monotonic s]
    launch: str = ""  # how the node processes were started: fork, spawn, spawn (why)
    live_changes: list = field(default_factory=list)  # {node, t, name, value, was}, in order


def die_with_launcher(sig: int):
    """preexec_fn: the child gets `sig` when the launcher dies, however it dies (even SIGKILL)."""
    from dicycle_common.forked import die_with_launcher as set_death_signal

    launcher = os.getpid()

    def setup():
        if not set_death_signal(sig, launcher):  # the launcher died before prctl took effect
            os._exit(1)

    return setup


def stop_children(children, grace: float = STOP_GRACE, recorder_grace: float | None = None):
    """SIGINT every node, the recorder last (it drains what the others still sent; after
    `recorder_grace`, default `grace`), SIGKILL what is left after `grace` seconds, SIGUSR1
    first (a node prints its threads' Python stacks to its log: stop_watch.py). A stopped
    process (SIGSTOP, Ctrl-Z) gets SIGCONT after the SIGINT, so it can end as the others."""
    first = [c for c in children if c.spec.name != "recorder"]
    last = [c for c in children if c.spec.name == "recorder"]
    _stop(first, grace)
    _stop(last, grace if recorder_grace is None else recorder_grace)


def _stop(children, grace):
    for c in children:
        if c.proc.poll() is None:
            c.proc.send_signal(signal.SIGINT)
            c.proc.send_signal(signal.SIGCONT)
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
    return [sys.executable, "-P", "-c", NODE_RUNNER, node_module(spec)] + ros_args(
        spec, params_file
    )


def node_environment(env: dict) -> dict:
    """A node process's environment: NODE_ENV under the caller's `env`."""
    return {**NODE_ENV, **env}


def node_module(spec: NodeSpec) -> str:
    return spec.node_class.split(":")[0]


def start_nodes(
    nodes,
    params_file,
    run_dir,
    stop: Stop,
    env: dict,
    priority: int | None,
    launch: str,
    board: Board | None = None,
) -> str:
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
            safe, why = forked.fork_safe()  # a preloaded module that started a thread
        if safe:
            how = "fork"
            stop.timeline["preloaded"] = time.monotonic()
        else:
            how = f"spawn ({why})"
            print(f"[graph] nodes start as new interpreters, not forked: {why}", flush=True)
    for spec in nodes:
        node_env = node_environment(env)
        if board is not None:
            node_env[PROGRESS_ENV] = board.env_for(spec.name)
            node_env[PROGRESS_NAMES_ENV] = ",".join(board.names)
        if priority and spec.name in LOOP_NODES:
            node_env[PRIORITY_ENV] = str(priority)
        log = open(os.path.join(run_dir, f"{spec.name}.log"), "w", encoding="utf-8")
        # the recorder closes its bag on SIGTERM; the others may simply die with the launcher
        sig = signal.SIGTERM if spec.name == "recorder" else signal.SIGKILL
        if how == "fork":
            proc = forked.start(
                node_module(spec), ros_args(spec, params_file), node_env, log.fileno(), sig
            )
        else:
            proc = subprocess.Popen(
                node_command(spec, params_file),
                stdout=log,
                stderr=subprocess.STDOUT,
                start_new_session=True,
                env=node_env,
                preexec_fn=die_with_launcher(sig),
            )
        stop.children.append(Child(spec, proc, log))
    return how


def catch_up(recorder: Child, board: Board) -> None:
    """Let a stopped recorder run again and take what the writers still hold for it: until it
    has written the state the plant had published when it was woken (its mark on the board is
    the latest state's period + 1), or its writes rest CATCH_UP_QUIET s, at most CATCH_UP_MAX s."""
    counts = board.read()
    target = counts.get("plant", 0) + 1
    recorder.proc.send_signal(signal.SIGCONT)
    deadline = time.monotonic() + CATCH_UP_MAX
    count, since = counts.get("recorder"), time.monotonic()
    while time.monotonic() < deadline and time.monotonic() - since < CATCH_UP_QUIET:
        time.sleep(0.02)
        now = board.read().get("recorder")
        if now >= target:
            return
        if now != count:
            count, since = now, time.monotonic()


LIVE_NODE = "controller"


def audit_changes(tails, changes: list) -> None:
    """Append the live parameter changes the nodes' logs gained to `changes`, printing each."""
    for node, tail in tails:
        for line in tail.new_lines():
            change = parse_change(line)
            if change is not None:
                changes.append({"node": node, **change})
                print(f"[graph] {describe(node, change)}", flush=True)


def run_processes(
    nodes,
    params_file,
    run_dir,
    stop: Stop,
    env: dict,
    priority: int | None = None,
    launch: str = "fork",
    plant_params: dict | None = None,
) -> Outcome:
    stop.timeline["launched"] = time.monotonic()
    plant_params = plant_params or {}
    try:
        board = Board(os.path.join(run_dir, "progress.bin"), [spec.name for spec in nodes])
        stop.launch = start_nodes(nodes, params_file, run_dir, stop, env, priority, launch, board)
        write_json_atomic(
            os.path.join(run_dir, "pids.json"), {c.spec.name: c.proc.pid for c in stop.children}
        )
    except OSError:  # a log or pids.json could not be written: no node may run on
        stop_children(stop.children, FAULT_GRACE)
        raise
    mode = plant_params.get("mode", "lockstep")
    watch = Watch(
        LOOP_NODES,
        plant_bound(mode, float(plant_params.get("stall_timeout", 2.0))),
        int(plant_params.get("flow_window", 0)) if mode == "lockstep" else 0,
    )
    plant = next((c for c in stop.children if c.spec.name == "plant"), None)
    # the one node that takes live changes (dicycle_controller's LIVE parameters)
    tails = [(c.spec.name, LogTail(c.log.name)) for c in stop.children if c.spec.name == LIVE_NODE]
    dead = hung = None
    polls = 0
    while stop.signal is None and dead is None and hung is None:
        polls += 1
        if polls % 10 == 0:  # every 0.2 s: the accepted live changes, printed as they come
            audit_changes(tails, stop.live_changes)
        if plant is not None and plant.proc.poll() is not None:
            break
        dead = next(
            (c for c in stop.children if c is not plant and c.proc.poll() is not None), None
        )
        if dead is None:
            hung = watch.observe(
                time.monotonic(),
                board.read(),
                {c.spec.name: process_stopped(c.proc.pid) for c in stop.children},
            )
        if dead is None and hung is None:
            time.sleep(0.02)
    recorder = next((c for c in stop.children if c.spec.name == "recorder"), None)
    if recorder is not None and recorder.proc.poll() is None:
        if process_stopped(recorder.proc.pid):
            catch_up(recorder, board)  # before the writers, and their histories, are gone
    fault = dead is not None or hung is not None
    stop.timeline["first_exit" if fault or plant is None else "plant_exited"] = time.monotonic()
    fault = fault or stop.signal is not None
    if not fault and plant is not None:  # the plant's verdict a fault (fell, ...): end in 1 s
        ended = read_result(os.path.join(run_dir, "plant.json"))
        fault = ended is None or ended.get("exit_code") != 0
    stop_children(
        stop.children,
        FAULT_GRACE if fault else STOP_GRACE,
        recorder_grace=None if dead is not None or hung is not None else STOP_GRACE,
    )
    stop.timeline["all_exited"] = time.monotonic()
    board.close()
    audit_changes(tails, stop.live_changes)
    result = read_result(os.path.join(run_dir, "plant.json"))
    if stop.signal is not None:
        return stopped_outcome(stop.signal, result)
    if hung is not None:
        return Outcome("node hung", f"node hung: {hung}", result)
    if dead is None and plant is not None and plant.code == 2:
        dead = plant
    if dead is not None:
        reason = failure_reason(dead.log.name) if dead.code > 0 else f"see {dead.log.name}"
        if dead.code == 2:
            return Outcome(
                "bad parameters", f"node {dead.spec.name} refused its parameters: {reason}", result
            )
        return Outcome(
            "node died",
            f"node {dead.spec.name} died ({how_it_exited(dead.code)}): {reason}",
            result,
        )
    if result is None:
        return Outcome(
            "node died",
            f"node plant died ({how_it_exited(plant.code)}) without a verdict: "
            f"{failure_reason(plant.log.name)}",
        )
    return Outcome(result["verdict"], result["verdict_line"], result)
