"""Foxglove bridge: the graph's topics live in Foxglove, and a person's rider torque back.

Subscribes  every dicycle topic of ``topics`` (raw CDR, best effort: a slow viewer never holds
            the loop back)
Serves      a Foxglove WebSocket (Foxglove SDK) on ``host``:``port``, 127.0.0.1 by default so
            nothing beyond this machine reaches it: one channel per topic, CDR with its ros2msg
            definition (the .msg files' units included), so Foxglove decodes every field
Publishes   rider_torque (dicycle_msgs/RiderTorque), source ``foxglove:<client id>``, stamped
            with the node's clock (sim time in the graph), from a client that publishes on
            /rider_torque (client_input.py: Publish panel RiderTorque or Teleop panel Twist)

The plant takes that torque only when ``foxglove:*`` is among its ``rider_sources`` (graph.py
--with foxglove declares it), and applies its own range and staleness rules to it as to any
rider. A client channel on any other topic is refused with a status message the client sees.
"""

from __future__ import annotations

import sys
import threading
import time

import foxglove
from foxglove import Channel, Schema
from foxglove.websocket import Capability, ServerListener, StatusLevel
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

from dicycle_analysis.bags import DICYCLE_TOPICS, dicycle_typestore, message_class
from dicycle_analysis.msgdefs import message_definition
from dicycle_common.auth import strip
from dicycle_common.errors import ParameterError
from dicycle_common.log_throttle import LogThrottle
from dicycle_common.node_main import node_main
from dicycle_common.ros_params import declare_from_table, package_defaults, refuse_live_changes
from dicycle_msgs.msg import RiderTorque

from .client_input import ClientBudget, ClientInputError, accept_channel, decode

RIDER_TOPIC = "rider_torque"
PARAMETERS = {
    "host": (
        str,
        "",
        "address the WebSocket server binds to; 127.0.0.1 keeps it on this machine, "
        "0.0.0.0 opens it to the network",
        None,
        None,
    ),
    "port": (
        int,
        "",
        "TCP port of the WebSocket server (0: any free port, logged and written to port_file)",
        0,
        65535,
    ),
    "topics": (str, "", "comma-separated topics served, '' = every dicycle topic", None, None),
    "port_file": (
        str,
        "",
        "file the bound port is written to once the server listens ('' = none)",
        None,
        None,
    ),
}


class _Listener(ServerListener):
    """The server's callbacks (its own thread): client channels in, rider torques out."""

    def __init__(self, node: "FoxgloveBridgeNode"):
        self.node = node
        self.channels = {}  # (client id, client channel id) -> client_input.ClientChannel
        self.budget = ClientBudget()  # size and rate bounds of each client's messages
        self.lock = threading.Lock()

    def on_client_advertise(self, client, channel) -> None:
        try:
            accepted = accept_channel(
                channel.topic, channel.encoding, channel.schema_name, RIDER_TOPIC
            )
        except ClientInputError as err:
            self.node.refuse(client, str(err))
            return
        with self.lock:
            self.channels[(client.id, channel.id)] = accepted
        self.node.get_logger().info(
            f"client {client.id} publishes rider torque on {accepted.topic} "
            f"({accepted.schema_name}, {accepted.encoding})"
        )

    def on_client_unadvertise(self, client, client_channel_id: int) -> None:
        with self.lock:
            self.channels.pop((client.id, client_channel_id), None)

    def on_message_data(self, client, client_channel_id: int, data: bytes) -> None:
        with self.lock:
            channel = self.channels.get((client.id, client_channel_id))
            over = self.budget.admit(client.id, len(data), time.monotonic())
        if channel is None:
            return  # a refused channel: the client was told when it advertised
        if over is not None:
            self.node.refuse(client, f"{channel.topic}: {over}")
            return
        try:
            rider = decode(channel, data, self.node.typestore)
        except ClientInputError as err:
            self.node.refuse(client, str(err))
            return
        self.node.publish_rider(client.id, rider)


