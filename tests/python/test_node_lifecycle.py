"""pytest wrapper of node_lifecycle.py: the node as a ROS 2 package behaves (lifecycle,
/rosout, --log-level, namespaces and remaps, diagnostics levels) against real rclpy, Jazzy
and Kilted.

    MAP_SCORER_BIN=target/debug/map_scorer \\
    MAP_SCORER_VENV_JAZZY=$PWD/.cache/venv/jazzy MAP_SCORER_VENV_KILTED=$PWD/.cache/venv/kilted \\
        .cache/venv/tools/bin/python -m pytest -q tests/python/test_node_lifecycle.py

Skipped unless MAP_SCORER_BIN and the venv variable of the distro are set. Each distro runs as
one subprocess inside its own private network namespace holding only loopback
(scripts/netns-run); when this process is already isolated the script runs directly. About
a minute per distro.
"""

from __future__ import annotations

import os
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
SCRIPT = HERE / "node_lifecycle.py"
BIN = os.environ.get("MAP_SCORER_BIN")


def isolated() -> bool:
    names = [l.split(":", 1)[0].strip() for l in Path("/proc/net/dev").read_text().splitlines()[2:] if ":" in l]
    return names == ["lo"]


@pytest.mark.parametrize("var,distro", [("MAP_SCORER_VENV_JAZZY", "jazzy"), ("MAP_SCORER_VENV_KILTED", "kilted")])
def test_node_lifecycle(var, distro, tmp_path):
    if not BIN:
        pytest.skip("MAP_SCORER_BIN is not set")
    venv = os.environ.get(var)
    if not venv:
        pytest.skip(f"{var} is not set (point it at a venv made by scripts/python-env.sh)")
    py = Path(venv) / "bin" / "python"
    if not py.exists():
        pytest.fail(f"{var}={venv}: no {py}")
    inner = " ".join([
        "RMW_IMPLEMENTATION=rmw_fastrtps_cpp",
        shlex.quote(str(py)), shlex.quote(str(SCRIPT)),
        "--bin", shlex.quote(str(Path(BIN).resolve())),
        "--work", shlex.quote(str(tmp_path / distro)),
    ])
    cmd = ["sh", "-c", inner] if isolated() else [str(REPO / "scripts" / "netns-run"), inner]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=REPO)
    out = r.stdout
    print(out)
    print(r.stderr[-5000:], file=sys.stderr)
    lines = out.strip().splitlines()
    fails = [l for l in lines if l.startswith("FAIL")]
    assert r.returncode == 0 and lines and lines[-1].endswith(" passed, 0 failed"), (
        f"{distro}: rc {r.returncode}; {lines[-1] if lines else 'no output'}\n" + "\n".join(f[:1500] for f in fails)
        + "\n--- stderr tail\n" + r.stderr[-2000:])
