"""The repository as colcon packages: the workspace scripts/colcon-ws.sh builds, its install
space, and the installed node started the way `ros2 run` finds it, against rclpy.

    scripts/python-env.sh jazzy kilted colcon && cargo build --locked --release && scripts/colcon-ws.sh
    MAP_SCORER_COLCON_WS=$PWD/target/colcon MAP_SCORER_VENV_COLCON=$PWD/.cache/venv/colcon \\
    MAP_SCORER_VENV_JAZZY=$PWD/.cache/venv/jazzy MAP_SCORER_VENV_KILTED=$PWD/.cache/venv/kilted \\
        .cache/venv/tools/bin/python -m pytest -q tests/python/test_colcon_package.py

MAP_SCORER_COLCON_WS is the directory holding one workspace per distro (jazzy/, kilted/); a
distro whose workspace or venv variable is missing is skipped. The node check
(colcon_package.py) runs inside a private network namespace holding only loopback
(scripts/netns-run), in the environment of the workspace's install/setup.sh, as a user's
shell would have it after sourcing; when this process is already isolated it runs directly.
About 15 s per distro.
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
SCRIPT = HERE / "colcon_package.py"
WS_ROOT = os.environ.get("MAP_SCORER_COLCON_WS")
COLCON_VENV = os.environ.get("MAP_SCORER_VENV_COLCON")
DISTROS = [("MAP_SCORER_VENV_JAZZY", "jazzy"), ("MAP_SCORER_VENV_KILTED", "kilted")]


def isolated() -> bool:
    names = [l.split(":", 1)[0].strip() for l in Path("/proc/net/dev").read_text().splitlines()[2:] if ":" in l]
    return names == ["lo"]


def workspace(distro: str) -> Path:
    if not WS_ROOT:
        pytest.skip("MAP_SCORER_COLCON_WS is not set (scripts/colcon-ws.sh builds target/colcon/DISTRO)")
    ws = Path(WS_ROOT) / distro
    if not (ws / "install" / "setup.sh").is_file():
        pytest.fail(f"{ws}: no install/setup.sh (run scripts/colcon-ws.sh {distro})")
    return ws


def venv(var: str) -> Path:
    v = os.environ.get(var)
    if not v:
        pytest.skip(f"{var} is not set (point it at a venv made by scripts/python-env.sh)")
    if not (Path(v) / "bin" / "python").exists():
        pytest.fail(f"{var}={v}: no bin/python")
    return Path(v)


def sourced_env(setup: Path) -> dict[str, str]:
    """The environment after `. install/setup.sh`, as a user's shell would have it."""
    base = {k: v for k, v in os.environ.items() if k not in ("AMENT_PREFIX_PATH", "PYTHONPATH", "LD_LIBRARY_PATH",
                                                            "CMAKE_PREFIX_PATH", "COLCON_PREFIX_PATH")}
    out = subprocess.run(["sh", "-c", f". {shlex.quote(str(setup))} && env -0"], env=base,
                         capture_output=True, check=True).stdout
    return dict(item.split("=", 1) for item in out.decode().split("\0") if "=" in item)


def ros_wheels_env(env: dict[str, str], py: Path) -> dict[str, str]:
    """The ROS wheels' interpreter re-executes itself with its library dirs added to
    LD_LIBRARY_PATH in no fixed order (ros_wheels_bootstrapper). Do that here, with the sourced
    workspace's dirs first, so that the venv's own copy of map_scorer_msgs cannot win."""
    site = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          env=dict(env, _ROS_WHEELS_BOOTSTRAP_COMPLETE="1"), capture_output=True, text=True,
                          check=True).stdout.strip()
    prefix = py.parent.parent
    wheels = [str(prefix / "lib")] + sorted(str(p.resolve()) for p in Path(site).glob("ros_*.libs") if p.is_dir())
    first = [p for p in env.get("LD_LIBRARY_PATH", "").split(os.pathsep) if p]
    env = dict(env, LD_LIBRARY_PATH=os.pathsep.join(first + [p for p in wheels if p not in first]))
    env["_ROS_WHEELS_BOOTSTRAP_COMPLETE"] = "1"
    return env


