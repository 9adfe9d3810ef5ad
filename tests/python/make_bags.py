#!/usr/bin/env python3
"""Bag fixtures for `map_scorer replay`, written by writers independent of map_scorer.

    .cache/venv/tools/bin/python tests/python/make_bags.py OUTDIR [--no-verify]

Simulates three drives (sessions) of a vehicle around a ~400 m road loop lined with a prior map
of 150 landmarks, and writes rosbag2 fixtures under OUTDIR/bags/:

- drive0/ .. drive2/      rosbags' rosbag2 Writer, version 8, MCAP storage (the reference)
- drive1_{lz4,zstd,unchunked,uncompressed_chunked}.mcap
                          bare MCAP files with drive1's messages, written with the PyPI `mcap`
                          package (profile ros2, `ros2msg` schemas from rosbags' generate_msgdef)
- drive2_split/           drive2 in two .mcap files (`mcap` package) + a metadata.yaml (v8)
- drive1_truncated.mcap   drive1_uncompressed_chunked.mcap cut at 60 % (no summary, no footer)
- drive1_corrupt_chunk.mcap  drive1_zstd.mcap with 16 bytes flipped in the middle of the middle
                          chunk's compressed data (still decompresses: only its CRC tells)
- drive1_corrupt_chunk_frame.mcap  the same chunk's zstd frame magic flipped (does not decompress)
- not_a_bag/              a directory with a text file only
- wrong_type/             /localisation/pose carries geometry_msgs/msg/PoseStamped (10 s)
- expected.json           per fixture: counts per topic, damage facts; the scenario's facts
- prior_map.csv           id,x,y,z,class

CDR payloads come from rosbags' typestore (`serialize_cdr`), with map_scorer_msgs registered
from msg/ (types_def.py). Everything follows from SEED: a rerun writes the same bytes (the
rosbags Writer's library string and the `mcap` writer's are the only version-dependent parts).
After writing, every readable fixture is read back with rosbags' AnyReader (every message
decoded) and with the `mcap` package's reader, and compared with the reference messages.
"""

from __future__ import annotations

import argparse
import hashlib
import io
import json
import math
import shutil
import struct
import sys
import time
import zlib
from collections import Counter, defaultdict
from dataclasses import dataclass, field
from importlib.metadata import version as pkg_version
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import types_def  # noqa: E402

SEED = 20250611
NS = 1_000_000_000
EPOCH_NS = 1_700_000_000 * NS + 250_000_000      # drive 0 starts here (sim time)
DAY_NS = 86_400 * NS
N_DRIVES = 3
DRIVE_S = 60.0
SPEED = 8.0                                       # m/s along the lane
POSE_HZ = 20
SCAN_HZ = 10
SCAN_OFFSET_NS = 13_000_000                      # scans are not aligned with poses
ODOM_OFFSET_NS = 2_000_000
MATCH_RANGE = 25.0
N_LANDMARKS = 150
TRANSIENT_FRACTION = 0.2
EMPTY_SCAN_P = 0.02                               # a scan with no match at all
MAP_FRAME = "map"
BASE_FRAME = "base_link"
ODOM_FRAME = "odom"

# Road: a stadium loop, counter-clockwise: two 120 m straights joined by semicircles of 25.5 m.
STRAIGHT = 120.0
RADIUS = 25.5
LOOP = 2 * STRAIGHT + 2 * math.pi * RADIUS        # ~400.2 m

TOPIC_MAP = "/map/landmarks"
TOPIC_POSE = "/localisation/pose"
TOPIC_MATCHES = "/localisation/matched_landmarks"
TOPIC_ODOM = "/odom"

T_POSE = "geometry_msgs/msg/PoseWithCovarianceStamped"
T_POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
T_MATCHES = "map_scorer_msgs/msg/MatchedLandmarks"
T_MAP = "map_scorer_msgs/msg/LandmarkMap"
T_ODOM = "nav_msgs/msg/Odometry"

TOPICS = [  # (topic, type): channel order in every file
    (TOPIC_MAP, T_MAP),
    (TOPIC_POSE, T_POSE),
    (TOPIC_MATCHES, T_MATCHES),
    (TOPIC_ODOM, T_ODOM),
]

CLASS_POLE, CLASS_CORNER = 1, 2
CLASS_NAMES = {0: "unknown", CLASS_POLE: "pole", CLASS_CORNER: "corner"}

MCAP_CHUNK_SIZE = 64 * 1024                       # many chunks: damage hits one of ~25
MAGIC = b"\x89MCAP0\r\n"


# --------------------------------------------------------------------------- scenario


