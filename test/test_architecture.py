"""The structure docs/architecture.md describes: pure cores free of rclpy, one entry point for
every node, node glue in dicycle_common, the physics only in the plant, the launcher in its
package and scripts/ that only start things."""

from __future__ import annotations

import ast
import importlib
import re
from pathlib import Path

import pytest

from conftest import ROOT, fresh_python_json

SRC = Path(ROOT, "src")
PURE = {
    "dicycle_common": (
        "atomic",
        "audit",
        "auth",
        "progress",
        "errors",
        "exit_codes",
        "defaults",
        "pairing",
        "summary",
        "controller_states",
        "realtime",
        "slow_poll",
        "cdr",
        "stop_watch",
        "numerics",
        "log_throttle",
        "shm_clean",
        "forked",
    ),
    "dicycle_plant": (
        "params",
        "layout",
        "equations",
        "compiled",
        "terrain",
        "model",
        "linear",
        "simulation",
        "rider",
        "loop",
        "verdict",
        "config",
        "messages",
    ),
    "dicycle_estimator": (
        "sensors",
        "imu",
        "mount",
        "kalman",
        "filterpy_kalman",
        "knock",
        "signal_families",
        "complementary",
        "tracker",
        "backlog",
        "config",
        "defaults",
        "messages",
    ),
    "dicycle_controller": (
        "law",
        "supervisor",
        "controller",
        "scripted",
        "profiles",
        "controller_config",
        "ground_truth_run",
        "messages",
    ),
    "dicycle_analysis": (
        "record_account",
        "bags",
        "spectrum",
        "resonance",
        "closed_loop",
        "pipeline",
        "report",
        "figures",
        "imu_kalman",
        "axis_check",
        "log_convert",
        "msgdefs",
        "sources",
    ),
    "dicycle_cli": ("messages",),  # graph_verbs.py, bag_verbs.py, main.py: the command (ROS)
    "dicycle_batch": ("engine", "sweep"),  # bag.py: rclpy serialisation (ROS)
    "dicycle_foxglove": ("client_input", "layout"),
    "dicycle_launch": (
        "paths",
        "network",
        "specs",
        "parameters",
        "outcome",
        "outputs",
        "liveness",
        "processes",
        "graph",
        "experiment",
        "protocol",
        "calibrate",
        "sweep",
        "gain_map",
        "analyse",
        "plot_run",
        "log_to_bag",
    ),
}
NODES = {
    "dicycle_plant": ("plant_node",),
    "dicycle_estimator": ("imu_node", "estimator_node"),
    "dicycle_controller": ("controller_node", "scripted_torque_node", "rider_profile_node"),
    "dicycle_analysis": ("recorder_node", "player_node", "analysis_node"),
    "dicycle_foxglove": ("bridge_node",),
}
# what a module outside the plant may take from it: the physics (and, for the batch engine, the
# PlantState conversion the plant node makes, so both build the same message)
PLANT_PHYSICS = {
    "params",
    "layout",
    "equations",
    "compiled",
    "terrain",
    "model",
    "linear",
    "simulation",
    "rider",
    "config",
    "loop",
    "verdict",
    "messages",
}


def modules_of(package):
    return sorted(p.stem for p in (SRC / package / package).glob("*.py") if p.stem != "__init__")


def test_every_module_is_either_pure_or_a_node_or_named_glue():
    glue = {
        "dicycle_common": {"ros_params", "executors", "node_main", "output_gate", "qos", "wire"},
        "dicycle_batch": {"bag"},
        "dicycle_cli": {"graph_verbs", "bag_verbs", "main"},
        "dicycle_launch": {"in_process", "loop_digest"},
    }
    for package in PURE:
        listed = set(PURE[package]) | set(NODES.get(package, ())) | glue.get(package, set())
        assert set(modules_of(package)) == listed, package


@pytest.mark.parametrize("package", PURE)
def test_pure_modules_load_no_rclpy(package):
    code = (
        f"import importlib, json, sys\n"
        f"for m in {PURE[package]!r}:\n"
        f"    importlib.import_module('{package}.' + m)\n"
        "print(json.dumps(sorted(k for k in sys.modules if k == 'rclpy' or "
        "k.startswith('rclpy.'))))"
    )
    assert fresh_python_json(code) == []


@pytest.mark.parametrize("module", [f"{p}.{m}" for p, ms in NODES.items() for m in ms])
def test_every_node_starts_through_node_main(module):
    main = importlib.import_module(module).main
    assert (
        main.__module__ == "dicycle_common.node_main"
        and main.__qualname__ == "node_main.<locals>.main"
    )


