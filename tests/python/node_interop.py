#!/usr/bin/env python3
"""The live node against real rclpy (Jazzy or Kilted, rmw_fastrtps_cpp): an end-to-end check.

Run it with a ROS venv's Python, inside a private network namespace holding only loopback:

    scripts/netns-run 'RMW_IMPLEMENTATION=rmw_fastrtps_cpp .cache/venv/kilted/bin/python \\
        tests/python/node_interop.py --bin target/debug/map_scorer --distro kilted --work /tmp/ni_kilted'

It refuses to run when /proc/net/dev shows an interface other than `lo` (DDS discovery is
multicast: it must not leave the machine). It starts `map_scorer` as a subprocess (fresh
state dir, its own ROS_DOMAIN_ID) and plays a localiser: a deterministic scenario of 120
landmarks along a winding road, a quarter of them transient (matched in drive 0 only), three
drives of 2000 poses (20 Hz stamp time) and 1000 scans (10 Hz), published reliable at a few
thousand messages per second, drive by drive, each ended with ~/end_session. Then it checks
the latched outputs (late joiner), prune_map in every mode with its decisions, operator pins
and the selection that sticks (across refits, session ends and a restart), ~/save_map (CSV,
GeoJSON), localiser_map_topic against a control node, parity with `map_scorer replay`
over rosbag2 bags holding the same messages (written with rosbags by the tools venv), abuse
(NaN poses, unknown ids, empty scans, a publisher replaced mid-drive, 100 concurrent
prune_map calls, /diagnostics drop counters), SIGINT during a drive and a restart on the same
state, and measures prune_map's round trip and the node's CPU share at 10 scans/s x 200
matches. Every check prints PASS/FAIL; the last line is `N passed, M failed` (exit 1 on any
failure).

With `--write-bags SCENARIO.json OUTDIR` (tools venv Python, no DDS) it only writes the
rosbag2 bags of a scenario file that a run dumped (used by the parity check).
"""

from __future__ import annotations

import argparse
import collections
import copy
import csv
import json
import math
import os
import random
import re
import shlex
import signal
import statistics
import subprocess
import sys
import threading
import time
import traceback
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]

NS = 1_000_000_000
T0 = 1_700_000_000 * NS + 250_000_000          # drive 0 starts here (stamp time)
DAY = 86_400 * NS
POSE_PERIOD = 50_000_000                       # 20 Hz
SCAN_PERIOD = 100_000_000                      # 10 Hz
SCAN_OFFSET = 13_000_000                       # scans are not aligned with poses
MATCH_RANGE = 25.0
SPEED = 10.0                                   # m/s
ROAD_AMP, ROAD_WAVE = 12.0, 160.0
CLASS_POLE, CLASS_CORNER = 1, 2
SEED = 20250612
UNKNOWN_ID = 999_999_999

TOPIC_POSE = "/localisation/pose"
TOPIC_MATCHES = "/localisation/matched_landmarks"
TOPIC_MAP = "/map/landmarks"
NODE = "map_scorer"
EXPECTED_TOPICS = {
    TOPIC_POSE: "geometry_msgs/msg/PoseWithCovarianceStamped",
    TOPIC_MATCHES: "map_scorer_msgs/msg/MatchedLandmarks",
    TOPIC_MAP: "map_scorer_msgs/msg/LandmarkMap",
    "/map_scorer/scored_map": "map_scorer_msgs/msg/ScoredMap",
    "/map_scorer/pruned_map": "map_scorer_msgs/msg/LandmarkMap",
    "/map_scorer/markers": "visualization_msgs/msg/MarkerArray",
    "/map_scorer/candidate_map": "map_scorer_msgs/msg/ScoredMap",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
}
NODE_SUBSCRIBES = [TOPIC_POSE, TOPIC_MATCHES, TOPIC_MAP]
NODE_LATCHED = ["/map_scorer/scored_map", "/map_scorer/pruned_map", "/map_scorer/markers",
                "/map_scorer/candidate_map"]
CANDIDATE_ID_BASE = 1 << 52                    # candidates' ids lie in [2^52, 2^53)
EXPECTED_SERVICES = {
    "/map_scorer/prune_map": "map_scorer_msgs/srv/PruneMap",
    "/map_scorer/end_session": "std_srvs/srv/Trigger",
    "/map_scorer/save_map": "map_scorer_msgs/srv/SaveMap",
}
END_RE = re.compile(r"\((\d+) poses, (\d+) matches used\); (\d+) sessions in all, (\d+) landmarks kept")
MAX_DROP_FRACTION = 0.5                        # the node's default (the suite never sets it)
LATE_POSE_WAIT_S = 1.0                         # the node's reorder horizon (default)
GOODBYE_S = 2.0                                # a node that exits cleanly leaves peers' graph this fast
RESTART_DELAY_S = 1.0                          # phase 8 starts the node again this long after it exited
RESTART_SPEED = 1.0                            # phase 8's drive runs in real time, as a localiser
RESTART_AFTER_SPEED = 1.0                      # and after the restarted node has matched
RESTART_AFTER_S = 5.0                          # for this long (wall)
ORIGIN_LAT, ORIGIN_LON = 48.137154, 11.576124  # the map frame's origin for the GeoJSON phase
WGS84_A, WGS84_E2 = 6_378_137.0, 6.69437999014e-3


# --------------------------------------------------------------------------- isolation


def interfaces() -> list[str]:
    """Network interfaces of this network namespace (/proc/net/dev is per namespace)."""
    names = []
    for line in Path("/proc/net/dev").read_text().splitlines()[2:]:
        if ":" in line:
            names.append(line.split(":", 1)[0].strip())
    return names


def refuse_unless_isolated() -> None:
    names = interfaces()
    others = [n for n in names if n != "lo"]
    if others:
        sys.stderr.write(
            "node_interop: REFUSING to run: this network namespace has interfaces other than lo "
            f"({', '.join(others)}; from /proc/net/dev). DDS discovery is multicast and must not "
            "leave the machine. Run inside a private namespace:\n"
            "    scripts/netns-run 'RMW_IMPLEMENTATION=rmw_fastrtps_cpp VENV/bin/python "
            "tests/python/node_interop.py ...'\n")
        sys.exit(2)


# --------------------------------------------------------------------------- scenario


def road(s: float) -> tuple[float, float, float]:
    """Centre line at arc parameter s (= x): x, y, heading."""
    y = ROAD_AMP * math.sin(s / ROAD_WAVE)
    dy = ROAD_AMP / ROAD_WAVE * math.cos(s / ROAD_WAVE)
    return s, y, math.atan2(dy, 1.0)


def quat(yaw: float) -> list[float]:
    return [0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)]


def make_map(n: int, seed: int, length: float = 970.0, id0: int = 5000) -> list[dict]:
    rng = random.Random(seed)
    out = []
    for i in range(n):
        s = 15.0 + i * length / max(n - 1, 1)
        x, y, yaw = road(s)
        side = 1.0 if i % 2 else -1.0
        off = side * rng.uniform(5.0, 11.0)
        out.append({"id": id0 + 3 * i, "cls": CLASS_POLE if rng.random() < 0.7 else CLASS_CORNER,
                    "x": x - off * math.sin(yaw), "y": y + off * math.cos(yaw), "z": rng.uniform(0.0, 2.0)})
    return out


def make_scenario(n_landmarks: int = 120, transient_fraction: float = 0.25, seed: int = SEED) -> dict:
    rng = random.Random(seed)
    lms = make_map(n_landmarks, seed + 1)
    ids = [l["id"] for l in lms]
    transient = sorted(rng.sample(ids, round(transient_fraction * n_landmarks)))
    p = {i: rng.uniform(0.45, 0.95) for i in ids}
    # some persistent landmarks are hidden (parked truck) in one drive
    missing = {i: (rng.randrange(3) if i not in transient and rng.random() < 0.1 else -1) for i in ids}
    return {"landmarks": lms, "transient": transient, "p": p, "missing": missing, "seed": seed}


def make_drive(sc: dict, d: int, n_poses: int, *, s0: float = 5.0, day: int | None = None,
               every_drive: bool = False) -> dict:
    """One drive: poses at 20 Hz, scans at 10 Hz (13 ms after a pose), all bracketed by poses.

    Transient landmarks are matched in drive 0 only (unless every_drive)."""
    rng = random.Random(sc["seed"] * 100 + d)
    start = T0 + (d if day is None else day) * DAY
    lane = ((d % 3) - 1) * 1.2
    transient = set(sc["transient"])

    def truth(t: float):
        x, y, yaw = road(s0 + SPEED * t)
        return x - lane * math.sin(yaw), y + lane * math.cos(yaw), yaw

    poses = []
    for k in range(n_poses):
        t = k * POSE_PERIOD / NS
        x, y, yaw = truth(t)
        x += rng.gauss(0, 0.02)
        y += rng.gauss(0, 0.02)
        yaw += rng.gauss(0, 0.002)
        cov = [0.0] * 36
        cov[0], cov[7], cov[14], cov[21], cov[28], cov[35] = 0.0004, 0.0004, 1e-6, 1e-6, 1e-6, 4e-6
        cov[1] = cov[6] = 0.00005
        poses.append([start + k * POSE_PERIOD, [x, y, 0.0], quat(yaw), cov])
    last_pose = start + (n_poses - 1) * POSE_PERIOD
    scans = []
    j = 0
    while start + j * SCAN_PERIOD + SCAN_OFFSET < last_pose:
        stamp = start + j * SCAN_PERIOD + SCAN_OFFSET
        vx, vy, vyaw = truth((stamp - start) / NS)
        c, s = math.cos(vyaw), math.sin(vyaw)
        matches = []
        empty = rng.random() < 0.02
        for l in sc["landmarks"]:
            dx, dy = l["x"] - vx, l["y"] - vy
            if dx * dx + dy * dy > MATCH_RANGE ** 2:
                continue
            seen = rng.random() < sc["p"][l["id"]]
            if empty or not seen:
                continue
            if l["id"] in transient and d != 0 and not every_drive:
                continue
            if sc["missing"][l["id"]] == d:
                continue
            ox = c * dx + s * dy + rng.gauss(0, 0.05)
            oy = -s * dx + c * dy + rng.gauss(0, 0.05)
            matches.append([l["id"], ox, oy, l["z"] + rng.gauss(0, 0.05)])
        scans.append([stamp, matches])
        j += 1
    return {"poses": poses, "scans": scans}


def dense_map(n: int, seed: int, length: float = 260.0) -> list[dict]:
    """n landmarks in a strip along the road (for the nominal-load phase)."""
    rng = random.Random(seed)
    out = []
    for i in range(n):
        s = rng.uniform(0.0, length)
        x, y, yaw = road(s)
        off = rng.uniform(-20.0, 20.0)
        out.append({"id": 100_000 + i, "cls": CLASS_POLE, "x": x - off * math.sin(yaw),
                    "y": y + off * math.cos(yaw), "z": 1.0})
    return out


def nominal_drive(lms: list[dict], seconds: float, per_scan: int, day: int, seed: int) -> dict:
    """20 Hz poses, 10 Hz scans matching the per_scan landmarks nearest the vehicle."""
    rng = random.Random(seed)
    start = T0 + day * DAY
    n_poses = int(seconds * 20)
    poses, scans = [], []
    for k in range(n_poses):
        x, y, yaw = road(30.0 + SPEED * k * POSE_PERIOD / NS)
        poses.append([start + k * POSE_PERIOD, [x, y, 0.0], quat(yaw), [0.0] * 36])
    last_pose = start + (n_poses - 1) * POSE_PERIOD
    j = 0
    while start + j * SCAN_PERIOD + SCAN_OFFSET < last_pose:
        stamp = start + j * SCAN_PERIOD + SCAN_OFFSET
        vx, vy, vyaw = road(30.0 + SPEED * (stamp - start) / NS)
        near = sorted(lms, key=lambda l: (l["x"] - vx) ** 2 + (l["y"] - vy) ** 2)[:per_scan]
        c, s = math.cos(vyaw), math.sin(vyaw)
        scans.append([stamp, [[l["id"], c * (l["x"] - vx) + s * (l["y"] - vy) + rng.gauss(0, 0.05),
                               -s * (l["x"] - vx) + c * (l["y"] - vy), 1.0] for l in near]])
        j += 1
    return {"poses": poses, "scans": scans}


def events(drive: dict) -> list[tuple[int, int, list]]:
    """Poses and scans in stamp order (a pose before a scan of the same stamp)."""
    ev = [(p[0], 0, p) for p in drive["poses"]] + [(s[0], 1, s) for s in drive["scans"]]
    ev.sort(key=lambda e: (e[0], e[1]))
    return ev


def match_count(drive: dict, known: set[int] | None = None) -> int:
    return sum(1 for s in drive["scans"] for m in s[1] if known is None or m[0] in known)


# The camera of phase 13: in base_link at (x, y) metres, turned by yaw radians; its field of
# view and range as the node is told (-p camera.*).
CAMERA_MOUNT = (1.2, 0.1, 0.2)
# Phase 14: the camera's detections as a vision_msgs/Detection3DArray detector publishes them,
# its class ids, and the one clutter detection of each scan (0.5 m ahead of the camera).
TOPIC_OBJECTS = "/camera/objects"
CLASS_IDS = {0: "thing", 1: "street_light", 2: "building_corner"}
CLUTTER = (0.5, 0.0, 0.0)
CAMERA_FOV_DEG = 120.0
CAMERA_RANGE_M = 25.0


def odom_in_map(t: float) -> tuple[float, float, float]:
    """map -> odom at t seconds into a drive: the odometry's drift, growing."""
    return 5.0 + 0.01 * t, -2.0 + 0.004 * t, 0.3 + 0.0005 * t


def compose(a, b):
    """Planar pose a * b ((x, y, yaw) each)."""
    c, s_ = math.cos(a[2]), math.sin(a[2])
    return a[0] + c * b[0] - s_ * b[1], a[1] + s_ * b[0] + c * b[1], a[2] + b[2]


def inverse(a):
    c, s_ = math.cos(a[2]), math.sin(a[2])
    return -(c * a[0] + s_ * a[1]), s_ * a[0] - c * a[1], -a[2]


def tf_events(drive: dict) -> list[tuple[int, int, list]]:
    """The drive as a localiser that publishes only /tf sends it: per pose a TFMessage of
    map -> odom (the drift) and odom -> base_link (the pose seen from odom), (stamp, 0,
    [(parent, child, x, y, yaw), ...]); per scan its matches in the camera frame, (stamp, 1,
    [[id, x, y, z], ...]). In stamp order, a pose's transforms before a scan of its stamp."""
    start = drive["poses"][0][0]
    cam_inv = inverse(CAMERA_MOUNT)
    out = []
    for stamp, kind, e in events(drive):
        if kind == 0:
            _, pos, q, _ = e
            yaw = 2.0 * math.atan2(q[2], q[3])
            odom = odom_in_map((stamp - start) / NS)
            base_in_odom = compose(inverse(odom), (pos[0], pos[1], yaw))
            out.append((stamp, 0, [("map", "odom", *odom), ("odom", "base_link", *base_in_odom)]))
        else:
            ms = []
            for lid, ox, oy, oz in e[1]:
                cx, cy, _ = compose(cam_inv, (ox, oy, 0.0))
                ms.append([lid, cx, cy, oz])
            out.append((stamp, 1, ms))
    return out


def level_of(level) -> int:
    """A DiagnosticStatus level as a number (rclpy gives a `byte` field as bytes)."""
    if isinstance(level, (bytes, bytearray)):
        return level[0] if level else -1
    return -1 if level is None else int(level)


def tf_rclpy(stamp: int, transforms: list):
    """An rclpy TFMessage of (parent, child, x, y, yaw) transforms at `stamp`."""
    from geometry_msgs.msg import TransformStamped
    from tf2_msgs.msg import TFMessage

    m = TFMessage()
    for parent, child, x, y, yaw in transforms:
        t = TransformStamped()
        t.header.frame_id, t.child_frame_id = parent, child
        t.header.stamp.sec, t.header.stamp.nanosec = stamp // NS, stamp % NS
        t.transform.translation.x, t.transform.translation.y = float(x), float(y)
        t.transform.rotation.z, t.transform.rotation.w = math.sin(yaw / 2), math.cos(yaw / 2)
        m.transforms.append(t)
    return m


# --------------------------------------------------------------------------- bags (tools venv)


def read_matches(bag: Path, out_file: Path) -> int:
    """The output bag's /map_scorer/matched_landmarks through rosbags' AnyReader, as JSON:
    [[stamp ns, frame, [[id, x, y, z], ...]], ...] in log-time order."""
    from rosbags.highlevel import AnyReader

    sys.path.insert(0, str(HERE))
    import types_def  # noqa: E402

    rows = []
    with AnyReader([bag], default_typestore=types_def.typestore()) as r:
        conns = [c for c in r.connections if c.topic == "/map_scorer/matched_landmarks"]
        for c, _, raw in r.messages(connections=conns):
            m = r.deserialize(raw, c.msgtype)
            rows.append([m.header.stamp.sec * NS + m.header.stamp.nanosec, m.header.frame_id,
                         [[x.landmark_id, x.observed.x, x.observed.y, x.observed.z] for x in m.matches]])
    out_file.write_text(json.dumps(rows))
    return 0


