"""The stop watchdog (dicycle_common.stop_watch) in real processes, without ROS: a process that
hangs after its stop signal, or in its teardown, still ends, with the code and the report the
module promises; one that does not hang ends as it would without the watch."""

import signal
import subprocess
import sys
import textwrap

import pytest

from dicycle_common.stop_watch import EXIT_STOP_HUNG, WATCHDOG_MARK, StopWatch

READY = "ready"
PRELUDE = """
import os, signal, sys, threading, time
from dicycle_common.stop_watch import StopWatch
# set by SIGINT; the scripts wait on it (bounded), not in a sleep loop
stopped = threading.Event()
signal.signal(signal.SIGINT, lambda *_: stopped.set())
"""


def start(body: str) -> subprocess.Popen:
    code = PRELUDE + textwrap.dedent(body)
    return subprocess.Popen(
        [sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )


def wait_ready(proc):
    line = proc.stdout.readline()
    assert line.strip() == READY, line + proc.stdout.read()


def end(proc, timeout=30.0):
    """(exit code, output) of a process that must end by itself within `timeout` s."""
    try:
        out, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
        pytest.fail(f"the watched process did not end within {timeout} s:\n{out}")
    return proc.returncode, out


def test_a_node_stuck_after_its_stop_signal_exits_with_the_stop_code_and_its_stacks():
    proc = start(f"""
        watch = StopWatch("stuck", stop_limit=0.5).start()
        watch.phase("spin")
        def spin_that_never_ends():
            print("{READY}", flush=True)
            threading.Event().wait()          # as a wait in C that never returns to the loop
        spin_that_never_ends()
    """)
    wait_ready(proc)
    proc.send_signal(signal.SIGINT)
    code, out = end(proc)
    assert code == EXIT_STOP_HUNG, out
    assert (
        f"stuck: {WATCHDOG_MARK} the node was still in its spin phase 0.5 s after the stop signal"
        in out
    )
    assert "spin_that_never_ends" in out  # the main thread's stack


def test_a_hung_teardown_exits_with_the_code_the_work_earned():
    proc = start(f"""
        watch = StopWatch("plant", teardown_limit=0.5).start()
        watch.teardown(3)
        def destroy_node():
            print("{READY}", flush=True)
            threading.Event().wait()
        destroy_node()
    """)
    wait_ready(proc)
    code, out = end(proc)
    assert code == 3, out
    assert (
        f"plant: {WATCHDOG_MARK} the teardown (destroy_node, rclpy shutdown) still ran 0.5 s"
        in out
    )
    assert "exiting with code 3" in out and "destroy_node" in out


def test_a_teardown_that_holds_the_gil_is_ended_by_faulthandlers_thread():
    """A C call that keeps the GIL stops every Python thread, the watch's too: faulthandler's
    own thread, armed by teardown(), prints the stacks and exits with code 1."""
    proc = start(f"""
        import ctypes
        watch = StopWatch("plant", teardown_limit=0.3).start()
        watch.teardown(0)
        libc = ctypes.PyDLL(None)                     # PyDLL: the call keeps the GIL
        mutex = ctypes.create_string_buffer(64)       # zeros: PTHREAD_MUTEX_INITIALIZER
        libc.pthread_mutex_lock(mutex)
        def locked_twice():
            print("{READY}", flush=True)
            libc.pthread_mutex_lock(mutex)            # a normal mutex: deadlock
        locked_twice()
    """)
    wait_ready(proc)
    code, out = end(proc)
    assert code == 1, out
    assert "Timeout" in out and "locked_twice" in out
    assert WATCHDOG_MARK not in out  # the Python thread never ran


def test_a_node_that_stops_in_time_ends_with_its_own_code_and_no_report():
    proc = start(f"""
        watch = StopWatch("fine", stop_limit=1.0, teardown_limit=1.0).start()
        watch.phase("spin")
        print("{READY}", flush=True)
        assert stopped.wait(30)
        watch.teardown(0)
        watch.finish()
        assert signal.set_wakeup_fd(-1) == -1         # the wake-up fd was given back
        # nothing may fire after finish(): the absence needs the limits (and faulthandler's
        # backstop, 1 s later) to pass, so this one wait is on time itself
        time.sleep(1.0 + 1.2)
        sys.exit(5)
    """)
    wait_ready(proc)
    proc.send_signal(signal.SIGINT)
    code, out = end(proc)
    assert code == 5, out
    assert WATCHDOG_MARK not in out and "Timeout" not in out


def test_no_stop_limit_lets_the_work_run_on_after_the_signal():
    """The recorder's case: it drains and closes its bag however long that takes."""
    proc = start(f"""
        watch = StopWatch("recorder", stop_limit=None, teardown_limit=0.3).start()
        watch.phase("close")
        print("{READY}", flush=True)
        assert stopped.wait(30)
        time.sleep(1.0)                               # the close's work, longer than any limit set
        watch.teardown(0)
        watch.finish()
        print("closed", flush=True)
    """)
    wait_ready(proc)
    proc.send_signal(signal.SIGINT)
    code, out = end(proc)
    assert code == 0 and "closed" in out and WATCHDOG_MARK not in out, out


def test_sigusr1_prints_the_stacks_and_the_process_goes_on():
    proc = start(f"""
        watch = StopWatch("looked_at").start()
        def working():
            print("{READY}", flush=True)
            assert stopped.wait(30)
        working()
        watch.teardown(0)
        watch.finish()
    """)
    wait_ready(proc)
    proc.send_signal(signal.SIGUSR1)
    # the dump goes to the same pipe: read up to the stack's line, then stop the process
    seen = []
    while not any("working" in ln for ln in seen):
        line = proc.stdout.readline()
        assert line, "".join(seen)
        seen.append(line)
    proc.send_signal(signal.SIGINT)
    code, out = end(proc)
    assert code == 0, "".join(seen) + out


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"stop_limit": 0.0}, "stop_limit"),
        ({"stop_limit": -1.0}, "stop_limit"),
        ({"teardown_limit": 0.0}, "teardown_limit"),
        ({"teardown_limit": float("nan")}, "teardown_limit"),
    ],
)
def test_limits_must_be_positive(kwargs, name):
    with pytest.raises(ValueError, match=name):
        StopWatch("x", **kwargs)


