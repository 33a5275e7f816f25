"""Simulated IMU node: one ADXL335 + LISY300AL on the frame or the rider's waistband.

Subscribes  state (dicycle_msgs/PlantState, ground truth)
Publishes   imu/data_raw (sensor_msgs/Imu, reliable: it serves sensor-data (best-effort) readers
            and lets a recorder keep every sample), and on the frame instance
            wheel_encoder (sensor_msgs/JointState: wheel angle [rad], speed [rad/s])

One sample per plant state, stamped with the state's stamp. A re-sent state (the lockstep
plant waiting for a torque) is answered with the same sample again, not a new noise draw.
While no reader is matched, states wait unsampled, as bytes (backlog.py), and are sampled in
order when a reader appears or LIMIT of them wait: the samples are the same. Then the node also
takes its states at the executor's slow polls (every 0.1 s, all that wait: executors.set_polled),
not each as it arrives; a reader is served from the first poll after it matched.
"""

from __future__ import annotations

import sys

from rclpy.node import Node
from sensor_msgs.msg import Imu, JointState

from dicycle_common.auth import loop_auth
from dicycle_common.cdr import CdrError, decoder, header_stamp, light_types, serialize
from dicycle_common.executors import set_polled
from dicycle_common.log_throttle import LogThrottle
from dicycle_common.node_main import node_main
from dicycle_common.output_gate import OutputGate
from dicycle_common.progress import counter as progress_counter
from dicycle_common.qos import off_loop_input, reliable_output
from dicycle_common.ros_params import declare_from_table, refuse_live_changes
from dicycle_msgs.msg import PlantState

from .backlog import Backlog
from .config import IMU_PARAMETERS, SENSOR_PARAMETERS, ImuNodeConfig
from .defaults import node_defaults
from .imu import SensorHead
from .messages import encoder_message, imu_message_builder
from .sensors import SensorError


class ImuNode(Node):
    def __init__(self, **kwargs):
        super().__init__("imu", **kwargs)
        self.progress = progress_counter()
        self.auth = loop_auth()
        self._warn_cdr, self._warn_sensor = LogThrottle(1.0), LogThrottle(1.0)
        table = {**SENSOR_PARAMETERS, **IMU_PARAMETERS}
        values = declare_from_table(self, table, node_defaults("sensors.yaml", "imu.yaml"))
        self.cfg = ImuNodeConfig.from_values(values)
        self.head = SensorHead(self.cfg.imu, self.cfg.mount, self.cfg.encoder)
        self.accel_var = self.cfg.imu.accel_variance()
        self.rate_var = self.cfg.imu.gyro_variance()
        refuse_live_changes(self, "imu parameters {names} are fixed; restart the node")
        # the frame IMU's output is waited for, the rider's is not: both queue what the plant keeps
        reliable = off_loop_input()
        self.pub = self.create_publisher(Imu, "imu/data_raw", reliable_output())
        self.imu_topic = self.pub.topic_name  # resolved once: what the code covers
        self.enc_pub = (
            self.create_publisher(JointState, "wheel_encoder", reliable_output())
            if self.cfg.publish_encoder
            else None
        )
        self.enc_topic = self.enc_pub.topic_name if self.enc_pub is not None else ""
        # subscribes to state (the plant's start gate counts it) once its outputs have their
        # readers
        self.gate = OutputGate(
            self,
            self.cfg.wait_readers,
            {"imu/data_raw": self.pub, "wheel_encoder": self.enc_pub},
            lambda: self._subscribe_state(reliable),
        )
        # the loop's messages go out as CDR bytes of light messages (dicycle_common.wire)
        self.types = light_types(Imu, JointState)
        self.build_imu = imu_message_builder(
            self.cfg.frame_id, self.accel_var, self.rate_var, self.types
        )
        self._decode = decoder(PlantState).decode
        self.backlog = Backlog(self._sample)
        self._last_stamp = None  # of the newest state taken [(sec, nanosec)]
        self._last_sample = self._last_msgs = None
        self.published = 0
        self.get_logger().info(
            f"imu on the {self.cfg.mount.body} at {self.cfg.mount.distance:g} m, seed "
            f"{self.cfg.imu.seed}, "
            f"{self.cfg.imu.rate:g} Hz, frame_id {self.cfg.frame_id}"
        )

    def _subscribe_state(self, qos) -> None:
        self.state_topic = self.resolve_topic_name("state")  # what the code covers
        self.state_sub = self.create_subscription(
            PlantState, "state", self._on_state, qos, raw=True
        )

    def _on_state(self, data: bytes):
        """A state's CDR bytes: kept for sampling; sampled now, and published, if a reader
        waits. A state without the run's code is refused (counted: dicycle_common.auth)."""
        data = self.auth.check(self.state_topic, data)
        if data is None:
            return
        stamp = header_stamp(data)
        if stamp is None:
            self._sample(data)  # says why the bytes are no PlantState
            return
        if stamp != self._last_stamp:  # a re-sent state is answered with its sample again
            self._last_stamp = stamp
            self.progress.tick()
            self.backlog.add(data)
        imu_readers = self.pub.get_subscription_count()
        encoder_readers = self.enc_pub.get_subscription_count() if self.enc_pub is not None else 0
        # a wake-up per state costs more than its take; with nobody reading, states can wait a poll
        set_polled(self, self.state_sub, not (imu_readers or encoder_readers))
        if (imu_readers or encoder_readers) and self.backlog.drain() is not None:
            self._publish(imu_readers, encoder_readers)

    def _sample(self, data: bytes):
        """Sample one state (bytes); the sample, or None (the node warns and publishes nothing)."""
        try:
            state = self._decode(data)
            accel, gyro, angle, speed = self.head.sample(state)
        except CdrError as err:
            if self._warn_cdr.due():
                self.get_logger().warn(
                    f"state: dropped a message that is not PlantState CDR: {err}"
                )
            return None
        except SensorError as err:
            stamp = (state.header.stamp.sec, state.header.stamp.nanosec)
            if self._warn_sensor.due():
                self.get_logger().warn(f"state at {stamp} not sampled: {err}")
            return None
        self._last_sample, self._last_msgs = (state.header.stamp, accel, gyro, angle, speed), None
        return self._last_sample

    def _messages(self):
        """(Imu, JointState or None) of the last sample as CDR bytes, built once, when a reader
        first wants them."""
        if self._last_msgs is None:
            stamp, accel, gyro, angle, speed = self._last_sample
            sign = self.auth.sign
            self._last_msgs = (
                sign(self.imu_topic, serialize(self.build_imu(stamp, accel, gyro))),
                sign(self.enc_topic, serialize(encoder_message(stamp, angle, speed, self.types)))
                if self.enc_pub is not None
                else None,
            )
        return self._last_msgs

    def _publish(self, imu_readers: int, encoder_readers: int):
        # built and published only for readers (the rider's Imu has none in the default graph)
        if encoder_readers:
            self.enc_pub.publish(self._messages()[1])
        if imu_readers:
            self.pub.publish(self._messages()[0])
            self.published += 1


main = node_main(ImuNode, "imu")


if __name__ == "__main__":
    sys.exit(main())
