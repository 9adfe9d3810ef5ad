"""pytest wrapper of node_lifecycle.py: the node as a ROS 2 package behaves (lifecycle,
/rosout, --log-level, namespaces and remaps, diagnostics levels) against real rclpy, Jazzy
and Kilted.

    MAP_SCORER_BIN=target/debug/map_scorer \\
    MAP_SCORER_VENV_JAZZY=$PWD/.cache/venv/jazzy MAP_SCORER_VENV_KILTED=$PWD/.cache/venv/kilted \\
        .cache/venv/tools/bin/python -m pytest -q tests/python/test_node_lifecycle.py

Skipped unless MAP_SCORER_BIN and the venv variable of the distro are set. Each distro runs as
one subprocess inside its own private network namespace holding only loopback
(scripts/netns-run), both at once; when this process is already isolated the script runs
directly. About a minute.
"""

from __future__ import annotations

from pathlib import Path

import pytest

import distro_script

HERE = Path(__file__).resolve().parent
SCRIPT = HERE / "node_lifecycle.py"


RUNS = [("MAP_SCORER_VENV_JAZZY", "jazzy", []), ("MAP_SCORER_VENV_KILTED", "kilted", [])]

# Both distros' runs, side by side (each in its own network namespace).
started = distro_script.side_by_side(SCRIPT, RUNS, "node_lifecycle")


@pytest.mark.parametrize("distro", [distro for _, distro, _ in RUNS])
def test_node_lifecycle(started, distro):
    distro_script.finish_one(started, distro, timeout=600)
