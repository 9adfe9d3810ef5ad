"""pytest wrapper of node_interop.py: the live node against real rclpy, Jazzy and Kilted.

    MAP_SCORER_BIN=target/debug/map_scorer \\
    MAP_SCORER_VENV_JAZZY=$PWD/.cache/venv/jazzy MAP_SCORER_VENV_KILTED=$PWD/.cache/venv/kilted \\
        .cache/venv/tools/bin/python -m pytest -q tests/python/test_node_interop.py

Skipped unless MAP_SCORER_BIN and the venv variable of the distro are set. Each distro runs as
one subprocess inside its own private network namespace holding only loopback, both at once
(scripts/netns-run: root or unprivileged user namespaces); when this process is already
isolated (only `lo` in /proc/net/dev) the script runs directly. The parity bags are written
by this interpreter when it has rosbags (the tools venv), else by MAP_SCORER_TOOLS_PYTHON or
.cache/venv/tools/bin/python. About 5 minutes on Jazzy (every phase) and 3 on Kilted (the
wire phases) with a release binary.
"""

from __future__ import annotations

import importlib.util
import os
import sys
from pathlib import Path

import pytest

import distro_script

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
SCRIPT = HERE / "node_interop.py"


def tools_python() -> str:
    if os.environ.get("MAP_SCORER_TOOLS_PYTHON"):
        return os.environ["MAP_SCORER_TOOLS_PYTHON"]
    if importlib.util.find_spec("rosbags") is not None:
        return sys.executable
    return str(REPO / ".cache/venv/tools/bin/python")


# Jazzy (the LTS most users run) gets every phase; Kilted the phases whose outcome its rclpy
# and Fast DDS 3 can change (discovery, QoS, types, services, latched samples, large maps in
# parts, bags, tf, detections, security). The node's own logic (pins, save_map, SIGINT,
# restarts, the localiser map, the CPU share) does not depend on the peer: once is enough.
RUNS = [("MAP_SCORER_VENV_JAZZY", "jazzy", "all"), ("MAP_SCORER_VENV_KILTED", "kilted", "wire")]

# Both distros' runs, side by side (each in its own network namespace).
started = distro_script.side_by_side(
    SCRIPT, [(var, distro, ["--distro", distro, "--scope", scope, "--tools-python", tools_python()])
             for var, distro, scope in RUNS], "node_interop")


@pytest.mark.parametrize("distro", [distro for _, distro, _ in RUNS])
def test_node_interop(started, distro):
    distro_script.finish_one(started, distro, timeout=1800)
