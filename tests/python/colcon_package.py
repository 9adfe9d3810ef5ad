"""The colcon-installed map_scorer, found and started the way `ros2 run` does, against rclpy.

    scripts/netns-run '. WS/install/setup.sh && RMW_IMPLEMENTATION=rmw_fastrtps_cpp \\
        VENV/bin/python tests/python/colcon_package.py --install WS/install --work DIR'

test_colcon_package.py runs it (inside a private network namespace, in the environment of
the workspace's install/setup.sh: AMENT_PREFIX_PATH, PYTHONPATH, LD_LIBRARY_PATH). It checks:
- map_scorer_msgs is the colcon-installed Python package (under --install, not the venv's
  copy), and every map_scorer_msgs library this process loads is the installed one;
- the executable is found as ros2run finds it: ament_index_python's
  get_package_prefix('map_scorer') (which must be the install space's map_scorer) + lib/map_scorer/,
  an executable file named map_scorer;
- it starts with `--ros-args --params-file <get_package_share_directory('map_scorer')/config/map_scorer.yaml>`,
  appears in rclpy's graph as /map_scorer with its outputs, its services and its inputs (found by
  type: the input topic names are the parameter file's, not this script's);
- a latched LandmarkMap and a prune_map call (both with the installed map_scorer_msgs) are
  answered: the reply counts the map's landmarks; end_session answers; SIGINT ends it with 0.

Refuses to run (exit 2) unless this network namespace holds only lo: it opens DDS.
Prints one line per check and `N passed, M failed` last; exit 1 on any failure.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

NODE = "map_scorer"
OUTPUTS = {
    "/map_scorer/scored_map": "map_scorer_msgs/msg/ScoredMap",
    "/map_scorer/pruned_map": "map_scorer_msgs/msg/LandmarkMap",
    "/map_scorer/markers": "visualization_msgs/msg/MarkerArray",
    "/map_scorer/candidate_map": "map_scorer_msgs/msg/ScoredMap",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
}
SERVICES = {
    "/map_scorer/prune_map": "map_scorer_msgs/srv/PruneMap",
    "/map_scorer/save_map": "map_scorer_msgs/srv/SaveMap",
    "/map_scorer/end_session": "std_srvs/srv/Trigger",
}
N_LANDMARKS = 40
PRUNE_UNCHANGED = 3  # PruneMap.Request.mode: the selection unchanged (pins only)


def interfaces() -> list[str]:
    """Network interfaces of this network namespace (/proc/net/dev is per namespace)."""
    return [l.split(":", 1)[0].strip() for l in Path("/proc/net/dev").read_text().splitlines()[2:] if ":" in l]


def refuse_unless_isolated() -> None:
    others = [n for n in interfaces() if n != "lo"]
    if others:
        sys.stderr.write(
            "colcon_package: REFUSING to run: this network namespace has interfaces other than lo "
            f"({', '.join(others)}). DDS must not leave the machine: run it through scripts/netns-run.\n")
        sys.exit(2)


class Checks:
    def __init__(self):
        self.passed = self.failed = 0

    def check(self, name: str, ok: bool, detail: str = "") -> bool:
        if ok:
            self.passed += 1
            print(f"ok   {name}", flush=True)
        else:
            self.failed += 1
            print(f"FAIL {name}" + (f": {detail}" if detail else ""), flush=True)
        return ok


def under(path: str | os.PathLike, root: Path) -> bool:
    return Path(path).resolve().is_relative_to(root.resolve())


def loaded_libraries(fragment: str) -> set[str]:
    """Paths of the shared objects mapped into this process whose file name holds fragment."""
    paths = set()
    for line in Path("/proc/self/maps").read_text().splitlines():
        parts = line.split(maxsplit=5)
        if len(parts) == 6 and fragment in os.path.basename(parts[5]):
            paths.add(parts[5])
    return paths


def ros2run_executable(package: str, executable: str) -> str | None:
    """What `ros2 run PACKAGE EXECUTABLE` starts (ros2pkg's get_executable_path): the executable
    files under <prefix>/lib/<package>/ of the package's ament index prefix, by name."""
    from ament_index_python.packages import get_package_prefix

    base = os.path.join(get_package_prefix(package), "lib", package)
    if not os.path.isdir(base):
        return None
    for root, _dirs, files in os.walk(base):
        for name in files:
            path = os.path.join(root, name)
            if name == executable and os.access(path, os.X_OK):
                return path
    return None


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--install", required=True, help="the colcon workspace's install space")
    ap.add_argument("--work", required=True, help="scratch directory (state, node log)")
    ap.add_argument("--domain", type=int, default=71)
    args = ap.parse_args()
    refuse_unless_isolated()
    install = Path(args.install).resolve()
    work = Path(args.work).resolve()
    work.mkdir(parents=True, exist_ok=True)
    c = Checks()

    # The interface package: colcon's, not the venv's.
    import map_scorer_msgs

    c.check("map_scorer_msgs is imported from the colcon install space",
            under(map_scorer_msgs.__file__, install / "map_scorer_msgs"), map_scorer_msgs.__file__)

    from ament_index_python.packages import get_package_prefix, get_package_share_directory

    prefix = get_package_prefix(NODE)
    c.check("get_package_prefix('map_scorer') is the install space's map_scorer",
            Path(prefix).resolve() == install / NODE, prefix)
    exe = ros2run_executable(NODE, NODE)
    c.check("ros2run's lookup finds lib/map_scorer/map_scorer, executable",
            exe is not None and Path(exe).resolve() == install / NODE / "lib" / NODE / NODE, str(exe))
    params = os.path.join(get_package_share_directory(NODE), "config", "map_scorer.yaml")
    c.check("share/map_scorer/config/map_scorer.yaml is installed", os.path.isfile(params), params)
    if exe is None or not os.path.isfile(params):
        print(f"{c.passed} passed, {c.failed} failed", flush=True)
        return 1
    rc = NodeRun(c, exe, params, work, args.domain, install).run()
    c.check("SIGINT: the node exits 0", rc == 0, f"rc {rc}")
    print(f"{c.passed} passed, {c.failed} failed", flush=True)
    return 1 if c.failed else 0


class NodeRun:
    """The node started from the lookup's path, checked from rclpy, stopped with SIGINT."""

    def __init__(self, c: Checks, exe: str, params: str, work: Path, domain: int, install: Path):
        self.c, self.exe, self.params, self.work, self.domain, self.install = c, exe, params, work, domain, install
        self.log_path = work / "node.log"

    def log_tail(self) -> str:
        return "\n".join("    | " + l for l in self.log_path.read_text().splitlines()[-15:])

    def run(self) -> int | None:
        """Returns the node's exit code (None: it did not stop within 20 s of SIGINT)."""
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        cmd = [self.exe, "--ros-args", "--params-file", self.params, "-p", f"state_dir:={self.work / 'state'}"]
        env = dict(os.environ, ROS_DOMAIN_ID=str(self.domain))
        env.setdefault("RUST_LOG", "warn,map_scorer=info")
        print(f"starting {' '.join(cmd)} (log {self.log_path})", flush=True)
        self.proc = subprocess.Popen(cmd, stdout=open(self.log_path, "w"), stderr=subprocess.STDOUT, env=env)
        rclpy.init(domain_id=self.domain)
        self.n = rclpy.create_node("colcon_package_check")
        self.ex = SingleThreadedExecutor()
        self.ex.add_node(self.n)
        try:
            self.checks()
        finally:
            if self.proc.poll() is None:
                self.proc.send_signal(signal.SIGINT)
            try:
                rc = self.proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
                rc = None
            self.n.destroy_node()
            rclpy.shutdown()
        if rc != 0:
            print(f"node log tail:\n{self.log_tail()}", flush=True)
        return rc

    def spin_until(self, pred, timeout: float) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if pred():
                return True
            self.ex.spin_once(timeout_sec=0.05)
        return bool(pred())

    def call(self, client, request, timeout: float):
        if not client.wait_for_service(timeout_sec=10.0):
            return None
        fut = client.call_async(request)
        self.spin_until(fut.done, timeout)
        return fut.result() if fut.done() else None

    def by_node(self, get) -> dict:
        try:
            return dict(get(NODE, "/"))
        except Exception as e:  # the graph may not hold the node's endpoints yet
            return {"error": [str(e)]}

    def checks(self) -> None:
        from map_scorer_msgs.msg import Landmark, LandmarkMap
        from map_scorer_msgs.srv import PruneMap
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        from std_srvs.srv import Trigger

        c, n = self.c, self.n
        up = self.spin_until(lambda: (NODE, "/") in n.get_node_names_and_namespaces()
                             or self.proc.poll() is not None, 30.0)
        if not c.check("the node is in rclpy's graph as /map_scorer", up and self.proc.poll() is None,
                       f"nodes {n.get_node_names_and_namespaces()}, rc {self.proc.poll()}\n{self.log_tail()}"):
            return

        def outputs_ok():
            have = self.by_node(n.get_publisher_names_and_types_by_node)
            return all(have.get(t) == [ty] for t, ty in OUTPUTS.items())

        def services_ok():
            have = self.by_node(n.get_service_names_and_types_by_node)
            return all(have.get(s) == [ty] for s, ty in SERVICES.items())

        def inputs() -> dict[str, str]:
            have = self.by_node(n.get_subscriber_names_and_types_by_node)
            return {ty: t for t, tys in have.items() for ty in tys}

        self.spin_until(lambda: outputs_ok() and services_ok(), 20.0)
        c.check("its outputs are published by node /map_scorer with their types", outputs_ok(),
                f"{self.by_node(n.get_publisher_names_and_types_by_node)}")
        c.check("its services are served by node /map_scorer with their types", services_ok(),
                f"{self.by_node(n.get_service_names_and_types_by_node)}")
        want_inputs = ("map_scorer_msgs/msg/MatchedLandmarks", "map_scorer_msgs/msg/LandmarkMap")
        self.spin_until(lambda: all(t in inputs() for t in want_inputs), 10.0)
        subs = inputs()
        c.check("it subscribes to a MatchedLandmarks and a LandmarkMap input",
                all(t in subs for t in want_inputs), f"{subs}")

        # The prior map, latched, on the node's LandmarkMap input (whatever the parameter file
        # names it), built with the installed map_scorer_msgs.
        map_topic = subs.get("map_scorer_msgs/msg/LandmarkMap")
        if map_topic is not None:
            latched = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                                 durability=DurabilityPolicy.TRANSIENT_LOCAL)
            pub = n.create_publisher(LandmarkMap, map_topic, latched)
            m = LandmarkMap()
            m.header.frame_id = "map"
            m.header.stamp.sec = 1
            for i in range(N_LANDMARKS):
                lm = Landmark()
                lm.id, lm.landmark_class = 100 + i, 1
                lm.position.x, lm.position.y = 5.0 * i, 3.0 * (i % 2)
                m.landmarks.append(lm)
            self.spin_until(lambda: pub.get_subscription_count() > 0, 10.0)
            pub.publish(m)

        prune_cli = n.create_client(PruneMap, "/map_scorer/prune_map")
        req = PruneMap.Request()
        req.mode = PRUNE_UNCHANGED
        # The map reaches the node asynchronously: ask until a reply counts it.
        reply = None
        end = time.monotonic() + 30.0
        while time.monotonic() < end:
            reply = self.call(prune_cli, req, 30.0)
            if reply is not None and reply.success and reply.landmark_count == N_LANDMARKS:
                break
            self.spin_until(lambda: False, 0.5)
        c.check("prune_map (installed map_scorer_msgs) succeeds and counts the published map",
                reply is not None and reply.success and reply.landmark_count == N_LANDMARKS
                and reply.kept_count == N_LANDMARKS,
                "no reply" if reply is None else
                f"success {reply.success}, {reply.kept_count}/{reply.landmark_count}: {reply.message}")
        ended = self.call(n.create_client(Trigger, "/map_scorer/end_session"), Trigger.Request(), 30.0)
        c.check("end_session answers", ended is not None, "no reply")

        libs = loaded_libraries("map_scorer_msgs")
        c.check("every map_scorer_msgs library loaded is the installed one",
                bool(libs) and all(under(p, self.install / "map_scorer_msgs") for p in libs), f"{sorted(libs)}")


if __name__ == "__main__":
    sys.exit(main())
