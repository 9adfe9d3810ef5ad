"""Runs the rclpy check scripts (node_interop.py, node_lifecycle.py), one per distro and all
distros side by side, as the pytest wrappers do: skipped unless MAP_SCORER_BIN and the
distro's venv variable are set; inside a private network namespace holding only loopback
(scripts/netns-run), or directly when this process is already isolated (only `lo` in
/proc/net/dev); passed when the script's last line says "N passed, 0 failed"."""

from __future__ import annotations

import os
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def isolated() -> bool:
    names = [l.split(":", 1)[0].strip() for l in Path("/proc/net/dev").read_text().splitlines()[2:] if ":" in l]
    return names == ["lo"]


class Running:
    """A check script started for one distro (see `start`); its output goes to files, so that
    two can run side by side without filling a pipe."""

    def __init__(self, distro: str, proc: subprocess.Popen, out: Path, err: Path):
        self.distro, self.proc, self.out, self.err = distro, proc, out, err


def start(script: Path, var: str, distro: str, work: Path, extra: list[str]) -> Running:
    """Starts `script` for `distro` (skipped as the module doc says) and returns at once."""
    binary = os.environ.get("MAP_SCORER_BIN")
    if not binary:
        pytest.skip("MAP_SCORER_BIN is not set")
    venv = os.environ.get(var)
    if not venv:
        pytest.skip(f"{var} is not set (point it at a venv made by scripts/python-env.sh)")
    py = Path(venv) / "bin" / "python"
    if not py.exists():
        pytest.fail(f"{var}={venv}: no {py}")
    inner = " ".join([
        "RMW_IMPLEMENTATION=rmw_fastrtps_cpp",
        shlex.quote(str(py)), shlex.quote(str(script)),
        "--bin", shlex.quote(str(Path(binary).resolve())),
        "--work", shlex.quote(str(work)),
        *(shlex.quote(a) for a in extra),
    ])
    cmd = ["sh", "-c", inner] if isolated() else [str(REPO / "scripts" / "netns-run"), inner]
    work.mkdir(parents=True, exist_ok=True)
    out, err = work.parent / f"{work.name}.stdout", work.parent / f"{work.name}.stderr"
    with open(out, "w") as o, open(err, "w") as e:
        proc = subprocess.Popen(cmd, stdout=o, stderr=e, text=True, cwd=REPO)
    return Running(distro, proc, out, err)


def finish(r: Running, timeout: int) -> None:
    """Waits for a started script; passed when its last line says "N passed, 0 failed"."""
    try:
        rc = r.proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        r.proc.kill()
        rc = r.proc.wait()
    out, err = r.out.read_text(), r.err.read_text()
    print(out)
    print(err[-5000:], file=sys.stderr)
    lines = out.strip().splitlines()
    fails = [l for l in lines if l.startswith("FAIL")]
    assert rc == 0 and lines and lines[-1].endswith(" passed, 0 failed"), (
        f"{r.distro}: rc {rc}; {lines[-1] if lines else 'no output'}\n" + "\n".join(f[:1500] for f in fails)
        + "\n--- stderr tail\n" + err[-2000:])


def start_all(script: Path, runs: list[tuple[str, str, list[str]]], root: Path) -> dict:
    """Starts `script` for every (venv variable, distro, extra arguments) at once: each run
    spends most of its time waiting on discovery, acknowledgements and timers (under half a
    core on average), so side by side they take about the longest one's time. A run that
    cannot start is its skip or failure, raised by the test of that distro."""
    started: dict = {}
    for var, distro, extra in runs:
        try:
            started[distro] = start(script, var, distro, root / distro, extra)
        except BaseException as e:      # pytest's skip and fail outcomes are BaseExceptions
            started[distro] = e
    return started


def stop_all(started: dict) -> None:
    for r in started.values():
        if isinstance(r, Running) and r.proc.poll() is None:
            r.proc.kill()
            r.proc.wait()


def side_by_side(script: Path, runs: list[tuple[str, str, list[str]]], name: str):
    """A module fixture `started`: `script` for every run of `runs`, started at once
    (`start_all`) under a temporary directory `name`, killed when the module's tests are done."""

    @pytest.fixture(scope="module")
    def started(tmp_path_factory):
        running = start_all(script, runs, tmp_path_factory.mktemp(name))
        yield running
        stop_all(running)

    return started


def finish_one(started: dict, distro: str, timeout: int) -> None:
    r = started[distro]
    if isinstance(r, BaseException):
        raise r
    finish(r, timeout)
