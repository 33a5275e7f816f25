"""Authenticated loop messages (issue 41, point 1): every message the loop's nodes exchange
carries a code made with the run's secret; a foreign publisher in the run's domain is refused
and counted, and the vehicle rides on. Pure first (dicycle_common.auth), then over real DDS:
a fake /tilt, a fake /state and a bag replayed into the live graph's domain. Measured on
cf5c450: the fake /tilt felled the vehicle in 0.36 s, the fake /state in 0.65 s, the replay in
about 1 s."""

import json
import os
import stat
import subprocess
import sys

import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy

from dicycle_common import auth
from dicycle_common.auth import AuthError, LoopAuth, new_key_file, read_key, strip

from conftest import ROOT

KEY = bytes(range(32))
QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)


@pytest.mark.parametrize("size", [0, 1, 2, 3, 4, 117, 315, 316])
def test_a_signed_message_checks_and_strips_to_its_padded_cdr(size):
    a = LoopAuth(KEY)
    payload = bytes((7,)) * size
    signed = a.sign("/tilt", payload)
    assert len(signed) % 4 == 0  # as Fast DDS would send it: nothing added on the way
    padded = payload + bytes(-size % 4)
    assert a.check("/tilt", signed) == padded == strip(signed)
    assert a.refused == {}


def test_what_is_refused_and_how_it_is_counted():
    a = LoopAuth(KEY)
    payload = b"\x00\x01\x00\x00" + bytes(40)
    signed = a.sign("/tilt", payload)
    assert a.check("/tilt", payload) is None  # no code
    assert a.check("/state", signed) is None  # a code made for another topic
    assert LoopAuth(bytes(32)).check("/tilt", signed) is None  # another run's secret
    tampered = bytearray(signed)
    tampered[8] ^= 1
    assert a.check("/tilt", bytes(tampered)) is None
    assert a.refused == {"/tilt": {"unsigned": 1, "bad code": 1}, "/state": {"bad code": 1}}
    report = auth.parse_report("estimator: " + a.report_line())
    assert report == a.refused


def test_without_a_key_nothing_is_signed_and_everything_passes():
    a = LoopAuth(None)
    assert a.sign("/tilt", b"abc") == b"abc"
    assert a.check("/tilt", b"abcd") == b"abcd"
    assert a.check("/tilt", LoopAuth(KEY).sign("/tilt", b"abcd")) == b"abcd"  # stripped


def test_the_key_file_is_the_runs_own_and_private(tmp_path):
    path = new_key_file(tmp_path / "loop.key")
    assert stat.S_IMODE(os.stat(path).st_mode) == 0o600 and len(read_key(path)) == 32
    assert read_key(path) != read_key(new_key_file(tmp_path / "other.key"))
    with pytest.raises(FileExistsError):
        new_key_file(path)
    os.chmod(path, 0o644)
    with pytest.raises(AuthError, match="readable by others"):
        read_key(path)
    short = tmp_path / "short.key"
    short.write_bytes(b"x" * 8)
    os.chmod(short, 0o600)
    with pytest.raises(AuthError, match="8 bytes"):
        read_key(short)
    with pytest.raises(AuthError, match="cannot read"):
        read_key(tmp_path / "missing.key")


