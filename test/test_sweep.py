"""Sweeps: spec expansion, Dask (a LocalCluster and a loopback cluster started here), Parquet
rows, resuming after a kill, failing runs as rows."""

from __future__ import annotations

import json
import os
import select
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from dicycle_batch.sweep import BASE_COLUMNS, SpecError, points, run_key, runs

from conftest import ROOT

SWEEP = os.path.join(ROOT, "scripts", "sweep.py")
SPEC = {
    "subjects": ["A", "G"],
    "conditions": ["forward_bump"],
    "repeats": [1],
    "duration": 3.0,
    "sample": {
        "n": 10,
        "seed": 3,
        "params": {
            "controller.k1": {"uniform": [150, 900]},
            "controller.k3": {"loguniform": [2, 80]},
        },
    },
}


def write_spec(tmp_path, spec, name="spec.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(spec))
    return path


def sweep(*args, timeout=300):
    out = subprocess.run(
        [sys.executable, SWEEP, *map(str, args), "--no-progress"],
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    assert out.returncode == 0, out.stdout + out.stderr
    return out.stdout


def rows(path):
    import pyarrow.parquet as pq

    return sorted(pq.read_table(path).to_pylist(), key=lambda r: r["key"])


def without_wall_time(rs):
    """The rows as JSON text (so that NaN equals NaN), without the wall time."""
    return [
        json.dumps({k: v for k, v in r.items() if k != "wall_time_s"}, sort_keys=True) for r in rs
    ]


def test_a_grid_is_the_product_of_its_axes_and_a_sample_repeats_with_its_seed():
    grid = points(
        {"grid": {"controller.k1": {"from": 100, "to": 200, "num": 3}, "controller.k3": [5, 10]}}
    )
    assert len(grid) == 6 and grid[0] == {"controller.k1": 100.0, "controller.k3": 5}
    assert points(SPEC) == points(SPEC) and len(points(SPEC)) == 10
    assert points(SPEC) != points({**SPEC, "sample": {**SPEC["sample"], "seed": 4}})
    assert len(runs(SPEC)) == 20
    one = runs(SPEC)[0]
    assert run_key(one, "v1") == run_key(json.loads(json.dumps(one)), "v1") != run_key(one, "v2")


@pytest.mark.parametrize(
    "spec, message",
    [
        ({"grid": {"controller.k1": [1]}, "sample": {}}, "exactly one"),
        ({"grid": {"k1": [1.0]}}, "node.name"),
        ({"grid": {"controller.k1": {"from": 1, "to": 2}}}, "controller.k1"),
        (
            {"sample": {"n": 2, "seed": 1, "params": {"controller.k1": {"normal": [0, 1]}}}},
            "controller.k1",
        ),
        ({"grid": {"controller.k1": [1.0]}, "subject": ["A"]}, "unknown spec keys"),
    ],
)
def test_a_bad_spec_is_refused_naming_the_key(spec, message):
    with pytest.raises(SpecError, match=message):
        runs(spec)


def test_a_local_and_a_loopback_cluster_give_identical_rows(tmp_path):
    spec = write_spec(tmp_path, SPEC)
    sweep(spec, "--out", tmp_path / "local.parquet", "--workers", "2")
    port = free_port()
    env = dict(os.environ)
    procs = [
        subprocess.Popen(
            ["dask", "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,
        )
    ]
    try:
        for _ in range(2):
            procs.append(
                subprocess.Popen(
                    [
                        "dask",
                        "worker",
                        f"tcp://127.0.0.1:{port}",
                        "--nthreads",
                        "1",
                        "--host",
                        "127.0.0.1",
                        "--no-dashboard",
                    ],
                    env=env,
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.DEVNULL,
                    start_new_session=True,
                )
            )
        wait_for_workers(port, 2, timeout=90)
        sweep(
            spec, "--out", tmp_path / "cluster.parquet", "--scheduler", f"tcp://127.0.0.1:{port}"
        )
    finally:
        for p in reversed(procs):
            os.killpg(p.pid, signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(timeout=10)
    local, cluster = rows(tmp_path / "local.parquet"), rows(tmp_path / "cluster.parquet")
    assert len(local) == 20 and len({r["key"] for r in local}) == 20
    assert without_wall_time(local) == without_wall_time(cluster)
    assert {r["verdict"] for r in local} <= {"balanced", "fell"}
    assert any(r["verdict"] == "balanced" and r["clear_swing"] for r in local)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for_workers(port, n, timeout):
    from dask.distributed import Client

    with Client(f"tcp://127.0.0.1:{port}", timeout=timeout) as client:
        client.wait_for_workers(n, timeout=timeout)


def recorded_keys(path: Path) -> dict:
    """{key: row} of what a sweep has recorded so far: its parts and its pending journal."""
    import pyarrow.parquet as pq

    found = {}
    for part in path.glob("part-*.parquet"):
        found.update({r["key"]: r for r in pq.read_table(part).to_pylist()})
    journal = path / "_pending.jsonl"
    if journal.exists():
        for line in journal.read_text().splitlines():
            try:
                row = json.loads(line)
            except ValueError:
                continue
            found[row["key"]] = row
    return found


def group_members(pgid: int) -> dict:
    """{pid: command line} of the live processes in process group `pgid` [Linux /proc]."""
    members = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as fh:
                fields = fh.read().rsplit(")", 1)[1].split()
            with open(f"/proc/{entry}/cmdline", "rb") as fh:
                cmdline = fh.read().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if int(fields[2]) == pgid and fields[0] != "Z":
            members[int(entry)] = cmdline
    return members


def kill_group_but_its_resource_tracker(pgid: int) -> None:
    """SIGKILL every process of the group except multiprocessing's resource tracker, which a
    crashed driver leaves behind: it sees its pipe close and unlinks the semaphores the
    LocalCluster made (/dev/shm/sem.mp-*; killed with the rest, it leaked 6 a run)."""
    members = group_members(pgid)
    trackers = [pid for pid, cmd in members.items() if "resource_tracker" in cmd]
    for pid in members:
        if pid not in trackers:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
    for pid in trackers:  # it exits once every user is gone: wait on its pidfd
        try:
            fd = os.pidfd_open(pid)
        except ProcessLookupError:
            continue
        try:
            if not select.select([fd], [], [], 30.0)[0]:
                os.kill(pid, signal.SIGKILL)
        finally:
            os.close(fd)


def test_a_killed_sweep_resumes_losing_and_repeating_nothing(tmp_path):
    spec = write_spec(tmp_path, {**SPEC, "duration": 8.0})
    out = tmp_path / "r.parquet"
    proc = subprocess.Popen(
        [
            sys.executable,
            SWEEP,
            str(spec),
            "--out",
            str(out),
            "--workers",
            "1",
            "--flush-rows",
            "3",
            "--no-progress",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )
    deadline = time.monotonic() + 240
    while len(recorded_keys(out)) < 5 and time.monotonic() < deadline:
        try:  # waits on the driver's exit, looking at the files it writes in between
            proc.wait(timeout=0.05)
            break
        except subprocess.TimeoutExpired:
            pass
    kill_group_but_its_resource_tracker(proc.pid)  # the driver and its workers, mid-sweep
    proc.wait(timeout=30)
    before = recorded_keys(out)
    assert 5 <= len(before) < 20, proc.stdout.read()
    log = sweep(spec, "--out", out, "--workers", "1")
    assert f"{len(before)} already in" in log and f"{20 - len(before)} to run" in log, log
    after = {r["key"]: r for r in rows(out)}
    assert len(after) == 20 == len(rows(out))  # nothing twice
    for key, row in before.items():  # nothing lost or rerun
        assert after[key]["wall_time_s"] == pytest.approx(row["wall_time_s"])
    assert "0 to run" in sweep(spec, "--out", out, "--workers", "1")


def test_a_run_that_fails_is_a_row_with_its_error_and_the_schema_is_fixed(tmp_path):
    import pyarrow.parquet as pq

    spec = write_spec(
        tmp_path,
        {
            "subjects": ["A"],
            "conditions": ["forward_flat"],
            "repeats": [1],
            "duration": 1.0,
            "grid": {"estimator.filter": ["kalman", "nonsense"], "controller.k1": [340]},
        },
    )
    sweep(spec, "--out", tmp_path / "e.parquet", "--workers", "1")
    by_filter = {r["estimator.filter"]: r for r in rows(tmp_path / "e.parquet")}
    assert by_filter["kalman"]["verdict"] == "balanced" and by_filter["kalman"]["error"] == ""
    bad = by_filter["nonsense"]
    assert (
        bad["verdict"] == "bad parameters" and bad["exit_code"] == 2 and "filter" in bad["error"]
    )
    schema = pq.read_table(tmp_path / "e.parquet").schema
    for name, kind in BASE_COLUMNS:
        assert (
            str(schema.field(name).type)
            == {"string": "string", "int64": "int64", "float64": "double", "bool_": "bool"}[kind]
        ), name
    assert str(schema.field("estimator.filter").type) == "string"
    assert str(schema.field("controller.k1").type) == "double"


def test_rows_name_their_blas_kernel_and_the_gain_map_says_when_kernels_are_mixed(tmp_path):
    """scripts/gain_map.py on a 2 x 2 (k1, k3) sweep: a figure and a table per subject and
    condition, and a line naming the OpenBLAS kernel that computed the rows; a results file
    whose rows come from two kernels (workers on unlike CPUs) says so (docs/reproducibility.md)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from dicycle_common.numerics import numerics

    spec = write_spec(
        tmp_path,
        {
            "subjects": ["A"],
            "conditions": ["forward_bump"],
            "repeats": [1],
            "duration": 3.0,
            "grid": {"controller.k1": [150, 600], "controller.k3": [2, 40]},
        },
    )
    results = tmp_path / "g.parquet"
    sweep(spec, "--out", results, "--workers", "1")
    got = rows(results)
    core = numerics()["blas_core"]
    assert len(got) == 4 and {r["blas_core"] for r in got} == {core}
    gain_map = [sys.executable, os.path.join(ROOT, "scripts", "gain_map.py")]
    out = subprocess.run(
        [*gain_map, str(results), "--out", str(tmp_path / "map")],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stdout + out.stderr
    assert (tmp_path / "map" / "gain_map_A_forward_bump.png").stat().st_size > 10_000
    table = (tmp_path / "map" / "gain_map.md").read_text()
    assert "## A, forward_bump" in table and "| k3' [N·m·s/rad] | nonlinear edge k1' |" in table
    assert f"Arithmetic: OpenBLAS kernel {core} (4 runs)." in table
    got[0]["blas_core"] = "SkylakeX" if core != "SkylakeX" else "Haswell"
    mixed = tmp_path / "mixed.parquet"
    pq.write_table(
        pa.Table.from_pylist(got, schema=pq.read_schema(next(results.glob("part-*.parquet")))),
        mixed,
    )
    out = subprocess.run(
        [*gain_map, str(mixed), "--out", str(tmp_path / "map2")],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stdout + out.stderr
    assert "**Arithmetic: 2 OpenBLAS kernels**" in (tmp_path / "map2" / "gain_map.md").read_text()


def test_the_sweeps_cluster_takes_work_only_from_its_own_client_and_serves_no_dashboard():
    """Measured on cf5c450: any local process could connect to the sweep's scheduler
    (127.0.0.1, no authentication) and run code in its workers, and port 8787 answered. Now:
    TLS with the cluster's own temporary certificates; no HTTP route (issue 41, point 6)."""
    import operator
    import urllib.error
    import urllib.request

    from dask.distributed import Client
    from distributed.security import Security

    from dicycle_launch.sweep import local_cluster

    cluster = local_cluster(1)
    try:
        address = cluster.scheduler_address
        assert address.startswith("tls://127.0.0.1:"), address
        with Client(cluster) as own:
            assert own.submit(operator.add, 40, 2).result(timeout=60) == 42
        refused = {}
        for label, connect in (
            ("no certificate", lambda: Client(address, timeout=5)),
            ("certificates of its own", lambda: Client(address, security=Security.temporary(),
                                                       timeout=5)),
            ("plain TCP", lambda: Client(address.replace("tls://", "tcp://"), timeout=5)),
        ):  # fmt: skip
            try:
                foreign = connect()
            except (OSError, TypeError) as err:
                refused[label] = type(err).__name__
            else:
                foreign.close()
        assert set(refused) == {"no certificate", "certificates of its own", "plain TCP"}
        ports = [s.getsockname()[1] for s in cluster.scheduler.http_server._sockets.values()]
        assert ports and 8787 not in ports
        for port in ports:
            for path in ("/status", "/info/main/workers.html", "/json/counts.json", "/metrics"):
                with pytest.raises(urllib.error.HTTPError) as err:
                    urllib.request.urlopen(f"http://127.0.0.1:{port}{path}", timeout=10)
                assert err.value.code == 404, path
    finally:
        cluster.close()
