#!/usr/bin/env python3
"""Convert a UTIAS MRCLAM dataset into rosbag2 (MCAP) bags that map_scorer reads.

    .cache/venv/tools/bin/python scripts/mrclam_to_bags.py DATASET_DIR OUT_DIR [--robots 1,2,3,4,5]
                                                           [--no-clip] [--name-prefix P]
                                                           [--map-from DIR] [--poses-from-landmarks]

DATASET_DIR is one MRCLAM_DatasetN directory (Barcodes.dat, Landmark_Groundtruth.dat and per
robot RobotN_Groundtruth.dat, RobotN_Measurement.dat, RobotN_Odometry.dat or .dat.gz; see
K. Y. K. Leung et al., "The UTIAS Multi-Robot Cooperative Localization and Mapping Dataset",
IJRR 30(8), 2011). OUT_DIR gets one bag directory per robot run, named
`<DATASET_DIR name>_RobotN/` (rosbag2 version 8, MCAP storage, by rosbags' Writer), the prior
map as `prior_map.csv` (id,x,y,z,class), `conversion.json` (what went where, counted, and the
camera's measured reach) and `camera.yaml`, a parameter file describing the camera as
map_scorer's sensor (`replay --params-file OUT_DIR/camera.yaml`): the robots' monocular
cameras see about +-32 degrees and up to about 7 m (99% of the landmark measurements of
Datasets 6-8), so the file gives a 64-degree, 8 m footprint at the robot's origin, where the
measurements' ranges and bearings are taken from.

Each bag holds, stamped with the dataset's own times (Unix seconds with millisecond digits,
converted to sec/nanosec exactly from the decimal text, never through a float):

- /map/landmarks (map_scorer_msgs/msg/LandmarkMap, once, transient_local, frame `map`): the
  landmarks of Landmark_Groundtruth.dat (subjects 6-20), id = subject number, class pole,
  z = 0. Replay takes the state's landmarks from it, so a bag needs no prior_map_file.
- /localisation/pose (geometry_msgs/msg/PoseWithCovarianceStamped, frame `map`): the pose
  replay scores with. MRCLAM has no localiser, so this is the Vicon ground truth (100 Hz),
  with a nominal 1 cm / 0.5 deg diagonal covariance.
- /ground_truth/pose (geometry_msgs/msg/PoseStamped, frame `map`): the same Vicon poses.
- /odom (nav_msgs/msg/Odometry, frame `odom`, child `base_link`): twist.linear.x = the
  forward velocity, twist.angular.z = the angular velocity of RobotN_Odometry (commanded
  velocities, ~67 Hz); pose = their dead reckoning from the origin of `odom`.
- per measurement time (all rows of RobotN_Measurement.dat with the same time: a "scan"),
  stamped with that time, three messages:
  /localisation/matched_landmarks (map_scorer_msgs/msg/MatchedLandmarks, frame `camera`, the
  sensor frame, `--camera-frame`; the camera at the robot origin):
  the rows whose barcode is a landmark's (Barcodes.dat, subjects 6-20), matched to that
  subject number, observed = (r cos b, r sin b, 0), the sensor at the robot origin; this
  is the association a localiser reading barcodes would make (it may be empty);
  /perception/detections (map_scorer_msgs/msg/Detections, frame `camera`): every row of
  the scan, landmark, robot (subjects 1-5) and unlisted (misread) barcodes alike, with class
  CLASS_POLE: the landmarks are barcoded tubes and the robots carry the same tubes, so a
  detector sees a pole in both cases; the barcode is the only thing that tells them apart,
  and Detections do not carry it. (Against a map of poles CLASS_UNKNOWN would associate
  identically: unknown agrees with every class.);
  /ground_truth/detections (map_scorer_msgs/msg/DetectionSources): per detection in the same
  order, the landmark's subject number, -1 for robots' and misread barcodes.

Clipping: by default every stream is cut to the span of the robot's ground truth (the first
to the last Vicon pose). Outside it there is no pose for replay (scans would be dropped as
without pose) and no truth for eval, whose filter would dead-reckon, unchecked, on the
commanded velocities (Robot 1 of Dataset 6 has 130 s of odometry after Vicon lost it).
`--no-clip` keeps everything. A robot without a ground-truth file (Dataset 8) gets no pose
topics and is not clipped.

A changed map (Dataset 8): `--map-from MRCLAM_Dataset6` writes that dataset's landmarks as
the bags' prior map (and prior_map.csv), the map a localiser built before the change runs on;
`--poses-from-landmarks` gives a robot without Vicon (Dataset 8 has neither ground truth nor
odometry) a pose at each scan that saw two or more landmarks of DATASET_DIR's own
Landmark_Groundtruth.dat by barcode: the rigid fit (2-D Kabsch) of the measured points to
the landmarks' surveyed places, kept when its RMS residual is under 0.3 m, with a nominal
0.1 m / 2 degree covariance. That stands in for a localiser that knows where it is; the
scans' raw detections are then associated with the old map by position
(`association_source: detections`), never by barcode.

Needs rosbags and numpy (the project's tools venv: `scripts/python-env.sh tools`); the
map_scorer_msgs types come from msg/ through tests/python/types_def.py.
"""