@pytest.mark.parametrize(
    "args, why",
    [(["--token", "0"], "--token must be a positive integer"),
     (["--without", "plant", "--network", "open"], "needs the same --loop-key FILE")],
)  # fmt: skip
def test_a_token_of_0_and_a_split_graph_without_a_shared_key_are_refused(tmp_path, args, why):
    out = subprocess.run(
        [sys.executable, f"{ROOT}/scripts/graph.py", "--run-dir", str(tmp_path / "r"), *args],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert out.returncode == 2 and why in out.stderr, out.stderr


# ---- a foreign publisher in the run's domain, over DDS ---------------------------------------


def attack(tmp_path, make_publisher, *graph_args):
    """A realtime graph with an intruder publishing at 100 Hz from the start: (exit code, the
    graph's output, the run's summary, messages the intruder sent)."""
    import rclpy
    from rclpy.node import Node

    from ros_helpers import finish, graph_process, spin_until

    rclpy.init()
    node = Node("intruder")
    sent = [0]
    publish = make_publisher(node)
    node.create_timer(0.01, lambda: (publish(), sent.__setitem__(0, sent[0] + 1)))
    run = tmp_path / "run"
    proc = graph_process(run, "--mode", "realtime", "--duration", "4", *graph_args)
    try:
        assert spin_until(node, lambda: proc.poll() is not None, timeout=120)
        code, out = finish(proc, 30)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        if proc.poll() is None:
            proc.kill()
    return code, out, json.loads((run / "summary.json").read_text()), sent[0]


def test_a_fake_tilt_is_refused_and_counted_and_the_vehicle_balances(tmp_path):
    from dicycle_msgs.msg import TiltEstimate

    def make(node):
        pub = node.create_publisher(TiltEstimate, "tilt", QOS)

        def publish():
            msg = TiltEstimate(theta=0.3)  # 17 deg: the controller would drive hard
            msg.header.stamp = node.get_clock().now().to_msg()
            pub.publish(msg)

        return publish

    code, out, summary, sent = attack(tmp_path, make)
    assert code == 0, out
    assert sent > 100
    assert summary["refused_messages"]["controller"]["/tilt"]["unsigned"] > 100, summary
    assert summary["state"]["peak_abs_pitch_deg"] < 10.0


def test_a_fake_state_is_refused_by_both_imus_and_the_recorder(tmp_path):
    from dicycle_msgs.msg import PlantState

    def make(node):
        pub = node.create_publisher(PlantState, "state", QOS)

        def publish():
            msg = PlantState(pitch=0.4)
            msg.header.stamp = node.get_clock().now().to_msg()
            pub.publish(msg)

        return publish

    code, out, summary, sent = attack(tmp_path, make, "--record", str(tmp_path / "run" / "bag"))
    assert code == 0, out
    refused = summary["refused_messages"]
    for node in ("frame_imu", "rider_imu", "recorder"):
        assert refused[node]["/state"]["unsigned"] > 100, (node, refused)
    assert all(e["missing"] == 0 for e in summary["record_account"].values())
    from dicycle_analysis.bags import read_messages

    stamps = [m.stamp_ns for m in read_messages(tmp_path / "run" / "bag") if m.topic == "/state"]
    assert max(stamps) <= 4_000_000_000  # the intruder's wall-clock stamps are not in the bag


def test_a_bag_replayed_into_a_live_graphs_domain_is_refused_and_the_vehicle_rides_on(tmp_path):
    """Measured on cf5c450 (issue 42, point 2): the replayed /state and /tilt reached the
    running controller, which went to PUSHBACK and fell within about 1 s. A recorded bag holds
    no codes (the recorder strips them), so every replayed loop message is refused now."""
    from ros_helpers import finish, graph_process, wait_for_rows

    bag = tmp_path / "bag"
    made = subprocess.run(
        [sys.executable, f"{ROOT}/scripts/graph.py", "--duration", "3", "--record", str(bag),
         "--run-dir", str(tmp_path / "recorded"), "-p", "plant.initial_pitch:=0.1"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert made.returncode == 0, made.stdout + made.stderr
    run = tmp_path / "live"
    proc = graph_process(run, "--mode", "realtime", "--duration", "8")
    try:
        wait_for_rows(proc, run, 150, timeout=120)
        played = subprocess.run(
            [os.path.join(ROOT, "install", "dicycle_cli", "bin", "dicycle"), "bag", "play",
             str(bag)],
            capture_output=True, text=True, timeout=120,
        )  # fmt: skip
        assert played.returncode == 0, played.stdout + played.stderr
        code, out = finish(proc, 60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert code == 0, out
    summary = json.loads((run / "summary.json").read_text())
    refused = summary["refused_messages"]
    assert refused["frame_imu"]["/state"]["unsigned"] >= 250, refused  # 301 states replayed
    assert refused["controller"]["/tilt"]["unsigned"] >= 250, refused
    assert refused["plant"]["/wheel_torque"]["unsigned"] >= 250, refused
    assert summary["state"]["peak_abs_pitch_deg"] < 10.0