def road(s: np.ndarray | float):
    """Centreline point, heading and signed curvature at arc length s (wrapped)."""
    s = np.mod(np.asarray(s, dtype=float), LOOP)
    x = np.empty_like(s)
    y = np.empty_like(s)
    yaw = np.empty_like(s)
    k = np.empty_like(s)
    half = math.pi * RADIUS
    a = s < STRAIGHT                                            # bottom straight, +x
    b = (s >= STRAIGHT) & (s < STRAIGHT + half)                 # right semicircle
    c = (s >= STRAIGHT + half) & (s < 2 * STRAIGHT + half)      # top straight, -x
    d = s >= 2 * STRAIGHT + half                                # left semicircle
    x[a], y[a], yaw[a], k[a] = s[a], -RADIUS, 0.0, 0.0
    th = (s[b] - STRAIGHT) / RADIUS
    x[b], y[b], yaw[b], k[b] = STRAIGHT + RADIUS * np.sin(th), -RADIUS * np.cos(th), th, 1 / RADIUS
    u = s[c] - STRAIGHT - half
    x[c], y[c], yaw[c], k[c] = STRAIGHT - u, RADIUS, math.pi, 0.0
    th = (s[d] - 2 * STRAIGHT - half) / RADIUS
    x[d], y[d], yaw[d], k[d] = -RADIUS * np.sin(th), RADIUS * np.cos(th), math.pi + th, 1 / RADIUS
    return x, y, np.mod(yaw + math.pi, 2 * math.pi) - math.pi, k


@dataclass
class Landmark:
    id: int
    cls: int
    x: float
    y: float
    z: float
    p_detect: float
    facing: float            # corners: the direction they can be seen from
    transient: bool


@dataclass
class Drive:
    index: int
    start_ns: int
    # name -> list of (stamp_ns, log_ns, publish_ns, topic, payload)
    messages: list = field(default_factory=list)
    poses: int = 0
    odoms: int = 0
    scans: int = 0
    empty_scans: int = 0
    matches: int = 0
    detections: Counter = field(default_factory=Counter)


def make_landmarks(rng: np.random.Generator) -> list[Landmark]:
    s = np.sort(rng.uniform(0, LOOP, N_LANDMARKS))
    side = rng.choice([-1.0, 1.0], N_LANDMARKS)
    lateral = rng.uniform(3.5, 9.0, N_LANDMARKS)
    x, y, yaw, _ = road(s)
    nx, ny = -np.sin(yaw), np.cos(yaw)                          # left normal
    px, py = x + side * lateral * nx, y + side * lateral * ny
    cls = np.where(rng.uniform(size=N_LANDMARKS) < 0.6, CLASS_POLE, CLASS_CORNER)
    z = np.where(cls == CLASS_POLE, rng.uniform(0.8, 2.5, N_LANDMARKS), rng.uniform(0.2, 3.0, N_LANDMARKS))
    p_detect = rng.uniform(0.55, 0.95, N_LANDMARKS)
    facing = np.arctan2(-side * ny, -side * nx)                 # towards the road
    ids = 1000 + 7 * rng.permutation(N_LANDMARKS)               # ids not in arc order
    transient = np.zeros(N_LANDMARKS, bool)
    transient[rng.choice(N_LANDMARKS, int(round(TRANSIENT_FRACTION * N_LANDMARKS)), replace=False)] = True
    out = [
        Landmark(int(ids[i]), int(cls[i]), round(float(px[i]), 3), round(float(py[i]), 3),
                 round(float(z[i]), 3), float(p_detect[i]), float(facing[i]), bool(transient[i]))
        for i in range(N_LANDMARKS)
    ]
    order = rng.permutation(N_LANDMARKS)                        # map message order: shuffled
    return [out[i] for i in order]


def quat_yaw(yaw: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))


