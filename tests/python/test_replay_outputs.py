"""What `map_scorer replay` writes, read back with independent readers (rosbags, `mcap`).

    MAP_SCORER_REPLAY_OUT=/tmp/out [MAP_SCORER_FIXTURES=/tmp/fx/bags/expected.json] \\
        .cache/venv/tools/bin/python -m pytest -q tests/python/test_replay_outputs.py
    MAP_SCORER_BIN=target/debug/map_scorer .cache/venv/tools/bin/python -m pytest -q \\
        tests/python/test_replay_outputs.py

MAP_SCORER_REPLAY_OUT is a replay's --out directory. Without it, MAP_SCORER_BIN names a binary:
the fixtures are made (make_bags.py) in a temporary directory and replayed (drive0, drive1,
drive2 into a fresh state) there. With neither, every test is skipped. The output bag `bag/` is
opened with rosbags' AnyReader and every message decoded (with the bag's own schemas and with
our typestore), then compared with `scored_map.csv`, `pruned_map.csv` and `summary.json`. With
the fixtures' expected.json (MAP_SCORER_FIXTURES, or the generated one) and a fresh replay of
drive0..drive2, the scores are also checked against the scenario (ids, classes, positions,
detections per landmark, sessions observed and exposed).
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import sys
from collections import Counter
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import types_def  # noqa: E402

OUT = os.environ.get("MAP_SCORER_REPLAY_OUT")
FIXTURES = os.environ.get("MAP_SCORER_FIXTURES")
BIN = os.environ.get("MAP_SCORER_BIN")
pytestmark = pytest.mark.skipif(
    not OUT and not BIN,
    reason="neither MAP_SCORER_REPLAY_OUT (the --out directory of a `map_scorer replay` run) nor "
    "MAP_SCORER_BIN (a map_scorer binary to replay the make_bags.py fixtures with) is set",
)

T_SCORED = "map_scorer_msgs/msg/ScoredMap"
T_PRUNED = "map_scorer_msgs/msg/LandmarkMap"
T_MARKERS = "visualization_msgs/msg/MarkerArray"
TOPICS = {
    "/map_scorer/scored_map": T_SCORED,
    "/map_scorer/pruned_map": T_PRUNED,
    "/map_scorer/markers": T_MARKERS,
    "/map_scorer/candidate_map": T_SCORED,
}
CLASS_NAMES = {0: "unknown", 1: "pole", 2: "corner"}
SCORED_COLUMNS = (
    "id,x,y,class,detections,spanned_angle_deg,track_length_m,detection_area_m2,"
    "possible_spanned_angle_deg,concentration_ratio,cr_x_detections,distance_observed_m,"
    "sessions_observed,sessions_exposed,empirical_probability,score,kept,decision,"
    "persistence_probability,sessions_since_observed"
).split(",")
# ScoredLandmark.DECISION_* by value, as scored_map.csv names them.
DECISION_NAMES = {0: "unknown", 1: "kept_score", 2: "kept_coverage", 3: "kept_cap", 4: "kept_operator",
                  5: "dropped_score", 6: "dropped_operator", 7: "not_in_map", 8: "dropped_vanished",
                  9: "proposed", 10: "added"}
FLOAT_FIELDS = [
    "spanned_angle_deg", "track_length_m", "detection_area_m2", "possible_spanned_angle_deg",
    "concentration_ratio", "distance_observed_m", "empirical_probability", "score",
]
INT_FIELDS = ["detections", "sessions_observed", "sessions_exposed"]


# --------------------------------------------------------------------------- loading


def same_float(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or a == b


def parse_bool(s: str) -> bool:
    assert s in ("true", "false"), f"kept must be true/false, got {s!r}"
    return s == "true"


@pytest.fixture(scope="module")
def generated(tmp_path_factory):
    """(out dir, expected.json) of a replay of freshly made fixtures; only without MAP_SCORER_REPLAY_OUT."""
    import subprocess

    root = tmp_path_factory.mktemp("replay")
    subprocess.run([sys.executable, str(HERE / "make_bags.py"), str(root / "fx"), "--no-verify"],
                   check=True, capture_output=True, text=True, timeout=120)
    bags = root / "fx" / "bags"
    cmd = [BIN, "replay", "--quiet", "--state", str(root / "state"), "--out", str(root / "out"),
           *(str(bags / f"drive{d}") for d in range(3))]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, f"{' '.join(cmd)}: exit {res.returncode}\n{res.stderr}"
    return root / "out", bags / "expected.json"


@pytest.fixture(scope="module")
def out(request) -> Path:
    p = Path(OUT) if OUT else request.getfixturevalue("generated")[0]
    assert p.is_dir(), f"{p} is not a directory"
    return p


@pytest.fixture(scope="module")
def ts():
    return types_def.typestore()


@pytest.fixture(scope="module")
def summary(out):
    return json.loads((out / "summary.json").read_text())


@pytest.fixture(scope="module")
def scored_csv(out):
    text = (out / "scored_map.csv").read_text()
    header = text.splitlines()[0]
    assert header.split(",") == SCORED_COLUMNS, f"scored_map.csv header: {header}"
    return list(csv.DictReader(io.StringIO(text)))


@pytest.fixture(scope="module")
def pruned_csv(out):
    text = (out / "pruned_map.csv").read_text()
    assert text.splitlines()[0] == "id,x,y,z,class", f"pruned_map.csv header: {text.splitlines()[0]}"
    return list(csv.DictReader(io.StringIO(text)))


@pytest.fixture(scope="module")
def metadata(out):
    from ruamel.yaml import YAML

    path = out / "bag" / "metadata.yaml"
    assert path.is_file(), f"no {path}"
    return YAML(typ="safe").load(path.read_text())["rosbag2_bagfile_information"]


@pytest.fixture(scope="module")
def bag(out, ts):
    """Every message of OUT/bag: (topic, msgtype, log_time, raw, decoded by AnyReader, by our store)."""
    from rosbags.highlevel import AnyReader

    msgs = []
    with AnyReader([out / "bag"], default_typestore=ts) as r:
        conns = {c.topic: c.msgtype for c in r.connections}
        for conn, t, raw in r.messages():
            via_bag = r.deserialize(raw, conn.msgtype)
            via_ours = ts.deserialize_cdr(raw, conn.msgtype)
            msgs.append((conn.topic, conn.msgtype, t, bytes(raw), via_bag, via_ours))
    return {"connections": conns, "messages": msgs}


def of_topic(bag, topic):
    return [m[5] for m in bag["messages"] if m[0] == topic]


def last_of(bag, topic):
    msgs = of_topic(bag, topic)
    if not msgs:
        pytest.skip(f"no {topic} in the bag (no session completed by this replay)")
    return msgs[-1]


@pytest.fixture(scope="module")
def sessions_in_bag(summary):
    # the bag holds the session ends of this replay; `sessions` counts the whole state
    return summary.get("sessions_completed_now", summary["sessions"])


# --------------------------------------------------------------------------- the bag


def test_topics_and_types(bag, sessions_in_bag):
    if sessions_in_bag == 0 and not bag["connections"]:
        return  # nothing completed: an empty bag may have no topic at all
    assert bag["connections"] == TOPICS


def test_every_message_decodes_the_same_with_the_bags_schemas_and_ours(bag):
    def plain(v):
        if hasattr(v, "__dataclass_fields__"):
            return {k: plain(getattr(v, k)) for k in v.__dataclass_fields__ if k != "__msgtype__"}
        if isinstance(v, list):
            return [plain(x) for x in v]
        if hasattr(v, "tolist"):
            return v.tolist()
        return v

    for topic, _, t, _, via_bag, via_ours in bag["messages"]:
        a, b = plain(via_bag), plain(via_ours)
        assert json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True), f"{topic} at {t}"


def test_cdr_reencodes_byte_for_byte(bag, ts):
    # rosbags writes zero padding and nothing after the last field; so should we
    for topic, typ, t, raw, _, msg in bag["messages"]:
        again = bytes(ts.serialize_cdr(msg, typ))
        assert raw[:4] == b"\x00\x01\x00\x00", f"{topic} at {t}: encapsulation header {raw[:4].hex()}"
        assert again == raw, f"{topic} at {t}: {len(raw)} bytes, rosbags re-encodes {len(again)}"


def test_one_of_each_per_session_end(bag, sessions_in_bag, summary):
    counts = Counter(m[0] for m in bag["messages"])
    assert {t: counts.get(t, 0) for t in TOPICS} == {t: sessions_in_bag for t in TOPICS}, (
        f"messages per topic {dict(counts)}; summary.json says {sessions_in_bag} session(s) "
        f"completed ({summary['sessions']} in the state)"
    )


def test_session_ends_are_consistent(bag, summary, sessions_in_bag):
    scored = of_topic(bag, "/map_scorer/scored_map")
    pruned = of_topic(bag, "/map_scorer/pruned_map")
    markers = of_topic(bag, "/map_scorer/markers")
    logs = {topic: [m[2] for m in bag["messages"] if m[0] == topic] for topic in TOPICS}
    counts = [s.session_count for s in scored]
    first = summary["sessions"] - sessions_in_bag + 1
    assert counts == list(range(first, summary["sessions"] + 1)), f"session_count per ScoredMap: {counts}"
    for i, (s, p, m) in enumerate(zip(scored, pruned, markers)):
        stamp = (s.header.stamp.sec, s.header.stamp.nanosec)
        assert (p.header.stamp.sec, p.header.stamp.nanosec) == stamp, f"session end {i}: pruned_map stamp"
        for mk in m.markers:
            assert (mk.header.stamp.sec, mk.header.stamp.nanosec) == stamp, f"session end {i}: marker stamp"
            assert mk.header.frame_id == s.header.frame_id, f"session end {i}: marker frame"
        assert p.header.frame_id == s.header.frame_id
        log = logs["/map_scorer/scored_map"][i]
        assert log == stamp[0] * 10**9 + stamp[1] or stamp == (0, 0), f"session end {i}: log_time {log} != stamp"
        assert logs["/map_scorer/pruned_map"][i] == log and logs["/map_scorer/markers"][i] == log
    assert all(a < b for a, b in zip(logs["/map_scorer/scored_map"], logs["/map_scorer/scored_map"][1:]))


def test_every_pruned_map_is_its_scored_maps_kept_landmarks(bag):
    for i, (s, p) in enumerate(zip(of_topic(bag, "/map_scorer/scored_map"), of_topic(bag, "/map_scorer/pruned_map"))):
        kept = [(l.id, l.landmark_class, l.position.x, l.position.y, l.position.z) for l in s.landmarks if l.kept]
        got = [(l.id, l.landmark_class, l.position.x, l.position.y, l.position.z) for l in p.landmarks]
        assert got == kept, f"session end {i}: pruned_map ({len(got)}) != kept landmarks of the ScoredMap ({len(kept)})"


def check_markers(ts, s, m, what: str):
    Marker = ts.types["visualization_msgs/msg/Marker"]
    spheres = [mk for mk in m.markers if mk.type == Marker.SPHERE_LIST and mk.action == Marker.ADD]
    # Kept markers: green (by score or the cap), blue (coverage), amber (operator), each in a
    # "kept*" namespace; discarded ones red in "discarded_*", those judged vanished purple in
    # "vanished_*" (more blue than green: neither green nor red).
    green = Counter()
    red = Counter()
    purple = Counter()
    for mk in spheres:
        c = mk.color
        assert c.a > 0, f"{what}: marker {mk.ns}/{mk.id} is transparent"
        if mk.ns.startswith("kept"):
            assert not (c.r > c.g and c.r > c.b), f"{what}: kept marker {mk.ns}/{mk.id} is red: {c}"
            bucket = green
        elif mk.ns.startswith("discarded"):
            assert c.r > c.g and c.r > c.b, f"{what}: discarded marker {mk.ns}/{mk.id} is not red: {c}"
            bucket = red
        elif mk.ns.startswith("vanished"):
            assert c.b > c.g and c.b > c.r, f"{what}: vanished marker {mk.ns}/{mk.id} is not purple: {c}"
            bucket = purple
        else:
            raise AssertionError(f"{what}: marker {mk.ns}/{mk.id} is in neither a kept nor a discarded namespace")
        assert mk.scale.x > 0 and mk.scale.y > 0 and mk.scale.z > 0, f"{what}: {mk.ns}/{mk.id} scale"
        for pt in mk.points:
            bucket[(pt.x, pt.y, pt.z)] += 1
    vanished_code = next(k for k, v in DECISION_NAMES.items() if v == "dropped_vanished")
    at = lambda l: (l.position.x, l.position.y, l.position.z)  # noqa: E731
    kept = Counter(at(l) for l in s.landmarks if l.kept)
    vanished = Counter(at(l) for l in s.landmarks if l.decision == vanished_code)
    dropped = Counter(at(l) for l in s.landmarks if not l.kept and l.decision != vanished_code)
    assert green == kept, f"{what}: green points {sum(green.values())} != kept landmarks {sum(kept.values())}"
    assert red == dropped, f"{what}: red points {sum(red.values())} != discarded landmarks {sum(dropped.values())}"
    assert purple == vanished, f"{what}: purple points {sum(purple.values())} != vanished {sum(vanished.values())}"
    ids = [(mk.ns, mk.id) for mk in m.markers if mk.action == Marker.ADD]
    assert len(ids) == len(set(ids)), f"{what}: duplicate marker ns/id"
    if m.markers and m.markers[0].action != Marker.DELETEALL:
        pytest.fail(f"{what}: the first marker is not DELETEALL (an earlier array's markers would stay)")
    texts = [mk for mk in m.markers if mk.type == Marker.TEXT_VIEW_FACING]
    if texts:
        assert len(texts) == len(s.landmarks), f"{what}: {len(texts)} labels for {len(s.landmarks)} landmarks"
        for mk, l in zip(texts, s.landmarks):
            assert mk.text.split()[0] == str(l.id), f"{what}: label {mk.text!r} for landmark {l.id}"


def test_markers_green_kept_red_discarded_at_every_session_end(bag, ts):
    for i, (s, m) in enumerate(zip(of_topic(bag, "/map_scorer/scored_map"), of_topic(bag, "/map_scorer/markers"))):
        check_markers(ts, s, m, f"session end {i}")


# --------------------------------------------------------------------------- the tables


def test_last_scored_map_equals_scored_map_csv(bag, scored_csv):
    last = last_of(bag, "/map_scorer/scored_map")
    assert len(last.landmarks) == len(scored_csv), f"{len(last.landmarks)} landmarks in the bag, {len(scored_csv)} CSV rows"
    problems = []
    for i, (l, row) in enumerate(zip(last.landmarks, scored_csv)):
        def bad(field, want, got):
            problems.append(f"row {i} id {row['id']}: {field}: csv {want!r}, bag {got!r}")

        if int(row["id"]) != l.id:
            bad("id", row["id"], l.id)
            continue
        if row["class"] != CLASS_NAMES.get(l.landmark_class):
            bad("class", row["class"], l.landmark_class)
        for f, got in (("x", l.position.x), ("y", l.position.y)):
            if not same_float(float(row[f]), got):
                bad(f, row[f], got)
        for f in FLOAT_FIELDS:
            if not same_float(float(row[f]), getattr(l, f)):
                bad(f, row[f], getattr(l, f))
        for f in INT_FIELDS:
            if int(row[f]) != getattr(l, f):
                bad(f, row[f], getattr(l, f))
        if parse_bool(row["kept"]) != l.kept:
            bad("kept", row["kept"], l.kept)
        if row["decision"] != DECISION_NAMES.get(l.decision):
            bad("decision", row["decision"], l.decision)
        if parse_bool(row["kept"]) != row["decision"].startswith("kept_"):
            bad("kept vs decision", row["kept"], row["decision"])
        want_crx = l.concentration_ratio * l.detections
        got_crx = float(row["cr_x_detections"])
        if not (same_float(got_crx, want_crx) or math.isclose(got_crx, want_crx, rel_tol=1e-12)):
            bad("cr_x_detections (= concentration_ratio x detections)", row["cr_x_detections"], want_crx)
    assert not problems, "\n".join(problems[:30]) + (f"\n... {len(problems)} in all" if len(problems) > 30 else "")


def test_last_pruned_map_equals_pruned_map_csv_equals_kept_rows(bag, pruned_csv, scored_csv):
    last = last_of(bag, "/map_scorer/pruned_map")
    bag_ids = [l.id for l in last.landmarks]
    csv_ids = [int(r["id"]) for r in pruned_csv]
    kept_ids = [int(r["id"]) for r in scored_csv if parse_bool(r["kept"])]
    assert bag_ids == csv_ids, f"pruned_map ids: bag {len(bag_ids)}, pruned_map.csv {len(csv_ids)}"
    assert csv_ids == kept_ids, f"pruned_map.csv ids ({len(csv_ids)}) != scored_map.csv kept rows ({len(kept_ids)})"
    for l, r in zip(last.landmarks, pruned_csv):
        got = (l.position.x, l.position.y, l.position.z, CLASS_NAMES.get(l.landmark_class))
        want = (float(r["x"]), float(r["y"]), float(r["z"]), r["class"])
        assert got == want, f"pruned landmark {l.id}: bag {got}, pruned_map.csv {want}"


def test_last_candidate_map_equals_candidate_map_csv(bag, out):
    """~/candidate_map in the bag, as the node publishes it, holds candidate_map.csv's rows:
    the same ids in the same order, positions, classes and decisions, ids in [2^52, 2^53)."""
    last = last_of(bag, "/map_scorer/candidate_map")
    text = (out / "candidate_map.csv").read_text()
    header = text.splitlines()[0].split(",")
    assert header == SCORED_COLUMNS + ["detection_rate", "shadowed_by"], f"candidate_map.csv header: {header}"
    rows = list(csv.DictReader(io.StringIO(text)))
    assert [l.id for l in last.landmarks] == [int(r["id"]) for r in rows]
    for l, r in zip(last.landmarks, rows):
        assert (1 << 52) <= l.id < (1 << 53), l.id
        got = (l.position.x, l.position.y, CLASS_NAMES.get(l.landmark_class), DECISION_NAMES.get(l.decision))
        want = (float(r["x"]), float(r["y"]), r["class"], r["decision"])
        assert got == want, f"candidate {l.id}: bag {got}, candidate_map.csv {want}"
    scored = last_of(bag, "/map_scorer/scored_map")
    assert last.session_count == scored.session_count and list(last.coefficients) == list(scored.coefficients)


def test_summary_matches_the_tables_and_the_last_scored_map(bag, summary, scored_csv):
    last = last_of(bag, "/map_scorer/scored_map")
    for key in ("sessions", "landmarks", "kept", "threshold", "drops", "model", "messages"):
        assert key in summary, f"summary.json lacks {key!r}"
    assert summary["landmarks"] == len(scored_csv)
    assert summary["kept"] == sum(parse_bool(r["kept"]) for r in scored_csv)
    assert summary["sessions"] == last.session_count

    def as_json(v):
        return v if math.isfinite(v) else None

    assert as_json(last.threshold) == summary["threshold"], f"threshold: bag {last.threshold}, summary {summary['threshold']}"
    model = summary["model"]
    assert model is not None
    assert as_json(last.intercept) == model["intercept"]
    assert as_json(last.elastic_net_alpha) == model["alpha"]
    assert as_json(last.elastic_net_lambda) == model["lambda"]
    assert as_json(last.r_squared) == model["r_squared"]
    assert dict(zip(last.predictor_names, last.coefficients.tolist())) == model["coefficients"]
    if summary["threshold"] is not None:
        # The rule's own decisions follow the threshold; the rails (cap, coverage) may keep more.
        for r in scored_csv:
            score = float(r["score"])
            if r["decision"] in ("kept_score", "dropped_score") and math.isfinite(score):
                assert (r["decision"] == "kept_score") == (score > summary["threshold"]), (
                    f"landmark {r['id']}: score {score}, threshold {summary['threshold']}, {r['decision']}"
                )
    decisions = Counter(r["decision"] for r in scored_csv)
    assert {k: v for k, v in summary["decisions"].items() if v} == dict(decisions), summary["decisions"]
    msgs = summary["messages"]
    assert msgs["read"] == msgs["decoded"] + msgs["failed"] + msgs["ignored"], msgs


# --------------------------------------------------------------------------- the bag's files


def test_metadata_yaml_version_8_and_counts(metadata, bag, out):
    m = metadata
    assert m["version"] == 8
    assert m["storage_identifier"] == "mcap"
    files = m["relative_file_paths"]
    assert len(files) == 1 and files[0].endswith(".mcap") and (out / "bag" / files[0]).is_file(), files
    logs = [x[2] for x in bag["messages"]]
    counts = Counter(x[0] for x in bag["messages"])
    assert m["message_count"] == len(logs)
    if logs:
        assert m["starting_time"]["nanoseconds_since_epoch"] == min(logs)
        assert m["duration"]["nanoseconds"] == max(logs) - min(logs)
    twmc = m["topics_with_message_count"]
    assert isinstance(twmc, list), f"topics_with_message_count must be a list, got {twmc!r}"
    topics = {t["topic_metadata"]["name"]: t for t in twmc}
    assert set(topics) == set(TOPICS) or (not topics and not logs), sorted(topics)
    from ruamel.yaml import YAML

    for name, t in topics.items():
        md = t["topic_metadata"]
        assert md["type"] == TOPICS[name]
        assert md["serialization_format"] == "cdr"
        assert t["message_count"] == counts[name], f"{name}: metadata says {t['message_count']}, bag has {counts[name]}"
        assert isinstance(md["offered_qos_profiles"], str), "version 8 holds the QoS as a YAML string"
        (qos,) = YAML(typ="safe").load(md["offered_qos_profiles"])
        assert qos["durability"] == 1 and qos["reliability"] == 1, f"{name}: latched outputs, QoS {qos}"
        assert qos["history"] == 1 and qos["depth"] >= 1
    if m.get("files"):
        (f,) = m["files"]
        assert f["path"] == files[0] and f["message_count"] == len(logs)


def test_mcap_summary_statistics_and_chunk_indexes(out, metadata, bag):
    from mcap.reader import make_reader

    path = out / "bag" / metadata["relative_file_paths"][0]
    with path.open("rb") as fh:
        r = make_reader(fh, validate_crcs=True)
        assert r.get_header().profile == "ros2"
        s = r.get_summary()
        assert s is not None, "no summary section"
        st = s.statistics
        assert st is not None, "no Statistics record"
        assert st.message_count == len(bag["messages"])
        per_topic = {s.channels[c].topic: n for c, n in st.channel_message_counts.items()}
        assert {t: n for t, n in per_topic.items() if n} == dict(Counter(m[0] for m in bag["messages"]))
        logs = [m[2] for m in bag["messages"]]
        if not logs:
            return  # an empty bag: no chunk to index
        # One schema per type: ~/scored_map and ~/candidate_map share ScoredMap's.
        assert st.channel_count == len(TOPICS) and st.schema_count >= len(set(TOPICS.values()))
        assert (st.message_start_time, st.message_end_time) == (min(logs), max(logs))
        assert s.chunk_indexes, "no chunk indexes"
        assert st.chunk_count == len(s.chunk_indexes)
        assert {c.compression for c in s.chunk_indexes} == {"zstd"}, {c.compression for c in s.chunk_indexes}
        assert all(c.message_index_offsets for c in s.chunk_indexes), "chunks without message indexes"
        for ch in s.channels.values():
            assert ch.message_encoding == "cdr"
            assert ch.topic in TOPICS
            assert "offered_qos_profiles" in ch.metadata, f"{ch.topic}: channel metadata {ch.metadata}"
            sc = s.schemas[ch.schema_id]
            assert sc.name == TOPICS[ch.topic] and sc.encoding == "ros2msg", (sc.name, sc.encoding)
        n = sum(1 for _ in r.iter_messages())  # CRCs validated
        assert n == st.message_count


# --------------------------------------------------------------------------- against the scenario

@pytest.fixture(scope="module")
def fixtures_json(request) -> Path:
    if FIXTURES:
        return Path(FIXTURES)
    if OUT:
        pytest.skip("MAP_SCORER_FIXTURES is not set (bags/expected.json of make_bags.py)")
    return request.getfixturevalue("generated")[1]


@pytest.fixture(scope="module")
def expected(fixtures_json):
    return json.loads(fixtures_json.read_text())


@pytest.fixture(scope="module")
def scenario_replay(expected, summary):
    """Only for a fresh replay of drive0, drive1 and drive2 (the reference bags)."""
    files = [Path(f["path"]) for f in summary.get("files", [])]
    names = sorted(f.parent.name for f in files)
    if names != ["drive0", "drive1", "drive2"] or summary.get("sessions_already_known", 0) or summary["sessions"] != 3:
        pytest.skip(f"not a fresh replay of drive0..drive2 (files {names}, sessions {summary['sessions']})")
    return expected["scenario"]


def test_scenario_messages(scenario_replay, summary, expected):
    ref = [f for f in expected["fixtures"] if f["variant"] == "reference"]
    per = Counter()
    for f in ref:
        per.update(f["messages_per_topic"])
    m = summary["messages"]
    assert m["read"] == sum(per.values())
    assert m["decoded"] == per["/map/landmarks"] + per["/localisation/pose"] + per["/localisation/matched_landmarks"]
    assert m["ignored"] == per["/odom"]
    assert m["failed"] == 0
    assert all(v == 0 for v in summary["drops"].values()), summary["drops"]


def test_scenario_landmarks(scenario_replay, scored_csv, fixtures_json):
    sc = scenario_replay
    prior = {}
    with (fixtures_json.parent / "prior_map.csv").open() as f:
        for r in csv.DictReader(f):
            prior[int(r["id"])] = r
    ids = [int(r["id"]) for r in scored_csv]
    assert sorted(ids) == sc["landmark_ids"] and len(set(ids)) == len(ids)
    transient = set(sc["transient_ids"])
    det = Counter()
    for d in sc["drives"]:
        det.update({int(k): v for k, v in d["detections_per_landmark"].items()})
    problems = []
    for r in scored_csv:
        i = int(r["id"])
        p = prior[i]
        if (float(r["x"]), float(r["y"]), r["class"]) != (float(p["x"]), float(p["y"]), p["class"]):
            problems.append(f"{i}: position/class {r['x']},{r['y']},{r['class']} != prior {p['x']},{p['y']},{p['class']}")
        if int(r["detections"]) != det[i]:
            problems.append(f"{i}: detections {r['detections']}, matches in the bags {det[i]}")
        want_obs = 1 if i in transient else 3
        if int(r["sessions_observed"]) != want_obs:
            problems.append(f"{i}: sessions_observed {r['sessions_observed']}, expected {want_obs}")
        if int(r["sessions_exposed"]) != 3:
            problems.append(f"{i}: sessions_exposed {r['sessions_exposed']}, expected 3 (every drive passes it)")
        ep = float(r["empirical_probability"])
        if not math.isclose(ep, want_obs / 3, rel_tol=1e-12):
            problems.append(f"{i}: empirical_probability {ep}, expected {want_obs}/3")
    assert not problems, "\n".join(problems[:30]) + (f"\n... {len(problems)} in all" if len(problems) > 30 else "")


def test_scenario_session_end_stamps(scenario_replay, bag):
    scored = of_topic(bag, "/map_scorer/scored_map")
    got = [s.header.stamp.sec * 10**9 + s.header.stamp.nanosec for s in scored]
    hz = scenario_replay["pose_hz"]
    want = [d["start_ns"] + (d["poses"] - 1) * (10**9 // hz) for d in scenario_replay["drives"]]
    # header time: the last pose's stamp; --time log: its log time (stamp + 0.5..3 ms)
    ok = all(w == g or w + 500_000 <= g <= w + 3_000_000 for g, w in zip(got, want)) and len(got) == len(want)
    assert ok, f"ScoredMap stamps {got}, last pose stamps {want}"
    assert all(s.header.frame_id == "map" for s in scored)
