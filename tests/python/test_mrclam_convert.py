"""scripts/mrclam_to_bags.py on a tiny synthetic dataset in MRCLAM's format (written here).

    .cache/venv/tools/bin/python -m pytest -q tests/python/test_mrclam_convert.py

The files imitate the originals (a '#' header, tab-separated columns with padding, CRLF line
endings, gzipped odometry); the bag is read back with rosbags' AnyReader: topics and types,
message counts, exact stamps, a matched landmark id, -1 as the source of a robot's and a
misread barcode, the clipping to the ground truth's span, and prior_map.csv.
"""

from __future__ import annotations

import gzip
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
SCRIPT = REPO / "scripts" / "mrclam_to_bags.py"
sys.path.insert(0, str(HERE))
import types_def  # noqa: E402

HEAD = "# UTIAS Multi-Robot Cooperative Localization and Mapping Dataset\r\n# synthetic test file\r\n"

BARCODES = [(1, 5), (2, 14), (3, 41), (4, 32), (5, 23), (6, 63), (7, 81), (8, 7)]
LANDMARKS = [(6, 1.0, 2.0), (7, -1.5, 0.5), (8, 3.25, -4.0)]
TRUTH = [  # time text, x, y, theta
    ("1248444175.103", 0.0, 0.0, 0.0),
    ("1248444175.203", 0.01, 0.0, 0.01),
    ("1248444175.303", 0.02, 0.0, 0.02),
    ("1248444175.403", 0.03, 0.0, 0.03),
    ("1248444175.503", 0.04, 0.0, 0.04),
]
ODOMETRY = [  # the first and the last lie outside the truth's span: clipped
    ("1248444175.050", 0.1, 0.0),
    ("1248444175.110", 0.1, 0.1),
    ("1248444175.260", 0.1, 0.1),
    ("1248444175.410", 0.1, 0.1),
    ("1248444175.600", 0.1, 0.1),
]
MEASUREMENTS = [  # time, barcode, range, bearing
    ("1248444175.204", 63, 2.236, 1.107),   # landmark 6
    ("1248444175.204", 14, 3.0, -0.5),      # robot 2: clutter
    ("1248444175.204", 81, 1.58, 2.82),     # landmark 7
    ("1248444175.350", 50, 4.0, 0.25),      # misread barcode (not in Barcodes.dat)
    ("1248444175.451", 7, 5.0, -0.9),       # landmark 8
    ("1248444175.999", 63, 2.0, 1.0),       # after the last truth: clipped
]


def write_dataset(d: Path) -> None:
    d.mkdir()
    (d / "Barcodes.dat").write_bytes(
        (HEAD + "# Subject #    Barcode #\r\n" + "".join(f"  {s} \t  {b} \r\n" for s, b in BARCODES)).encode())
    (d / "Landmark_Groundtruth.dat").write_bytes(
        (HEAD + "# Subject #    x [m]    y [m]    x std-dev [m]    y std-dev [m] \r\n"
         + "".join(f"  {s} \t {x:.8f} \t {y:.8f} \t 0.00004570 \t 0.00027395 \r\n" for s, x, y in LANDMARKS)).encode())
    (d / "Robot1_Groundtruth.dat").write_bytes(
        (HEAD + "".join(f"{t} \t {x:.8f} \t {y:.8f} \t {th:.8f} \r\n" for t, x, y, th in TRUTH)).encode())
    (d / "Robot1_Measurement.dat").write_bytes(
        (HEAD + "".join(f"{t} \t  {b} \t  {r:.3f} \t {be:.3f} \r\n" for t, b, r, be in MEASUREMENTS)).encode())
    with gzip.open(d / "Robot1_Odometry.dat.gz", "wb") as f:
        f.write((HEAD + "".join(f"{t} \t  {v:.3f} \t {w:.3f} \r\n" for t, v, w in ODOMETRY)).encode())


def ns(text: str) -> int:
    whole, frac = text.split(".")
    return int(whole) * 1_000_000_000 + int(frac.ljust(9, "0"))


