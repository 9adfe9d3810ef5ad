#!/usr/bin/env python3
"""Check a case file against rosbags or rclpy.

    PY tests/python/check_cases.py [--with rosbags|rclpy|auto] [--bytes strict|padding|auto] IN.json
    PY tests/python/check_cases.py --self-test [--with rosbags|rclpy|auto]

For every case: deserialize "cdr" (rosbags' deserialize_cdr, or rclpy's deserialize_message),
compare its canonical value with "value"; re-serialize the decoded message and also serialize a
message built from "value", and compare both payloads with "cdr".

--with auto (default): rclpy when it can be imported (a ROS venv), else rosbags.
--bytes strict: byte-identical payloads required. --bytes padding: identical modulo the two
encapsulation option bytes, alignment padding bytes, and trailing bytes that round the
payload up to a multiple of 4 or fill it to Fast CDR's size estimate (what Fast CDR leaves
uninitialised, see cdr_layout.fast_cdr_size); such differences are counted.
--bytes auto (default): strict for rosbags checking a rosbags-produced file, padding otherwise.
--self-test: generate the cases with the same implementation (gen_*_cases.py) and check them.

Exit status 0 when every case passed. The last line is "N passed, M failed".
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from collections import Counter
from pathlib import Path

os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
sys.path.insert(0, str(Path(__file__).resolve().parent))

from canonical import first_difference, from_canonical, to_canonical  # noqa: E402
from cases import read_case_file, write_case_file  # noqa: E402
from cdr_layout import body_mask, compare, fast_cdr_size  # noqa: E402


def pick_impl(name: str) -> str:
    if name != "auto":
        return name
    try:
        import rclpy.serialization  # noqa: F401
    except ImportError:
        return "rosbags"
    return "rclpy"


def make_factory(impl: str):
    if impl == "rclpy":
        from canonical import RclpyFactory

        return RclpyFactory()
    from canonical import RosbagsFactory
    import types_def

    return RosbagsFactory(types_def.typestore())


def check(doc: dict, impl: str, byte_mode: str, out=sys.stdout) -> int:
    factory = make_factory(impl)
    producer = doc["producer"]
    if byte_mode == "auto":
        byte_mode = "strict" if impl == "rosbags" and producer.startswith("rosbags") else "padding"
    print(f"checking {len(doc['cases'])} cases from {producer} with {impl} (bytes: {byte_mode})", file=out)
    passed = failed = 0
    stats: Counter = Counter()
    for c in doc["cases"]:
        label = f"{c['type']} {c['name']}"
        problems: list[str] = []
        try:
            data = bytes.fromhex(c["cdr"])
            mask = body_mask(factory, c["type"], c["value"])
            estimate = fast_cdr_size(factory, c["type"], c["value"])
            readable = data
            if impl == "rosbags" and len(mask) < len(data) - 4 <= estimate + (-estimate) % 4:
                # rosbags refuses a payload longer than its data plus the rounding to 4, which
                # is what Fast CDR's size estimate gives after an empty sequence: hand it the
                # data rounded to 4 (counted; the full payload is still compared below).
                readable = data[: 4 + len(mask) + (-len(mask)) % 4]
                stats["Fast CDR size-estimate tail trimmed for rosbags"] += 1
            msg = factory.deserialize(readable, c["type"])
            got = to_canonical(msg, factory)
            diff = first_difference(c["value"], got)
            if diff:
                problems.append(f"decoded value differs: {diff}")
            payloads = [
                ("re-serialized", factory.serialize(msg)),
                ("serialized from value", factory.serialize(from_canonical(c["type"], c["value"], factory))),
            ]
            for what, b in payloads:
                b = bytes(b)
                cmp = compare(data, b, mask, estimate)
                stats[f"{what} identical" if cmp.identical else f"{what} not identical"] += 1
                for kind in cmp.kinds:
                    stats[f"{what}: {kind}"] += 1
                if byte_mode == "strict" and not cmp.identical:
                    problems.append(f"{what} bytes differ: {cmp.describe()}")
                elif not cmp.ok:
                    problems.append(f"{what} bytes differ: {cmp.describe()}")
                elif cmp.notes and byte_mode == "padding" and os.environ.get("CHECK_CASES_VERBOSE"):
                    print(f"note {label}: {what}: {cmp.describe()}", file=out)
        except Exception as e:  # noqa: BLE001  (report every case)
            problems.append(f"{type(e).__name__}: {e}")
        if problems:
            failed += 1
            for p in problems:
                print(f"FAIL {label}: {p}", file=out)
        else:
            passed += 1
    for k in sorted(stats):
        print(f"  {stats[k]:4d}  {k}", file=out)
    print(f"{passed} passed, {failed} failed", file=out)
    return 0 if failed == 0 and passed > 0 else 1


def self_test(impl: str, byte_mode: str) -> int:
    if impl == "rclpy":
        import gen_rclpy_cases as gen

        doc = gen.generate()
    else:
        import gen_rosbags_cases as gen

        doc = gen.generate()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "cases.json"
        write_case_file(path, doc)
        return check(read_case_file(path), impl, byte_mode)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("case_file", nargs="?")
    ap.add_argument("--with", dest="impl", choices=("rosbags", "rclpy", "auto"), default="auto")
    ap.add_argument("--bytes", dest="byte_mode", choices=("strict", "padding", "auto"), default="auto")
    ap.add_argument("--self-test", action="store_true")
    a = ap.parse_args()
    impl = pick_impl(a.impl)
    if a.self_test:
        if a.case_file:
            ap.error("--self-test takes no case file")
        return self_test(impl, a.byte_mode)
    if not a.case_file:
        ap.error("a case file is needed")
    return check(read_case_file(a.case_file), impl, a.byte_mode)


if __name__ == "__main__":
    sys.exit(main())
