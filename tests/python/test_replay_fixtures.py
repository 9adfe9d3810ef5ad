"""`map_scorer replay` over the make_bags.py fixtures: every writer's variant, the damaged ones.

    MAP_SCORER_BIN=target/debug/map_scorer .cache/venv/tools/bin/python -m pytest -q \\
        tests/python/test_replay_fixtures.py

make_bags.py runs (and verifies its fixtures with rosbags and `mcap`) in any case; the replays
need MAP_SCORER_BIN. Each drive1 variant (lz4, zstd, unchunked, uncompressed chunked MCAP) and
the split drive2 replace the reference bag in a replay of three drives, which must give the
reference's tables byte for byte; so must the bags given out of order. The truncated file must
recover exactly the messages of the chunks before the cut, the corrupt ones lose exactly the
damaged chunk, and not_a_bag / wrong_type must fail with a message naming the problem. A rerun
into the same state completes no session and must still leave a bag rosbags can open.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
BIN = os.environ.get("MAP_SCORER_BIN")
needs_bin = pytest.mark.skipif(
    not BIN, reason="MAP_SCORER_BIN is not set (a map_scorer binary with `replay`): replays not run"
)


@pytest.fixture(scope="module")
def fx(tmp_path_factory):
    root = tmp_path_factory.mktemp("fixtures")
    res = subprocess.run([sys.executable, str(HERE / "make_bags.py"), str(root)],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    bags = root / "bags"
    exp = json.loads((bags / "expected.json").read_text())
    return bags, exp, {f["path"]: f for f in exp["fixtures"]}


def replay(tmp: Path, name: str, bags: list[Path], *extra: str, state: Path | None = None):
    out = tmp / name / "out"
    cmd = [BIN, "replay", "--quiet", "--state", str(state or tmp / name / "state"), "--out", str(out), *extra,
           *map(str, bags)]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    return res, out


def test_make_bags_verified_every_fixture(fx):
    bags, exp, by_path = fx
    for path, f in by_path.items():
        p = bags / path
        assert p.exists(), path
        if f["variant"] in ("reference", "split", "wrong_type") or f["variant"].startswith("mcap_"):
            assert "verified" in f, f"{path} was not read back"
    sc = exp["scenario"]
    assert len(sc["landmark_ids"]) == 150 and len(sc["transient_ids"]) == 30
    assert [d["poses"] for d in sc["drives"]] == [1200] * 3
    assert [d["scans"] for d in sc["drives"]] == [600] * 3


@pytest.fixture(scope="module")
def reference(fx, tmp_path_factory):
    if not BIN:
        pytest.skip("MAP_SCORER_BIN is not set")
    bags, _, _ = fx
    tmp = tmp_path_factory.mktemp("replays")
    res, out = replay(tmp, "reference", [bags / f"drive{d}" for d in range(3)])
    assert res.returncode == 0, res.stderr
    return tmp, out


def tables(out: Path) -> tuple[str, str]:
    return (out / "scored_map.csv").read_text(), (out / "pruned_map.csv").read_text()


VARIANTS = [
    ["drive0", "drive1_lz4.mcap", "drive2"],
    ["drive0", "drive1_zstd.mcap", "drive2"],
    ["drive0", "drive1_unchunked.mcap", "drive2"],
    ["drive0", "drive1_uncompressed_chunked.mcap", "drive2"],
    ["drive0", "drive1", "drive2_split"],
    ["drive2", "drive0", "drive1"],                # out of order: sorted by start time
    ["drive1/drive1.mcap", "drive2/drive2.mcap", "drive0/drive0.mcap"],  # the files inside the dirs
]


@needs_bin
@pytest.mark.parametrize("names", VARIANTS, ids=lambda n: "+".join(n))
def test_variant_gives_the_reference_tables(fx, reference, names):
    bags, _, _ = fx
    tmp, ref = reference
    res, out = replay(tmp, "+".join(names).replace("/", "_"), [bags / n for n in names])
    assert res.returncode == 0, res.stderr
    assert tables(out) == tables(ref)
    s = json.loads((out / "summary.json").read_text())
    assert s["messages"] == json.loads((ref / "summary.json").read_text())["messages"]


def file_report(out: Path, name: str) -> dict:
    s = json.loads((out / "summary.json").read_text())
    (f,) = [f for f in s["files"] if Path(f["path"]).name == name]
    return f


@needs_bin
def test_truncated_recovers_the_chunks_before_the_cut(fx, reference):
    bags, _, by_path = fx
    tmp, _ = reference
    e = by_path["drive1_truncated.mcap"]
    res, out = replay(tmp, "truncated", [bags / "drive0", bags / "drive1_truncated.mcap", bags / "drive2"])
    assert res.returncode == 0, res.stderr
    f = file_report(out, "drive1_truncated.mcap")
    assert f["cut_short"], f
    assert f["messages"] == e["messages_before_cut"], (
        f"recovered {f['messages']}; the complete chunks before the cut hold {e['messages_before_cut']} "
        f"(whole message records before the cut: {e['messages_fully_before_cut_bytewise']})"
    )
    assert json.loads((out / "summary.json").read_text())["sessions"] == 3


@needs_bin
@pytest.mark.parametrize("name", ["drive1_corrupt_chunk.mcap", "drive1_corrupt_chunk_frame.mcap"])
def test_corrupt_chunk_is_skipped_whole(fx, reference, name):
    bags, _, by_path = fx
    tmp, _ = reference
    e = by_path[name]
    res, out = replay(tmp, name, [bags / "drive0", bags / name, bags / "drive2"])
    assert res.returncode == 0, res.stderr
    f = file_report(out, name)
    assert (f["corrupt_chunks"], f["lost_messages"], f["messages"]) == (1, e["damaged_chunk_messages"], e["messages_intact"]), f


@needs_bin
@pytest.mark.parametrize("name,words", [("not_a_bag", ["not_a_bag"]), ("wrong_type", ["PoseStamped", "/localisation/pose"])])
def test_bad_input_fails_with_a_reason(fx, reference, name, words):
    bags, _, _ = fx
    tmp, _ = reference
    res, _ = replay(tmp, name, [bags / name])
    assert res.returncode != 0
    for w in words:
        assert w in res.stderr, res.stderr


@needs_bin
def test_rerun_counts_nothing_twice_and_leaves_a_readable_bag(fx, reference):
    from rosbags.highlevel import AnyReader

    bags, _, _ = fx
    tmp, ref = reference
    res, out = replay(tmp, "rerun", [bags / f"drive{d}" for d in range(3)], state=tmp / "reference" / "state")
    assert res.returncode == 0, res.stderr
    s = json.loads((out / "summary.json").read_text())
    assert (s["sessions"], s["sessions_completed_now"], s["sessions_already_known"]) == (3, 0, 3)
    assert tables(out) == tables(ref)
    # Nothing new completed: the bag still carries the state's scores once (one message per
    # output topic), and rosbags reads it (metadata.yaml first).
    with AnyReader([out / "bag"]) as r:
        topics = sorted(c.topic for c, _, _ in r.messages())
    assert topics == ["/map_scorer/candidate_map", "/map_scorer/markers", "/map_scorer/pruned_map",
                      "/map_scorer/scored_map"], topics