def test_the_launcher_kills_a_node_deaf_to_sigint_after_its_stacks_and_says_so(tmp_path):
    """graph.py's stop: SIGINT, the grace, SIGUSR1 (the node prints its stacks), SIGKILL; the
    run's summary names the node (stop_problems), and a node that ended cleanly is not named."""
    from dicycle_launch.outcome import stop_problems
    from dicycle_launch.processes import Child, stop_children
    from dicycle_launch.specs import NodeSpec

    deaf = PRELUDE + textwrap.dedent(f"""
        watch = StopWatch("deaf", stop_limit=None).start()    # no limit: only the launcher ends it
        def deaf_to_sigint():
            print("{READY}", flush=True)
            threading.Event().wait()
        deaf_to_sigint()
    """)
    fine = PRELUDE + f"print('{READY}', flush=True)\nstopped.wait(30)\n"
    children = []
    for name, code in (("deaf", deaf), ("fine", fine)):
        log = open(tmp_path / f"{name}.log", "w+", encoding="utf-8")
        proc = subprocess.Popen(
            [sys.executable, "-c", code],
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        children.append(Child(NodeSpec(name, "pkg", "exe", "m:C"), proc, log))
    for c in children:
        with open(c.log.name, encoding="utf-8") as fh:
            for _ in range(3000):  # 30 s at most: both processes are up
                if READY in fh.read():
                    break
                fh.seek(0)
                assert c.proc.poll() is None, fh.read()
                try:
                    c.proc.wait(timeout=0.01)
                except subprocess.TimeoutExpired:
                    pass
            else:
                pytest.fail(f"{c.spec.name} did not start")
    stop_children(children, grace=0.5)
    deaf_child, fine_child = children
    assert deaf_child.killed and deaf_child.code == -signal.SIGKILL
    assert not fine_child.killed and fine_child.code == 0
    log = (tmp_path / "deaf.log").read_text()
    assert "deaf_to_sigint" in log  # SIGUSR1's dump came before the kill
    problems = stop_problems(children)
    assert list(problems) == ["deaf"] and "killed with SIGKILL" in problems["deaf"][0]


def test_a_teardown_that_held_the_gil_is_a_stop_problem_of_the_run(tmp_path):
    """Measured on cf5c450: such a node exited with code 1 after 3.5 s, and the run's summary had
    stop_problems {} and printed no warning (issue 41, point 3). The launcher's account names it
    now, from its exit code (faulthandler writes no watchdog line)."""
    from dicycle_launch.outcome import stop_problems
    from dicycle_launch.processes import Child, stop_children
    from dicycle_launch.specs import NodeSpec

    code = PRELUDE + textwrap.dedent(f"""
        import ctypes
        print("{READY}", flush=True)
        stopped.wait(30)
        watch = StopWatch("plant", teardown_limit=0.3).start()
        watch.teardown(0)
        libc = ctypes.PyDLL(None)
        mutex = ctypes.create_string_buffer(64)
        libc.pthread_mutex_lock(mutex)
        libc.pthread_mutex_lock(mutex)
    """)
    log = open(tmp_path / "plant.log", "w+", encoding="utf-8")
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE,
                            stderr=log, text=True, start_new_session=True)  # fmt: skip
    wait_ready(proc)
    child = Child(NodeSpec("plant", "pkg", "exe", "m:C"), proc, log)
    stop_children([child], grace=10.0)
    assert child.code == 1 and not child.killed
    problems = stop_problems([child])
    assert list(problems) == ["plant"], problems
    assert problems["plant"] == ["ended with exit code 1, not 0 (see plant.log)"]