def write_bags(scenario_file: Path, outdir: Path) -> int:
    """rosbag2 (v8, MCAP) bags, one per drive, of the scenario's messages: rosbags' Writer."""
    import numpy as np
    from rosbags.rosbag2 import StoragePlugin, Writer

    sys.path.insert(0, str(HERE))
    import make_bags  # noqa: E402  (its QoS profiles)
    import types_def  # noqa: E402

    ts = types_def.typestore()
    T = ts.types
    sc = json.loads(scenario_file.read_text())
    qos = make_bags.qos_profiles()
    outdir.mkdir(parents=True, exist_ok=True)

    def time_(ns):
        return T["builtin_interfaces/msg/Time"](sec=ns // NS, nanosec=ns % NS)

    def header(ns, frame):
        return T["std_msgs/msg/Header"](stamp=time_(ns), frame_id=frame)

    def point(x, y, z):
        return T["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=float(z))

    L = T["map_scorer_msgs/msg/Landmark"]
    prior = T["map_scorer_msgs/msg/LandmarkMap"](
        header=header(sc["map_stamp"], "map"),
        landmarks=[L(id=l["id"], landmark_class=l["cls"], position=point(l["x"], l["y"], l["z"]))
                   for l in sc["landmarks"]], part=0, parts=1)
    types = {TOPIC_MAP: "map_scorer_msgs/msg/LandmarkMap",
             TOPIC_POSE: "geometry_msgs/msg/PoseWithCovarianceStamped",
             TOPIC_MATCHES: "map_scorer_msgs/msg/MatchedLandmarks",
             "/tf": "tf2_msgs/msg/TFMessage", "/tf_static": "tf2_msgs/msg/TFMessage"}
    topics = sc.get("topics", {})

    def tf_message(stamp, transforms):
        V, Q = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"]
        return T["tf2_msgs/msg/TFMessage"](transforms=[
            T["geometry_msgs/msg/TransformStamped"](
                header=header(stamp, parent), child_frame_id=child,
                transform=T["geometry_msgs/msg/Transform"](
                    translation=V(x=float(x), y=float(y), z=0.0),
                    rotation=Q(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))))
            for parent, child, x, y, yaw in transforms])

    # The detector sees every landmark of the world ("detected"), the map may lack some.
    cls_of = {l["id"]: l["cls"] for l in sc.get("detected", sc["landmarks"])}

    def objects_message(stamp, matches):
        """The scan's matches as a detector's Detection3DArray (class ids, box centres), and
        the clutter detection."""
        V, Q = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"]
        P = T["geometry_msgs/msg/Pose"]

        def detection(class_id, x, y, z):
            return T["vision_msgs/msg/Detection3D"](
                header=header(stamp, "camera"),
                results=[T["vision_msgs/msg/ObjectHypothesisWithPose"](
                    hypothesis=T["vision_msgs/msg/ObjectHypothesis"](class_id=class_id, score=0.9),
                    pose=T["geometry_msgs/msg/PoseWithCovariance"](
                        pose=P(position=point(0, 0, 0), orientation=Q(x=0.0, y=0.0, z=0.0, w=1.0)),
                        covariance=np.zeros(36, dtype=np.float64)))],
                bbox=T["vision_msgs/msg/BoundingBox3D"](
                    center=P(position=point(x, y, z), orientation=Q(x=0.0, y=0.0, z=0.0, w=1.0)),
                    size=V(x=0.3, y=0.3, z=2.0)),
                id="")
        return T["vision_msgs/msg/Detection3DArray"](
            header=header(stamp, "camera"),
            detections=[detection(CLASS_IDS[cls_of[m[0]]], m[1], m[2], m[3]) for m in matches]
            + [detection("thing", *CLUTTER)])

    types[TOPIC_OBJECTS] = "vision_msgs/msg/Detection3DArray"
    for d, drive in enumerate(sc["drives"]):
        if sc.get("tf"):
            # A localiser that publishes only /tf and /tf_static, its scans in the camera frame.
            path = outdir / f"drive{d}"
            if path.exists():
                import shutil

                shutil.rmtree(path)
            tf_qos = {"/tf": qos[TOPIC_POSE], "/tf_static": qos[TOPIC_MAP], TOPIC_OBJECTS: qos[TOPIC_MATCHES]}
            # The scans: the matches of tf_events ("matches"), the same as a detector's
            # Detection3DArray ("objects"), or the node's own associations as it published
            # them ("recorded": [stamp, [[id, x, y, z], ...]] per scan of each drive).
            mode = sc.get("scans", "matches")
            scan_topic = TOPIC_OBJECTS if mode == "objects" else TOPIC_MATCHES
            tf_only = [ev for ev in tf_events(drive) if ev[1] == 0]
            recorded = [(st, 1, ms) for st, ms in sc["recorded"][d]] if mode == "recorded" else []
            timeline = (sorted(tf_only + recorded, key=lambda ev: (ev[0], ev[1])) if mode == "recorded"
                        else tf_events(drive))
            with Writer(path, version=8, storage_plugin=StoragePlugin.MCAP) as w:
                name = {t: topics.get(t, t) for t in (TOPIC_MAP, scan_topic, "/tf", "/tf_static")}
                conns = {t: w.add_connection(name[t], types[t], typestore=ts,
                                             offered_qos_profiles=tf_qos.get(t, qos.get(t)))
                         for t in name}
                first = drive["poses"][0][0]
                w.write(conns[TOPIC_MAP], first - 1_000_000, ts.serialize_cdr(prior, types[TOPIC_MAP]))
                w.write(conns["/tf_static"], first - 1_000_000, ts.serialize_cdr(
                    tf_message(first, [("base_link", "camera", *CAMERA_MOUNT)]), types["/tf_static"]))
                for stamp, kind, e in timeline:
                    if kind == 0:
                        w.write(conns["/tf"], stamp, ts.serialize_cdr(tf_message(stamp, e), types["/tf"]))
                    elif mode == "objects":
                        w.write(conns[TOPIC_OBJECTS], stamp,
                                ts.serialize_cdr(objects_message(stamp, e), types[TOPIC_OBJECTS]))
                    else:
                        M = T["map_scorer_msgs/msg/MatchedLandmark"]
                        msg = T["map_scorer_msgs/msg/MatchedLandmarks"](
                            header=header(stamp, "camera"),
                            matches=[M(landmark_id=m[0], observed=point(m[1], m[2], m[3])) for m in e])
                        w.write(conns[TOPIC_MATCHES], stamp, ts.serialize_cdr(msg, types[TOPIC_MATCHES]))
            continue
        path = outdir / f"drive{d}"
        if path.exists():
            import shutil

            shutil.rmtree(path)
        with Writer(path, version=8, storage_plugin=StoragePlugin.MCAP) as w:
            conns = {t: w.add_connection(t, types[t], typestore=ts, offered_qos_profiles=qos[t])
                     for t in (TOPIC_MAP, TOPIC_POSE, TOPIC_MATCHES)}
            first = drive["poses"][0][0]
            w.write(conns[TOPIC_MAP], first - 1_000_000,
                    ts.serialize_cdr(prior, types[TOPIC_MAP]))
            for stamp, kind, e in events(drive):
                if kind == 0:
                    _, pos, q, cov = e
                    msg = T["geometry_msgs/msg/PoseWithCovarianceStamped"](
                        header=header(stamp, "map"),
                        pose=T["geometry_msgs/msg/PoseWithCovariance"](
                            pose=T["geometry_msgs/msg/Pose"](
                                position=point(*pos),
                                orientation=T["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3])),
                            covariance=np.array(cov, dtype=np.float64)))
                    w.write(conns[TOPIC_POSE], stamp, ts.serialize_cdr(msg, types[TOPIC_POSE]))
                else:
                    M = T["map_scorer_msgs/msg/MatchedLandmark"]
                    msg = T["map_scorer_msgs/msg/MatchedLandmarks"](
                        header=header(stamp, "base_link"),
                        matches=[M(landmark_id=m[0], observed=point(m[1], m[2], m[3])) for m in e[1]])
                    w.write(conns[TOPIC_MATCHES], stamp, ts.serialize_cdr(msg, types[TOPIC_MATCHES]))
    print(f"wrote {len(sc['drives'])} bags to {outdir}")
    return 0


# --------------------------------------------------------------------------- the run


# Known node defects, not yet fixed: a check whose name starts with one of these prints XFAIL
# instead of FAIL (and XPASS when it passes), so the suite stays a gate for everything else
# while the defect is open. Remove an entry when its fix lands.
KNOWN_FAILURES: dict[str, str] = {}


def stamp_of(m) -> tuple[int, int]:
    """header.stamp of a map message, or of a MarkerArray's first marker."""
    h = m.header if hasattr(m, "header") else (m.markers[0].header if m.markers else None)
    return (h.stamp.sec, h.stamp.nanosec) if h is not None else (0, 0)


def whole_map(samples: list):
    """The newest complete map among ScoredMap/LandmarkMap parts, reassembled as the launch
    notes tell consumers to: parts 0..parts-1 sharing one header.stamp (parts 0 means whole).
    None when no stamp is complete."""
    by_stamp: dict = {}
    for m in samples:
        by_stamp.setdefault(stamp_of(m), {})[m.part] = m
    for st in sorted(by_stamp, reverse=True):
        parts = by_stamp[st]
        n = max(next(iter(parts.values())).parts, 1)
        if sorted(parts) == list(range(n)):
            first = copy.copy(parts[0])
            first.landmarks = [l for k in range(n) for l in parts[k].landmarks]
            return first
    return None


def all_whole_maps(samples: list) -> list:
    """Every complete map among the parts, oldest stamp first."""
    by_stamp: dict = {}
    for m in samples:
        by_stamp.setdefault(stamp_of(m), []).append(m)
    out = []
    for st in sorted(by_stamp):
        m = whole_map(by_stamp[st])
        if m is not None:
            out.append(m)
    return out


def whole_markers(samples: list) -> list:
    """The markers of the newest stamp, in arrival order (the first array starts with DELETEALL)."""
    if not samples:
        return []
    newest = max(stamp_of(a) for a in samples)
    return [m for a in samples if stamp_of(a) == newest for m in a.markers]


class Decisions:
    """ScoredLandmark's DECISION_* constants as the generated rclpy class holds them:
    `KEPT_SCORE`, `DROPPED_OPERATOR`, ... (the values), `names` (value -> the name
    scored_map.csv and the GeoJSON use: 'kept_score', ...) and `kept` (the KEPT_* values and
    ADDED)."""

    def __init__(self):
        from map_scorer_msgs.msg import ScoredLandmark

        prefix = "DECISION_"
        self.names = {getattr(ScoredLandmark, c): c[len(prefix):].lower()
                      for c in dir(ScoredLandmark) if c.startswith(prefix)}
        for value, name in self.names.items():
            setattr(self, name.upper(), value)
        # An accepted candidate (added) is kept too.
        self.kept = {v for v, name in self.names.items()
                     if name.startswith("kept_") or name == "added"}

    def counts(self, landmarks) -> str:
        """'kept_score 10, kept_coverage 65, dropped_score 45' (for details)."""
        c = collections.Counter(self.names.get(l.decision, f"code {l.decision}") for l in landmarks)
        return ", ".join(f"{name} {n}" for name, n in sorted(c.items()))


def decisions(m) -> dict[int, int]:
    """id -> decision of a ScoredMap."""
    return {l.id: l.decision for l in m.landmarks}


PERSISTENCE_MIN = 0.5   # the default


def vanished(l) -> bool:
    """Judged vanished: its persistence below persistence_min (NaN: no estimate, not vanished)."""
    return l.persistence_probability < PERSISTENCE_MIN


def ranked(landmarks) -> list[int]:
    """Ids best first, as the node ranks them: landmarks judged vanished last, then higher
    score first, ties to the lower id, NaN last."""
    return [l.id for l in sorted(landmarks, key=lambda l: (vanished(l), math.isnan(l.score),
                                                             0.0 if math.isnan(l.score) else -l.score, l.id))]


def phase_selected(name: str, only: str | None) -> bool:
    """Whether --only's comma-separated prefixes select phase `name`. A prefix ending in a digit
    does not match a longer number: "1" selects "1 start", not "10 sticky restart"; "9" selects
    "9 bag play" and "9b slow node"."""
    if not only:
        return True
    return any(re.match(re.escape(o) + (r"(?!\d)" if o[-1].isdigit() else ""), name)
               for o in only.split(",") if o)


class Results:
    def __init__(self):
        self.passed = 0
        self.failed = 0
        self.expected_failures = 0
        self.failures: list[str] = []

    def check(self, name: str, ok: bool, detail: str = "") -> bool:
        known = next((why for prefix, why in KNOWN_FAILURES.items() if name.startswith(prefix)), None)
        if known is not None:
            status = "XPASS" if ok else "XFAIL"
            print(f"{status} {name}" + (f": {detail}" if detail else "") + f" [known: {known}]", flush=True)
            if ok:
                self.passed += 1
            else:
                self.expected_failures += 1
            return ok
        line = f"{'PASS' if ok else 'FAIL'} {name}" + (f": {detail}" if detail else "")
        print(line, flush=True)
        if ok:
            self.passed += 1
        else:
            self.failed += 1
            self.failures.append(line)
        return ok


def info(text: str) -> None:
    print(f"INFO {text}", flush=True)


def rel_equal(a: float, b: float, tol: float = 1e-12) -> bool:
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    if a == b:
        return True
    return abs(a - b) <= tol * max(abs(a), abs(b))


def cpu_ticks(pid: int) -> int | None:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = stat.rsplit(")", 1)[1].split()
    return int(fields[11]) + int(fields[12])      # utime, stime (fields 14, 15)


class Interop:
    def __init__(self, args):
        self.args = args
        self.r = Results()
        self.work = Path(args.work).resolve()
        self.bin = str(Path(args.bin).resolve())
        self.domain = args.domain
        self.node_proc: subprocess.Popen | None = None
        self.node_log = None
        self.node_starts = 0
        self.poses_sent = 0        # since the node (process) started: its poses_in counter
        self.scans_sent = 0
        self.diag: dict[str, str] = {}
        self.diag_count = 0
        self.diag_level = None
        self.scored = None
        self.latched: dict[str, object] = {}

    # ---------------------------------------------------------------- process

    def start_node(self, state: Path, extra: list[str] | None = None, binary: str | None = None,
                   env_extra: dict[str, str] | None = None) -> subprocess.Popen:
        self.node_starts += 1
        log = self.work / f"node{self.node_starts}.log"
        self.node_log = log
        cmd = [binary or self.bin, "--ros-args", "-p", f"state_dir:={state}"] + (extra or [])
        env = dict(os.environ, ROS_DOMAIN_ID=str(self.domain), **(env_extra or {}))
        env.setdefault("RUST_LOG", "warn,map_scorer=info")
        info(f"starting node {self.node_starts}: {shlex.join(cmd)} (ROS_DOMAIN_ID={self.domain}, log {log})")
        self.node_proc = subprocess.Popen(cmd, stdout=open(log, "w"), stderr=subprocess.STDOUT, env=env)
        self.poses_sent = self.scans_sent = 0
        self.diag = {}
        return self.node_proc

    def stop_node(self, name: str, timeout: float = 10.0) -> tuple[int | None, float]:
        p = self.node_proc
        if p is None:
            return None, 0.0
        t = time.monotonic()
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
        try:
            rc = p.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            rc = None
        took = time.monotonic() - t
        if rc is None:
            p.kill()
            p.wait()
        self.r.check(f"{name}: node exits 0 within {timeout:.0f} s of SIGINT", rc == 0,
                     f"rc {rc}, {took:.2f} s" + ("" if rc == 0 else f"; log tail:\n{self.log_tail()}"))
        self.node_proc = None
        return rc, took

    def log_tail(self, n: int = 15) -> str:
        try:
            return "\n".join("    | " + l for l in self.node_log.read_text().splitlines()[-n:])
        except Exception:
            return "    | (no log)"

    def node_alive(self) -> bool:
        return self.node_proc is not None and self.node_proc.poll() is None

    # ---------------------------------------------------------------- rclpy plumbing

    def setup_rclpy(self):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

        os.environ["ROS_DOMAIN_ID"] = str(self.domain)
        rclpy.init(domain_id=self.domain)
        self.rclpy = rclpy
        self.dec = Decisions()
        self.n = rclpy.create_node("node_interop")
        self.ex = SingleThreadedExecutor()
        self.ex.add_node(self.n)
        self.qos_latched = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                                      reliability=ReliabilityPolicy.RELIABLE,
                                      durability=DurabilityPolicy.TRANSIENT_LOCAL)
        # The outputs come in parts (a map larger than output_part_bytes, markers with text):
        # the reader keeps every part.
        self.qos_latched_in = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_LAST,
                                         reliability=ReliabilityPolicy.RELIABLE,
                                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.qos_input = QoSProfile(depth=5000, history=HistoryPolicy.KEEP_LAST,
                                    reliability=ReliabilityPolicy.RELIABLE,
                                    durability=DurabilityPolicy.VOLATILE)
        self.qos_diag = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST,
                                   reliability=ReliabilityPolicy.RELIABLE,
                                   durability=DurabilityPolicy.VOLATILE)
        from diagnostic_msgs.msg import DiagnosticArray

        self.n.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, self.qos_diag)

    def _on_diag(self, msg):
        for st in msg.status:
            if st.name.startswith("map_scorer"):
                self.diag = {kv.key: kv.value for kv in st.values}
                self.diag_level = st.level
                self.diag_count += 1

    def spin_until(self, pred, timeout: float, step: float = 0.05) -> bool:
        end = time.monotonic() + timeout
        while True:
            if pred():
                return True
            if time.monotonic() >= end:
                return False
            self.ex.spin_once(timeout_sec=step)

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.ex.spin_once(timeout_sec=min(0.05, max(0.0, end - time.monotonic())))

    def call(self, client, request, timeout: float = 30.0):
        fut = client.call_async(request)
        if not self.spin_until(fut.done, timeout):
            try:
                client.remove_pending_request(fut)
            except Exception:
                pass
            return None
        return fut.result()

    def make_publishers(self):
        from geometry_msgs.msg import PoseWithCovarianceStamped
        from map_scorer_msgs.msg import MatchedLandmarks

        self.pp = self.n.create_publisher(PoseWithCovarianceStamped, TOPIC_POSE, self.qos_input)
        self.ps = self.n.create_publisher(MatchedLandmarks, TOPIC_MATCHES, self.qos_input)

    def map_msg(self, lms: list[dict], stamp: int):
        from map_scorer_msgs.msg import Landmark, LandmarkMap

        m = LandmarkMap()
        m.header.frame_id = "map"
        m.header.stamp.sec, m.header.stamp.nanosec = stamp // NS, stamp % NS
        for l in lms:
            x = Landmark()
            x.id, x.landmark_class = l["id"], l["cls"]
            x.position.x, x.position.y, x.position.z = float(l["x"]), float(l["y"]), float(l["z"])
            m.landmarks.append(x)
        return m

    def ros_messages(self, drive: dict) -> list[tuple[int, object]]:
        """(0 pose | 1 scan, rclpy message) in stamp order, built before publishing."""
        from geometry_msgs.msg import PoseWithCovarianceStamped
        from map_scorer_msgs.msg import MatchedLandmark, MatchedLandmarks

        out = []
        for stamp, kind, e in events(drive):
            if kind == 0:
                _, pos, q, cov = e
                m = PoseWithCovarianceStamped()
                m.header.frame_id = "map"
                m.header.stamp.sec, m.header.stamp.nanosec = stamp // NS, stamp % NS
                p = m.pose.pose
                p.position.x, p.position.y, p.position.z = pos
                p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = q
                m.pose.covariance = [float(c) for c in cov]
            else:
                m = MatchedLandmarks()
                m.header.frame_id = "base_link"
                m.header.stamp.sec, m.header.stamp.nanosec = stamp // NS, stamp % NS
                for lid, ox, oy, oz in e[1]:
                    ml = MatchedLandmark()
                    ml.landmark_id = lid
                    ml.observed.x, ml.observed.y, ml.observed.z = ox, oy, oz
                    m.matches.append(ml)
            out.append((kind, m))
        return out

    def publish_paced(self, msgs) -> None:
        """Publishes (publisher, message) pairs in order at --rate msg/s (none: at once)."""
        t0 = time.monotonic()
        for i, (pub, m) in enumerate(msgs):
            if self.args.rate and i % 20 == 0:
                delay = t0 + i / self.args.rate - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            pub.publish(m)

    def publish(self, msgs, rate: float | None, *, stop_at: int | None = None,
                realtime_stamps: bool = False, hook=None) -> float:
        """Publishes msgs at `rate` msg/s (None: as fast as possible), or in real time by stamp.
        hook(i) runs before message i. Returns the seconds taken."""
        t0 = time.monotonic()
        first_stamp = None
        for i, (kind, m) in enumerate(msgs):
            if stop_at is not None and i >= stop_at:
                break
            if hook is not None:
                hook(i)
            if realtime_stamps:
                st = m.header.stamp.sec * NS + m.header.stamp.nanosec
                first_stamp = st if first_stamp is None else first_stamp
                delay = t0 + (st - first_stamp) / NS - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            elif rate and i % 20 == 0:
                delay = t0 + i / rate - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            (self.pp if kind == 0 else self.ps).publish(m)
            if kind == 0:
                self.poses_sent += 1
            else:
                self.scans_sent += 1
        return time.monotonic() - t0

    def wait_acked(self, timeout: float = 30.0) -> bool:
        from rclpy.duration import Duration

        ok = True
        for p in (self.pp, self.ps):
            ok &= p.wait_for_all_acked(Duration(seconds=timeout))
        return ok

    def wait_intake(self, timeout: float = 30.0) -> bool:
        """Until /diagnostics shows every pose and scan sent since the node started. A node
        that has fallen behind (slow means late) gets as long as it keeps taking messages:
        `timeout` counts from its last progress."""
        def taken():
            try:
                return int(self.diag.get("poses_in", -1)) + int(self.diag.get("scans_in", -1))
            except ValueError:
                return -2
        last, since = taken(), time.monotonic()
        deadline = time.monotonic() + 20 * timeout
        while time.monotonic() < deadline:
            if taken() >= self.poses_sent + self.scans_sent and \
                    int(self.diag.get("poses_in", -1)) >= self.poses_sent:
                return True
            now = taken()
            if now != last:
                last, since = now, time.monotonic()
            elif time.monotonic() - since > timeout:
                return False
            self.spin_for(0.1)
        return False

    def wait_matched(self, pubs, timeout: float = 20.0) -> bool:
        return self.spin_until(lambda: all(p.get_subscription_count() > 0 for p in pubs), timeout)

    def subscriber_gids(self) -> dict[str, set]:
        return {t: {bytes(i.endpoint_gid) for i in self.n.get_subscriptions_info_by_topic(t)}
                for t in NODE_SUBSCRIBES}

    def wait_new_subscribers(self, old: dict[str, set], timeout: float) -> bool:
        """Until every input topic has a subscription that was not there before (a restarted
        node's; the old one's may linger in discovery until its lease ends)."""
        return self.spin_until(lambda: all(self.subscriber_gids()[t] - old[t] for t in NODE_SUBSCRIBES), timeout)

    def end_session(self):
        from std_srvs.srv import Trigger

        if not self.end_cli.wait_for_service(timeout_sec=10.0):
            return None
        return self.call(self.end_cli, Trigger.Request(), timeout=60.0)

    def prune(self, mode: int, *, drop_fraction: float = 0.0, keep_count: int = 0, refit: bool = False,
              keep_ids: list[int] = (), drop_ids: list[int] = (), clear_pins: bool = False,
              accept_ids: list[int] = (), reject_ids: list[int] = (), timeout: float = 60.0):
        from map_scorer_msgs.srv import PruneMap

        req = PruneMap.Request()
        req.mode, req.drop_fraction, req.keep_count, req.refit = mode, drop_fraction, keep_count, refit
        req.keep_ids, req.drop_ids, req.clear_pins = list(keep_ids), list(drop_ids), clear_pins
        req.accept_ids, req.reject_ids = list(accept_ids), list(reject_ids)
        return self.call(self.prune_cli, req, timeout=timeout)

    def save_map(self, directory: str, timeout: float = 30.0):
        from map_scorer_msgs.srv import SaveMap

        if not self.save_cli.wait_for_service(timeout_sec=10.0):
            return None
        req = SaveMap.Request()
        req.directory = directory
        return self.call(self.save_cli, req, timeout=timeout)

    def make_clients(self):
        from map_scorer_msgs.srv import PruneMap, SaveMap
        from std_srvs.srv import Trigger

        self.end_cli = self.n.create_client(Trigger, "/map_scorer/end_session")
        self.prune_cli = self.n.create_client(PruneMap, "/map_scorer/prune_map")
        self.save_cli = self.n.create_client(SaveMap, "/map_scorer/save_map")

    def ensure_clients(self):
        if not hasattr(self, "prune_cli"):
            self.make_clients()

    def use_inputs(self, tag: str) -> list[str]:
        """Our pose and matches publishers (self.pp, self.ps) on input topics of their own
        (/TAG/localisation/pose, ...), replacing the previous ones; self.map_topic is the prior
        map's (send_prior_map). Returns the node's remap arguments. Each node start of the late
        phases gets its own topics: a stopped node's readers linger in discovery (the known
        rustdds defect of phase 8), and a reliable writer still matched to them delays what
        reaches the next node (as in phase 9)."""
        from geometry_msgs.msg import PoseWithCovarianceStamped
        from map_scorer_msgs.msg import MatchedLandmarks

        for name in ("pp", "ps", "pm"):
            if getattr(self, name, None) is not None:
                self.n.destroy_publisher(getattr(self, name))
                setattr(self, name, None)
        topics = {t: f"/{tag}{t}" for t in (TOPIC_POSE, TOPIC_MATCHES, TOPIC_MAP)}
        self.pp = self.n.create_publisher(PoseWithCovarianceStamped, topics[TOPIC_POSE], self.qos_input)
        self.ps = self.n.create_publisher(MatchedLandmarks, topics[TOPIC_MATCHES], self.qos_input)
        self.map_topic = topics[TOPIC_MAP]
        return [a for t, to in topics.items() for a in ("-r", f"{t}:={to}")]

    def fresh_state(self, name: str) -> Path:
        state = self.work / name
        if state.exists():
            import shutil

            shutil.rmtree(state)
        return state

    def drive_session(self, label: str, drive: dict):
        """Publishes one drive and ends its session: the end_session reply when every pose and
        match was taken and used, else None (after a FAIL)."""
        msgs = self.ros_messages(drive)
        took = self.publish(msgs, self.args.rate)
        acked = self.wait_acked()
        intake = self.wait_intake(timeout=120.0)
        reply = self.end_session()
        mm = END_RE.search(reply.message) if reply is not None else None
        got = (int(mm.group(1)), int(mm.group(2))) if mm else None
        want = (len(drive["poses"]), match_count(drive))
        ok = self.r.check(f"{label}: every message taken, end_session success with every pose and match used",
                          acked and intake and reply is not None and reply.success and got == want,
                          f"{len(msgs)} messages in {took:.2f} s, acked {acked}, intake {intake}; want (poses, "
                          f"matches) {want}; reply {reply.message if reply else None!r}")
        return reply if ok else None

    def selection_line(self, state: Path) -> str | None:
        """What `map_scorer state inspect` says is the selection in force (from selection.json)."""
        r = subprocess.run([self.bin, "state", "inspect", str(state)], capture_output=True, text=True, timeout=60)
        m = re.search(r"^selection in force: (.*)$", r.stdout, re.MULTILINE)
        return m.group(1) if m else None

    def check_selection_line(self, label: str, state: Path, want: str) -> bool:
        got = self.selection_line(state)
        return self.r.check(f"{label}: state inspect shows the selection in force: {want}", got == want,
                            f"state inspect: {got!r}")

    # ---------------------------------------------------------------- prune_map replies

    def ensure_latched(self):
        """The late joiner of phase 4 on the latched outputs (made again when a phase dropped it)."""
        if getattr(self, "latched_subs", None) is None:
            self.latched_subs = self.latched_subscribe()

    def release_latched(self):
        if getattr(self, "latched_subs", None) is not None:
            self.drop_subs(self.latched_subs)
            self.latched_subs = None

    def latched_at(self, stamp: tuple[int, int], timeout: float = 15.0):
        """The whole latched ~/scored_map and ~/pruned_map of one stamp (None while incomplete)."""
        def at(kind):
            return whole_map([m for m in self.latched[kind] if stamp_of(m) == stamp])
        self.spin_until(lambda: at("scored") is not None and at("pruned") is not None, timeout)
        return at("scored"), at("pruned")

    def newest_scored(self, samples: list, pred, timeout: float = 30.0):
        """The newest whole ScoredMap among `samples` that satisfies pred, waiting for one."""
        def find():
            return next((m for m in reversed(all_whole_maps(samples)) if pred(m)), None)
        self.spin_until(lambda: find() is not None, timeout)
        return find()

    def prune_ok(self, label: str, **kw):
        """A prune_map call that must succeed. Checks its counts (kept_count, landmark_count), that
        kept = decision is KEPT_*, and that the latched ~/scored_map and ~/pruned_map of the
        reply's stamp carry its decisions. The reply, or None after a FAIL."""
        t = time.monotonic()
        resp = self.prune(**kw)
        rtt = time.monotonic() - t
        if not self.r.check(f"{label}: success", resp is not None and resp.success,
                            f"{resp}" if resp is None or not resp.success else f"{resp.message!r} ({rtt:.2f} s)"):
            return None
        lms = resp.map.landmarks
        kept = sorted(l.id for l in lms if l.kept)
        disagree = [l.id for l in lms if l.kept != (l.decision in self.dec.kept)]
        self.r.check(f"{label}: kept_count and landmark_count count the map; kept = decision is KEPT_*",
                     bool(lms) and resp.kept_count == len(kept) and resp.landmark_count == len(lms) and not disagree,
                     f"kept_count {resp.kept_count}, landmark_count {resp.landmark_count}; the map: {len(kept)} kept "
                     f"of {len(lms)} ({self.dec.counts(lms)}); kept disagreeing with decision: {disagree[:10]}")
        scored, pruned = self.latched_at(stamp_of(resp.map))
        self.r.check(f"{label}: the latched ~/scored_map and ~/pruned_map of the reply's stamp carry its decisions",
                     scored is not None and pruned is not None and decisions(scored) == decisions(resp.map)
                     and sorted(l.id for l in pruned.landmarks) == kept,
                     f"scored {'whole' if scored else 'missing'}, pruned "
                     f"{len(pruned.landmarks) if pruned else 'missing'} landmarks, reply {len(kept)} kept")
        return resp

    def check_best(self, label: str, m, count: int, keep: set[int] = frozenset(), drop: set[int] = frozenset()):
        """A keep_count/drop_fraction selection: KEPT_SCORE = the `count` best-ranked (the
        vanished rank last) but the pinned and the vanished; the pinned KEPT_OPERATOR /
        DROPPED_OPERATOR; the vanished DROPPED_VANISHED; the rest DROPPED_SCORE or
        KEPT_COVERAGE (the coverage floor re-admits in every mode)."""
        dec = self.dec
        d = decisions(m)
        gone = {l.id for l in m.landmarks if vanished(l)} - keep - drop
        want = set(ranked(m.landmarks)[:count]) - keep - drop - gone
        got = {i for i, x in d.items() if x == dec.KEPT_SCORE}
        pins = all(d.get(i) == dec.KEPT_OPERATOR for i in keep) and all(d.get(i) == dec.DROPPED_OPERATOR for i in drop)
        def allowed(i, x):
            return x == dec.DROPPED_VANISHED if i in gone else x in (dec.DROPPED_SCORE, dec.KEPT_COVERAGE)

        rest = [(i, dec.names.get(x)) for i, x in d.items() if i not in want | keep | drop and not allowed(i, x)]
        pinned = f", pins {'as asked' if pins else 'WRONG'}" if keep or drop else ""
        return self.r.check(f"{label}: kept_score = the {count} best-ranked" + (" but the pinned" if keep or drop else "")
                            + "; the vanished dropped_vanished; the rest dropped_score or kept_coverage",
                            got == want and pins and not rest,
                            f"{len(got)} kept_score, want {len(want)}; only kept_score {sorted(got - want)[:8]}, "
                            f"only wanted {sorted(want - got)[:8]}{pinned}; others {rest[:8]}; {dec.counts(m.landmarks)}")

    def check_auto(self, label: str, m) -> bool:
        """The auto selection: KEPT_SCORE = score > threshold (all when there is none) but the
        vanished, which are DROPPED_VANISHED; what the rule discards is DROPPED_SCORE, or
        KEPT_CAP (the best-ranked beyond floor(max_drop_fraction N), N the landmarks not
        vanished), or KEPT_COVERAGE."""
        dec = self.dec
        lms, th = m.landmarks, m.threshold
        gone = [l for l in lms if vanished(l)]
        present = [l for l in lms if not vanished(l)]
        rule = {l.id for l in present if math.isnan(th) or l.score > th}
        got = {l.id for l in lms if l.decision == dec.KEPT_SCORE}
        wrong_gone = [(l.id, dec.names.get(l.decision)) for l in gone if l.decision != dec.DROPPED_VANISHED]
        self.r.check(f"{label}: kept_score = score > threshold but the vanished; those dropped_vanished",
                     got == rule and not wrong_gone,
                     f"{len(got)} kept_score, {len(rule)} above threshold {th} of {len(present)} not vanished; "
                     f"vanished not dropped_vanished {wrong_gone[:8]}; {dec.counts(lms)}")
        rank = {i: k for k, i in enumerate(ranked(lms))}
        discarded = [l for l in present if l.id not in rule]
        wrong = [(l.id, dec.names.get(l.decision)) for l in discarded
                 if l.decision not in (dec.DROPPED_SCORE, dec.KEPT_CAP, dec.KEPT_COVERAGE)]
        capped = [rank[l.id] for l in discarded if l.decision == dec.KEPT_CAP]
        left = [rank[l.id] for l in discarded if l.decision != dec.KEPT_CAP]
        allowed = math.floor(MAX_DROP_FRACTION * len(present))
        cap_ok = len(left) <= allowed and (not capped or (len(left) == allowed and max(capped) < min(left, default=len(lms))))
        return self.r.check(f"{label}: the rule's discards are dropped_score, kept_cap (at most floor({MAX_DROP_FRACTION} N) "
                            "discarded, the best-ranked kept) or kept_coverage", not wrong and cap_ok,
                            f"{len(discarded)} below the threshold: {len(capped)} kept_cap, {len(left)} others "
                            f"(allowed {allowed}); wrong decisions {wrong[:8]}")

    def latched_subscribe(self):
        """A late joiner on the three latched outputs; keeps every sample."""
        from map_scorer_msgs.msg import LandmarkMap, ScoredMap
        from visualization_msgs.msg import MarkerArray

        self.latched = {"scored": [], "pruned": [], "markers": []}
        subs = [self.n.create_subscription(ScoredMap, "/map_scorer/scored_map",
                                           lambda m: self.latched["scored"].append(m), self.qos_latched_in),
                self.n.create_subscription(LandmarkMap, "/map_scorer/pruned_map",
                                           lambda m: self.latched["pruned"].append(m), self.qos_latched_in),
                self.n.create_subscription(MarkerArray, "/map_scorer/markers",
                                           lambda m: self.latched["markers"].append(m), self.qos_latched_in)]
        return subs

    def drop_subs(self, subs):
        for s in subs:
            self.n.destroy_subscription(s)

    # ---------------------------------------------------------------- phases

    def run(self) -> int:
        self.work.mkdir(parents=True, exist_ok=True)
        info(f"distro {self.args.distro}, RMW_IMPLEMENTATION={os.environ.get('RMW_IMPLEMENTATION')}, "
             f"ROS_DOMAIN_ID={self.domain}, interfaces {interfaces()}, work {self.work}")
        if os.environ.get("RMW_IMPLEMENTATION") != "rmw_fastrtps_cpp":
            info("RMW_IMPLEMENTATION is not rmw_fastrtps_cpp: setting it")
            os.environ["RMW_IMPLEMENTATION"] = "rmw_fastrtps_cpp"
        self.state = self.work / "state"
        if self.state.exists():
            import shutil

            shutil.rmtree(self.state)
        self.setup_rclpy()
        import rclpy  # noqa: F401
        info(f"rclpy from {self.rclpy.__file__}")
        st = os.stat(self.bin)
        info(f"binary {self.bin}: {st.st_size} bytes, modified "
             f"{time.strftime('%Y-%m-%d %H:%M:%S', time.gmtime(st.st_mtime))} UTC")
        self.sc = make_scenario()
        t = time.monotonic()
        self.drives = [make_drive(self.sc, d, 2000) for d in range(3)]
        info(f"scenario: {len(self.sc['landmarks'])} landmarks, {len(self.sc['transient'])} transient; drives "
             + ", ".join(f"{len(d['poses'])} poses/{len(d['scans'])} scans/{match_count(d)} matches"
                         for d in self.drives) + f" (generated in {time.monotonic() - t:.1f} s)")
        try:
            # (name, method, wire): a wire phase checks what the peer can change (discovery, QoS,
            # types, services and latched samples through this distro's rclpy and Fast DDS); the
            # others check the node's own logic through interfaces the wire phases already
            # cover, and run once, in the full run of one distro (--scope).
            phases = [("1 start", self.phase_start, True), ("2 graph", self.phase_graph, True),
                      ("2b parameters", self.phase_parameters, True),
                      ("3 drives", self.phase_drives, True), ("4 late joiner", self.phase_latched, True),
                      ("5 prune_map", self.phase_prune, True), ("5b pins", self.phase_pins, False),
                      ("5c save_map", self.phase_save_map, False), ("6 parity", self.phase_parity, True),
                      ("7 abuse", self.phase_abuse, True), ("8 sigint", self.phase_sigint, False),
                      ("measure load", self.phase_load, False), ("measure large maps", self.phase_large, True),
                      ("9 bag play", self.phase_bag_play, True), ("9b slow node", self.phase_slow_node, True),
                      ("10 sticky restart", self.phase_sticky_restart, False),
                      ("11 save_map formats", self.phase_save_formats, False),
                      ("12 localiser map", self.phase_localiser_map, False),
                      ("13 tf only", self.phase_tf_only, True),
                      ("14 detections", self.phase_detections, True),
                      ("15 qos and security", self.phase_qos_security, True)]
            # --repeat N: the timing-sensitive bag play N more times (a flakiness check).
            phases += [(f"9 bag play #{k}", lambda k=k: self.bag_play(f"9#{k} bag play"), True)
                       for k in range(2, self.args.repeat + 1)]
            if self.args.scope == "wire":
                info("--scope wire: the node's own logic is checked by the full run on the other distro; "
                     "left out here: " + ", ".join(name for name, _, wire in phases if not wire))
                phases = [p for p in phases if p[2]]
            for name, fn, _ in phases:
                if not phase_selected(name, self.args.only):
                    continue
                print(f"--- {name}", flush=True)
                try:
                    fn()
                except Exception as e:  # a phase that breaks is a failure, the rest still runs
                    self.r.check(f"{name}: ran to the end", False,
                                 f"{type(e).__name__}: {e}\n{traceback.format_exc()}")
        finally:
            if self.node_proc is not None:
                self.stop_node("end")
            try:
                self.n.destroy_node()
                self.rclpy.shutdown()
            except Exception:
                pass
        print(f"known defects (XFAIL): {self.r.expected_failures}", flush=True)
        print(f"{self.r.passed} passed, {self.r.failed} failed", flush=True)
        return 1 if self.r.failed else 0

    # 1
    def phase_start(self):
        self.start_node(self.state)
        self.make_clients()
        ok = self.spin_until(lambda: (NODE, "/") in self.n.get_node_names_and_namespaces()
                             or not self.node_alive(), 30.0)
        self.r.check("1 node process starts and is discovered", ok and self.node_alive(),
                     "" if self.node_alive() else f"exited rc {self.node_proc.poll()}\n{self.log_tail()}")

    # 2
    def phase_graph(self):
        n = self.n
        names = n.get_node_names_and_namespaces()
        self.r.check("2 graph: node map_scorer in namespace /", (NODE, "/") in names, f"nodes {names}")

        def topics_ok():
            have = dict(n.get_topic_names_and_types())
            return all(have.get(t) == [ty] for t, ty in EXPECTED_TOPICS.items())
        self.spin_until(topics_ok, 15.0)
        have = dict(n.get_topic_names_and_types())
        for t, ty in EXPECTED_TOPICS.items():
            self.r.check(f"2 graph: topic {t} has type {ty}", have.get(t) == [ty], f"seen {have.get(t)}")

        def services_ok():
            have = dict(n.get_service_names_and_types())
            return all(have.get(s) == [ty] for s, ty in EXPECTED_SERVICES.items())
        self.spin_until(services_ok, 15.0)
        have_s = dict(n.get_service_names_and_types())
        for s, ty in EXPECTED_SERVICES.items():
            self.r.check(f"2 graph: service {s} has type {ty}", have_s.get(s) == [ty], f"seen {have_s.get(s)}")
        def listed_by_node():
            try:
                return dict(n.get_service_names_and_types_by_node(NODE, "/"))
            except Exception as e:
                return {"error": str(e)}
        # The node's entities reach the graph's by-node view (ros_discovery_info) a little
        # after its endpoints: wait for it as for the endpoints above.
        self.spin_until(lambda: all(listed_by_node().get(s) == [ty] for s, ty in EXPECTED_SERVICES.items()), 10.0)
        by_node = listed_by_node()
        self.r.check("2 graph: services listed under node /map_scorer",
                     all(by_node.get(s) == [ty] for s, ty in EXPECTED_SERVICES.items()), f"by node: {by_node}")
        # endpoints: node names and QoS as discovery shows them
        from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

        for t in NODE_SUBSCRIBES:
            infos = n.get_subscriptions_info_by_topic(t)
            want_dur = DurabilityPolicy.TRANSIENT_LOCAL if t == TOPIC_MAP else DurabilityPolicy.VOLATILE
            desc = [(i.node_name, i.node_namespace, i.topic_type, i.qos_profile.reliability.name,
                     i.qos_profile.durability.name) for i in infos]
            ok = any(i.node_name == NODE and i.node_namespace == "/" and i.topic_type == EXPECTED_TOPICS[t]
                     and i.qos_profile.reliability == ReliabilityPolicy.RELIABLE
                     and i.qos_profile.durability == want_dur for i in infos)
            self.r.check(f"2 graph: {t} subscribed by /map_scorer (reliable, {want_dur.name.lower()})", ok,
                         f"subscriptions {desc}")
        for t in NODE_LATCHED + ["/diagnostics"]:
            infos = n.get_publishers_info_by_topic(t)
            want_dur = DurabilityPolicy.VOLATILE if t == "/diagnostics" else DurabilityPolicy.TRANSIENT_LOCAL
            desc = [(i.node_name, i.node_namespace, i.qos_profile.reliability.name, i.qos_profile.durability.name)
                    for i in infos]
            ok = any(i.node_name == NODE and i.node_namespace == "/"
                     and i.qos_profile.reliability == ReliabilityPolicy.RELIABLE
                     and i.qos_profile.durability == want_dur for i in infos)
            self.r.check(f"2 graph: {t} published by /map_scorer (reliable, {want_dur.name.lower()})", ok,
                         f"publishers {desc}")

    def send_prior_map(self, lms: list[dict], name: str, parts: int = 1, topic: str = TOPIC_MAP,
                       without_pose: bool = False, without_matches: bool = False) -> bool:
        """Latched prior map (in `parts` messages of one stamp when parts > 1); republished 0.5 s
        after the node's subscription matched (an early latched sample can be lost right after
        discovery); waits for /diagnostics to count it."""
        from map_scorer_msgs.msg import LandmarkMap
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

        self.map_stamp = T0 - NS
        qos = self.qos_latched if parts == 1 else QoSProfile(
            depth=parts, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.pm = self.n.create_publisher(LandmarkMap, topic, qos)
        if parts == 1:
            msgs = [self.map_msg(lms, self.map_stamp)]
        else:
            size = math.ceil(len(lms) / parts)
            msgs = []
            for k in range(parts):
                m = self.map_msg(lms[k * size:(k + 1) * size], self.map_stamp)
                m.part, m.parts = k, parts
                msgs.append(m)
        for m in msgs:
            self.pm.publish(m)
        waited = [self.pm] + ([] if without_pose else [self.pp]) + ([] if without_matches else [self.ps])
        matched = self.wait_matched(waited, 20.0)
        self.spin_for(0.5)
        for m in msgs:
            self.pm.publish(m)
        # poses_in: the /diagnostics of this node, not the last of a node stopped just before
        # (it can still be in our queue after start_node reset self.diag).
        got = self.spin_until(lambda: self.diag.get("landmarks") == str(len(lms))
                              and int(self.diag.get("prior_maps_in", "0")) >= 1
                              and self.diag.get("poses_in") == str(self.poses_sent), 20.0)
        return self.r.check(f"{name}: node matched our publishers and took the prior map ({len(lms)} landmarks"
                            + (f" in {parts} parts)" if parts > 1 else ")"),
                            matched and got, f"matched {matched}; diagnostics {self.diag}")

    # 2b: the ROS parameter services, from rclpy's side
    def phase_parameters(self):
        from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
        from rcl_interfaces.srv import DescribeParameters, GetParameters, GetParameterTypes, ListParameters, SetParameters

        base = f"/{NODE}"
        clients = {name: self.n.create_client(srv, f"{base}/{name}") for name, srv in (
            ("list_parameters", ListParameters), ("get_parameters", GetParameters),
            ("describe_parameters", DescribeParameters), ("get_parameter_types", GetParameterTypes),
            ("set_parameters", SetParameters))}
        up = all(c.wait_for_service(timeout_sec=10.0) for c in clients.values())
        if not self.r.check("2b parameters: the node serves list/get/describe/get_types/set_parameters", up):
            return
        req = ListParameters.Request()
        listed = self.call(clients["list_parameters"], req)
        names = sorted(listed.result.names) if listed is not None else []
        # every key under ros__parameters in config/map_scorer.yaml (4-space indented)
        want = re.findall(r"^    ([a-z_][a-z0-9_]*):", (REPO / "config/map_scorer.yaml").read_text(), re.MULTILINE)
        missing = [w for w in want if w not in names]
        self.r.check("2b parameters: list_parameters names every parameter of config/map_scorer.yaml",
                     listed is not None and len(want) >= 25 and not missing,
                     f"{len(names)} listed, {len(want)} in the file; missing {missing}")
        req = GetParameters.Request()
        req.names = ["session_gap_s", "input_queue_depth", "pose_type", "use_sim_time", "input_reliability"]
        got = self.call(clients["get_parameters"], req)
        vals = [(v.type, v.double_value, v.integer_value, v.string_value, v.bool_value) for v in got.values] if got else []
        ok = got is not None and len(vals) == 5 and vals[0][0] == ParameterType.PARAMETER_DOUBLE and vals[0][1] == 60.0 \
            and vals[1][0] == ParameterType.PARAMETER_INTEGER and vals[1][2] == 1000 \
            and vals[2][0] == ParameterType.PARAMETER_STRING and vals[2][3].endswith("PoseWithCovarianceStamped") \
            and vals[3][0] == ParameterType.PARAMETER_BOOL and vals[3][4] is False \
            and vals[4][3] == "reliable"
        self.r.check("2b parameters: get_parameters gives the values in force, typed", ok, f"{vals}")
        req = GetParameterTypes.Request()
        req.names = ["session_gap_s", "markers_text_max", "map_frame", "use_sim_time"]
        types = self.call(clients["get_parameter_types"], req)
        self.r.check("2b parameters: get_parameter_types", types is not None and list(types.types) == [
            ParameterType.PARAMETER_DOUBLE, ParameterType.PARAMETER_INTEGER, ParameterType.PARAMETER_STRING,
            ParameterType.PARAMETER_BOOL], f"{list(types.types) if types else None}")
        req = DescribeParameters.Request()
        req.names = ["session_gap_s"]
        desc = self.call(clients["describe_parameters"], req)
        d = desc.descriptors[0] if desc is not None and desc.descriptors else None
        self.r.check("2b parameters: describe_parameters names and types them", d is not None and d.name == "session_gap_s"
                     and d.type == ParameterType.PARAMETER_DOUBLE, f"{d}")
        req = SetParameters.Request()
        p = Parameter()
        p.name = "session_gap_s"
        p.value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=30.0)
        req.parameters = [p]
        res = self.call(clients["set_parameters"], req)
        r0 = res.results[0] if res is not None and res.results else None
        self.r.check("2b parameters: set_parameters is refused with the reason (read at start-up)",
                     r0 is not None and not r0.successful and "restart" in r0.reason, f"{r0}")
        req = GetParameters.Request()
        req.names = ["session_gap_s"]
        again = self.call(clients["get_parameters"], req)
        self.r.check("2b parameters: the refused set changed nothing",
                     again is not None and again.values and again.values[0].double_value == 60.0,
                     f"{[v.double_value for v in again.values] if again else None}")
        for c in clients.values():
            self.n.destroy_client(c)

    # 3
    def phase_drives(self):
        self.make_publishers()
        if not self.send_prior_map(self.sc["landmarks"], "3 drives"):
            return
        self.sent_detections: dict[int, int] = {}
        self.end_replies = []
        for d, drive in enumerate(self.drives):
            msgs = self.ros_messages(drive)
            took = self.publish(msgs, self.args.rate)
            acked = self.wait_acked()
            intake = self.wait_intake(timeout=120.0)  # no progress for 2 min: a refit under load takes long
            info(f"drive {d}: published {len(msgs)} messages in {took:.2f} s ({len(msgs) / took:.0f} msg/s); "
                 f"all acked {acked}; node counts poses_in {self.diag.get('poses_in')} scans_in "
                 f"{self.diag.get('scans_in')} (sent {self.poses_sent}/{self.scans_sent})")
            self.r.check(f"3 drive {d}: /diagnostics counts every pose and scan published",
                         intake and self.diag.get("poses_in") == str(self.poses_sent)
                         and self.diag.get("scans_in") == str(self.scans_sent),
                         f"sent {self.poses_sent} poses {self.scans_sent} scans; diagnostics {self.diag}")
            t = time.monotonic()
            reply = self.end_session()
            rtt = time.monotonic() - t
            want_m = match_count(drive)
            if not self.r.check(f"3 drive {d}: end_session success", reply is not None and reply.success,
                                f"reply {reply}" if reply is None or not reply.success else f"{reply.message} ({rtt:.2f} s)"):
                continue
            mm = END_RE.search(reply.message)
            got = (int(mm.group(1)), int(mm.group(2)), int(mm.group(3))) if mm else None
            self.r.check(f"3 drive {d}: end_session reports {len(drive['poses'])} poses, {want_m} matches used, "
                         f"{d + 1} sessions", got == (len(drive["poses"]), want_m, d + 1),
                         f"message {reply.message!r}")
            for s in drive["scans"]:
                for m in s[1]:
                    self.sent_detections[m[0]] = self.sent_detections.get(m[0], 0) + 1
        self.spin_for(1.5)
        drops = {k: v for k, v in self.diag.items() if k.startswith("drops.")}
        info(f"diagnostics after the drives: {self.diag}")
        self.r.check("3 drives: no drops in /diagnostics",
                     all(v == "0" for k, v in drops.items() if k not in ("drops.out_of_order",)), f"{drops}")

    # 4
    def phase_latched(self):
        subs = self.latched_subscribe()
        self.latched_subs = subs
        ok = self.spin_until(lambda: all(self.latched[k] for k in ("scored", "pruned", "markers")), 30.0)
        self.r.check("4 late joiner receives ~/scored_map, ~/pruned_map and ~/markers", ok,
                     f"received {[(k, len(v)) for k, v in self.latched.items()]}")
        self.spin_for(3.0)   # anything more that comes (older maps: nothing should)

        def desc(k, m):
            n = (sum(l.kept for l in m.landmarks) if k == "scored" else len(m.landmarks) if k == "pruned"
                 else sum(len(x.points) for x in m.markers if x.ns.startswith("kept_")))
            st = "%d.%09d" % stamp_of(m)
            part = f" part {m.part}/{m.parts}" if k != "markers" else ""
            extra = f" session_count {m.session_count}" if k == "scored" else ""
            return f"stamp {st}{part} kept {n}{extra}"
        got = {k: [desc(k, m) for m in v] for k, v in self.latched.items()}
        one_map = all(len({stamp_of(m) for m in v}) == 1 for v in self.latched.values()) and all(
            len({m.part for m in self.latched[k]}) == len(self.latched[k]) for k in ("scored", "pruned"))
        self.r.check("4 late joiner gets the latest map only, each part once (a fresh writer per publication)",
                     one_map, "; ".join(f"{k}: {v}" for k, v in got.items()))
        if not self.latched["scored"]:
            return
        sm = whole_map(self.latched["scored"])
        if not self.r.check("4 scored_map parts reassemble", sm is not None, f"{got['scored']}"):
            return
        self.scored = sm
        ids = [l.id for l in sm.landmarks]
        want_ids = sorted(l["id"] for l in self.sc["landmarks"])
        self.r.check("4 scored_map has every landmark once", sorted(ids) == want_ids,
                     f"{len(ids)} landmarks, {len(set(ids))} distinct, want {len(want_ids)}")
        self.r.check("4 scored_map session_count 3", sm.session_count == 3, f"session_count {sm.session_count}")
        kept = sorted(l.id for l in sm.landmarks if l.kept)
        undecided = [(l.id, l.decision, l.kept) for l in sm.landmarks
                     if l.decision not in self.dec.names or l.decision == self.dec.UNKNOWN
                     or l.kept != (l.decision in self.dec.kept)]
        self.r.check("4 scored_map: every landmark decided, kept = decision is KEPT_*", not undecided,
                     f"{self.dec.counts(sm.landmarks)}; (id, decision, kept) wrong: {undecided[:8]}")
        pm = whole_map(self.latched["pruned"])
        if pm is not None:
            pr = sorted(l.id for l in pm.landmarks)
            self.r.check("4 pruned_map ids = scored landmarks with kept", pr == kept,
                         f"pruned {len(pr)}, kept {len(kept)}; only in pruned {sorted(set(pr) - set(kept))[:10]}, "
                         f"only kept {sorted(set(kept) - set(pr))[:10]}")
        if self.latched["markers"]:
            mk = whole_markers(self.latched["markers"])
            green = sum(len(m.points) for m in mk if m.ns.startswith("kept_"))
            red = sum(len(m.points) for m in mk if m.ns.startswith("discarded_"))
            purple = sum(len(m.points) for m in mk if m.ns.startswith("vanished_"))
            n_gone = sum(1 for l in sm.landmarks if l.decision == self.dec.DROPPED_VANISHED)
            texts = sum(1 for m in mk if m.type == 9)
            self.r.check("4 markers: DELETEALL first, kept/discarded/vanished sphere lists cover the map, a label each",
                         bool(mk) and mk[0].action == 3 and green == len(kept) and purple == n_gone
                         and red == len(ids) - len(kept) - n_gone and texts == len(ids),
                         f"{len(mk)} markers in {len(self.latched['markers'])} arrays, first action "
                         f"{mk[0].action if mk else None}, {green} kept points, {red} discarded points, "
                         f"{purple} vanished points ({n_gone} vanished), {texts} labels")
        tr = set(self.sc["transient"])
        ts_ = [l.score for l in sm.landmarks if l.id in tr]
        ps_ = [l.score for l in sm.landmarks if l.id not in tr]
        mt, mp = statistics.fmean(ts_), statistics.fmean(ps_)
        self.r.check("4 transient landmarks score lower than persistent ones on average", mt < mp,
                     f"mean score transient {mt:.4f} ({len(ts_)}), persistent {mp:.4f} ({len(ps_)})")
        info(f"model: predictors {list(sm.predictor_names)}, coefficients {[round(c, 4) for c in sm.coefficients]}, "
             f"intercept {sm.intercept:.4f}, alpha {sm.elastic_net_alpha}, lambda {sm.elastic_net_lambda:.4g}, "
             f"R^2 {sm.r_squared:.4f}, threshold {sm.threshold:.4f}, kept {len(kept)}/{len(ids)}")
        bad_det = [(l.id, l.detections, self.sent_detections.get(l.id, 0)) for l in sm.landmarks
                   if l.detections != self.sent_detections.get(l.id, 0)]
        self.r.check("4 detections per landmark = matches published for it", not bad_det,
                     f"(id, node, sent) differing: {bad_det[:10]}")
        bad_obs = [(l.id, l.sessions_observed, l.sessions_exposed) for l in sm.landmarks
                   if l.sessions_exposed != 3 or l.sessions_observed != self.want_observed(l.id)]
        self.r.check("4 sessions observed/exposed per landmark as the scenario made them", not bad_obs,
                     f"(id, observed, exposed) differing: {bad_obs[:10]}")
        # Persistence: every landmark driven past has an estimate, a probability; one matched
        # in the last drive was observed 0 sessions ago.
        bad_p = [(l.id, l.persistence_probability) for l in sm.landmarks
                 if not (0.0 <= l.persistence_probability <= 1.0)]
        self.r.check("4 persistence_probability of every landmark driven past is a probability", not bad_p,
                     f"(id, persistence) outside [0, 1] or NaN: {bad_p[:10]}")
        last = self.drives[-1]
        seen_last = {m[0] for s in last["scans"] for m in s[1]}
        bad_since = [(l.id, l.sessions_since_observed) for l in sm.landmarks
                     if l.id in seen_last and l.sessions_since_observed != 0]
        self.r.check("4 sessions_since_observed is 0 for the landmarks matched in the last drive",
                     bool(seen_last) and not bad_since, f"(id, sessions since) wrong: {bad_since[:10]}")

    def want_observed(self, lid: int) -> int:
        return sum(1 for d in self.drives if any(m[0] == lid for s in d["scans"] for m in s[1]))

    # 5
    def phase_prune(self):
        from map_scorer_msgs.srv import PruneMap

        R = PruneMap.Request
        if not self.prune_cli.wait_for_service(timeout_sec=10.0):
            self.r.check("5 prune_map service available", False)
            return
        self.ensure_latched()
        N = len(self.sc["landmarks"])
        base = {l.id: l.score for l in self.scored.landmarks} if self.scored else None
        cases = [("auto", dict(mode=R.MODE_AUTO), None),
                 ("drop_fraction 0.25", dict(mode=R.MODE_DROP_FRACTION, drop_fraction=0.25), N - math.floor(0.25 * N)),
                 ("keep_count 10", dict(mode=R.MODE_KEEP_COUNT, keep_count=10), 10),
                 ("keep_count 500", dict(mode=R.MODE_KEEP_COUNT, keep_count=500), N),
                 ("drop_fraction 0", dict(mode=R.MODE_DROP_FRACTION, drop_fraction=0.0), N)]
        auto = in_force = None
        for refit in (False, True):
            for name, kw, want in cases:
                label = f"5 prune_map {name}{' refit' if refit else ''}"
                resp = self.prune_ok(label, refit=refit, **kw)
                if resp is None:
                    continue
                in_force = resp
                if want is None:
                    self.check_auto(label, resp.map)
                    auto = auto or resp
                else:
                    self.check_best(label, resp.map, want)
                if base is not None:
                    lms = resp.map.landmarks
                    diff = [l.id for l in lms if not rel_equal(l.score, base.get(l.id, float("nan")))]
                    self.r.check(f"{label}: scores unchanged (same sessions)",
                                 not diff and len(lms) == N and resp.map.session_count == 3,
                                 f"{len(diff)} of {len(lms)} differ, session_count {resp.map.session_count}")
            for name, kw in [("drop_fraction 1.5", dict(mode=R.MODE_DROP_FRACTION, drop_fraction=1.5)),
                             ("drop_fraction -0.1", dict(mode=R.MODE_DROP_FRACTION, drop_fraction=-0.1)),
                             ("drop_fraction NaN", dict(mode=R.MODE_DROP_FRACTION, drop_fraction=float("nan"))),
                             ("mode 7", dict(mode=7))]:
                resp = self.prune(refit=refit, **kw)
                counts = (in_force.kept_count, in_force.landmark_count) if in_force else None
                self.r.check(f"5 prune_map {name}{' refit' if refit else ''}: success false with a message, "
                             "the counts of the selection in force",
                             resp is not None and not resp.success and bool(resp.message)
                             and (resp.kept_count, resp.landmark_count) == counts,
                             f"{resp.message!r}, kept_count {resp.kept_count}, landmark_count {resp.landmark_count}; "
                             f"in force {counts}" if resp is not None else "no reply")
        # Sticky: the mode of a call stays in force for the calls (and refits) that follow.
        chosen = self.prune_ok("5 sticky: keep_count 10", mode=R.MODE_KEEP_COUNT, keep_count=10)
        for refit in (True, False):
            label = f"5 sticky: mode unchanged{' with refit' if refit else ''}"
            again = self.prune_ok(label, mode=R.MODE_UNCHANGED, refit=refit)
            if chosen is not None and again is not None:
                self.check_best(label, again.map, 10)
                self.r.check(f"{label}: keep_count 10 still in force, the same decisions and kept_count",
                             decisions(again.map) == decisions(chosen.map) and again.kept_count == chosen.kept_count,
                             f"kept_count {again.kept_count} (after keep_count 10: {chosen.kept_count}); "
                             f"{self.dec.counts(again.map.landmarks)}")
        # measurement: round trip of keep_count on this map
        rtts = []
        for _ in range(10):
            t = time.monotonic()
            resp = self.prune(mode=R.MODE_KEEP_COUNT, keep_count=10)
            rtts.append(time.monotonic() - t)
            if resp is None or not resp.success:
                break
        info(f"MEASURE prune_map keep_count round trip from rclpy ({N} landmarks): median "
             f"{statistics.median(rtts) * 1000:.1f} ms over {len(rtts)} calls "
             f"(min {min(rtts) * 1000:.1f}, max {max(rtts) * 1000:.1f} ms)")
        # Back to the automatic selection without pins: later phases compare with replay's.
        end = self.prune_ok("5 back to auto", mode=R.MODE_AUTO, clear_pins=True)
        if end is not None and auto is not None:
            self.r.check("5 back to auto: the decisions of the first auto call again",
                         decisions(end.map) == decisions(auto.map) and end.kept_count == auto.kept_count,
                         f"kept_count {end.kept_count}, first auto {auto.kept_count}")
        self.check_selection_line("5 back to auto", self.state, "mode auto; 0 pinned kept, 0 pinned dropped")
        self.release_latched()

    # 5b: operator pins, refused changes, the pins across mode changes and refits
    def phase_pins(self):
        from map_scorer_msgs.srv import PruneMap

        R, dec = PruneMap.Request, self.dec
        if not self.node_alive():
            self.r.check("5b pins: node running", False)
            return
        self.ensure_latched()
        base = self.prune_ok("5b auto without pins (the baseline)", mode=R.MODE_AUTO, clear_pins=True)
        if base is None:
            return
        base_dec = decisions(base.map)
        order = ranked(base.map.landmarks)
        hi = order[0]
        lo = next((i for i in reversed(order) if base_dec[i] == dec.DROPPED_SCORE), order[-1])
        mid = order[len(order) // 2]
        info(f"5b pins: keep {lo} (ranked last of the auto discards, {dec.names[base_dec[lo]]}), "
             f"drop {hi} (ranked first, {dec.names[base_dec[hi]]})")

        r1 = self.prune_ok("5b keep_ids + drop_ids, mode unchanged", mode=R.MODE_UNCHANGED,
                           keep_ids=[lo], drop_ids=[hi])
        if r1 is not None:
            d = decisions(r1.map)
            moved = [i for i in d if i not in (lo, hi) and (d[i] == dec.KEPT_SCORE) != (base_dec[i] == dec.KEPT_SCORE)]
            self.r.check("5b pins: the pinned are kept_operator and dropped_operator, auto (still in force) decides "
                         "kept_score for the rest", d[lo] == dec.KEPT_OPERATOR and d[hi] == dec.DROPPED_OPERATOR
                         and not moved and rel_equal(r1.map.threshold, base.map.threshold),
                         f"{lo}: {dec.names[d[lo]]}, {hi}: {dec.names[d[hi]]}; kept_score changed for {moved[:8]}; "
                         f"threshold {r1.map.threshold} (auto {base.map.threshold})")
            self.check_operator_markers("5b pins", r1, lo)
            self.check_selection_line("5b pins", self.state, "mode auto; 1 pinned kept, 1 pinned dropped")
        r2 = self.prune_ok("5b keep_count 20, no ids", mode=R.MODE_KEEP_COUNT, keep_count=20)
        if r2 is not None:
            self.check_best("5b keep_count 20: the pins stay", r2.map, 20, keep={lo}, drop={hi})
        r3 = self.prune_ok("5b refit, mode unchanged", mode=R.MODE_UNCHANGED, refit=True)
        if r2 is None or r3 is None:
            return
        self.r.check("5b refit: the mode and pins in force are re-applied (same decisions)",
                     decisions(r3.map) == decisions(r2.map), f"{dec.counts(r3.map.landmarks)}")
        in_force = r3
        for name, kw, says in [
                ("an unknown id", dict(mode=R.MODE_DROP_FRACTION, drop_fraction=0.5, clear_pins=True,
                                       keep_ids=[UNKNOWN_ID]), UNKNOWN_ID),
                ("an id in both lists", dict(mode=R.MODE_AUTO, clear_pins=True, keep_ids=[mid], drop_ids=[mid]), mid)]:
            in_force = self.check_refused(f"5b refused ({name})", kw, str(says), in_force, self.state) or in_force
        r6 = self.prune_ok("5b drop_ids of a kept pin, mode unchanged", mode=R.MODE_UNCHANGED, drop_ids=[lo])
        if r6 is not None:
            self.check_best("5b the pin moved to drop_ids", r6.map, 20, drop={lo, hi})
            self.check_selection_line("5b the pin moved", self.state, "mode keep_count 20; 0 pinned kept, 2 pinned dropped")
        r7 = self.prune_ok("5b clear_pins, then keep_ids", mode=R.MODE_UNCHANGED, clear_pins=True, keep_ids=[hi])
        if r7 is not None:
            self.check_best("5b clear_pins then keep_ids: only this call's pin", r7.map, 20, keep={hi})
            self.check_selection_line("5b clear_pins", self.state, "mode keep_count 20; 1 pinned kept, 0 pinned dropped")
        end = self.prune_ok("5b back to auto without pins", mode=R.MODE_AUTO, clear_pins=True)
        if end is not None:
            self.r.check("5b back to auto without pins: the baseline's decisions again",
                         decisions(end.map) == base_dec, f"{dec.counts(end.map.landmarks)}")
        self.check_selection_line("5b back to auto", self.state, "mode auto; 0 pinned kept, 0 pinned dropped")
        self.release_latched()

    def check_refused(self, label: str, kw: dict, says: str, in_force, state: Path):
        """A prune_map call that must be refused and change nothing: success false with a message
        naming `says`, the counts of the selection in force, selection.json as before; the next
        call (mode unchanged) has the decisions in force, and no map was published in between.
        Returns that next reply."""
        from map_scorer_msgs.srv import PruneMap

        line = self.selection_line(state)
        resp = self.prune(**kw)
        self.r.check(f"{label}: success false, the message names {says}, the counts of the selection in force",
                     resp is not None and not resp.success and says in resp.message
                     and (resp.kept_count, resp.landmark_count) == (in_force.kept_count, in_force.landmark_count),
                     f"{resp.message!r}, kept_count {resp.kept_count}, landmark_count {resp.landmark_count}"
                     if resp is not None else "no reply")
        after = self.prune_ok(f"{label}: then mode unchanged", mode=PruneMap.Request.MODE_UNCHANGED)
        if after is None:
            return None
        since = {stamp_of(m) for m in self.latched["scored"] if stamp_of(m) > stamp_of(in_force.map)}
        now = self.selection_line(state)
        self.r.check(f"{label}: nothing changed (decisions, selection.json; no map published by the refused call)",
                     decisions(after.map) == decisions(in_force.map) and now == line
                     and since == {stamp_of(after.map)},
                     f"{self.dec.counts(after.map.landmarks)}; state inspect {now!r} (before {line!r}); "
                     f"{len(since)} map stamps since the selection in force")
        return after

    def check_operator_markers(self, label: str, resp, kept_pin: int) -> bool:
        """~/markers of the reply's stamp: the operator-kept landmark in its own sphere list."""
        stamp = stamp_of(resp.map)
        lms = resp.map.landmarks

        def spheres():
            return [m for a in self.latched["markers"] if stamp_of(a) == stamp for m in a.markers if m.type == 7]
        self.spin_until(lambda: sum(len(m.points) for m in spheres()) >= len(lms), 15.0)
        operator = [(p.x, p.y) for m in spheres() if m.ns.startswith("kept_operator_") for p in m.points]
        pin = next(l for l in lms if l.id == kept_pin)
        return self.r.check(f"{label}: ~/markers show the operator-kept landmark apart (ns kept_operator_*)",
                            operator == [(pin.position.x, pin.position.y)],
                            f"kept_operator points {operator}, pinned at {(pin.position.x, pin.position.y)}; "
                            f"namespaces {sorted({m.ns for m in spheres()})}")

    # 5c: ~/save_map on the node's selection (the default format: csv)
    def phase_save_map(self):
        from map_scorer_msgs.srv import PruneMap

        R = PruneMap.Request
        if not self.node_alive():
            self.r.check("5c save_map: node running", False)
            return
        self.ensure_latched()
        root = self.work / "save_5c"
        if root.exists():
            import shutil

            shutil.rmtree(root)
        chosen = self.prune_ok("5c keep_count 40", mode=R.MODE_KEEP_COUNT, keep_count=40)
        if chosen is None:
            return
        lo = ranked(chosen.map.landmarks)[-1]
        pinned = self.prune_ok("5c keep_ids (the last-ranked)", mode=R.MODE_UNCHANGED, keep_ids=[lo])
        if pinned is None:
            return
        out = root / "missing" / "dir"
        self.check_saved("5c save_map into a missing directory", out, pinned, must_hold=lo)
        rel = f"save_5c_relative_{os.getpid()}"
        resp = self.save_map(rel)
        self.r.check("5c save_map with a relative path: success false, the message says absolute, nothing created",
                     resp is not None and not resp.success and "absolute" in resp.message and not resp.files
                     and not Path(rel).exists(), f"{resp.message!r}, files {list(resp.files)}" if resp else "no reply")
        a_file = root / "a_file"
        a_file.write_text("not a directory\n")
        resp = self.save_map(str(a_file / "sub"))
        self.r.check("5c save_map under a regular file: success false with the path and the reason",
                     resp is not None and not resp.success and str(a_file) in resp.message and not resp.files
                     and a_file.read_text() == "not a directory\n",
                     f"{resp.message!r}, files {list(resp.files)}" if resp else "no reply")
        blocked = root / "blocked"
        (blocked / "pruned_map.csv").mkdir(parents=True)
        resp = self.save_map(str(blocked))
        self.r.check("5c save_map where pruned_map.csv is a directory: success false, naming it",
                     resp is not None and not resp.success and "pruned_map.csv" in resp.message and not resp.files,
                     f"{resp.message!r}" if resp else "no reply")
        end = self.prune_ok("5c back to auto without pins", mode=R.MODE_AUTO, clear_pins=True)
        if end is not None:
            self.check_saved("5c save_map again into the same directory (the new selection replaces the file)", out, end)
        self.check_selection_line("5c back to auto", self.state, "mode auto; 0 pinned kept, 0 pinned dropped")
        self.release_latched()

    def check_saved(self, label: str, out: Path, selection, must_hold: int | None = None) -> None:
        """save_map into `out`: success, exactly pruned_map.csv listed (absolute) and there (no
        temporary files), its rows the kept landmarks of the selection's latched ~/scored_map with
        their positions and classes."""
        t = time.monotonic()
        resp = self.save_map(str(out))
        took = time.monotonic() - t
        want = [str(out / "pruned_map.csv")]
        if not self.r.check(f"{label}: success, pruned_map.csv listed and the only file there",
                            resp is not None and resp.success and list(resp.files) == want
                            and sorted(p.name for p in out.iterdir()) == ["pruned_map.csv"],
                            f"{resp.message!r}, files {list(resp.files)} ({took:.2f} s); in the directory "
                            f"{sorted(p.name for p in out.iterdir()) if out.is_dir() else None}" if resp else "no reply"):
            return
        scored, _ = self.latched_at(stamp_of(selection.map))
        self.check_csv(label, out / "pruned_map.csv", scored, must_hold)

    def check_csv(self, label: str, path: Path, scored, must_hold: int | None = None) -> bool:
        """pruned_map.csv (the prior-map CSV format): the kept landmarks of `scored`, positions and
        classes as scored."""
        names = {CLASS_POLE: "pole", CLASS_CORNER: "corner"}
        rows = {int(r["id"]): r for r in csv.DictReader(open(path))}
        kept = {l.id: l for l in scored.landmarks if l.kept} if scored is not None else {}
        bad = [i for i, r in rows.items() if i in kept and (
            (float(r["x"]), float(r["y"]), float(r["z"])) != (kept[i].position.x, kept[i].position.y, kept[i].position.z)
            or r["class"] != names.get(kept[i].landmark_class))]
        return self.r.check(f"{label}: pruned_map.csv ids = the kept ids of the latched map, positions and classes as "
                            "scored" + (f", the pinned {must_hold} included" if must_hold else ""),
                            scored is not None and sorted(rows) == sorted(kept) and not bad
                            and (must_hold is None or must_hold in rows),
                            f"{len(rows)} rows, {len(kept)} kept; only in the file {sorted(set(rows) - set(kept))[:8]}, "
                            f"only kept {sorted(set(kept) - set(rows))[:8]}; rows unlike the map {bad[:8]}")

    # 6
    def phase_parity(self):
        if self.scored is None:
            self.r.check("6 parity: needs the node's scored_map", False)
            return
        scen = {"landmarks": self.sc["landmarks"], "map_stamp": T0 - NS, "drives": self.drives}
        sfile = self.work / "scenario.json"
        sfile.write_text(json.dumps(scen))
        bags = self.work / "bags"
        tools = self.args.tools_python
        r = subprocess.run([tools, str(Path(__file__).resolve()), "--write-bags", str(sfile), str(bags)],
                           capture_output=True, text=True, timeout=300)
        if not self.r.check("6 parity: rosbags writes one bag per drive", r.returncode == 0,
                            (r.stdout + r.stderr)[-2000:]):
            return
        rstate, rout = self.work / "replay_state", self.work / "replay_out"
        for p in (rstate, rout):
            if p.exists():
                import shutil

                shutil.rmtree(p)
        cmd = [self.bin, "replay", "--quiet", "--state", str(rstate), "--out", str(rout)] + \
              [str(bags / f"drive{d}") for d in range(len(self.drives))]
        t = time.monotonic()
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
        if not self.r.check("6 parity: map_scorer replay exits 0", r.returncode == 0,
                            f"{shlex.join(cmd)} ({time.monotonic() - t:.1f} s) " + (r.stdout + r.stderr)[-2000:]):
            return
        rows = {int(row["id"]): row for row in csv.DictReader(open(rout / "scored_map.csv"))}
        self.replay_rows = rows
        self.compare_with_replay("6 parity", rows, self.scored)
        try:
            summ = json.loads((rout / "summary.json").read_text())
        except Exception as e:
            summ = {"error": str(e)}
        sessions = summ.get("sessions")
        self.r.check("6 parity: replay summary has 3 sessions", sessions == 3, f"summary sessions {sessions}")
        info(f"replay summary keys: {sorted(summ)[:30]}")

    def compare_with_replay(self, label: str, rows: dict, scored) -> None:
        """The node's scored map against replay's scored_map.csv, landmark by landmark."""
        node = {l.id: l for l in scored.landmarks}
        self.r.check(f"{label}: same landmark ids", sorted(rows) == sorted(node),
                     f"replay {len(rows)}, node {len(node)}")
        floats = ["score", "spanned_angle_deg", "track_length_m", "detection_area_m2",
                  "possible_spanned_angle_deg", "concentration_ratio", "distance_observed_m",
                  "empirical_probability"]
        floats.append("persistence_probability")
        ints = ["detections", "sessions_observed", "sessions_exposed", "sessions_since_observed"]
        diffs = {k: [] for k in floats + ints + ["x", "y", "cr_x_detections", "kept", "decision"]}
        for i in sorted(set(rows) & set(node)):
            row, l = rows[i], node[i]
            for k in floats:
                a, b = float(row[k]), getattr(l, k)
                if not rel_equal(a, b):
                    diffs[k].append((i, a, b))
            for k in ints:
                if int(row[k]) != getattr(l, k):
                    diffs[k].append((i, int(row[k]), getattr(l, k)))
            for k, b in (("x", l.position.x), ("y", l.position.y),
                         ("cr_x_detections", l.concentration_ratio * l.detections)):
                if not rel_equal(float(row[k]), b):
                    diffs[k].append((i, float(row[k]), b))
            if (row["kept"] == "true") != l.kept:
                diffs["kept"].append((i, row["kept"], l.kept))
            if row["decision"] != self.dec.names.get(l.decision):
                diffs["decision"].append((i, row["decision"], self.dec.names.get(l.decision)))
        self.r.check(f"{label}: replay scores = node scores per id (1e-12 relative)", not diffs["score"],
                     f"{len(diffs['score'])} differ, e.g. (id, replay, node) {diffs['score'][:5]}")
        pred_bad = {k: v for k, v in diffs.items() if k != "score" and v}
        self.r.check(f"{label}: predictors, labels, positions, kept and decisions equal", not pred_bad,
                     "; ".join(f"{k}: {len(v)} differ, e.g. {v[:3]}" for k, v in pred_bad.items()))

    # 7
    def phase_abuse(self):
        if not self.node_alive():
            self.r.check("7 abuse: node running", False)
            return
        drive = make_drive(self.sc, 3, 600)
        known = {l["id"] for l in self.sc["landmarks"]}
        nan_poses = 0
        for k, p in enumerate(drive["poses"]):
            if k % 50 == 25:
                which = (k // 50) % 3
                if which == 0:
                    p[1] = [float("nan"), p[1][1], 0.0]
                elif which == 1:
                    p[1] = [p[1][0], float("inf"), 0.0]
                else:
                    p[2] = [0.0, 0.0, float("nan"), float("nan")]
                nan_poses += 1
        unknown = 0
        empty = 0
        for j, s in enumerate(drive["scans"]):
            if j % 97 == 50:
                s[1].clear()
                empty += 1
            elif j % 15 == 7:
                s[1].append([UNKNOWN_ID + j, 1.0, 2.0, 0.5])
                unknown += 1
        want_matches = match_count(drive, known)
        msgs = self.ros_messages(drive)
        half = len(msgs) // 2
        info(f"abuse drive: {len(drive['poses'])} poses ({nan_poses} non-finite), {len(drive['scans'])} scans "
             f"({empty} empty), {unknown} matches of unknown ids, {want_matches} good matches; publishers "
             f"replaced after message {half}")
        self.publish(msgs[:half], self.args.rate)
        acked = self.wait_acked()
        self.n.destroy_publisher(self.pp)
        self.n.destroy_publisher(self.ps)
        self.make_publishers()
        matched = self.wait_matched([self.pp, self.ps])
        self.spin_for(0.5)
        self.publish(msgs[half:], self.args.rate)
        self.wait_acked()
        intake = self.wait_intake(timeout=120.0)  # no progress for 2 min: a refit under load takes long
        self.r.check("7 abuse: replaced publishers matched and every message arrived", acked and matched and intake,
                     f"acked {acked}, matched {matched}, sent {self.poses_sent}/{self.scans_sent}, diagnostics "
                     f"poses_in {self.diag.get('poses_in')} scans_in {self.diag.get('scans_in')}")
        reply = self.end_session()
        mm = END_RE.search(reply.message) if reply is not None else None
        got = (int(mm.group(1)), int(mm.group(2)), int(mm.group(3))) if mm else None
        want = (len(drive["poses"]) - nan_poses, want_matches, 4)
        self.r.check("7 abuse: end_session success, counts exclude the bad poses and unknown ids",
                     reply is not None and reply.success and got == want,
                     f"want (poses, matches, sessions) {want}; reply {reply.message if reply else None!r}")
        # 100 concurrent prune_map calls. The client's response reader gets depth 1000: with
        # rclpy's default service QoS (KEEP_LAST 10) rclpy itself can lose replies that come
        # faster than it takes them, which says nothing about the node (measured below, INFO).
        # Every prune the node serves publishes ~/pruned_map once: a volatile depth-1000 reader
        # counts them, which tells a request lost on the way in from a reply lost on the way out.
        from map_scorer_msgs.msg import LandmarkMap
        from map_scorer_msgs.srv import PruneMap
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

        deep = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)
        served = [0, None]   # ~/pruned_map publications seen, the last one

        def on_pruned(m):
            served[0] += 1
            served[1] = m
        count_sub = self.n.create_subscription(LandmarkMap, "/map_scorer/pruned_map", on_pruned, deep)
        deep_cli = self.n.create_client(PruneMap, "/map_scorer/prune_map", qos_profile=deep)
        deep_cli.wait_for_service(timeout_sec=10.0)
        self.spin_for(1.0)
        N = len(self.sc["landmarks"])

        def burst(cli, timeout):
            served[0] = 0
            futs = []
            t = time.monotonic()
            for i in range(100):
                req = PruneMap.Request()
                req.mode, req.keep_count = PruneMap.Request.MODE_KEEP_COUNT, 1 + (i * 7) % (N + 20)
                futs.append((req.keep_count, cli.call_async(req)))
            done = self.spin_until(lambda: all(f.done() for _, f in futs), timeout)
            took = time.monotonic() - t
            self.spin_for(1.5)
            res = [(k, f.result() if f.done() else None) for k, f in futs]
            for _, f in futs:
                if not f.done():
                    try:
                        cli.remove_pending_request(f)
                    except Exception:
                        pass
            missing = [i for i, (_, r) in enumerate(res) if r is None]
            self.burst_last = (res[-1][1], served[1])
            return done, took, res, missing, served[0]

        for rnd in (1, 2):   # twice: a burst right after another one is the harder case
            done, took, res, missing, n_served = burst(deep_cli, 30.0)
            ok_n = sum(1 for _, r in res if r is not None and r.success)
            # keep_count k: the best min(k, N) of the N not vanished are kept_score (the
            # coverage floor may keep more).
            right = sum(1 for k, r in res if r is not None and r.success
                        and sum(l.decision == self.dec.KEPT_SCORE for l in r.map.landmarks)
                        == min(k, sum(not vanished(l) for l in r.map.landmarks))
                        and r.kept_count == sum(l.kept for l in r.map.landmarks))
            self.r.check(f"7 abuse: burst {rnd}: 100 concurrent prune_map calls all answered with success",
                         done and ok_n == 100,
                         f"{ok_n}/100 success, {len(missing)} unanswered (request #s {missing[:40]}), "
                         f"{took:.1f} s; {n_served} ~/pruned_map publications (coalesced)")
            self.r.check(f"7 abuse: burst {rnd}: each reply has min(keep_count, N not vanished) kept_score and kept_count "
                         "its kept", right == ok_n, f"{right}/{ok_n} right")
            # Publications coalesce (only the newest waiting one is sent), so fewer than 100
            # come; the last one must be the last request's selection.
            r_last, last = self.burst_last
            want_last = r_last.kept_count if r_last is not None else None
            self.r.check(f"7 abuse: burst {rnd}: the ~/pruned_map left latched is the last request's selection",
                         1 <= n_served <= 100 and last is not None and len(last.landmarks) == want_last,
                         f"{n_served} publications during the burst; the last has "
                         f"{len(last.landmarks) if last is not None else None} landmarks, the last reply's "
                         f"kept_count {want_last}")
            self.r.check(f"7 abuse: burst {rnd}: node still up", self.node_alive(), f"rc {self.node_proc.poll()}")
        done, took, res, missing, n_served = burst(self.prune_cli, 20.0)
        info(f"the same burst with rclpy's default service QoS (KEEP_LAST 10): {100 - len(missing)}/100 answered "
             f"within {took:.1f} s; {n_served} ~/pruned_map publications (coalesced)")
        self.n.destroy_subscription(count_sub)
        self.n.destroy_client(deep_cli)
        n0 = self.diag_count

        def diag_ok():
            return (self.diag_count > n0 and self.diag.get("drops.non_finite") == str(nan_poses)
                    and self.diag.get("drops.unknown_id") == str(unknown))
        ok = self.spin_until(diag_ok, 10.0)
        self.r.check(f"7 abuse: /diagnostics drops.non_finite = {nan_poses}, drops.unknown_id = {unknown}", ok,
                     f"diagnostics {self.diag}")
        self.r.check("7 abuse: /diagnostics sessions_completed 4", self.diag.get("sessions_completed") == "4",
                     f"{self.diag.get('sessions_completed')}")

    # 8: SIGINT during a drive, and the node started again on the same topics while the drive
    # goes on, as a supervisor (launch's respawn) would
    def phase_sigint(self):
        if not self.node_alive():
            self.r.check("8 sigint: node running", False)
            return
        self.sigint_while_starting()
        if getattr(self, "pm", None) is None:
            self.r.check("8 sigint: phase 1-3's prior map publisher", False)
            return
        msgs = self.ros_messages(make_drive(self.sc, 4, 2000))
        f = self.restart_during_drive(msgs, signal.SIGINT, self.state)
        rc, exited = f["rc"], f["exited"]
        self.r.check("8 sigint during a drive: node exits 0 within 10 s", rc == 0 and exited is not None
                     and exited < 10.0, f"SIGINT after message {f['i_signal']} of {len(msgs)}; rc {rc} after "
                     f"{exited} s\n{self.log_tail(8)}")
        # A participant that exits cleanly disposes its endpoints; else peers keep them matched
        # until its lease runs out (and keep sending to them).
        self.r.check(f"8 sigint: the exited node's subscriptions leave the graph within {GOODBYE_S:.0f} s of its exit",
                     f["linger"] is not None and f["linger"] <= GOODBYE_S,
                     f"gone {f['linger']} s after the exit (None: still there {f['watched']:.1f} s after it)")
        n_after_sigint = f["sessions_after_exit"]
        self.r.check("8 sigint: state holds 5 sessions (3 drives, abuse, the interrupted one)",
                     n_after_sigint == 5 and not f["in_progress"], f"state inspect: sessions {n_after_sigint}, "
                     f"in progress {f['in_progress']}")
        self.r.check(f"8 restart: started again {RESTART_DELAY_S:.0f} s after the exit, subscriptions matched "
                     "within 5 s of the exit, prior map taken",
                     f["matched"] is not None and f["matched"] < 5.0 and int(self.diag.get("prior_maps_in", "0")) >= 1
                     and self.node_alive(), f"matched {f['matched']} s after the exit; diagnostics {self.diag}")
        prev = n_after_sigint if n_after_sigint is not None else 5
        self.r.check("8 restart: /diagnostics sessions_completed = sessions in the state",
                     self.diag.get("sessions_completed") == str(prev), f"{self.diag.get('sessions_completed')} vs {prev}")
        reply = self.end_session()
        mm = END_RE.search(reply.message) if reply is not None else None
        used, sessions = (int(mm.group(2)), int(mm.group(3))) if mm else (None, None)
        self.spin_for(1.2)
        self.r.check(f"8 restart: every scan published after the new node's subscriptions matched is used but those "
                     f"within the first reorder horizon ({LATE_POSE_WAIT_S:.0f} s); end_session success, 6 sessions",
                     reply is not None and reply.success and sessions == 6 and used is not None
                     and f["matches_after_horizon"] <= used <= f["matches_after_start"],
                     f"matches used {used}; published after the match {f['matches_after_match']} in "
                     f"{f['scans_after_match']} scans, of them after the first horizon {f['matches_after_horizon']} in "
                     f"{f['scans_after_horizon']} scans; since the restart {f['matches_after_start']}; reply "
                     f"{reply.message if reply else None!r}; diagnostics drops "
                     f"{[(k, v) for k, v in self.diag.items() if k.startswith('drops.') and v != '0']}")
        subs = self.latched_subscribe()
        ok = self.spin_until(lambda: any(m.session_count == 6 for m in self.latched["scored"]), 20.0)
        self.r.check("8 restart: ~/scored_map session_count = previous (4) + 2", ok,
                     f"late joiner's samples: session_count {[m.session_count for m in self.latched['scored']]}")
        self.drop_subs(subs)
        self.stop_node("8 restart")
        r = subprocess.run([self.bin, "state", "inspect", str(self.state)], capture_output=True, text=True, timeout=60)
        m = re.search(r"^sessions: (\d+)", r.stdout, re.MULTILINE)
        self.r.check("8 state inspect: 6 sessions", m is not None and int(m.group(1)) == 6,
                     f"sessions {m.group(1) if m else None}")

    def restart_during_drive(self, msgs, sig, state: Path, topics=NODE_SUBSCRIBES, extra: list[str] | None = None,
                             speed: float = RESTART_SPEED, after_speed: float = RESTART_AFTER_SPEED,
                             after_s: float = RESTART_AFTER_S, watch_s: float = GOODBYE_S) -> dict:
        """Publishes `msgs` (self.pp, self.ps on `topics`) `speed` times faster than their stamps
        (`after_speed` times once the new node has matched); 1 s in, sends `sig` to the running
        node and, RESTART_DELAY_S after it has exited, starts it again on `state` with `extra`
        while the drive goes on (the prior map on self.pm is
        published again once the new node has matched); stops at a pose `after_s` (wall) after
        the new node's subscriptions matched. Timings in s from the old node's exit: `exited`
        (from the signal), `linger` (until none of the old node's subscriptions is in the graph,
        None if not within `watch_s`), `matched`; the matches and scans published after the
        restart, after the match and after the first reorder horizon past the match."""
        old = {t: {bytes(i.endpoint_gid) for i in self.n.get_subscriptions_info_by_topic(t)} for t in topics}
        p = self.node_proc
        stamps = [m.header.stamp.sec * NS + m.header.stamp.nanosec for _, m in msgs]
        f = {"rc": None, "exited": None, "linger": None, "matched": None, "sessions_after_exit": None,
             "in_progress": None, "i_signal": None, "i_start": None, "i_match": None, "watched": 0.0}
        t0, i0, pace = time.monotonic(), 0, speed
        t_sig = t_exit = t_poll = None
        stop_at = len(msgs)
        for i, (kind, m) in enumerate(msgs):
            now = time.monotonic()
            delay = t0 + (stamps[i] - stamps[i0]) / NS / pace - now
            if delay > 0:
                time.sleep(delay)
                now = time.monotonic()
            if t_sig is None and now - t0 >= 1.0:
                p.send_signal(sig)
                t_sig, f["i_signal"] = now, i
            if t_sig is not None and (t_poll is None or now - t_poll >= 0.02):
                t_poll = now
                if t_exit is None and p.poll() is not None:
                    t_exit, f["rc"], f["exited"] = now, p.returncode, round(now - t_sig, 3)
                    r = subprocess.run([self.bin, "state", "inspect", str(state)], capture_output=True, text=True,
                                       timeout=60)
                    n = re.search(r"^sessions: (\d+)", r.stdout, re.MULTILINE)
                    f["sessions_after_exit"] = int(n.group(1)) if n else None
                    f["in_progress"] = "in progress" in r.stdout
                    now = time.monotonic()
                if t_exit is not None and f["linger"] is None and now - t_exit <= watch_s:
                    f["watched"] = now - t_exit
                    gids = {t: {bytes(x.endpoint_gid) for x in self.n.get_subscriptions_info_by_topic(t)}
                            for t in topics}
                    if not any(gids[t] & old[t] for t in topics):
                        f["linger"] = round(now - t_exit, 3)
                if t_exit is not None and f["i_start"] is None and now - t_exit >= RESTART_DELAY_S:
                    self.start_node(state, extra)
                    f["i_start"] = i
                elif f["i_start"] is not None and f["i_match"] is None:
                    gids = {t: {bytes(x.endpoint_gid) for x in self.n.get_subscriptions_info_by_topic(t)}
                            for t in topics}
                    if all(gids[t] - old[t] for t in topics):
                        f["i_match"], f["matched"] = i, round(now - t_exit, 3)
                        stop_at = min(i + int(after_s * after_speed * 30), len(msgs))
                        t0, i0, pace = now, i, after_speed
                        self.pm.publish(self.map_msg(self.sc["landmarks"], self.map_stamp))
            if i >= stop_at and kind == 0 and msgs[i - 1][0] == 1:
                (self.pp if kind == 0 else self.ps).publish(m)
                stop_at = i + 1
                break
            (self.pp if kind == 0 else self.ps).publish(m)
        sent = msgs[:stop_at]
        f["old_gids"], f["t_exit"] = old, t_exit

        def tally(frm: int | None, since: int | None = None):
            if frm is None:
                return None, None
            scans = [m for k, (kind, m) in enumerate(sent) if kind == 1 and k >= frm
                     and (since is None or stamps[k] >= since)]
            return len(scans), sum(len(m.matches) for m in scans)
        i_match = f["i_match"]
        horizon = stamps[i_match] + int(LATE_POSE_WAIT_S * NS) if i_match is not None else None
        f["scans_after_start"], f["matches_after_start"] = tally(f["i_start"])
        f["scans_after_match"], f["matches_after_match"] = tally(i_match)
        f["scans_after_horizon"], f["matches_after_horizon"] = tally(i_match, horizon)
        # Until the new node has taken all it was sent after the match, or two fresh /diagnostics
        # show it has stopped taking (a busy worker holds inputs back and sends none); first past
        # the old node's /diagnostics still queued here.
        from rclpy.duration import Duration

        for pub in (self.pp, self.ps):
            pub.wait_for_all_acked(Duration(seconds=5.0))
        self.spin_for(0.5)
        self.diag = {}
        want = stop_at - (i_match if i_match is not None else stop_at)

        def taken():
            return int(self.diag.get("poses_in", "0")) + int(self.diag.get("scans_in", "0"))
        n, last, end = self.diag_count, None, time.monotonic() + 120.0
        while taken() < want and time.monotonic() < end:
            self.spin_for(0.2)
            if self.diag_count >= n + 2:
                if taken() == last:
                    break
                last, n = taken(), self.diag_count
        return f

    # 9: the parity bags played into a node by an rclpy bag player, with /clock and use_sim_time
    def phase_bag_play(self):
        self.bag_play("9 bag play")

    # 9b: the same bags at the same rate into a node made slow on purpose (a delay per input
    # item in its worker): falling behind must cost latency, never data
    def phase_slow_node(self):
        delay = self.args.slow_delay_ms
        self.bag_play("9b slow node", env_extra={"MAP_SCORER_TEST_WORK_DELAY_MS": str(delay)},
                      expect_lag=True)

    def replay_drops(self) -> dict | None:
        try:
            summ = json.loads((self.work / "replay_out" / "summary.json").read_text())
            return {k: int(v) for k, v in summ["drops"].items()}
        except Exception:
            return None

    def bag_play(self, label: str, env_extra: dict[str, str] | None = None, expect_lag: bool = False):
        from map_scorer_msgs.msg import LandmarkMap, MatchedLandmarks, ScoredMap
        from geometry_msgs.msg import PoseWithCovarianceStamped
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock
        from rosbags.rosbag2 import Reader

        rows = getattr(self, "replay_rows", None)
        if rows is None:
            self.r.check(f"{label}: needs phase 6's bags and replay", False)
            return
        if self.node_proc is not None:
            self.stop_node(f"{label}: previous node")
        if getattr(self, "pm", None) is not None:
            self.n.destroy_publisher(self.pm)
            self.pm = None
        tag = label.split()[0].replace("#", "_")
        state = self.work / ("state_" + tag)
        if state.exists():
            import shutil

            shutil.rmtree(state)
        # publish_period_s: the scored map is also republished during each session, with the
        # model in force applied to the accumulators as they stand.
        # (publish_period_s counts node clock: here the bags' time, 100 s per drive.)
        # The inputs are remapped to topics no earlier node read: the stopped node's readers
        # linger in discovery for ~45 s (the known rustdds defect of phase 8), and a reliable
        # Fast DDS writer still matched to them delays what reaches the new node.
        play = {TOPIC_POSE: "/play/pose", TOPIC_MATCHES: "/play/matched_landmarks", TOPIC_MAP: "/play/landmarks"}
        play = {t: f"{to}_{tag}" for t, to in play.items()}
        self.start_node(state, ["-p", "use_sim_time:=true", "-p", "publish_period_s:=5.0"]
                        + [a for t, to in play.items() for a in ("-r", f"{t}:={to}")], env_extra=env_extra)
        if not hasattr(self, "end_cli"):
            self.make_clients()
        # What `ros2 bag play --clock` does: the recorded bytes, published as they are, with
        # /clock (best effort, depth 1, as rclcpp's ClockQoS) carrying the bag's time.
        clock = self.n.create_publisher(Clock, "/clock", QoSProfile(
            depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.BEST_EFFORT))
        pmap = self.n.create_publisher(LandmarkMap, play[TOPIC_MAP], self.qos_latched)
        ppose = self.n.create_publisher(PoseWithCovarianceStamped, play[TOPIC_POSE], self.qos_input)
        pscan = self.n.create_publisher(MatchedLandmarks, play[TOPIC_MATCHES], self.qos_input)
        pubs = {TOPIC_POSE: ppose, TOPIC_MATCHES: pscan, TOPIC_MAP: pmap}
        ok = self.spin_until(lambda: (NODE, "/") in self.n.get_node_names_and_namespaces(), 30.0)
        ok = ok and self.wait_matched([ppose, pscan, pmap], 20.0)
        self.spin_for(0.5)
        live: list = []
        live_sub = self.n.create_subscription(ScoredMap, "/map_scorer/scored_map", live.append, self.qos_latched_in)
        bags = sorted((self.work / "bags").glob("drive*"))
        t0, sent, last_clock = time.monotonic(), 0, None
        for bag in bags:
            with Reader(bag) as reader:
                for conn, t, raw in reader.messages():
                    pub = pubs.get(conn.topic)
                    if pub is None:
                        continue
                    if last_clock is None or t - last_clock >= 25_000_000:
                        c = Clock()
                        c.clock.sec, c.clock.nanosec = t // NS, t % NS
                        clock.publish(c)
                        last_clock = t
                    if sent % 20 == 0:
                        delay = t0 + sent / self.args.rate - time.monotonic()
                        if delay > 0:
                            time.sleep(delay)
                    pub.publish(bytes(raw))
                    sent += 1
                    if sent % 200 == 0:
                        self.ex.spin_once(timeout_sec=0)
                    if pub is ppose:
                        self.poses_sent += 1
                    elif pub is pscan:
                        self.scans_sent += 1
                    elif conn.topic == TOPIC_MAP:
                        self.spin_for(0.3)   # the map before the drive, as a latched topic would be
        info(f"{label}: {len(bags)} bags, {sent} messages in {time.monotonic() - t0:.1f} s with /clock")
        from rclpy.duration import Duration

        acked = all(p.wait_for_all_acked(Duration(seconds=10.0)) for p in (ppose, pscan))
        intake = self.wait_intake(timeout=120.0)  # no progress for 2 min: a refit under load takes long
        reply = self.end_session()
        self.r.check(f"{label}: every message acknowledged and taken, end_session success",
                     ok and acked and intake and reply is not None and reply.success,
                     f"matched {ok}, acked {acked}, intake {intake}; diagnostics {self.diag}; "
                     f"reply {reply.message if reply else None!r}")
        # No drops but those replay also counts, whatever the lag.
        node_drops = {k[len("drops."):]: int(v) for k, v in self.diag.items() if k.startswith("drops.")}
        want = self.replay_drops()
        lag = {k: self.diag.get(k) for k in ("scan_latency_p50_ms", "scan_latency_p99_ms",
                                              "queue_peak.pose", "queue_peak.matches")}
        info(f"{label}: lag absorbed {lag}")
        if want is not None:
            self.r.check(f"{label}: the node drops what replay drops, no more",
                         all(node_drops.get(k, 0) == want.get(k, 0) for k in set(want) | set(node_drops)),
                         f"node {node_drops}, replay {want}")
        if expect_lag:
            p99 = float(self.diag.get("scan_latency_p99_ms", "0") or 0)
            self.r.check(f"{label}: the node really fell behind (scan latency p99 > 1 s)", p99 > 1000.0,
                         f"{lag}")
        got: list = []
        sub = self.n.create_subscription(ScoredMap, "/map_scorer/scored_map", got.append, self.qos_latched_in)
        done = self.spin_until(lambda: (m := whole_map(got)) is not None and m.session_count == 3, 30.0)
        sm = whole_map(got)
        if self.r.check(f"{label}: the node's scored map has the bags' 3 sessions", done,
                        f"session_count {sm.session_count if sm else None}"):
            self.compare_with_replay(label, rows, sm)
            st = sm.header.stamp.sec * NS + sm.header.stamp.nanosec
            self.r.check(f"{label}: the map is stamped in bag time (use_sim_time)",
                         T0 <= st <= (last_clock or 0) + NS, f"stamp {st}, last /clock {last_clock}")
        self.n.destroy_subscription(sub)
        self.spin_for(1.0)
        maps = all_whole_maps(live)
        totals = [(m.session_count, sum(l.detections for l in m.landmarks)) for m in maps]
        # session_count k -> total detections when session k ended (the first, smallest map of
        # that count; the live ones during session k+1 come after it, with more detections)
        ends: dict = {}
        for sc_, tot in totals:
            ends[sc_] = min(ends.get(sc_, tot), tot)
        mid = [(sc_, tot) for sc_, tot in totals if sc_ in ends and sc_ + 1 in ends
               and ends[sc_] < tot < ends[sc_ + 1]]
        self.r.check(f"{label}: publish_period_s republishes ~/scored_map during a session, the running "
                     "session's detections scored by the model in force", bool(mid),
                     f"{len(maps)} whole maps (session_count, total detections): {totals[:30]}")
        self.n.destroy_subscription(live_sub)
        for p in (clock, pmap, ppose, pscan):
            self.n.destroy_publisher(p)
        self.stop_node(label)

    # 10: the selection in force is re-applied at a session end and survives a restart (its
    # own state; fresh input topics per node start, as in phase 9)
    def phase_sticky_restart(self):
        from map_scorer_msgs.msg import ScoredMap
        from map_scorer_msgs.srv import PruneMap

        R, K = PruneMap.Request, 30
        if self.node_proc is not None:
            self.stop_node("10: previous node")
        self.ensure_clients()
        state = self.fresh_state("state_10")
        self.start_node(state, self.use_inputs("sticky_a"))
        if not self.send_prior_map(self.sc["landmarks"], "10 sticky restart", topic=self.map_topic):
            return
        drives = [make_drive(self.sc, d, 1000) for d in range(3)]
        if any(self.drive_session(f"10 drive {d}", drives[d]) is None for d in (0, 1)):
            return
        self.ensure_latched()
        now = self.prune_ok("10 mode unchanged (the map to pin from)", mode=R.MODE_UNCHANGED)
        if now is None:
            return
        order = ranked(now.map.landmarks)
        keep, drop = {order[-1]}, {order[0]}
        sel = self.prune_ok(f"10 keep_count {K}, keep_ids {sorted(keep)}, drop_ids {sorted(drop)}",
                            mode=R.MODE_KEEP_COUNT, keep_count=K, keep_ids=sorted(keep), drop_ids=sorted(drop))
        if sel is None:
            return
        self.check_best(f"10 keep_count {K} with pins", sel.map, K, keep, drop)
        reply = self.drive_session("10 drive 2 with the selection in force", drives[2])
        ended = self.newest_scored(self.latched["scored"], lambda m: m.session_count == 3)
        if reply is None or not self.r.check("10 session end: ~/scored_map republished with 3 sessions",
                                             ended is not None):
            return
        self.check_best("10 session end: the selection in force re-applied to the new scores", ended, K, keep, drop)
        mm = END_RE.search(reply.message)
        n_kept = sum(l.kept for l in ended.landmarks)
        self.r.check("10 session end: end_session's landmarks kept = the latched map's kept",
                     mm is not None and int(mm.group(4)) == n_kept, f"{reply.message!r}; latched kept {n_kept}")
        self.release_latched()
        self.stop_node("10 first node")
        # A late joiner made before the restart: the first map it gets is the restarted node's first.
        got: list = []
        sub = self.n.create_subscription(ScoredMap, "/map_scorer/scored_map", got.append, self.qos_latched_in)
        t = time.monotonic()
        self.start_node(state, self.use_inputs("sticky_b"))
        first = all_whole_maps(got)[0] if self.newest_scored(got, lambda m: True) is not None else None
        info(f"MEASURE first ~/scored_map {time.monotonic() - t:.2f} s after the restart was started")
        scores_same = first is not None and all(
            rel_equal(a.score, b.score) for a, b in zip(sorted(first.landmarks, key=lambda l: l.id),
                                                        sorted(ended.landmarks, key=lambda l: l.id)))
        if self.r.check("10 restart: the first ~/scored_map has the decisions and scores from before the stop",
                        first is not None and first.session_count == 3 and decisions(first) == decisions(ended)
                        and scores_same,
                        f"session_count {first.session_count}, {self.dec.counts(first.landmarks)}; scores equal "
                        f"{scores_same}" if first is not None else f"no whole map ({len(got)} samples)"):
            self.check_best("10 restart: the first map", first, K, keep, drop)
        self.check_selection_line("10 restart", state, f"mode keep_count {K}; 1 pinned kept, 1 pinned dropped")
        self.ensure_latched()
        again = self.prune_ok("10 restart: mode unchanged", mode=R.MODE_UNCHANGED)
        if again is not None and first is not None:
            self.r.check("10 restart: prune_map serves the stored selection (same decisions)",
                         decisions(again.map) == decisions(first), f"{self.dec.counts(again.map.landmarks)}")
        self.release_latched()
        self.n.destroy_subscription(sub)
        self.stop_node("10 restarted node")

    # 11: ~/save_map's GeoJSON, which needs map_origin_lat/lon (node starts with parameters)
    def phase_save_formats(self):
        from map_scorer_msgs.msg import ScoredMap

        if self.node_proc is not None:
            self.stop_node("11: previous node")
        self.ensure_clients()
        state = self.fresh_state("state_11")
        out = self.work / "save_11"
        if out.exists():
            import shutil

            shutil.rmtree(out)
        formats = ["-p", "save_map_formats:=csv,geojson"]
        self.start_node(state, self.use_inputs("geo_a") + formats)
        if not self.send_prior_map(self.sc["landmarks"], "11 save_map formats", topic=self.map_topic):
            return
        if any(self.drive_session(f"11 drive {d}", make_drive(self.sc, d, 800)) is None for d in (0, 1)):
            return
        resp = self.save_map(str(out / "no_origin"))
        self.r.check("11 geojson without map_origin_lat/lon: success false, the message names the origin "
                     "parameters, nothing written", resp is not None and not resp.success
                     and "map_origin_lat" in resp.message and "map_origin_lon" in resp.message and not resp.files
                     and not list((out / "no_origin").glob("*")),
                     f"{resp.message!r}, files {list(resp.files)}" if resp else "no reply")
        self.stop_node("11 node without an origin")
        got: list = []
        sub = self.n.create_subscription(ScoredMap, "/map_scorer/scored_map", got.append, self.qos_latched_in)
        self.start_node(state, self.use_inputs("geo_b") + formats
                        + ["-p", f"map_origin_lat:={ORIGIN_LAT}", "-p", f"map_origin_lon:={ORIGIN_LON}"])
        scored = self.newest_scored(got, lambda m: m.session_count == 2)
        if not self.r.check("11 restarted with an origin: ~/scored_map of the 2 sessions", scored is not None,
                            f"{len(got)} samples"):
            return
        where = out / "with_origin"
        resp = self.save_map(str(where))
        names = ["pruned_map.csv", "pruned_map.geojson", "scored_map.geojson"]
        if not self.r.check("11 save_map with an origin: success, pruned_map.csv, pruned_map.geojson and "
                            "scored_map.geojson listed and written",
                            resp is not None and resp.success and sorted(resp.files) == [str(where / n) for n in names]
                            and sorted(p.name for p in where.iterdir()) == names,
                            f"{resp.message!r}, files {list(resp.files)}" if resp else "no reply"):
            return
        self.check_csv("11 save_map with an origin", where / "pruned_map.csv", scored)
        self.check_geojson("11 pruned_map.geojson", where / "pruned_map.geojson",
                           [l for l in scored.landmarks if l.kept])
        self.check_geojson("11 scored_map.geojson", where / "scored_map.geojson", scored.landmarks)
        self.n.destroy_subscription(sub)
        self.stop_node("11 node with an origin")

    def check_geojson(self, label: str, path: Path, landmarks) -> None:
        """An RFC 7946 FeatureCollection with one Point per landmark, [lon, lat] at the landmark's
        east-north-up position from the origin (to 0.5 m: local radii of curvature, exact enough
        for a 1 km map), properties id, class, score, kept, decision as scored."""
        try:
            doc = json.loads(path.read_text())
            features = doc["features"]
        except Exception as e:
            self.r.check(f"{label}: parses as JSON with features", False, f"{type(e).__name__}: {e}")
            return
        by_id = {l.id: l for l in landmarks}
        ids = [f.get("properties", {}).get("id") for f in features]
        self.r.check(f"{label}: a FeatureCollection of Points, one feature per landmark",
                     doc.get("type") == "FeatureCollection" and sorted(ids) == sorted(by_id)
                     and all(f.get("type") == "Feature" and f["geometry"]["type"] == "Point" for f in features),
                     f"type {doc.get('type')}, {len(features)} features for {len(by_id)} landmarks")
        lat0 = math.radians(ORIGIN_LAT)
        w = 1.0 - WGS84_E2 * math.sin(lat0) ** 2
        north_m = WGS84_A * (1.0 - WGS84_E2) / w ** 1.5      # metres per radian of latitude
        east_m = WGS84_A / math.sqrt(w) * math.cos(lat0)       # metres per radian of longitude
        classes = {CLASS_POLE: "pole", CLASS_CORNER: "corner"}
        worst, bad = 0.0, []
        for f in features:
            props, l = f["properties"], by_id.get(f["properties"].get("id"))
            if l is None:
                continue
            lon, lat = f["geometry"]["coordinates"]
            e = math.radians(lon - ORIGIN_LON) * east_m
            n = math.radians(lat - ORIGIN_LAT) * north_m
            worst = max(worst, math.hypot(e - l.position.x, n - l.position.y))
            score = props.get("score")
            want = {"class": classes.get(l.landmark_class), "kept": l.kept, "decision": self.dec.names[l.decision]}
            if {k: props.get(k) for k in want} != want or not (
                    rel_equal(score, l.score) if score is not None else not math.isfinite(l.score)):
                bad.append((l.id, props))
        self.r.check(f"{label}: coordinates [lon, lat] within 0.5 m of the map-frame positions", worst < 0.5,
                     f"worst {worst:.3f} m")
        self.r.check(f"{label}: properties class, score, kept, decision as in ~/scored_map", not bad, f"{bad[:3]}")

    # 12: localiser_map_topic: a landmark outside the localiser's map gets no exposure while that
    # map is in force (the same drives into a node without the parameter are the control)
    def tf_params(self) -> list[str]:
        """The node's parameters of phase 13 (and the replay's, as a file)."""
        return ["-p", "pose_source:=tf", "-p", "sensors:=[camera]",
                "-p", f"camera.fov_deg:={CAMERA_FOV_DEG}", "-p", f"camera.range_m:={CAMERA_RANGE_M}"]

    # 13
    def phase_tf_only(self):
        """A localiser that publishes only /tf, /tf_static and its matches in a camera frame
        (no pose topic): the node (pose_source tf, the camera's mount from /tf_static) scores
        as `map_scorer replay` of a bag of the same messages does."""
        from map_scorer_msgs.msg import MatchedLandmark, MatchedLandmarks, ScoredMap
        from tf2_msgs.msg import TFMessage

        label = "13 tf only"
        if self.node_proc is not None:
            self.stop_node(f"{label}: previous node")
        self.ensure_clients()
        remaps = self.use_inputs("tfonly")
        self.start_node(self.fresh_state("state_tfonly"), remaps + self.tf_params())
        if not self.send_prior_map(self.sc["landmarks"], label, topic=self.map_topic, without_pose=True):
            return
        got: list = []
        sub = self.n.create_subscription(ScoredMap, "/map_scorer/scored_map", got.append, self.qos_latched_in)
        tf_pub = self.n.create_publisher(TFMessage, "/tf", self.qos_input)
        static_pub = self.n.create_publisher(TFMessage, "/tf_static", self.qos_latched)
        self.r.check(f"{label}: the node subscribes to /tf and /tf_static",
                     self.wait_matched([tf_pub, static_pub], 20.0))

        first = self.drives[0]["poses"][0][0]
        static_pub.publish(tf_rclpy(first, [("base_link", "camera", *CAMERA_MOUNT)]))
        self.spin_for(1.0)
        static_pub.publish(tf_rclpy(first, [("base_link", "camera", *CAMERA_MOUNT)]))
        scored = None
        scans = 0
        for d, drive in enumerate(self.drives):
            msgs = []
            for stamp, kind, e in tf_events(drive):
                if kind == 0:
                    msgs.append((tf_pub, tf_rclpy(stamp, e)))
                else:
                    m = MatchedLandmarks()
                    m.header.frame_id = "camera"
                    m.header.stamp.sec, m.header.stamp.nanosec = stamp // NS, stamp % NS
                    for lid, x, y, z in e:
                        ml = MatchedLandmark()
                        ml.landmark_id = lid
                        ml.observed.x, ml.observed.y, ml.observed.z = x, y, z
                        m.matches.append(ml)
                    msgs.append((self.ps, m))
                    scans += 1
            self.publish_paced(msgs)
            taken = self.spin_until(lambda: self.diag.get("scans_in") == str(scans), 120.0)
            self.r.check(f"{label}: drive {d}: every scan placed through the tree and taken",
                         taken and self.diag.get("no_transform") == "0" and self.diag.get("poses_in") == "0",
                         f"sent {scans} scans; diagnostics scans_in {self.diag.get('scans_in')}, no_transform "
                         f"{self.diag.get('no_transform')}, transforms_in {self.diag.get('transforms_in')}, "
                         f"poses_in {self.diag.get('poses_in')}")
            reply = self.end_session()
            if not self.r.check(f"{label}: drive {d}: end_session success", reply is not None and reply.success,
                                f"reply {reply}"):
                return
            scored = self.newest_scored(got, lambda m, n=d + 1: m.session_count == n)
        self.n.destroy_subscription(sub)
        self.n.destroy_publisher(tf_pub)
        self.n.destroy_publisher(static_pub)
        self.stop_node(label)
        if not self.r.check(f"{label}: ~/scored_map after the last session", scored is not None):
            return
        # The same messages in bags, replayed with the same parameters.
        scen = {"landmarks": self.sc["landmarks"], "map_stamp": T0 - NS, "drives": self.drives, "tf": True}
        sfile = self.work / "scenario_tf.json"
        sfile.write_text(json.dumps(scen))
        bags = self.work / "bags_tf"
        r = subprocess.run([self.args.tools_python, str(Path(__file__).resolve()), "--write-bags", str(sfile),
                            str(bags)], capture_output=True, text=True, timeout=300)
        if not self.r.check(f"{label}: rosbags writes the tf bags", r.returncode == 0, (r.stdout + r.stderr)[-2000:]):
            return
        params = self.work / "tf_params.yaml"
        params.write_text("map_scorer:\n  ros__parameters:\n    pose_source: tf\n    sensors: [camera]\n"
                          f"    camera:\n      fov_deg: {CAMERA_FOV_DEG}\n      range_m: {CAMERA_RANGE_M}\n")
        rstate, rout = self.fresh_state("replay_state_tf"), self.fresh_state("replay_out_tf")
        cmd = [self.bin, "replay", "--quiet", "--params-file", str(params), "--state", str(rstate),
               "--out", str(rout)] + [str(bags / f"drive{d}") for d in range(len(self.drives))]
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
        if not self.r.check(f"{label}: map_scorer replay of the tf bags exits 0", r.returncode == 0,
                            f"{shlex.join(cmd)} " + (r.stdout + r.stderr)[-2000:]):
            return
        rows = {int(row["id"]): row for row in csv.DictReader(open(rout / "scored_map.csv"))}
        self.compare_with_replay(label, rows, scored)
        summ = json.loads((rout / "summary.json").read_text())
        self.r.check(f"{label}: replay placed every scan (no_transform 0)",
                     summ.get("messages", {}).get("no_transform") == 0, f"{summ.get('messages')}")

    def detections_params(self) -> list[str]:
        """The node's parameters of phase 14 (and the replay's, as a file): phase 13's, and the
        node's own association of a Detection3DArray detector's output."""
        return self.tf_params() + [
            "-p", "association_source:=detections", "-p", f"detections_topic:={TOPIC_OBJECTS}",
            "-p", "detections_type:=vision_msgs/msg/Detection3DArray",
            "-p", "detection_classes:=[street_light=pole, building_corner=corner]"]

    def compare_recorded_associations(self, label: str, bag: Path, recorded: list):
        """Replay's output bag records ~/matched_landmarks as the node published them: the
        same scans in order, in the camera frame, the same landmarks and positions."""
        out = self.work / "replayed_matches.json"
        r = subprocess.run([self.args.tools_python, str(Path(__file__).resolve()), "--read-matches",
                            str(bag), str(out)], capture_output=True, text=True, timeout=300)
        if not self.r.check(f"{label}: rosbags reads replay's ~/matched_landmarks", r.returncode == 0,
                            (r.stdout + r.stderr)[-2000:]):
            return
        replayed = json.loads(out.read_text())
        live = [scan for drive in recorded for scan in drive]
        frames = sorted({f for _, f, _ in replayed})
        same = len(replayed) == len(live) and all(
            rs == ls and len(rm) == len(lm) and all(
                a[0] == b[0] and all(abs(p - q) <= 1e-12 for p, q in zip(a[1:], b[1:]))
                for a, b in zip(rm, lm))
            for (rs, _, rm), (ls, lm) in zip(replayed, live))
        first_diff = next((i for i, ((rs, _, rm), (ls, lm)) in enumerate(zip(replayed, live))
                           if rs != ls or [m[0] for m in rm] != [m[0] for m in lm]), None)
        self.r.check(f"{label}: replay's bag records ~/matched_landmarks as the node published them",
                     same and frames == ["camera"],
                     f"{len(replayed)} recorded, {len(live)} published; frames {frames}; "
                     f"first differing scan {first_diff}")

    # 14
    def phase_detections(self):
        """A localiser that publishes only /tf and /tf_static, and a detector that publishes
        vision_msgs/Detection3DArray in the camera frame: the node associates the detections
        itself (pose from the tree, the camera's mount from /tf_static) and publishes its
        associations on ~/matched_landmarks. Its scores equal `map_scorer replay`'s of a bag of
        the same messages, and those of a bag of the associations it published as the
        localiser's MatchedLandmarks.

        One pole the drives detect is left out of the node's map: its detections, which no
        landmark takes, make a candidate that ~/candidate_map proposes after the three drives
        (as replay's candidate_map.csv does, id for id); prune_map's accept_ids adds it to
        ~/pruned_map, and an unknown candidate id is refused, named."""
        from map_scorer_msgs.msg import LandmarkMap, MatchedLandmarks, ScoredMap
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from tf2_msgs.msg import TFMessage
        from vision_msgs.msg import Detection3D, Detection3DArray, ObjectHypothesisWithPose

        label = "14 detections"
        if self.node_proc is not None:
            self.stop_node(f"{label}: previous node")
        self.ensure_clients()
        remaps = self.use_inputs("detections")
        objects_topic = f"/detections{TOPIC_OBJECTS}"
        params = [a.replace(f"detections_topic:={TOPIC_OBJECTS}", f"detections_topic:={objects_topic}")
                  for a in self.detections_params()]
        self.start_node(self.fresh_state("state_detections"), remaps + params)
        # The new pole: a persistent pole that every drive detects often, absent from the map.
        per_drive = [collections.Counter(m[0] for _, kind, e in tf_events(drive) if kind == 1 for m in e)
                     for drive in self.drives]
        transient = set(self.sc["transient"])
        new_pole = max((l for l in self.sc["landmarks"]
                        if l["cls"] == CLASS_POLE and l["id"] not in transient and self.sc["missing"][l["id"]] < 0
                        and min(c[l["id"]] for c in per_drive) >= 10),
                       key=lambda l: (self.sc["p"][l["id"]], -l["id"]))
        node_map = [l for l in self.sc["landmarks"] if l["id"] != new_pole["id"]]
        info(f"{label}: landmark {new_pole['id']} left out of the map, detected "
             f"{[c[new_pole['id']] for c in per_drive]} times in the drives")
        if not self.send_prior_map(node_map, label, topic=self.map_topic, without_pose=True,
                                   without_matches=True):
            return
        got: list = []
        sub = self.n.create_subscription(ScoredMap, "/map_scorer/scored_map", got.append, self.qos_latched_in)
        cand_got: list = []
        cand_sub = self.n.create_subscription(ScoredMap, "/map_scorer/candidate_map", cand_got.append,
                                              self.qos_latched_in)
        pruned_got: list = []
        pruned_sub = self.n.create_subscription(LandmarkMap, "/map_scorer/pruned_map", pruned_got.append,
                                                self.qos_latched_in)
        associations: list = []
        assoc_qos = QoSProfile(depth=100000, history=HistoryPolicy.KEEP_LAST,
                               reliability=ReliabilityPolicy.RELIABLE)
        assoc_sub = self.n.create_subscription(MatchedLandmarks, "/map_scorer/matched_landmarks",
                                               associations.append, assoc_qos)
        tf_pub = self.n.create_publisher(TFMessage, "/tf", self.qos_input)
        static_pub = self.n.create_publisher(TFMessage, "/tf_static", self.qos_latched)
        objects_pub = self.n.create_publisher(Detection3DArray, objects_topic, self.qos_input)
        self.r.check(f"{label}: the node subscribes to /tf, /tf_static and the detections",
                     self.wait_matched([tf_pub, static_pub, objects_pub], 20.0))
        cls_of = {l["id"]: l["cls"] for l in self.sc["landmarks"]}

        def objects(stamp, matches):
            m = Detection3DArray()
            m.header.frame_id = "camera"
            m.header.stamp.sec, m.header.stamp.nanosec = stamp // NS, stamp % NS
            for class_id, x, y, z in [(CLASS_IDS[cls_of[lid]], x, y, z) for lid, x, y, z in matches] + [
                    ("thing", *CLUTTER)]:
                d = Detection3D()
                d.header = m.header
                h = ObjectHypothesisWithPose()
                h.hypothesis.class_id, h.hypothesis.score = class_id, 0.9
                h.pose.pose.orientation.w = 1.0
                d.results.append(h)
                d.bbox.center.position.x, d.bbox.center.position.y, d.bbox.center.position.z = x, y, z
                d.bbox.center.orientation.w = 1.0
                d.bbox.size.x, d.bbox.size.y, d.bbox.size.z = 0.3, 0.3, 2.0
                m.detections.append(d)
            return m

        first = self.drives[0]["poses"][0][0]
        static_pub.publish(tf_rclpy(first, [("base_link", "camera", *CAMERA_MOUNT)]))
        self.spin_for(1.0)
        static_pub.publish(tf_rclpy(first, [("base_link", "camera", *CAMERA_MOUNT)]))
        scored = None
        scans = sent_detections = 0
        recorded = []
        for d, drive in enumerate(self.drives):
            before = len(associations)
            msgs = []
            for stamp, kind, e in tf_events(drive):
                if kind == 0:
                    msgs.append((tf_pub, tf_rclpy(stamp, e)))
                else:
                    msgs.append((objects_pub, objects(stamp, e)))
                    scans += 1
                    sent_detections += len(e) + 1
            self.publish_paced(msgs)
            taken = self.spin_until(lambda: self.diag.get("scans_in") == str(scans), 120.0)
            self.r.check(f"{label}: drive {d}: every scan of detections taken",
                         taken and self.diag.get("no_transform") == "0"
                         and self.diag.get("detections_in") == str(sent_detections),
                         f"sent {scans} scans, {sent_detections} detections; diagnostics scans_in "
                         f"{self.diag.get('scans_in')}, detections_in {self.diag.get('detections_in')}, "
                         f"no_transform {self.diag.get('no_transform')}")
            reply = self.end_session()
            if not self.r.check(f"{label}: drive {d}: end_session success", reply is not None and reply.success,
                                f"reply {reply}"):
                return
            scored = self.newest_scored(got, lambda m, n=d + 1: m.session_count == n)
            drive_scans = sum(1 for ev in tf_events(drive) if ev[1] == 1)
            self.spin_until(lambda: len(associations) - before >= drive_scans, 30.0)
            mine = associations[before:]
            recorded.append([[m.header.stamp.sec * NS + m.header.stamp.nanosec,
                              [[x.landmark_id, x.observed.x, x.observed.y, x.observed.z] for x in m.matches]]
                             for m in mine])
            self.r.check(f"{label}: drive {d}: one ~/matched_landmarks per scan, in the camera frame",
                         len(mine) == drive_scans and all(m.header.frame_id == "camera" for m in mine),
                         f"{len(mine)} messages for {drive_scans} scans; frames "
                         f"{sorted({m.header.frame_id for m in mine})}")
        sent_matches = sum(1 for drive in self.drives for _, kind, e in tf_events(drive) if kind == 1
                           for m in e if m[0] != new_pole["id"])
        associated = sum(len(ms) for drive in recorded for _, ms in drive)
        clutter_taken = sum(1 for drive in recorded for _, ms in drive for m in ms
                            if abs(m[1] - CLUTTER[0]) < 1e-9 and abs(m[2] - CLUTTER[1]) < 1e-9)
        # /diagnostics (1 Hz) catches up with the last session's end.
        self.spin_until(lambda: self.diag.get("detections_associated") == str(associated), 10.0)
        info(f"{label}: {sent_matches} landmark detections and {scans} clutter sent; the node associated "
             f"{associated}; diagnostics associated {self.diag.get('detections_associated')}, "
             f"unassociated {self.diag.get('detections_unassociated')}")
        self.r.check(f"{label}: the landmark detections associated, the clutter not",
                     associated >= 0.99 * sent_matches and clutter_taken == 0
                     and self.diag.get("detections_unassociated") == str(sent_detections - associated),
                     f"{associated} of {sent_matches}; clutter taken {clutter_taken}; diagnostics "
                     f"unassociated {self.diag.get('detections_unassociated')}")
        candidates = self.check_candidate_accepted(label, cand_got, pruned_got, new_pole)
        for x in (sub, assoc_sub, cand_sub, pruned_sub):
            self.n.destroy_subscription(x)
        for x in (tf_pub, static_pub, objects_pub):
            self.n.destroy_publisher(x)
        self.stop_node(label)
        if not self.r.check(f"{label}: ~/scored_map after the last session", scored is not None):
            return
        # The same messages in bags, and the node's associations as a localiser's matches.
        params_file = self.work / "detections_params.yaml"
        params_file.write_text(
            "map_scorer:\n  ros__parameters:\n    pose_source: tf\n    sensors: [camera]\n"
            f"    camera:\n      fov_deg: {CAMERA_FOV_DEG}\n      range_m: {CAMERA_RANGE_M}\n")
        for mode, extra in (("objects", "    association_source: detections\n"
                                        f"    detections_topic: {TOPIC_OBJECTS}\n"
                                        "    detections_type: vision_msgs/msg/Detection3DArray\n"
                                        "    detection_classes: [street_light=pole, building_corner=corner]\n"),
                            ("recorded", "")):
            scen = {"landmarks": node_map, "map_stamp": T0 - NS, "drives": self.drives, "tf": True,
                    "scans": mode, "recorded": recorded, "detected": self.sc["landmarks"]}
            sfile = self.work / f"scenario_{mode}.json"
            sfile.write_text(json.dumps(scen))
            bags = self.work / f"bags_{mode}"
            r = subprocess.run([self.args.tools_python, str(Path(__file__).resolve()), "--write-bags", str(sfile),
                                str(bags)], capture_output=True, text=True, timeout=300)
            if not self.r.check(f"{label}: rosbags writes the {mode} bags", r.returncode == 0,
                                (r.stdout + r.stderr)[-2000:]):
                return
            pfile = self.work / f"params_{mode}.yaml"
            pfile.write_text(params_file.read_text() + extra)
            rstate, rout = self.fresh_state(f"replay_state_{mode}"), self.fresh_state(f"replay_out_{mode}")
            cmd = [self.bin, "replay", "--quiet", "--params-file", str(pfile), "--state", str(rstate),
                   "--out", str(rout)] + [str(bags / f"drive{d}") for d in range(len(self.drives))]
            r = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
            if not self.r.check(f"{label}: map_scorer replay of the {mode} bags exits 0", r.returncode == 0,
                                f"{shlex.join(cmd)} " + (r.stdout + r.stderr)[-2000:]):
                return
            rows = {int(row["id"]): row for row in csv.DictReader(open(rout / "scored_map.csv"))}
            self.compare_with_replay(f"{label} ({mode} bag)", rows, scored)
            if mode == "objects":
                self.compare_recorded_associations(label, rout / "bag", recorded)
            if mode == "objects" and candidates is not None:
                rows = {int(row["id"]): row for row in csv.DictReader(open(rout / "candidate_map.csv"))}
                self.compare_with_replay(f"{label} ({mode} bag, candidates)", rows, candidates)

    def check_candidate_accepted(self, label: str, cand_got: list, pruned_got: list, new_pole: dict):
        """After phase 14's drives: ~/candidate_map proposes the pole the map lacks; an unknown
        candidate id is refused; accept_ids adds the candidate to ~/pruned_map. Returns the
        candidate map before the acceptance (for the comparison with replay)."""
        n_drives = len(self.drives)
        cands = self.newest_scored(cand_got, lambda m: m.session_count == n_drives)
        if not self.r.check(f"{label}: ~/candidate_map arrives after the last drive", cands is not None,
                            f"{len(cand_got)} samples"):
            return None
        near = [c for c in cands.landmarks
                if math.hypot(c.position.x - new_pole["x"], c.position.y - new_pole["y"]) < 0.5]
        proposed = [c for c in near if c.decision == self.dec.PROPOSED]
        in_range = all(CANDIDATE_ID_BASE <= c.id < 2 * CANDIDATE_ID_BASE for c in cands.landmarks)
        if not self.r.check(f"{label}: the pole left out of the map is proposed on ~/candidate_map",
                            len(proposed) == 1 and in_range and proposed[0].landmark_class == CLASS_POLE,
                            f"{len(cands.landmarks)} candidates ({self.dec.counts(cands.landmarks)}); within 0.5 m "
                            f"of the pole: {[(c.id, self.dec.names.get(c.decision), c.sessions_observed) for c in near]}; "
                            f"ids in the reserved range: {in_range}"):
            return cands
        cid = proposed[0].id
        live = {c.id for c in cands.landmarks}
        unknown = next(i for i in range(CANDIDATE_ID_BASE + 1, CANDIDATE_ID_BASE + 100) if i not in live)
        before = self.prune(3)
        refused = self.prune(3, accept_ids=[cid, unknown])
        self.r.check(f"{label}: accept_ids with an unknown candidate id is refused, naming it",
                     refused is not None and not refused.success and str(unknown) in refused.message
                     and str(cid) not in refused.message and refused.kept_count == before.kept_count,
                     f"{refused}")
        resp = self.prune(3, accept_ids=[cid])
        ok = resp is not None and resp.success and resp.kept_count == before.kept_count + 1
        self.r.check(f"{label}: prune_map accept_ids succeeds, kept_count one more",
                     ok, f"before {before.kept_count if before else None}; {resp}")
        if not ok:
            return cands
        stamp = stamp_of(resp.map)

        def pruned_at():
            return whole_map([m for m in pruned_got if stamp_of(m) == stamp])

        def cands_at():
            return whole_map([m for m in cand_got if stamp_of(m) == stamp])
        self.spin_until(lambda: pruned_at() is not None and cands_at() is not None, 15.0)
        pruned, after = pruned_at(), cands_at()
        ids = [l.id for l in pruned.landmarks] if pruned else []
        added = [c for c in (after.landmarks if after else []) if c.id == cid]
        self.r.check(f"{label}: the accepted candidate is in ~/pruned_map and added on ~/candidate_map",
                     cid in ids and len(ids) == resp.kept_count and len(added) == 1
                     and added[0].decision == self.dec.ADDED and added[0].kept,
                     f"pruned {len(ids)} landmarks (holds {cid}: {cid in ids}), kept_count {resp.kept_count}; "
                     f"candidate {[(c.id, self.dec.names.get(c.decision)) for c in added]}")
        # ~/save_map writes the map the localiser loads: the added candidate with it.
        saved_dir = self.work / "save_14"
        saved = self.save_map(str(saved_dir))
        saved_ids = ([int(r["id"]) for r in csv.DictReader(open(saved_dir / "pruned_map.csv"))]
                     if saved is not None and saved.success else [])
        self.r.check(f"{label}: ~/save_map's pruned_map.csv holds the accepted candidate, as ~/pruned_map",
                     sorted(saved_ids) == sorted(ids), f"{saved}; {len(saved_ids)} saved, {len(ids)} published")
        return cands

    # 15
    def phase_qos_security(self):
        """A best_effort pose publisher against the node's reliable reader: DDS matches
        nothing, and the node says so (one warning naming the topic, both policies and the
        parameter; /diagnostics incompatible_qos_publishers 1, level WARN). With
        ROS_SECURITY_ENABLE=true the node refuses to start under ROS_SECURITY_STRATEGY=Enforce
        (it cannot be secured) and warns under Permissive."""
        from geometry_msgs.msg import PoseWithCovarianceStamped
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

        label = "15 qos and security"
        if self.node_proc is not None:
            self.stop_node(f"{label}: previous node")
        self.ensure_clients()
        remaps = self.use_inputs("qos")
        pose_topic = f"/qos{TOPIC_POSE}"
        self.start_node(self.fresh_state("state_qos"), remaps)
        best_effort = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST,
                                 reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)
        pub = self.n.create_publisher(PoseWithCovarianceStamped, pose_topic, best_effort)
        self.diag_level = None
        warned = self.spin_until(lambda: self.diag.get("incompatible_qos_publishers") == "1", 20.0)
        log = self.node_log.read_text() if self.node_log.exists() else ""
        lines = [l for l in log.splitlines() if "incompatible QoS" in l]
        # At least WARN (ERROR here: the node has no prior map yet).
        self.r.check(f"{label}: a best_effort publisher is counted in /diagnostics, level WARN or above",
                     warned and level_of(self.diag_level) >= 1,
                     f"incompatible_qos_publishers {self.diag.get('incompatible_qos_publishers')}, "
                     f"level {self.diag_level!r}")
        self.r.check(f"{label}: one warning names the topic, both policies and the parameter",
                     len(lines) == 1 and pose_topic in lines[0] and "best_effort" in lines[0]
                     and "reliable" in lines[0] and "input_reliability" in lines[0],
                     f"{len(lines)} warnings: {lines[:3]}")
        self.n.destroy_publisher(pub)
        self.stop_node(label)
        security = {"ROS_SECURITY_ENABLE": "true", "ROS_SECURITY_KEYSTORE": str(self.work / "keys")}
        proc = self.start_node(self.fresh_state("state_enforce"),
                               env_extra={**security, "ROS_SECURITY_STRATEGY": "Enforce"})
        try:
            rc = proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            rc = None
        log = self.node_log.read_text() if self.node_log.exists() else ""
        self.r.check(f"{label}: ROS_SECURITY_STRATEGY=Enforce: the node refuses to start, saying why",
                     rc not in (None, 0) and "does not support DDS Security" in log
                     and (NODE, "/") not in self.n.get_node_names_and_namespaces(),
                     f"rc {rc}; log tail:\n{self.log_tail()}")
        if rc is None:
            proc.kill()
            proc.wait()
        self.node_proc = None
        self.start_node(self.fresh_state("state_permissive"),
                        env_extra={**security, "ROS_SECURITY_STRATEGY": "Permissive"})
        up = self.spin_until(lambda: (NODE, "/") in self.n.get_node_names_and_namespaces(), 30.0)
        log = self.node_log.read_text() if self.node_log.exists() else ""
        self.r.check(f"{label}: ROS_SECURITY_STRATEGY=Permissive: the node runs unsecured and warns",
                     up and self.node_alive() and "running unsecured" in log, f"up {up}; log tail:\n{self.log_tail()}")
        self.stop_node(f"{label} (permissive)")

    def phase_localiser_map(self):
        if self.node_proc is not None:
            self.stop_node("12: previous node")
        self.ensure_clients()
        lms = self.sc["landmarks"]
        left_out = {l["id"] for k, l in enumerate(lms) if k % 4 == 1}
        loaded = [l for l in lms if l["id"] not in left_out]
        # The localiser matches only what it has loaded: both runs get the drives without them.
        drives = [{"poses": d["poses"], "scans": [[st, [m for m in ms if m[0] not in left_out]] for st, ms in d["scans"]]}
                  for d in self.drives]
        info(f"12 localiser map: {len(loaded)} of {len(lms)} landmarks loaded; {len(left_out)} left out, "
             f"their matches taken out of the {len(drives)} drives for both runs")
        control = self.localiser_run("12 control (no localiser_map_topic)", "loc_ctl", drives, None)
        treated = self.localiser_run("12 localiser_map_topic", "loc_trt", drives, loaded)
        if control is None or treated is None:
            return
        fields = ["detections", "sessions_observed", "sessions_exposed", "spanned_angle_deg", "track_length_m",
                  "detection_area_m2", "possible_spanned_angle_deg", "concentration_ratio", "distance_observed_m",
                  "empirical_probability"]

        def differ(a, b, ids):
            """(id, field, a, b) where the maps a and b differ on the landmarks ids."""
            la, lb = {l.id: l for l in a.landmarks}, {l.id: l for l in b.landmarks}
            return [(i, k, getattr(la[i], k), getattr(lb[i], k)) for i in sorted(ids) for k in fields
                    if not rel_equal(float(getattr(la[i], k)), float(getattr(lb[i], k)))]

        after1 = {l.id: l.sessions_exposed for l in control[0].landmarks}
        after3 = {l.id: l.sessions_exposed for l in control[-1].landmarks}
        exposed = {i: (after1.get(i), after3.get(i)) for i in left_out}
        self.r.check("12 control: every left-out landmark exposed in all 3 sessions (missed: never matched)",
                     all(v == (1, 3) for v in exposed.values()),
                     f"(after session 1, after 3) per id: {sorted(exposed.items())[:8]}")
        d0 = differ(treated[0], control[0], {l["id"] for l in lms})
        self.r.check("12 session 1, before any localiser map: the whole reference map exposed, as in the control",
                     not d0, f"{len(d0)} differences, e.g. (id, field, with, control) {d0[:4]}")
        dout = differ(treated[-1], control[0], left_out)
        self.r.check("12 left-out landmarks: no exposure while the localiser map is in force (sessions 2-3): "
                     "sessions_exposed and every predictor as after session 1",
                     not dout, f"{len(dout)} differences, e.g. (id, field, with, control after 1) {dout[:4]}")
        din = differ(treated[-1], control[-1], {l["id"] for l in loaded})
        self.r.check("12 loaded landmarks: exposure, labels and predictors as in the control", not din,
                     f"{len(din)} differences, e.g. (id, field, with, control) {din[:4]}")

    def localiser_run(self, label: str, tag: str, drives: list[dict], localiser_map: list[dict] | None):
        """The drives, each ended with end_session, into a node on a fresh state; with
        localiser_map, the node reads localiser_map_topic and gets that map (transient_local)
        after the first session. The whole ~/scored_map after each session, or None."""
        from map_scorer_msgs.msg import LandmarkMap, ScoredMap

        loc_topic = f"/{tag}/localiser/map"
        extra = ["-p", f"localiser_map_topic:={loc_topic}"] if localiser_map is not None else []
        self.start_node(self.fresh_state(f"state_{tag}"), self.use_inputs(tag) + extra)
        if not self.send_prior_map(self.sc["landmarks"], label, topic=self.map_topic):
            return None
        got: list = []
        sub = self.n.create_subscription(ScoredMap, "/map_scorer/scored_map", got.append, self.qos_latched_in)
        loc_pub = None
        maps = []
        for d, drive in enumerate(drives):
            if d == 1 and localiser_map is not None:
                loc_pub = self.n.create_publisher(LandmarkMap, loc_topic, self.qos_latched)
                msg = self.map_msg(localiser_map, self.map_stamp)
                loc_pub.publish(msg)

                def taken():
                    return int(self.diag.get("localiser_maps_in", "0")) >= 1
                took = self.spin_until(taken, 5.0)
                if not took:  # a latched sample can be lost right after discovery (see send_prior_map)
                    info(f"{label}: the localiser map not taken within 5 s: published again")
                    loc_pub.publish(msg)
                    took = self.spin_until(taken, 15.0)
                self.r.check(f"{label}: /diagnostics: the localiser map taken, {len(localiser_map)} landmarks",
                             took and self.diag.get("localiser_map_landmarks") == str(len(localiser_map)),
                             f"diagnostics localiser_*: {[(k, v) for k, v in self.diag.items() if 'localiser' in k]}")
            if self.drive_session(f"{label}: drive {d}", drive) is None:
                break
            m = self.newest_scored(got, lambda m, n=d + 1: m.session_count == n)
            if not self.r.check(f"{label}: ~/scored_map after session {d + 1}", m is not None, f"{len(got)} samples"):
                break
            maps.append(m)
        if localiser_map is not None and len(maps) == len(drives):
            n0 = self.diag_count
            self.spin_until(lambda: self.diag_count > n0, 5.0)
            self.r.check(f"{label}: /diagnostics sessions_without_localiser_map 1 (the first)",
                         self.diag.get("sessions_without_localiser_map") == "1",
                         f"{self.diag.get('sessions_without_localiser_map')}")
        self.n.destroy_subscription(sub)
        if loc_pub is not None:
            self.n.destroy_publisher(loc_pub)
        self.stop_node(label)
        return maps if len(maps) == len(drives) else None

    def sigint_while_starting(self):
        """SIGINT as soon as the node's first line is logged (its DDS participant is up; its
        services, state and subscriptions are not): kept and answered with the clean
        shutdown once it runs (exit 0), not the default death."""
        kept = (self.node_proc, self.node_log, self.poses_sent, self.scans_sent, self.diag)
        self.node_proc = None
        # Inputs of its own: our publishers must not match a reader that lingers (phase 8).
        remaps = [a for t in (TOPIC_POSE, TOPIC_MATCHES, TOPIC_MAP) for a in ("-r", f"{t}:=/early{t}")]
        self.start_node(self.fresh_state("state_early_sigint"), remaps)
        deadline = time.monotonic() + 20.0
        while " on domain " not in self.node_log.read_text() and time.monotonic() < deadline:
            time.sleep(0.002)
        self.stop_node("8 sigint at the node's first log line (still starting)", timeout=20.0)
        self.node_proc, self.node_log, self.poses_sent, self.scans_sent, self.diag = kept

    # measurement: large maps reach rclpy (default Fast DDS settings) in parts
    def phase_large(self):
        from map_scorer_msgs.msg import ScoredMap
        from map_scorer_msgs.srv import PruneMap

        # 100k landmarks need an optimised binary (a debug build refits them for minutes).
        binary = self.args.large_bin or self.bin
        default = "10000,100000" if self.args.large_bin else "10000"
        sizes = [int(x) for x in os.environ.get("MAP_SCORER_LARGE_SIZES", default).split(",") if x]
        info(f"large maps: {sizes} landmarks with {binary}")
        for n in sizes:
            if self.node_proc is not None:
                self.stop_node("large: previous node")
            if getattr(self, "pm", None) is not None:
                self.n.destroy_publisher(self.pm)   # its latched map must not reach the new node
                self.pm = None
            state = self.work / f"state_large_{n}"
            if state.exists():
                import shutil

                shutil.rmtree(state)
            lms = grid_map(n, SEED + n)
            drive = large_drive(lms, 6.0, 20, SEED + 9)
            self.start_node(state, binary=binary)
            if not hasattr(self, "pp"):
                self.make_publishers()
            if not hasattr(self, "prune_cli"):
                self.make_clients()
            ok = self.spin_until(lambda: (NODE, "/") in self.n.get_node_names_and_namespaces(), 30.0)
            # The 10k map goes to the node in parts, as a map server that tiles would send it.
            if not self.send_prior_map(lms, f"large {n}", parts=4 if n <= 20_000 else 1) or not ok:
                continue
            self.publish(self.ros_messages(drive), self.args.rate)
            self.wait_acked()
            self.wait_intake()
            reply = self.end_session()
            if not self.r.check(f"large {n}: end_session success", reply is not None and reply.success,
                                f"{reply.message if reply else None!r}"):
                continue
            # A late joiner (default Fast DDS transport, reliable + transient_local, depth 1000).
            got: list = []
            t0 = time.monotonic()
            sub = self.n.create_subscription(ScoredMap, "/map_scorer/scored_map", got.append, self.qos_latched_in)
            whole = [None]

            def complete():
                whole[0] = whole_map(got)
                return whole[0] is not None and len(whole[0].landmarks) == n
            ok = self.spin_until(complete, 120.0, step=0.01)
            took = time.monotonic() - t0
            parts = whole[0].parts if whole[0] is not None else None
            info(f"MEASURE large map to a late-joining rclpy subscriber ({self.args.distro}, default Fast DDS "
                 f"settings): {n} landmarks in {parts} parts, whole after {took:.2f} s from create_subscription "
                 f"({len(got)} samples taken)")
            self.r.check(f"large {n}: a late joiner reassembles the whole scored map, every landmark once",
                         ok and len({l.id for l in whole[0].landmarks}) == n,
                         f"{len(got)} samples; took {took:.2f} s")
            # prune_map: the reply (small: it points to the parts), then the new parts on the topic.
            rtts, whole_after = [], []
            for k in range(3):
                before = len(got)
                t = time.monotonic()
                resp = self.prune(mode=PruneMap.Request.MODE_DROP_FRACTION, drop_fraction=0.1 + 0.1 * k)
                rtt = time.monotonic() - t
                if not self.r.check(f"large {n}: prune_map drop_fraction {0.1 + 0.1 * k:.1f} success",
                                    resp is not None and resp.success,
                                    f"{resp.message if resp else None!r}"):
                    break
                rtts.append(rtt)
                want_stamp = (resp.map.header.stamp.sec, resp.map.header.stamp.nanosec)
                want_kept = n - math.floor((0.1 + 0.1 * k) * n)

                def new_map():
                    m = whole_map(got[before:])
                    return m is not None and stamp_of(m) == want_stamp and len(m.landmarks) == n
                ok = self.spin_until(new_map, 120.0, step=0.01)
                whole_after.append(time.monotonic() - t)
                m = whole_map(got[before:])
                kept = sum(1 for l in m.landmarks if l.kept) if m is not None else None
                self.r.check(f"large {n}: prune_map reply points to the parts; the subscriber gets them whole with "
                             f"{want_kept} kept", ok and len(resp.map.landmarks) == 0 and resp.map.parts > 1
                             and kept == want_kept and "parts" in resp.message,
                             f"reply {resp.message!r} parts {resp.map.parts}; kept {kept}")
            if rtts:
                info(f"MEASURE prune_map round trip from rclpy on {n} landmarks ({self.args.distro}): reply "
                     f"median {statistics.median(rtts) * 1000:.1f} ms (of {[round(r * 1000, 1) for r in rtts]}); "
                     f"whole new map at the subscriber after {[round(w, 2) for w in whole_after]} s")
            self.n.destroy_subscription(sub)
            self.stop_node(f"large {n}", timeout=30.0)

    # measurement: nominal load
    def phase_load(self):
        if self.node_proc is not None:
            self.stop_node("load: previous node")
        self.n.destroy_publisher(self.pm)           # its latched 120-landmark map must not reach the new node
        state = self.work / "state_load"
        if state.exists():
            import shutil

            shutil.rmtree(state)
        lms = dense_map(1000, SEED + 7)
        drive = nominal_drive(lms, 20.0, 200, 10, SEED + 8)
        msgs = self.ros_messages(drive)
        self.start_node(state)
        ok = self.spin_until(lambda: (NODE, "/") in self.n.get_node_names_and_namespaces(), 30.0)
        if not self.send_prior_map(lms, "load") or not ok:
            return
        pid = self.node_proc.pid
        c0, w0, own0 = cpu_ticks(pid), time.monotonic(), os.times()
        took = self.publish(msgs, None, realtime_stamps=True)
        c1, w1, own1 = cpu_ticks(pid), time.monotonic(), os.times()
        hz = os.sysconf("SC_CLK_TCK")
        node_cpu = (c1 - c0) / hz
        wall = w1 - w0
        own = (own1.user + own1.system) - (own0.user + own0.system)
        info(f"MEASURE node CPU at nominal load (1000-landmark map, 10 scans/s x 200 matches, 20 Hz poses, "
             f"{len(drive['scans'])} scans over {wall:.1f} s wall, real time): {100 * node_cpu / wall:.1f}% of one core "
             f"({node_cpu:.2f} CPU s over {wall:.2f} s; debug binary: {self.bin}; publisher rclpy itself "
             f"{100 * own / wall:.1f}%)")
        self.wait_acked()
        intake = self.wait_intake(timeout=120.0)  # no progress for 2 min: a refit under load takes long
        reply = self.end_session()
        mm = END_RE.search(reply.message) if reply is not None else None
        got = (int(mm.group(1)), int(mm.group(2))) if mm else None
        want = (len(drive["poses"]), match_count(drive))
        self.r.check("load: every message taken and every match used at nominal load",
                     intake and reply is not None and reply.success and got == want,
                     f"want (poses, matches) {want}; reply {reply.message if reply else None!r}")
        self.stop_node("load")