from __future__ import annotations

import argparse
import gzip
import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests" / "python"))
import types_def  # noqa: E402

NS = 1_000_000_000
MAP_FRAME = "map"            # map_scorer's default map_frame
BASE_FRAME = "base_link"
CAMERA_FRAME = "camera"       # the scans' frame: the camera, at the robot origin
ODOM_FRAME = "odom"
# The camera's footprint in camera.yaml: 99% of the landmark measurements of Datasets 6-8
# lie within 7.0 m and 32.4 degrees of the optical axis (conversion.json measures it per run).
CAMERA_FOV_DEG = 64.0
CAMERA_RANGE_M = 8.0
CLASS_POLE = 1
ROBOT_SUBJECTS = range(1, 6)
LANDMARK_SUBJECTS = range(6, 21)

TOPIC_MAP = "/map/landmarks"
TOPIC_POSE = "/localisation/pose"
TOPIC_MATCHES = "/localisation/matched_landmarks"
TOPIC_DETECTIONS = "/perception/detections"
TOPIC_SOURCES = "/ground_truth/detections"
TOPIC_ODOM = "/odom"
TOPIC_TRUTH = "/ground_truth/pose"

T_MAP = "map_scorer_msgs/msg/LandmarkMap"
T_POSE = "geometry_msgs/msg/PoseWithCovarianceStamped"
T_MATCHES = "map_scorer_msgs/msg/MatchedLandmarks"
T_DETECTIONS = "map_scorer_msgs/msg/Detections"
T_SOURCES = "map_scorer_msgs/msg/DetectionSources"
T_ODOM = "nav_msgs/msg/Odometry"
T_TRUTH = "geometry_msgs/msg/PoseStamped"

TOPICS = [  # (topic, type): channel order; also the order of messages with one stamp
    (TOPIC_MAP, T_MAP),
    (TOPIC_TRUTH, T_TRUTH),
    (TOPIC_POSE, T_POSE),
    (TOPIC_ODOM, T_ODOM),
    (TOPIC_MATCHES, T_MATCHES),
    (TOPIC_DETECTIONS, T_DETECTIONS),
    (TOPIC_SOURCES, T_SOURCES),
]

POSE_SD_M = 0.01
POSE_SD_YAW = math.radians(0.5)
# --poses-from-landmarks: the fit's nominal uncertainty and the residual it must meet.
FIT_SD_M = 0.1
FIT_SD_YAW = math.radians(2.0)
FIT_MAX_RMS_M = 0.3


def fit_pose(points, places):
    """The planar pose (x, y, yaw) that carries the robot-frame `points` onto the map-frame
    `places` (2-D Kabsch, >= 2 pairs), and the RMS residual."""
    n = len(points)
    px, py = sum(p[0] for p in points) / n, sum(p[1] for p in points) / n
    qx, qy = sum(q[0] for q in places) / n, sum(q[1] for q in places) / n
    dot = cross = 0.0
    for (ax, ay), (bx, by) in zip(points, places):
        ax, ay, bx, by = ax - px, ay - py, bx - qx, by - qy
        dot += ax * bx + ay * by
        cross += ax * by - ay * bx
    yaw = math.atan2(cross, dot)
    c, s_ = math.cos(yaw), math.sin(yaw)
    x, y = qx - (c * px - s_ * py), qy - (s_ * px + c * py)
    rms = math.sqrt(sum((x + c * a - s_ * b - qa) ** 2 + (y + s_ * a + c * b - qb) ** 2
                        for (a, b), (qa, qb) in zip(points, places)) / n)
    return (x, y, yaw), rms


# --------------------------------------------------------------------------- reading


