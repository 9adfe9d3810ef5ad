"""Finding the bags and reading what they say about themselves, through fsspec: local paths
and URLs (s3://, gs://, file://) alike.

A bag is a rosbag2 directory (metadata.yaml beside its .mcap files, or .mcap files alone) or
a bare .mcap file, as `map_scorer replay` takes them. Its start time is read exactly as replay
reads it, because the merge must take the states in the order one replay would.
"""

from __future__ import annotations

import posixpath
import re

import fsspec
import yaml

from .plan import Bag, vehicle_from_path
from .work import digest

GLOB_CHARS = re.compile(r"[*?\[]")


def fs_and_path(url: str):
    """(filesystem, path within it) of a path or URL."""
    return fsspec.core.url_to_fs(url)


def _rejoin(fs, path: str, like: str) -> str:
    """A path found by `fs` written as the listing wrote `like`: plain for local paths,
    with the protocol for URLs."""
    if "://" in like:
        return fs.unstrip_protocol(path)
    return path


def is_bag(fs, path: str) -> bool:
    if path.endswith(".mcap"):
        return fs.isfile(path)
    if not fs.isdir(path):
        return False
    if fs.exists(posixpath.join(path, "metadata.yaml")):
        return True
    return any(p.endswith(".mcap") for p in fs.ls(path, detail=False))


def expand(args: list[str]) -> tuple[list[str], list[str]]:
    """The bags that `args` name, in the order given, each once, and notes on what was left out.

    An argument is a bag, a glob of bags (matches that are not bags are left out and counted),
    or `@FILE`: a list of such arguments, one per line (blank lines and `#` comments skipped).
    """
    out: list[str] = []
    notes: list[str] = []
    seen: set[str] = set()

    def add(url: str) -> None:
        if url not in seen:
            seen.add(url)
            out.append(url)

    def one(arg: str, from_list: bool) -> None:
        if arg.startswith("@") and not from_list:
            with fsspec.open(arg[1:], "rt") as f:
                for line in f:
                    line = line.strip()
                    if line and not line.startswith("#"):
                        one(line, True)
            return
        if GLOB_CHARS.search(arg):
            fs, path = fs_and_path(arg)
            matches = sorted(fs.glob(path))
            bags = [m for m in matches if is_bag(fs, m)]
            if len(bags) < len(matches):
                notes.append(f"{arg}: {len(matches) - len(bags)} match(es) that are not bags left out")
            if not bags:
                notes.append(f"{arg}: no bag matches")
            for m in bags:
                add(_rejoin(fs, m, arg))
            return
        add(arg)

    for a in args:
        one(a, False)
    return out, notes


def _mcap_files(fs, path: str, metadata: dict | None) -> list[str]:
    if metadata is not None:
        return [posixpath.join(path, f) for f in metadata.get("relative_file_paths") or []]
    return sorted(p for p in fs.ls(path, detail=False) if p.endswith(".mcap"))


def _mcap_start_and_metadata(fs, path: str) -> tuple[int | None, dict | None]:
    """The MCAP file's first log time (its statistics, else its first message), as replay's
    first_log_time, and the rosbag2 metadata it embeds (bare .mcap files written by rosbag2)."""
    from mcap.reader import make_reader

    start = None
    embedded = None
    try:
        with fs.open(path, "rb") as f:
            reader = make_reader(f)
            try:
                summary = reader.get_summary()
            except Exception:
                summary = None
            if summary is not None and summary.statistics is not None:
                start = summary.statistics.message_start_time
            try:
                for record in reader.iter_metadata():
                    if record.name == "rosbag2" and "serialized_metadata" in record.metadata:
                        embedded = yaml.safe_load(record.metadata["serialized_metadata"])
                        break
            except Exception:
                pass
            if start is None:
                f.seek(0)
                try:
                    for _schema, _channel, message in make_reader(f).iter_messages():
                        start = message.log_time
                        break
                except Exception:
                    pass
    except OSError:
        pass
    return start, embedded


def _vehicle_in(metadata: dict | None) -> str | None:
    if not metadata:
        return None
    info = metadata.get("rosbag2_bagfile_information", metadata)
    custom = info.get("custom_data") or {}
    v = custom.get("vehicle_id")
    return str(v) if v not in (None, "") else None


def identity(fs, path: str) -> str:
    """A digest of the bag's files as listed: name, size, and ETag or modification time."""
    entries = []
    # One listing with the details (on object storage a stat per file is a request each).
    infos = [fs.info(path)] if not fs.isdir(path) else [i for _, i in sorted(fs.find(path, detail=True).items())]
    for info in infos:
        stamp = info.get("ETag") or info.get("etag") or info.get("mtime") or info.get("LastModified")
        entries.append([posixpath.relpath(info["name"], path) if info["name"] != path else "",
                        info.get("size"), str(stamp)])
    return digest(entries)


def probe(url: str, vehicle_of: re.Pattern[str] | None) -> Bag:
    """What the planner needs of one bag: its name, start time and vehicle (from `vehicle_of`
    searched in the path, else the bag's metadata `custom_data.vehicle_id`)."""
    fs, path = fs_and_path(url)
    name = posixpath.basename(path.rstrip("/"))
    vehicle = None
    if vehicle_of is not None:
        vehicle = vehicle_from_path(url, vehicle_of)
        if vehicle is None:
            return Bag(url, name, None, None, f"--vehicle-of {vehicle_of.pattern!r} does not match the path")
    try:
        if path.endswith(".mcap") and fs.isfile(path):
            start, embedded = _mcap_start_and_metadata(fs, path)
            return Bag(url, name, start, vehicle or _vehicle_in(embedded), identity=identity(fs, path))
        if not fs.isdir(path):
            return Bag(url, name, None, vehicle, "not a bag: neither a rosbag2 directory nor an .mcap file")
        meta_path = posixpath.join(path, "metadata.yaml")
        info = None
        if fs.exists(meta_path):
            with fs.open(meta_path, "rt") as f:
                doc = yaml.safe_load(f) or {}
            info = doc.get("rosbag2_bagfile_information") or {}
        files = _mcap_files(fs, path, info)
        start = None
        if info is not None and isinstance(info.get("starting_time"), dict):
            start = info["starting_time"].get("nanoseconds_since_epoch")
        present = [p for p in files if fs.exists(p)]
        if not present:
            return Bag(url, name, None, vehicle, "not a bag: no .mcap file in it")
        if start is None:
            start, _ = _mcap_start_and_metadata(fs, present[0])
        return Bag(url, name, start, vehicle or _vehicle_in(info), identity=identity(fs, path))
    except (OSError, yaml.YAMLError) as e:
        return Bag(url, name, None, vehicle, f"unreadable: {type(e).__name__}: {e}")
