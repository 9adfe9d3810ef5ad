"""The work directory (`--work`): every task's state, keyed by what it was made from, so that a
job interrupted and run again reuses what it already has.

    WORK/tasks/KEY/state/          the task's state (a replay's, or a merge's)
    WORK/tasks/KEY/tables/         scored_map.csv, pruned_map.csv, summary.json (replays, the root)
    WORK/tasks/KEY/manifest.json   what it was made from, its record, a sha256 of every file
    WORK/attempts/KEY              one line per attempt (Ray retries count here)

A task's directory appears whole: it is built beside, under a name of its own attempt, and
renamed into place. It is reused only when its manifest names the same inputs and every file
still has the hash the manifest gives (content-checked: a state damaged since is made again).
On a cluster WORK is shared storage that every node mounts at the same path.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import uuid
from pathlib import Path


def digest(value) -> str:
    """A key: sha256 of the canonical JSON of `value`."""
    return hashlib.sha256(json.dumps(value, sort_keys=True, separators=(",", ":")).encode()).hexdigest()[:32]


def file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def tree_hashes(root: Path) -> dict[str, str]:
    """sha256 of every file under `root`, by path relative to it."""
    return {str(p.relative_to(root)): file_sha256(p) for p in sorted(root.rglob("*")) if p.is_file()}


class Work:
    def __init__(self, root: str | os.PathLike):
        self.root = Path(root)

    def task_dir(self, key: str) -> Path:
        return self.root / "tasks" / key

    def reusable(self, key: str, made_from) -> dict | None:
        """The record of the task `key` when its directory holds what `made_from` makes, intact."""
        d = self.task_dir(key)
        try:
            manifest = json.loads((d / "manifest.json").read_text())
        except (OSError, ValueError):
            return None
        if manifest.get("made_from") != made_from:
            return None
        files = {k: v for k, v in tree_hashes(d).items() if k != "manifest.json"}
        if files != manifest.get("files"):
            return None
        return manifest["record"]

    def attempt(self, key: str) -> tuple[int, Path]:
        """Counts an attempt at `key`; its number and a fresh directory to build in."""
        attempts = self.root / "attempts"
        attempts.mkdir(parents=True, exist_ok=True)
        with open(attempts / key, "a") as f:
            f.write(f"{os.getpid()}\n")
        n = len((attempts / key).read_text().splitlines())
        build = self.root / "tasks" / f".{key}.{uuid.uuid4().hex[:8]}"
        build.mkdir(parents=True)
        return n, build

    def attempts(self, key: str) -> int:
        try:
            return len((self.root / "attempts" / key).read_text().splitlines())
        except OSError:
            return 0

    def commit(self, key: str, build: Path, made_from, record: dict) -> Path:
        """Writes the manifest into `build` and renames it into place (replacing a damaged or
        stale directory of the same key)."""
        files = tree_hashes(build)
        (build / "manifest.json").write_text(json.dumps(
            {"made_from": made_from, "record": record, "files": files}, indent=1, sort_keys=True) + "\n")
        final = self.task_dir(key)
        if final.exists():
            stale = final.with_name(f".{key}.stale.{uuid.uuid4().hex[:8]}")
            final.rename(stale)
            shutil.rmtree(stale, ignore_errors=True)
        build.rename(final)
        return final

    @staticmethod
    def discard(build: Path) -> None:
        shutil.rmtree(build, ignore_errors=True)