class FoxgloveBridgeNode(Node):
    def __init__(self, **kwargs):
        super().__init__("foxglove", **kwargs)
        self._warn_refused = LogThrottle(1.0)
        self._status_refused = {}  # reason's kind -> LogThrottle: a flood gets 5 statuses a s
        v = declare_from_table(
            self, PARAMETERS, package_defaults("dicycle_foxglove", "foxglove.yaml")
        )
        refuse_live_changes(self, "foxglove parameters {names} are fixed; restart the node")
        wanted = [t.strip() for t in v["topics"].split(",") if t.strip()] or list(DICYCLE_TOPICS)
        unknown = [t for t in wanted if t not in DICYCLE_TOPICS]
        if unknown:
            raise ParameterError(
                f"topics {unknown} are not dicycle topics; known: {sorted(DICYCLE_TOPICS)}"
            )
        self.typestore = dicycle_typestore()
        self.published = 0
        self.refused = 0
        self.server = None
        self.rider_pub = self.create_publisher(RiderTorque, RIDER_TOPIC, QoSProfile(depth=10))
        self.fox_context = foxglove.Context()
        self.listener = _Listener(self)
        try:
            self.server = foxglove.start_server(
                name="dicycle",
                host=v["host"],
                port=v["port"],
                capabilities=[Capability.ClientPublish],
                supported_encodings=["json", "cdr"],
                server_listener=self.listener,
                context=self.fox_context,
            )
        except Exception as err:  # the SDK raises RuntimeError for a port in use or a bad host
            raise ParameterError(f"cannot serve on {v['host']}:{v['port']}: {err}") from err
        self.channels = {}
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
        for topic in wanted:
            msgtype = DICYCLE_TOPICS[topic]
            schema = Schema(
                name=msgtype,
                encoding="ros2msg",
                data=message_definition(msgtype, self.typestore).encode("utf-8"),
            )
            channel = Channel(
                topic, message_encoding="cdr", schema=schema, context=self.fox_context
            )
            self.channels[topic] = channel
            # relative names: the topics of this node's namespace, as recorded from the root one
            self.create_subscription(
                message_class(msgtype),
                topic.lstrip("/"),
                lambda data, log=channel.log: log(strip(data)),  # a viewer reads plain CDR
                qos,
                raw=True,
            )
        if v["port_file"]:
            with open(v["port_file"], "w", encoding="utf-8") as fh:
                fh.write(f"{self.server.port}\n")
        self.get_logger().info(
            f"Foxglove: open ws://{v['host']}:{self.server.port} "
            f"(Foxglove app: Open connection, Foxglove WebSocket); {len(wanted)} topics; "
            f"clients may publish on /{RIDER_TOPIC}"
        )

    def publish_rider(self, client_id: int, rider) -> None:
        msg = RiderTorque(
            torque=rider.torque,
            pedal_torque=rider.pedal_torque,
            source=f"foxglove:{client_id}",
            label=rider.label or "foxglove",
        )
        msg.header.stamp = self.get_clock().now().to_msg()
        self.rider_pub.publish(msg)
        self.published += 1

    def refuse(self, client, reason: str) -> None:
        self.refused += 1
        if self._warn_refused.due():
            self.get_logger().warn(f"client {client.id}: {reason}")
        kind = reason.split(":", 1)[-1][:24]
        throttle = self._status_refused.setdefault(kind, LogThrottle(0.2))
        if not throttle.due():
            return
        try:
            if self.server is not None:
                self.server.publish_status(reason, StatusLevel.Warning)
        except Exception as err:  # a client that just left; the log line above stays
            self.get_logger().debug(f"status not sent: {err}")

    def destroy_node(self) -> None:
        """Stops the server too, however the node ends (its own process or graph.py
        --single-process)."""
        if getattr(self, "server", None) is not None:
            self.server.stop()
            self.server = None
            self.get_logger().info(
                f"Foxglove bridge stopped: {self.published} rider torques published, "
                f"{self.refused} client messages refused"
            )
        super().destroy_node()


main = node_main(FoxgloveBridgeNode, "foxglove")


if __name__ == "__main__":
    sys.exit(main())
