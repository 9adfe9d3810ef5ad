"""map_scorer_fleet on a local Ray cluster of 2 CPUs: 24 simulated bags of 4 vehicles.

    MAP_SCORER_BIN=target/release/map_scorer MAP_SCORER_VENV_FLEET=$PWD/.cache/venv/fleet \\
        .cache/venv/tools/bin/python -m pytest -q tests/python/test_fleet.py

The fleet's result must be exactly what map_scorer alone gives: the merged model.json and
landmarks.json byte for byte those of one `state merge` of four `replay --vehicle-id V` runs
(one per vehicle over its bags); with one vehicle, those of one replay of its bags; the same
for merge trees of fan-in 2, 3 and 8, when a worker is killed mid-task (Ray retries it), and
with one corrupt bag left out (reported; the others merge). Skipped (a failure under the test
command) without MAP_SCORER_BIN and MAP_SCORER_VENV_FLEET. The Ray cluster is started with
`ray start --head` and joined with --address; one run starts its own local cluster.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
sys.path.insert(0, str(REPO / "fleet"))

from map_scorer_fleet import plan  # noqa: E402  (pure: no Ray needed here)

VEHICLES = 4
BAGS = 24
VEHICLE_OF = r"/(car_\d)/"
RAY_ENV = {"RAY_USAGE_STATS_ENABLED": "0"}


def binary() -> str:
    b = os.environ.get("MAP_SCORER_BIN")
    if not b:
        pytest.skip("MAP_SCORER_BIN is not set")
    return str(Path(b).resolve())


def fleet_python() -> str:
    v = os.environ.get("MAP_SCORER_VENV_FLEET")
    if not v:
        pytest.skip("MAP_SCORER_VENV_FLEET is not set (scripts/python-env.sh fleet)")
    return str(Path(v) / "bin" / "python")


def ok(args: list, **kw) -> subprocess.CompletedProcess:
    p = subprocess.run([str(a) for a in args], capture_output=True, text=True, **kw)
    assert p.returncode == 0, f"{args}: exit {p.returncode}\n{p.stdout}\n{p.stderr}"
    return p


# --- the plan (pure) -------------------------------------------------------------------------

def test_merge_tree_levels_keep_the_order_and_the_fan_in():
    for leaves in range(1, 40):
        for fan_in in (2, 3, 8):
            levels = plan.merge_tree(leaves, fan_in)
            width = leaves
            for nodes in levels:
                flat = [i for n in nodes for i in n.inputs]
                assert flat == list(range(width)), (leaves, fan_in)
                assert all(1 <= len(n.inputs) <= fan_in for n in nodes)
                width = len(nodes)
            assert len(levels[-1]) == 1
            assert len(levels) == max(1, _log_ceil(leaves, fan_in))


def _log_ceil(n: int, b: int) -> int:
    k, w = 0, 1
    while w < n:
        w *= b
        k += 1
    return k


def test_map_tasks_follow_replay_order_and_group_by_day():
    day = 86_400 * 10**9
    bags = [plan.Bag("b/x2", "x2", 2 * day + 5, "car_1"), plan.Bag("b/x1", "x1", 2 * day + 1, "car_0"),
            plan.Bag("b/y", "y", None, "car_0"), plan.Bag("b/z", "z", 2 * day + 1, "car_0"),
            plan.Bag("b/w", "w", 3 * day, "car_0"), plan.Bag("b/bad", "bad", 0, None, error="not a bag")]
    by_bag = plan.map_tasks(bags, "bag")
    assert [t.bags[0].name for t in by_bag] == ["x1", "z", "x2", "w", "y"]   # time, then name; unknown last
    by_day = plan.map_tasks(bags, "day")
    assert [[b.name for b in t.bags] for t in by_day] == [["x1", "z"], ["x2"], ["w"], ["y"]]
    assert plan.vehicle_from_path("s3://fleet/car_7/2026-12-01.mcap", __import__("re").compile(VEHICLE_OF)) == "car_7"


# --- the fleet on Ray ------------------------------------------------------------------------

@pytest.fixture(scope="module")
def bags(tmp_path_factory) -> Path:
    """24 weekly drives of the simulated campus (weeks 1-24), week w driven by car_(w-1)%4."""
    root = tmp_path_factory.mktemp("fleet")
    sim = root / "sim"
    ok([binary(), "simulate", "--out", sim, "--seed", "5", "--weeks", BAGS + 1, "--heldout", 1])
    fleet = root / "bags"
    for w in range(1, BAGS + 1):
        shutil.copytree(sim / f"week_{w:02d}", fleet / f"car_{(w - 1) % VEHICLES}" / f"week_{w:02d}",
                        copy_function=os.link)
    return fleet


def bags_of(fleet: Path, vehicle: int | None = None) -> list[Path]:
    cars = [f"car_{vehicle}"] if vehicle is not None else [f"car_{k}" for k in range(VEHICLES)]
    return sorted(p for c in cars for p in (fleet / c).iterdir())


@pytest.fixture(scope="module")
def reference(bags, tmp_path_factory) -> Path:
    """map_scorer alone: one replay --vehicle-id per vehicle, then one state merge (with tables)."""
    root = tmp_path_factory.mktemp("reference")
    states = []
    for k in range(VEHICLES):
        st = root / f"car_{k}"
        ok([binary(), "replay", "--quiet", "--vehicle-id", f"car_{k}", "--state", st, "--out", root / f"out_{k}",
            *bags_of(bags, k)])
        states.append(st)
    ok([binary(), "state", "merge", "--out", root / "merged", "--tables", root / "tables", *states])
    return root


@pytest.fixture(scope="module")
def ray_head(tmp_path_factory):
    """A local Ray cluster of 2 CPUs, joined by address."""
    ray = str(Path(fleet_python()).parent / "ray")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    temp = tmp_path_factory.mktemp("ray")
    env = {**os.environ, **RAY_ENV}
    ok([ray, "start", "--head", "--num-cpus", "2", "--port", port, "--node-ip-address", "127.0.0.1",
        "--include-dashboard", "false", "--disable-usage-stats", "--temp-dir", temp], env=env)
    try:
        yield f"127.0.0.1:{port}"
    finally:
        subprocess.run([ray, "stop", "--force"], capture_output=True, env=env)


def fleet(out: Path, bag_args: list, *extra, address: str | None, work: Path | None = None,
          check: bool = True, env: dict | None = None) -> subprocess.CompletedProcess:
    args = [fleet_python(), "-m", "map_scorer_fleet", "run", "--bags", *bag_args, "--out", out,
            "--binary", binary(), *extra]
    if address:
        args += ["--address", address]
    if work:
        args += ["--work", work]
    p = subprocess.run([str(a) for a in args], capture_output=True, text=True,
                       env={**os.environ, **RAY_ENV, **(env or {})}, timeout=600)
    if check:
        assert p.returncode == 0, f"exit {p.returncode}\n{p.stderr[-6000:]}"
    return p


def same_state(a: Path, b: Path) -> None:
    for name in ("model.json", "landmarks.json"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), f"{name} differs: {a} vs {b}"


def report_of(out: Path) -> dict:
    return json.loads((out / "fleet_report.json").read_text())


@pytest.fixture(scope="module")
def shared_work(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("work")


@pytest.fixture(scope="module")
def four_vehicles(bags, reference, ray_head, shared_work, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("runs") / "four"
    p = fleet(out, [f"{bags}/*/*"], "--vehicle-of", VEHICLE_OF, "--fan-in", "2", address=ray_head, work=shared_work)
    assert "map 24/24" in p.stderr and "ETA" in p.stderr, p.stderr[-3000:]
    return out


def test_four_vehicles_give_the_merge_of_their_replays(four_vehicles, reference):
    same_state(four_vehicles / "state", reference / "merged")
    for name in ("scored_map.csv", "pruned_map.csv"):
        assert (four_vehicles / name).read_bytes() == (reference / "tables" / name).read_bytes(), name
    report = report_of(four_vehicles)
    assert len(report["tasks"]) == BAGS and not report["failed"]
    vehicles = sorted({t["vehicle"] for t in report["tasks"]})
    assert vehicles == [f"car_{k}" for k in range(VEHICLES)]
    assert all(t["ok"] and t["sessions"] == 1 and t["attempts"] == 1 and t["node"] for t in report["tasks"])
    assert report["merge"]["depth"] == 5 and report["merge"]["fan_in"] == 2
    summary = json.loads((four_vehicles / "summary.json").read_text())
    ref = json.loads((reference / "tables" / "summary.json").read_text())
    assert summary["sessions"] == BAGS and summary["model"] == ref["model"]
    assert summary["sessions_completed_now"] == BAGS and len(summary["files"]) == BAGS
    reads = sum(json.loads((reference / f"out_{k}" / "summary.json").read_text())["messages"]["read"]
                for k in range(VEHICLES))
    assert summary["messages"]["read"] == reads


@pytest.mark.parametrize("fan_in", [3, 8])
def test_fan_in_does_not_change_the_bytes(fan_in, four_vehicles, bags, ray_head, shared_work, tmp_path):
    out = tmp_path / f"fan{fan_in}"
    fleet(out, [f"{bags}/*/*"], "--vehicle-of", VEHICLE_OF, "--fan-in", fan_in, address=ray_head, work=shared_work)
    for name in ("state/model.json", "state/landmarks.json", "scored_map.csv", "pruned_map.csv"):
        assert (out / name).read_bytes() == (four_vehicles / name).read_bytes(), name
    sessions = sorted(p.name for p in (out / "state" / "sessions").iterdir())
    assert sessions == sorted(p.name for p in (four_vehicles / "state" / "sessions").iterdir())
    report = report_of(out)
    assert all(t["reused"] for t in report["tasks"]), "the map states of the same --work are reused"
    assert report["merge"]["depth"] == {3: 3, 8: 2}[fan_in]


def test_one_vehicle_gives_one_replay_of_its_bags(bags, tmp_path):
    """Its own local cluster (ray.init without --address), 2 CPUs."""
    mine = bags_of(bags, 0)
    ok([binary(), "replay", "--quiet", "--vehicle-id", "car_0", "--state", tmp_path / "one", "--out",
        tmp_path / "one_out", *mine])
    listing = tmp_path / "bags.txt"
    # As URLs: each task fetches its bag through fsspec into its worker's build directory.
    listing.write_text("# car_0's bags\n" + "\n".join(f"file://{b}" for b in reversed(mine)) + "\n")
    out = tmp_path / "fleet"
    fleet(out, [f"@{listing}"], "--vehicle-of", VEHICLE_OF, "--num-cpus", "2", "--no-dashboard", address=None)
    same_state(out / "state", tmp_path / "one")
    assert all(t["bags"][0].startswith("file://") for t in report_of(out)["tasks"])
    for name in ("scored_map.csv", "pruned_map.csv"):
        assert (out / name).read_bytes() == (tmp_path / "one_out" / name).read_bytes(), name


def test_a_killed_worker_is_retried_and_changes_nothing(bags, four_vehicles, ray_head, tmp_path):
    """The binary is a wrapper that, for one bag, writes its parent's pid (the Ray worker) and
    waits; the test kills that worker with SIGKILL; Ray retries the task (the wrapper goes with
    the worker: parent-death signal) and the result is the same bytes."""
    victim = "week_07"
    marker, pid_file = tmp_path / "kill_me", tmp_path / "worker.pid"
    marker.write_text(victim)
    wrapper = tmp_path / "map_scorer"
    wrapper.write_text(f"""#!/bin/sh
