"""The job's plan, pure: the map tasks in the order one replay would read their bags, and the
merge tree over their states.

Nothing here reads a file or talks to Ray: `bags.py` finds the bags and what they say about
themselves, `run.py` runs the plan.
"""

from __future__ import annotations

import dataclasses
import datetime
import re


@dataclasses.dataclass(frozen=True)
class Bag:
    """One bag as the planner sees it."""

    #: Path or fsspec URL, as listed.
    url: str
    #: The name replay breaks start-time ties with (the file or directory name).
    name: str
    #: Start time, ns since the epoch, as replay reads it (None: unreadable; such bags go last).
    start_ns: int | None
    #: The vehicle (None: the parameter file's `vehicle_id`, as replay without --vehicle-id).
    vehicle: str | None
    #: Why the bag cannot be planned (then it is reported, never run).
    error: str | None = None
    #: What its content is, as far as listing tells (each file's name, size and modification
    #: time or ETag): part of its task's key, so that a bag rewritten since is replayed again.
    identity: str = ""


@dataclasses.dataclass(frozen=True)
class MapTask:
    """One replay: its bags (one, or one vehicle's day) into one state."""

    index: int
    bags: tuple[Bag, ...]
    vehicle: str | None

    @property
    def label(self) -> str:
        return self.bags[0].url if len(self.bags) == 1 else f"{self.bags[0].url} (+{len(self.bags) - 1})"


def replay_order(bag: Bag) -> tuple[int, str]:
    """replay's own order (src/replay/mod.rs, open_in_start_order): start time, unreadable
    last, ties by name."""
    return (bag.start_ns if bag.start_ns is not None else 2**64 - 1, bag.name)


def vehicle_from_path(url: str, pattern: re.Pattern[str]) -> str | None:
    """The first group of `pattern` searched in `url` (the whole match without a group)."""
    m = pattern.search(url)
    if m is None:
        return None
    return m.group(1) if m.groups() else m.group(0)


def day_of(start_ns: int | None) -> str:
    """The UTC day of a start time (unknown: its own group)."""
    if start_ns is None:
        return "unknown"
    return datetime.datetime.fromtimestamp(start_ns / 1e9, tz=datetime.timezone.utc).date().isoformat()


def map_tasks(bags: list[Bag], group_by: str) -> list[MapTask]:
    """The map tasks, in replay's order of their first bag. `group_by` is `bag` (one task per
    bag) or `day` (one per vehicle and UTC day of the start time, its bags in replay's order)."""
    ordered = sorted((b for b in bags if b.error is None), key=replay_order)
    if group_by == "bag":
        groups = [[b] for b in ordered]
    elif group_by == "day":
        by_key: dict[tuple[str | None, str], list[Bag]] = {}
        for b in ordered:
            by_key.setdefault((b.vehicle, day_of(b.start_ns)), []).append(b)
        groups = sorted(by_key.values(), key=lambda g: replay_order(g[0]))
    else:
        raise ValueError(f"group_by must be bag or day, not {group_by!r}")
    return [MapTask(i, tuple(g), g[0].vehicle) for i, g in enumerate(groups)]


@dataclasses.dataclass(frozen=True)
class MergeNode:
    """One `state merge` of the tree: its inputs are map tasks (level 0) or merge nodes of the
    level below, adjacent and in order."""

    level: int
    index: int
    inputs: tuple[int, ...]


def merge_tree(leaves: int, fan_in: int) -> list[list[MergeNode]]:
    """The merge tree over `leaves` states in order: each level merges runs of up to `fan_in`
    adjacent inputs of the level below, until one state is left. The last level holds the
    root; a single leaf still gets a root (the refit and the tables come from it), and a short
    last run is a node like the others (a merge of one state is its copy, refitted).

    Levels: ceil(log_fan_in(leaves)); each node holds at most `fan_in` states on its command
    line. The order is kept, so the root is the merge of every leaf, oldest first.
    """
    if fan_in < 2:
        raise ValueError("fan_in must be at least 2")
    if leaves < 1:
        return []
    levels: list[list[MergeNode]] = []
    # width: how many inputs the next level sees; each is a leaf or a node of the level below.
    width = leaves
    level = 0
    while True:
        nodes = []
        for i, start in enumerate(range(0, width, fan_in)):
            nodes.append(MergeNode(level, i, tuple(range(start, min(start + fan_in, width)))))
        levels.append(nodes)
        if len(nodes) == 1:
            return levels
        width = len(nodes)
        level += 1

