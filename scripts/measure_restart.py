#!/usr/bin/env python3
"""How long Fast DDS peers keep a stopped node's endpoints, and what a node restarted in that
window loses: the figures of docs/rustdds-participant-dispose.md.

Run it with a ROS venv's Python inside the private network namespace, like the interop suite:

    scripts/netns-run 'RMW_IMPLEMENTATION=rmw_fastrtps_cpp .cache/venv/jazzy/bin/python \\
        scripts/measure_restart.py --bin target/debug/map_scorer --work /tmp/mr_jazzy --signal INT KILL'

Each trial (its own input topics and state) starts the node, sends it the prior map and a drive
in real time (--speed; after a first whole drive), sends the signal 1 s in, starts the node again 1 s after it exited while
the drive goes on (phase 8 of tests/python/node_interop.py, the same code), ends the new
node's session 3 s after its subscriptions matched, then watches the old node's subscriptions
until they leave rclpy's graph (up to --watch s). One JSON line per trial.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "python"))
import node_interop as ni  # noqa: E402


def trial(it: ni.Interop, sig: signal.Signals, k: int, watch: float) -> dict:
    tag = f"mr{k}_{sig.name.lower()}"
    remaps = it.use_inputs(tag)
    state = it.fresh_state(f"state_{tag}")
    it.start_node(state, remaps)
    if not it.send_prior_map(it.sc["landmarks"], tag, topic=it.map_topic):
        it.stop_node(tag)
        return {"trial": tag, "error": "the node did not take the prior map"}
    # A first whole session, as a node that has been running has (a first refit on a few scans
    # alone can take a minute in a debug build).
    if it.drive_session(f"{tag}: first drive", ni.make_drive(it.sc, 0, 2000)) is None:
        it.stop_node(tag)
        return {"trial": tag, "error": "the first drive failed"}
    topics = [f"/{tag}{t}" for t in (ni.TOPIC_POSE, ni.TOPIC_MATCHES, ni.TOPIC_MAP)]
    msgs = it.ros_messages(ni.make_drive(it.sc, 10 + k, 2000))
    f = it.restart_during_drive(msgs, sig, state, topics=topics, extra=remaps, speed=it.args.speed,
                                after_speed=it.args.after_speed, watch_s=watch)
    reply = it.end_session()
    m = ni.END_RE.search(reply.message) if reply is not None else None
    f["matches_used"] = int(m.group(2)) if m else None
    f["drops"] = {k_: v for k_, v in it.diag.items() if k_.startswith("drops.") and v != "0"}
    f["scans_in"] = it.diag.get("scans_in")
    it.stop_node(tag)
    # The old node's subscriptions: until they leave the graph (its lease, after SIGKILL).
    old, t_exit = f.pop("old_gids"), f.pop("t_exit")
    while f["linger"] is None and t_exit is not None and time.monotonic() - t_exit < watch:
        gids = {t: {bytes(x.endpoint_gid) for x in it.n.get_subscriptions_info_by_topic(t)} for t in topics}
        if not any(gids[t] & old[t] for t in topics):
            f["linger"] = round(time.monotonic() - t_exit, 2)
        it.spin_for(0.1)
    for name in ("pm",):
        if getattr(it, name, None) is not None:
            it.n.destroy_publisher(it.pm)
            it.pm = None
    return {"trial": tag, "signal": sig.name, **f}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--bin", required=True)
    ap.add_argument("--work", required=True)
    ap.add_argument("--domain", type=int, default=None)
    ap.add_argument("--signal", nargs="+", default=["INT", "KILL"], help="signals, one trial each")
    ap.add_argument("--rate", type=float, default=3000.0, help="publish rate of the first drive, msg/s")
    ap.add_argument("--speed", type=float, default=ni.RESTART_SPEED, help="the drive's stamp time / wall time")
    ap.add_argument("--after-speed", type=float, default=ni.RESTART_AFTER_SPEED, help="the same once matched")
    ap.add_argument("--watch", type=float, default=75.0, help="how long to watch the old endpoints, s")
    args = ap.parse_args()
    ni.refuse_unless_isolated()
    args.domain = args.domain if args.domain is not None else 60 + __import__("os").getpid() % 100
    it = ni.Interop(args)
    it.work.mkdir(parents=True, exist_ok=True)
    it.setup_rclpy()
    it.ensure_clients()
    it.sc = ni.make_scenario()
    for k, name in enumerate(args.signal):
        print(json.dumps(trial(it, signal.Signals["SIG" + name], k, args.watch)), flush=True)
    it.n.destroy_node()
    it.rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
