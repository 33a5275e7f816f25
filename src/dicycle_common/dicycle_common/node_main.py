"""The one main() of the dicycle nodes (node glue, rclpy), after ros2/demos' talker: init,
construct, spin, clean up, and an exit code a launcher can act on.

SIGINT and SIGTERM set a flag that the spin loop checks every 20 ms, instead of rclpy's own
signal handler: that handler triggers a guard condition from the signal, and when the signal
arrives while the executor shuts down it logs "rcl_trigger_guard_condition() failed" at ERROR
level (seen at the end of a normal run in CI). The node then ends its spin and is destroyed as
on any other end.

Exit codes: 0 (a normal end, or stopped by a signal), 2 (the node refused its parameters: any
domain error, which subclasses ValueError, raised while it is built), 7 (still working
stop_limit after a stop signal: stop_watch.py), or what `finish` or `work` returns. Each node
file ends with its one line, e.g. ``main = node_main(ImuNode, "imu")``.
"""

from __future__ import annotations

import os
import signal
import sys
import time

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.signals import SignalHandlerOptions

from .auth import loop_auth
from .executors import spin
from .realtime import PriorityError, from_environment
from .stop_watch import STOP_LIMIT, StopWatch


class StopRequest:
    """Set by SIGINT or SIGTERM: true once a stop was asked for; `at` is when [monotonic s]."""

    def __init__(self):
        self.at = None

    def __bool__(self) -> bool:
        return self.at is not None

    def __call__(self, _signum, _frame) -> None:
        self.at = self.at or time.monotonic()


def run_node(
    name: str,
    make_node,
    *,
    until=None,
    finish=None,
    close=None,
    work=None,
    stop_at_once: bool = True,
    args=None,
    watch: StopWatch | None = None,
) -> int:
    """Build the node with make_node(), spin it until a signal (or until(node, stop)), then
    finish(node, stopped) -> exit code (default 0), close(node), destroy it, shut rclpy down.

    work(node, stop) -> exit code runs instead of the spin, for a node that does one job and
    ends (the player); it watches `stop` itself. stop_at_once=False leaves the end after a
    signal to `until` (the recorder drains what still arrives). `watch` (a started StopWatch)
    is told each phase, and bounds the teardown (stop_watch.py)."""
    try:  # before rclpy's DDS threads, so that they inherit it
        priority = from_environment()
    except PriorityError as err:
        print(f"{name}: bad parameter: {err}", file=sys.stderr)
        return 2
    if priority is not None:
        print(f"{name}: realtime priority: {priority.message}", file=sys.stderr, flush=True)
    phase = watch.phase if watch is not None else (lambda _name: None)
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = StopRequest()
    previous = {s: signal.signal(s, stop) for s in (signal.SIGINT, signal.SIGTERM)}
    node = None
    code = 0
    try:
        try:
            node = make_node()
        except ValueError as err:  # ParameterError, SensorError, ...: refused at start
            print(f"{name}: bad parameter: {err}", file=sys.stderr)
            code = 2
        else:
            if work is not None:
                phase("work")
                code = work(node, stop)
            else:
                phase("spin")
                # checked every 20 ms: a stopped node is gone quickly (a wake-up costs
                # microseconds)
                spin(
                    node,
                    until=lambda: (
                        (stop_at_once and bool(stop)) or (until is not None and until(node, stop))
                    ),
                    period=0.02,
                )
                phase("finish")
                code = finish(node, bool(stop)) if finish is not None else 0
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 0
    finally:
        try:
            if node is not None and close is not None:
                phase("close")
                close(node)
            report = loop_auth().report_line() if node is not None else ""
            if report:  # what this node refused, for the launcher's account (auth.parse_report)
                print(f"{name}: {report}", file=sys.stderr, flush=True)
        finally:
            if watch is not None:
                watch.teardown(code)
            if node is not None:
                node.destroy_node()
            rclpy.try_shutdown()
            for s, handler in previous.items():
                signal.signal(s, handler)
    return code


def node_main(node_class, name: str, *, stop_limit: float | None = STOP_LIMIT, **options):
    """The console-script main(args=None) of a node class: run_node with the class as builder.

    Run as the node's own process (exit_process, the default of the console script), it ends
    the process with os._exit once rclpy has shut down and the output streams are flushed,
    skipping the interpreter's teardown. That teardown took 0.15 s for a bare rclpy node and
    0.32 s for the plant (numba's compiled code) and did nothing for the graph. A peer still
    sees the node's endpoints go within 5 ms, because rclpy's shutdown already removed the
    participant (measured). Such a process is watched from its stop to its exit (StopWatch, with
    `stop_limit`): it cannot hang past the limits, and says where it was when it hit one.
    In-process callers pass exit_process=False."""

    def main(args=None, exit_process: bool = True) -> int:
        if not exit_process:
            return run_node(name, node_class, args=args, **options)
        watch = StopWatch(name, stop_limit=stop_limit).start()
        code = run_node(name, node_class, args=args, watch=watch, **options)
        watch.finish()
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)

    main.__doc__ = f"Run the {name} node (dicycle_common.node_main.run_node)."
    return main
