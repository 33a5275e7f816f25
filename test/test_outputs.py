"""Nothing a user does by mistake damages a recorded result: an output path that is taken is
refused before anything is written, with exit 2 and one line (issue 42, point 1)."""

import contextlib
import errno
import json
import os
import subprocess
import sys

import pytest
import yaml

from conftest import ROOT

GRAPH = os.path.join(ROOT, "scripts", "graph.py")
RUN_DEFAULT = os.path.join(ROOT, "scripts", "run_default.sh")
SHORT = ["--engine", "batch", "--duration", "0.3"]


def snapshot(folder):
    """{relative path: bytes} of every file below `folder`."""
    out = {}
    for base, _dirs, files in os.walk(folder):
        for name in files:
            path = os.path.join(base, name)
            with open(path, "rb") as fh:
                out[os.path.relpath(path, folder)] = fh.read()
    return out


def run(cmd, tmp_path):
    env = dict(os.environ, DICYCLE_RUNS=str(tmp_path / "runs"))
    return subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=env)


def test_a_refused_record_leaves_the_existing_bag_and_every_folder_as_they_were(tmp_path):
    bag = tmp_path / "bag"
    first = run([sys.executable, GRAPH, *SHORT, "--record", str(bag), "--run-dir",
                 str(tmp_path / "first")], tmp_path)  # fmt: skip
    assert first.returncode == 0, first.stdout + first.stderr
    before = snapshot(bag)
    assert "metadata.yaml" in before
    again = run(["bash", RUN_DEFAULT, *SHORT, "--record", str(bag)], tmp_path)
    assert again.returncode == 2, again.stdout + again.stderr
    assert "Traceback" not in again.stdout + again.stderr
    refusals = [ln for ln in again.stderr.splitlines() if "refused" in ln]
    assert len(refusals) == 1 and str(bag) in refusals[0], again.stderr
    assert snapshot(bag) == before
    assert not (tmp_path / "runs").exists() or not os.listdir(tmp_path / "runs")


def test_a_run_folder_that_holds_a_run_is_refused_unless_overwrite_which_clears_it(tmp_path):
    folder = tmp_path / "run"
    assert run([sys.executable, GRAPH, *SHORT, "--run-dir", str(folder)], tmp_path).returncode == 0
    (folder / "run.png").write_bytes(b"an earlier figure")
    before = snapshot(folder)
    refused = run([sys.executable, GRAPH, *SHORT, "--run-dir", str(folder)], tmp_path)
    assert refused.returncode == 2 and "--overwrite" in refused.stderr, refused.stderr
    assert snapshot(folder) == before
    replaced = run([sys.executable, GRAPH, *SHORT, "--run-dir", str(folder), "--overwrite"],
                   tmp_path)  # fmt: skip
    assert replaced.returncode == 0, replaced.stdout + replaced.stderr
    assert not (folder / "run.png").exists() and (folder / "summary.json").exists()


def test_overwrite_never_clears_a_folder_that_holds_no_run(tmp_path):
    folder = tmp_path / "notes"
    folder.mkdir()
    (folder / "thesis.tex").write_text("mine")
    out = run([sys.executable, GRAPH, *SHORT, "--run-dir", str(folder), "--overwrite"], tmp_path)
    assert out.returncode == 2 and "holds no run" in out.stderr, out.stderr
    assert snapshot(folder) == {"thesis.tex": b"mine"}


def test_params_yaml_holds_every_parameter_of_every_node_defaults_included(tmp_path):
    import yaml

    from dicycle_launch.specs import NODES, node_defaults

    folder = tmp_path / "run"
    out = run([sys.executable, GRAPH, *SHORT, "--run-dir", str(folder)], tmp_path)
    assert out.returncode == 0, out.stdout + out.stderr
    doc = yaml.safe_load((folder / "params.yaml").read_text())
    for spec in NODES:
        ran = doc[spec.name]["ros__parameters"]
        missing = sorted(set(node_defaults(spec)) - set(ran))
        assert missing == [], (spec.name, missing)
    controller = doc["controller"]["ros__parameters"]
    assert {"k1", "k2", "k3", "k4"} <= set(controller)


@contextlib.contextmanager
def small_disk(path, size):
    """A tmpfs of `size` at `path` (this test's own mount, removed afterwards)."""
    if os.geteuid() != 0:
        pytest.skip("mounting a small tmpfs needs root")
    path.mkdir()
    subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)], check=True)
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], check=True)


def test_an_atomic_write_that_meets_a_full_disk_keeps_the_old_file_and_names_the_new(tmp_path):
    from dicycle_common.atomic import write_json_atomic

    with small_disk(tmp_path / "disk", "8k") as disk:
        target = disk / "summary.json"
        write_json_atomic(target, {"verdict": "balanced"})
        with pytest.raises(OSError) as err:
            write_json_atomic(target, {"verdict": "x" * 20_000})
        assert err.value.errno == errno.ENOSPC and err.value.filename == str(target)
        assert json.loads(target.read_text()) == {"verdict": "balanced"}
        assert os.listdir(disk) == ["summary.json"]  # no temporary file left behind


@pytest.mark.parametrize(
    "size, how",
    [("8k", SHORT), ("64k", ["--duration", "30", "--state-csv"])],
    ids=["before-the-run-batch", "during-the-run-graph"],
)
def test_a_full_disk_ends_a_run_with_one_verdict_line_exit_2_and_no_truncated_file(
    tmp_path, size, how
):
    """A full disk under the run folder: no traceback, one verdict line with exit code 2, and
    no summary.json, plant.json or params.yaml cut short (issue 41, point 5)."""
    with small_disk(tmp_path / "disk", size) as disk:
        done = run([sys.executable, GRAPH, *how, "--run-dir", str(disk / "run")], tmp_path)
        out = done.stdout + done.stderr
        assert done.returncode == 2, out
        assert "Traceback" not in out
        verdicts = [ln for ln in out.splitlines() if "verdict:" in ln]
        assert len(verdicts) == 1 and "cannot write the run's files" in verdicts[0], out
        assert "No space left on device" in verdicts[0]
        for name in ("summary.json", "plant.json", "pids.json"):
            if (disk / "run" / name).exists():
                json.loads((disk / "run" / name).read_text())  # whole, or not there
        if (disk / "run" / "params.yaml").exists():
            assert yaml.safe_load((disk / "run" / "params.yaml").read_text())["plant"]
