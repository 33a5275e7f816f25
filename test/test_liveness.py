"""A run never waits for ever (issue 41, point 3): a node that stops making progress ends the
run within 2 s with the verdict "node hung: NAME (...)" and exit code 8, in lockstep and in
realtime, and the launcher is gone soon after. The watch itself is pure (dicycle_launch.liveness)
and tested first on made-up progress; then real node processes are stopped (SIGSTOP, as Ctrl-Z
or a debugger) over real DDS."""

import json
import os
import signal
import subprocess
import time

import pytest

from dicycle_common.exit_codes import EXIT_CODES
from dicycle_launch import liveness
from dicycle_launch.liveness import Watch
from dicycle_launch.specs import LOOP_NODES

NODES = ("plant", "frame_imu", "rider_imu", "estimator", "controller", "recorder")


def drive(steps, stopped_from=None, stopped_name=None, quiet_name=None, quiet_from=None,
          dt=0.01, bound=3.0, periods_per_step=1):  # fmt: skip
    """Feed a Watch `steps` polls `dt` apart of a loop whose plant runs `periods_per_step` a poll:
    every node ticks once a period, but `quiet_name` stops ticking from step `quiet_from`,
    `stopped_name` is reported stopped from step `stopped_from`. (step, verdict) or None."""
    watch = Watch(LOOP_NODES, bound)
    counts = dict.fromkeys(NODES, 0)
    for step in range(1, steps + 1):
        for name in NODES:
            silent = (name == quiet_name and step >= quiet_from) or (
                name == stopped_name and step >= stopped_from
            )
            if not silent:
                counts[name] = step * periods_per_step
        if stopped_name is not None and step >= stopped_from and stopped_name in LOOP_NODES:
            counts["plant"] = stopped_from * periods_per_step  # the loop waits for it
        stopped = {n: n == stopped_name and step >= stopped_from for n in NODES}
        verdict = watch.observe(step * dt, dict(counts), stopped)
        if verdict is not None:
            return step, verdict
    return None


@pytest.mark.parametrize(
    "name, after_s",
    [("plant", liveness.STOPPED_LOOP), ("estimator", liveness.STOPPED_LOOP),
     ("frame_imu", liveness.STOPPED_LOOP), ("controller", liveness.STOPPED_LOOP),
     ("recorder", liveness.STOPPED_OFF_LOOP), ("rider_imu", liveness.STOPPED_OFF_LOOP)],
)  # fmt: skip
def test_a_stopped_process_is_hung_after_its_bound_and_not_before(name, after_s):
    step, verdict = drive(1000, stopped_from=100, stopped_name=name, dt=0.01)
    assert verdict.startswith(f"{name} (stopped, no output for ")
    assert (step - 100) * 0.01 == pytest.approx(after_s, abs=0.011)


@pytest.mark.parametrize("name", ["recorder", "rider_imu"])
def test_an_off_loop_node_silent_while_the_plant_runs_half_the_history_is_hung(name):
    step, verdict = drive(2000, quiet_name=name, quiet_from=100, periods_per_step=1)
    assert step - 99 == liveness.HANG_PERIODS_OFF_LOOP  # its last output at step 99
    assert verdict.startswith(f"{name} (no output for ")
    assert f"while the plant ran {liveness.HANG_PERIODS_OFF_LOOP} periods" in verdict


def test_a_loop_node_silent_while_the_realtime_plant_runs_on_is_hung_after_50_periods():
    step, verdict = drive(2000, quiet_name="estimator", quiet_from=100)
    assert step - 99 == liveness.HANG_PERIODS_LOOP and verdict.startswith("estimator (")


def test_a_plant_without_a_period_for_its_bound_is_hung_and_start_up_never_counts():
    watch = Watch(LOOP_NODES, 3.0)
    quiet = dict.fromkeys(NODES, 0)
    for k in range(1000):  # 10 s of start-up: nothing has any output yet
        assert watch.observe(k * 0.01, quiet, {}) is None
    assert watch.observe(10.0, dict(quiet, plant=1), {}) is None
    assert watch.observe(12.99, dict(quiet, plant=1), {}) is None
    assert watch.observe(13.0, dict(quiet, plant=1), {}) == "plant (no period for 3.0 s)"


