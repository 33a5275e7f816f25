"""A run in the launcher's own process: the whole graph on one executor (--single-process,
the protocol's warm workers), or the batch engine. ROS glue: rclpy is imported where a graph
is built."""

from __future__ import annotations

import time

from .outcome import Outcome, stopped_outcome
from .processes import Stop, ros_args
from .specs import SPECS

DRAIN_LIMIT = 0.3  # s: the single-process graph's spin after the run, at most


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
        # idle: its own path waited (not rclpy's, which it hands futures and clients) and took
        # nothing
        lean = executor.waits > waits
        idle = idle + 1 if lean and executor.taken == taken else 0


def run_single_process(
    nodes, params_file, run_dir, stop: Stop, priority: int | None = None
) -> Outcome:
    import importlib

    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from dicycle_common.auth import reset_loop_auth
    from dicycle_common.executors import make_executor

    reset_loop_auth()  # this run's secret (graph.py set DICYCLE_LOOP_KEY_FILE)
    if priority:  # one process: the whole graph gets it, before DDS starts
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
                cli_args=ros_args(spec, params_file), use_global_arguments=False
            )
            instances.append(node)
            executor.add_node(node)
        plant = instances[0]
        while rclpy.ok() and stop.signal is None and not plant.done:
            executor.spin_once(timeout_sec=0.1)
        drain(executor, instances, stop)  # the last period's messages reach the recorder
        if stop.signal is not None:
            return stopped_outcome(stop.signal, plant.stopped_result())
        if not plant.failed:
            plant.get_logger().info(plant.finish_summary())
        result = plant.write_result()
        return Outcome(
            result["verdict"] if not plant.failed else "internal error",
            result["verdict_line"],
            result,
        )
    finally:
        for node in instances:
            if getattr(node, "csv", None):
                node.csv.close()
            if hasattr(node, "close"):
                node.close()
            executor.remove_node(node)
            node.destroy_node()
        rclpy.try_shutdown()


def preload(
    names=("plant", "frame_imu", "estimator", "controller", "recorder", "rider_profile"),
) -> None:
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
    except ValueError as err:  # ParameterError, SensorError, ...: refused as the node refuses it
        return Outcome("bad parameters", f"a node refused its parameters: {err}")
    return Outcome(
        result["verdict"] if not result["internal_error"] else "internal error",
        result["verdict_line"],
        result,
    )