def stamp_ns(text: str) -> int:
    """Unix seconds as decimal text ('1248444189.599') to integer nanoseconds, exactly."""
    text = text.strip()
    neg = text.startswith("-")
    if neg or text.startswith("+"):
        text = text[1:]
    whole, _, frac = text.partition(".")
    if not whole.isdigit() or (frac and not frac.isdigit()) or len(frac) > 9:
        raise ValueError(f"not a time in seconds with at most 9 decimals: {text!r}")
    ns = int(whole) * NS + int((frac + "000000000")[:9])
    return -ns if neg else ns


def rows(path: Path) -> list[list[str]]:
    """The whitespace-separated fields of every non-comment line (CRLF and .gz alike)."""
    opener = gzip.open if path.suffix == ".gz" else open
    out = []
    with opener(path, "rt") as f:
        for line in f:
            line = line.strip()
            if line and not line.startswith("#"):
                out.append(line.split())
    return out


def find(dataset: Path, stem: str) -> Path | None:
    for name in (stem, stem + ".gz"):
        if (dataset / name).is_file():
            return dataset / name
    return None


@dataclass
class Dataset:
    name: str
    barcode_subject: dict[int, int]          # barcode -> subject
    landmarks: dict[int, tuple[float, float]]  # subject -> (x, y)


def read_dataset(dataset: Path) -> Dataset:
    barcode_subject = {}
    for r in rows(dataset / "Barcodes.dat"):
        subject, barcode = int(r[0]), int(r[1])
        barcode_subject[barcode] = subject
    landmarks = {}
    for r in rows(dataset / "Landmark_Groundtruth.dat"):
        subject = int(r[0])
        if subject not in LANDMARK_SUBJECTS:
            raise ValueError(f"Landmark_Groundtruth.dat: subject {subject} is not a landmark (6-20)")
        landmarks[subject] = (float(r[1]), float(r[2]))
    return Dataset(dataset.name, barcode_subject, landmarks)


@dataclass
class Robot:
    n: int
    truth: list[tuple[int, float, float, float]]      # (ns, x, y, theta)
    odometry: list[tuple[int, float, float]]         # (ns, v, w)
    measurements: list[tuple[int, int, float, float]]  # (ns, barcode, range, bearing)


def read_robot(dataset: Path, n: int) -> Robot | None:
    meas = find(dataset, f"Robot{n}_Measurement.dat")
    if meas is None:
        return None
    gt = find(dataset, f"Robot{n}_Groundtruth.dat")
    od = find(dataset, f"Robot{n}_Odometry.dat")
    truth = [(stamp_ns(r[0]), float(r[1]), float(r[2]), float(r[3])) for r in rows(gt)] if gt else []
    odometry = [(stamp_ns(r[0]), float(r[1]), float(r[2])) for r in rows(od)] if od else []
    measurements = [(stamp_ns(r[0]), int(r[1]), float(r[2]), float(r[3])) for r in rows(meas)]
    for series in (truth, odometry, measurements):
        series.sort(key=lambda x: x[0])   # stable: rows with one time keep the file's order
    return Robot(n, truth, odometry, measurements)


# --------------------------------------------------------------------------- messages


def header(ts, ns: int, frame: str):
    t = ts.types["builtin_interfaces/msg/Time"](sec=ns // NS, nanosec=ns % NS)
    return ts.types["std_msgs/msg/Header"](stamp=t, frame_id=frame)


def point(ts, x, y, z=0.0):
    return ts.types["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=float(z))


def pose(ts, x, y, yaw):
    q = ts.types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))
    return ts.types["geometry_msgs/msg/Pose"](position=point(ts, x, y), orientation=q)


def landmark_map(ts, ds: Dataset, ns: int):
    L = ts.types["map_scorer_msgs/msg/Landmark"]
    return ts.types[T_MAP](
        header=header(ts, ns, MAP_FRAME),
        landmarks=[L(id=s, landmark_class=CLASS_POLE, position=point(ts, x, y))
                   for s, (x, y) in sorted(ds.landmarks.items())],
        part=0, parts=1,
    )


@dataclass
class Counts:
    poses: int = 0
    odometry: int = 0
    scans: int = 0
    measurements: int = 0
    landmark_measurements: int = 0
    robot_measurements: int = 0
    misread_measurements: int = 0
    scans_without_landmark: int = 0
    clipped: dict = field(default_factory=lambda: {"poses": 0, "odometry": 0, "measurements": 0})
    span_ns: list = field(default_factory=list)
    reach: list = field(default_factory=list)   # (range, |bearing|) of each landmark measurement


