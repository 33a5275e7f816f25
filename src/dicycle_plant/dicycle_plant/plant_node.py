"""Plant node: integrates the dicycle, publishes ground truth and /clock.

Subscribes  wheel_torque (dicycle_msgs/WheelTorque), rider_torque (dicycle_msgs/RiderTorque)
Publishes   state (dicycle_msgs/PlantState), /clock (rosgraph_msgs/Clock),
            diagnostics (diagnostic_msgs/DiagnosticArray)
"""
from __future__ import annotations

import sys
import time
from collections import OrderedDict, deque

import numpy as np

import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from dicycle_msgs.msg import PlantState, RiderTorque, WheelTorque
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from .config import PARAMETERS, PlantConfig
from .executors import spin
from .loop import NS, PlantLoop
from .params import ParameterError
from .ros_params import declare_from_table, package_defaults, refuse_live_changes
from .simulation import SimulationError
from .summary import StateCsvWriter


# Latencies count from t = 1 s: before it the estimator and the controller wait for their first
# encoder sample (up to encoder_wait), which is start-up, not the loop's latency.
LATENCY_FROM_NS = NS


def to_time(stamp_ns: int) -> Time:
    return Time(sec=stamp_ns // NS, nanosec=stamp_ns % NS)


def from_time(stamp) -> int:
    return stamp.sec * NS + stamp.nanosec


class PlantNode(Node):

    def __init__(self, **kwargs):
        super().__init__("plant", **kwargs)
        values = declare_from_table(self, PARAMETERS, package_defaults("dicycle_plant", "plant.yaml"))
        self.cfg = PlantConfig.from_values(values)   # raises ParameterError naming the parameter
        self.loop = PlantLoop(self.cfg)
        refuse_live_changes(self, "plant parameters {names} are fixed for a run; restart the plant to change them")

        reliable = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
        self.state_pub = self.create_publisher(PlantState, "state", reliable)
        self.clock_pub = self.create_publisher(Clock, "/clock", reliable)
        self.diag_pub = self.create_publisher(DiagnosticArray, "diagnostics", 10)
        self.create_subscription(WheelTorque, "wheel_torque", self._on_wheel_torque, reliable)
        self.create_subscription(RiderTorque, "rider_torque", self._on_rider_torque, reliable)

        self.csv = StateCsvWriter(self.cfg.record_csv) if self.cfg.record_csv else None
        self.lockstep = self.cfg.mode == "lockstep"
        self._last_wheel_wall = None
        self._last_publish_wall = time.monotonic()
        self._wall_start = time.monotonic()
        self.failed = None
        self._published_wall = OrderedDict()    # stamp_ns -> wall time of its first publish
        self.latencies = deque(maxlen=100_000)  # state publish -> wheel torque of that stamp [s], t >= 1 s
        self.started = False
        self._period_one_wall = None       # wall time [s] of the first state after t = 0
        self._final_state_wall = None      # wall time [s] of the latest state published
        self._pending_wheel = None
        self._start_timer = self.create_timer(0.01, self._start_when_matched)
        if self.lockstep:
            self.create_timer(self.cfg.resend_period, self._resend_if_waiting)
        else:
            self.create_timer(self.cfg.control_period, self._realtime_tick)
        self.create_timer(1.0, self._publish_diagnostics)
        self._start_when_matched()
        self.get_logger().info(
            f"plant: {self.cfg.model} model, rider {self.cfg.rider}, {self.cfg.terrain} ground, "
            f"{self.cfg.mode}, physics {self.cfg.physics_rate:g} Hz, control {self.cfg.control_rate:g} Hz")

    @property
    def done(self) -> bool:
        return self.loop.done or self.failed is not None


    # ---- inputs ---------------------------------------------------------------------------
    def _on_wheel_torque(self, msg: WheelTorque):
        if self.done or not self.started:
            return
        sent = self._published_wall.pop(from_time(msg.header.stamp), None)
        if sent is not None and from_time(msg.header.stamp) >= LATENCY_FROM_NS:
            self.latencies.append(time.monotonic() - sent)
        valid = self.loop.valid_wheel(msg.torque)
        if not valid:
            self.get_logger().warn(
                f"rejected wheel torque {msg.torque!r} N·m (NaN/Inf or |tau| > "
                f"{self.cfg.max_wheel_torque} N·m); {self.loop.counters.rejected_wheel} so far",
                throttle_duration_sec=1.0)
            self._publish_diagnostics()
        if not self.lockstep:
            if valid:
                self.loop.wheel_torque = msg.torque
                self._last_wheel_wall = time.monotonic()
            return
        if self.loop.classify_stamp(from_time(msg.header.stamp)) != "current":
            return
        # a rejected command for this period counts as motor off, so the run stays deterministic
        self._pending_wheel = msg.torque if valid else 0.0
        self._try_advance()

    def _on_rider_torque(self, msg: RiderTorque):
        stamp = from_time(msg.header.stamp) if self.cfg.wait_for_rider else self.loop.stamp_ns
        if not self.loop.offer_rider(stamp, msg.torque, msg.pedal_torque):
            self.get_logger().warn(
                f"rejected rider torque {msg.torque!r}/{msg.pedal_torque!r} N·m from "
                f"'{msg.source}'; {self.loop.counters.rejected_rider} so far",
                throttle_duration_sec=1.0)
            self._publish_diagnostics()
        elif self.lockstep and self.cfg.wait_for_rider:
            self._try_advance()

    def _try_advance(self):
        """Lockstep: integrate period k once its wheel torque (and, with wait_for_rider, its
        rider torque) stamped t_k have arrived."""
        if self._pending_wheel is None or self.done:
            return
        if self.cfg.wait_for_rider and self.loop.rider_stamp_ns != self.loop.stamp_ns:
            return
        torque, self._pending_wheel = self._pending_wheel, None
        self._advance(torque)

    # ---- stepping -------------------------------------------------------------------------
    def _advance(self, torque: float):
        try:
            self.loop.step(torque)
        except SimulationError as err:
            self.failed = str(err)
            self.get_logger().error(f"simulation stopped: {err}")
            return
        self._publish_state()

    def _realtime_tick(self):
        if self.done or not self.started:
            return
        fresh = (self._last_wheel_wall is not None
                 and time.monotonic() - self._last_wheel_wall <= self.cfg.input_timeout)
        if not fresh and self._last_wheel_wall is not None:
            self.loop.counters.wheel_timeouts += 1
            self._last_wheel_wall = None
            self.get_logger().warn("wheel torque timed out: holding 0 N·m", throttle_duration_sec=1.0)
        self._advance(self.loop.wheel_torque if fresh else 0.0)

    def _start_when_matched(self):
        """Publish t = 0 once `start_subscribers` readers are matched at the DDS level (the
        publisher's matched count, not graph discovery, which can run ahead of matching)."""
        if self.started:
            return
        matched = self.state_pub.get_subscription_count()
        if matched >= self.cfg.start_subscribers:
            self.started = True
            self._start_timer.cancel()
            self._wall_start = time.monotonic()
            self._publish_state()
        elif time.monotonic() - self._wall_start > self.cfg.start_timeout:
            self.failed = (f"only {matched} of start_subscribers = {self.cfg.start_subscribers} "
                           f"readers of 'state' matched within start_timeout = {self.cfg.start_timeout} s")
            self._start_timer.cancel()
            self.get_logger().error(f"not started: {self.failed}")

    def _resend_if_waiting(self):
        if not self.started:
            return
        if not self.done and time.monotonic() - self._last_publish_wall >= self.cfg.resend_period:
            self._publish_state()

    # ---- outputs --------------------------------------------------------------------------
    def _publish_state(self):
        stamp = to_time(self.loop.stamp_ns)
        msg = PlantState()
        msg.header.stamp = stamp
        msg.header.frame_id = self.cfg.frame_id
        for name, value in self.loop.sim.outputs().items():
            setattr(msg, name, value)
        self._last_publish_wall = time.monotonic()
        if self.loop.stamp_ns not in self._published_wall:
            self._published_wall[self.loop.stamp_ns] = self._last_publish_wall
            while len(self._published_wall) > 1000:
                self._published_wall.popitem(last=False)
        # the state first: it starts the control loop's critical path (clock readers are not on it)
        self.state_pub.publish(msg)
        self.clock_pub.publish(Clock(clock=stamp))
        if self.loop.k == 1 and self._period_one_wall is None:
            self._period_one_wall = self._last_publish_wall
        self._final_state_wall = self._last_publish_wall
        if self.csv:
            self.csv.write(msg)

    def flush_outputs(self, timeout: float = 2.0) -> None:
        """Wait until every reader acknowledged the final state and clock (a recorder would
        otherwise miss the last period when the process exits)."""
        for pub in (self.state_pub, self.clock_pub):
            if not pub.wait_for_all_acked(Duration(seconds=timeout)):
                self.get_logger().warn(f"{pub.topic_name}: not every reader acknowledged the final message")

    def finish_summary(self) -> str:
        sim = self.loop.stamp_ns / NS
        wall = (self._final_state_wall or time.monotonic()) - self._wall_start
        return (f"plant finished at t = {sim:.3f} s: simulated {sim:.3f} s in {wall:.3f} s wall since t = 0 "
                f"(real-time factor {sim / wall:.2f}); {self.loop_rate_summary()}; {self.latency_summary()}")

    def loop_rate_summary(self) -> str:
        """Periods per wall second after the first (whose wall time includes every node's start-up)."""
        if self._period_one_wall is None or self.loop.k < 3:
            return "no steady loop rate (fewer than 3 periods)"
        span = self._final_state_wall - self._period_one_wall
        return f"steady loop rate {(self.loop.k - 1) / span:.1f} periods/s over periods 1-{self.loop.k}"

    def latency_summary(self) -> str:
        """Median and p99 [ms] of state publish -> wheel torque arrival for the same stamp, t >= 1 s."""
        if not self.latencies:
            return "no torque answered a state from t = 1 s on"
        lat = np.asarray(self.latencies) * 1e3
        return (f"state -> torque latency over {lat.size} periods from t = 1 s: median {np.median(lat):.3f} ms, "
                f"p99 {np.percentile(lat, 99):.3f} ms, max {lat.max():.3f} ms")

    def _publish_diagnostics(self):
        c = self.loop.counters
        wall = time.monotonic() - self._wall_start
        sim_t = self.loop.stamp_ns / NS
        level = DiagnosticStatus.OK
        if c.rejected_wheel or c.rejected_rider:
            level = DiagnosticStatus.WARN
        if self.failed:
            level = DiagnosticStatus.ERROR
        status = DiagnosticStatus(
            level=level, name="dicycle plant", hardware_id=self.get_fully_qualified_name(),
            message=self.failed or "running",
            values=[KeyValue(key=k, value=str(v)) for k, v in (
                ("sim_time_s", f"{sim_t:.3f}"), ("real_time_factor", f"{sim_t / wall:.3f}" if wall else "nan"),
                ("rejected_wheel_torque", c.rejected_wheel), ("rejected_rider_torque", c.rejected_rider),
                ("stale_wheel_torque", c.stale_wheel), ("wheel_torque_timeouts", c.wheel_timeouts),
                ("rider_torque_timeouts", c.rider_timeouts),
                ("torque_latency_median_ms", f"{np.median(self.latencies) * 1e3:.3f}" if self.latencies else "nan"),
                ("torque_latency_p99_ms",
                 f"{np.percentile(self.latencies, 99) * 1e3:.3f}" if self.latencies else "nan"))])
        arr = DiagnosticArray(status=[status])
        arr.header.stamp = to_time(self.loop.stamp_ns)
        self.diag_pub.publish(arr)


def main(args=None):
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = PlantNode()
        spin(node, until=lambda: node.done)
        if node.failed:
            code = 1
        else:
            node._publish_diagnostics()
            node.flush_outputs()
            node.get_logger().info(node.finish_summary())
    except ParameterError as err:
        print(f"plant: bad parameter: {err}", file=sys.stderr)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            if node.csv:
                node.csv.close()
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
