"""The Foxglove bridge (issue 16, point 2): what a client may publish (pure), the shipped
layout, and a real WebSocket client against a running graph that decodes the served messages
from the schemas alone and pushes a rider torque that the plant applies."""

from __future__ import annotations

import asyncio
import json
import os
import re
import signal
import struct
import subprocess
import sys
import time

import pytest

from dicycle_analysis.bags import DICYCLE_TOPICS, dicycle_typestore
from dicycle_foxglove.client_input import (
    BURST,
    MAX_LABEL,
    MAX_MESSAGE_BYTES,
    RIDER_TORQUE,
    TWIST,
    ClientBudget,
    ClientChannel,
    ClientInputError,
    accept_channel,
    decode,
)
from dicycle_foxglove.layout import layout_json

from conftest import ROOT
from ros_helpers import realtime_attempts, store_from_definitions

STORE = dicycle_typestore()
GRAPH = os.path.join(ROOT, "scripts", "graph.py")
LAYOUT = os.path.join(ROOT, "src", "dicycle_foxglove", "config", "dicycle_layout.json")


@pytest.mark.parametrize(
    "topic, encoding, schema, why",
    [
        (
            "/wheel_torque",
            "json",
            "dicycle_msgs/msg/WheelTorque",
            "only the controller commands the wheels",
        ),
        ("/state", "cdr", "dicycle_msgs/msg/PlantState", "only on /rider_torque"),
        ("/rider_torque", "protobuf", RIDER_TORQUE, "encoding 'protobuf'"),
        ("/rider_torque", "cdr", "", "schema ''"),
        ("/rider_torque", "json", "std_msgs/msg/Float64", "schema 'std_msgs/msg/Float64'"),
    ],
)
def test_client_channels_the_bridge_refuses(topic, encoding, schema, why):
    with pytest.raises(ClientInputError, match=re.escape(why)):
        accept_channel(topic, encoding, schema, "rider_torque")


def test_client_channels_the_bridge_takes():
    assert accept_channel("rider_torque", "json", "", "rider_torque") == ClientChannel(
        "/rider_torque", "json", RIDER_TORQUE
    )
    assert accept_channel("/rider_torque", "cdr", TWIST, "rider_torque").schema_name == TWIST


def cdr(msgtype, **fields):
    from rosbags.typesys.stores.ros2_jazzy import builtin_interfaces__msg__Time as Time
    from rosbags.typesys.stores.ros2_jazzy import std_msgs__msg__Header as Header

    cls = STORE.types[msgtype]
    if "header" in cls.__dataclass_fields__:
        fields["header"] = Header(stamp=Time(sec=0, nanosec=0), frame_id="")
    return bytes(STORE.serialize_cdr(cls(**fields), msgtype))


def test_decoded_rider_inputs():
    rider_json = ClientChannel("/rider_torque", "json", RIDER_TORQUE)
    got = decode(
        rider_json,
        b'{"torque": 12.5, "pedal_torque": -1, "label": "push", "source": "controller"}',
        STORE,
    )
    assert (got.torque, got.pedal_torque, got.label) == (12.5, -1.0, "push")
    assert decode(rider_json, b"{}", STORE).torque == 0.0
    twist = ClientChannel("/rider_torque", "json", TWIST)
    assert (
        decode(twist, b'{"linear": {"x": -30, "y": 1}, "angular": {"z": 4}}', STORE).torque
        == -30.0
    )
    raw = cdr(RIDER_TORQUE, torque=7.0, pedal_torque=0.5, source="x", label="cdr")
    got = decode(ClientChannel("/rider_torque", "cdr", RIDER_TORQUE), raw, STORE)
    assert (got.torque, got.pedal_torque, got.label) == (7.0, 0.5, "cdr")
    from rosbags.typesys.stores.ros2_jazzy import geometry_msgs__msg__Vector3 as V3

    raw = cdr(TWIST, linear=V3(x=3.0, y=0.0, z=0.0), angular=V3(x=0.0, y=0.0, z=0.0))
    assert decode(ClientChannel("/rider_torque", "cdr", TWIST), raw, STORE).torque == 3.0


@pytest.mark.parametrize(
    "schema, data, why",
    [
        (RIDER_TORQUE, b'{"torque": "a lot"}', "RiderTorque.torque must be a number [N·m]"),
        (RIDER_TORQUE, b'{"torque": true}', "must be a number"),
        (RIDER_TORQUE, b'{"torque": 1, "label": 3}', "label must be a string"),
        (RIDER_TORQUE, b"[1, 2]", "must be a JSON object"),
        (RIDER_TORQUE, b"\xff\xfe", "not JSON"),
        (TWIST, b'{"linear": 5}', "Twist.linear must be an object"),
    ],
)
def test_unreadable_client_messages_say_why(schema, data, why):
    with pytest.raises(ClientInputError, match=re.escape(why)):
        decode(ClientChannel("/rider_torque", "json", schema), data, STORE)


