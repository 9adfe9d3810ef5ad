#!/usr/bin/env python3
"""The fleet on Ray against one replay, in one run: wall time of `map_scorer_fleet run` on a
local cluster of 1 and of 2 CPUs (fresh --work each) beside `map_scorer replay --jobs 2` of
the same bags, then a projection for a fleet month from the measured costs.

    .cache/venv/fleet/bin/python scripts/bench_fleet_ray.py [--bags DIR_OR_GLOB] [--work DIR]
        [--vehicles 4] [--month 100,30,8] [--fan-in 8]

Without --bags it simulates 24 weekly drives (seed 5) as 4 vehicles' bags, as the fleet test
does; with --bags (e.g. the bench workload's week_* directories) the bags are dealt to the
vehicles round-robin by linking them under WORK/bags/car_K/. Prints one line per figure.
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

from map_scorer_fleet import plan

REPO = Path(__file__).resolve().parents[1]


def timed(args: list, **kw) -> float:
    t = time.monotonic()
    subprocess.run([str(a) for a in args], check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, **kw)
    return time.monotonic() - t


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bags", help="bags to use (a glob); default: 24 simulated weeks")
    ap.add_argument("--work", default=str(REPO / "target/bench/fleet_ray"))
    ap.add_argument("--binary", default=str(REPO / "target/release/map_scorer"))
    ap.add_argument("--vehicles", type=int, default=4)
    ap.add_argument("--fan-in", type=int, default=8)
    ap.add_argument("--month", default="100,30,8", help="vehicles,days,bags per vehicle-day of the projection")
    args = ap.parse_args()
    work = Path(args.work)
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir(parents=True)
    if args.bags:
        sources = sorted(glob.glob(args.bags))
    else:
        subprocess.run([args.binary, "simulate", "--out", work / "sim", "--seed", "5", "--weeks", "25", "--heldout", "1"],
                       check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        sources = [str(work / "sim" / f"week_{w:02d}") for w in range(1, 25)]
    fleet_bags = []
    for i, src in enumerate(sources):
        dst = work / "bags" / f"car_{i % args.vehicles}" / Path(src).name
        dst.parent.mkdir(parents=True, exist_ok=True)
        os.symlink(os.path.abspath(src), dst)
        fleet_bags.append(dst)
    size = sum(f.stat().st_size for s in sources for f in Path(s).rglob("*") if f.is_file())
    print(f"bags: {len(sources)} ({size / 1e6:.0f} MB) of {args.vehicles} vehicles; {os.cpu_count()} cores")

    replay_s = timed([args.binary, "replay", "--quiet", "--jobs", "2", "--state", work / "replay_state",
                      "--out", work / "replay_out", *sources])
    print(f"replay --jobs 2 (one vehicle, every bag): {replay_s:.2f} s")
    reports = {}
    for cpus in (1, 2):
        out = work / f"out_{cpus}"
        s = timed([sys.executable, "-m", "map_scorer_fleet", "run", "--bags", f"{work}/bags/*/*", "--out", out,
                   "--work", work / f"work_{cpus}", "--binary", args.binary, "--vehicle-of", r"/(car_\d+)/",
                   "--num-cpus", cpus, "--no-dashboard", "--fan-in", args.fan_in],
                  env={**os.environ, "RAY_USAGE_STATS_ENABLED": "0"})
        reports[cpus] = json.loads((out / "fleet_report.json").read_text())
        print(f"fleet on a local Ray cluster of {cpus} CPU(s): {s:.2f} s wall "
              f"(the job's own clock: {reports[cpus]['seconds']:.2f} s, Ray start included)")
    rep = reports[2]
    per_bag = statistics.mean(t["seconds"] for t in rep["tasks"])
    merges = [m for m in rep["merge"]["nodes"] if not m.get("passed_up")]
    inner = [m for m in merges if not m["root"]]
    root = next(m for m in merges if m["root"])
    session_bytes = statistics.mean(t["state_bytes"] for t in
                                    [json.loads(p.read_text())["record"] for p in (work / "work_2" / "tasks").glob("r*/manifest.json")])
    inner_rate = (sum(m["input_bytes"] for m in inner) / sum(m["seconds"] for m in inner)) if inner else float("nan")
    root_rate = root["input_bytes"] / root["seconds"]
    print(f"per map task (replay of one bag, in the worker): mean {per_bag:.3f} s; a one-bag state: "
          f"{session_bytes / 1e3:.0f} kB; inner merges (--no-refit): {len(inner)}, mean {statistics.mean(m['seconds'] for m in inner) if inner else float('nan'):.3f} s, "
          f"{inner_rate / 1e6:.0f} MB/s of input; the root merge (refit, tables): {root['input_bytes'] / 1e6:.1f} MB "
          f"in {root['seconds']:.2f} s ({root_rate / 1e6:.0f} MB/s)")
    v, d, b = (int(x) for x in args.month.split(","))
    n = v * d * b
    levels = plan.merge_tree(n, args.fan_in)
    depth, merges_total = len(levels), sum(len(nodes) for nodes in levels)
    month_bytes = n * session_bytes
    inner_h = (depth - 1) * month_bytes / inner_rate / 3600
    print(f"projection, {v} vehicles x {d} days x {b} bags = {n} bags at fan-in {args.fan_in}: merge depth {depth}, "
          f"{merges_total} merges; the map {n * per_bag / 3600:.1f} CPU-hours; each inner level reads the month's "
          f"{month_bytes / 1e9:.1f} GB of states once: {inner_h:.1f} CPU-hours over {depth - 1} levels, spread over "
          f"the cluster; the root, one process, holds all {n} sessions: ~{month_bytes / root_rate / 60:.0f} min at the "
          f"measured rate")
    return 0


if __name__ == "__main__":
    sys.exit(main())
