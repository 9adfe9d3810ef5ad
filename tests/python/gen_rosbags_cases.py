#!/usr/bin/env python3
"""Write the case file of every supported type, serialized with rosbags (CDR little-endian).

    python tests/python/gen_rosbags_cases.py [--big-endian] OUT.json   (tools venv, or any with rosbags)

--big-endian writes CDR_BE payloads (header 00 00 00 00) of the same values, for the decoders'
big-endian path: tests/golden/rosbags_be_cases.json.

The committed golden copy is tests/golden/rosbags_cases.json; regenerate it with
    .cache/venv/tools/bin/python tests/python/gen_rosbags_cases.py tests/golden/rosbags_cases.json
"""

from __future__ import annotations

import sys
from importlib.metadata import version
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import types_def  # noqa: E402
from canonical import RosbagsFactory  # noqa: E402
from cdr_layout import body_mask, padding_zero  # noqa: E402
from cases import build_cases, write_case_file  # noqa: E402


def producer() -> str:
    return f"rosbags-{version('rosbags')}"


def generate(little_endian: bool = True) -> dict:
    ts = types_def.typestore()
    problems = types_def.check_store_against_vendored(ts)
    if problems:
        raise SystemExit("rosbags typestore differs from src/msgs/ros_defs:\n  " + "\n  ".join(problems))
    factory = RosbagsFactory(ts, little_endian=little_endian)
    doc = build_cases(producer() + ("" if little_endian else "-be"), factory, factory)
    header = b"\x00\x01\x00\x00" if little_endian else b"\x00\x00\x00\x00"
    # Sanity: rosbags writes exactly the bytes of the layout, with zero padding, nothing after.
    for c in doc["cases"]:
        data = bytes.fromhex(c["cdr"])
        mask = body_mask(factory, c["type"], c["value"])
        if data[:4] != header or len(data) != 4 + len(mask) or not padding_zero(data, mask):
            raise SystemExit(f"{c['type']} {c['name']}: rosbags bytes do not follow the CDR layout")
    return doc


def main(argv: list[str]) -> int:
    big_endian = "--big-endian" in argv[1:]
    argv = [a for a in argv if a != "--big-endian"]
    if len(argv) != 2 or argv[1].startswith("-"):
        print(__doc__.strip(), file=sys.stderr)
        return 2
    doc = generate(little_endian=not big_endian)
    write_case_file(argv[1], doc)
    std = [t for t in types_def.registered_from_vendored()]
    print(f"{len(doc['cases'])} cases of {len(types_def.ALL_TYPES)} types written to {argv[1]} "
          f"({doc['producer']}; registered from src/msgs/ros_defs, absent from rosbags' store: "
          f"{', '.join(std) or 'none'})", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
