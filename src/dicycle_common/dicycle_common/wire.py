"""The control loop's messages on the wire without rclpy's message conversion (node glue).

rclpy turns every message it takes into a Python message object and every message it publishes
into a C struct, field by field: on the hollow loop (bench/bench_hollow.py, the graph's
messages and no work) that was a third of the CPU per period. The loop's nodes instead take the
CDR bytes (a raw subscription) and decode them with dicycle_common.cdr into light stand-ins of
the message classes, and publish the bytes that cdr encodes from the light messages their
builders fill: the same numbers bit for bit (test_cdr.py), the same types and QoS on the wire,
zero padding. Any other reader or writer of these topics (a recorder, a rider-input publisher,
a foreign node) sees standard CDR.
"""

from __future__ import annotations

import weakref

from . import cdr
from .auth import loop_auth, strip
from .log_throttle import LogThrottle


def subscribe_cdr(node, msg_type, topic: str, callback, qos, signed: bool = True):
    """node.create_subscription for msg_type that hands callback the decoded light message; a
    message without the run's code is refused and counted (dicycle_common.auth), bytes that do
    not decode as msg_type are dropped with a warning (at most one a second)."""
    decode, logger, warn = cdr.decoder(msg_type).decode, node.get_logger(), LogThrottle(1.0)
    auth, name = loop_auth(), []

    def on_bytes(data: bytes):
        data = auth.check(name[0], data) if signed else strip(data)
        if data is None:
            return
        try:
            msg = decode(data)
        except cdr.CdrError as err:
            if warn.due():
                logger.warn(
                    f"{topic}: dropped a message that is not {msg_type.__name__} CDR: {err}"
                )
            return
        callback(msg)

    sub = node.create_subscription(msg_type, topic, on_bytes, qos, raw=True)
    name.append(sub.topic_name)  # the resolved name the code covers
    return sub


_TOPICS = weakref.WeakKeyDictionary()  # publisher -> its resolved topic name (a warm worker
# builds new publishers every run: the old ones are not kept alive here)


def publish_cdr(publisher, msg, signed: bool = True) -> bytes:
    """Publish a (light) message as its CDR bytes with the run's code (unless `signed` is
    False: /clock, a bounded type); the bytes, for a re-send."""
    data = cdr.serialize(msg)
    if signed:
        topic = _TOPICS.get(publisher)
        if topic is None:  # a call into rcl each time cost more than the code itself
            topic = _TOPICS[publisher] = publisher.topic_name
        data = loop_auth().sign(topic, data)
    publisher.publish(data)
    return data