def imported_modules(path: Path):
    tree = ast.parse(path.read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            yield node.module, [a.name for a in node.names]
        elif isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, []


def test_outside_the_plant_only_its_physics_is_imported():
    offenders = []
    for path in sorted(SRC.glob("dicycle_*/dicycle_*/*.py")) + sorted(
        Path(ROOT, "bench").rglob("*.py")
    ):
        if path.parent.name == "dicycle_plant":
            continue
        for module, names in imported_modules(path):
            parts = module.split(".")
            if parts[0] != "dicycle_plant":
                continue
            used = parts[1:2] or names
            offenders += [
                f"{path.relative_to(ROOT)}: dicycle_plant.{m}"
                for m in used
                if m not in PLANT_PHYSICS
            ]
    assert offenders == []


LAYERS = {  # package: the dicycle packages it may import (docs/architecture.md, package graph)
    "dicycle_common": set(),
    "dicycle_plant": {"dicycle_common", "dicycle_msgs"},
    "dicycle_estimator": {"dicycle_common", "dicycle_msgs", "dicycle_plant"},
    "dicycle_controller": {"dicycle_common", "dicycle_msgs", "dicycle_plant"},
    "dicycle_analysis": {"dicycle_common", "dicycle_msgs", "dicycle_plant", "dicycle_estimator"},
    "dicycle_batch": {
        "dicycle_common",
        "dicycle_msgs",
        "dicycle_plant",
        "dicycle_estimator",
        "dicycle_controller",
        "dicycle_analysis",
    },
    "dicycle_cli": {"dicycle_common", "dicycle_msgs", "dicycle_analysis"},
    "dicycle_foxglove": {"dicycle_common", "dicycle_msgs", "dicycle_analysis"},
    "dicycle_launch": {
        "dicycle_common",
        "dicycle_msgs",
        "dicycle_plant",
        "dicycle_estimator",
        "dicycle_controller",
        "dicycle_analysis",
        "dicycle_batch",
    },
}


@pytest.mark.parametrize("package", LAYERS)
def test_no_import_runs_back_up_the_package_graph(package):
    for path in sorted((SRC / package / package).glob("*.py")):
        for module, _ in imported_modules(path):
            root = module.split(".")[0]
            assert not root.startswith("dicycle_") or root == package or root in LAYERS[package], (
                f"{path.name} imports {module}"
            )


def test_a_batch_run_without_a_bag_loads_no_rclpy():
    """The engine's loop is the pure cores alone: rclpy comes in only to serialise a bag."""
    code = (
        "import json, sys; from dicycle_launch import experiment\n"
        "from dicycle_batch.engine import run\n"
        "doc, _ = experiment.graph_document('A', 'forward_flat', 1, duration=0.5)\n"
        "doc.pop('recorder', None)\n"
        "verdict = run(doc)['verdict']\n"
        "print(json.dumps([verdict, sorted(k for k in sys.modules if k.split('.')[0] == "
        "'rclpy')]))"
    )
    assert fresh_python_json(code, cwd=ROOT) == ["balanced", []]


SCRIPT_LINES = 30  # a command in scripts/ starts the package's main; its logic lives in src/
# what must run before the workspace exists: the set-up, and the bootstrap every Python script
# imports first (it builds the workspace if needed, then runs the script in its environment)
BOOTSTRAP = {"setup.sh", "workspace_env.py"}


def python_files(*folders):
    return sorted(
        p for folder in folders for p in Path(ROOT, folder).rglob("*.py") if not p.is_symlink()
    )


def test_no_sys_path_edits_in_scripts_or_tests():
    """Scripts and tests import the installed packages, never a folder by path (not even in the
    code of a child process they start)."""
    edit = re.compile(r"sys\.path\.(insert|append|extend)\(|sys\.path\s*\+?=[^=]")
    offenders = [
        f"{path.relative_to(ROOT)}:{n}"
        for path in python_files("scripts", "test")
        for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1)
        if edit.search(line)
    ]
    assert offenders == []


def test_every_script_only_starts_things():
    """Each command in scripts/ is a few lines: the bootstrap, then the package's main (or, for a
    shell script, set-up and one command)."""
    long = {
        p.name: n
        for p in Path(ROOT, "scripts").iterdir()
        if p.is_file()
        and p.name not in BOOTSTRAP
        and (n := len(p.read_text(encoding="utf-8").splitlines())) > SCRIPT_LINES
    }
    assert long == {}


@pytest.mark.parametrize(
    "script",
    sorted(p.name for p in Path(ROOT, "scripts").glob("*.py") if p.name != "workspace_env.py"),
)
def test_a_python_script_calls_its_package_main(script):
    tree = ast.parse(Path(ROOT, "scripts", script).read_text(encoding="utf-8"))
    defined = [n.name for n in ast.walk(tree) if isinstance(n, (ast.FunctionDef, ast.ClassDef))]
    mains = [
        n
        for n in ast.walk(tree)
        if isinstance(n, ast.ImportFrom)
        and n.module
        and n.module.startswith("dicycle_")
        and [a.name for a in n.names] == ["main"]
    ]
    assert defined == [] and len(mains) == 1, script


def test_benchmarks_and_tools_live_apart_from_the_commands():
    assert not list(Path(ROOT, "scripts").glob("bench_*")) and list(
        Path(ROOT, "bench").glob("bench_*.py")
    )