@pytest.fixture(scope="module")
def converted(tmp_path_factory):
    root = tmp_path_factory.mktemp("mrclam")
    write_dataset(root / "MRCLAM_DatasetT")
    out = root / "bags"
    r = subprocess.run([sys.executable, str(SCRIPT), str(root / "MRCLAM_DatasetT"), str(out), "--robots", "1,2"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "Robot2: no Robot2_Measurement.dat: skipped" in r.stderr
    return out


def read_bag(path: Path):
    from rosbags.highlevel import AnyReader

    ts = types_def.typestore()
    with AnyReader([path], default_typestore=ts) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        msgs = {}
        for conn, log, raw in reader.messages():
            msgs.setdefault(conn.topic, []).append((log, reader.deserialize(raw, conn.msgtype)))
    return types, msgs


def test_topics_types_and_counts(converted):
    bags = sorted(p.name for p in converted.iterdir() if p.is_dir())
    assert bags == ["MRCLAM_DatasetT_Robot1"]
    types, msgs = read_bag(converted / "MRCLAM_DatasetT_Robot1")
    assert types == {
        "/map/landmarks": "map_scorer_msgs/msg/LandmarkMap",
        "/localisation/pose": "geometry_msgs/msg/PoseWithCovarianceStamped",
        "/ground_truth/pose": "geometry_msgs/msg/PoseStamped",
        "/odom": "nav_msgs/msg/Odometry",
        "/localisation/matched_landmarks": "map_scorer_msgs/msg/MatchedLandmarks",
        "/perception/detections": "map_scorer_msgs/msg/Detections",
        "/ground_truth/detections": "map_scorer_msgs/msg/DetectionSources",
    }
    counts = {t: len(m) for t, m in msgs.items()}
    assert counts == {
        "/map/landmarks": 1,
        "/localisation/pose": 5,
        "/ground_truth/pose": 5,
        "/odom": 3,                       # two outside the truth's span
        "/localisation/matched_landmarks": 3,   # three measurement times inside the span
        "/perception/detections": 3,
        "/ground_truth/detections": 3,
    }


def test_scans_matches_and_sources(converted):
    _, msgs = read_bag(converted / "MRCLAM_DatasetT_Robot1")
    scans = msgs["/localisation/matched_landmarks"]
    dets = msgs["/perception/detections"]
    srcs = msgs["/ground_truth/detections"]
    # the first scan: landmark 6, robot 2, landmark 7 in the file's order
    first = scans[0][1]
    assert (first.header.stamp.sec, first.header.stamp.nanosec) == (1248444175, 204_000_000)
    assert first.header.frame_id == "camera"
    assert [m.landmark_id for m in first.matches] == [6, 7]
    m6 = first.matches[0].observed
    assert math.isclose(m6.x, 2.236 * math.cos(1.107)) and math.isclose(m6.y, 2.236 * math.sin(1.107))
    assert list(srcs[0][1].source_ids) == [6, -1, 7]
    d0 = dets[0][1]
    assert d0.header.frame_id == "camera" and len(d0.detections) == 3
    assert {d.landmark_class for d in d0.detections} == {1}       # CLASS_POLE
    robot = d0.detections[1].position
    assert math.isclose(robot.x, 3.0 * math.cos(-0.5)) and math.isclose(robot.y, 3.0 * math.sin(-0.5))
    # a misread barcode: a detection with source -1 and no match
    assert list(srcs[1][1].source_ids) == [-1] and scans[1][1].matches == []
    assert [m.landmark_id for m in scans[2][1].matches] == [8]
    # every scan's three messages share the stamp; log time = stamp
    for (lm, m), (ld, d), (ls, s) in zip(scans, dets, srcs):
        st = (m.header.stamp.sec, m.header.stamp.nanosec)
        assert st == (d.header.stamp.sec, d.header.stamp.nanosec) == (s.header.stamp.sec, s.header.stamp.nanosec)
        assert lm == ld == ls == st[0] * 1_000_000_000 + st[1]


def test_poses_odometry_and_map(converted):
    _, msgs = read_bag(converted / "MRCLAM_DatasetT_Robot1")
    poses = msgs["/localisation/pose"]
    truth = msgs["/ground_truth/pose"]
    for (t, x, y, th), (log, p), (_, g) in zip(TRUTH, poses, truth):
        assert log == ns(t)
        assert p.header.stamp.sec * 1_000_000_000 + p.header.stamp.nanosec == ns(t)
        assert p.header.frame_id == "map" and g.header.frame_id == "map"
        for q in (p.pose.pose, g.pose):
            assert math.isclose(q.position.x, x) and math.isclose(q.position.y, y)
            assert math.isclose(2 * math.atan2(q.orientation.z, q.orientation.w), th, abs_tol=1e-12)
    odom = msgs["/odom"]
    assert [o.header.stamp.nanosec for _, o in odom] == [110_000_000, 260_000_000, 410_000_000]
    assert all(o.child_frame_id == "base_link" for _, o in odom)
    assert [(o.twist.twist.linear.x, o.twist.twist.angular.z) for _, o in odom] == [(0.1, 0.1)] * 3
    (log, lmap), = msgs["/map/landmarks"]
    assert log == ns(TRUTH[0][0]) and lmap.header.frame_id == "map"
    got = [(lm.id, lm.landmark_class, lm.position.x, lm.position.y) for lm in lmap.landmarks]
    assert got == [(s, 1, x, y) for s, x, y in LANDMARKS]
    csv = (converted / "prior_map.csv").read_text().splitlines()
    assert csv[0] == "id,x,y,z,class"
    assert csv[1:] == [f"{s},{x!r},{y!r},0.0,pole" for s, x, y in LANDMARKS]


def test_stamps_are_exact():
    sys.path.insert(0, str(REPO / "scripts"))
    import mrclam_to_bags as m

    assert m.stamp_ns("1248444189.599") == 1248444189_599_000_000
    assert m.stamp_ns("1248444189.0000000011"[:-1]) == 1248444189_000_000_001
    assert m.stamp_ns("7") == 7_000_000_000
    with pytest.raises(ValueError):
        m.stamp_ns("1.2e9")


def test_the_camera_is_described_as_a_sensor(converted):
    lines = [ln for ln in (converted / "camera.yaml").read_text().splitlines() if not ln.startswith("#")]
    assert lines == [
        "map_scorer:", "  ros__parameters:", "    sensors: [camera]", "    camera:",
        "      frame_id: camera", "      range_m: 8.0", "      fov_deg: 64.0", "      mount: [0.0, 0.0, 0.0]",
    ]
    camera = json.loads((converted / "conversion.json").read_text())["camera"]
    # the fixture's landmark measurements: ranges 2.236 and 1.5 m (in the clipped span) and so on
    assert camera["frame_id"] == "camera" and camera["fov_deg"] == 64.0
    assert 0 < camera["measured_range_p99_m"] < 10 and 0 <= camera["measured_bearing_p99_deg"] <= 180


def test_a_changed_map_gets_the_old_map_and_poses_fitted_to_the_new_landmarks(tmp_path):
    """Dataset 8's case: no Vicon, no odometry, landmarks moved. --map-from writes the old
    dataset's landmarks as the bags' map; --poses-from-landmarks fits a pose to each scan
    that saw two or more of the dataset's own landmarks by barcode (exact measurements give
    the robot's pose back), and leaves the other scans without one."""
    old = tmp_path / "MRCLAM_DatasetOld"
    write_dataset(old)
    new = tmp_path / "MRCLAM_DatasetNew"
    new.mkdir()
    (new / "Barcodes.dat").write_bytes((old / "Barcodes.dat").read_bytes())
    moved = [(6, 1.5, 2.5), (7, -1.0, 0.0), (8, 3.25, -4.0)]
    (new / "Landmark_Groundtruth.dat").write_bytes(
        (HEAD + "# Subject #    x [m]    y [m]    x std-dev [m]    y std-dev [m] \r\n"
         + "".join(f"  {s} \t {x:.8f} \t {y:.8f} \t 0.0001 \t 0.0001 \r\n" for s, x, y in moved)).encode())
    # A robot at (0.5, -0.25) heading 0.3 rad sees landmarks 6 and 7 exactly, then 8 alone.
    rx, ry, rth = 0.5, -0.25, 0.3
    barcode = {6: 63, 7: 81, 8: 7}

    def seen(s, x, y):
        dx, dy = x - rx, y - ry
        return barcode[s], math.hypot(dx, dy), math.atan2(dy, dx) - rth

    rows = [("1248444175.204", *seen(6, 1.5, 2.5)), ("1248444175.204", *seen(7, -1.0, 0.0)),
            ("1248444175.451", *seen(8, 3.25, -4.0))]
    (new / "Robot1_Measurement.dat").write_bytes(
        (HEAD + "".join(f"{t} \t  {b} \t  {r:.9f} \t {be:.9f} \r\n" for t, b, r, be in rows)).encode())
    out = tmp_path / "bags"
    r = subprocess.run([sys.executable, str(SCRIPT), str(new), str(out), "--robots", "1", "--map-from", str(old),
                        "--poses-from-landmarks"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    types, msgs = read_bag(out / "MRCLAM_DatasetNew_Robot1")
    (_, prior), = msgs["/map/landmarks"]
    assert sorted((l.id, l.position.x, l.position.y) for l in prior.landmarks) == sorted(LANDMARKS)
    poses = msgs["/localisation/pose"]
    assert [log for log, _ in poses] == [ns("1248444175.204")]
    p = poses[0][1].pose
    yaw = 2 * math.atan2(p.pose.orientation.z, p.pose.orientation.w)
    assert abs(p.pose.position.x - rx) < 1e-6 and abs(p.pose.position.y - ry) < 1e-6 and abs(yaw - rth) < 1e-6
    assert p.covariance[0] == pytest.approx(0.1 ** 2) and p.covariance[35] == pytest.approx(math.radians(2) ** 2)
    assert "/ground_truth/pose" not in types and len(msgs["/perception/detections"]) == 2
    report = json.loads((out / "conversion.json").read_text())
    assert report["map_from"] == str(old) and report["poses_from_landmarks"] is True
    assert (out / "prior_map.csv").read_text().splitlines()[1].startswith("6,1.0,2.0,")
