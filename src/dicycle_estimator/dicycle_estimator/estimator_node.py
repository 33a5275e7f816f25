"""Tilt estimator node: sensor_msgs/Imu in, tilt estimate and orientation out.

Subscribes  imu/data_raw (sensor_msgs/Imu, sensor-data QoS)
            wheel_encoder (sensor_msgs/JointState, optional: aids the Kalman filter)
Publishes   tilt (dicycle_msgs/TiltEstimate), imu/data (sensor_msgs/Imu with orientation)

Drops in where imu_tools' filters are used (imu/data_raw -> imu/data). All filtering is in
TiltTracker; this node converts messages, pairs each IMU sample with the encoder sample of
the same stamp (waiting at most ``encoder_wait`` of wall time), and publishes. The encoder is
a side input (executors.SideInput): taken when the Imu arrives, waited on only while an Imu
waits for it, and so is the timer that lets a sample go after ``encoder_wait``.
"""

from __future__ import annotations

import math
import sys
import time

from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Imu, JointState

from dicycle_common.cdr import light_types
from dicycle_common.executors import SideInput
from dicycle_common.log_throttle import LogThrottle
from dicycle_common.node_main import node_main
from dicycle_common.output_gate import OutputGate, parse_wait_readers
from dicycle_common.pairing import StampPairing
from dicycle_common.progress import counter as progress_counter
from dicycle_common.qos import reliable_input, reliable_output
from dicycle_common.ros_params import declare_from_table, refuse_live_changes
from dicycle_common.wire import publish_cdr, subscribe_cdr
from dicycle_msgs.msg import TiltEstimate

from .config import ESTIMATOR_PARAMETERS, SENSOR_PARAMETERS, EstimatorConfig
from .defaults import node_defaults
from .messages import imu_vectors, orientation_message, stamp_ns, tilt_message
from .tracker import TiltTracker