case "$*" in
  *{victim}*) if [ -e {marker} ]; then rm -f {marker}; echo $PPID > {pid_file}.tmp; mv {pid_file}.tmp {pid_file}; sleep 60; fi ;;
esac
exec {binary()} "$@"
""")
    wrapper.chmod(0o755)
    out = tmp_path / "out"
    args = [fleet_python(), "-m", "map_scorer_fleet", "run", "--bags", f"{bags}/*/*", "--out", out,
            "--binary", wrapper, "--vehicle-of", VEHICLE_OF, "--fan-in", "2", "--address", ray_head,
            "--work", tmp_path / "work"]
    proc = subprocess.Popen([str(a) for a in args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, **RAY_ENV})
    deadline = time.monotonic() + 300
    while not pid_file.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert pid_file.exists(), "the victim's task never started"
    worker = int(pid_file.read_text())
    os.kill(worker, signal.SIGKILL)
    _, stderr = proc.communicate(timeout=600)
    assert proc.returncode == 0, stderr[-4000:]
    for name in ("state/model.json", "state/landmarks.json", "scored_map.csv"):
        assert (out / name).read_bytes() == (four_vehicles / name).read_bytes(), name
    task = next(t for t in report_of(out)["tasks"] if victim in t["bags"][0])
    assert task["ok"] and task["attempts"] == 2, task


def test_a_corrupt_bag_is_reported_and_the_others_merge(bags, ray_head, shared_work, tmp_path):
    corrupt = tmp_path / "bags"
    shutil.copytree(bags, corrupt, copy_function=os.link)
    victim = corrupt / "car_2" / "week_11"
    mcap = next(victim.glob("*.mcap"))
    mcap.unlink()                                   # a hard link: the shared bag stays intact
    mcap.write_bytes(b"\x89MCAP0\r\n" + os.urandom(4096))
    out = tmp_path / "with"
    p = fleet(out, [f"{corrupt}/*/*"], "--vehicle-of", VEHICLE_OF, address=ray_head, work=tmp_path / "work")
    assert "week_11" in p.stderr and "bad bag" in p.stderr, p.stderr[-3000:]
    report = report_of(out)
    assert [f["bags"] for f in report["failed"]] == [[str(victim)]]
    assert report["failed"][0]["error"], report["failed"][0]
    assert sum(t["ok"] for t in report["tasks"]) == BAGS - 1
    # --fail-on-bad-bag: the same output, exit 1.
    strict = tmp_path / "strict"
    p = fleet(strict, [f"{corrupt}/*/*"], "--vehicle-of", VEHICLE_OF, "--fail-on-bad-bag", address=ray_head,
              work=tmp_path / "work", check=False)
    assert p.returncode == 1 and report_of(strict)["failed"], p.stderr[-3000:]
    # The same job without the bag.
    shutil.rmtree(victim)
    without = tmp_path / "without"
    fleet(without, [f"{corrupt}/*/*"], "--vehicle-of", VEHICLE_OF, address=ray_head, work=tmp_path / "work")
    for name in ("state/model.json", "state/landmarks.json", "scored_map.csv", "pruned_map.csv"):
        assert (out / name).read_bytes() == (without / name).read_bytes(), name
        assert (strict / name).read_bytes() == (without / name).read_bytes(), name


def test_a_rerun_reuses_what_work_holds_and_redoes_what_was_damaged(four_vehicles, bags, ray_head, shared_work,
                                                                     tmp_path):
    # Damage one map state in the shared work directory: only that one is replayed again.
    manifests = sorted((shared_work / "tasks").glob("r*/manifest.json"))
    damaged = manifests[3].parent
    (damaged / "state" / "model.json").write_text("{}")
    out = tmp_path / "again"
    fleet(out, [f"{bags}/*/*"], "--vehicle-of", VEHICLE_OF, "--fan-in", "2", address=ray_head, work=shared_work)
    tasks = report_of(out)["tasks"]
    assert sum(not t["reused"] for t in tasks) == 1, [t["reused"] for t in tasks]
    for name in ("state/model.json", "state/landmarks.json", "scored_map.csv"):
        assert (out / name).read_bytes() == (four_vehicles / name).read_bytes(), name
    # OUT is never overwritten.
    p = fleet(out, [f"{bags}/*/*"], address=ray_head, work=shared_work, check=False)
    assert p.returncode == 2 and "not empty" in p.stderr
