#!/usr/bin/env python3
"""Compare the payloads of two case files of the same values (e.g. rosbags vs rclpy).

    PY tests/python/diff_cases.py A.json B.json [-v]      (any venv with rosbags)

Both files must hold the same cases with the same values. Prints per kind of difference how many
cases show it (encapsulation options, alignment padding, padding to a multiple of 4); with -v
every differing case. Exit 1 when values differ or payloads differ in data bytes or length.
The last line is "N passed, M failed".
"""

from __future__ import annotations

import sys
from collections import Counter
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import types_def  # noqa: E402
from canonical import RosbagsFactory, first_difference  # noqa: E402
from cases import read_case_file  # noqa: E402
from cdr_layout import body_mask, compare, fast_cdr_size  # noqa: E402


def main(argv: list[str]) -> int:
    verbose = "-v" in argv
    args = [a for a in argv[1:] if a != "-v"]
    if len(args) != 2:
        print(__doc__.strip(), file=sys.stderr)
        return 2
    a, b = (read_case_file(p) for p in args)
    schema = RosbagsFactory(types_def.typestore())
    print(f"{a['producer']} ({args[0]}) vs {b['producer']} ({args[1]})")
    bi = {(c["type"], c["name"]): c for c in b["cases"]}
    passed = failed = 0
    stats: Counter = Counter()
    for ca in a["cases"]:
        key = (ca["type"], ca["name"])
        cb = bi.pop(key, None)
        label = " ".join(key)
        if cb is None:
            print(f"FAIL {label}: only in {args[0]}")
            failed += 1
            continue
        d = first_difference(ca["value"], cb["value"])
        if d:
            print(f"FAIL {label}: values differ: {d}")
            failed += 1
            continue
        cmp = compare(bytes.fromhex(ca["cdr"]), bytes.fromhex(cb["cdr"]), body_mask(schema, *key[:1], ca["value"]),
                      fast_cdr_size(schema, *key[:1], ca["value"]))
        stats["identical" if cmp.identical else "not identical"] += 1
        for k in cmp.kinds:
            stats[k.replace("expected", "A").replace("got", "B")] += 1
        if not cmp.ok:
            print(f"FAIL {label}: {cmp.describe()}")
            failed += 1
            continue
        if verbose and not cmp.identical:
            print(f"  {label}: {cmp.describe()}")
        passed += 1
    for key in bi:
        print(f"FAIL {' '.join(key)}: only in {args[1]}")
        failed += 1
    for k in sorted(stats):
        print(f"  {stats[k]:4d}  {k}")
    print(f"{passed} passed, {failed} failed")
    return 0 if failed == 0 and passed > 0 else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv))