class EstimatorNode(Node):
    def __init__(self, **kwargs):
        super().__init__("estimator", **kwargs)
        self.progress = progress_counter()
        self._warn_encoder, self._warn_drop = LogThrottle(1.0), LogThrottle(1.0)
        table = {**SENSOR_PARAMETERS, **ESTIMATOR_PARAMETERS}
        values = declare_from_table(self, table, node_defaults("sensors.yaml", "estimator.yaml"))
        self.cfg = EstimatorConfig.from_values(values)
        self.tracker = TiltTracker(
            self.cfg.make_filter(aided=False), self.cfg.axes, self.cfg.max_gap
        )
        self.body_sensor = self.cfg.axes.quaternion()
        # None until decided: with the encoder enabled the first IMU sample waits up to
        # encoder_wait for its encoder sample, so a lockstep run starts aided deterministically
        self.wants_encoder = self.cfg.odometry is not None and self.cfg.filter == "kalman"
        self.pairing = StampPairing(
            self.cfg.encoder_wait
        )  # Imu with the axle speed [m/s] of its stamp
        self._resets_logged = 0
        self._rate_warned = False
        refuse_live_changes(self, "estimator parameters {names} are fixed; restart the node")
        reliable = reliable_input()
        self.tilt_pub = self.create_publisher(TiltEstimate, "tilt", reliable_output())
        self.imu_pub = self.create_publisher(Imu, "imu/data", reliable_output())
        self._reliable = reliable
        self.types = light_types(
            TiltEstimate
        )  # outputs as CDR of light messages (dicycle_common.wire)
        wanted = parse_wait_readers(values["wait_readers"], ("tilt", "imu/data"))
        self.gate = OutputGate(
            self, wanted, {"tilt": self.tilt_pub, "imu/data": self.imu_pub}, self._open_inputs
        )
        self.get_logger().info(
            f"estimator: {self.cfg.filter} filter, axes forward {self.cfg.axes.forward} "
            f"up {self.cfg.axes.up}"
        )

    # ---- inputs ---------------------------------------------------------------------------
    def _open_inputs(self):
        subscribe_cdr(self, Imu, "imu/data_raw", self._on_imu, qos_profile_sensor_data)
        if self.wants_encoder:
            self.encoder = SideInput(
                self,
                subscribe_cdr(self, JointState, "wheel_encoder", self._on_encoder, self._reliable),
            )
            self.flush_timer = self.create_timer(0.01, self._flush_expired)
            self.flush_timer.cancel()  # runs only while an Imu sample waits (_wait_for_encoder)
            self.flushing = False

    def _on_encoder(self, msg: JointState):
        if not msg.velocity or not math.isfinite(msg.velocity[0]):
            if self._warn_encoder.due():
                self.get_logger().warn("wheel_encoder message without a finite velocity: ignored")
            return
        if not self.pairing.present:
            self.tracker.replace_filter(self.cfg.make_filter(aided=True))
            self.get_logger().info(
                "wheel encoder received: Kalman filter now aided by the axle speed"
                + (" (tilt and bias carried over)" if self.pairing.present is False else "")
            )
        self._process_all(
            self.pairing.add_side(
                stamp_ns(msg.header.stamp),
                msg.velocity[0] * self.cfg.wheel_radius,
                time.monotonic(),
            )
        )
        self._wait_for_encoder()

    def _on_imu(self, msg: Imu):
        if not self.wants_encoder:
            self._process(msg, None)
            return
        self.encoder.take()  # the encoder samples that came before this Imu
        self._process_all(self.pairing.add(stamp_ns(msg.header.stamp), msg, time.monotonic()))
        self._wait_for_encoder()

    def _flush_expired(self):
        undecided = self.pairing.present is None
        ready = self.pairing.release(time.monotonic(), expire=True)
        if undecided and self.pairing.present is False:
            self.get_logger().info(
                f"no wheel_encoder within encoder_wait = {self.cfg.encoder_wait} s "
                "of the first IMU sample: IMU-only until one arrives"
            )
        self._process_all(ready)
        self._wait_for_encoder()

    def _wait_for_encoder(self):
        waiting = self.pairing.waiting
        self.encoder.wait_for(waiting)
        if waiting != self.flushing:
            self.flushing = waiting
            (self.flush_timer.reset if waiting else self.flush_timer.cancel)()

    def _process_all(self, ready):
        for msg, speed in ready:
            self._process(msg, speed)

    # ---- filtering and outputs ------------------------------------------------------------
    def _process(self, msg: Imu, speed):
        counters = self.tracker.counters
        dropped = counters.dropped
        est = self.tracker.process(stamp_ns(msg.header.stamp), *imu_vectors(msg), speed)
        if counters.dropped != dropped and self._warn_drop.due():
            self.get_logger().warn(
                f"dropped an Imu sample: {self.tracker.last_drop_reason} "
                f"({counters.dropped} dropped so far)"
            )
        if counters.resets != self._resets_logged:
            self._resets_logged = counters.resets
            self.get_logger().info(
                f"filter reset (time jump or gap) at stamp {msg.header.stamp.sec}."
                f"{msg.header.stamp.nanosec:09d}; {counters.resets} resets so far"
            )
        mismatch = getattr(self.tracker.filter, "rate_mismatch", None)
        if mismatch and not self._rate_warned:
            self._rate_warned = True
            self.get_logger().warn(
                f"Imu samples arrive at {1.0 / mismatch[1]:.1f} Hz, not sample_rate = "
                f"{1.0 / mismatch[0]:.1f} Hz: the Kalman noise model now follows the "
                "samples' rate; set sample_rate to silence this"
            )
        if est is None:
            return
        publish_cdr(self.tilt_pub, tilt_message(msg, est, self.tracker, self.types))
        self.progress.tick()
        if self.imu_pub.get_subscription_count():  # off the control loop: only for readers
            publish_cdr(self.imu_pub, orientation_message(msg, est, self.body_sensor))


main = node_main(EstimatorNode, "estimator")


if __name__ == "__main__":
    sys.exit(main())