def test_a_slow_but_live_loop_and_short_stops_are_never_hung():
    assert drive(3000, periods_per_step=1) is None  # 30 s of a loop at any pace
    watch = Watch(LOOP_NODES, 3.0)
    counts = dict.fromkeys(NODES, 0)
    for k in range(1, 3000):
        for name in NODES:
            counts[name] = k
        stopped = {"recorder": (k // 30) % 2 == 1}  # stopped 0.3 s at a time, 50 times
        assert watch.observe(k * 0.01, dict(counts, recorder=k - k % 60), stopped) is None


@pytest.mark.parametrize("mode, bound", [("lockstep", 3.0), ("realtime", 3.0)])
def test_the_plants_bound_in_wall_time(mode, bound):
    assert liveness.plant_bound(mode, 2.0) == bound


def test_process_stopped_reads_the_process_state():
    import subprocess
    import sys

    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        assert not liveness.process_stopped(child.pid)
        os.kill(child.pid, signal.SIGSTOP)
        deadline = time.monotonic() + 10
        while not liveness.process_stopped(child.pid):  # the state changes asynchronously
            assert time.monotonic() < deadline
            os.sched_yield()
    finally:
        child.kill()
        child.wait()
    assert not liveness.process_stopped(child.pid)


# ---- real node processes over DDS ------------------------------------------------------------


@pytest.mark.parametrize(
    "name, mode, record",
    [("plant", "lockstep", False), ("plant", "realtime", False),
     ("estimator", "realtime", False), ("recorder", "lockstep", True),
     ("rider_imu", "lockstep", False)],
)  # fmt: skip
def test_a_stopped_node_ends_the_run_node_hung_within_2_s(tmp_path, name, mode, record):
    """Measured on cf5c450: a stopped plant hung the run for ever (no verdict after 20 s); a
    stopped estimator ended 'fell' and the launcher 6.9-9.0 s later; a stopped recorder or rider
    IMU lost the rest of its topic with the verdict 'balanced', exit 0."""
    from ros_helpers import finish, graph_process, wait_for_rows

    run = tmp_path / "run"
    args = ["--mode", mode, "--duration", "60"]
    if record:
        args += ["--record", str(run / "bag")]
    proc = graph_process(run, *args)
    try:
        wait_for_rows(proc, run, 150, timeout=120)
        pid = json.loads((run / "pids.json").read_text())[name]
        os.kill(pid, signal.SIGSTOP)
        stopped_at = time.monotonic()
        code, out = finish(proc, 30)
        ended = time.monotonic() - stopped_at
    finally:
        if proc.poll() is None:
            proc.kill()
    assert code == EXIT_CODES["node hung"] == 8, out
    verdict = [ln for ln in out.splitlines() if "verdict:" in ln][-1]
    assert f"verdict: node hung: {name} (" in verdict, out
    bound = liveness.STOPPED_OFF_LOOP if name not in LOOP_NODES else liveness.STOPPED_LOOP
    assert ended < bound + 2.0 + 1.0, (ended, out)  # the bound, 2 s to end, 1 s of slack
    summary = json.loads((run / "summary.json").read_text())
    assert summary["verdict"] == "node hung" and summary["exit_code"] == 8
    if record:  # the stopped recorder was woken and closed its bag, with the verdict in it
        from dicycle_analysis.bags import bag_metadata

        meta = bag_metadata(run / "bag")
        assert meta["custom_data"]["dicycle_result"]["exit_code"] == 8
        # ... and lost nothing: every loop topic holds every stamp up to where the plant stopped
        account = summary["record_account"]
        assert len(account) >= 7 and meta["custom_data"]["record_account"] == account
        assert {topic: entry["missing"] for topic, entry in account.items()} == dict.fromkeys(
            account, 0
        )


def test_the_board_never_reads_a_counter_backwards_while_its_node_writes(tmp_path):
    """A counter read while its node updates it is whole: with struct.pack_into (byte by byte)
    the launcher read 1066 backward values in 495,000 reads, and called a live rider IMU hung."""
    from dicycle_common import progress

    board = progress.Board(tmp_path / "progress.bin", ["plant", "rider_imu"])
    child = os.fork()
    if child == 0:  # the node: counts as fast as it can
        try:
            os.environ[progress.ENV] = board.env_for("rider_imu")
            progress._counter = None
            counter = progress.counter()
            for _ in range(400_000):
                counter.tick()
        finally:
            os._exit(0)
    last = backwards = reads = 0
    while os.waitpid(child, os.WNOHANG) == (0, 0):
        value = board.read()["rider_imu"]
        backwards += value < last
        last, reads = max(last, value), reads + 1
    assert board.read() == {"plant": 0, "rider_imu": 400_000}
    assert reads > 1000 and backwards == 0
    board.close()


def test_a_plant_held_by_flow_control_is_not_hung_and_the_recorder_is_after_3_s():
    watch = Watch(LOOP_NODES, 3.0, flow_window=500)
    counts = dict.fromkeys(NODES, 0)
    for k in range(1, 200):  # all run; the recorder's mark is its latest state + 1
        counts = dict.fromkeys(NODES, k)
        assert watch.observe(k * 0.01, counts, {}) is None
    held = dict(dict.fromkeys(NODES, 700), recorder=199)  # 501 ahead: the plant waits
    for step in range(299):  # 2.99 s of waiting: neither is hung yet
        assert watch.observe(2.0 + step * 0.01, held, {}) is None
    assert watch.observe(5.0, held, {}) == "recorder (the loop waited 3.0 s for it)"


def wait_until_held(proc, run, timeout):
    """Until the plant's state.csv has not grown for 0.5 s (waits on the graph process, 20 ms
    at most each); a loop that runs on fails the test after `timeout` s."""
    from dicycle_launch.outcome import state_rows

    deadline = time.monotonic() + timeout
    rows, since = state_rows(run), time.monotonic()
    while time.monotonic() - since < 0.5:
        assert time.monotonic() < deadline, "the loop ran on without its recorder"
        try:
            proc.wait(timeout=0.02)
        except subprocess.TimeoutExpired:
            now = state_rows(run)
            if now != rows:
                rows, since = now, time.monotonic()
            continue
        pytest.fail(f"the graph ended (exit {proc.returncode}) while its recorder was stopped")


def test_a_stopped_recorder_holds_the_lockstep_loop_and_loses_nothing(tmp_path):
    """Flow control (issue 41, point 4): the lockstep plant runs at most 500 periods ahead of the
    recorder's /state writes, so a stopped recorder holds the loop (its rows stop growing) and,
    let run again, loses nothing. Without it (-p plant.flow_window:=0) the loop ran on, and the
    recorder was called hung after 506 periods with nothing written."""
    from ros_helpers import finish, graph_process, wait_for_rows

    run = tmp_path / "run"
    proc = graph_process(run, "--duration", "20", "--record", str(run / "bag"))
    try:
        wait_for_rows(proc, run, 150, timeout=120)
        pid = json.loads((run / "pids.json").read_text())["recorder"]
        os.kill(pid, signal.SIGSTOP)
        try:  # until the plant waits for the stopped recorder: its rows stop growing
            wait_until_held(proc, run, timeout=10)
        finally:
            os.kill(pid, signal.SIGCONT)
        code, out = finish(proc, 120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert code == 0, out
    account = json.loads((run / "summary.json").read_text())["record_account"]
    assert len(account) >= 7
    assert all(entry["missing"] == 0 and entry["expected"] == 2001 for entry in account.values())
