"""Plant node: integrates the dicycle, publishes ground truth and /clock.

Subscribes  wheel_torque (dicycle_msgs/WheelTorque), rider_torque (dicycle_msgs/RiderTorque)
Publishes   state (dicycle_msgs/PlantState), /clock (rosgraph_msgs/Clock),
            diagnostics (diagnostic_msgs/DiagnosticArray)
"""

from __future__ import annotations

import math
import sys
import time
from collections import OrderedDict, deque

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock as RclClock
from rclpy.clock import ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from dicycle_common.atomic import write_json_atomic
from dicycle_common.cdr import light_types
from dicycle_common.log_throttle import LogThrottle
from dicycle_common.node_main import node_main
from dicycle_common.output_gate import OutputGate, parse_wait_readers
from dicycle_common.progress import counter as progress_counter
from dicycle_common.progress import peer as progress_peer
from dicycle_common.qos import reliable_input, reliable_output
from dicycle_common.ros_params import declare_from_table, package_defaults, refuse_live_changes
from dicycle_common.summary import StateCsvWriter
from dicycle_common.wire import publish_cdr, subscribe_cdr
from dicycle_msgs.msg import PlantState, RiderTorque, WheelTorque

from .compiled import describe
from .config import PARAMETERS, PlantConfig
from .loop import NS, PlantLoop, arrival_segments
from .messages import from_time, state_message, to_time
from .simulation import SimulationError
from .verdict import Deadlines, RunRecord, deadline_line, live_latency

IMPORTED = (
    time.monotonic()
)  # CLOCK_MONOTONIC is one clock for every process: the launcher's timeline uses it


# Latencies count from t = 1 s: before it the estimator and the controller wait for their first
# encoder sample (up to encoder_wait), which is start-up, not the loop's latency.
LATENCY_FROM_NS = NS
# A refused command shows in diagnostics at once, but at most this often [s]; a later refusal
# within it is shown at the next 0.05 s check. One DiagnosticArray costs the plant about 0.6 ms,
# so a publisher flooding bad commands at 100 Hz took 6 % of a core from the loop's critical path.
REFUSAL_DIAGNOSTICS_PERIOD = 0.1


