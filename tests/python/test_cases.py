"""The golden case file and the tools around it (run in the tools venv).

The rclpy tests run the ROS venvs' Pythons named by MAP_SCORER_VENV_JAZZY / MAP_SCORER_VENV_KILTED
as subprocesses; unset: skipped.
"""

from __future__ import annotations

import io
import math
import os
import struct
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import types_def  # noqa: E402
from canonical import INT_RANGES, RosbagsFactory, canon_float, from_canonical, to_canonical, uncanon_float  # noqa: E402
from cases import read_case_file, write_case_file  # noqa: E402
from cdr_layout import body_mask, compare, fast_cdr_size  # noqa: E402

GOLDEN = types_def.REPO / "tests" / "golden" / "rosbags_cases.json"


@pytest.fixture(scope="module")
def golden():
    return read_case_file(GOLDEN)


@pytest.fixture(scope="module")
def factory():
    return RosbagsFactory(types_def.typestore())


def test_canon_float():
    assert canon_float(1.0) == "3ff0000000000000"
    assert canon_float(-0.0) == "8000000000000000"
    assert canon_float(math.nan) == "nan"
    assert canon_float(-math.inf) == "fff0000000000000"
    f32 = struct.unpack("<f", struct.pack("<f", 0.1))[0]
    assert canon_float(f32) == "3fb99999a0000000"
    assert uncanon_float("3fb99999a0000000", "float32") == f32
    with pytest.raises(ValueError):
        uncanon_float(canon_float(0.1), "float32")


def test_byte_is_an_octet(factory):
    # rosbags reads `byte` as int8; the canonical value is the ROS 2 octet 0..255
    v = {"level": 255, "name": "", "message": "", "hardware_id": "", "values": []}
    msg = from_canonical("diagnostic_msgs/msg/DiagnosticStatus", v, factory)
    assert msg.level == -1
    assert factory.serialize(msg)[4] == 0xFF
    assert to_canonical(msg) == v


def test_layout_of_prune_map_request(factory):
    v = {"mode": 1, "drop_fraction": canon_float(0.5), "keep_count": 7, "refit": True,
         "keep_ids": [], "drop_ids": [], "clear_pins": False, "accept_ids": [], "reject_ids": []}
    mask = body_mask(factory, "map_scorer_msgs/srv/PruneMap_Request", v)
    # mode, pad 7, drop_fraction, keep_count, refit, pad 3, two empty counts, clear_pins,
    # pad 3, two more empty counts
    assert mask == bytearray([1] + [0] * 7 + [1] * 8 + [1] * 4 + [1] + [0] * 3 + [1] * 8 + [1]
                             + [0] * 3 + [1] * 8)
    data = factory.serialize(from_canonical("map_scorer_msgs/srv/PruneMap_Request", v, factory))
    assert len(data) == 4 + 44
    fast_cdr_like = data[:5] + b"\x55" + data[6:37] + b"\x5f\x3a\x3a" + data[40:]
    c = compare(data, fast_cdr_like, mask)
    assert c.ok and not c.identical and c.notes == [
        "4 of 13 alignment padding bytes differ (body offset:expected/got 1:00/55, 33:00/5f, 34:00/3a, 35:00/3a)"
    ], c.describe()
    broken = data[:-1] + b"\x02"
    assert not compare(data, broken, mask).ok
    # Fast CDR's size estimate aligns to 8 after each empty uint64[] count: its body ends at
    # 56, 12 bytes past the data, as rclpy writes it.
    estimate = fast_cdr_size(factory, "map_scorer_msgs/srv/PruneMap_Request", v)
    assert estimate == 56
    rclpy_like = data + b"\x46\x5b\x01\x40\x01\x00\x00\x00\x00\x00\x00\x00"
    assert compare(data, rclpy_like, mask, estimate).ok
    assert not compare(data, rclpy_like, mask).ok
    assert not compare(data, rclpy_like + b"\x00" * 4, mask, estimate).ok


def test_golden_is_fresh(tmp_path):
    """Regenerating gives the committed file byte for byte (deterministic, up to date)."""
    import gen_rosbags_cases

    out = tmp_path / "cases.json"
    write_case_file(out, gen_rosbags_cases.generate())
    assert out.read_bytes() == GOLDEN.read_bytes(), (
        "tests/golden/rosbags_cases.json is stale: regenerate it with "
        "`.cache/venv/tools/bin/python tests/python/gen_rosbags_cases.py tests/golden/rosbags_cases.json`"
    )


