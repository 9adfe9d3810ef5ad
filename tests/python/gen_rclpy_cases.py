#!/usr/bin/env python3
"""Write the case file of every supported type, built as rclpy messages and serialized with
rclpy.serialization.serialize_message (rmw_fastrtps_cpp, Fast CDR). No DDS participant is made.

    .cache/venv/jazzy/bin/python tests/python/gen_rclpy_cases.py jazzy OUT.json [--zero-padding]
    .cache/venv/kilted/bin/python tests/python/gen_rclpy_cases.py kilted OUT.json [--zero-padding]

The values are the same as gen_rosbags_cases.py's (same schema, same seeds). Fast CDR leaves
alignment padding, and the bytes that round a fixed-size type's payload up to a multiple of 4,
uninitialised, so the raw bytes differ from run to run there; --zero-padding clears them.
Before writing, the rclpy definitions of every type are checked against rosbags' (field names,
wire types) and rclpy's default-constructed messages against the `default` cases.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
sys.path.insert(0, str(Path(__file__).resolve().parent))

import types_def  # noqa: E402
from canonical import RclpyFactory, RosbagsFactory, first_difference, to_canonical, wire_type  # noqa: E402
from cases import build_cases, canonical_value, write_case_file  # noqa: E402
from cdr_layout import body_mask, zero_padding  # noqa: E402

DISTROS = {"7": "jazzy", "9": "kilted"}


def installed_distro() -> str:
    from importlib.metadata import PackageNotFoundError, version

    for dist in ("ros-jazzy-rclpy", "ros-rclpy"):
        try:
            v = version(dist)
        except PackageNotFoundError:
            continue
        distro = DISTROS.get(v.split(".")[0])
        if distro:
            return distro
        raise SystemExit(f"{dist} {v}: unknown ROS distro")
    raise SystemExit("no rclpy wheel (ros-rclpy / ros-jazzy-rclpy) in this Python")


def reachable_types(schema, roots) -> list[str]:
    seen, todo = [], list(roots)
    while todo:
        t = todo.pop(0)
        if t in seen:
            continue
        seen.append(t)
        for _, ft in schema.fields(t):
            while ft[0] in ("array", "seq"):
                ft = ft[1]
            if ft[0] == "msg":
                todo.append(ft[1])
    return seen


def check_definitions(factory: RclpyFactory, schema: RosbagsFactory) -> list[str]:
    problems = []
    for t in reachable_types(schema, types_def.ALL_TYPES):
        try:
            rf = factory.fields(t)
        except (ImportError, LookupError) as e:
            problems.append(f"{t}: no rclpy class ({e})")
            continue
        sf = schema.fields(t)
        if [n for n, _ in rf] != [n for n, _ in sf]:
            problems.append(f"{t}: rclpy fields {[n for n, _ in rf]} != rosbags {[n for n, _ in sf]}")
            continue
        for (n, a), (_, b) in zip(rf, sf):
            if wire_type(a) != wire_type(b):
                problems.append(f"{t}.{n}: rclpy {a} != rosbags {b}")
    for t in types_def.ALL_TYPES:
        d = first_difference(canonical_value(schema, t, "default"), to_canonical(factory.cls(t)(), factory))
        if d:
            problems.append(f"{t}: rclpy's default message differs from the default case: {d}")
    return problems


def generate(distro: str | None = None, zero_pad: bool = False) -> dict:
    have = installed_distro()
    if distro is not None and distro != have:
        raise SystemExit(f"asked for {distro}, but this Python has rclpy of {have}")
    schema = RosbagsFactory(types_def.typestore())
    factory = RclpyFactory()
    problems = check_definitions(factory, schema)
    if problems:
        raise SystemExit("rclpy definitions differ from rosbags':\n  " + "\n  ".join(problems))
    doc = build_cases(f"rclpy-{have}", factory, schema)
    if zero_pad:
        for c in doc["cases"]:
            mask = body_mask(schema, c["type"], c["value"])
            c["cdr"] = zero_padding(bytes.fromhex(c["cdr"]), mask).hex()
    return doc


def main(argv: list[str]) -> int:
    args = [a for a in argv[1:] if a != "--zero-padding"]
    if len(args) != 2 or args[0] not in DISTROS.values():
        print(__doc__.strip(), file=sys.stderr)
        return 2
    doc = generate(args[0], "--zero-padding" in argv)
    write_case_file(args[1], doc)
    print(f"{len(doc['cases'])} cases of {len(types_def.ALL_TYPES)} types written to {args[1]} "
          f"({doc['producer']})", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
