"""Trustworthy runs over real DDS: every run ends with a verdict and its exit code, a dead node
ends the run within 2 s, a killed launcher leaves no process, only the controller commands the
wheels, typos are errors, realtime balances on a busy machine, bags hold every stamp."""

import json
import math
import os
import select
import signal
import subprocess
import sys
import time

import pytest
import rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

from dicycle_analysis.bags import PERIOD_TOPICS, custom_data, read_messages
from dicycle_launch.processes import process_alive
from dicycle_msgs.msg import PlantState, RiderTorque, WheelTorque

from ros_helpers import (
    executable,
    finish,
    graph_process,
    node_process,
    realtime_attempts,
    spin_until,
    wait_for_rows,
)

QOS = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
NS = 1_000_000_000


@pytest.fixture(scope="module", autouse=True)
def ros():
    rclpy.init()
    yield
    rclpy.try_shutdown()


def graph(run_dir, *args, domain_offset=0):
    """scripts/graph.py as a user runs it; a test that kills nodes runs in a domain of its own
    (domain_offset), so the killed endpoints, remembered until their lease expires, meet no other
    run."""
    env = dict(os.environ)
    if domain_offset:
        env["ROS_DOMAIN_ID"] = str(
            1 + (int(os.environ["ROS_DOMAIN_ID"]) - 1 + domain_offset) % 100
        )
    return graph_process(run_dir, *args, env=env)


def run_graph(run_dir, *args, timeout=180):
    return finish(graph(run_dir, *args), timeout)


def summary(run_dir):
    return json.loads((run_dir / "summary.json").read_text())


def rows(run_dir):
    from dicycle_common.summary import read_state_csv

    return read_state_csv(run_dir / "state.csv")


def wait_exited(pids, timeout) -> list:
    """Wait on pidfds until every process has exited (a zombie has); the pids still running
    after `timeout` s [wall]."""
    fds = {}
    for pid in pids:
        try:
            fds[os.pidfd_open(pid)] = pid
        except ProcessLookupError:
            pass  # already reaped
    deadline = time.monotonic() + timeout
    try:
        while fds and time.monotonic() < deadline:
            ready, _, _ = select.select(list(fds), [], [], max(0.0, deadline - time.monotonic()))
            for fd in ready:
                os.close(fd)
                fds.pop(fd)
        return [fds[fd] for fd in fds]
    finally:
        for fd in fds:
            os.close(fd)


def test_a_fall_ends_the_run_with_its_verdict_and_a_non_zero_exit_code(tmp_path):
    code, out = run_graph(tmp_path, "--duration", "8", "-p", "controller.k3:=-5.0")
    assert code == 3, out
    s = summary(tmp_path)
    assert s["verdict"] == "fell" and s["verdict_line"].startswith("fell at t = ")
    assert f"[graph] verdict: {s['verdict_line']} (exit code 3)" in out
    r = rows(tmp_path)
    assert r[-1]["t"] < 8.0  # the run ended at the fall
    assert abs(r[-1]["pitch"]) > 0.8 and all(abs(x["pitch"]) <= 0.8 for x in r[:-1])


def test_a_normal_end_is_balanced_with_no_error_in_any_log(tmp_path):
    code, out = run_graph(tmp_path, "--duration", "3", "--seed", "2")
    assert code == 0, out
    s = summary(tmp_path)
    assert s["verdict"] == "balanced" and s["plant"]["wheel_commands"]["accepted"] == 300
    assert s["state"]["settle_band_deg"] == 0.5 and s["state"]["samples"] == 301
    for log in tmp_path.glob("*.log"):
        assert "[ERROR]" not in log.read_text(), log.name


@pytest.mark.parametrize(
    "victim, domain_offset", [("controller", 31), ("estimator", 37), ("frame_imu", 41)]
)
def test_a_killed_node_ends_a_lockstep_run_within_2_s_naming_it(tmp_path, victim, domain_offset):
    proc = graph(tmp_path, "--duration", "120", domain_offset=domain_offset)
    try:
        wait_for_rows(proc, tmp_path, 200, 120)
        pids = json.loads((tmp_path / "pids.json").read_text())
        os.kill(pids[victim], signal.SIGKILL)
        killed = time.monotonic()
        proc.wait(timeout=30)
        took = time.monotonic() - killed
    finally:
        code, out = finish(proc, 30)
    assert code == 6, out
    assert f"node {victim} died (killed by signal 9)" in out
    assert took <= 2.0, took
    assert summary(tmp_path)["verdict"] == "node died"
    assert not [name for name, pid in pids.items() if process_alive(pid)]