def robot_messages(ts, ds: Dataset, robot: Robot, clip: bool, camera_frame: str = CAMERA_FRAME,
                   map_ds: Dataset | None = None, poses_from_landmarks: bool = False):
    """[(ns, topic rank, topic, cdr)] of one robot run, in time order, and its counts. The
    bag's map is `map_ds`'s (default `ds`'s); see the module doc for the fitted poses."""
    import numpy as np

    c = Counts()
    rank = {t: i for i, (t, _) in enumerate(TOPICS)}
    if clip and robot.truth:
        lo, hi = robot.truth[0][0], robot.truth[-1][0]
        inside = lambda ns: lo <= ns <= hi  # noqa: E731
    else:
        inside = lambda ns: True  # noqa: E731
    odometry = [o for o in robot.odometry if inside(o[0])]
    measurements = [m for m in robot.measurements if inside(m[0])]
    c.clipped["odometry"] = len(robot.odometry) - len(odometry)
    c.clipped["measurements"] = len(robot.measurements) - len(measurements)
    stamps = [t[0] for t in robot.truth] + [o[0] for o in odometry] + [m[0] for m in measurements]
    if not stamps:
        raise ValueError(f"Robot{robot.n}: nothing to write")
    start = min(stamps)
    c.span_ns = [start, max(stamps)]
    out = []

    def add(ns, topic, msg, typ):
        out.append((ns, rank[topic], topic, ts.serialize_cdr(msg, typ)))

    add(start, TOPIC_MAP, landmark_map(ts, map_ds or ds, start), T_MAP)

    cov = np.zeros(36)
    cov[0] = cov[7] = POSE_SD_M ** 2
    cov[14] = cov[21] = cov[28] = 1e6      # z, roll, pitch: not estimated
    cov[35] = POSE_SD_YAW ** 2
    PWC = ts.types["geometry_msgs/msg/PoseWithCovariance"]
    for ns, x, y, th in robot.truth:
        add(ns, TOPIC_POSE, ts.types[T_POSE](header=header(ts, ns, MAP_FRAME),
                                             pose=PWC(pose=pose(ts, x, y, th), covariance=cov)), T_POSE)
        add(ns, TOPIC_TRUTH, ts.types[T_TRUTH](header=header(ts, ns, MAP_FRAME), pose=pose(ts, x, y, th)), T_TRUTH)
        c.poses += 1

    TWC = ts.types["geometry_msgs/msg/TwistWithCovariance"]
    V3 = ts.types["geometry_msgs/msg/Vector3"]
    zero = np.zeros(36)
    ox = oy = oyaw = 0.0
    prev = None
    for ns, v, w in odometry:
        if prev is not None:       # dead reckoning, the previous command held
            dt = (ns - prev[0]) / NS
            ox += prev[1] * dt * math.cos(oyaw)
            oy += prev[1] * dt * math.sin(oyaw)
            oyaw = math.remainder(oyaw + prev[2] * dt, 2 * math.pi)
        prev = (ns, v, w)
        msg = ts.types[T_ODOM](
            header=header(ts, ns, ODOM_FRAME),
            child_frame_id=BASE_FRAME,
            pose=PWC(pose=pose(ts, ox, oy, oyaw), covariance=zero),
            twist=TWC(twist=ts.types["geometry_msgs/msg/Twist"](linear=V3(x=v, y=0.0, z=0.0),
                                                                angular=V3(x=0.0, y=0.0, z=w)),
                      covariance=zero),
        )
        add(ns, TOPIC_ODOM, msg, T_ODOM)
        c.odometry += 1

    fit_cov = np.zeros(36)
    fit_cov[0] = fit_cov[7] = FIT_SD_M ** 2
    fit_cov[14] = fit_cov[21] = fit_cov[28] = 1e6
    fit_cov[35] = FIT_SD_YAW ** 2
    ML = ts.types["map_scorer_msgs/msg/MatchedLandmark"]
    D = ts.types["map_scorer_msgs/msg/Detection"]
    i = 0
    while i < len(measurements):
        ns = measurements[i][0]
        j = i
        while j < len(measurements) and measurements[j][0] == ns:
            j += 1
        scan = measurements[i:j]
        i = j
        matches, detections, sources = [], [], []
        if poses_from_landmarks and not robot.truth:
            seen = {}
            for _, barcode, r, b in scan:
                subject = ds.barcode_subject.get(barcode)
                if subject in ds.landmarks:
                    seen.setdefault(subject, (r * math.cos(b), r * math.sin(b)))
            if len(seen) >= 2:
                fitted, rms = fit_pose(list(seen.values()), [ds.landmarks[k] for k in seen])
                if rms < FIT_MAX_RMS_M:
                    add(ns, TOPIC_POSE, ts.types[T_POSE](
                        header=header(ts, ns, MAP_FRAME),
                        pose=PWC(pose=pose(ts, *fitted), covariance=fit_cov)), T_POSE)
                    c.poses += 1
        for _, barcode, r, b in scan:
            p = point(ts, r * math.cos(b), r * math.sin(b))
            subject = ds.barcode_subject.get(barcode)
            detections.append(D(landmark_class=CLASS_POLE, position=p))
            if subject in ds.landmarks:
                c.reach.append((r, abs(b)))
                matches.append(ML(landmark_id=subject, observed=p))
                sources.append(subject)
                c.landmark_measurements += 1
            else:
                sources.append(-1)
                if subject in ROBOT_SUBJECTS:
                    c.robot_measurements += 1
                else:
                    c.misread_measurements += 1
        add(ns, TOPIC_MATCHES, ts.types[T_MATCHES](header=header(ts, ns, camera_frame), matches=matches), T_MATCHES)
        add(ns, TOPIC_DETECTIONS, ts.types[T_DETECTIONS](header=header(ts, ns, camera_frame), detections=detections),
            T_DETECTIONS)
        add(ns, TOPIC_SOURCES, ts.types[T_SOURCES](header=header(ts, ns, camera_frame),
                                                   source_ids=np.array(sources, dtype=np.int64)), T_SOURCES)
        c.scans += 1
        c.measurements += len(scan)
        c.scans_without_landmark += not matches
    out.sort(key=lambda m: (m[0], m[1]))
    return out, c