@pytest.mark.parametrize("var,distro", DISTROS)
def test_install_space_layout(var, distro):
    """What ros2run, launch_ros and a localiser's workspace look up is installed, and is this repository's."""
    venv(var)
    ws = workspace(distro)
    inst = ws / "install"
    exe = inst / "map_scorer/lib/map_scorer/map_scorer"
    assert exe.is_file() and os.access(exe, os.X_OK), exe
    for pkg in ("map_scorer", "map_scorer_msgs"):
        assert (inst / pkg / "share/ament_index/resource_index/packages" / pkg).is_file(), pkg
        assert (inst / pkg / "share" / pkg / "package.xml").read_bytes() == \
            (REPO / ("package.xml" if pkg == "map_scorer" else "msg/package.xml")).read_bytes(), pkg
    share = inst / "map_scorer/share/map_scorer"
    assert (share / "config/map_scorer.yaml").read_bytes() == (REPO / "config/map_scorer.yaml").read_bytes()
    launch = sorted(p.name for p in (REPO / "launch").glob("*.launch.py"))
    assert launch and sorted(p.name for p in (share / "launch").glob("*.launch.py")) == launch
    for name in launch:
        assert (share / "launch" / name).read_bytes() == (REPO / "launch" / name).read_bytes(), name
    # The interfaces as a localiser's workspace uses them: generated Python and C++ headers.
    assert list((inst / "map_scorer_msgs/lib").glob("python3*/site-packages/map_scorer_msgs/srv/_prune_map.py"))
    assert (inst / "map_scorer_msgs/include/map_scorer_msgs/map_scorer_msgs/msg/matched_landmarks.hpp").is_file()


def test_colcon_finds_both_packages_only_with_the_documented_base_paths(tmp_path):
    """colcon does not look inside a package for packages: msg/ needs its own base path."""
    if not COLCON_VENV:
        pytest.skip("MAP_SCORER_VENV_COLCON is not set")
    colcon = Path(COLCON_VENV) / "bin" / "colcon"
    env = dict(os.environ, PATH=f"{Path(COLCON_VENV) / 'bin'}{os.pathsep}{os.environ.get('PATH', '')}",
               COLCON_HOME=str(tmp_path / "colcon_home"))

    def listed(*base_paths: str) -> dict[str, str]:
        out = subprocess.run([str(colcon), "--log-base", os.devnull, "list", "--base-paths", *base_paths],
                             cwd=REPO, env=env,
                             capture_output=True, text=True, check=True).stdout
        return {l.split("\t")[0]: l.split("\t")[2] for l in out.splitlines() if l.count("\t") == 2}

    assert listed(".") == {"map_scorer": "(ament_cargo)"}
    assert listed(".", "msg") == {"map_scorer": "(ament_cargo)", "map_scorer_msgs": "(ros.ament_cmake)"}


@pytest.mark.parametrize("var,distro", DISTROS)
def test_ros2run_lookup_against_rclpy(var, distro, tmp_path):
    py = venv(var) / "bin" / "python"
    ws = workspace(distro)
    env = ros_wheels_env(sourced_env(ws / "install" / "setup.sh"), py)
    env["RMW_IMPLEMENTATION"] = "rmw_fastrtps_cpp"
    inner = shlex.join([str(py), str(SCRIPT), "--install", str(ws / "install"), "--work", str(tmp_path / distro)])
    cmd = ["sh", "-c", inner] if isolated() else [str(REPO / "scripts" / "netns-run"), inner]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=REPO, env=env)
    print(r.stdout)
    print(r.stderr[-5000:], file=sys.stderr)
    lines = r.stdout.strip().splitlines()
    fails = [l for l in lines if l.startswith("FAIL")]
    assert r.returncode == 0 and lines and lines[-1].endswith(" passed, 0 failed"), (
        f"{distro}: rc {r.returncode}; {lines[-1] if lines else 'no output'}\n" + "\n".join(fails)
        + "\n--- stderr tail\n" + r.stderr[-2000:])