def test_a_refused_parameter_ends_the_graph_and_the_terminal_says_why(tmp_path):
    code, out = run_graph(tmp_path, "--duration", "5", "-p", "estimator.filter:=foo", timeout=60)
    assert code == 2, out
    assert "node estimator refused its parameters" in out and "filter must be one of" in out
    code, out = run_graph(
        tmp_path / "k1", "--duration", "5", "-p", "controller.k1:=1e12", timeout=60
    )
    assert code == 2 and "k1 is outside" in out, out


def test_typos_and_wrong_types_are_errors_and_integers_pass_for_floats(tmp_path):
    code, out = run_graph(
        tmp_path / "a", "--duration", "1", "-p", "plant.frame_mas:=50.0", timeout=30
    )
    assert code == 2 and "did you mean 'frame_mass'" in out, out
    code, out = run_graph(
        tmp_path / "b", "--duration", "1", "-p", "plant.duration:=abc", timeout=30
    )
    assert code == 2 and "plant.duration must be a float" in out, out
    params = tmp_path / "p.yaml"
    params.write_text("plantt:\n  ros__parameters:\n    rider: B\n")
    code, out = run_graph(tmp_path / "c", "--params", str(params), "--duration", "1", timeout=30)
    assert code == 2 and "did you mean 'plant'" in out, out
    # a node started by hand refuses an unknown name too, and takes an integer for a float
    bad = subprocess.run(
        [executable("dicycle_plant", "plant"), "--ros-args", "-p", "frame_mas:=50.0"],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert bad.returncode == 2 and "did you mean 'frame_mass'" in bad.stderr, bad.stderr
    code, out = run_graph(
        tmp_path / "d", "--duration", "1", "-p", "controller.k3:=40", timeout=120
    )
    assert code == 0, out


def test_a_sigkilled_launcher_leaves_no_node_process(tmp_path):
    proc = graph(
        tmp_path, "--duration", "120", "--record", str(tmp_path / "bag"), domain_offset=43
    )
    wait_for_rows(proc, tmp_path, 100, 120)
    pids = json.loads((tmp_path / "pids.json").read_text())
    os.kill(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=10)
    assert wait_exited(pids.values(), 10) == [], "nodes outlived the launcher"
    # the recorder got SIGTERM, not SIGKILL: the bag was closed with what it had
    assert (tmp_path / "bag" / "metadata.yaml").exists()
    assert len([m for m in read_messages(tmp_path / "bag", ["/state"])]) >= 100


@pytest.mark.parametrize("how", [[], ["--single-process"]], ids=["processes", "single-process"])
def test_a_ctrl_c_ends_a_realtime_run_saying_how_far_it_got_and_its_deadlines(tmp_path, how):
    """Ctrl-C: the verdict is "stopped by signal" (130), and the plant's account up to the
    signal (its t, its deadline figures) is on the terminal, in summary.json and in the bag."""
    bag = tmp_path / "bag"
    proc = graph(
        tmp_path,
        "--mode",
        "realtime",
        "--duration",
        "120",
        "--record",
        str(bag),
        *how,
        domain_offset=47,
    )
    try:
        wait_for_rows(proc, tmp_path, 150, 120)
        proc.send_signal(signal.SIGINT)
    finally:
        code, out = finish(proc, 60)
    assert code == 130, out
    s = summary(tmp_path)
    plant = s["plant"]
    assert s["verdict"] == "stopped by signal" and plant["verdict"] == "stopped", out
    assert 1.5 <= plant["t_end_s"] < 120.0
    assert f"verdict: stopped by signal 2 at t = {plant['t_end_s']:.3f} s (exit code 130)" in out
    d = plant["deadlines"]
    assert d["periods"] == plant["periods"] == round(plant["t_end_s"] * 100) and d["on_time"] >= 1
    assert f"deadlines: {d['on_time']} of {d['periods']} periods on their own torque" in out
    recorded = custom_data(bag)["dicycle_result"]
    assert (
        recorded["verdict"] == "stopped by signal"
        and recorded["plant"]["t_end_s"] == plant["t_end_s"]
    )
    assert len([m for m in read_messages(bag, ["/state"])]) >= 150


class BusyLoops:
    """Two busy processes (one per core) for the length of a with-block."""

    def __enter__(self):
        self.procs = [
            subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2)
        ]
        return self

    def __exit__(self, *exc):
        for p in self.procs:
            p.kill()
            p.wait()


