"""dicycle_common.cdr against rclpy's serialize_message: the same bytes for every message the
project writes (rclpy leaves its padding uninitialised, so pad bytes are compared as zero on
our side only), the same decoded message, and light stand-ins that the builders fill alike."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Header

from dicycle_analysis.bags import DICYCLE_TOPICS, message_class
from dicycle_common import cdr
from dicycle_msgs.msg import ControllerStatus, PlantState, WheelTorque

TYPES = sorted({message_class(t) for t in DICYCLE_TOPICS.values()}, key=lambda c: c.__name__)


def reference_cdr(msg, pad: int, counted: bool = False) -> bytes:
    """A plain, field-by-field CDR writer (the oracle the compiled encoder is checked against),
    padding with the byte `pad`. counted: align every primitive sequence's elements even when it
    is empty, as rclpy counts the size it reports (not as it writes)."""
    buf = bytearray(cdr.ENCAPSULATION)

    def align(size):
        while (len(buf) - 4) % size:
            buf.append(pad)

    def primitive(typ, value):
        code, size = cdr.PRIMITIVES[typ]
        align(size)
        buf.extend(struct.pack("<" + code, value))

    def one(typ, value):
        if typ in cdr.PRIMITIVES:
            primitive(typ, value)
        elif typ == "string":
            data = value.encode("utf-8")
            primitive("uint32", len(data) + 1)
            buf.extend(data + b"\x00")
        else:
            fields(value)

    def fields(m):
        for name, typ in m.get_fields_and_field_types().items():
            value = getattr(m, name)
            if typ.startswith("sequence<"):
                primitive("uint32", len(value))
                element = typ[9:-1].split(",")[0]
                if element in cdr.PRIMITIVES and counted and cdr.PRIMITIVES[element][1] > 4:
                    align(cdr.PRIMITIVES[element][1])
                for v in value:
                    one(element, v)
            elif typ.endswith("]"):
                for v in value:
                    one(typ[: typ.index("[")], v)
            else:
                one(typ, value)

    def fixed(m):
        return all(
            t in cdr.PRIMITIVES
            or t.endswith("]")
            or ("/" in t and not t.startswith("sequence<") and fixed(getattr(m, n)))
            for n, t in m.get_fields_and_field_types().items()
        )

    fields(msg)
    if fixed(msg):
        align(4)
    if not counted:
        size = len(reference_cdr(msg, pad, counted=True))
        buf.extend(bytes([pad]) * (size - len(buf)))  # rclpy's length, its tail uninitialised
    return bytes(buf)


def pad_positions(msg) -> set:
    """Byte positions that are alignment padding: where the oracle padding with 0xff differs."""
    plain, ones = reference_cdr(msg, 0), reference_cdr(msg, 0xFF)
    return {i for i, (a, b) in enumerate(zip(plain, ones)) if a != b}


def same_bytes_but_padding(msg):
    ours, theirs = cdr.serialize(msg), serialize_message(msg)
    assert ours == reference_cdr(msg, 0), type(msg).__name__  # the compiled code = the oracle
    assert len(ours) == len(theirs), (type(msg).__name__, len(ours), len(theirs))
    pads = pad_positions(msg)
    assert all(ours[i] == 0 for i in pads)
    differ = [i for i in range(len(ours)) if ours[i] != theirs[i] and i not in pads]
    assert not differ, (type(msg).__name__, differ)
    return ours


def random_message(cls, rng):
    """A message of cls with every field drawn at random (strings and sequences of random
    length)."""
    msg = cls()
    for name, typ in cls.get_fields_and_field_types().items():
        if typ == "double" or typ == "float":
            value = float(rng.normal() * 10.0 ** rng.integers(-3, 4))
            value = value if typ == "double" else float(np.float32(value))
        elif typ == "boolean":
            value = bool(rng.integers(2))
        elif typ in ("uint8", "char"):
            value = int(rng.integers(256))
        elif typ in ("octet", "byte"):
            value = bytes([int(rng.integers(256))])
        elif typ == "uint32":
            value = int(rng.integers(2**32))
        elif typ == "int32":
            value = int(rng.integers(-(2**31), 2**31))
        elif typ == "uint64":
            value = int(rng.integers(2**63))
        elif typ == "string":
            value = "".join(rng.choice(list("abcdé°xyz_ "), size=int(rng.integers(0, 12))))
        elif typ.startswith("sequence<double"):
            value = [float(v) for v in rng.normal(size=int(rng.integers(0, 6)))]
        elif typ.startswith("sequence<string"):
            value = ["s" * int(k) for k in rng.integers(0, 5, size=int(rng.integers(0, 4)))]
        elif typ.startswith("double["):
            value = [float(v) for v in rng.normal(size=int(typ[7:-1]))]
        elif typ.startswith("sequence<") and "/" in typ:
            element = cdr.message_type(typ[9:-1].split(",")[0])
            value = [random_message(element, rng) for _ in range(int(rng.integers(0, 3)))]
        elif "/" in typ:
            value = random_message(cdr.message_type(typ), rng)
        else:
            raise AssertionError(f"the test does not draw {typ}")
        setattr(msg, name, value)
    return msg


def test_every_recorded_topic_type_is_covered():
    assert {c.__name__ for c in TYPES} >= {
        "PlantState",
        "Imu",
        "JointState",
        "TiltEstimate",
        "WheelTorque",
        "ControllerStatus",
        "Clock",
        "Bool",
        "UInt8",
        "SwingFrequency",
    }


@pytest.mark.parametrize("cls", TYPES, ids=lambda c: c.__name__)
def test_random_messages_serialise_as_rclpy_does_and_decode_back(cls):
    rng = np.random.default_rng(7)
    for _ in range(30):
        msg = random_message(cls, rng)
        ours = same_bytes_but_padding(msg)
        assert deserialize_message(ours, cls) == msg


@pytest.mark.parametrize("cls", TYPES, ids=lambda c: c.__name__)
def test_a_light_stand_in_has_the_real_defaults_and_the_same_bytes(cls):
    assert cdr.serialize(cdr.light_type(cls)()) == cdr.serialize(cls())
    with pytest.raises(AttributeError):
        cdr.light_type(cls)(no_such_field=1)


def test_empty_sequences_still_align_their_elements_as_fast_cdr_does():
    msg = JointState()  # four empty sequences: each count is followed by padding
    assert same_bytes_but_padding(msg) == cdr.serialize(msg) and len(cdr.serialize(msg)) == len(
        serialize_message(msg)
    )


def test_the_builders_fill_light_types_to_the_same_bytes():
    """The batch engine's path: the nodes' own builders on light stand-ins, encoded here, against
    the nodes' path: the same builders on rclpy messages, serialised by rclpy."""
    from types import SimpleNamespace

    from dicycle_controller.controller import BalanceController, Command
    from dicycle_controller.messages import status_message, torque_message
    from dicycle_estimator.messages import encoder_message, raw_imu_message
    from dicycle_plant.messages import state_message, to_time

    light = SimpleNamespace(
        **{
            c.__name__: cdr.light_type(c)
            for c in (Time, PlantState, Imu, JointState, WheelTorque, ControllerStatus)
        }
    )
    outputs = {
        name: 0.1 * k
        for k, name in enumerate(PlantState.get_fields_and_field_types())
        if PlantState.get_fields_and_field_types()[name] == "double"
    }
    cmd = Command(
        12.5,
        6.25,
        7,
        "REDUCED",
        "reduced performance: 2 of 4 rider sensors",
        -3.0,
        1.5,
        2,
        True,
        2.68224,
        math.nan,
        0.8,
    )
    core = BalanceController()
    for real, fast in (
        (
            state_message(1_230_000_000, "map", outputs),
            state_message(1_230_000_000, "map", outputs, light),
        ),
        (
            raw_imu_message(
                to_time(7), "frame_imu", (0.1, -0.2, 9.8), 0.01, [1e-6, 2e-6, 3e-6], 1e-4
            ),
            raw_imu_message(
                to_time(7, light),
                "frame_imu",
                (0.1, -0.2, 9.8),
                0.01,
                [1e-6, 2e-6, 3e-6],
                1e-4,
                light,
            ),
        ),
        (
            encoder_message(to_time(7), 1.5, -2.0),
            encoder_message(to_time(7, light), 1.5, -2.0, light),
        ),
        (
            torque_message(Header(stamp=to_time(9), frame_id="f"), cmd, 2**40),
            torque_message(
                cdr.light_type(Header)(stamp=to_time(9, light), frame_id="f"), cmd, 2**40, light
            ),
        ),
        (
            status_message(to_time(9), cmd, core, 0.0, 1.25),
            status_message(to_time(9, light), cmd, core, 0.0, 1.25, light),
        ),
    ):
        assert cdr.serialize(fast) == same_bytes_but_padding(real), type(real).__name__


