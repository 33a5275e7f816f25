"""What a Foxglove client may publish through the bridge, and what it becomes: a rider torque.

A client advertises a channel (topic, encoding, schema name), then sends messages on it. The
bridge takes one topic only, the rider's (``rider_torque``): no client can command the wheels
or stand in for another node. Two schemas, JSON or CDR encoded:

* ``dicycle_msgs/msg/RiderTorque`` (Foxglove's Publish panel): ``torque`` and ``pedal_torque``
  [N·m] and ``label`` as sent; ``source`` is the bridge's, whatever the client wrote;
* ``geometry_msgs/msg/Twist`` (Foxglove's Teleop panel): ``linear.x`` is the rider torque
  [N·m], the rest is ignored.

The range check (``max_rider_torque``) and the finiteness check stay with the plant, which
applies them to every rider source; here a message is refused when it cannot be read, or when
it is beyond the client's budget (ClientBudget): larger than MAX_MESSAGE_BYTES, a label longer
than MAX_LABEL characters, or faster than MAX_RATE_HZ. Measured before the budget: a client
sending 4 MB messages at 15 Hz made 346 of 2000 periods late (max 176 ms), and the bag grew to
617 MB with the labels.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

MAX_MESSAGE_BYTES = 4096  # a RiderTorque in JSON is about 80 bytes, a Twist about 120
MAX_LABEL = 64  # characters of RiderTorque.label
MAX_RATE_HZ = 100.0  # a client's messages per second, sustained (the plant's period rate)
BURST = 20  # messages a client may send at once above the rate

RIDER_TORQUE = "dicycle_msgs/msg/RiderTorque"
TWIST = "geometry_msgs/msg/Twist"
SCHEMAS = (RIDER_TORQUE, TWIST)
ENCODINGS = ("json", "cdr")


class ClientInputError(ValueError):
    """A client channel or message the bridge does not take; the text says why."""


@dataclass(frozen=True)
class ClientChannel:
    topic: str
    encoding: str
    schema_name: str


@dataclass(frozen=True)
class RiderInput:
    torque: float  # tau_human [N·m]
    pedal_torque: float  # [N·m]
    label: str


class ClientBudget:
    """Each client's messages against the bounds: a token bucket of BURST messages refilled at
    MAX_RATE_HZ, and MAX_MESSAGE_BYTES a message. admit() says why a message is refused, or
    None."""

    def __init__(self, rate_hz: float = MAX_RATE_HZ, burst: int = BURST):
        self.rate_hz, self.burst = rate_hz, burst
        self.tokens = {}  # client id -> (tokens, time of the last refill [s])

    def admit(self, client_id: int, size: int, now: float):
        if size > MAX_MESSAGE_BYTES:
            return f"message of {size} bytes, more than {MAX_MESSAGE_BYTES}: refused unread"
        tokens, then = self.tokens.get(client_id, (float(self.burst), now))
        tokens = min(float(self.burst), tokens + (now - then) * self.rate_hz)
        if tokens < 1.0:
            self.tokens[client_id] = (tokens, now)
            return f"more than {self.rate_hz:g} messages per second: refused"
        self.tokens[client_id] = (tokens - 1.0, now)
        return None

    def forget(self, client_id: int) -> None:
        self.tokens.pop(client_id, None)


def absolute(topic: str) -> str:
    return topic if topic.startswith("/") else "/" + topic


def accept_channel(topic: str, encoding: str, schema_name: str, rider_topic: str) -> ClientChannel:
    """The channel as the bridge will read it, or ClientInputError saying why it is refused.
    A JSON channel without a schema name is read as RiderTorque."""
    if absolute(topic) != absolute(rider_topic):
        raise ClientInputError(
            f"clients may publish only on {absolute(rider_topic)} (a rider torque), "
            f"not on {topic!r}: only the controller commands the wheels"
        )
    if encoding not in ENCODINGS:
        raise ClientInputError(
            f"encoding {encoding!r} of {topic}: the bridge reads {list(ENCODINGS)}"
        )
    schema = schema_name or (RIDER_TORQUE if encoding == "json" else "")
    if schema not in SCHEMAS:
        raise ClientInputError(
            f"schema {schema_name!r} on {topic}: the bridge reads {list(SCHEMAS)}"
        )
    return ClientChannel(absolute(topic), encoding, schema)


def _number(value, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ClientInputError(f"{name} must be a number [N·m], got {value!r}")
    return float(value)


def decode(channel: ClientChannel, data: bytes, typestore) -> RiderInput:
    """The rider input a client message carries; ClientInputError when it cannot be read.
    typestore: a rosbags typestore with both schemas (dicycle_analysis.bags.dicycle_typestore)."""
    if channel.encoding == "json":
        try:
            doc = json.loads(bytes(data).decode("utf-8"))
        except (UnicodeDecodeError, ValueError) as err:
            raise ClientInputError(f"message on {channel.topic} is not JSON: {err}") from err
        if not isinstance(doc, dict):
            raise ClientInputError(
                f"message on {channel.topic} must be a JSON object, got {type(doc).__name__}"
            )
        if channel.schema_name == TWIST:
            linear = doc.get("linear", {})
            if not isinstance(linear, dict):
                raise ClientInputError(f"Twist.linear must be an object, got {linear!r}")
            return RiderInput(_number(linear.get("x", 0.0), "Twist.linear.x"), 0.0, "teleop")
        label = doc.get("label", "")
        if not isinstance(label, str):
            raise ClientInputError(f"RiderTorque.label must be a string, got {label!r}")
        check_label(label)
        return RiderInput(
            _number(doc.get("torque", 0.0), "RiderTorque.torque"),
            _number(doc.get("pedal_torque", 0.0), "RiderTorque.pedal_torque"),
            label,
        )
    try:
        msg = typestore.deserialize_cdr(bytes(data), channel.schema_name)
    except Exception as err:  # rosbags raises several types for bytes that are not the type
        raise ClientInputError(
            f"message on {channel.topic} is not CDR {channel.schema_name}: {err}"
        ) from err
    if channel.schema_name == TWIST:
        return RiderInput(float(msg.linear.x), 0.0, "teleop")
    check_label(str(msg.label))
    return RiderInput(float(msg.torque), float(msg.pedal_torque), str(msg.label))


def check_label(label: str) -> None:
    if len(label) > MAX_LABEL:
        raise ClientInputError(
            f"RiderTorque.label of {len(label)} characters, more than {MAX_LABEL}"
        )