def ros_time(ts, ns: int):
    return ts.types["builtin_interfaces/msg/Time"](sec=ns // NS, nanosec=ns % NS)


def header(ts, ns: int, frame: str):
    return ts.types["std_msgs/msg/Header"](stamp=ros_time(ts, ns), frame_id=frame)


def point(ts, x, y, z):
    return ts.types["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=float(z))


def pose_msg(ts, x, y, z, yaw):
    q = quat_yaw(yaw)
    return ts.types["geometry_msgs/msg/Pose"](
        position=point(ts, x, y, z),
        orientation=ts.types["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]),
    )


def map_msg(ts, landmarks: list[Landmark], stamp: int):
    L = ts.types["map_scorer_msgs/msg/Landmark"]
    return ts.types[T_MAP](
        header=header(ts, stamp, MAP_FRAME),
        landmarks=[L(id=lm.id, landmark_class=lm.cls, position=point(ts, lm.x, lm.y, lm.z)) for lm in landmarks],
        part=0, parts=1,
    )


def pose_covariance(t: float, yaw: float) -> np.ndarray:
    """A localiser's 6x6 covariance (x y z roll pitch yaw): ~5-8 cm, 0.5-1 deg, slowly varying."""
    g = 1.0 + 0.5 * math.sin(2 * math.pi * t / 17.0) ** 2
    along, across = (0.06 * g) ** 2, (0.04 * g) ** 2
    c, s = math.cos(yaw), math.sin(yaw)
    cov = np.zeros((6, 6))
    cov[0, 0] = along * c * c + across * s * s
    cov[1, 1] = along * s * s + across * c * c
    cov[0, 1] = cov[1, 0] = (along - across) * c * s
    cov[2, 2] = 0.15 ** 2
    cov[3, 3] = cov[4, 4] = math.radians(0.3) ** 2
    cov[5, 5] = math.radians(0.8 * g) ** 2
    cov[0, 5] = cov[5, 0] = 0.2 * math.sqrt(cov[0, 0] * cov[5, 5])
    return cov.reshape(36)


def simulate_drive(ts, d: int, landmarks: list[Landmark], rng: np.random.Generator, *,
                   pose_type: str = T_POSE, seconds: float = DRIVE_S) -> Drive:
    drive = Drive(d, EPOCH_NS + d * DAY_NS)
    t0 = drive.start_ns
    s0 = [0.0, 137.0, 261.0][d % 3]
    lane = [0.0, 0.35, -0.3][d % 3]
    n_pose = int(round(seconds * POSE_HZ))
    n_scan = int(round(seconds * SCAN_HZ))
    msgs = []

    def delay() -> int:
        return int(rng.integers(500_000, 3_000_001))

    def truth(t_s: float):
        s = s0 + SPEED * t_s
        x, y, yaw, k = road(s)
        x, y, yaw, k = float(x), float(y), float(yaw), float(k)
        # lane offset plus a slow weave of 15 cm
        off = lane + 0.15 * math.sin(2 * math.pi * t_s / 11.0 + d)
        x, y = x - off * math.sin(yaw), y + off * math.cos(yaw)
        return x, y, yaw, SPEED * (1 - off * k), SPEED * k

    # prior map, once at the start (latched by the map server)
    stamp = t0 - 100_000_000
    log = stamp + delay()
    msgs.append((stamp, log, stamp, TOPIC_MAP, ts.serialize_cdr(map_msg(ts, landmarks, stamp), T_MAP)))

    # localiser pose (EKF error: a slow random walk of a few cm and a fraction of a degree)
    err = np.zeros(3)
    PWC = ts.types["geometry_msgs/msg/PoseWithCovariance"]
    for i in range(n_pose):
        t_s = i / POSE_HZ
        stamp = t0 + i * (NS // POSE_HZ)
        x, y, yaw, _, _ = truth(t_s)
        err = 0.97 * err + rng.normal(0, [0.008, 0.008, math.radians(0.05)])
        ex, ey, eyaw = x + err[0], y + err[1], yaw + err[2]
        if pose_type == T_POSE:
            msg = ts.types[T_POSE](
                header=header(ts, stamp, MAP_FRAME),
                pose=PWC(pose=pose_msg(ts, ex, ey, 0.0, eyaw), covariance=pose_covariance(t_s, yaw)),
            )
        else:
            msg = ts.types[T_POSE_STAMPED](header=header(ts, stamp, MAP_FRAME), pose=pose_msg(ts, ex, ey, 0.0, eyaw))
        msgs.append((stamp, stamp + delay(), stamp, TOPIC_POSE, ts.serialize_cdr(msg, pose_type)))
        drive.poses += 1

    # wheel odometry: dead reckoning from the origin with a small scale and yaw-rate bias
    ox = oy = oyaw = 0.0
    TWC = ts.types["geometry_msgs/msg/TwistWithCovariance"]
    V3 = ts.types["geometry_msgs/msg/Vector3"]
    odom_cov = np.diag([0.02, 0.02, 1e6, 1e6, 1e6, 0.01]).reshape(36)
    twist_cov = np.diag([0.01, 0.01, 1e6, 1e6, 1e6, 0.002]).reshape(36)
    dt = 1.0 / POSE_HZ
    for i in range(n_pose):
        t_s = i / POSE_HZ + ODOM_OFFSET_NS / NS
        stamp = t0 + i * (NS // POSE_HZ) + ODOM_OFFSET_NS
        _, _, _, v, w = truth(t_s)
        vm = v * 1.004 + rng.normal(0, 0.02)
        wm = w + 0.002 + rng.normal(0, 0.003)
        if i:
            ox += vm * dt * math.cos(oyaw)
            oy += vm * dt * math.sin(oyaw)
            oyaw = math.remainder(oyaw + wm * dt, 2 * math.pi)
        cov = odom_cov.copy()
        cov[0] = cov[7] = 0.02 + 0.001 * t_s
        msg = ts.types[T_ODOM](
            header=header(ts, stamp, ODOM_FRAME),
            child_frame_id=BASE_FRAME,
            pose=PWC(pose=pose_msg(ts, ox, oy, 0.0, oyaw), covariance=cov),
            twist=TWC(
                twist=ts.types["geometry_msgs/msg/Twist"](linear=V3(x=vm, y=0.0, z=0.0), angular=V3(x=0.0, y=0.0, z=wm)),
                covariance=twist_cov,
            ),
        )
        msgs.append((stamp, stamp + delay(), stamp, TOPIC_ODOM, ts.serialize_cdr(msg, T_ODOM)))
        drive.odoms += 1

    # matched landmarks per scan, observed in the vehicle frame from the true pose
    ML = ts.types["map_scorer_msgs/msg/MatchedLandmark"]
    lx = np.array([lm.x for lm in landmarks])
    ly = np.array([lm.y for lm in landmarks])
    lz = np.array([lm.z for lm in landmarks])
    for j in range(n_scan):
        stamp = t0 + j * (NS // SCAN_HZ) + SCAN_OFFSET_NS
        t_s = (stamp - t0) / NS
        x, y, yaw, _, _ = truth(t_s)
        dx, dy = lx - x, ly - y
        rng_m = np.hypot(dx, dy)
        u = rng.uniform(size=len(landmarks))
        matches = []
        empty = rng.uniform() < EMPTY_SCAN_P
        for i in np.argsort(rng_m):
            lm = landmarks[i]
            if rng_m[i] > MATCH_RANGE or empty:
                continue
            if lm.transient and d != 0:
                continue
            if lm.cls == CLASS_CORNER:                          # seen from the road side only
                bearing_from_lm = math.atan2(-dy[i], -dx[i])
                if abs(math.remainder(bearing_from_lm - lm.facing, 2 * math.pi)) > math.radians(100):
                    continue
            p = lm.p_detect * (1 - 0.35 * (rng_m[i] / MATCH_RANGE) ** 2)
            if u[i] >= p:
                continue
            c, s = math.cos(yaw), math.sin(yaw)
            bx = c * dx[i] + s * dy[i] + rng.normal(0, 0.03)
            by = -s * dx[i] + c * dy[i] + rng.normal(0, 0.03)
            bz = lz[i] + rng.normal(0, 0.05)
            matches.append(ML(landmark_id=lm.id, observed=point(ts, bx, by, bz)))
            drive.detections[lm.id] += 1
        msg = ts.types[T_MATCHES](header=header(ts, stamp, BASE_FRAME), matches=matches)
        msgs.append((stamp, stamp + delay(), stamp, TOPIC_MATCHES, ts.serialize_cdr(msg, T_MATCHES)))
        drive.scans += 1
        drive.empty_scans += int(not matches)
        drive.matches += len(matches)

    topic_rank = {t: i for i, (t, _) in enumerate(TOPICS)}
    msgs.sort(key=lambda m: (m[1], topic_rank[m[3]]))            # the recorder writes in receive order
    drive.messages = msgs
    return drive


# --------------------------------------------------------------------------- writers


def qos_profiles():
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    inf = QosTime(9223372036, 854775807)

    def q(depth, rel, dur):
        return Qos(QosHistory.KEEP_LAST, depth, rel, dur, inf, inf, QosLiveliness.AUTOMATIC, inf, False)

    return {
        TOPIC_MAP: [q(1, QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL)],
        TOPIC_POSE: [q(10, QosReliability.RELIABLE, QosDurability.VOLATILE)],
        TOPIC_MATCHES: [q(10, QosReliability.RELIABLE, QosDurability.VOLATILE)],
        TOPIC_ODOM: [q(5, QosReliability.BEST_EFFORT, QosDurability.VOLATILE)],
    }


def qos_v8_string(topic: str) -> str:
    from rosbags.rosbag2.metadata import dump_qos_v8

    return dump_qos_v8(qos_profiles()[topic])


def write_rosbags_bag(ts, path: Path, drive: Drive, types: dict[str, str]) -> None:
    """A rosbag2 directory by rosbags' Writer: version 8, MCAP storage, uncompressed chunks."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    qos = qos_profiles()
    with Writer(path, version=8, storage_plugin=StoragePlugin.MCAP) as w:
        conns = {}
        for topic, _ in TOPICS:
            conns[topic] = w.add_connection(topic, types[topic], typestore=ts, offered_qos_profiles=qos[topic])
        for _, log, _, topic, data in drive.messages:
            w.write(conns[topic], log, data)


def schema_text(ts, typ: str) -> bytes:
    text, _ = ts.generate_msgdef(typ, ros_version=2)
    return text.encode()


def write_mcap_file(ts, path: Path, messages, *, compression: str, chunked: bool, flavor: str,
                    rosbag2_metadata: dict | None = None, chunk_size: int = MCAP_CHUNK_SIZE) -> None:
    """A bare ros2-profile MCAP by the `mcap` package.

    flavor 'jazzy': channel metadata has topic_type_hash, publish_time = sender stamp;
    'humble': offered_qos_profiles only, publish_time = log_time.
    """
    from mcap.writer import CompressionType, Writer

    comp = {"lz4": CompressionType.LZ4, "zstd": CompressionType.ZSTD, "": CompressionType.NONE}[compression]
    with path.open("wb") as f:
        w = Writer(f, chunk_size=chunk_size, compression=comp, use_chunking=chunked)
        w.start(profile="ros2", library="make_bags.py (mcap-python)")
        channels = {}
        schemas = {}
        for topic, typ in TOPICS:
            if typ not in schemas:
                schemas[typ] = w.register_schema(typ, "ros2msg", schema_text(ts, typ))
            meta = {"offered_qos_profiles": qos_v8_string(topic)}
            if flavor == "jazzy":
                meta["topic_type_hash"] = ts.hash_rihs01(typ)
            channels[topic] = w.register_channel(topic, "cdr", schemas[typ], meta)
        for stamp, log, _, topic, data in messages:
            publish = stamp if flavor == "jazzy" else log
            w.add_message(channels[topic], log_time=log, data=data, publish_time=publish, sequence=0)
        if rosbag2_metadata is not None:
            w.add_metadata("rosbag2", rosbag2_metadata)
        w.finish()


def bag_metadata_v8(ts, files: list[tuple[str, list]]) -> dict:
    """metadata.yaml content (version 8) for MCAP files given as (name, messages)."""
    allmsgs = [m for _, ms in files for m in ms]
    start = min(m[1] for m in allmsgs)
    end = max(m[1] for m in allmsgs)
    counts = Counter(m[3] for m in allmsgs)
    return {
        "rosbag2_bagfile_information": {
            "version": 8,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": end - start},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": len(allmsgs),
            "topics_with_message_count": [
                {
                    "topic_metadata": {
                        "name": topic,
                        "type": typ,
                        "serialization_format": "cdr",
                        "offered_qos_profiles": qos_v8_string(topic),
                        "type_description_hash": ts.hash_rihs01(typ),
                    },
                    "message_count": counts[topic],
                }
                for topic, typ in TOPICS
            ],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [name for name, _ in files],
            "files": [
                {
                    "path": name,
                    "starting_time": {"nanoseconds_since_epoch": min(m[1] for m in ms)},
                    "duration": {"nanoseconds": max(m[1] for m in ms) - min(m[1] for m in ms)},
                    "message_count": len(ms),
                }
                for name, ms in files
            ],
            "custom_data": {},
            "ros_distro": "jazzy",
        }
    }


def dump_yaml(obj) -> str:
    from ruamel.yaml import YAML

    y = YAML(typ="safe")
    y.default_flow_style = False
    s = io.StringIO()
    y.dump(obj, s)
    return s.getvalue()


# --------------------------------------------------------------------------- MCAP walking


@dataclass
class ChunkFact:
    index: int
    offset: int              # of the chunk record (opcode byte)
    end: int                 # offset after the record
    data_offset: int         # of the (compressed) records bytes
    data_len: int
    compression: str
    crc: int
    messages: list           # (offset_in_file_if_uncompressed_or_None, record_end, channel_id, log_time)


def walk_mcap(buf: bytes) -> tuple[list, list[ChunkFact], dict[int, str]]:
    """An independent minimal MCAP walk: top-level records and the chunks' message records."""
    import lz4.frame
    import zstandard

    assert buf[:8] == MAGIC, "bad magic"
    pos, records, chunks, topics = 8, [], [], {}

    def walk_inner(data: bytes, base: int | None):
        p, out = 0, []
        while p < len(data):
            op = data[p]
            ln = struct.unpack_from("<Q", data, p + 1)[0]
            body = p + 9
            if op == 0x04:
                # channel: id u16, schema_id u16, topic (u32 length + bytes), ...
                cid, _schema, tlen = struct.unpack_from("<HHI", data, body)
                topics[cid] = data[body + 8: body + 8 + tlen].decode()
            elif op == 0x05:
                cid, _seq, log = struct.unpack_from("<HIQ", data, body)
                out.append(((base + p) if base is not None else None,
                            (base + body + ln) if base is not None else None, cid, log))
            p = body + ln
        return out

    while pos + 9 <= len(buf):
        op = buf[pos]
        ln = struct.unpack_from("<Q", buf, pos + 1)[0]
        body = pos + 9
        if body + ln > len(buf):
            records.append((op, pos, None))                     # cut short
            break
        records.append((op, pos, body + ln))
        if op == 0x04:
            walk_inner(buf[pos: body + ln], None)
        elif op == 0x05:
            pass
        elif op == 0x06:
            _st, _en, usize, crc, clen = struct.unpack_from("<QQQII", buf, body)
            comp = buf[body + 32: body + 32 + clen].decode()
            dlen = struct.unpack_from("<Q", buf, body + 32 + clen)[0]
            doff = body + 32 + clen + 8
            raw = buf[doff: doff + dlen]
            if comp == "zstd":
                raw = zstandard.ZstdDecompressor().decompress(raw, max_output_size=usize)
            elif comp == "lz4":
                raw = lz4.frame.decompress(raw)
            msgs = walk_inner(raw, doff if comp == "" else None)
            chunks.append(ChunkFact(len(chunks), pos, body + ln, doff, dlen, comp, crc, msgs))
        pos = body + ln
        if op == 0x02:                                          # footer
            break
    return records, chunks, topics


def corrupt_copy(src_path: Path, dst_path: Path, where: str) -> dict:
    """Copy src with 16 bytes XOR-ed 0xFF inside the compressed data of its middle chunk."""
    import zstandard

    src = bytearray(src_path.read_bytes())
    _, chunks, topics = walk_mcap(bytes(src))
    bad = chunks[len(chunks) // 2]
    flip_at = bad.data_offset + (bad.data_len // 2 if where == "middle" else 0)
    flip_len = 16
    for k in range(flip_at, flip_at + flip_len):
        src[k] ^= 0xFF
    dst_path.write_bytes(bytes(src))
    data = bytes(src[bad.data_offset: bad.data_offset + bad.data_len])
    try:
        raw = zstandard.ZstdDecompressor().decompress(data, max_output_size=1 << 24)
        if zlib.crc32(raw) == bad.crc:
            raise AssertionError(f"{dst_path}: the damage is undetectable")
        damage = "the chunk still decompresses (to the right size); its CRC does not match"
    except zstandard.ZstdError as e:
        damage = f"zstd decompression fails ({e})"
    bad_topics = Counter(topics[m[2]] for m in bad.messages)
    return dict(
        writer=f"damaged copy of {src_path.name}", source=src_path.name, chunks=len(chunks),
        damaged_chunk_index=bad.index, damaged_chunk_offset=bad.offset, damaged_chunk_crc=bad.crc,
        flipped_bytes=[flip_at, flip_at + flip_len],
        damaged_chunk_messages=len(bad.messages),
        damaged_chunk_messages_per_topic={t: bad_topics.get(t, 0) for t, _ in TOPICS},
        damaged_chunk_log_time_ns=[min(m[3] for m in bad.messages), max(m[3] for m in bad.messages)],
        messages_intact=sum(len(c.messages) for c in chunks) - len(bad.messages), damage=damage,
        note="total_messages/messages_per_topic are what the file claims (its summary is unchanged)",
    )


# --------------------------------------------------------------------------- verification


def read_with_rosbags(ts, path: Path) -> list:
    """[(topic, log_time, raw bytes)] through AnyReader; every message deserialized."""
    from rosbags.highlevel import AnyReader

    out = []
    with AnyReader([path], default_typestore=ts) as r:
        for conn, t, raw in r.messages():
            r.deserialize(raw, conn.msgtype)
            ts.deserialize_cdr(raw, conn.msgtype)               # and with our store
            out.append((conn.topic, t, bytes(raw)))
    return out


def read_with_mcap(path: Path) -> tuple[list, object]:
    from mcap.reader import make_reader

    out = []
    with path.open("rb") as f:
        r = make_reader(f)
        header = r.get_header()
        assert header.profile == "ros2", header.profile
        summary = r.get_summary()
        for schema, channel, msg in r.iter_messages(log_time_order=False):
            assert schema is not None and schema.encoding == "ros2msg", channel.topic
            assert channel.message_encoding == "cdr"
            out.append((channel.topic, msg.log_time, bytes(msg.data)))
    return out, summary


def probe_rosbags(ts, path: Path) -> str:
    """What rosbags' AnyReader makes of a damaged fixture (reported, not asserted)."""
    from rosbags.highlevel import AnyReader

    n = 0
    try:
        with AnyReader([path], default_typestore=ts) as r:
            for conn, _, raw in r.messages():
                r.deserialize(raw, conn.msgtype)
                n += 1
        return f"{n} messages, no error"
    except Exception as e:  # noqa: BLE001
        return f"{n} messages, then {type(e).__name__}: {str(e)[:160]}"


def probe_mcap(path: Path, validate_crcs: bool) -> str:
    from mcap.reader import make_reader

    n = 0
    try:
        with path.open("rb") as f:
            for _ in make_reader(f, validate_crcs=validate_crcs).iter_messages(log_time_order=False):
                n += 1
        return f"{n} messages, no error"
    except Exception as e:  # noqa: BLE001
        return f"{n} messages, then {type(e).__name__}: {str(e)[:160]}"


def same_messages(got: list, want: list, what: str) -> None:
    key = lambda m: (m[1], m[0], m[2])  # noqa: E731
    g, w = sorted(got, key=key), sorted(want, key=key)
    if g != w:
        raise AssertionError(f"{what}: {len(got)} messages differ from the {len(want)} expected")


# --------------------------------------------------------------------------- main


def per_topic(messages) -> dict[str, int]:
    c = Counter(m[3] for m in messages)
    return {t: c.get(t, 0) for t, _ in TOPICS}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("outdir", type=Path)
    ap.add_argument("--no-verify", action="store_true", help="skip reading everything back")
    args = ap.parse_args()
    t_start = time.perf_counter()

    ts = types_def.typestore()
    out = args.outdir / "bags"
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)

    rng = np.random.default_rng(SEED)
    landmarks = make_landmarks(rng)
    drives = [simulate_drive(ts, d, landmarks, np.random.default_rng([SEED, d])) for d in range(N_DRIVES)]
    wrong = simulate_drive(ts, 0, landmarks, np.random.default_rng([SEED, 99]), pose_type=T_POSE_STAMPED, seconds=10.0)

    with (out / "prior_map.csv").open("w") as f:
        f.write("id,x,y,z,class\n")
        for lm in sorted(landmarks, key=lambda lm: lm.id):
            f.write(f"{lm.id},{lm.x!r},{lm.y!r},{lm.z!r},{CLASS_NAMES[lm.cls]}\n")

    fixtures: list[dict] = []
    std_types = dict(TOPICS)

    def fixture(path: str, variant: str, messages, **extra):
        entry = {
            "path": path,
            "variant": variant,
            "total_messages": len(messages),
            "messages_per_topic": per_topic(messages),
            "topic_types": dict(extra.pop("types", std_types)),
        }
        entry.update(extra)
        fixtures.append(entry)
        return entry

    # the reference: rosbags Writer
    for d in drives:
        write_rosbags_bag(ts, out / f"drive{d.index}", d, std_types)
        fixture(f"drive{d.index}", "reference", d.messages, drive=d.index,
                writer=f"rosbags-{pkg_version('rosbags')} rosbag2 Writer", storage="mcap", bag_version=8,
                chunk_compression="", chunked=True, files=[f"drive{d.index}/drive{d.index}.mcap"])

    d1, d2 = drives[1], drives[2]
    mcap_writer = f"mcap-{pkg_version('mcap')} (python)"
    jazzy_meta = {"serialized_metadata": dump_yaml(bag_metadata_v8(ts, [("drive1.mcap", d1.messages)])["rosbag2_bagfile_information"])}
    variants = [
        ("drive1_lz4.mcap", "mcap_lz4", "lz4", True, "jazzy", jazzy_meta),
        ("drive1_zstd.mcap", "mcap_zstd", "zstd", True, "humble", {"ROS_DISTRO": "humble"}),
        ("drive1_unchunked.mcap", "mcap_unchunked", "", False, "jazzy", None),
        ("drive1_uncompressed_chunked.mcap", "mcap_uncompressed_chunked", "", True, "humble", None),
    ]
    for name, variant, comp, chunked, flavor, meta in variants:
        write_mcap_file(ts, out / name, d1.messages, compression=comp, chunked=chunked, flavor=flavor, rosbag2_metadata=meta)
        _, chunks, _ = walk_mcap((out / name).read_bytes())
        fixture(name, variant, d1.messages, drive=1, writer=mcap_writer, chunk_compression=comp, chunked=chunked,
                chunks=len(chunks), chunk_size_limit=MCAP_CHUNK_SIZE if chunked else None,
                flavor=flavor, rosbag2_metadata_record=sorted(meta) if meta else None,
                files=[name])

    # drive2 split in two files at the middle of its log time
    split_dir = out / "drive2_split"
    split_dir.mkdir()
    mid = d2.start_ns + int(DRIVE_S / 2 * NS)
    parts = [("drive2_split_0.mcap", [m for m in d2.messages if m[1] < mid]),
             ("drive2_split_1.mcap", [m for m in d2.messages if m[1] >= mid])]
    meta = bag_metadata_v8(ts, parts)
    for name, ms in parts:
        write_mcap_file(ts, split_dir / name, ms, compression="zstd", chunked=True, flavor="jazzy",
                        rosbag2_metadata={"serialized_metadata": dump_yaml(meta["rosbag2_bagfile_information"])})
    (split_dir / "metadata.yaml").write_text(dump_yaml(meta))
    fixture("drive2_split", "split", d2.messages, drive=2, writer=mcap_writer + " + metadata.yaml by make_bags.py",
            storage="mcap", bag_version=8, chunk_compression="zstd", chunked=True,
            files=[f"drive2_split/{n}" for n, _ in parts],
            files_messages={n: per_topic(ms) for n, ms in parts}, split_log_time_ns=mid)

    # truncated: the chunked uncompressed file cut at 60 %
    src = (out / "drive1_uncompressed_chunked.mcap").read_bytes()
    cut = int(len(src) * 0.6)
    (out / "drive1_truncated.mcap").write_bytes(src[:cut])
    _, chunks, topics = walk_mcap(src)
    complete = [c for c in chunks if c.end <= cut]
    partial = [c for c in chunks if c.offset < cut < c.end]
    in_complete = [(topics[m[2]], m) for c in complete for m in c.messages]
    bytes_before = [(topics[m[2]], m) for c in chunks for m in c.messages if m[1] <= cut]
    fixture("drive1_truncated.mcap", "truncated", d1.messages, drive=1, writer="cut copy of drive1_uncompressed_chunked.mcap",
            source="drive1_uncompressed_chunked.mcap", original_size=len(src), cut_at_byte=cut,
            chunks_complete_before_cut=len(complete),
            cut_inside_chunk=(partial[0].index if partial else None),
            cut_chunk_messages=(len(partial[0].messages) if partial else 0),
            messages_before_cut=len(in_complete),
            messages_before_cut_per_topic={t: sum(1 for tt, _ in in_complete if tt == t) for t, _ in TOPICS},
            messages_fully_before_cut_bytewise=len(bytes_before),
            note=("total_messages/messages_per_topic are what the intact file holds; messages_before_cut "
                  "counts the messages of the chunks complete before the cut (what a chunk-wise reader "
                  "recovers); the chunks are uncompressed, so messages_fully_before_cut_bytewise also "
                  "counts the whole message records inside the cut chunk"))

    # corrupt: zstd copies of drive1 with bytes flipped in the middle chunk's compressed data.
    # Mid-data (zstd has no checksum here: the chunk still decompresses, only its CRC tells) and
    # at the start of the compressed data (the zstd frame magic: decompression fails).
    for name, variant, where in (("drive1_corrupt_chunk.mcap", "corrupt_chunk", "middle"),
                                 ("drive1_corrupt_chunk_frame.mcap", "corrupt_chunk_frame", "start")):
        fixture(name, variant, d1.messages, drive=1, **corrupt_copy(out / "drive1_zstd.mcap", out / name, where))

    nab = out / "not_a_bag"
    nab.mkdir()
    (nab / "README.txt").write_text("Not a bag: a directory with a text file only (a fixture of make_bags.py).\n")
    fixture("not_a_bag", "not_a_bag", [], types={}, files=["not_a_bag/README.txt"])
    fixtures[-1]["messages_per_topic"] = {}

    wt_types = {**std_types, TOPIC_POSE: T_POSE_STAMPED}
    write_rosbags_bag(ts, out / "wrong_type", wrong, wt_types)
    fixture("wrong_type", "wrong_type", wrong.messages, types=wt_types, drive=0, seconds=10.0,
            writer=f"rosbags-{pkg_version('rosbags')} rosbag2 Writer", storage="mcap", bag_version=8,
            files=["wrong_type/wrong_type.mcap"])

    # sizes
    for fx in fixtures:
        p = out / fx["path"]
        fx["size_bytes"] = sum(f.stat().st_size for f in p.rglob("*") if f.is_file()) if p.is_dir() else p.stat().st_size

    # verification
    if not args.no_verify:
        ref = {d.index: [(m[3], m[1], m[4]) for m in d.messages] for d in drives}
        for fx in fixtures:
            p = out / fx["path"]
            v = fx["variant"]
            if v == "not_a_bag":
                fx["reader_behaviour"] = {"rosbags": probe_rosbags(ts, p)}
                continue
            if v in ("truncated", "corrupt_chunk", "corrupt_chunk_frame"):
                fx["reader_behaviour"] = {"rosbags": probe_rosbags(ts, p),
                                          "mcap": probe_mcap(p, False),
                                          "mcap_validate_crcs": probe_mcap(p, True)}
                continue
            want = ref[fx["drive"]] if v != "wrong_type" else [(m[3], m[1], m[4]) for m in wrong.messages]
            got = read_with_rosbags(ts, p)
            same_messages(got, want, f"{fx['path']} (rosbags AnyReader)")
            files = [out / f for f in fx["files"]]
            got = []
            summaries = []
            for f in files:
                ms, summ = read_with_mcap(f)
                got += ms
                assert summ is not None and summ.statistics is not None, f"{f}: no summary/statistics"
                counts = Counter(ms_[0] for ms_ in ms)
                stat = {summ.channels[c].topic: n for c, n in summ.statistics.channel_message_counts.items()}
                assert all(stat.get(t, 0) == counts.get(t, 0) for t, _ in TOPICS), (f, stat, counts)
                summaries.append(len(summ.chunk_indexes))
            same_messages(got, want, f"{fx['path']} (mcap reader)")
            fx["verified"] = {"rosbags": f"AnyReader: {len(want)} messages, all decoded, bytes equal to the reference",
                              "mcap": f"mcap reader: {len(got)} messages equal; summary chunk indexes {summaries}"}

    scenario = {
        "seed": SEED,
        "road": {"shape": "stadium loop, counter-clockwise", "straight_m": STRAIGHT, "radius_m": RADIUS,
                 "length_m": LOOP},
        "speed_mps": SPEED,
        "pose_hz": POSE_HZ, "scan_hz": SCAN_HZ, "match_range_m": MATCH_RANGE,
        "frames": {"pose": MAP_FRAME, "matches": BASE_FRAME, "odom": ODOM_FRAME, "odom_child": BASE_FRAME},
        "topics": std_types,
        "landmark_ids": sorted(lm.id for lm in landmarks),
        "landmark_classes": {str(lm.id): CLASS_NAMES[lm.cls] for lm in sorted(landmarks, key=lambda lm: lm.id)},
        "transient_ids": sorted(lm.id for lm in landmarks if lm.transient),
        "transient_rule": "matched in drive 0 only",
        "drives": [
            {
                "drive": d.index,
                "start_ns": d.start_ns,
                "first_log_time_ns": d.messages[0][1],
                "last_log_time_ns": d.messages[-1][1],
                "poses": d.poses, "odometry": d.odoms, "scans": d.scans, "empty_scans": d.empty_scans,
                "matches": d.matches,
                "landmarks_matched": len(d.detections),
                "detections_per_landmark": {str(k): d.detections[k] for k in sorted(d.detections)},
            }
            for d in drives
        ],
    }
    expected = {
        "generator": "tests/python/make_bags.py",
        "rosbags": pkg_version("rosbags"),
        "mcap": pkg_version("mcap"),
        "scenario": scenario,
        "fixtures": fixtures,
    }
    for fx in fixtures:                                         # no absolute paths in the file
        for k, v in fx.get("reader_behaviour", {}).items():
            fx["reader_behaviour"][k] = v.replace(str(out) + "/", "")
    (out / "expected.json").write_text(json.dumps(expected, indent=1) + "\n")

    for fx in fixtures:
        print(f"{fx['path']:36s} {fx['variant']:26s} {fx['size_bytes']:>9d} B {fx['total_messages']:>5d} msgs")
        for k, v in {**fx.get("verified", {}), **fx.get("reader_behaviour", {})}.items():
            print(f"    {k}: {v}")
    print(f"wrote {out} in {time.perf_counter() - t_start:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
