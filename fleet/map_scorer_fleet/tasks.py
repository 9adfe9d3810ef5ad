"""What a worker does: one replay (the map) or one `state merge` (the reduce), each through the
map_scorer binary, its result a small record (a dict) that goes back to the driver.

A bag that map_scorer refuses is an answer, not a crash: the record says `ok: false` with the
binary's reason, and Ray does not retry it (the same bag fails the same way). A worker that
dies (killed, its machine lost) is Ray's to retry: the binary runs with a parent-death signal,
so no orphan of a dead attempt writes on, and every attempt builds in a directory of its own.
"""

from __future__ import annotations

import ctypes
import json
import os
import shutil
import signal
import socket
import subprocess
import time
from pathlib import Path

import fsspec

from .work import Work, digest

TABLES = ("scored_map.csv", "pruned_map.csv", "summary.json")


def _die_with_parent() -> None:
    """preexec_fn: the child gets SIGKILL when the worker that started it dies (Linux)."""
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except OSError:
        pass


def where() -> str:
    """The worker's node: host name and Ray node id."""
    try:
        import ray

        node = ray.get_runtime_context().get_node_id()[:12]
    except Exception:
        node = "-"
    return f"{socket.gethostname()}/{node}"


def run_binary(args: list[str]) -> tuple[int, str]:
    """Runs map_scorer; (exit status, its stderr's last lines)."""
    p = subprocess.run(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                       preexec_fn=_die_with_parent)
    tail = "\n".join((p.stderr or "").strip().splitlines()[-12:])
    return p.returncode, tail


def local_copy(url: str, into: Path) -> str:
    """A local path of the bag `url`: itself when local, else downloaded into `into`."""
    if "://" not in url:
        return url
    fs, path = fsspec.core.url_to_fs(url)
    target = into / os.path.basename(path.rstrip("/"))
    if fs.isdir(path):
        fs.get(path.rstrip("/") + "/", str(target) + "/", recursive=True)
    else:
        fs.get(path, str(target))
    return str(target)


def _params_file(ctx: dict, build: Path) -> list[str]:
    if ctx.get("params_text") is None:
        return []
    path = build / "params.yaml"
    path.write_text(ctx["params_text"])
    return ["--params-file", str(path)]


def _dir_bytes(path: Path) -> int:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


def replay(task: dict, ctx: dict) -> dict:
    """Replays the task's bags into a state of its own under WORK (or reuses the one there)."""
    work = Work(ctx["work"])
    key, made_from = task["key"], task["made_from"]
    base = {"task": task["index"], "bags": task["bags"], "vehicle": task["vehicle"], "key": key}
    reused = work.reusable(key, made_from)
    if reused is not None:
        return {**reused, "reused": True}
    attempt, build = work.attempt(key)
    t0 = time.monotonic()
    try:
        fetched = build / "bags"
        fetched.mkdir()
        local = [local_copy(b, fetched) for b in task["bags"]]
        args = [ctx["binary"], "replay", "--jobs", "1", "--quiet", *_params_file(ctx, build),
                "--state", str(build / "state"), "--out", str(build / "out")]
        if task["vehicle"] is not None:
            args += ["--vehicle-id", task["vehicle"]]
        status, stderr = run_binary(args + local)
        if status != 0:
            work.discard(build)
            return {**base, "ok": False, "error": stderr or f"map_scorer replay exited {status}",
                    "seconds": time.monotonic() - t0, "attempts": attempt, "node": where(), "reused": False}
        (build / "tables").mkdir()
        for name in TABLES:
            if (build / "out" / name).exists():
                shutil.move(str(build / "out" / name), str(build / "tables" / name))
        shutil.rmtree(build / "out")       # the output bag: the fleet's outputs come from the root
        shutil.rmtree(fetched)
        (build / "params.yaml").unlink(missing_ok=True)
        summary = json.loads((build / "tables" / "summary.json").read_text())
        if not summary.get("sessions_completed_now") and not summary.get("sessions_already_known"):
            # Read to the end, but nothing in it: damaged beyond recovery, or not a drive.
            damage = [f"{f['path']}: {f['cut_short']}" for f in summary.get("files") or [] if f.get("cut_short")]
            work.discard(build)
            return {**base, "ok": False, "seconds": time.monotonic() - t0, "attempts": attempt, "node": where(),
                    "reused": False, "error": "no session in it" + (f" ({'; '.join(damage)})" if damage else
                                                                      " (no poses and scans on the input topics)")}
        record = {**base, "ok": True, "error": None, "sessions": summary.get("sessions_completed_now", 0),
                  "seconds": time.monotonic() - t0, "attempts": attempt, "node": where(),
                  "state_bytes": _dir_bytes(build / "state"),
                  "state": str(work.task_dir(key) / "state"),
                  "summary": {k: summary.get(k) for k in ("messages", "files", "sessions_completed_now",
                                                          "sessions_already_known")}}
        work.commit(key, build, made_from, record)
        return {**record, "reused": False}
    except BaseException:
        work.discard(build)
        raise


def merge(node: dict, ctx: dict, *inputs: dict) -> dict:
    """Merges the states of `inputs` (records of the level below, in order, every one with a
    state) with `state merge`, without a refit below the root. A lone input passes up as it
    is, except at the root, which always merges: it refits, and writes the tables."""
    t0 = time.monotonic()
    base = {"merge": [node["level"], node["index"]], "root": node["root"], "inputs": len(inputs)}
    if len(inputs) == 1 and not node["root"]:
        return {**inputs[0], **base, "passed_up": True}
    made_from = {"merge": [r["key"] for r in inputs], "root": node["root"], "params": ctx.get("params_text"),
                 "binary": ctx["binary_id"]}
    key = "m" + digest(made_from)
    work = Work(ctx["work"])
    reused = work.reusable(key, made_from)
    if reused is not None:
        return {**reused, "reused": True}
    attempt, build = work.attempt(key)
    try:
        args = [ctx["binary"], "state", "merge", *_params_file(ctx, build), "--out", str(build / "state")]
        # Inner merges leave the model to the root: their refit would restore the core from
        # every session below them, as costly as the merge, and the root refits anyway.
        args += ["--tables", str(build / "tables")] if node["root"] else ["--no-refit"]
        status, stderr = run_binary(args + [r["state"] for r in inputs])
        if status != 0:
            raise RuntimeError(f"map_scorer state merge of {len(inputs)} state(s) failed (exit {status}): {stderr}")
        (build / "params.yaml").unlink(missing_ok=True)
        record = {**base, "ok": True, "error": None, "key": key, "seconds": time.monotonic() - t0,
                  "attempts": attempt, "node": where(),
                  "input_bytes": sum(r.get("state_bytes", 0) for r in inputs),
                  "state_bytes": _dir_bytes(build / "state"),
                  "state": str(work.task_dir(key) / "state")}
        work.commit(key, build, made_from, record)
        return {**record, "reused": False}
    except BaseException:
        work.discard(build)
        raise
