#!/usr/bin/env python3
"""The node as the ROS 2 nodes beside it behave, checked from real rclpy: the lifecycle driven
the way nav2's lifecycle_manager drives a managed node, /rosout, --log-level, namespaces and
node-scoped remaps, and /diagnostics levels over their window.

    scripts/netns-run 'RMW_IMPLEMENTATION=rmw_fastrtps_cpp .cache/venv/jazzy/bin/python \\
        tests/python/node_lifecycle.py --bin target/debug/map_scorer --work /tmp/lc'

Runs only inside a private network namespace holding only loopback (DDS discovery is
multicast). Prints PASS/FAIL per check and ends with "N passed, M failed".

Phases:
1 managed: a node in /robot1 with managed:=true starts Unconfigured, subscribes to nothing;
  a refused transition (activate from unconfigured) changes nothing; configure, activate
  (its relative inputs are /robot1/localisation/...), a drive, deactivate (the session is
  ended and persisted), cleanup, configure again, shutdown (the process exits 0); every
  transition announced on ~/transition_event; the available states, transitions and graph.
2 unmanaged: /rosout records with the node's logger name, level, file, function and line;
  --log-level warn keeps info off /rosout; a level for an unknown logger and an unsupported
  flag draw warnings naming them; another node's remap rule is not applied to this one;
  /diagnostics: ERROR without a prior map, OK with inputs, WARN while the window's dropped
  fraction exceeds diagnostics_drop_warn, OK again once the drops leave the window, STALE
  after session_gap_s without input.
"""

from __future__ import annotations

import argparse
import math
import subprocess
import sys
import time
import traceback
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from node_interop import refuse_unless_isolated  # noqa: E402

NS = 1_000_000_000
LANDMARKS = [(float(10 * i), 6.0 if i % 2 else -6.0) for i in range(40)]


class Results:
    def __init__(self) -> None:
        self.passed = 0
        self.failed = 0

    def check(self, name: str, ok: bool, detail: str = "") -> bool:
        if ok:
            self.passed += 1
            print(f"PASS {name}", flush=True)
        else:
            self.failed += 1
            print(f"FAIL {name}\n    {detail}", flush=True)
        return ok