def test_a_clients_budget_bounds_its_message_size_and_rate():
    budget = ClientBudget(rate_hz=100.0, burst=BURST)
    assert "more than 4096" in budget.admit(1, MAX_MESSAGE_BYTES + 1, 0.0)
    assert budget.admit(1, MAX_MESSAGE_BYTES, 0.0) is None
    took = sum(budget.admit(1, 80, 0.0) is None for _ in range(100))  # a burst at one instant
    assert took == BURST - 1  # the burst, less the message above
    assert "more than 100 messages per second" in budget.admit(1, 80, 0.0)
    assert budget.admit(2, 80, 0.0) is None  # another client has its own budget
    assert budget.admit(1, 80, 0.011) is None  # 11 ms later: one more token
    # sustained 1000 Hz for 2 s: about 100 a second get through, plus the burst
    took = sum(budget.admit(3, 80, k / 1000) is None for k in range(2000))
    assert BURST + 195 <= took <= BURST + 201


def test_a_label_longer_than_the_bound_is_refused():
    channel = ClientChannel("/rider_torque", "json", RIDER_TORQUE)
    decode(channel, json.dumps({"label": "x" * MAX_LABEL}).encode(), STORE)
    with pytest.raises(ClientInputError, match="more than 64"):
        decode(channel, json.dumps({"label": "x" * (MAX_LABEL + 1)}).encode(), STORE)


def test_truncated_cdr_is_refused():
    raw = cdr(RIDER_TORQUE, torque=7.0, pedal_torque=0.5, source="x", label="cdr")
    with pytest.raises(ClientInputError, match="not CDR"):
        decode(ClientChannel("/rider_torque", "cdr", RIDER_TORQUE), raw[:10], STORE)


def test_the_shipped_layout_is_the_generated_one_and_names_real_fields():
    with open(LAYOUT, encoding="utf-8") as fh:
        shipped = fh.read()
    assert shipped == layout_json(), "regenerate: python -m dicycle_foxglove.layout " + LAYOUT
    paths = re.findall(r'"(?:value|topic|topicName)": "(/[a-z_/]+)(?:\.([a-z_.]+))?"', shipped)
    assert len(paths) >= 10
    for topic, field in paths:
        assert topic in DICYCLE_TOPICS, topic
        fields = dict(STORE.get_msgdef(DICYCLE_TOPICS[topic]).fields)
        if field:
            assert field.split(".")[0] in fields, (topic, field)


async def session(url: str, push: float, deadline: float) -> dict:
    import websockets

    out = {"states": [], "tilts": 0, "statuses": []}
    async with websockets.connect(url, subprotocols=["foxglove.sdk.v1"], max_size=None) as ws:
        info = json.loads(await ws.recv())
        assert info["op"] == "serverInfo" and "clientPublish" in info["capabilities"], info
        channels = []
        while len(channels) < len(DICYCLE_TOPICS):
            msg = json.loads(await asyncio.wait_for(ws.recv(), 10))
            if msg["op"] == "advertise":
                channels += msg["channels"]
        out["channels"] = channels
        by_topic = {c["topic"]: c for c in channels}
        store = store_from_definitions(
            {c["schemaName"]: c["schema"] for c in channels}
        )  # as a viewer
        subs = {1: "/state", 2: "/tilt"}
        await ws.send(
            json.dumps(
                {
                    "op": "subscribe",
                    "subscriptions": [
                        {"id": k, "channelId": by_topic[t]["id"]} for k, t in subs.items()
                    ],
                }
            )
        )
        await ws.send(
            json.dumps(
                {
                    "op": "advertise",
                    "channels": [
                        {
                            "id": 1,
                            "topic": "/rider_torque",
                            "encoding": "json",
                            "schemaName": RIDER_TORQUE,
                        },
                        {
                            "id": 2,
                            "topic": "/wheel_torque",
                            "encoding": "json",
                            "schemaName": "dicycle_msgs/msg/WheelTorque",
                        },
                    ],
                }
            )
        )
        # beyond the client's budget (issue 41, point 6): a 4 MB message, then a burst of 200
        big = json.dumps({"torque": push, "label": "x" * 4_000_000}).encode()
        await ws.send(b"\x01" + struct.pack("<I", 1) + big)
        small = b"\x01" + struct.pack("<I", 1) + json.dumps({"torque": push}).encode()
        for _ in range(200):
            await ws.send(small)
        last_push = 0.0
        while time.monotonic() < deadline:
            if time.monotonic() - last_push > 0.05:  # 20 Hz, as a Teleop panel would
                await ws.send(
                    b"\x01"
                    + struct.pack("<I", 1)
                    + json.dumps({"torque": push, "label": "test"}).encode()
                )
                await ws.send(b"\x01" + struct.pack("<I", 2) + b'{"torque": 99.0}')
                last_push = time.monotonic()
            try:
                raw = await asyncio.wait_for(ws.recv(), 0.05)
            except asyncio.TimeoutError:
                continue
            if isinstance(raw, str):
                msg = json.loads(raw)
                if msg["op"] == "status":
                    out["statuses"].append(msg)
                continue
            assert raw[0] == 0x01  # message data
            sub_id, _log_time = struct.unpack_from("<IQ", raw, 1)
            decoded = store.deserialize_cdr(raw[13:], by_topic[subs[sub_id]]["schemaName"])
            if subs[sub_id] == "/state":
                out["states"].append(
                    (
                        decoded.header.stamp.sec + decoded.header.stamp.nanosec * 1e-9,
                        decoded.pitch,
                        decoded.rider_torque,
                        decoded.wheel_torque,
                    )
                )
                if (
                    sum(1 for s in out["states"] if s[2] == push) >= 50
                    and out["tilts"] >= 50
                    and out["statuses"]
                ):
                    break
            else:
                out["tilts"] += 1
    return out


