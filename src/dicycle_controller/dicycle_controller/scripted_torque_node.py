"""Scripted wheel torque: answers every plant state with a torque stamped with that state's stamp.

Subscribes  state (dicycle_msgs/PlantState)
Publishes   wheel_torque (dicycle_msgs/WheelTorque)
Optionally writes every received state to a CSV file (``record_csv``).
"""
from __future__ import annotations

import sys

from dicycle_msgs.msg import PlantState, WheelTorque
from dicycle_plant.params import ParameterError
from dicycle_plant.ros_params import declare_from_table, package_defaults
from dicycle_plant.summary import StateCsvWriter
from dicycle_plant.node_main import run_node
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

from .law import BalanceGains, GainError
from .scripted import TorqueScript

PARAMETERS = {
    "profile": (str, "", "'balance', 'zero', 'constant' or 'sine'", None, None),
    "k1": (float, "A/rad", "current per tilt", -1e5, 1e5),
    "k2": (float, "A/rad^3", "current per tilt cubed", -1e5, 1e5),
    "k3": (float, "A·s/rad", "current per tilt rate", -1e5, 1e5),
    "k4": (float, "A·s/rad", "current per wheel rate", -1e5, 1e5),
    "torque_constant": (float, "N·m/A", "wheel torque per motor current k", 1e-6, 1e4),
    "max_current": (float, "A", "motor current limit", 1e-6, 1e4),
    "max_torque": (float, "N·m", "wheel torque limit", 1e-6, 1e4),
    "amplitude": (float, "N·m", "constant torque or sine amplitude", -1e4, 1e4),
    "frequency": (float, "Hz", "sine frequency", 0.0, 1e3),
    "record_csv": (str, "", "CSV file for every received state, '' = none", None, None),
    "command_token": (int, "-", "WheelTorque token, as the plant's command_token", 0, 2 ** 63 - 1),
}



class ScriptedTorqueNode(Node):

    def __init__(self, **kwargs):
        super().__init__("scripted_torque", **kwargs)
        v = declare_from_table(self, PARAMETERS,
                               package_defaults("dicycle_controller", "scripted_torque.yaml"))
        try:
            gains = BalanceGains(v["k1"], v["k2"], v["k3"], v["k4"], v["torque_constant"],
                                 v["max_current"], v["max_torque"])
            self.script = TorqueScript(v["profile"], gains, v["amplitude"], v["frequency"])
        except (GainError, ValueError) as err:
            raise ParameterError(str(err)) from err
        qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
        self.pub = self.create_publisher(WheelTorque, "wheel_torque", qos)
        self.create_subscription(PlantState, "state", self._on_state, qos)
        self._csv = StateCsvWriter(v["record_csv"]) if v["record_csv"] else None
        self.answered = 0
        self.token = v["command_token"]

    def _on_state(self, msg: PlantState):
        t = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        tau = self.script.torque(t, msg.pitch, msg.pitch_rate, msg.phi_dot)
        out = WheelTorque(torque=tau, motor_current=tau / self.script.gains.torque_constant,
                          token=self.token)
        out.header = msg.header
        self.pub.publish(out)
        self.answered += 1
        if self._csv:
            self._csv.write(msg)

    def close(self):
        if self._csv:
            self._csv.close()


def main(args=None):
    return run_node("scripted_torque", ScriptedTorqueNode, close=lambda node: node.close(), args=args)


if __name__ == "__main__":
    sys.exit(main())