def test_realtime_default_run_powers_up_and_balances_on_a_busy_machine(tmp_path):
    def run(folder):
        with BusyLoops():
            return run_graph(folder, "--mode", "realtime", "--duration", "6")

    (code, out), tmp_path = realtime_attempts(run, tmp_path)
    assert code == 0, out
    s = summary(tmp_path)
    assert s["verdict"] == "balanced"
    r = rows(tmp_path)
    assert math.degrees(r[0]["pitch"]) == pytest.approx(5.0, abs=0.01)
    assert max(abs(x["pitch"]) for x in r) <= math.radians(6.0)
    assert "auto power-on: powered on" in (tmp_path / "controller.log").read_text()
    d = s["plant"]["deadlines"]
    # how many periods ran on their own torque is the host's timing, not asserted (bench_realtime
    # measures it)
    assert d["periods"] == 600 and d["on_time"] + d["late"] + d["missed"] == 600
    assert d["on_time"] >= 1 and d["latency"]["median_ms"] is not None


class ForeignCommander(Node):
    """Answers every state with its own wheel torque (token 0, not the run's)."""

    def __init__(self, torque, name):
        super().__init__(name)
        self.torque, self.sent = torque, 0
        self.pub = self.create_publisher(WheelTorque, "wheel_torque", QOS)
        self.create_subscription(PlantState, "state", self.on_state, QOS)
        self.latest = None
        self.create_timer(0.005, self.send_latest)

    def on_state(self, msg):
        self.latest = msg.header
        self.send_latest()

    def send_latest(self):
        if self.latest is not None:
            out = WheelTorque(torque=self.torque)
            out.header = self.latest
            self.pub.publish(out)
            self.sent += 1


def test_a_foreign_300_nm_publisher_changes_nothing_in_realtime_and_is_counted(tmp_path):
    def run(folder):
        node = ForeignCommander(300.0, "intruder_300")
        try:
            proc = graph(folder, "--mode", "realtime", "--duration", "4")
            assert spin_until(node, lambda: proc.poll() is not None, timeout=120)
            return finish(proc, 10), node
        finally:
            node.destroy_node()

    ((code, out), node), tmp_path = realtime_attempts(run, tmp_path)
    assert code == 0, out
    assert node.sent > 100
    # refused at the wire, before the token is looked at: it carries no code of the run
    refused = summary(tmp_path)["refused_messages"]["plant"]["/wheel_torque"]
    assert refused["unsigned"] > 100 and "[graph] refused (no valid code of this run): plant: " \
        "/wheel_torque" in out  # fmt: skip
    assert max(abs(x["wheel_torque"]) for x in rows(tmp_path)) < 150.0


def test_a_foreign_nan_at_the_current_stamp_loses_to_the_controller_in_lockstep(tmp_path):
    code, out = run_graph(tmp_path / "clean", "--duration", "3", "--seed", "5")
    assert code == 0, out
    node = ForeignCommander(math.nan, "intruder_nan")
    try:
        # the plant starts once the intruder's state reader is matched too (2 IMUs + 1), so the
        # intruder answers every period: the graph alone starts in about 1.1 s, and once before
        # the intruder had matched (127 of 301 periods answered)
        proc = graph(
            tmp_path / "attacked",
            "--duration",
            "3",
            "--seed",
            "5",
            "-p",
            "plant.start_subscribers:=3",
        )
        assert spin_until(node, lambda: proc.poll() is not None, timeout=120)
        code, out = finish(proc, 10)
    finally:
        node.destroy_node()
    assert code == 0, out
    assert rows(tmp_path / "attacked") == rows(tmp_path / "clean")  # bit-identical
    refused = summary(tmp_path / "attacked")["refused_messages"]["plant"]["/wheel_torque"]
    assert refused["unsigned"] >= 300


