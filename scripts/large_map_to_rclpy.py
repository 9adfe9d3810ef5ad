#!/usr/bin/env python3
"""How long a large scored map takes to reach a default rclpy subscriber whole (not in CI):
the node is started on an N-landmark prior map file (a lattice 4 m apart), one short drive is
published, the session ends by the idle gap, and a subscriber with rclpy's default QoS
(reliable, volatile, depth 10) counts the scored map's parts until every part of one stamp
has come.

Run inside a private network namespace with a ROS venv:
    scripts/netns-run 'RMW_IMPLEMENTATION=rmw_fastrtps_cpp .cache/venv/jazzy/bin/python \
        scripts/large_map_to_rclpy.py target/release/map_scorer [N, default 1000000] \
        [-p NAME:=VALUE ...]'   (extra node parameters, e.g. output_rate_bytes_per_s)
"""
import math, os, subprocess, sys, tempfile, time

with open("/proc/net/dev") as f:
    ifaces = [l.split(":")[0].strip() for l in f.readlines()[2:]]
if ifaces != ["lo"]:
    sys.exit(f"refusing to open DDS outside a private network namespace (interfaces: {ifaces})")

import rclpy
from rclpy.node import Node
from geometry_msgs.msg import PoseWithCovarianceStamped
from map_scorer_msgs.msg import MatchedLandmarks, MatchedLandmark, ScoredMap

binary = sys.argv[1] if len(sys.argv) > 1 else "target/release/map_scorer"
n = int(sys.argv[2]) if len(sys.argv) > 2 else 1_000_000
side = math.ceil(math.sqrt(n))
work = tempfile.mkdtemp(prefix="large_map_")
csv = os.path.join(work, "map.csv")
with open(csv, "w") as f:
    f.write("id,x,y,z,class\n")
    for i in range(n):
        f.write(f"{i + 1},{(i % side) * 4.0},{(i // side) * 4.0},0,pole\n")
os.environ["ROS_DOMAIN_ID"] = str(40 + os.getpid() % 50)
log = open(os.path.join(work, "node.log"), "w")
node_proc = subprocess.Popen(
    [binary, "--ros-args", "-p", f"state_dir:={work}/state", "-p", f"prior_map_file:={csv}",
     "-p", "session_gap_s:=3.0", *sys.argv[3:]], stdout=log, stderr=subprocess.STDOUT)

rclpy.init()
node = Node("large_map_probe")
parts_of = {}
whole_at = {}
first_part_at = {}


def on_scored(m: ScoredMap):
    key = (m.header.stamp.sec, m.header.stamp.nanosec)
    now = time.monotonic()
    first_part_at.setdefault(key, now)
    got = parts_of.setdefault(key, set())
    got.add(m.part)
    got_landmarks = parts_of.setdefault((key, "n"), [0])
    got_landmarks[0] += len(m.landmarks)
    if len(got) == max(m.parts, 1) and key not in whole_at:
        whole_at[key] = (now, got_landmarks[0])


node.create_subscription(ScoredMap, "/map_scorer/scored_map", on_scored, 10)
pose_pub = node.create_publisher(PoseWithCovarianceStamped, "/localisation/pose", 100)
scan_pub = node.create_publisher(MatchedLandmarks, "/localisation/matched_landmarks", 100)

# Wait for the node's subscriptions.
deadline = time.monotonic() + 60
while time.monotonic() < deadline and (pose_pub.get_subscription_count() == 0
                                       or scan_pub.get_subscription_count() == 0):
    rclpy.spin_once(node, timeout_sec=0.1)
t0 = time.time()
y = (side // 2) * 4.0 + 2.0
for k in range(200):   # 10 s: 20 Hz poses, 10 Hz scans of the lattice points within 20 m
    stamp = t0 + k * 0.05
    sec, nsec = int(stamp), int((stamp % 1) * 1e9)
    x = 40.0 + k * 0.5
    p = PoseWithCovarianceStamped()
    p.header.frame_id = "map"
    p.header.stamp.sec, p.header.stamp.nanosec = sec, nsec
    p.pose.pose.position.x, p.pose.pose.position.y = x, y
    p.pose.pose.orientation.w = 1.0
    pose_pub.publish(p)
    if k % 2 == 0:
        s = MatchedLandmarks()
        s.header = p.header
        cx, cy = int(x / 4), int(y / 4)
        for j in range(cy - 5, cy + 6):
            for i in range(cx - 5, cx + 6):
                dx, dy = i * 4.0 - x, j * 4.0 - y
                if 0 <= i < side and 0 <= j < side and math.hypot(dx, dy) < 20:
                    m = MatchedLandmark()
                    m.landmark_id = j * side + i + 1
                    m.observed.x, m.observed.y = dx, dy
                    s.matches.append(m)
        scan_pub.publish(s)
    rclpy.spin_once(node, timeout_sec=0.0)
    time.sleep(0.05)
last_input = time.monotonic()
print(f"{n} landmarks: drive published; waiting for the scored map", flush=True)
deadline = last_input + 240
while time.monotonic() < deadline and not whole_at:
    rclpy.spin_once(node, timeout_sec=0.1)
node_proc.terminate()
node_proc.wait(timeout=60)
if not whole_at:
    sys.exit(f"no whole scored map within 240 s; parts seen: "
             f"{ {k: len(v) for k, v in parts_of.items() if not isinstance(k[1], str)} }")
key, (at, count) = next(iter(whole_at.items()))
print(f"scored map of stamp {key}: {count} landmarks whole "
      f"{at - first_part_at[key]:.1f} s after its first part, "
      f"{at - last_input:.1f} s after the last input (session end at +3 s idle, refit, "
      f"publication paced at output_rate_bytes_per_s)")
