"""Balance controller node: the paper's law under the Segway operating rules.

Subscribes  tilt (dicycle_msgs/TiltEstimate), wheel_encoder (sensor_msgs/JointState),
            mat_pressed (std_msgs/Bool: all rider sensors loaded or none), mat_load
            (std_msgs/UInt8: the
            number of rider-detect sensors loaded), rider_torque (dicycle_msgs/RiderTorque, pedal
            torque),
            /clock (rosgraph_msgs/Clock, subscribed only while the estimate is stale)
Publishes   wheel_torque (dicycle_msgs/WheelTorque), controller_status
(dicycle_msgs/ControllerStatus)
Service     ~/set_power (std_srvs/SetBool): the power switch

Each estimate is answered with a torque stamped with the estimate's stamp (lockstep: the
plant integrates that period with it). While no estimate arrives for estimate_timeout (wall),
the watchdog moves the supervisor to SAFE_STOP and the node answers the plant's /clock
instead, ramping the torque to 0, so the rest of the graph keeps running. The /clock
subscription exists only while the estimate is stale: on a healthy loop it would wake the
node every period for nothing (measured: 15 % of the lockstep loop rate). For the same reason
the wheel encoder is a side input (executors.SideInput): taken when the tilt arrives, and
waited on for itself only while a tilt waits for it or the estimate is stale.
"""

from __future__ import annotations

import math
import sys
import time

from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, UInt8
from std_srvs.srv import SetBool

from dicycle_common.audit import live_change_line
from dicycle_common.cdr import light_types
from dicycle_common.controller_states import BALANCED
from dicycle_common.errors import ParameterError
from dicycle_common.executors import SideInput
from dicycle_common.node_main import node_main
from dicycle_common.output_gate import OutputGate, parse_wait_readers
from dicycle_common.pairing import StampPairing
from dicycle_common.progress import counter as progress_counter
from dicycle_common.qos import reliable_input, reliable_output
from dicycle_common.ros_params import declare_from_table, package_defaults
from dicycle_common.wire import publish_cdr, subscribe_cdr
from dicycle_msgs.msg import ControllerStatus, RiderTorque, TiltEstimate, WheelTorque

from .controller import BalanceController
from .controller_config import LIVE, PARAMETERS, ControllerNodeConfig, settings_from_values
from .messages import status_message, torque_message

NS = 1_000_000_000


def stamp_ns(stamp) -> int:
    return stamp.sec * NS + stamp.nanosec