def test_an_uncovered_type_is_refused_by_name():
    class WideText:  # no message here has a wstring field
        @staticmethod
        def get_fields_and_field_types():
            return {"stamp": "builtin_interfaces/Time", "text": "wstring"}

    with pytest.raises(cdr.CdrError, match="WideText.text: type 'wstring'"):
        cdr.Encoder(WideText)


def exact_fields(msg):
    """Every leaf field of a real or light message, floats by their bits (NaN, -0.0 included)."""

    def exact(value):
        if hasattr(value, "get_fields_and_field_types"):
            return exact_fields(value)
        if isinstance(value, float):
            return struct.pack("<d", value)
        if isinstance(value, (str, bytes, bool, int)):
            return value
        return [exact(v) for v in value]  # numpy arrays, array.array, lists

    return [(name, exact(getattr(msg, name))) for name in msg.get_fields_and_field_types()]


@pytest.mark.parametrize("cls", TYPES, ids=lambda c: c.__name__)
def test_rclpy_bytes_decode_to_every_field_bit_for_bit(cls):
    """What the loop's raw subscriptions take (dicycle_common.wire): rclpy's bytes, with its
    uninitialised padding, decode to the message rclpy serialised."""
    rng = np.random.default_rng(11)
    for _ in range(30):
        msg = random_message(cls, rng)
        decoded = cdr.deserialize(serialize_message(msg), cls)
        assert type(decoded) is cdr.light_type(cls)
        assert exact_fields(decoded) == exact_fields(msg)
        assert cdr.serialize(decoded) == cdr.serialize(msg)


