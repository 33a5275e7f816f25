"""The one main() of the dicycle nodes (node glue, rclpy), after ros2/demos' talker: init,
construct, spin, clean up, and an exit code a launcher can act on.

SIGINT and SIGTERM set a flag that the spin loop checks every 0.1 s, instead of rclpy's own
signal handler: that handler triggers a guard condition from the signal, and when the signal
arrives while the executor shuts down it logs "rcl_trigger_guard_condition() failed" at ERROR
level (seen at the end of a normal run in CI). The node then ends its spin and is destroyed as
on any other end.

Exit codes: 0 (a normal end, or stopped by a signal), 2 (the node refused its parameters: any
domain error, which subclasses ValueError, raised while it is built), or what `finish` returns.
"""
from __future__ import annotations

import signal
import sys

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.signals import SignalHandlerOptions

from .executors import spin


def run_node(name: str, make_node, *, until=None, finish=None, close=None, args=None) -> int:
    """Build the node with make_node(), spin it until a signal (or until(node)), then
    finish(node, stopped) -> exit code (default 0), close(node), destroy it, shut rclpy down."""
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stopped = []

    def on_signal(signum, _frame):
        stopped.append(signum)

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    node = None
    try:
        try:
            node = make_node()
        except ValueError as err:          # ParameterError, SensorError, ...: refused at start
            print(f"{name}: bad parameter: {err}", file=sys.stderr)
            return 2
        spin(node, until=lambda: bool(stopped) or (until is not None and until(node)))
        return finish(node, bool(stopped)) if finish is not None else 0
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    finally:
        if node is not None:
            if close is not None:
                close(node)
            node.destroy_node()
        rclpy.try_shutdown()
        for s, handler in previous.items():
            signal.signal(s, handler)
