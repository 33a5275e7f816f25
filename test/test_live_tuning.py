"""Live tuning is audited (issue 41, point 2): every accepted live parameter change is printed
on the launcher's terminal as it happens and kept in summary.json and the bag's metadata;
--no-live-tuning makes the controller refuse every change, with the reason. Over real DDS,
with the dicycle CLI as a user changes a gain."""

import json
import os
import select
import signal
import subprocess
import sys
import time

from dicycle_analysis.bags import bag_metadata

from conftest import ROOT

DICYCLE = os.path.join(ROOT, "install", "dicycle_cli", "bin", "dicycle")
GRAPH = os.path.join(ROOT, "scripts", "graph.py")


def start_graph(run, *extra):
    return subprocess.Popen(
        [sys.executable, "-u", GRAPH, "--mode", "realtime", "--duration", "60",
         "--run-dir", str(run), *extra],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True,
    )  # fmt: skip


def read_until(proc, needle, timeout):
    """The graph's output up to the first line holding `needle` (bounded waits on the pipe,
    read unbuffered so that select sees every line)."""
    text, deadline = "", time.monotonic() + timeout
    while time.monotonic() < deadline:
        ready, _, _ = select.select([proc.stdout], [], [], 0.5)
        if not ready:
            continue
        chunk = os.read(proc.stdout.fileno(), 65536)
        if not chunk:
            break  # the graph ended
        text += chunk.decode("utf-8", "replace")
        hits = [ln for ln in text.splitlines() if needle in ln]
        if hits:
            return hits[0]
    raise AssertionError(f"no {needle!r} within {timeout} s:\n{text}")


def cli(*args):
    return subprocess.run([DICYCLE, *args], capture_output=True, text=True, timeout=60)


def stop(proc):
    os.killpg(proc.pid, signal.SIGINT)
    out, _ = proc.communicate(timeout=60)
    return out.decode("utf-8", "replace")


def test_an_accepted_live_change_is_printed_and_kept_in_the_summary_and_the_bag(tmp_path):
    run = tmp_path / "run"
    proc = start_graph(run, "--record", str(run / "bag"))
    try:
        wait_for_node(proc, "/controller")
        done = cli("param", "set", "/controller", "k3", "31.5")
        assert done.stdout.strip() == "Set parameter successful", done.stdout + done.stderr
        line = read_until(proc, "live change:", 30)
        assert "live change: controller.k3 = 31.5 (was 40.0) at t = " in line
    finally:
        out = stop(proc)
    assert proc.returncode == 130, out
    summary = json.loads((run / "summary.json").read_text())
    [change] = summary["live_changes"]
    assert change["node"] == "controller" and change["name"] == "k3"
    assert change["value"] == 31.5 and change["was"] == 40.0 and change["t"] > 0
    meta = bag_metadata(run / "bag")
    assert meta["custom_data"]["live_parameter_changes"] == summary["live_changes"]
    # the analysis of the loop that ran: its margins after the change, and a note that says so
    from dicycle_analysis.report import analyse_bag

    out = analyse_bag(run / "bag")
    assert out["parameters"]["controller"]["k3"] == 31.5
    assert any("controller.k3 40.0 -> 31.5 at t = " in note for note in out["notes"]), out["notes"]


def test_the_analysis_applies_live_changes_in_order_and_leaves_the_recorded_ones_alone():
    from dicycle_analysis.report import after_live_changes

    recorded = {"controller": {"k1": 340.0, "k3": 40.0}, "plant": {"rider": "A"}}
    changes = [
        {"node": "controller", "t": 1.0, "name": "k3", "value": 30.0, "was": 40.0},
        {"node": "controller", "t": 2.5, "name": "k3", "value": 20.0, "was": 30.0},
        {"node": "controller", "t": 3.0, "name": "k1", "value": 400.0, "was": 340.0},
    ]
    params, note = after_live_changes(recorded, changes)
    assert params["controller"] == {"k1": 400.0, "k3": 20.0} and params["plant"] == {"rider": "A"}
    assert recorded["controller"] == {"k1": 340.0, "k3": 40.0}
    assert note.count(" -> ") == 3 and "at t = 2.500 s" in note
    assert after_live_changes(recorded, []) == (recorded, "")
    assert after_live_changes({}, changes) == ({}, "")  # a vehicle's bag: no loop to change


def test_no_live_tuning_refuses_every_change_with_the_reason(tmp_path):
    run = tmp_path / "run"
    proc = start_graph(run, "--no-live-tuning")
    try:
        wait_for_node(proc, "/controller")
        refused = cli("param", "set", "/controller", "k3", "31.5")
        assert refused.returncode == 1
        assert "live tuning is off for this run" in refused.stdout, refused.stdout
        assert cli("param", "get", "/controller", "k3").stdout.strip() == "Double value is: 40.0"
    finally:
        out = stop(proc)
    assert "live change" not in out
    assert json.loads((run / "summary.json").read_text())["live_changes"] == []


def wait_for_node(proc, name, timeout=60.0):
    """Until `dicycle node list` shows `name` (each call is bounded), the graph still running."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        assert proc.poll() is None, proc.communicate()[0].decode()
        if name in cli("node", "list").stdout.split():
            return
    raise AssertionError(f"{name} did not appear within {timeout} s")