# --------------------------------------------------------------------------- writing


def qos_profiles():
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    inf = QosTime(9223372036, 854775807)

    def q(depth, rel, dur):
        return [Qos(QosHistory.KEEP_LAST, depth, rel, dur, inf, inf, QosLiveliness.AUTOMATIC, inf, False)]

    volatile = q(10, QosReliability.RELIABLE, QosDurability.VOLATILE)
    return {topic: volatile for topic, _ in TOPICS} | {
        TOPIC_MAP: q(1, QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL),
    }


def write_bag(ts, path: Path, messages) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer

    qos = qos_profiles()
    present = {m[2] for m in messages}
    with Writer(path, version=8, storage_plugin=StoragePlugin.MCAP) as w:
        conns = {topic: w.add_connection(topic, typ, typestore=ts, offered_qos_profiles=qos[topic])
                 for topic, typ in TOPICS if topic in present}
        for ns, _, topic, data in messages:
            w.write(conns[topic], ns, data)


def quantile(values: list[float], q: float) -> float | None:
    """The q-quantile of the values (the nearest rank), None if there are none."""
    if not values:
        return None
    s = sorted(values)
    return s[min(len(s) - 1, max(0, math.ceil(q * len(s)) - 1))]


def camera_yaml(frame: str) -> str:
    """The parameter file that describes the robots' camera as map_scorer's one sensor."""
    return (
        "# The MRCLAM robots' camera as map_scorer's sensor (written by scripts/mrclam_to_bags.py):\n"
        f"# 99% of the landmark measurements lie within 7.0 m and 32.4 deg of its axis.\n"
        "map_scorer:\n  ros__parameters:\n"
        "    sensors: [camera]\n"
        "    camera:\n"
        f"      frame_id: {frame}\n"
        f"      range_m: {CAMERA_RANGE_M!r}\n"
        f"      fov_deg: {CAMERA_FOV_DEG!r}\n"
        "      mount: [0.0, 0.0, 0.0]\n"
    )