def test_golden_size():
    assert GOLDEN.stat().st_size < 3_000_000


def test_golden_checks_strictly_with_rosbags(golden):
    import check_cases

    out = io.StringIO()
    rc = check_cases.check(golden, "rosbags", "strict", out=out)
    assert rc == 0, out.getvalue()[-3000:]


def test_golden_covers_every_type(golden):
    names = defaultdict(list)
    for c in golden["cases"]:
        names[c["type"]].append(c["name"])
    assert list(names) == types_def.ALL_TYPES
    for t, n in names.items():
        want = ["default"] + [f"random_{i}" for i in range(5)] + (["long"] if t in types_def.LONG_TYPES else [])
        assert n == want, t


def test_golden_random_cases_cover_the_edges(golden, factory):
    """Per type, the random cases hold what the type's fields can carry: NaN, +-inf and -0.0 in
    its floats and empty, ASCII, multibyte and 300-character strings (outside sequences),
    min and max in its integers, sequences (outside sequences) of 0, 1, 3 and 17 elements."""
    seen = defaultdict(set)
    can = defaultdict(set)

    def walk(t, v, tn, depth):
        k = t[0]
        if k == "prim" and t[1].startswith("float") and depth == 0:
            can[tn] |= {"nan", "inf", "-inf", "-0"}
            seen[tn].add({"nan": "nan", canon_float(math.inf): "inf", canon_float(-math.inf): "-inf",
                          canon_float(-0.0): "-0"}.get(v, "other"))
        elif k == "prim" and t[1].startswith("float"):
            pass
        elif k == "prim" and t[1] != "bool":
            lo, hi = INT_RANGES[t[1]]
            can[tn] |= {"min", "max"}
            seen[tn].add("min" if v == lo else "max" if v == hi else "other")
        elif k == "string" and depth == 0:
            can[tn] |= {"empty", "ascii", "unicode", "long"}
            seen[tn].add("empty" if not v else "long" if len(v) >= 300
                         else "unicode" if any(ord(ch) > 127 for ch in v) else "ascii")
        elif k == "msg":
            for n, ft in factory.fields(t[1]):
                if n == "structure_needs_at_least_one_member":
                    continue
                walk(ft, v[n], tn, depth)
        elif k == "array":
            for x in v:
                walk(t[1], x, tn, depth)
        elif k == "seq":
            if depth == 0:
                can[tn] |= {"len0", "len1", "len3", "len17"}
                seen[tn].add(f"len{len(v)}")
            for x in v:
                walk(t[1], x, tn, depth + 1)

    for c in golden["cases"]:
        if c["name"].startswith("random_"):
            walk(("msg", c["type"]), c["value"], c["type"], 0)
    missing = {t: sorted(can[t] - seen[t]) for t in can if can[t] - seen[t]}
    assert not missing, missing


def ros_python(var: str) -> str:
    v = os.environ.get(var)
    if not v:
        pytest.skip(f"{var} is not set (point it at a venv made by scripts/python-env.sh)")
    py = Path(v) / "bin" / "python"
    if not py.exists():
        pytest.fail(f"{var}={v}: no {py}")
    return str(py)


def run(cmd: list[str]) -> subprocess.CompletedProcess:
    env = dict(os.environ, RMW_IMPLEMENTATION="rmw_fastrtps_cpp")
    return subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600)


@pytest.mark.parametrize("var", ["MAP_SCORER_VENV_JAZZY", "MAP_SCORER_VENV_KILTED"])
def test_rclpy_reads_the_golden_file(var):
    py = ros_python(var)
    r = run([py, str(HERE / "check_cases.py"), "--with", "rclpy", str(GOLDEN)])
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert r.stdout.strip().splitlines()[-1].endswith(" passed, 0 failed")


@pytest.mark.parametrize("var,distro", [("MAP_SCORER_VENV_JAZZY", "jazzy"), ("MAP_SCORER_VENV_KILTED", "kilted")])
def test_rclpy_writes_what_rosbags_reads(var, distro, tmp_path):
    py = ros_python(var)
    out = tmp_path / f"rclpy_{distro}.json"
    r = run([py, str(HERE / "gen_rclpy_cases.py"), distro, str(out)])
    assert r.returncode == 0, r.stderr[-3000:]
    import check_cases
    import diff_cases

    buf = io.StringIO()
    assert check_cases.check(read_case_file(out), "rosbags", "auto", out=buf) == 0, buf.getvalue()[-3000:]
    assert diff_cases.main(["diff_cases.py", str(GOLDEN), str(out)]) == 0
