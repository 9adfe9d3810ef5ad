"""Runs one of the rclpy check scripts (node_interop.py, node_lifecycle.py) for one distro,
as the pytest wrappers do: skipped unless MAP_SCORER_BIN and the distro's venv variable are
set; inside a private network namespace holding only loopback (scripts/netns-run), or
directly when this process is already isolated (only `lo` in /proc/net/dev); passed when the
script's last line says "N passed, 0 failed"."""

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


def run(script: Path, var: str, distro: str, work: Path, extra: list[str], timeout: int) -> None:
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
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=REPO)
    out = r.stdout
    print(out)
    print(r.stderr[-5000:], file=sys.stderr)
    lines = out.strip().splitlines()
    fails = [l for l in lines if l.startswith("FAIL")]
    assert r.returncode == 0 and lines and lines[-1].endswith(" passed, 0 failed"), (
        f"{distro}: rc {r.returncode}; {lines[-1] if lines else 'no output'}\n" + "\n".join(f[:1500] for f in fails)
        + "\n--- stderr tail\n" + r.stderr[-2000:])
