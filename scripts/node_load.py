#!/usr/bin/env python3
"""Load figures of the live node: scan latency from receipt to the core (p50, p99, from the
node's /diagnostics) and the node's CPU share, at 10 scans/s x 200 matches and at 10x that, on
a 1,000-landmark map, published in real time by rclpy.

Run inside a private network namespace with a ROS venv:
    scripts/netns-run 'RMW_IMPLEMENTATION=rmw_fastrtps_cpp .cache/venv/kilted/bin/python \
        scripts/node_load.py target/release/map_scorer [RATES, default 10,100]'
"""
import os, signal, subprocess, sys, tempfile, time

with open("/proc/net/dev") as f:
    ifaces = [l.split(":")[0].strip() for l in f.readlines()[2:]]
if ifaces != ["lo"]:
    sys.exit(f"refusing to open DDS outside a private network namespace (interfaces: {ifaces})")

import rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy, DurabilityPolicy, HistoryPolicy
from geometry_msgs.msg import PoseWithCovarianceStamped
from diagnostic_msgs.msg import DiagnosticArray
from map_scorer_msgs.msg import LandmarkMap, Landmark, MatchedLandmarks, MatchedLandmark

binary = sys.argv[1] if len(sys.argv) > 1 else "target/release/map_scorer"
state = tempfile.mkdtemp(prefix="node_load_")
os.environ["ROS_DOMAIN_ID"] = str(40 + os.getpid() % 50)
node_proc = subprocess.Popen([binary, "--ros-args", "-p", f"state_dir:={state}"],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
ticks = os.sysconf("SC_CLK_TCK")


def cpu_seconds():
    with open(f"/proc/{node_proc.pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / ticks


rclpy.init()
n = Node("load_generator")
latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL, history=HistoryPolicy.KEEP_LAST)
rel = QoSProfile(depth=2000, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
pm = n.create_publisher(LandmarkMap, "/map/landmarks", latched)
pp = n.create_publisher(PoseWithCovarianceStamped, "/localisation/pose", rel)
ps = n.create_publisher(MatchedLandmarks, "/localisation/matched_landmarks", rel)
diag = []
n.create_subscription(DiagnosticArray, "/diagnostics", lambda m: diag.append(m), 10)
m = LandmarkMap()
m.header.frame_id = "map"
for i in range(1000):
    l = Landmark(); l.id = i; l.landmark_class = 1
    l.position.x = (i // 2) * 1.0; l.position.y = 8.0 if i % 2 else -8.0
    m.landmarks.append(l)
deadline = time.time() + 15
while time.time() < deadline and (pp.get_subscription_count() == 0 or ps.get_subscription_count() == 0):
    rclpy.spin_once(n, timeout_sec=0.1)
time.sleep(1.0)
pm.publish(m)
time.sleep(1.0)


def phase(scans_per_s, seconds, t0):
    """Publishes poses at 2x the scan rate and scans of 200 matches, in real time."""
    start_cpu, start = cpu_seconds(), time.time()
    k = 0
    period = 1.0 / (2 * scans_per_s)
    while time.time() - start < seconds:
        st = t0 + k * period
        p = PoseWithCovarianceStamped(); p.header.frame_id = "map"
        p.header.stamp.sec = int(st); p.header.stamp.nanosec = int((st - int(st)) * 1e9)
        x = (k * period * 2.0) % 480.0
        p.pose.pose.position.x = x; p.pose.pose.orientation.w = 1.0
        pp.publish(p)
        if k % 2 == 0:
            s = MatchedLandmarks(); s.header = p.header; s.header.frame_id = "base_link"
            first = max(0, min(1000 - 200, int(x) * 2 - 100))
            s.matches = [MatchedLandmark(landmark_id=i) for i in range(first, first + 200)]
            ps.publish(s)
        k += 1
        rclpy.spin_once(n, timeout_sec=0)
        sleep = start + k * period - time.time()
        if sleep > 0:
            time.sleep(sleep)
    elapsed = time.time() - start
    cpu = cpu_seconds() - start_cpu
    diag.clear()
    end = time.time() + 3
    while time.time() < end and not diag:
        rclpy.spin_once(n, timeout_sec=0.1)
    values = {kv.key: kv.value for kv in diag[-1].status[0].values} if diag else {}
    return elapsed, cpu, values, t0 + k * period


t = 1_700_000_000.0
# One rate per run gives latency figures of that rate alone (the node's window holds the last
# 10,000 scans): `node_load.py BIN 10`, then `node_load.py BIN 100`.
rates = [int(r) for r in (sys.argv[2] if len(sys.argv) > 2 else "10,100").split(",")]
for rate in rates:
    elapsed, cpu, values, t = phase(rate, 20.0, t)
    print(f"{rate:>4} scans/s x 200 matches ({rate * 200} matches/s): CPU {100 * cpu / elapsed:.1f}% of one core; "
          f"scan latency receipt->core p50 {values.get('scan_latency_p50_ms')} ms, p99 {values.get('scan_latency_p99_ms')} ms; "
          f"scans_in {values.get('scans_in')}, drops {[(k, v) for k, v in values.items() if k.startswith('drops.') and v != '0']}",
          flush=True)
    t += 120.0  # a new session for the next phase
node_proc.send_signal(signal.SIGINT)
print("node exit", node_proc.wait(timeout=30))
n.destroy_node(); rclpy.shutdown()