def test_a_websocket_client_watches_the_graph_and_pushes_the_rider(tmp_path):
    def attempt(run_dir):
        port_file = run_dir.parent / f"port-{run_dir.name}"
        proc = subprocess.Popen(
            [
                sys.executable,
                GRAPH,
                "--mode",
                "realtime",
                "--duration",
                "25",
                "--with",
                "foxglove",
                "--run-dir",
                str(run_dir),
                "-p",
                "foxglove.port:=0",
                "-p",
                f"foxglove.port_file:={port_file}",
                "-p",
                "plant.external_rider:=replace",
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            start_new_session=True,
        )
        try:
            deadline = time.monotonic() + 60
            while not (port_file.exists() and port_file.read_text().strip()):
                try:
                    proc.wait(
                        timeout=0.05
                    )  # waits on the graph itself: one that ends fails at once
                except subprocess.TimeoutExpired:
                    assert time.monotonic() < deadline, "the bridge wrote no port file within 60 s"
                    continue
                pytest.fail(
                    f"the graph ended before the bridge listened:\n{proc.communicate()[0]}"
                )
            port = int(port_file.read_text())
            seen = asyncio.run(session(f"ws://127.0.0.1:{port}", 12.5, time.monotonic() + 20))
        finally:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGINT)
            printed = proc.communicate(timeout=60)[0]
        return seen, printed

    (out, graph_out), run_dir = realtime_attempts(attempt, tmp_path)
    # every topic served with its full definition, the units kept
    rider = next(c for c in out["channels"] if c["topic"] == "/rider_torque")
    assert {c["encoding"] for c in out["channels"]} == {"cdr"} and {
        c["schemaEncoding"] for c in out["channels"]
    } == {"ros2msg"}
    assert "[N·m]" in rider["schema"] and rider["schemaName"] == RIDER_TORQUE
    # the plant applied the client's torque, with the controller still balancing
    states = out["states"]
    pushed = [s for s in states if s[2] == 12.5]
    assert len(pushed) >= 50, (len(states), states[-3:], graph_out)
    assert all(abs(s[1]) < 0.5 for s in states) and any(s[3] != 0.0 for s in pushed)
    assert all(b[0] >= a[0] for a, b in zip(states, states[1:])), [
        (a, b) for a, b in zip(states, states[1:]) if b[0] < a[0]
    ][:3]
    assert len({s[0] for s in states}) >= 0.9 * len(states)
    assert out["tilts"] >= 50
    # the wheel channel was refused, visibly to the client, and never reached the wheels
    assert any(
        "only the controller commands the wheels" in s["message"] for s in out["statuses"]
    ), out["statuses"]
    assert all(s[3] != 99.0 for s in states)
    # the message and the rate beyond the budget were refused, visibly, and never reached the plant
    said = [s["message"] for s in out["statuses"]]
    assert any("message of 4000" in m and "bytes, more than 4096" in m for m in said), said
    assert any("more than 100 messages per second" in m for m in said), said
    log = (run_dir / "foxglove.log").read_text()
    assert "rider torques published" in log and "clients may publish on /rider_torque" in log
    assert "Foxglove: connect to ws://127.0.0.1:0" in graph_out


def test_the_batch_engine_refuses_foxglove(tmp_path):
    out = subprocess.run(
        [
            sys.executable,
            GRAPH,
            "--engine",
            "batch",
            "--with",
            "foxglove",
            "--run-dir",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 2 and "the batch engine has none" in out.stderr