def grid_map(n: int, seed: int) -> list[dict]:
    """n landmarks on a jittered 4 m grid around the road's start (the large-map phase)."""
    rng = random.Random(seed)
    side = math.ceil(math.sqrt(n))
    return [{"id": 1_000_000 + i, "cls": CLASS_POLE if i % 3 else CLASS_CORNER,
             "x": (i % side) * 4.0 + rng.uniform(-1, 1), "y": (i // side) * 4.0 - side * 2.0 + rng.uniform(-1, 1),
             "z": 1.0} for i in range(n)]


def large_drive(lms: list[dict], seconds: float, day: int, seed: int) -> dict:
    """20 Hz poses along y = 0 from x = 20, 10 Hz scans matching 50 of the landmarks near."""
    rng = random.Random(seed)
    start = T0 + day * DAY
    n_poses = int(seconds * 20)
    near = [l for l in lms if abs(l["y"]) < 25.0 and 0.0 < l["x"] < 20.0 + SPEED * seconds + 25.0]
    poses, scans = [], []
    for k in range(n_poses):
        poses.append([start + k * POSE_PERIOD, [20.0 + SPEED * k * POSE_PERIOD / NS, 0.0, 0.0], quat(0.0), [0.0] * 36])
    last_pose = start + (n_poses - 1) * POSE_PERIOD
    j = 0
    while start + j * SCAN_PERIOD + SCAN_OFFSET < last_pose:
        stamp = start + j * SCAN_PERIOD + SCAN_OFFSET
        vx = 20.0 + SPEED * (stamp - start) / NS
        seen = sorted(near, key=lambda l: (l["x"] - vx) ** 2 + l["y"] ** 2)[:50]
        scans.append([stamp, [[l["id"], l["x"] - vx + rng.gauss(0, 0.05), l["y"], 1.0] for l in seen]])
        j += 1
    return {"poses": poses, "scans": scans}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bin", default=os.environ.get("MAP_SCORER_BIN", str(REPO / "target/debug/map_scorer")))
    ap.add_argument("--large-bin", default=os.environ.get("MAP_SCORER_LARGE_BIN"),
                    help="an optimised map_scorer for the large-map phase (then 10k and 100k landmarks; "
                         "else 10k with --bin)")
    ap.add_argument("--distro", choices=["jazzy", "kilted"], help="the ROS distro of this Python (reported)")
    ap.add_argument("--work", help="work directory (state, logs, bags)")
    ap.add_argument("--tools-python", default=os.environ.get(
        "MAP_SCORER_TOOLS_PYTHON", str(REPO / ".cache/venv/tools/bin/python")),
        help="a Python with rosbags (writes the parity bags)")
    ap.add_argument("--domain", type=int, default=None, help="ROS_DOMAIN_ID (default: from the pid)")
    ap.add_argument("--rate", type=float, default=3000.0, help="publish rate of the drives, msg/s")
    ap.add_argument("--only", help="comma-separated phase prefixes to run (1,2,3,...)")
    ap.add_argument("--scope", choices=["all", "wire"], default="all",
                    help="all phases, or only those that check what the peer's distro can change "
                         "(the rest check the node's own logic: one distro's full run covers them)")
    ap.add_argument("--repeat", type=int, default=1, help="run phase 9 (bag play) this many times")
    ap.add_argument("--slow-delay-ms", type=float, default=1.0,
                    help="phase 9b: the node worker's delay per input item (ms)")
    ap.add_argument("--write-bags", nargs=2, metavar=("SCENARIO", "OUTDIR"), help=argparse.SUPPRESS)
    ap.add_argument("--read-matches", nargs=2, metavar=("BAG", "OUT"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.write_bags:
        return write_bags(Path(args.write_bags[0]), Path(args.write_bags[1]))
    if args.read_matches:
        return read_matches(Path(args.read_matches[0]), Path(args.read_matches[1]))
    if not args.distro or not args.work:
        ap.error("--distro and --work are needed")
    refuse_unless_isolated()
    if args.domain is None:
        args.domain = 1 + (os.getpid() * 7919 + int(time.time())) % 100
    return Interop(args).run()


if __name__ == "__main__":
    sys.exit(main())