def convert(dataset: Path, out: Path, robots: list[int], clip: bool = True, prefix: str | None = None,
            quiet: bool = False, camera_frame: str = CAMERA_FRAME, map_from: Path | None = None,
            poses_from_landmarks: bool = False) -> dict:
    ts = types_def.typestore()
    ds = read_dataset(dataset)
    map_ds = read_dataset(map_from) if map_from is not None else ds
    prefix = prefix if prefix is not None else ds.name
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "prior_map.csv", "w") as f:
        f.write("id,x,y,z,class\n")
        for s, (x, y) in sorted(map_ds.landmarks.items()):
            f.write(f"{s},{x!r},{y!r},0.0,pole\n")
    report = {
        "dataset": str(dataset), "clip_to_ground_truth": clip, "landmarks": len(ds.landmarks),
        "map_from": str(map_from) if map_from is not None else None,
        "poses_from_landmarks": poses_from_landmarks,
        "landmark_barcodes": {s: b for b, s in sorted(ds.barcode_subject.items()) if s in ds.landmarks},
        "robot_barcodes": {s: b for b, s in sorted(ds.barcode_subject.items()) if s in ROBOT_SUBJECTS},
        "bags": {},
    }
    reach: list[tuple[float, float]] = []
    for n in robots:
        robot = read_robot(dataset, n)
        if robot is None:
            if not quiet:
                print(f"Robot{n}: no Robot{n}_Measurement.dat: skipped", file=sys.stderr)
            continue
        messages, c = robot_messages(ts, ds, robot, clip, camera_frame, map_ds, poses_from_landmarks)
        name = f"{prefix}_Robot{n}"
        bag = out / name
        if bag.exists():
            raise SystemExit(f"{bag} exists: remove it or choose another OUT_DIR")
        write_bag(ts, bag, messages)
        misses = [k for k, v in (("ground truth", robot.truth), ("odometry", robot.odometry)) if not v]
        report["bags"][name] = {
            "poses": c.poses, "odometry": c.odometry, "scans": c.scans, "measurements": c.measurements,
            "landmark_measurements": c.landmark_measurements, "robot_measurements": c.robot_measurements,
            "misread_measurements": c.misread_measurements,
            "scans_without_landmark": c.scans_without_landmark, "clipped": c.clipped,
            "start_ns": c.span_ns[0], "end_ns": c.span_ns[1], "missing": misses,
        }
        reach.extend(c.reach)
        if not quiet:
            print(f"{bag}: {c.poses} poses, {c.odometry} odometry, {c.scans} scans of {c.measurements} "
                  f"measurements ({c.landmark_measurements} landmark, {c.robot_measurements} robot, "
                  f"{c.misread_measurements} misread barcodes); clipped {c.clipped}"
                  + (f"; no {', no '.join(misses)}" if misses else ""), file=sys.stderr)
    tot = lambda k: sum(b[k] for b in report["bags"].values())  # noqa: E731
    report["totals"] = {k: tot(k) for k in ("poses", "odometry", "scans", "measurements", "landmark_measurements",
                                             "robot_measurements", "misread_measurements")}
    report["camera"] = {
        "frame_id": camera_frame, "range_m": CAMERA_RANGE_M, "fov_deg": CAMERA_FOV_DEG,
        "measured_range_p99_m": quantile([r for r, _ in reach], 0.99),
        "measured_bearing_p99_deg": (lambda b: None if b is None else math.degrees(b))(
            quantile([b for _, b in reach], 0.99)),
    }
    (out / "conversion.json").write_text(json.dumps(report, indent=2) + "\n")
    (out / "camera.yaml").write_text(camera_yaml(camera_frame))
    return report


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog="See the module docstring (head of this file) for the topics written.")
    ap.add_argument("dataset", type=Path, help="an MRCLAM_DatasetN directory")
    ap.add_argument("out", type=Path, help="output directory: one bag per robot, prior_map.csv, conversion.json")
    ap.add_argument("--robots", default="1,2,3,4,5", help="robot numbers to convert (default 1,2,3,4,5)")
    ap.add_argument("--no-clip", action="store_true", help="keep data outside the ground truth's time span")
    ap.add_argument("--name-prefix", default=None, help="bag names are PREFIX_RobotN (default: the dataset dir's name)")
    ap.add_argument("--camera-frame", default=CAMERA_FRAME,
                    help=f"header.frame_id of the scans and detections, the camera's (default {CAMERA_FRAME})")
    ap.add_argument("--map-from", type=Path, default=None,
                    help="write this MRCLAM_DatasetN's landmarks as the bags' prior map (a map from before a change)")
    ap.add_argument("--poses-from-landmarks", action="store_true",
                    help="robots without ground truth: a pose per scan fitted to the dataset's own landmarks")
    ap.add_argument("--quiet", action="store_true")
    a = ap.parse_args(argv)
    robots = [int(x) for x in a.robots.split(",") if x.strip()]
    report = convert(a.dataset, a.out, robots, clip=not a.no_clip, prefix=a.name_prefix, quiet=a.quiet,
                     camera_frame=a.camera_frame, map_from=a.map_from,
                     poses_from_landmarks=a.poses_from_landmarks)
    if not report["bags"]:
        print("no robot converted", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