class PlantNode(Node):
    def __init__(self, **kwargs):
        super().__init__("plant", **kwargs)
        self.progress = progress_counter()
        values = declare_from_table(
            self, PARAMETERS, package_defaults("dicycle_plant", "plant.yaml")
        )
        self.cfg = PlantConfig.from_values(values)  # raises ParameterError naming the parameter
        refuse_live_changes(
            self, "plant parameters {names} are fixed for a run; restart the plant to change them"
        )

        # endpoints first: DDS matches them with the other nodes while numba loads the simulator
        # (0.5-0.7 s); no callback runs before the node spins
        reliable = reliable_input()
        self.state_pub = self.create_publisher(PlantState, "state", reliable_output())
        self.clock_pub = self.create_publisher(Clock, "/clock", reliable_output())
        self.diag_pub = self.create_publisher(DiagnosticArray, "diagnostics", 10)
        self.wheel_sub = subscribe_cdr(
            self, WheelTorque, "wheel_torque", self._on_wheel_torque, reliable
        )
        # the loop's messages as CDR bytes of light messages (dicycle_common.wire)
        self.types = light_types(Time, PlantState, Clock)
        self.create_subscription(RiderTorque, "rider_torque", self._on_rider_torque, reliable)
        self.loop = PlantLoop(self.cfg)

        self.csv = StateCsvWriter(self.cfg.record_csv) if self.cfg.record_csv else None
        self.lockstep = self.cfg.mode == "lockstep"
        self._last_wheel_wall = None
        self._last_publish_wall = time.monotonic()
        self._state_since = time.monotonic()  # wall time of the current state's first publish
        self._wall_start = time.monotonic()
        self.failed = None  # internal error (the simulator refused a state)
        x0 = self.loop.sim.outputs()["contact_x"]
        self.record = RunRecord(x_range=(x0, x0))  # verdict, last controller state, contact range
        self._published_wall = OrderedDict()  # stamp_ns -> wall time of its first publish
        self.latencies = deque(
            maxlen=100_000
        )  # state publish -> wheel torque of that stamp [s], t >= 1 s
        self.deadlines = Deadlines()  # realtime: periods on their own torque, late, missed
        self.started = False  # t = 0 published (the start gate opened)
        self.loop_ready = False  # the loop answered the t = 0 state
        self._period_one_wall = None  # wall time [s] of the first state after t = 0
        self._final_state_wall = None  # wall time [s] of the latest state published
        self._pending_wheel = None
        self._refusal_diagnostics = LogThrottle(REFUSAL_DIAGNOSTICS_PERIOD)
        self._refusal_unshown = False  # a refusal that waits for the next check
        self._warn_wheel, self._warn_rider, self._warn_timeout = (
            LogThrottle(1.0) for _ in range(3)
        )
        self.outputs_gate = OutputGate(
            self,
            parse_wait_readers(self.cfg.wait_readers, ("/clock", "diagnostics")),
            {"/clock": self.clock_pub, "diagnostics": self.diag_pub},
            lambda: None,
        )
        self._start_timer = self.create_timer(0.01, self._start_when_matched)
        self.create_timer(self.cfg.resend_period, self._resend_if_waiting)
        self.create_timer(0.05, self._check_stall)
        # lockstep flow control: the recorder's /state writes, read off the run's progress board
        self.recorder_states = (
            progress_peer("recorder") if self.lockstep and self.cfg.flow_window else None
        )
        self._flow_hold = False  # a period waits for the recorder
        if self.recorder_states is not None:
            self.create_timer(0.005, self._retry_held)
        self._tick_timer = None  # realtime: created once the loop answered t = 0
        self.create_timer(1.0, self._publish_diagnostics)
        self.timeline = {"imported": IMPORTED, "built": time.monotonic()}  # wall [monotonic s]
        self._start_when_matched()
        self.get_logger().info(
            f"plant: {self.cfg.model} model, rider {self.cfg.rider}, {self.cfg.terrain} ground, "
            f"{self.cfg.mode}, physics {self.cfg.physics_rate:g} Hz, control "
            f"{self.cfg.control_rate:g} Hz, "
            f"equations {describe()}"
        )

    @property
    def verdict(self):
        return self.record.verdict

    @property
    def done(self) -> bool:
        return self.verdict is not None or self.failed is not None

    def _end(self, kind: str, detail: str = "") -> None:
        """The run is over: record the verdict once."""
        if self.record.end(kind, self.loop.stamp_ns / NS, detail):
            self._log_verdict()

    def _log_verdict(self) -> None:
        self.timeline["verdict"] = time.monotonic()
        if self.verdict.kind != "balanced":
            self.get_logger().error(f"verdict: {self.verdict.line}")

    def stop_taking_commands(self) -> None:
        """Destroy the wheel_torque subscription once the executor let go of it: the controller
        then sees its command unmatched and knows the run ended (not its estimator)."""
        if self.wheel_sub is not None:
            self.destroy_subscription(self.wheel_sub)
            self.wheel_sub = None

    # ---- inputs ---------------------------------------------------------------------------
    def _on_wheel_torque(self, msg: WheelTorque):
        if self.done or not self.started:
            return
        now = time.monotonic()
        stamp = from_time(msg.header.stamp)
        reason = self.loop.judge_wheel(
            msg.token, stamp, msg.torque, lockstep=self.lockstep or not self.loop_ready
        )
        if reason is not None:
            if self._warn_wheel.due():
                self.get_logger().warn(
                    f"refused wheel torque {msg.torque!r} N·m stamped {stamp / NS:.3f} s: "
                    f"{reason}; {self.loop.counters.wheel.rejected}"
                )
            self._show_refusal()
            # the commander's own bad value for this period means motor off (lockstep stays
            # deterministic)
            if not self.lockstep or self.loop.lockstep_torque(reason, stamp, msg.torque) is None:
                return
        else:
            self.record.command_accepted(msg.controller_state)
        sent = self._published_wall.pop(stamp, None)
        if sent is not None and stamp >= LATENCY_FROM_NS:
            self.latencies.append(now - sent)
        if sent is not None and not self.lockstep and stamp == self.loop.stamp_ns:
            self.deadlines.latencies.append(now - sent)
        if not self.lockstep:
            self.loop.wheel_torque = msg.torque
            self._last_wheel_wall = now
            if self.loop_ready and self.cfg.torque_timing == "arrival":
                self._arrivals.append((now, msg.torque))
            if not self.loop_ready:
                self._start_realtime()
            elif stamp < self.loop.stamp_ns:
                self.deadlines.arrived_late(stamp, now)
            return
        self._pending_wheel = self.loop.lockstep_torque(reason, stamp, msg.torque)
        self._try_advance()

    def _on_rider_torque(self, msg: RiderTorque):
        stamp = from_time(msg.header.stamp) if self.cfg.wait_for_rider else self.loop.stamp_ns
        reason = self.loop.offer_rider(stamp, msg.torque, msg.pedal_torque, msg.source)
        if reason is not None:
            if self._warn_rider.due():
                self.get_logger().warn(
                    f"refused rider torque {msg.torque!r}/{msg.pedal_torque!r} N·m from "
                    f"'{msg.source}': {reason} "
                    f"(rider_sources = {self.cfg.rider_sources!r}); "
                    f"{self.loop.counters.rider.rejected}"
                )
            self._show_refusal()
        elif self.lockstep and self.cfg.wait_for_rider:
            self._try_advance()

    def _try_advance(self):
        """Lockstep: integrate period k once its wheel torque (and, with wait_for_rider, its
        rider torque) stamped t_k have arrived."""
        if self._pending_wheel is None or self.done:
            return
        if self.cfg.wait_for_rider and self.loop.rider_stamp_ns != self.loop.stamp_ns:
            return
        if (
            self.recorder_states is not None
            and self.loop.k + 1 - self.recorder_states() > self.cfg.flow_window
        ):  # the next state would leave the recorder more than the writers' history behind
            self._flow_hold = True
            self._state_since = time.monotonic()  # waiting for the recorder is no stall
            return
        self._flow_hold = False
        torque, self._pending_wheel = self._pending_wheel, None
        self.loop_ready = True
        self._advance(torque)

    def _retry_held(self):
        if self._flow_hold:
            self._try_advance()

    # ---- stepping -------------------------------------------------------------------------
    def _advance(self, torque: float, segments=None):
        try:
            if segments is None:
                self.loop.step(torque)
            else:
                self.loop.step_segments(segments)
        except SimulationError as err:
            self.failed = str(err)
            self.get_logger().error(f"simulation stopped: {err}")
            return
        outputs = self._publish_state()
        if self.record.judge_period(
            outputs,
            self.loop.params,
            self.cfg.fall_angle,
            self.loop.stamp_ns / NS,
            self.loop.done,
            self.cfg.duration,
        ):
            self._log_verdict()

    def _start_realtime(self):
        self.loop_ready = True
        self._tick_wall = (
            time.monotonic()
        )  # wall time the current period began (its state went out)
        self._arrivals = []  # (wall time, torque) accepted during the current period
        self._applied_torque = self.loop.wheel_torque
        # on the steady clock: the system clock may be stepped (NTP), a period may not
        self._tick_timer = self.create_timer(
            self.cfg.control_period,
            self._realtime_tick,
            clock=RclClock(clock_type=ClockType.STEADY_TIME),
        )
        self.get_logger().info("realtime: the loop answered t = 0; the wall clock runs from now")

    def _realtime_tick(self):
        if self.done:
            return
        now = time.monotonic()
        fresh = (
            self._last_wheel_wall is not None
            and now - self._last_wheel_wall <= self.cfg.input_timeout
        )
        if not fresh and self._last_wheel_wall is not None:
            self.loop.counters.wheel_timeouts += 1
            self._last_wheel_wall = None
            if self._warn_timeout.due():
                self.get_logger().warn("wheel torque timed out: holding 0 N·m")
        self.deadlines.ran(
            self.loop.stamp_ns, self.loop.last_wheel_stamp_ns == self.loop.stamp_ns, now
        )
        segments = None
        if self.cfg.torque_timing == "arrival" and fresh:
            segments, self._applied_torque = arrival_segments(
                self._arrivals,
                self._tick_wall,
                self._applied_torque,
                self.loop.steps_per_period,
                self.cfg.control_period,
            )
        elif not fresh:
            self._applied_torque = 0.0
        self._tick_wall, self._arrivals = now, []
        self._advance(self.loop.wheel_torque if fresh else 0.0, segments)

    def _show_refusal(self) -> None:
        """Diagnostics after a refused command: now, unless some went out within
        REFUSAL_DIAGNOSTICS_PERIOD (then at a later _check_stall)."""
        self._refusal_unshown = not self._refusal_diagnostics.due()
        if not self._refusal_unshown:
            self._publish_diagnostics()

    def _check_stall(self):
        """No configuration can hang the run: the t = 0 state unanswered for start_timeout, or
        (lockstep) a later state unanswered for stall_timeout, ends it with the motor off."""
        if self._refusal_unshown:
            self._show_refusal()
        if self.done or not self.started:
            return
        waited = time.monotonic() - self._state_since
        if not self.loop_ready and waited > self.cfg.start_timeout:
            self._end(
                "stalled",
                f"no accepted wheel torque answered t = 0 within start_timeout = "
                f"{self.cfg.start_timeout:g} s; motor off",
            )
        elif self.lockstep and self.loop_ready and waited > self.cfg.stall_timeout:
            self._end(
                "stalled",
                f"no accepted wheel torque for t = {self.loop.stamp_ns / NS:.3f} s within "
                f"stall_timeout = {self.cfg.stall_timeout:g} s; motor off",
            )

    def _start_when_matched(self):
        """Publish t = 0 once `start_subscribers` readers are matched at the DDS level (the
        publisher's matched count, not graph discovery, which can run ahead of matching)."""
        if self.started or self.done:
            return
        matched = self.state_pub.get_subscription_count()
        if matched >= self.cfg.start_subscribers and self.outputs_gate.ready():
            self.started = True
            self._start_timer.cancel()
            self._wall_start = time.monotonic()
            self.timeline["t0_published"] = self._wall_start
            self.get_logger().info(
                f"start gate open: {matched} readers of 'state' matched; publishing t = 0"
            )
            self._publish_state()
        elif time.monotonic() - self._wall_start > self.cfg.start_timeout:
            self._start_timer.cancel()
            self._end(
                "stalled",
                f"{matched} of start_subscribers = {self.cfg.start_subscribers} readers of "
                "'state' "
                f"and {'all' if self.outputs_gate.ready() else 'not all'} of wait_readers = "
                f"{self.cfg.wait_readers!r} matched within start_timeout = "
                f"{self.cfg.start_timeout:g} s",
            )

    def _resend_if_waiting(self):
        """Lockstep, and realtime until the loop answered t = 0: re-send the waiting state, so a
        sample lost on the way round (or a late joiner) cannot stall the run."""
        if not self.started or self.done or (self.loop_ready and not self.lockstep):
            return
        if self._flow_hold:  # answered: the period only waits for the recorder
            return
        if time.monotonic() - self._last_publish_wall >= self.cfg.resend_period:
            self._publish_state()

    # ---- outputs --------------------------------------------------------------------------
    def _publish_state(self) -> dict:
        """Publish the current state (and /clock); return its outputs."""
        outputs = self.loop.sim.outputs()
        msg = state_message(self.loop.stamp_ns, self.cfg.frame_id, outputs, self.types)
        stamp = msg.header.stamp
        self._last_publish_wall = time.monotonic()
        if self.loop.stamp_ns not in self._published_wall:
            self._published_wall[self.loop.stamp_ns] = self._last_publish_wall
            self.progress.mark(self.loop.k)  # the launcher's liveness watch
            self._state_since = self._last_publish_wall
            while len(self._published_wall) > 1000:
                self._published_wall.popitem(last=False)
        # the state first: it starts the control loop's critical path (clock readers are not on it)
        publish_cdr(self.state_pub, msg)
        if (
            self.clock_pub.get_subscription_count()
        ):  # as DDS would drop it without a matched reader
            publish_cdr(self.clock_pub, self.types.Clock(clock=stamp), signed=False)
        if self.loop.k == 1 and self._period_one_wall is None:
            self._period_one_wall = self._last_publish_wall
        self._final_state_wall = self._last_publish_wall
        if self.csv:
            self.csv.write(msg)
        return outputs

    def flush_outputs(self, timeout: float = 2.0) -> None:
        """Wait until every reader acknowledged the final state, clock and diagnostics (a
        recorder would otherwise miss the last period, or the verdict's counts, when the process
        exits)."""
        for pub in (self.state_pub, self.clock_pub, self.diag_pub):
            if not pub.wait_for_all_acked(Duration(seconds=timeout)):
                self.get_logger().warn(
                    f"{pub.topic_name}: not every reader acknowledged the final message"
                )

    def finish_summary(self) -> str:
        sim = self.loop.stamp_ns / NS
        wall = (self._final_state_wall or time.monotonic()) - self._wall_start
        return (
            f"plant finished at t = {sim:.3f} s: simulated {sim:.3f} s in {wall:.3f} s wall since "
            "t = 0 "
            f"(real-time factor {sim / wall if wall else math.nan:.2f}); "
            f"{self.loop_rate_summary()}; "
            f"{self.latency_summary()}"
        )

    def loop_rate_summary(self) -> str:
        """Periods per wall second after the first (whose wall time includes every node's
        start-up)."""
        if self._period_one_wall is None or self.loop.k < 3:
            return "no steady loop rate (fewer than 3 periods)"
        span = self._final_state_wall - self._period_one_wall
        rate = (self.loop.k - 1) / span
        return f"steady loop rate {rate:.1f} periods/s over periods 1-{self.loop.k}"

    def latency_summary(self) -> str:
        """Lockstep: median and p99 [ms] of state publish -> wheel torque of the same stamp from
        t = 1 s. Realtime: the deadline account (docs/verdicts.md)."""
        if not self.lockstep:
            return deadline_line(self.deadlines.summary())
        if not self.latencies:
            return "no torque answered a state from t = 1 s on"
        lat = np.asarray(self.latencies) * 1e3
        return (
            f"state -> torque latency over {lat.size} periods from t = 1 s: median "
            f"{np.median(lat):.3f} ms, "
            f"p99 {np.percentile(lat, 99):.3f} ms, max {lat.max():.3f} ms"
        )

    def result(self) -> dict:
        """Everything summary.json reports about the plant's run (SI units, times in ms where
        named)."""
        out = self.record.result(
            self.loop,
            self.cfg,
            self.failed,
            [x * 1e3 for x in self.latencies],
            None if self.lockstep else self.deadlines.summary(),
        )
        out["wall_timeline"] = dict(self.timeline, result=time.monotonic())
        return out

    def write_result(self) -> dict:
        """The result, written to result_json (when set) and returned: the one copy both use."""
        result = self.result()
        if self.cfg.result_json:
            write_json_atomic(self.cfg.result_json, result)
        return result

    def stopped_result(self) -> dict:
        """A signal ended the run: the verdict "stopped" at its t (unless the run had ended
        already), and the result written."""
        if not self.done:
            self.record.stopped(self.loop.stamp_ns / NS, self.cfg.duration)
        return self.write_result()

    def _publish_diagnostics(self):
        c = self.loop.counters
        wall = time.monotonic() - self._wall_start
        sim_t = self.loop.stamp_ns / NS
        level = DiagnosticStatus.OK
        if (
            c.wheel.total_rejected
            or c.rider.total_rejected
            or (self.deadlines.periods > self.deadlines.on_time)
        ):
            level = DiagnosticStatus.WARN
        if self.failed or (self.verdict is not None and self.verdict.kind != "balanced"):
            level = DiagnosticStatus.ERROR
        dl = self.deadlines if not self.lockstep else None
        median, p99, count = live_latency(self.latencies)
        pairs = [
            ("sim_time_s", f"{sim_t:.3f}"),
            ("real_time_factor", f"{sim_t / wall:.3f}" if wall else "nan"),
            ("verdict", self.verdict.line if self.verdict else "running"),
            ("accepted_wheel_torque", c.wheel.accepted),
            ("accepted_rider_torque", c.rider.accepted),
        ]
        pairs += [(f"rejected_wheel_torque_{k}", v) for k, v in c.wheel.rejected.items()]
        pairs += [(f"rejected_rider_torque_{k}", v) for k, v in c.rider.rejected.items()]
        pairs += [
            ("wheel_torque_timeouts", c.wheel_timeouts),
            ("rider_torque_timeouts", c.rider_timeouts),
            ("torque_latency_median_ms", f"{median:.3f}"),
            ("torque_latency_p99_ms", f"{p99:.3f}"),
            ("torque_latency_over", f"the last {count} answers"),
        ]
        if dl:
            pairs += [
                ("periods", dl.periods),
                ("periods_on_time", dl.on_time),
                ("periods_late", dl.late),
                ("periods_missed", dl.missed),
                ("lateness_max_ms", f"{max(dl.lateness) * 1e3:.3f}" if dl.late else "nan"),
            ]
        status = DiagnosticStatus(
            level=level,
            name="dicycle plant",
            hardware_id=self.get_fully_qualified_name(),
            message=self.failed or (self.verdict.line if self.verdict else "running"),
            values=[KeyValue(key=k, value=str(v)) for k, v in pairs],
        )
        arr = DiagnosticArray(status=[status])
        arr.header.stamp = to_time(self.loop.stamp_ns)
        self.diag_pub.publish(arr)

    def finish(self, stopped: bool) -> int:
        """After the run: stop taking commands, hand over the final state, write and say the
        verdict; the exit code is the verdict's (docs/verdicts.md). Stopped by a signal before
        the run ended: the result says how far it got (verdict "stopped"), and the exit code is
        0."""
        if stopped and not self.done:
            self.stop_taking_commands()
            self.get_logger().info(
                f"{self.stopped_result()['verdict_line']}; the run's account so far is its result"
            )
            return 0
        self.stop_taking_commands()
        self._publish_diagnostics()
        if not self.failed:
            self.flush_outputs()
            self.get_logger().info(self.finish_summary())
        result = self.write_result()
        for note in result["notes"]:
            self.get_logger().warn(note)
        self.get_logger().info(
            f"verdict: {result['verdict_line']} (exit code {result['exit_code']})"
        )
        return result["exit_code"]

    def close_csv(self) -> None:
        if self.csv:
            self.csv.close()


main = node_main(
    PlantNode,
    "plant",
    until=lambda node, _stop: node.done,
    finish=PlantNode.finish,
    close=PlantNode.close_csv,
)


if __name__ == "__main__":
    sys.exit(main())