class Harness:
    def __init__(self, args) -> None:
        import rclpy
        from rclpy.node import Node
        self.args = args
        self.work = Path(args.work)
        self.work.mkdir(parents=True, exist_ok=True)
        self.r = Results()
        rclpy.init()
        self.rclpy = rclpy
        self.n = Node("lifecycle_check")
        self.proc: subprocess.Popen | None = None
        self.log_path: Path | None = None
        self.diag: dict[str, str] = {}
        self.diag_level: int | None = None
        self.rosout: list = []
        self.events: list = []
        self._subs = []
        self._setup_common()

    # ------------------------------------------------------------------ plumbing

    def _setup_common(self) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from rcl_interfaces.msg import Log
        from rclpy.qos import QoSProfile, ReliabilityPolicy, DurabilityPolicy, HistoryPolicy
        rosout_qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                                durability=DurabilityPolicy.TRANSIENT_LOCAL, history=HistoryPolicy.KEEP_LAST)
        self.n.create_subscription(Log, "/rosout", self.rosout.append, rosout_qos)
        self.n.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, 10)

    def _on_diag(self, msg) -> None:
        for s in msg.status:
            if s.name == "map_scorer: pipeline":
                self.diag = {kv.key: kv.value for kv in s.values}
                self.diag_level = int.from_bytes(s.level, "little") if isinstance(s.level, bytes) else int(s.level)

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.rclpy.spin_once(self.n, timeout_sec=0.05)

    def spin_until(self, cond, timeout: float) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if cond():
                return True
            self.rclpy.spin_once(self.n, timeout_sec=0.05)
        return cond()

    def start(self, name: str, ros_args: list[str]) -> None:
        self.log_path = self.work / f"{name}.log"
        log = open(self.log_path, "w")
        self.proc = subprocess.Popen([self.args.bin, "--ros-args", *ros_args], stdout=log, stderr=subprocess.STDOUT)

    def log(self) -> str:
        return self.log_path.read_text() if self.log_path and self.log_path.exists() else ""

    def stop(self, timeout: float = 20.0) -> int | None:
        if self.proc is None:
            return None
        if self.proc.poll() is None:
            self.proc.send_signal(2)
        try:
            rc = self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            rc = None
        self.proc = None
        return rc

    def call(self, srv_type, name: str, request, timeout: float = 20.0):
        client = self.n.create_client(srv_type, name)
        try:
            if not client.wait_for_service(timeout_sec=timeout):
                return None
            future = client.call_async(request)
            self.spin_until(future.done, timeout)
            return future.result() if future.done() else None
        finally:
            self.n.destroy_client(client)

    # ------------------------------------------------------------------ messages

    def publishers(self, ns: str):
        from geometry_msgs.msg import PoseWithCovarianceStamped
        from map_scorer_msgs.msg import LandmarkMap, MatchedLandmarks
        from rclpy.qos import QoSProfile, ReliabilityPolicy, DurabilityPolicy
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        pose = self.n.create_publisher(PoseWithCovarianceStamped, f"{ns}/localisation/pose", 1000)
        scans = self.n.create_publisher(MatchedLandmarks, f"{ns}/localisation/matched_landmarks", 1000)
        lmap = self.n.create_publisher(LandmarkMap, f"{ns}/map/landmarks", latched)
        return pose, scans, lmap

    @staticmethod
    def stamp(t_ns: int):
        from builtin_interfaces.msg import Time
        return Time(sec=t_ns // NS, nanosec=t_ns % NS)

    def map_msg(self, t_ns: int):
        from geometry_msgs.msg import Point
        from map_scorer_msgs.msg import Landmark, LandmarkMap
        from std_msgs.msg import Header
        return LandmarkMap(header=Header(stamp=self.stamp(t_ns), frame_id="map"),
                           landmarks=[Landmark(id=i + 1, position=Point(x=x, y=y, z=0.0), landmark_class=1)
                                      for i, (x, y) in enumerate(LANDMARKS)],
                           part=0, parts=1)

    def drive(self, pubs, t0: int, seconds: float, *, bad_every: int = 0) -> int:
        """Publishes a drive along x at 10 m/s: poses at 20 Hz, a scan of the landmarks within
        25 m every 100 ms (as real time, paced); every bad_every-th pose is NaN (dropped as
        non_finite). Returns the number of messages published."""
        from geometry_msgs.msg import Point, Pose, PoseWithCovariance, PoseWithCovarianceStamped, Quaternion
        from map_scorer_msgs.msg import MatchedLandmark, MatchedLandmarks
        from std_msgs.msg import Header
        pose_pub, scan_pub, _ = pubs
        n = 0
        steps = int(seconds * 20)
        start = time.monotonic()
        for k in range(steps):
            t = t0 + k * 50_000_000
            x = 10.0 * k * 0.05
            bad = bad_every and k % bad_every == 0
            p = PoseWithCovarianceStamped(header=Header(stamp=self.stamp(t), frame_id="map"),
                                          pose=PoseWithCovariance(pose=Pose(position=Point(x=math.nan if bad else x, y=0.0, z=0.0),
                                                                            orientation=Quaternion(w=1.0))))
            pose_pub.publish(p)
            n += 1
            if k % 2 == 1:
                ts = t - 20_000_000
                xs = x - 0.2
                matches = [MatchedLandmark(landmark_id=i + 1, observed=Point(x=lx - xs, y=ly, z=0.0))
                           for i, (lx, ly) in enumerate(LANDMARKS) if abs(lx - xs) < 25.0]
                scan_pub.publish(MatchedLandmarks(header=Header(stamp=self.stamp(ts), frame_id="base_link"), matches=matches))
                n += 1
            behind = start + (k + 1) * 0.05 - time.monotonic()
            if behind > 0:
                self.spin_for(behind)
        return n

    # ------------------------------------------------------------------ parameters

    def set_params(self, node: str, values: list):
        from rcl_interfaces.msg import Parameter
        from rclpy.parameter import Parameter as P
        from rcl_interfaces.srv import SetParameters
        req = SetParameters.Request(parameters=[P(n, value=v).to_parameter_msg() for n, v in values])
        reply = self.call(SetParameters, f"{node}/set_parameters", req)
        return None if reply is None else reply.results

    def get_param(self, node: str, name: str):
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import parameter_value_to_python
        reply = self.call(GetParameters, f"{node}/get_parameters", GetParameters.Request(names=[name]))
        return None if reply is None or not reply.values else parameter_value_to_python(reply.values[0])

    def describe(self, node: str, names: list[str]):
        from rcl_interfaces.srv import DescribeParameters
        reply = self.call(DescribeParameters, f"{node}/describe_parameters", DescribeParameters.Request(names=names))
        return None if reply is None else reply.descriptors

    # ------------------------------------------------------------------ phase 1

    def change(self, node: str, label: str) -> bool | None:
        from lifecycle_msgs.msg import Transition
        from lifecycle_msgs.srv import ChangeState
        reply = self.call(ChangeState, f"{node}/change_state", ChangeState.Request(transition=Transition(label=label)))
        return None if reply is None else reply.success

    def state(self, node: str):
        from lifecycle_msgs.srv import GetState
        reply = self.call(GetState, f"{node}/get_state", GetState.Request())
        return None if reply is None else (reply.current_state.id, reply.current_state.label)

    def phase_managed(self) -> None:
        from lifecycle_msgs.msg import TransitionEvent
        from lifecycle_msgs.srv import GetAvailableStates, GetAvailableTransitions
        r = self.r
        node = "/robot1/map_scorer"
        state_dir = self.work / "managed_state"
        self.n.create_subscription(TransitionEvent, f"{node}/transition_event", self.events.append, 10)
        pubs = self.publishers("/robot1")
        self.start("managed", ["-r", "__ns:=/robot1", "-p", "managed:=true", "-p", f"state_dir:={state_dir}",
                               "-p", "session_gap_s:=600.0"])
        st = self.state(node)
        r.check("1 managed: starts unconfigured", st == (1, "unconfigured"), f"get_state {st}\n{self.log()[-2000:]}")
        res = self.set_params(node, [("session_gap_s", 500.0)])
        r.check("1 managed: a start-up parameter is taken while unconfigured",
                res is not None and res[0].successful and self.get_param(node, "session_gap_s") == 500.0, f"{res}")
        services = dict(self.n.get_service_names_and_types())
        want = {f"{node}/{s}" for s in ("change_state", "get_state", "get_available_states",
                                        "get_available_transitions", "get_transition_graph")}
        r.check("1 managed: the five lifecycle services, and no prune_map while unconfigured",
                want <= set(services) and f"{node}/prune_map" not in services,
                f"services {sorted(services)}")
        r.check("1 managed: unconfigured subscribes to nothing", pubs[0].get_subscription_count() == 0,
                f"pose subscribers {pubs[0].get_subscription_count()}")
        states = self.call(GetAvailableStates, f"{node}/get_available_states", GetAvailableStates.Request())
        trans = self.call(GetAvailableTransitions, f"{node}/get_available_transitions", GetAvailableTransitions.Request())
        graph = self.call(GetAvailableTransitions, f"{node}/get_transition_graph", GetAvailableTransitions.Request())
        r.check("1 managed: available states, transitions from unconfigured, the graph",
                states is not None and len(states.available_states) == 10
                and trans is not None and [t.transition.label for t in trans.available_transitions] == ["configure", "shutdown"]
                and graph is not None and len(graph.available_transitions) >= 17,
                f"states {states}; transitions {trans}")
        refused = self.change(node, "activate")
        r.check("1 managed: activate from unconfigured is refused and changes nothing",
                refused is False and self.state(node) == (1, "unconfigured"), f"success {refused}")
        ok = self.change(node, "configure")
        st = self.state(node)
        self.spin_until(lambda: len(self.events) >= 2, 5.0)
        res = self.set_params(node, [("session_gap_s", 400.0)])
        r.check("1 managed: ... and refused once configured, with the reason",
                res is not None and not res[0].successful and "start-up" in res[0].reason, f"{res}")
        ev = [(e.transition.label, e.start_state.id, e.goal_state.id) for e in self.events]
        r.check("1 managed: configure -> inactive, announced on ~/transition_event",
                ok is True and st == (2, "inactive") and ev[:2] == [("configure", 1, 10), ("transition_success", 10, 2)],
                f"success {ok}; state {st}; events {ev}\n{self.log()[-1500:]}")
        r.check("1 managed: inactive subscribes to nothing", pubs[0].get_subscription_count() == 0, "")
        ok = self.change(node, "activate")
        matched = self.spin_until(lambda: all(p.get_subscription_count() >= 1 for p in pubs), 20.0)
        r.check("1 managed: activate -> active; the relative inputs resolve under /robot1",
                ok is True and self.state(node) == (3, "active") and matched,
                f"success {ok}; subscribers {[p.get_subscription_count() for p in pubs]}")
        self.spin_for(0.5)
        pubs[2].publish(self.map_msg(1_700_000_000 * NS))
        sent = self.drive(pubs, 1_700_000_100 * NS, 4.0)
        got = self.spin_until(lambda: int(self.diag.get("scans_in", "0")) >= 35, 15.0)
        r.check("1 managed: the drive reaches the active node", got, f"published {sent}; diagnostics {self.diag}")
        ok = self.change(node, "deactivate")
        inspect = subprocess.run([self.args.bin, "state", "inspect", str(state_dir)], capture_output=True, text=True, timeout=60)
        r.check("1 managed: deactivate -> inactive, the open session ended and persisted",
                ok is True and self.state(node) == (2, "inactive") and "sessions: 1" in inspect.stdout,
                f"success {ok}; state inspect:\n{inspect.stdout[:800]}{inspect.stderr[-500:]}")
        t = time.monotonic()
        left = self.spin_until(lambda: pubs[0].get_subscription_count() == 0, 10.0)
        # rustdds' endpoint disposes reach Fast DDS with the patched key hash (vendor/rustdds).
        r.check("1 managed: deactivated, the node's subscriptions leave the graph (within 10 s)", left,
                f"pose subscribers {pubs[0].get_subscription_count()} after {time.monotonic() - t:.1f} s")
        ok = self.change(node, "cleanup")
        r.check("1 managed: cleanup -> unconfigured", ok is True and self.state(node) == (1, "unconfigured"), f"{ok}")
        ok = self.change(node, "configure")
        r.check("1 managed: configure again (the state reopens)", ok is True and self.state(node) == (2, "inactive"),
                f"{ok}\n{self.log()[-1000:]}")
        n_events = len(self.events)
        ok = self.change(node, "shutdown")
        rc = None
        try:
            rc = self.proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            pass
        self.spin_until(lambda: len(self.events) >= n_events + 2, 3.0)
        ev = [(e.transition.label, e.goal_state.id) for e in self.events[n_events:]]
        r.check("1 managed: shutdown -> finalized, the process exits 0",
                ok is True and rc == 0 and ev[-1:] == [("transition_success", 4)],
                f"success {ok}; rc {rc}; events {ev}\n{self.log()[-1500:]}")
        if rc is None:
            self.stop()
        self.proc = None
        labels = [e.transition.label for e in self.events]
        r.check("1 managed: every transition was announced (two events each)",
                labels.count("transition_success") == 6 and labels.count("configure") == 2,
                f"{labels}")

    # ------------------------------------------------------------------ phase 2

    def phase_unmanaged(self) -> None:
        r = self.r
        state_dir = self.work / "unmanaged_state"
        pubs = self.publishers("")
        self.rosout.clear()
        self.diag, self.diag_level = {}, None
        from rcl_interfaces.msg import ParameterEvent
        events = []
        self.n.create_subscription(ParameterEvent, "/parameter_events", events.append, 100)
        self.start("unmanaged", ["-p", f"state_dir:={state_dir}", "-p", "session_gap_s:=3.0",
                                 "-p", "qos_overrides./localisation/pose.subscription.reliability:=best_effort",
                                 "-p", "diagnostics_window_s:=4.0", "-p", "diagnostics_drop_warn:=0.02",
                                 "-r", "other_node:/localisation/pose:=/elsewhere",
                                 "--log-level", "nobody:=debug", "--enclave", "/x"])
        got = self.spin_until(lambda: any(l.name == "map_scorer" and l.level == 20 for l in self.rosout), 20.0)
        rec = next((l for l in self.rosout if l.name == "map_scorer" and l.level == 20), None)
        r.check("2 rosout: an info record with the node's logger name, file, function and line",
                got and rec is not None and rec.file.endswith(".rs") and rec.function.startswith("map_scorer::")
                and rec.line > 0,
                f"records {[(l.name, l.level, l.msg[:60], l.file, l.function, l.line) for l in self.rosout[:5]]}")
        warns = [l.msg for l in self.rosout if l.level == 30]
        r.check("2 rosout: an unknown logger's level and an unsupported flag draw warnings naming them",
                any("nobody" in w for w in warns) and any("--enclave" in w for w in warns), f"warnings {warns}")
        matched = self.spin_until(lambda: pubs[0].get_subscription_count() >= 1, 20.0)
        r.check("2 remap: another node's rule (other_node:/localisation/pose:=...) is not applied here", matched,
                f"subscribers on /localisation/pose: {pubs[0].get_subscription_count()}")
        from rclpy.qos import ReliabilityPolicy
        def ours(topic: str) -> list:
            return [i for i in self.n.get_subscriptions_info_by_topic(topic) if i.node_name == "map_scorer"]
        # The endpoints' node names come with ros_discovery_info, a little after the match.
        self.spin_until(lambda: ours("/localisation/pose") and ours("/localisation/matched_landmarks"), 10.0)
        infos, mat = ours("/localisation/pose"), ours("/localisation/matched_landmarks")
        r.check("2 qos_overrides: the pose subscription is best effort, the others keep input_reliability",
                len(infos) == 1 and infos[0].qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT
                and len(mat) == 1 and mat[0].qos_profile.reliability == ReliabilityPolicy.RELIABLE,
                f"pose {[i.qos_profile for i in infos]}; matches {[i.qos_profile for i in mat]}")
        qos_name = "qos_overrides./localisation/pose.subscription.reliability"
        desc = self.describe("/map_scorer", ["max_drop_fraction", "session_gap_s", qos_name])
        ok = desc is not None and len(desc) == 3
        if ok:
            mdf, gap, qo = desc
            ok = (mdf.description and not mdf.read_only and len(mdf.floating_point_range) == 1
                  and mdf.floating_point_range[0].from_value == 0.0 and mdf.floating_point_range[0].to_value == 1.0
                  and gap.read_only and gap.description.startswith("[s] ") and qo.read_only)
        r.check("2 parameters: descriptors from the table (description with unit, range, read_only)",
                ok and self.get_param("/map_scorer", qos_name) == "best_effort", f"{desc}")
        res = self.set_params("/map_scorer", [("session_gap_s", 30.0), ("max_drop_fraction", 1.5)])
        r.check("2 parameters: a start-up parameter and an out-of-range value are refused, saying why",
                res is not None and not res[0].successful and "start-up" in res[0].reason
                and not res[1].successful and "max_drop_fraction" in res[1].reason
                and self.get_param("/map_scorer", "max_drop_fraction") == 0.5, f"{res}")
        ok = self.spin_until(lambda: self.diag_level is not None and self.diag.get("landmarks") == "0", 10.0)
        r.check("2 diagnostics: ERROR without a prior map", ok and self.diag_level == 2,
                f"level {self.diag_level}; {self.diag}")
        self.spin_for(0.5)
        pubs[2].publish(self.map_msg(1_700_000_000 * NS))
        self.spin_until(lambda: int(self.diag.get("prior_maps_in", "0")) >= 1, 10.0)
        self.drive(pubs, 1_700_000_100 * NS, 2.0)
        ok = self.spin_until(lambda: self.diag.get("session") == "in progress" and self.diag_level == 0, 5.0)
        r.check("2 diagnostics: OK while a clean drive comes in", ok, f"level {self.diag_level}; {self.diag}")
        self.drive(pubs, 1_700_000_102 * NS, 2.0, bad_every=4)
        ok = self.spin_until(lambda: self.diag_level == 1, 4.0)
        frac = self.diag.get("window.dropped_fraction")
        r.check("2 diagnostics: WARN while the window's dropped fraction exceeds diagnostics_drop_warn",
                ok, f"level {self.diag_level}; dropped fraction {frac}; {self.diag}")
        self.drive(pubs, 1_700_000_104 * NS, 6.0)
        ok = self.spin_until(lambda: self.diag_level == 0, 4.0)
        r.check("2 diagnostics: OK again once the drops left the window (the totals keep them)",
                ok and int(self.diag.get("drops.non_finite", "0")) > 0,
                f"level {self.diag_level}; {self.diag}")
        ok = self.spin_until(lambda: self.diag_level == 3, 10.0)
        r.check("2 diagnostics: STALE after session_gap_s without input", ok,
                f"level {self.diag_level}; input_age_s {self.diag.get('input_age_s')}")
        # The idle gap ended the session: there are scores. A run-time change re-selects and
        # republishes, and /parameter_events says so.
        from map_scorer_msgs.msg import ScoredMap
        from rclpy.qos import QoSProfile, DurabilityPolicy
        scored = []
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        sub = self.n.create_subscription(ScoredMap, "/map_scorer/scored_map", scored.append, latched)
        got = self.spin_until(lambda: any(m.session_count == 1 for m in scored), 15.0)
        before = len(scored)
        events.clear()
        res = self.set_params("/map_scorer", [("max_drop_fraction", 0.2), ("persistence_min", 0.3)])
        again = self.spin_until(lambda: len(scored) > before, 10.0)
        ev = [(e.node, [p.name for p in e.changed_parameters]) for e in events]
        r.check("2 parameters: a run-time change is taken, announced on /parameter_events and republished",
                got and res is not None and all(x.successful for x in res) and again
                and ("/map_scorer", ["max_drop_fraction"]) in ev and ("/map_scorer", ["persistence_min"]) in ev
                and self.get_param("/map_scorer", "max_drop_fraction") == 0.2,
                f"scores {got}; results {res}; republished {again} ({len(scored)} samples); events {ev}")
        self.n.destroy_subscription(sub)
        rc = self.stop()
        r.check("2 unmanaged: SIGINT exits 0", rc == 0, self.log()[-1500:])
        # --log-level warn: no info on /rosout, and none on stderr either.
        self.rosout.clear()
        # (Another node name: records of the node before may still be in flight.)
        self.start("quiet", ["-p", f"state_dir:={state_dir}", "-r", "__node:=quiet_scorer",
                             "--log-level", "quiet_scorer:=WARN", "--enclave", "/x"])
        self.spin_until(lambda: pubs[0].get_subscription_count() >= 1, 20.0)
        self.spin_for(2.0)
        rc = self.stop()
        self.spin_for(1.0)
        ours = [l for l in self.rosout if l.name == "quiet_scorer"]
        r.check("2 --log-level WARN: no info records on /rosout or stderr",
                rc == 0 and ours and all(l.level >= 30 for l in ours) and " INFO " not in self.log(),
                f"rc {rc}; records {[(l.level, l.msg[:60]) for l in ours]}\n{self.log()[-800:]}")

    def run(self) -> int:
        for phase in (self.phase_managed, self.phase_unmanaged):
            try:
                phase()
            except Exception:
                self.r.check(f"{phase.__name__} ran to the end", False, traceback.format_exc())
            finally:
                self.stop()
        print(f"{self.r.passed} passed, {self.r.failed} failed", flush=True)
        return 0 if self.r.failed == 0 else 1


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", required=True)
    ap.add_argument("--work", required=True)
    args = ap.parse_args()
    refuse_unless_isolated()
    return Harness(args).run()


if __name__ == "__main__":
    sys.exit(main())
