"""`python -m map_scorer_fleet run ...`: the command line."""

from __future__ import annotations

import argparse
import sys


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m map_scorer_fleet",
                                 description="A fleet's rosbag2 bags through map_scorer on Ray.")
    sub = ap.add_subparsers(dest="command", required=True)
    run = sub.add_parser(
        "run", help="replay every bag into its own state (one Ray task each) and merge the states",
        description="Replays every bag into its own state, one Ray task each (map_scorer replay --jobs 1), "
                    "then merges the states in a tree of `map_scorer state merge` (the reduce), oldest first: "
                    "the result is the state one replay of every good bag would leave. OUT gets state/, "
                    "scored_map.csv, pruned_map.csv, summary.json and fleet_report.json, whole or not at all. "
                    "A bad bag does not stop the job: it is reported (stderr, fleet_report.json) and the others merge.")
    run.add_argument("--bags", nargs="+", required=True, metavar="LIST_OR_GLOB",
                     help="bags (rosbag2 directories or .mcap files; paths or fsspec URLs such as s3://), globs "
                          "of them (matches that are not bags are left out), or @FILE: one such argument per line")
    run.add_argument("--out", required=True, help="output directory or URL (must not exist, or be empty)")
    run.add_argument("--params-file", help="the ROS 2 parameter file every replay and merge uses")
    run.add_argument("--address", help="a Ray cluster to join (ray start --head ...); default: a local cluster")
    run.add_argument("--num-cpus", type=int, help="CPUs of the local cluster (default: the machine's)")
    run.add_argument("--vehicle-of", metavar="REGEX",
                     help="the vehicle of a bag: REGEX searched in its path, the first group (default: the bag's "
                          "metadata custom_data.vehicle_id, else the parameter file's vehicle_id)")
    run.add_argument("--group-by", choices=["bag", "day"], default="bag",
                     help="one map task per bag (default) or per vehicle and UTC day of the bags' start times")
    run.add_argument("--max-retries", type=int, default=2,
                     help="Ray retries of a task whose worker died (a bag that fails to replay is not retried)")
    run.add_argument("--fan-in", type=int, default=8, help="states per merge of the reduce tree (>= 2)")
    run.add_argument("--work", help="where the tasks' states go (on a cluster: shared storage, the same path on "
                                    "every node); a rerun with the same --work reuses what is there "
                                    "(default: OUT.work beside OUT)")
    run.add_argument("--binary", help="the map_scorer binary (default: map_scorer on each worker's PATH)")
    run.add_argument("--fail-on-bad-bag", action="store_true",
                     help="exit 1 when a bag failed (default: 0, the job is not held hostage by one bag)")
    run.add_argument("--dashboard", action=argparse.BooleanOptionalAction, default=None,
                     help="the Ray dashboard of a local cluster (default: Ray's)")
    return ap


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    if args.fan_in < 2:
        print("map_scorer_fleet: --fan-in must be at least 2", file=sys.stderr)
        return 2
    if args.max_retries < 0:
        print("map_scorer_fleet: --max-retries must be 0 or more", file=sys.stderr)
        return 2
    from .run import main_run

    return main_run(args)
