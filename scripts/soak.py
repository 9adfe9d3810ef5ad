#!/usr/bin/env python3
"""Soak test of the live node: under load for a long time (not run in CI).

An rclpy localiser at ten times a VLP-16's rate drives the release node for --minutes (30):
500 poses/s (PoseWithCovarianceStamped) and 100 scans/s of 200 matches each, published as
pre-serialised CDR bytes (templates serialised once with rclpy.serialization, only the stamp,
position and heading patched in place), so that what is measured is the node, not rclpy's
message conversion. The road is 500 m of 2,000 landmarks (4 per metre), driven back and forth
at 10 m/s; each scan matches the 200 nearest landmarks the localiser sees there (every 13th
landmark is never matched, every 5th only one way, so that the score model has something to
fit). Sessions end every --session-s (180 s), alternately by ~/end_session
(std_srvs/Trigger; the publisher pauses until the node has taken everything, so the reply's
"(N poses, M matches used)" can be held to what was published) and by a stamp jump of
2 x session_gap_s (the node ends the session on the next pose; checked from the session's
record in the state directory). ~/prune_map is called every 10 s (the modes in turn, a refit
at every --refit-every-th call, 6), and a late subscriber joins the latched ~/scored_map,
~/pruned_map and ~/markers every --late-every-s (60 s), waits for the whole maps and leaves.

The script starts the node itself, with config/map_scorer.yaml and a fresh state directory
under --out, samples the node's RSS (/proc/PID/status) and CPU (/proc/PID/stat) every second,
reads /diagnostics, stops by itself (the run, a drain of at most 60 s, the node's SIGINT
shutdown of at most 30 s; a watchdog kills everything past --minutes + 5 min) and prints a
summary; OUT/soak.json holds every sample, OUT/node.log the node's output. Exit status 0 when
nothing was lost and the node exited 0 (the RSS and latency figures are for reading: a run of a
minute or two has not warmed up, its RSS still climbs).

Run inside a private network namespace (DDS discovery is multicast; the script refuses to
run where it sees any interface but lo), from the repository's root:

    scripts/netns-run 'RMW_IMPLEMENTATION=rmw_fastrtps_cpp .cache/venv/jazzy/bin/python \\
        scripts/soak.py --minutes 30 --bin target/release/map_scorer --out /tmp/soak'

What the figures mean:
- rates: what the publisher achieved (messages published / time publishing, the pauses
  around ~/end_session excluded), beside the target; the publisher's lag behind its
  schedule (p99, max) says whether it kept up.
- RSS growth beyond the stored sessions: between the first end_session checkpoint after
  --warmup-s and the last one (both taken with no session open, after the refit), the growth
  of the node's RSS less the growth of the state directory's bytes (the JSON of the stored
  sessions), as a share of the RSS at the first checkpoint; the target is < 5 %. The JSON
  text is a proxy for what the sessions hold in memory (the per-session RSS and state
  increments are printed beside it).
- latency: the node's scan_latency_p50_ms / _p99_ms (receipt to core, over its last 10,000
  scans, i.e. the last 100 s at 100 scans/s). The node publishes no maximum: "max" here is
  the largest windowed p99 seen (a lower bound of the true maximum), with the peak backlog
  of scans (queue_peak.matches) over the scan rate as an estimate from above.
- lost: published poses and scans against the node's poses_in / scans_in, every drops.*
  counter and undecodable (all must be 0), and per session the poses and matches used
  against what was published in it.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import statistics
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
sys.path.insert(0, str(REPO / "tests" / "python"))
from node_interop import END_RE, refuse_unless_isolated, whole_map  # noqa: E402

NS = 1_000_000_000
T0 = 1_700_000_000 * NS
POSE_HZ = 500
SCAN_EVERY = 5                    # a scan with every 5th pose: 100 scans/s
MATCHES = 200
POSE_PERIOD = NS // POSE_HZ       # 2 ms of stamp time
SPEED = 10.0                      # m/s, back and forth along the road
ROAD_M = 500                      # landmark columns 0..499, 1 m apart
LANES = (-16.0, -8.0, 8.0, 16.0)  # 4 landmarks per column: 2000 in all
SESSION_GAP_S = 60.0
NODE = "/map_scorer"
DRAIN_TIMEOUT_S = 60.0
STOP_TIMEOUT_S = 30.0

# Sentinels to find the fields to patch in the serialised templates.
SENT_SEC, SENT_NSEC = 0x5A5B5C5D, 0x1A2B3C4D
SENT_X, SENT_QZ, SENT_QW = 12345.678901, 0.123456789, 0.987654321


def log(msg: str) -> None:
    print(f"[soak {time.strftime('%H:%M:%S')}] {msg}", flush=True)


# --------------------------------------------------------------------------- /proc


class ProcStat:
    """RSS and CPU seconds of one process, from /proc."""

    TICK = os.sysconf("SC_CLK_TCK")

    def __init__(self, pid: int) -> None:
        self.pid = pid

    def status(self) -> dict:
        out = {}
        with open(f"/proc/{self.pid}/status") as f:
            for line in f:
                k, _, v = line.partition(":")
                if k in ("VmRSS", "VmHWM", "RssAnon", "RssFile", "Threads"):
                    out[k] = int(v.split()[0])
        return out

    def cpu_s(self) -> float:
        with open(f"/proc/{self.pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / self.TICK


def dir_bytes(path: Path) -> tuple[int, int]:
    """(bytes, session files) under a state directory."""
    total, sessions = 0, 0
    for root, _, files in os.walk(path):
        for name in files:
            try:
                total += os.path.getsize(os.path.join(root, name))
            except OSError:
                pass  # a temporary file renamed meanwhile
            if root.endswith("sessions") and name.endswith((".json", ".rec")):
                sessions += 1
    return total, sessions


def pct(values: list, q: float):
    if not values:
        return None
    v = sorted(values)
    return v[min(len(v) - 1, int(round((len(v) - 1) * q)))]


# --------------------------------------------------------------------------- templates


def offset_of(buf: bytes, fmt: str, value) -> int:
    needle = struct.pack(fmt, value)
    at = buf.find(needle)
    if at < 0 or buf.find(needle, at + 1) >= 0:
        raise RuntimeError(f"sentinel {value!r} not found exactly once in a template")
    return at


class Templates:
    """Serialised messages, serialised once; publish() patches stamp (and pose) in place."""

    def __init__(self) -> None:
        from geometry_msgs.msg import Point, PoseWithCovarianceStamped
        from map_scorer_msgs.msg import Landmark, LandmarkMap, MatchedLandmark, MatchedLandmarks
        from rclpy.serialization import deserialize_message, serialize_message

        lms = []
        for col in range(ROAD_M):
            for lane, y in enumerate(LANES):
                lid = col * len(LANES) + lane + 1
                lms.append(Landmark(id=lid, landmark_class=1 + (lane % 2),
                                    position=Point(x=col + 0.5, y=y, z=0.0)))
        self.map_msg = LandmarkMap(landmarks=lms, part=0, parts=1)
        self.map_msg.header.frame_id = "map"
        self.map_msg.header.stamp.sec = T0 // NS - 10

        p = PoseWithCovarianceStamped()
        p.header.frame_id = "map"
        p.header.stamp.sec, p.header.stamp.nanosec = SENT_SEC, SENT_NSEC
        p.pose.pose.position.x = SENT_X
        p.pose.pose.orientation.z, p.pose.pose.orientation.w = SENT_QZ, SENT_QW
        raw = serialize_message(p)
        self.pose = bytearray(raw)
        self.pose_sec = offset_of(raw, "<i", SENT_SEC)
        self.pose_nsec = offset_of(raw, "<I", SENT_NSEC)
        self.pose_x = offset_of(raw, "<d", SENT_X)
        self.pose_qz = offset_of(raw, "<d", SENT_QZ)
        self.pose_qw = offset_of(raw, "<d", SENT_QW)

        # One scan per metre of road and direction: the 200 nearest landmarks the localiser
        # matches there, observed in the vehicle frame. So that the score model has something
        # to fit, every 13th landmark is never matched (gone since the map was made) and every
        # 5th only when driving +x (hidden the other way).
        self.scans: dict[tuple[int, int], bytearray] = {}
        self.scan_sec = self.scan_nsec = None
        for direction in (1, -1):
            for col in range(ROAD_M):
                vx = col + 0.5
                s = MatchedLandmarks()
                s.header.frame_id = "base_link"
                s.header.stamp.sec, s.header.stamp.nanosec = SENT_SEC, SENT_NSEC
                for c in sorted(range(ROAD_M), key=lambda c: (abs(c - col), c)):
                    for lane, y in enumerate(LANES):
                        lid = c * len(LANES) + lane + 1
                        if lid % 13 == 0 or (lid % 5 == 0 and direction < 0):
                            continue
                        if len(s.matches) < MATCHES:
                            dx, dy = (c + 0.5 - vx) * direction, y * direction
                            s.matches.append(MatchedLandmark(landmark_id=lid, observed=Point(x=dx, y=dy, z=0.0)))
                    if len(s.matches) >= MATCHES:
                        break
                raw = serialize_message(s)
                if self.scan_sec is None:
                    self.scan_sec = offset_of(raw, "<i", SENT_SEC)
                    self.scan_nsec = offset_of(raw, "<I", SENT_NSEC)
                self.scans[(col, direction)] = bytearray(raw)
        self.scan_bytes = len(self.scans[(0, 1)])

        # Self-check: a patched template reads back as the message meant.
        b = self.pose_bytes(T0 + 7 * POSE_PERIOD, 42.25, -1)
        m = deserialize_message(b, PoseWithCovarianceStamped)
        assert (m.header.stamp.sec, m.header.stamp.nanosec) == (T0 // NS, 7 * POSE_PERIOD), m.header
        assert m.pose.pose.position.x == 42.25 and m.pose.pose.orientation.z == 1.0, m.pose
        assert m.header.frame_id == "map"
        b = self.scan_bytes_at(T0 + 5 * POSE_PERIOD, 42.25, -1)
        m = deserialize_message(b, MatchedLandmarks)
        assert (m.header.stamp.sec, m.header.stamp.nanosec) == (T0 // NS, 5 * POSE_PERIOD)
        assert len(m.matches) == MATCHES and len({x.landmark_id for x in m.matches}) == MATCHES

    def pose_bytes(self, t_ns: int, x: float, direction: int) -> bytes:
        b = self.pose
        struct.pack_into("<iI", b, self.pose_sec, t_ns // NS, t_ns % NS)
        struct.pack_into("<d", b, self.pose_x, x)
        # yaw 0 (qz 0, qw 1) driving +x, yaw pi (qz 1, qw 0) driving -x
        struct.pack_into("<d", b, self.pose_qz, 0.0 if direction > 0 else 1.0)
        struct.pack_into("<d", b, self.pose_qw, 1.0 if direction > 0 else 0.0)
        return bytes(b)

    def scan_bytes_at(self, t_ns: int, x: float, direction: int) -> bytes:
        b = self.scans[(min(ROAD_M - 1, max(0, int(x))), direction)]
        struct.pack_into("<iI", b, self.scan_sec, t_ns // NS, t_ns % NS)
        return bytes(b)


def position(k: int) -> tuple[float, int]:
    """Vehicle x and direction at pose k of a session: back and forth along the road."""
    s = SPEED * k * POSE_PERIOD / NS
    period = 2.0 * ROAD_M
    u = s % period
    return (u, 1) if u < ROAD_M else (period - u, -1)


# --------------------------------------------------------------------------- the soak


class Soak:
    def __init__(self, args) -> None:
        self.args = args
        self.out = Path(args.out).resolve()
        self.out.mkdir(parents=True, exist_ok=True)
        stamp = time.strftime("%Y%m%d-%H%M%S")
        self.state = self.out / f"state-{stamp}-{os.getpid()}"
        self.state.mkdir()  # fresh: a new directory every run
        self.lock = threading.Lock()
        self.stop_flag = threading.Event()
        self.t_start = time.monotonic()
        # what was published
        self.poses = 0
        self.scans = 0
        self.publishing_s = 0.0
        self.lags: list[float] = []         # seconds behind schedule, per published pose (sampled)
        self.sessions: list[dict] = []      # per session: stamps, counts, how it ended, checks
        # what was observed
        self.diag: dict = {}
        self.diag_at = 0.0
        self.diag_samples: list[dict] = []
        self.samples: list[dict] = []
        self.checkpoints: list[dict] = []
        self.prunes: list[dict] = []
        self.prune_pending = None
        self.prune_n = 0
        self.late: list[dict] = []
        self.late_active = None
        self.proc = None
        self.proc_stat = None
        self.self_stat = ProcStat(os.getpid())
        self.events: list[str] = []

    # ---------------------------------------------------------------- node process

    def start_node(self) -> None:
        a = self.args
        params = [
            "--params-file", str(REPO / "config" / "map_scorer.yaml"),
            "-p", f"state_dir:={self.state}",
            "-p", f"session_gap_s:={SESSION_GAP_S}",
            "-p", f"input_queue_depth:={a.input_queue_depth}",
            "-p", f"input_backlog_messages:={a.input_backlog}",
        ]
        self.node_log = open(self.out / "node.log", "w")
        cmd = [a.bin, "--ros-args", *params]
        log("node: " + " ".join(cmd))
        self.proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=self.node_log, stderr=subprocess.STDOUT)
        self.proc_stat = ProcStat(self.proc.pid)

    def stop_node(self) -> int | None:
        if self.proc is None or self.proc.poll() is not None:
            return None if self.proc is None else self.proc.returncode
        self.proc.send_signal(signal.SIGINT)
        try:
            return self.proc.wait(timeout=STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            self.events.append(f"node did not exit {STOP_TIMEOUT_S:.0f} s after SIGINT: killed")
            self.proc.kill()
            self.proc.wait(timeout=10)
            return None

    # ---------------------------------------------------------------- rclpy

    def setup_rclpy(self) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PoseWithCovarianceStamped
        from map_scorer_msgs.msg import LandmarkMap, MatchedLandmarks
        from map_scorer_msgs.srv import PruneMap
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        from std_srvs.srv import Trigger

        rclpy.init()
        self.rclpy = rclpy
        self.n = Node("soak_localiser")
        rel = QoSProfile(depth=self.args.pub_depth, reliability=ReliabilityPolicy.RELIABLE,
                         history=HistoryPolicy.KEEP_LAST)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL, history=HistoryPolicy.KEEP_LAST)
        self.pub_pose = self.n.create_publisher(PoseWithCovarianceStamped, "/localisation/pose", rel)
        self.pub_scan = self.n.create_publisher(MatchedLandmarks, "/localisation/matched_landmarks", rel)
        self.pub_map = self.n.create_publisher(LandmarkMap, "/map/landmarks", latched)
        self.n.create_subscription(DiagnosticArray, "/diagnostics", self.on_diag, 10)
        self.end_client = self.n.create_client(Trigger, f"{NODE}/end_session")
        self.prune_client = self.n.create_client(PruneMap, f"{NODE}/prune_map")
        self.n.create_timer(1.0, self.sample)
        self.n.create_timer(self.args.prune_every_s, self.prune)
        self.n.create_timer(0.1, self.late_tick)
        self.spin_stop = threading.Event()
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.n)
        self.spin_thread = threading.Thread(target=self.spin, daemon=True)
        self.spin_thread.start()

    def spin(self) -> None:
        while not self.spin_stop.is_set():
            try:
                self.executor.spin_once(timeout_sec=0.1)
            except Exception as e:
                self.events.append(f"executor stopped: {e!r}")
                return

    def now(self) -> float:
        return time.monotonic() - self.t_start

    def on_diag(self, msg) -> None:
        for s in msg.status:
            if s.name != "map_scorer: pipeline":
                continue
            v = {kv.key: kv.value for kv in s.values}
            level = int.from_bytes(s.level, "little") if isinstance(s.level, bytes) else int(s.level)
            v["_level"] = level
            self.diag, self.diag_at = v, self.now()
            keep = {k: v.get(k) for k in ("session", "sessions_completed", "poses_in", "scans_in", "undecodable",
                                          "scan_latency_p50_ms", "scan_latency_p99_ms", "queue_queued.pose",
                                          "queue_queued.matches", "queue_peak.pose", "queue_peak.matches",
                                          "model_age_s", "window.dropped")}
            keep.update({k: x for k, x in v.items() if k.startswith("drops.") and x != "0"})
            keep["t"] = round(self.diag_at, 3)
            keep["level"] = level
            self.diag_samples.append(keep)

    def sample(self) -> None:
        """1 Hz: the node's RSS and CPU, the state directory, what was published."""
        if self.proc is None or self.proc.poll() is not None:
            return
        try:
            st = self.proc_stat.status()
            cpu = self.proc_stat.cpu_s()
        except OSError:
            return
        sb, sf = dir_bytes(self.state)
        with open("/proc/loadavg") as f:
            load1 = float(f.read().split()[0])
        self.samples.append({
            "t": round(self.now(), 3), "rss_kib": st.get("VmRSS"), "hwm_kib": st.get("VmHWM"),
            "rss_anon_kib": st.get("RssAnon"), "threads": st.get("Threads"), "node_cpu_s": cpu,
            "self_cpu_s": self.self_stat.cpu_s(), "state_bytes": sb, "state_sessions": sf,
            "poses_published": self.poses, "scans_published": self.scans,
            "publishing_s": round(self.publishing_s, 3), "load1": load1,
            "sessions_completed": self.diag.get("sessions_completed"),
        })

    # ---------------------------------------------------------------- prune_map, late subscriber

    def prune(self) -> None:
        from map_scorer_msgs.srv import PruneMap
        if self.prune_pending is not None or not self.prune_client.service_is_ready():
            return
        k = self.prune_n
        self.prune_n += 1
        R = PruneMap.Request
        variants = [
            dict(mode=R.MODE_AUTO, clear_pins=True),
            dict(mode=R.MODE_DROP_FRACTION, drop_fraction=0.2),
            dict(mode=R.MODE_KEEP_COUNT, keep_count=1500),
            dict(mode=R.MODE_UNCHANGED, keep_ids=[1, 2, 3], drop_ids=[4], clear_pins=True),
            dict(mode=R.MODE_DROP_FRACTION, drop_fraction=0.1),
            dict(mode=R.MODE_AUTO, clear_pins=True),
        ]
        kw = dict(variants[k % len(variants)])
        every = self.args.refit_every
        kw["refit"] = every > 0 and k % every == every - 1
        req = R(**kw)
        rec = {"t": round(self.now(), 3), "call": k, "mode": kw["mode"], "refit": kw["refit"]}
        self.prune_pending = rec
        fut = self.prune_client.call_async(req)

        def done(f, rec=rec):
            rec["latency_s"] = round(self.now() - rec["t"], 4)
            r = f.result()
            if r is not None:
                rec.update(success=bool(r.success), kept=r.kept_count, landmarks=r.landmark_count,
                           message=r.message[:160])
            self.prunes.append(rec)
            self.prune_pending = None

        fut.add_done_callback(done)

    def late_tick(self) -> None:
        """A late subscriber joins every --late-every-s, waits for the whole latched maps
        (at most 30 s) and leaves."""
        from map_scorer_msgs.msg import LandmarkMap, ScoredMap
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        from visualization_msgs.msg import MarkerArray
        now = self.now()
        a = self.late_active
        if a is None:
            last = self.late[-1]["t"] if self.late else 0.0
            if now - last < self.args.late_every_s or self.stop_flag.is_set():
                return
            qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL, history=HistoryPolicy.KEEP_LAST)
            a = {"t": round(now, 3), "scored": [], "pruned": [], "markers": 0, "subs": []}
            a["subs"] = [
                self.n.create_subscription(ScoredMap, f"{NODE}/scored_map", a["scored"].append, qos),
                self.n.create_subscription(LandmarkMap, f"{NODE}/pruned_map", a["pruned"].append, qos),
                self.n.create_subscription(MarkerArray, f"{NODE}/markers",
                                           lambda m, a=a: a.__setitem__("markers", a["markers"] + 1), qos),
            ]
            self.late_active = a
            return
        scored, pruned = whole_map(a["scored"]), whole_map(a["pruned"])
        whole = scored is not None and pruned is not None and a["markers"] > 0
        if whole or now - a["t"] > 30.0:
            for s in a["subs"]:
                self.n.destroy_subscription(s)
            self.late.append({
                "t": a["t"], "whole": whole, "wait_s": round(now - a["t"], 3),
                "scored_landmarks": len(scored.landmarks) if scored else None,
                "scored_parts": len(a["scored"]), "pruned_landmarks": len(pruned.landmarks) if pruned else None,
                "marker_arrays": a["markers"],
                "sessions_completed": self.diag.get("sessions_completed"),
            })
            self.late_active = None

    # ---------------------------------------------------------------- publishing

    def wait(self, cond, timeout: float) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if cond():
                return True
            if self.proc.poll() is not None:
                return cond()
            time.sleep(0.05)
        return cond()

    def drained(self, since: float) -> bool:
        d = self.diag
        return (self.diag_at > since and int(d.get("poses_in", -1)) >= self.poses
                and int(d.get("scans_in", -1)) >= self.scans
                and d.get("queue_queued.pose") == "0" and d.get("queue_queued.matches") == "0")

    def drive(self, t0_ns: int, seconds: float, tmpl: Templates) -> dict:
        """One session: poses at 500/s, a scan with every 5th pose, paced to the wall clock."""
        sess = {"index": len(self.sessions), "first_stamp": t0_ns, "poses": 0, "scans": 0,
                "wall_start": round(self.now(), 3)}
        start = time.monotonic()
        end = min(start + seconds, self.t_start + self.args.minutes * 60.0)
        k = 0
        burst_max = 50
        while not self.stop_flag.is_set():
            now = time.monotonic()
            if now >= end:
                break
            due = int((now - start) * POSE_HZ) + 1
            n = 0
            while k < due and n < burst_max:
                t = t0_ns + k * POSE_PERIOD
                x, d = position(k)
                self.pub_pose.publish(tmpl.pose_bytes(t, x, d))
                self.poses += 1
                if k % SCAN_EVERY == 0:
                    self.pub_scan.publish(tmpl.scan_bytes_at(t, x, d))
                    self.scans += 1
                    sess["scans"] += 1
                if k % 50 == 0:
                    self.lags.append(time.monotonic() - (start + k / POSE_HZ))
                k += 1
                n += 1
            nxt = start + k / POSE_HZ
            delay = nxt - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            if k % 2000 == 0 and self.proc.poll() is not None:
                break
        elapsed = time.monotonic() - start
        self.publishing_s += elapsed
        sess.update(poses=k, last_stamp=t0_ns + (k - 1) * POSE_PERIOD, publishing_s=round(elapsed, 3),
                    scans=sess["scans"], wall_end=round(self.now(), 3))
        return sess

    def end_session(self, sess: dict, final: bool = False) -> None:
        """Pause, wait until the node has taken everything, end the session by ~/end_session,
        hold the reply to what was published, and take an RSS checkpoint."""
        from std_srvs.srv import Trigger
        sess["ended_by"] = "end_session"
        since = self.now()
        ok = self.wait(lambda: self.drained(since), DRAIN_TIMEOUT_S)
        sess["drain_s"] = round(self.now() - since, 3)
        if not ok:
            self.events.append(f"session {sess['index']}: the node had not taken everything after "
                               f"{DRAIN_TIMEOUT_S:.0f} s: poses_in {self.diag.get('poses_in')} of {self.poses}, "
                               f"scans_in {self.diag.get('scans_in')} of {self.scans}")
        t = self.now()
        fut = self.end_client.call_async(Trigger.Request())
        self.wait(fut.done, 120.0)
        r = fut.result() if fut.done() else None
        sess["end_reply_s"] = round(self.now() - t, 3)
        sess["reply"] = None if r is None else r.message
        m = END_RE.search(r.message) if r is not None else None
        if m:
            sess["reply_poses"], sess["reply_matches"] = int(m.group(1)), int(m.group(2))
        # checkpoint: no session open, the refit done (the reply comes after it)
        since = self.now()
        self.wait(lambda: self.diag_at > since + 1.0, 5.0)
        st = self.proc_stat.status() if self.proc.poll() is None else {}
        sb, sf = dir_bytes(self.state)
        self.checkpoints.append({"t": round(self.now(), 3), "session": sess["index"], "rss_kib": st.get("VmRSS"),
                                 "rss_anon_kib": st.get("RssAnon"), "state_bytes": sb, "state_sessions": sf,
                                 "final": final})
        log(f"session {sess['index']} ended by end_session: published {sess['poses']} poses, {sess['scans']} scans; "
            f"reply: {sess['reply']}; RSS {st.get('VmRSS', 0) / 1024:.1f} MiB, state {sb / 1e6:.2f} MB")

    def run(self) -> int:
        a = self.args
        tmpl = Templates()
        log(f"templates: pose {len(tmpl.pose)} B, scan {tmpl.scan_bytes} B ({MATCHES} matches), "
            f"{len(tmpl.scans)} scan templates, {len(tmpl.map_msg.landmarks)} landmarks")
        self.start_node()
        self.setup_rclpy()
        if not self.wait(lambda: all(p.get_subscription_count() >= 1
                                     for p in (self.pub_pose, self.pub_scan, self.pub_map)), 30.0):
            raise RuntimeError("the node's subscriptions did not match within 30 s (see node.log)")
        time.sleep(1.0)
        self.pub_map.publish(tmpl.map_msg)
        if not self.wait(lambda: self.diag.get("landmarks") == str(len(tmpl.map_msg.landmarks)), 30.0):
            raise RuntimeError(f"the node did not take the prior map within 30 s: {self.diag}")
        self.end_client.wait_for_service(timeout_sec=10.0)
        log(f"node ready (pid {self.proc.pid}); soak for {a.minutes} min, sessions of {a.session_s:.0f} s")
        self.t_start = time.monotonic()
        self.samples.clear()
        self.diag_samples.clear()
        t_ns = T0
        run_end = self.t_start + a.minutes * 60.0
        while not self.stop_flag.is_set() and time.monotonic() < run_end and self.proc.poll() is None:
            sess = self.drive(t_ns, a.session_s, tmpl)
            self.sessions.append(sess)
            last = time.monotonic() >= run_end or self.stop_flag.is_set() or self.proc.poll() is not None
            if last or sess["index"] % 2 == 0:
                if self.proc.poll() is None:
                    self.end_session(sess, final=last)
                t_ns = sess["last_stamp"] + 5 * NS
            else:
                # the next session's first pose comes 2 x session_gap_s later: the node ends
                # this one by the stamp gap
                sess["ended_by"] = "stamp_gap"
                log(f"session {sess['index']} ends by a stamp gap: published {sess['poses']} poses, "
                    f"{sess['scans']} scans")
                t_ns = sess["last_stamp"] + int(2 * SESSION_GAP_S * NS)
        self.stop_flag.set()
        # the late subscriber and a prune_map call in flight may finish
        self.wait(lambda: self.late_active is None and self.prune_pending is None, 35.0)
        final_diag = dict(self.diag)
        self.sample()
        rc = self.stop_node()
        self.node_rc = rc
        self.final_diag = final_diag
        return 0

    # ---------------------------------------------------------------- the report

    def session_records(self) -> dict:
        """The stored sessions by last stamp, read through `map_scorer state inspect --json`
        (the records are binary: the one reader of them is map_scorer's)."""
        try:
            text = subprocess.run([self.args.bin, "state", "inspect", "--json", str(self.state)],
                                  check=True, capture_output=True, text=True).stdout
            sessions = json.loads(text)["sessions"]
        except (OSError, ValueError, KeyError, subprocess.CalledProcessError) as e:
            print(f"soak: cannot read the stored sessions: {e}", file=sys.stderr)
            return {}
        return {int(r.get("last_stamp", 0)): {"id": r.get("id"), "counts": r.get("counts", {}),
                                              "quality": r.get("quality", {})}
                for r in sessions}

    def report(self) -> dict:
        a = self.args
        d = self.final_diag
        recs = self.session_records()
        # --- rates
        pub_s = max(self.publishing_s, 1e-9)
        rates = {"poses_per_s": self.poses / pub_s, "scans_per_s": self.scans / pub_s,
                 "matches_per_s": self.scans * MATCHES / pub_s}
        lag_p99, lag_max = pct(self.lags, 0.99), (max(self.lags) if self.lags else None)
        # --- CPU
        warm = a.warmup_s
        s = [x for x in self.samples if x["t"] >= warm] or self.samples
        def share(key, xs):
            if len(xs) < 2:
                return None
            return 100.0 * (xs[-1][key] - xs[0][key]) / (xs[-1]["t"] - xs[0]["t"])
        cpu_mean = share("node_cpu_s", s)
        self_mean = share("self_cpu_s", s)
        cpu5 = [100.0 * (s[i + 5]["node_cpu_s"] - s[i]["node_cpu_s"]) / (s[i + 5]["t"] - s[i]["t"])
                for i in range(0, len(s) - 5, 5)]
        load = [x["load1"] for x in s]
        # --- RSS
        cps = [c for c in self.checkpoints if c["rss_kib"]]
        after = [c for c in cps if c["t"] >= warm]
        rss = {}
        if len(after) >= 2:
            c0, c1 = after[0], after[-1]
        elif len(cps) >= 2:
            c0, c1 = cps[0], cps[-1]
            self.events.append("fewer than two end_session checkpoints after the warm-up: the RSS growth "
                               "is taken from the first checkpoint instead")
        else:
            c0 = c1 = None
        if c0 is not None:
            drss = (c1["rss_kib"] - c0["rss_kib"]) * 1024
            dstate = c1["state_bytes"] - c0["state_bytes"]
            nsess = c1["state_sessions"] - c0["state_sessions"]
            unexplained = drss - dstate
            rss = {"from_t": c0["t"], "to_t": c1["t"], "rss_from_mib": c0["rss_kib"] / 1024,
                   "rss_to_mib": c1["rss_kib"] / 1024, "rss_growth_mib": drss / 2**20,
                   "state_growth_mib": dstate / 2**20, "sessions_added": nsess,
                   "rss_growth_per_session_kib": drss / 1024 / nsess if nsess else None,
                   "state_growth_per_session_kib": dstate / 1024 / nsess if nsess else None,
                   "unexplained_mib": unexplained / 2**20,
                   "unexplained_pct": 100.0 * max(0, unexplained) / (c0["rss_kib"] * 1024)}
        rss_all = [x["rss_kib"] for x in self.samples if x["rss_kib"]]
        # --- latency
        lat50 = [float(x["scan_latency_p50_ms"]) for x in self.diag_samples
                 if x.get("scan_latency_p50_ms") not in (None, "none") and x["t"] >= warm]
        lat99 = [float(x["scan_latency_p99_ms"]) for x in self.diag_samples
                 if x.get("scan_latency_p99_ms") not in (None, "none") and x["t"] >= warm]
        peak_scans = int(d.get("queue_peak.matches", 0) or 0)
        latency = {"p50_ms_final": float(d["scan_latency_p50_ms"]) if d.get("scan_latency_p50_ms") not in (None, "none") else None,
                   "p99_ms_final": float(d["scan_latency_p99_ms"]) if d.get("scan_latency_p99_ms") not in (None, "none") else None,
                   "p50_ms_median_of_windows": statistics.median(lat50) if lat50 else None,
                   "p99_ms_median_of_windows": statistics.median(lat99) if lat99 else None,
                   "p99_ms_max_of_windows": max(lat99) if lat99 else None,
                   "queue_peak_matches": peak_scans, "queue_peak_pose": int(d.get("queue_peak.pose", 0) or 0),
                   "max_ms_estimate_from_peak_backlog": 1000.0 * peak_scans / (POSE_HZ / SCAN_EVERY)}
        # --- loss
        drops = {k: int(v) for k, v in d.items() if k.startswith("drops.")}
        per_session = []
        for x in self.sessions:
            rec = recs.get(x["last_stamp"])
            row = {"index": x["index"], "ended_by": x.get("ended_by"), "poses_published": x["poses"],
                   "scans_published": x["scans"], "matches_published": x["scans"] * MATCHES,
                   "reply_poses": x.get("reply_poses"), "reply_matches": x.get("reply_matches"),
                   "record": rec is not None}
            if rec is not None:
                c = rec["counts"]
                row.update(rec_poses_in=c.get("poses_in"), rec_poses_used=c.get("poses_used"),
                           rec_scans_in=c.get("scans_in"), rec_matches_used=c.get("matches_used"),
                           rec_drops={k: v for k, v in rec["quality"].items() if v})
            row["ok"] = (rec is not None and row["rec_poses_used"] == x["poses"]
                         and row["rec_scans_in"] == x["scans"]
                         and row["rec_matches_used"] == x["scans"] * MATCHES and not row["rec_drops"]
                         and (x.get("ended_by") != "end_session"
                              or (row["reply_poses"] == x["poses"] and row["reply_matches"] == x["scans"] * MATCHES)))
            per_session.append(row)
        loss = {"poses_published": self.poses, "poses_in": int(d.get("poses_in", -1)),
                "scans_published": self.scans, "scans_in": int(d.get("scans_in", -1)),
                "undecodable": int(d.get("undecodable", -1)), "drops": drops,
                "sessions_ok": sum(r["ok"] for r in per_session), "sessions": len(per_session)}
        loss["lost_poses"] = self.poses - loss["poses_in"]
        loss["lost_scans"] = self.scans - loss["scans_in"]
        loss["zero_lost"] = (loss["lost_poses"] == 0 and loss["lost_scans"] == 0 and loss["undecodable"] == 0
                             and not any(drops.values()) and loss["sessions_ok"] == loss["sessions"])
        prunes_ok = [p for p in self.prunes if p.get("success")]
        late_whole = [x for x in self.late if x["whole"]]
        return {
            "args": vars(a), "node_rc": self.node_rc, "state_dir": str(self.state),
            "duration_s": self.samples[-1]["t"] if self.samples else None,
            "rates_target": {"poses_per_s": POSE_HZ, "scans_per_s": POSE_HZ / SCAN_EVERY,
                             "matches_per_s": POSE_HZ / SCAN_EVERY * MATCHES},
            "rates_achieved": rates, "publisher_lag_s": {"p99": lag_p99, "max": lag_max},
            "cpu": {"node_mean_pct_of_one_core": cpu_mean, "node_max_5s_pct": max(cpu5) if cpu5 else None,
                    "publisher_mean_pct": self_mean, "load1_mean": statistics.mean(load) if load else None,
                    "cores": os.cpu_count()},
            "rss": rss, "rss_min_mib": min(rss_all) / 1024 if rss_all else None,
            "rss_max_mib": max(rss_all) / 1024 if rss_all else None,
            "latency": latency, "loss": loss, "per_session": per_session,
            "prune_map": {"calls": len(self.prunes), "succeeded": len(prunes_ok),
                          "latency_p50_s": pct([p["latency_s"] for p in self.prunes], 0.5),
                          "latency_max_s": max((p["latency_s"] for p in self.prunes), default=None)},
            "late_subscriber": {"joins": len(self.late), "whole": len(late_whole),
                                "wait_p50_s": pct([x["wait_s"] for x in late_whole], 0.5),
                                "wait_max_s": max((x["wait_s"] for x in late_whole), default=None)},
            "events": self.events,
        }

    def print_summary(self, r: dict) -> None:
        def f(v, fmt="{:.1f}"):
            return "n/a" if v is None else fmt.format(v)
        t, ach = r["rates_target"], r["rates_achieved"]
        lines = ["", "== soak summary ==",
                 f"duration {f(r['duration_s'], '{:.0f}')} s; {len(r['per_session'])} sessions; node exit code {r['node_rc']}",
                 f"{'':28}{'target':>12}{'achieved':>12}"]
        for k in ("poses_per_s", "scans_per_s", "matches_per_s"):
            lines.append(f"{k:28}{t[k]:>12.0f}{ach[k]:>12.1f}")
        lag = r["publisher_lag_s"]
        lines.append(f"publisher lag behind schedule: p99 {f(lag['p99'] and lag['p99'] * 1e3)} ms, "
                     f"max {f(lag['max'] and lag['max'] * 1e3)} ms")
        c = r["cpu"]
        lines.append(f"node CPU: mean {f(c['node_mean_pct_of_one_core'])} % of one core, max over 5 s "
                     f"{f(c['node_max_5s_pct'])} %; publisher {f(c['publisher_mean_pct'])} %; "
                     f"load average {f(c['load1_mean'], '{:.2f}')} on {c['cores']} cores")
        lines.append("RSS over time (MiB):")
        step = max(1, len(self.samples) // 12)
        for x in self.samples[::step] + self.samples[-1:]:
            lines.append(f"  t {x['t']:7.0f} s  RSS {x['rss_kib'] / 1024:7.1f}  state {x['state_bytes'] / 2**20:7.2f} MiB"
                         f"  sessions {x['state_sessions']}")
        lines.append("checkpoints after end_session (no session open):")
        for cp in self.checkpoints:
            lines.append(f"  t {cp['t']:7.0f} s  session {cp['session']:>2}  RSS {cp['rss_kib'] / 1024:7.1f} MiB"
                         f"  state {cp['state_bytes'] / 2**20:7.2f} MiB ({cp['state_sessions']} sessions)")
        m = r["rss"]
        if m:
            lines.append(f"RSS growth after warm-up (t {m['from_t']:.0f} -> {m['to_t']:.0f} s, "
                         f"{m['sessions_added']} sessions stored): {m['rss_growth_mib']:+.2f} MiB; state dir "
                         f"{m['state_growth_mib']:+.2f} MiB; beyond the stored sessions {m['unexplained_mib']:+.2f} MiB "
                         f"= {m['unexplained_pct']:.2f} % of {m['rss_from_mib']:.1f} MiB (target < 5 %)")
            if m["sessions_added"]:
                lines.append(f"  per stored session: RSS {m['rss_growth_per_session_kib']:+.0f} KiB, state dir "
                             f"{m['state_growth_per_session_kib']:+.0f} KiB")
        lat = r["latency"]
        lines.append(f"scan latency receipt->core: p50 {f(lat['p50_ms_final'], '{:.3f}')} ms, p99 "
                     f"{f(lat['p99_ms_final'], '{:.3f}')} ms (node's last 10,000 scans at the end); over the run "
                     f"p50 median {f(lat['p50_ms_median_of_windows'], '{:.3f}')}, p99 median "
                     f"{f(lat['p99_ms_median_of_windows'], '{:.3f}')}, p99 max {f(lat['p99_ms_max_of_windows'], '{:.3f}')} ms")
        lines.append(f"  max: not published by the node; largest windowed p99 {f(lat['p99_ms_max_of_windows'], '{:.3f}')} ms "
                     f"(lower bound); peak backlog {lat['queue_peak_matches']} scans / {lat['queue_peak_pose']} poses, "
                     f"~{lat['max_ms_estimate_from_peak_backlog']:.0f} ms at 100 scans/s (estimate from above)")
        lo = r["loss"]
        lines.append(f"lost: poses {lo['poses_published']} published / {lo['poses_in']} in; scans "
                     f"{lo['scans_published']} / {lo['scans_in']}; undecodable {lo['undecodable']}; drops "
                     f"{ {k: v for k, v in lo['drops'].items() if v} or 0}; sessions matching what was published "
                     f"{lo['sessions_ok']}/{lo['sessions']} -> {'ZERO LOST' if lo['zero_lost'] else 'LOSS OR MISMATCH'}")
        for row in r["per_session"]:
            lines.append(f"  session {row['index']:>2} ({row['ended_by']}): published {row['poses_published']} poses "
                         f"{row['matches_published']} matches; record poses_used {row.get('rec_poses_used')} "
                         f"matches_used {row.get('rec_matches_used')}; reply {row.get('reply_poses')}/"
                         f"{row.get('reply_matches')} {'ok' if row['ok'] else 'MISMATCH'}")
        p, l = r["prune_map"], r["late_subscriber"]
        lines.append(f"prune_map: {p['calls']} calls, {p['succeeded']} succeeded, latency p50 "
                     f"{f(p['latency_p50_s'], '{:.3f}')} s, max {f(p['latency_max_s'], '{:.3f}')} s")
        lines.append(f"late subscriber: {l['joins']} joins, {l['whole']} got the whole maps, wait p50 "
                     f"{f(l['wait_p50_s'], '{:.2f}')} s, max {f(l['wait_max_s'], '{:.2f}')} s")
        for e in r["events"]:
            lines.append(f"note: {e}")
        print("\n".join(lines), flush=True)

    def close(self) -> None:
        self.stop_flag.set()
        try:
            self.stop_node()
        finally:
            if hasattr(self, "executor"):
                self.spin_stop.set()
                self.spin_thread.join(timeout=5.0)
                self.executor.shutdown(timeout_sec=2.0)
                self.n.destroy_node()
                self.rclpy.try_shutdown()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--minutes", type=float, default=30.0, help="length of the soak (default 30)")
    ap.add_argument("--bin", default=str(REPO / "target" / "release" / "map_scorer"), help="the node binary")
    ap.add_argument("--out", default="/tmp/soak", help="output directory (soak.json, node.log, the state)")
    ap.add_argument("--session-s", type=float, default=180.0, help="seconds of driving per session (default 180)")
    ap.add_argument("--prune-every-s", type=float, default=10.0)
    ap.add_argument("--refit-every", type=int, default=6,
                    help="every Nth prune_map call asks for a refit (default 6: once a minute; 0: never)")
    ap.add_argument("--late-every-s", type=float, default=60.0)
    ap.add_argument("--warmup-s", type=float, default=None,
                    help="RSS growth and latency are taken after this (default: a quarter of the run, at most 300 s)")
    ap.add_argument("--pub-depth", type=int, default=1000, help="the publishers' KEEP_LAST depth (reliable)")
    ap.add_argument("--input-queue-depth", type=int, default=1000, help="the node's input_queue_depth")
    ap.add_argument("--input-backlog", type=int, default=100000, help="the node's input_backlog_messages")
    args = ap.parse_args()
    if args.warmup_s is None:
        args.warmup_s = min(300.0, args.minutes * 60.0 / 4)
    refuse_unless_isolated()
    if not os.access(args.bin, os.X_OK):
        sys.exit(f"soak: no executable at {args.bin} (build it: cargo build --release)")
    os.environ.setdefault("ROS_DOMAIN_ID", str(40 + os.getpid() % 50))

    soak = Soak(args)
    budget = args.minutes * 60.0 + 300.0

    def watchdog() -> None:
        sys.stderr.write(f"soak: watchdog: still running {budget:.0f} s after the start: killing the node\n")
        if soak.proc is not None and soak.proc.poll() is None:
            soak.proc.kill()
        os._exit(3)

    timer = threading.Timer(budget, watchdog)
    timer.daemon = True
    timer.start()
    signal.signal(signal.SIGTERM, lambda *_: soak.stop_flag.set())
    signal.signal(signal.SIGINT, lambda *_: soak.stop_flag.set())
    try:
        soak.run()
        r = soak.report()
        r["samples"] = soak.samples
        r["diagnostics"] = soak.diag_samples
        r["checkpoints"] = soak.checkpoints
        r["prunes"] = soak.prunes
        r["late"] = soak.late
        r["sessions"] = soak.sessions
        (soak.out / "soak.json").write_text(json.dumps(r, indent=1))
        soak.print_summary(r)
        log(f"samples in {soak.out / 'soak.json'}, node output in {soak.out / 'node.log'}")
        return 0 if r["loss"]["zero_lost"] and r["node_rc"] == 0 else 1
    finally:
        soak.close()
        timer.cancel()


if __name__ == "__main__":
    sys.exit(main())
