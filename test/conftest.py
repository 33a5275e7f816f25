"""Shared test set-up: DDS on this machine only, one ROS domain per test process."""
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "scripts"))
from network import network_env  # noqa: E402

# The project's local network settings (scripts/network.py: UDP on loopback only),
# whatever the caller's environment says; every node a test starts inherits them.
_env = network_env("local")
os.environ.clear()
os.environ.update(_env)
# Each pytest process gets a domain (1-100 keeps Fast DDS ports in the Linux-safe range) that no
# parallel suite and no live ROS participant uses (test/domains.py).
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from domains import pick  # noqa: E402

os.environ["ROS_DOMAIN_ID"] = str(pick())
SHARED = os.path.join(os.path.dirname(ROOT), "shared")


def fresh_python_json(code: str, cwd=None):
    """What `code`, run in a new interpreter with this suite's environment, printed last as
    JSON (what a fresh process imports, or a run free of the test process's state)."""
    import json
    import subprocess
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True,
                         cwd=cwd)
    return json.loads(out.stdout.strip().splitlines()[-1])