@pytest.mark.parametrize(
    "value", [math.nan, -math.nan, math.inf, -math.inf, -0.0, 5e-324, 1.7976931348623157e308]
)
def test_special_floats_decode_bit_for_bit(value):
    msg = PlantState(x=value, energy=value, model="full")
    imu = Imu()
    imu.linear_acceleration.z = value
    imu.linear_acceleration_covariance[4] = value
    for m in (msg, imu):
        assert exact_fields(cdr.deserialize(serialize_message(m), type(m))) == exact_fields(m)


@pytest.mark.parametrize("cls", TYPES, ids=lambda c: c.__name__)
def test_truncated_bytes_are_refused_or_lose_only_padding(cls):
    msg = random_message(cls, np.random.default_rng(3))
    data = serialize_message(msg)
    for cut in range(len(data)):
        try:
            decoded = cdr.deserialize(data[:cut], cls)
        except cdr.CdrError as err:
            assert isinstance(err, ValueError) and cls.__name__ in str(err)
            continue
        assert exact_fields(decoded) == exact_fields(msg), (
            f"{cut} of {len(data)} bytes decoded to other values"
        )


def test_big_endian_cdr_is_refused_by_name():
    data = b"\x00\x00\x00\x00" + serialize_message(WheelTorque())[4:]
    with pytest.raises(cdr.CdrError, match="WheelTorque: not little-endian"):
        cdr.deserialize(data, WheelTorque)


def test_a_raw_subscription_drops_bytes_that_do_not_decode_with_a_warning():
    from dicycle_common.wire import publish_cdr, subscribe_cdr

    class StubNode:
        def __init__(self):
            self.warnings, self.created = [], None

        def get_logger(self):
            return self

        def warn(self, text, **_):
            self.warnings.append(text)

        def create_subscription(self, msg_type, topic, callback, qos, raw=False):
            self.created = (msg_type, topic, callback, qos, raw)
            return self  # as rclpy's Subscription: it knows its resolved topic name

        topic_name = "/wheel_torque"

    node, got = StubNode(), []
    assert subscribe_cdr(node, WheelTorque, "wheel_torque", got.append, 10) is node
    msg_type, topic, on_bytes, qos, raw = node.created
    assert (msg_type, topic, qos, raw) == (WheelTorque, "wheel_torque", 10, True)
    on_bytes(serialize_message(WheelTorque(torque=1.5, token=7)))
    on_bytes(b"\x00\x01\x00\x00\x01")
    assert [(m.torque, m.token) for m in got] == [(1.5, 7)]
    assert (
        len(node.warnings) == 1
        and "wheel_torque: dropped a message that is not WheelTorque CDR" in node.warnings[0]
    )

    class StubPublisher:
        topic_name = "/wheel_torque"

        def publish(self, data):
            self.data = data

    pub = StubPublisher()
    light = cdr.light_type(WheelTorque)(torque=2.0)
    assert publish_cdr(pub, light) == pub.data == cdr.serialize(light)
    assert deserialize_message(pub.data, WheelTorque) == WheelTorque(torque=2.0)


def test_header_stamp_reads_the_stamp_of_rclpy_bytes_without_decoding():
    from dicycle_common.cdr import header_stamp

    for cls in (PlantState, Imu):
        msg = cls()
        msg.header.stamp.sec, msg.header.stamp.nanosec = -3, 999_999_999
        msg.header.frame_id = "x"
        data = serialize_message(msg)
        assert header_stamp(data) == (-3, 999_999_999)
        assert header_stamp(data[:11]) is None  # too short for a stamp
        assert header_stamp(b"\x00\x00" + data[2:]) is None  # big-endian CDR: not read
