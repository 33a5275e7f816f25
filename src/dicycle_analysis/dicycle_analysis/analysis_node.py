"""Live analysis: swing frequency of the tilt and the resonance margins (paper 3.4.1, 2.5).

Subscribes  tilt (dicycle_msgs/TiltEstimate) | state (dicycle_msgs/PlantState) | imu/data_raw
            (sensor_msgs/Imu), by ``source``
Publishes   swing_frequency (dicycle_msgs/SwingFrequency), resonance_margin
            (dicycle_msgs/ResonanceMargin), at ``publish_rate`` once the window holds a spectrum

Same code path as the offline report (pipeline.py): a bag replayed into this node yields the
numbers the report computes from the bag.
"""
from __future__ import annotations

import math
import sys

import rclpy
from dicycle_msgs.msg import PlantState, ResonanceMargin, SwingFrequency, TiltEstimate
from dicycle_plant.executors import spin
from dicycle_plant.params import ParameterError
from dicycle_plant.ros_params import declare_from_table, package_defaults, refuse_live_changes
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import Imu

from .pipeline import SIGNALS, ImuTilt, SwingAnalyzer, margins_for, rate_at_zero_crossings, tilt_sample
from .spectrum import SpectrumError

PARAMETERS = {
    "source": (str, "", "'tilt' (estimator), 'state' (ground truth) or 'imu' (raw sensor_msgs/Imu)", None, None),
    "body": (str, "", "with source 'state': 'frame' or 'rider'", None, None),
    "signal": (str, "", "'tilt', 'tilt_rate' or 'tilt_accel'", None, None),
    "window": (float, "s", "sliding window of samples", 2.0, 3600.0),
    "segment": (float, "s", "Welch segment length (resolution = 1 / segment)", 0.5, 3600.0),
    "f_min": (float, "Hz", "lowest swing frequency searched", 0.0, 100.0),
    "f_max": (float, "Hz", "highest swing frequency searched", 0.01, 500.0),
    "publish_rate": (float, "Hz", "output rate", 0.01, 100.0),
    "rider": (str, "", "Table 1 subject A-G, for the margins", None, None),
    "k1": (float, "A/rad", "controller k1, for the margins", -1e5, 1e5),
    "k3": (float, "A·s/rad", "controller k3, for the margins", -1e5, 1e5),
    "torque_constant": (float, "N·m/A", "controller k, for the margins", 1e-6, 1e4),
    "theta_dot0_from_data": (bool, "", "take theta_dot0 from the window's zero crossings (else 0)", None, None),
}
MSGTYPES = {"tilt": ("tilt", TiltEstimate, "dicycle_msgs/msg/TiltEstimate"),
            "state": ("state", PlantState, "dicycle_msgs/msg/PlantState"),
            "imu": ("imu/data_raw", Imu, "sensor_msgs/msg/Imu")}


class AnalysisNode(Node):

    def __init__(self, **kwargs):
        super().__init__("analysis", **kwargs)
        v = declare_from_table(self, PARAMETERS, package_defaults("dicycle_analysis", "analysis.yaml"))
        refuse_live_changes(self, "analysis parameters {names} are fixed; restart the node")
        if v["source"] not in MSGTYPES:
            raise ParameterError(f"source must be one of {sorted(MSGTYPES)}, got {v['source']!r}")
        if v["signal"] not in SIGNALS:
            raise ParameterError(f"signal must be one of {SIGNALS}, got {v['signal']!r}")
        if v["f_min"] >= v["f_max"]:
            raise ParameterError(f"f_min ({v['f_min']} Hz) must be below f_max ({v['f_max']} Hz)")
        self.v = v
        self.analyzer = SwingAnalyzer(v["window"], v["segment"], v["f_min"], v["f_max"])
        topic, cls, self.msgtype = MSGTYPES[v["source"]]
        # deep queue: a replayed bag arrives faster than real time
        qos = qos_profile_sensor_data if v["source"] == "imu" else QoSProfile(
            depth=5000, reliability=ReliabilityPolicy.RELIABLE)
        self.create_subscription(cls, topic, self._on_message, qos)
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.swing_pub = self.create_publisher(SwingFrequency, "swing_frequency", reliable)
        self.margin_pub = self.create_publisher(ResonanceMargin, "resonance_margin", reliable)
        self.create_timer(1.0 / v["publish_rate"], self._publish)
        self.dropped = 0
        self.imu = ImuTilt() if v["source"] == "imu" else None
        self.imu_axes_logged = False

    def _on_message(self, msg):
        if self.imu is not None:                 # the mount from the first samples (ImuTilt)
            samples = self.imu.add(msg)
            if self.imu.axes is not None and not self.imu_axes_logged:
                self.imu_axes_logged = True
                self.get_logger().info(f"imu mount from gravity: {self.imu.axes.forward} forward, "
                                       f"{self.imu.axes.up} up")
        else:
            samples = [tilt_sample(self.msgtype, msg, self.v["body"])]
        for sample in samples:
            if sample is None or not math.isfinite(sample[1]):
                self.dropped += 1
                continue
            self.analyzer.add(*sample)

    def _publish(self):
        if len(self.analyzer.samples) < 16:
            return
        try:
            est = self.analyzer.estimate(self.v["signal"])
        except SpectrumError as err:
            self.get_logger().warn(f"no spectrum yet: {err}", throttle_duration_sec=5.0)
            return
        stamp = self.analyzer.samples[-1][0]
        out = SwingFrequency(signal=f"{self.v['signal']}:{self.v['source']}", frequency=est.frequency,
                             frequency_uncertainty=est.uncertainty, confidence=est.confidence,
                             peak_power=est.peak_power, resolution=est.resolution, window=est.window,
                             sample_count=est.samples)
        out.header.stamp.sec, out.header.stamp.nanosec = int(stamp), int(round((stamp % 1) * 1e9)) % 1_000_000_000
        self.swing_pub.publish(out)
        t, x, r = self.analyzer.arrays()
        td0 = rate_at_zero_crossings(t, x, r) if self.v["theta_dot0_from_data"] else 0.0
        m = margins_for({"rider": self.v["rider"]}, {"k1": self.v["k1"], "k3": self.v["k3"],
                                                     "torque_constant": self.v["torque_constant"]},
                        td0 if math.isfinite(td0) else 0.0)
        self.margin_pub.publish(margin_message(m, out.header, "parameters"))


def margin_message(m, header, source: str) -> ResonanceMargin:
    out = ResonanceMargin(theta_dot0=m.theta_dot0, k1_prime=m.k1_prime, k3_prime=m.k3_prime, stable=m.stable,
                          pole_real=[float(p.real) for p in m.poles], pole_imag=[float(p.imag) for p in m.poles],
                          natural_frequency=m.natural_frequency, damping_ratio=m.damping_ratio, resonant=m.resonant,
                          resonant_frequency=m.resonant_frequency, resonant_peak_gain=m.resonant_peak_gain,
                          k1_bound_printed=m.k1_bound_printed, k1_bound_corrected=m.k1_bound_corrected,
                          k3_bound_printed=m.k3_bound_printed, k3_bound_corrected=m.k3_bound_corrected,
                          k1_margin=m.k1_prime - m.k1_bound_corrected,
                          k3_margin=m.k3_prime - m.k3_bound_corrected, source=source)
    out.header = header
    return out


def main(args=None):
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = AnalysisNode()
        spin(node)
    except ParameterError as err:
        print(f"analysis: bad parameter: {err}", file=sys.stderr)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