def test_the_lockstep_plant_stops_safely_when_its_commander_goes_silent(tmp_path):
    class Answerer(Node):
        def __init__(self):
            super().__init__("answer_50")
            self.answered = 0
            self.pub = self.create_publisher(WheelTorque, "wheel_torque", QOS)
            self.create_subscription(PlantState, "state", self.on_state, QOS)

        def on_state(self, msg):
            if self.answered < 50:
                out = WheelTorque(torque=680.0 * msg.pitch + 80.0 * msg.pitch_rate)
                out.header = msg.header
                self.pub.publish(out)
                self.answered += 1

    result = tmp_path / "plant.json"
    node = Answerer()
    try:
        with node_process(
            "dicycle_plant",
            "plant",
            [("duration", 10.0), ("stall_timeout", 0.5), ("result_json", str(result))],
            log_path=tmp_path / "plant.log",
        ) as proc:
            assert spin_until(node, lambda: proc.poll() is not None, timeout=60.0)
    finally:
        node.destroy_node()
    assert proc.returncode == 5, (tmp_path / "plant.log").read_text()
    r = json.loads(result.read_text())
    assert r["verdict"] == "stalled" and r["t_end_s"] == pytest.approx(0.5)
    assert "stall_timeout = 0.5 s" in r["verdict_line"]


def test_rider_torque_is_taken_only_from_declared_sources(tmp_path):
    class Rider(Node):
        def __init__(self):
            super().__init__("rider_sources_probe")
            self.pub = self.create_publisher(RiderTorque, "rider_torque", QOS)

    result = tmp_path / "plant.json"
    node = Rider()
    try:
        # no commander: the realtime plant waits for an answer to t = 0, then stalls (exit 5)
        with node_process(
            "dicycle_plant",
            "plant",
            [
                ("mode", "realtime"),
                ("start_timeout", 2.0),
                ("rider_sources", "mine:*"),
                ("result_json", str(result)),
            ],
            log_path=tmp_path / "plant.log",
        ) as proc:
            assert spin_until(node, lambda: node.pub.get_subscription_count() > 0, timeout=30.0)
            for source in ["intruder"] * 5 + ["mine:test"] * 3:
                node.pub.publish(RiderTorque(torque=5.0, source=source))
            assert spin_until(node, lambda: proc.poll() is not None, timeout=60.0)
    finally:
        node.destroy_node()
    assert proc.returncode == 5
    r = json.loads(result.read_text())
    assert r["verdict"] == "stalled" and "answered t = 0" in r["verdict_line"]
    assert r["rider_commands"]["rejected"]["foreign"] == 5 and r["rider_commands"]["accepted"] == 3


def sockets_of(pids):
    """(protocol, local address) of every inet socket the processes hold, from ss."""
    out = subprocess.run(["ss", "-H", "-uatnp"], capture_output=True, text=True, timeout=10).stdout
    found = []
    for line in out.splitlines():
        if any(f"pid={p}," in line for p in pids):
            parts = line.split()
            found.append((parts[0], parts[4]))
    return found


def test_no_node_binds_a_socket_beyond_loopback(tmp_path):
    proc = graph(tmp_path, "--duration", "120", "--record", str(tmp_path / "bag"))
    try:
        wait_for_rows(proc, tmp_path, 100, 120)
        pids = json.loads((tmp_path / "pids.json").read_text()).values()
        found = sockets_of(pids)
    finally:
        proc.send_signal(signal.SIGTERM)
        finish(proc, 30)
    assert len(found) >= 2 * len(pids), found
    beyond = [s for s in found if not s[1].startswith("127.")]
    assert not beyond, beyond


TOPICS = PERIOD_TOPICS


def test_five_consecutive_lockstep_bags_hold_every_stamp_of_every_topic_from_t_0(tmp_path):
    want = set(range(0, 101 * 10_000_000, 10_000_000))
    for k in range(5):
        run = tmp_path / f"run{k}"
        code, out = run_graph(
            run, "--duration", "1", "--seed", str(k), "--record", str(run / "bag")
        )
        assert code == 0, out
        stamps = {}
        for m in read_messages(run / "bag"):
            stamps.setdefault(m.topic, set()).add(m.stamp_ns)
        for topic in TOPICS:
            missing = sorted(want - stamps.get(topic, set()))
            assert not missing, (k, topic, missing[:5], len(missing))
        result = custom_data(run / "bag")["dicycle_result"]
        assert result["verdict"] == "balanced" and result["plant"]["periods"] == 100