class ControllerNode(Node):
    def __init__(self, **kwargs):
        super().__init__("controller", **kwargs)
        self.progress = progress_counter()
        self.last_command_stamp_ns = 0  # the sim time of the last command, for the audit
        self.values = declare_from_table(
            self, PARAMETERS, package_defaults("dicycle_controller", "controller.yaml")
        )
        self.cfg = ControllerNodeConfig.from_values(self.values)  # raises ParameterError
        self.core = BalanceController(self.cfg.settings)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.mat = self.cfg.mat_default  # True/False (all or none) or a count of loaded sensors
        self.pedal_torque = 0.0
        # each estimate with the (speed [m/s], phi_dot [rad/s]) of its stamp
        self.pairing = StampPairing(self.cfg.encoder_wait)
        self.latest_speed = (0.0, 0.0)
        self.last_estimate_wall = None
        self.last_theta = math.nan
        self.answered_clock = None
        self.last_state = None
        self.plant_seen = False  # a wheel_torque reader was matched once
        self.run_over = False

        reliable = self.reliable = reliable_input()
        # the loop's messages as CDR bytes of light messages (dicycle_common.wire)
        self.types = light_types(WheelTorque, ControllerStatus)
        self.torque_pub = self.create_publisher(WheelTorque, "wheel_torque", reliable_output())
        self.status_pub = self.create_publisher(
            ControllerStatus, "controller_status", reliable_output()
        )
        wanted = parse_wait_readers(
            self.values["wait_readers"], ("wheel_torque", "controller_status")
        )
        self.encoder = None  # SideInput, once the inputs are open
        self.clock_sub = None  # /clock, only while the estimate is stale
        self.gate = OutputGate(
            self,
            wanted,
            {"wheel_torque": self.torque_pub, "controller_status": self.status_pub},
            self._open_inputs,
        )
        self.create_subscription(Bool, "mat_pressed", self._on_mat, reliable)
        self.create_subscription(UInt8, "mat_load", self._on_mat_load, reliable)
        self.create_subscription(RiderTorque, "rider_torque", self._on_rider, reliable)
        self.create_service(SetBool, "~/set_power", self._on_set_power)
        self.watchdog_period = 0.02
        self.create_timer(self.watchdog_period, self._watchdog)
        self.get_logger().info(
            f"controller: {self.cfg.settings.mode} mode, k1..k4 = "
            f"{self.cfg.settings.gains.k1:g}, {self.cfg.settings.gains.k2:g}, "
            f"{self.cfg.settings.gains.k3:g}, {self.cfg.settings.gains.k4:g}"
        )

    # ---- parameters -----------------------------------------------------------------------
    def _on_set_parameters(self, params):
        changed = {p.name: p.value for p in params if p.name != "use_sim_time"}
        if changed and not self.cfg.live_tuning:
            return SetParametersResult(
                successful=False,
                reason=f"live tuning is off for this run (live_tuning false, graph.py "
                f"--no-live-tuning): {sorted(changed)} not changed",
            )
        fixed = sorted(set(changed) - set(LIVE))
        if fixed:
            return SetParametersResult(
                successful=False, reason=f"{fixed} are fixed; restart the controller"
            )
        try:
            settings = settings_from_values({**self.values, **changed})
        except ParameterError as err:
            return SetParametersResult(successful=False, reason=str(err))
        t = self.last_command_stamp_ns / NS
        for name, value in changed.items():  # the audit: one line each (dicycle_common.audit)
            self.get_logger().info(live_change_line(t, name, value, self.values[name]))
        self.values.update(changed)
        self.core.reconfigure(settings)
        return SetParametersResult(successful=True)

    # ---- inputs ---------------------------------------------------------------------------
    def _open_inputs(self):
        subscribe_cdr(self, TiltEstimate, "tilt", self._on_tilt, self.reliable)
        self.encoder = SideInput(
            self, subscribe_cdr(self, JointState, "wheel_encoder", self._on_encoder, self.reliable)
        )

    def _wait_for_encoder(self):
        """Each encoder sample as it comes while a tilt waits for one or the estimate is stale (the
        watchdog's commands use the latest speed), else taken with the next tilt."""
        if self.encoder is not None:
            self.encoder.wait_for(self.pairing.waiting or self.clock_sub is not None)

    def _on_mat(self, msg: Bool):
        self.mat = bool(msg.data)

    def _on_mat_load(self, msg: UInt8):
        self.mat = int(msg.data)

    def _on_rider(self, msg: RiderTorque):
        self.pedal_torque = msg.pedal_torque if math.isfinite(msg.pedal_torque) else 0.0

    def _on_encoder(self, msg: JointState):
        if not msg.velocity:
            return
        phi_dot = msg.velocity[0]
        self.latest_speed = (phi_dot * self.cfg.wheel_radius, phi_dot)
        self._control_all(
            self.pairing.add_side(stamp_ns(msg.header.stamp), self.latest_speed, time.monotonic())
        )
        self._wait_for_encoder()

    def _on_tilt(self, msg: TiltEstimate):
        self.last_estimate_wall = time.monotonic()
        if self.clock_sub is not None:
            self.destroy_subscription(self.clock_sub)
            self.clock_sub = None
        self.encoder.take()  # the encoder samples that came before this tilt
        self._control_all(
            self.pairing.add(stamp_ns(msg.header.stamp), msg, self.last_estimate_wall)
        )
        self._wait_for_encoder()

    def _release_expired(self):
        undecided = self.pairing.present is None
        ready = self.pairing.release(time.monotonic(), expire=True)
        if undecided and self.pairing.present is False:
            self.get_logger().info(
                f"no wheel_encoder within encoder_wait = {self.cfg.encoder_wait} s: "
                "wheel speed taken as 0 until one arrives (k4 and push-back need it)"
            )
        self._control_all(ready)
        self._wait_for_encoder()

    def _control_all(self, ready):
        for msg, speed in ready:
            self._control(msg, *(speed if speed is not None else self.latest_speed))

    def _on_set_power(self, request, response):
        response.success, response.message = self.core.power(
            request.data, self.last_theta, self.mat
        )
        self.get_logger().info(
            f"power {'on' if request.data else 'off'} request: {response.message}"
        )
        return response

    # ---- control --------------------------------------------------------------------------
    def _control(self, msg: TiltEstimate, speed: float, phi_dot: float):
        self.last_theta = msg.theta
        cmd, power = self.core.answer_estimate(
            stamp_ns(msg.header.stamp) / NS,
            msg.theta,
            msg.theta_rate,
            speed,
            phi_dot,
            self.mat,
            self.pedal_torque,
            self.cfg.auto_power_on,
        )
        if power is not None:
            accepted, reason = power
            (self.get_logger().info if accepted else self.get_logger().warn)(
                f"auto power-on: {reason}"
            )
        self._publish(msg.header, cmd, speed)
        if 0.0 < self.cfg.run_end <= stamp_ns(msg.header.stamp) / NS and not self.run_over:
            # the plant's last state is answered: what follows is the graph shutting down, not a
            # stale estimate
            self.run_over = True
            self.get_logger().info(
                f"answered the run's last state (t = {self.cfg.run_end:g} s): run over"
            )

    def _watchdog(self):
        self._release_expired()
        if self.run_over:
            return
        if self.clock_sub is None and self._stale():
            # the lockstep plant re-sends its waiting state and clock every resend_period
            self.clock_sub = subscribe_cdr(
                self, Clock, "/clock", self._on_clock, self.reliable, signed=False
            )
            self._wait_for_encoder()
        if self.core.supervisor.state in BALANCED and self._stale() and self._plant_gone():
            # the run is over, not the estimator: the plant stopped taking commands
            if not self.run_over:
                self.run_over = True
                self.get_logger().info(
                    "the plant stopped taking wheel_torque: run over, no more commands"
                )
            return
        if self.core.supervisor.state in BALANCED and self._stale():
            cmd = self.core.command(
                self.core._last_t or 0.0,
                math.nan,
                math.nan,
                False,
                *self.latest_speed,
                self.mat,
                self.pedal_torque,
            )
            self.get_logger().error(
                f"watchdog: {cmd.reason}; torque ramps to 0 over "
                f"{self.core.settings.rules.safe_ramp_time} s"
            )
            # stamped with the last control instant (sim time), like every other status
            last = self.core._last_t or 0.0
            stamp = self.types.WheelTorque().header.stamp
            stamp.sec, stamp.nanosec = int(last), int(round((last % 1.0) * 1e9)) % NS
            self._publish_status(stamp, cmd, self.latest_speed[0])

    def _plant_gone(self) -> bool:
        """No reader of wheel_torque is matched any more, after one was (the plant ended its
        run)."""
        matched = self.torque_pub.get_subscription_count()
        self.plant_seen = self.plant_seen or matched > 0
        return self.plant_seen and matched == 0

    def _stale(self) -> bool:
        return (
            self.last_estimate_wall is not None
            and time.monotonic() - self.last_estimate_wall
            > self.core.settings.rules.estimate_timeout
        )

    def _on_clock(self, msg: Clock):
        """With a stale estimate, answer the plant's periods so the graph keeps running."""
        ns = stamp_ns(msg.clock)
        if not self._stale() or ns == self.answered_clock:
            return
        self.answered_clock = ns
        cmd = self.core.command(
            ns / NS, math.nan, math.nan, False, *self.latest_speed, self.mat, self.pedal_torque
        )
        header = self.types.WheelTorque().header
        header.stamp = msg.clock
        self._publish(header, cmd, self.latest_speed[0])

    # ---- outputs --------------------------------------------------------------------------
    def _publish(self, header, cmd, speed):
        self.last_command_stamp_ns = header.stamp.sec * NS + header.stamp.nanosec
        publish_cdr(
            self.torque_pub, torque_message(header, cmd, self.cfg.command_token, self.types)
        )
        self.progress.tick()
        self._publish_status(header.stamp, cmd, speed)

    def _publish_status(self, stamp, cmd, speed):
        if cmd.state != self.last_state:
            self.get_logger().info(f"state {cmd.state_name}: {cmd.reason}")
            self.last_state = cmd.state
        if not self.status_pub.get_subscription_count():  # off the control loop: only for readers
            return
        age = (
            time.monotonic() - self.last_estimate_wall
            if self.last_estimate_wall is not None
            else math.inf
        )
        publish_cdr(self.status_pub, status_message(stamp, cmd, self.core, age, speed, self.types))


main = node_main(ControllerNode, "controller")


if __name__ == "__main__":
    sys.exit(main())
