"""Local unless opened, proved across two network namespaces this test creates (joined by a veth
pair, addresses only inside them, removed at the end): by default nothing crosses; with
--network open the plant in one namespace and the other nodes in the other balance."""

import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap

import pytest

from dicycle_common.auth import new_key_file

from conftest import ROOT

GRAPH = os.path.join(ROOT, "scripts", "graph.py")
TOKEN = "424242"
ADDR = {"a": "10.231.7.1", "b": "10.231.7.2"}

pytestmark = pytest.mark.skipif(
    os.geteuid() != 0 or not shutil.which("ip"),
    reason="needs root and iproute2 to create network namespaces",
)


def sh(*args):
    subprocess.run(args, check=True, capture_output=True, timeout=30)


@pytest.fixture()
def namespaces():
    tag = f"dcy{os.getpid() % 100000}"
    names = {k: f"{tag}{k}" for k in ADDR}
    try:
        for ns in names.values():
            sh("ip", "netns", "add", ns)
            sh("ip", "-n", ns, "link", "set", "lo", "up")
        sh("ip", "link", "add", f"{tag}va", "type", "veth", "peer", "name", f"{tag}vb")
        for k, ns in names.items():
            dev = f"{tag}v{k}"
            sh("ip", "link", "set", dev, "netns", ns)
            sh("ip", "-n", ns, "addr", "add", f"{ADDR[k]}/24", "dev", dev)
            sh("ip", "-n", ns, "link", "set", dev, "up")
            sh("ip", "-n", ns, "route", "add", "224.0.0.0/4", "dev", dev)
        yield names
    finally:
        for ns in names.values():
            subprocess.run(["ip", "netns", "del", ns], capture_output=True, timeout=30)


def in_ns(ns, args, log):
    return subprocess.Popen(
        ["ip", "netns", "exec", ns, *args],
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )


def stop(proc, timeout=30):
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGTERM)
    try:
        proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    return proc.returncode


PROBE = textwrap.dedent("""
    import os, sys, time
    from dicycle_launch.network import network_env
    os.environ.update(network_env(sys.argv[1], sys.argv[2]))
    import rclpy
    from dicycle_msgs.msg import PlantState
    rclpy.init()
    node = rclpy.create_node("ns_probe")
    got = []
    node.create_subscription(PlantState, "state", got.append, 10)
    end = time.monotonic() + float(sys.argv[3])
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    print(len(got), flush=True)
""")


def test_by_default_nothing_crosses_between_the_namespaces(namespaces, tmp_path):
    probe = tmp_path / "probe.py"
    probe.write_text(PROBE.format(root=ROOT))
    with open(tmp_path / "plant.out", "w") as log:
        plant = in_ns(
            namespaces["a"],
            [
                sys.executable,
                GRAPH,
                "--run-dir",
                str(tmp_path / "a"),
                "--duration",
                "5",
                "--token",
                TOKEN,
                "--loop-key",
                new_key_file(tmp_path / "loop.key"),
                "--without",
                "frame_imu",
                "--without",
                "rider_imu",
                "--without",
                "estimator",
                "--without",
                "controller",
                "-p",
                "plant.start_subscribers:=0",
                "-p",
                "plant.start_timeout:=6.0",
            ],
            log,
        )
        # the plant publishes and re-sends its t = 0 state all along; a reader on the other side
        # of the veth, in local mode and in open mode with the peer named, hears none of it
        counts = [
            subprocess.run(
                [
                    "ip",
                    "netns",
                    "exec",
                    namespaces["b"],
                    sys.executable,
                    str(probe),
                    mode,
                    peers,
                    "4",
                ],
                capture_output=True,
                text=True,
                timeout=60,
            ).stdout.strip()
            for mode, peers in (("local", ""), ("open", ADDR["a"]))
        ]
        code = stop(plant, timeout=60)
    out = (tmp_path / "plant.out").read_text()
    assert counts == ["0", "0"], counts
    assert code == 5, out
    assert "no accepted wheel torque answered t = 0" in out


def test_with_network_open_the_plant_and_the_other_nodes_balance_across_hosts(
    namespaces, tmp_path
):
    # the same secret on both launchers: each side's loop messages carry codes the other accepts
    key = new_key_file(tmp_path / "loop.key")
    common = ["--network", "open", "--token", TOKEN, "--loop-key", key]
    with open(tmp_path / "b.out", "w") as log_b, open(tmp_path / "a.out", "w") as log_a:
        others = in_ns(
            namespaces["b"],
            [
                sys.executable,
                GRAPH,
                "--run-dir",
                str(tmp_path / "b"),
                "--without",
                "plant",
                "--peers",
                ADDR["a"],
                *common,
            ],
            log_b,
        )
        plant = in_ns(
            namespaces["a"],
            [
                sys.executable,
                GRAPH,
                "--run-dir",
                str(tmp_path / "a"),
                "--duration",
                "5",
                "--state-csv",
                "--peers",
                ADDR["b"],
                *common,
                "--without",
                "frame_imu",
                "--without",
                "rider_imu",
                "--without",
                "estimator",
                "--without",
                "controller",
                "-p",
                "plant.start_subscribers:=2",
            ],
            log_a,
        )
        try:
            plant.wait(timeout=180)
        finally:
            stop(plant)
            code_b = stop(others)
    out_a = (tmp_path / "a.out").read_text()
    assert plant.returncode == 0, out_a + (tmp_path / "b.out").read_text()
    s = json.loads((tmp_path / "a" / "summary.json").read_text())
    assert s["verdict"] == "balanced" and s["plant"]["wheel_commands"]["accepted"] == 500
    assert s["state"]["peak_abs_pitch_deg"] < 6.0 and abs(s["state"]["final_pitch_deg"]) < 0.5
    assert code_b == 130
