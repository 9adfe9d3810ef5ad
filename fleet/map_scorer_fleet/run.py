"""The driver: plans the job, runs it on Ray, writes OUT.

Two phases. The map: one Ray task per bag (or vehicle-day), `map_scorer replay --jobs 1`
into a state of its own; a bag that fails is reported and left out. The reduce: a tree of
`state merge` over the states that were made, fan-in `--fan-in`, adjacent inputs in the
order one replay would read their bags (oldest first), so that the root is exactly the
state one replay of every good bag would leave, in O(log n) rounds. The root also writes
the tables; OUT is then written whole or not at all.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import time
import uuid
from pathlib import Path

from . import bags as bag_io
from . import plan, tasks
from .work import Work, digest, file_sha256

PROBE_CHUNK = 64


def log(text: str) -> None:
    print(f"map_scorer_fleet: {text}", file=sys.stderr, flush=True)


class Progress:
    """One line per finished task: done/total, rate and ETA, as replay prints its progress."""

    def __init__(self, phase: str, total: int):
        self.phase, self.total, self.done, self.bad = phase, total, 0, 0
        self.t0 = time.monotonic()

    def finished(self, ok: bool, what: str) -> None:
        self.done += 1
        self.bad += 0 if ok else 1
        took = time.monotonic() - self.t0
        rate = self.done / took if took > 0 else float("inf")
        eta = (self.total - self.done) / rate if rate > 0 else float("inf")
        bad = f", {self.bad} failed" if self.bad else ""
        log(f"{self.phase} {self.done}/{self.total}{bad}: {rate:.2f} tasks/s, ETA {eta:.0f} s ({what})")


def binary_identity(binary: str) -> str:
    """What the driver's map_scorer is: its --version and, where it is a file here, a hash
    (part of every task's key: another build redoes the work)."""
    path = shutil.which(binary) or binary
    try:
        version = subprocess.run([path, "--version"], capture_output=True, text=True, timeout=60).stdout.strip()
    except OSError as e:
        raise SystemExit(f"map_scorer_fleet: cannot run {binary}: {e}")
    return f"{version} sha256:{file_sha256(Path(path))[:16]}"


def out_is_free(out: str) -> str | None:
    """Why OUT cannot be written (None: it can): it must not exist, or be empty."""
    fs, path = bag_io.fs_and_path(out)
    if fs.exists(path) and (not fs.isdir(path) or fs.ls(path, detail=False)):
        return f"{out} exists and is not empty: the fleet writes a new output directory"
    return None


def task_made_from(task: plan.MapTask, ctx: dict) -> dict:
    return {"bags": [[b.url, b.identity] for b in task.bags], "vehicle": task.vehicle,
            "params": ctx.get("params_text"), "binary": ctx["binary_id"]}


def add_summaries(root_summary: dict, records: list[dict]) -> dict:
    """summary.json of the fleet: the root's (its state's figures), with what a replay of all
    the bags reports of its reading summed over the map tasks (messages, files, sessions)."""
    def add(a, b):
        if isinstance(a, dict) and isinstance(b, dict):
            return {k: add(a.get(k), b.get(k)) for k in list(a) + [k for k in b if k not in a]}
        if isinstance(a, (int, float)) and isinstance(b, (int, float)):
            return a + b
        return a if b is None else b
    out = dict(root_summary)
    messages = None
    files: list = []
    completed = known = 0
    for r in records:
        s = r["summary"]
        messages = s["messages"] if messages is None else add(messages, s["messages"])
        files += s.get("files") or []
        completed += s.get("sessions_completed_now") or 0
        known += s.get("sessions_already_known") or 0
    if messages is not None:
        out["messages"] = messages
    out["files"] = files
    out["sessions_completed_now"] = completed
    out["sessions_already_known"] = known
    return out


def write_out(out: str, root: dict, summary: dict, report: dict) -> None:
    """OUT whole or not at all: built in a staging directory beside it and renamed into place;
    on object storage (no rename) uploaded with fleet_report.json last, its presence marking
    a complete output."""
    root_dir = Path(root["state"]).parent
    local = "://" not in out or out.startswith("file://")
    target = bag_io.fs_and_path(out)[1] if local else None
    staging = Path(f"{target}.tmp-{uuid.uuid4().hex[:8]}") if local else Path(f"/tmp/map_scorer_fleet-{uuid.uuid4().hex}")
    staging.mkdir(parents=True)
    try:
        shutil.copytree(root_dir / "state", staging / "state")
        for name in ("scored_map.csv", "pruned_map.csv"):
            if (root_dir / "tables" / name).exists():
                shutil.copy2(root_dir / "tables" / name, staging / name)
        (staging / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        (staging / "fleet_report.json").write_text(json.dumps(report, indent=2) + "\n")
        if local:
            if os.path.isdir(target):
                os.rmdir(target)            # empty (out_is_free)
            os.rename(staging, target)
            return
        fs, path = bag_io.fs_and_path(out)
        names = sorted(p.relative_to(staging) for p in staging.rglob("*") if p.is_file())
        for name in [n for n in names if str(n) != "fleet_report.json"] + [Path("fleet_report.json")]:
            fs.put_file(str(staging / name), f"{path.rstrip('/')}/{name}")
    finally:
        if staging.exists():
            shutil.rmtree(staging, ignore_errors=True)


def run_map(ray, specs: list[dict], ctx: dict, args) -> list[dict]:
    """The map: every spec replayed as a Ray task; the records in the specs' order (a task
    that died on every attempt Ray gave it is a failed record, not an exception)."""
    replay = ray.remote(num_cpus=1, max_retries=args.max_retries, retry_exceptions=False)(tasks.replay)
    pending = {replay.remote(s, ctx): s for s in specs}
    records: dict[int, dict] = {}
    progress = Progress("map", len(specs))
    while pending:
        done, _ = ray.wait(list(pending), num_returns=1)
        spec = pending.pop(done[0])
        try:
            r = ray.get(done[0])
        except Exception as e:
            r = {"task": spec["index"], "bags": spec["bags"], "vehicle": spec["vehicle"], "ok": False,
                 "error": f"{type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}",
                 "attempts": Work(ctx["work"]).attempts(spec["key"]), "node": None, "seconds": None}
        records[spec["index"]] = r
        last = (r["error"] or "").splitlines()[-1:] or [""]
        progress.finished(r["ok"], spec["bags"][0] if r["ok"] else f"FAILED {spec['bags'][0]}: {last[0]}")
    return [records[s["index"]] for s in specs]


def run_reduce(ray, good: list[dict], ctx: dict, args) -> tuple[dict, list[dict], int]:
    """The reduce: the merge tree over the good records' states, in their order. (root record,
    every merge's record, the tree's depth); raises when a merge fails."""
    merge = ray.remote(num_cpus=1, max_retries=args.max_retries, retry_exceptions=False)(tasks.merge)
    levels = plan.merge_tree(len(good), args.fan_in)
    below: list = good
    refs = []
    for depth, nodes in enumerate(levels):
        below = [merge.remote({"level": n.level, "index": n.index, "root": depth == len(levels) - 1}, ctx,
                              *[below[i] for i in n.inputs]) for n in nodes]
        refs += below
    progress = Progress("merge", len(refs))
    merges = []
    remaining = list(refs)
    while remaining:
        done, remaining = ray.wait(remaining, num_returns=1)
        r = ray.get(done[0])
        merges.append(r)
        progress.finished(True, f"level {r['merge'][0]} node {r['merge'][1]}")
    return ray.get(below[0]), merges, len(levels)


def fleet_report(args, urls: list[str], ordered: list[dict], failed: list[dict], merges: list[dict],
                 depth: int, cluster: dict, seconds: float) -> dict:
    """fleet_report.json."""
    task_keys = ("bags", "vehicle", "sessions", "seconds", "attempts", "node", "reused", "ok", "error")
    merge_keys = ("merge", "root", "inputs", "seconds", "attempts", "node", "input_bytes", "state_bytes", "reused",
                  "passed_up")
    return {
        "bags": len(urls),
        "tasks": [{k: r.get(k) for k in task_keys} for r in ordered],
        "failed": failed,
        "merge": {"fan_in": args.fan_in, "depth": depth, "leaves": len(ordered) - sum(not r["ok"] for r in ordered),
                  "nodes": [{k: m.get(k) for k in merge_keys} for m in merges],
                  "largest_input_bytes": max((m.get("input_bytes", 0) for m in merges), default=0)},
        "group_by": args.group_by,
        "seconds": round(seconds, 3),
        "cluster": cluster,
    }


def main_run(args) -> int:
    import ray

    t_start = time.monotonic()
    why = out_is_free(args.out)
    if why:
        log(why)
        return 2
    pattern = re.compile(args.vehicle_of) if args.vehicle_of else None
    urls, notes = bag_io.expand(args.bags)
    for n in notes:
        log(n)
    if not urls:
        log("no bags")
        return 2
    binary = args.binary or "map_scorer"
    work_dir = Path(args.work or f"{bag_io.fs_and_path(args.out)[1].rstrip('/')}.work").absolute()
    work_dir.mkdir(parents=True, exist_ok=True)
    ctx = {"binary": binary, "binary_id": binary_identity(binary), "work": str(work_dir),
           "params_text": Path(args.params_file).read_text() if args.params_file else None}

    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    init = {"address": args.address, "include_dashboard": args.dashboard, "logging_level": "warning",
            "num_cpus": None if args.address else args.num_cpus}
    ray.init(**{k: v for k, v in init.items() if v is not None})
    try:
        resources = ray.cluster_resources()
        cluster = {"address": args.address, "cpus": resources.get("CPU"), "nodes": len(ray.nodes())}
        log(f"Ray: {int(cluster['cpus'] or 0)} CPU(s) on {cluster['nodes']} node(s); {len(urls)} bag(s); "
            f"work {work_dir}")
        probe = ray.remote(num_cpus=1, max_retries=args.max_retries)(
            lambda chunk: [bag_io.probe(u, pattern) for u in chunk])
        probed = [b for part in ray.get([probe.remote(urls[i:i + PROBE_CHUNK])
                                         for i in range(0, len(urls), PROBE_CHUNK)]) for b in part]
        failed = [{"bags": [b.url], "vehicle": b.vehicle, "error": b.error, "phase": "plan"}
                  for b in probed if b.error]
        specs = []
        for t in plan.map_tasks(probed, args.group_by):
            made_from = task_made_from(t, ctx)
            specs.append({"index": t.index, "bags": [b.url for b in t.bags], "vehicle": t.vehicle,
                          "key": "r" + digest(made_from), "made_from": made_from})

        ordered = run_map(ray, specs, ctx, args)
        good = [r for r in ordered if r["ok"]]
        failed += [{"bags": r["bags"], "vehicle": r["vehicle"], "error": r["error"], "phase": "replay"}
                   for r in ordered if not r["ok"]]
        for f in failed:
            log(f"bad bag {', '.join(f['bags'])}: {f['error']}")
        if not good:
            log("no bag replayed: nothing to merge")
            return 1
        try:
            root, merges, depth = run_reduce(ray, good, ctx, args)
        except Exception as e:
            log(f"the merge failed, nothing written to {args.out}: {e}")
            return 1

        summary = json.loads((Path(root["state"]).parent / "tables" / "summary.json").read_text())
        report = fleet_report(args, urls, ordered, failed, merges, depth, cluster, time.monotonic() - t_start)
        write_out(args.out, root, add_summaries(summary, good), report)
        log(f"{len(good)} of {len(specs)} task(s) merged into {args.out} ({len(failed)} bad bag(s)); "
            f"merge depth {depth}; {time.monotonic() - t_start:.1f} s")
        return 1 if failed and args.fail_on_bad_bag else 0
    finally:
        ray.shutdown()
