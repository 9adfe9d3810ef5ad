"""The message types map_scorer supports and a rosbags typestore that knows all of them.

The standard types come from rosbags' ROS2_JAZZY store and are checked field by field
(names, types, constants) against the definitions vendored in src/msgs/ros_defs. rosbags has
no std_srvs in any store, so std_srvs/srv/Trigger_Request/_Response are registered from the
vendored Trigger.srv. map_scorer_msgs are registered from msg/.
"""

from __future__ import annotations

import re
from functools import lru_cache
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
MSG_PKG = REPO / "msg"                      # map_scorer_msgs
ROS_DEFS = REPO / "src" / "msgs" / "ros_defs"

OUR_PKG = "map_scorer_msgs"

ALL_TYPES = [
    "builtin_interfaces/msg/Time",
    "builtin_interfaces/msg/Duration",
    "std_msgs/msg/Header",
    "std_msgs/msg/ColorRGBA",
    "geometry_msgs/msg/Point",
    "geometry_msgs/msg/Quaternion",
    "geometry_msgs/msg/Pose",
    "geometry_msgs/msg/PoseStamped",
    "geometry_msgs/msg/PoseWithCovariance",
    "geometry_msgs/msg/PoseWithCovarianceStamped",
    "geometry_msgs/msg/Twist",
    "geometry_msgs/msg/TwistStamped",
    "geometry_msgs/msg/TwistWithCovariance",
    "geometry_msgs/msg/Vector3",
    "geometry_msgs/msg/Transform",
    "geometry_msgs/msg/TransformStamped",
    "nav_msgs/msg/Odometry",
    "tf2_msgs/msg/TFMessage",
    "vision_msgs/msg/BoundingBox3D",
    "vision_msgs/msg/ObjectHypothesis",
    "vision_msgs/msg/ObjectHypothesisWithPose",
    "vision_msgs/msg/Detection3D",
    "vision_msgs/msg/Detection3DArray",
    "visualization_msgs/msg/Marker",
    "visualization_msgs/msg/MarkerArray",
    "visualization_msgs/msg/UVCoordinate",
    "visualization_msgs/msg/MeshFile",
    "sensor_msgs/msg/CompressedImage",
    "rosgraph_msgs/msg/Clock",
    "diagnostic_msgs/msg/DiagnosticArray",
    "diagnostic_msgs/msg/DiagnosticStatus",
    "diagnostic_msgs/msg/KeyValue",
    "std_srvs/srv/Trigger_Request",
    "std_srvs/srv/Trigger_Response",
    "lifecycle_msgs/msg/State",
    "lifecycle_msgs/msg/Transition",
    "lifecycle_msgs/msg/TransitionDescription",
    "lifecycle_msgs/msg/TransitionEvent",
    "lifecycle_msgs/srv/ChangeState_Request",
    "lifecycle_msgs/srv/ChangeState_Response",
    "lifecycle_msgs/srv/GetState_Request",
    "lifecycle_msgs/srv/GetState_Response",
    "lifecycle_msgs/srv/GetAvailableStates_Request",
    "lifecycle_msgs/srv/GetAvailableStates_Response",
    "lifecycle_msgs/srv/GetAvailableTransitions_Request",
    "lifecycle_msgs/srv/GetAvailableTransitions_Response",
    "map_scorer_msgs/msg/Detection",
    "map_scorer_msgs/msg/DetectionSources",
    "map_scorer_msgs/msg/Detections",
    "map_scorer_msgs/msg/Landmark",
    "map_scorer_msgs/msg/LandmarkMap",
    "map_scorer_msgs/msg/MatchedLandmark",
    "map_scorer_msgs/msg/MatchedLandmarks",
    "map_scorer_msgs/msg/ScoredLandmark",
    "map_scorer_msgs/msg/ScoredMap",
    "map_scorer_msgs/srv/PruneMap_Request",
    "map_scorer_msgs/srv/PruneMap_Response",
    "map_scorer_msgs/srv/SaveMap_Request",
    "map_scorer_msgs/srv/SaveMap_Response",
]

# Types that get a `long` case (their top-level sequence of messages gets LONG_LEN elements).
LONG_TYPES = {
    "map_scorer_msgs/msg/Detections",
    "map_scorer_msgs/msg/LandmarkMap",
    "map_scorer_msgs/msg/MatchedLandmarks",
    "map_scorer_msgs/msg/ScoredMap",
    "tf2_msgs/msg/TFMessage",
}
LONG_LEN = 1000


def split_srv(text: str) -> tuple[str, str]:
    parts = re.split(r"^---[ \t]*$\n?", text, flags=re.MULTILINE)
    if len(parts) != 2:
        raise ValueError("a .srv needs exactly one '---' line")
    return parts[0], parts[1]


def definition_texts(root: Path, pkg_dirs: dict[str, Path]) -> dict[str, str]:
    """{type name: .msg text} of every .msg/.srv under the packages' dirs (srv split in two)."""
    out: dict[str, str] = {}
    for pkg, d in pkg_dirs.items():
        for f in sorted((d / "msg").glob("*.msg")):
            out[f"{pkg}/msg/{f.stem}"] = f.read_text()
        for f in sorted((d / "srv").glob("*.srv")):
            req, resp = split_srv(f.read_text())
            out[f"{pkg}/srv/{f.stem}_Request"] = req
            out[f"{pkg}/srv/{f.stem}_Response"] = resp
    return out


@lru_cache(maxsize=None)
def vendored_texts() -> dict[str, str]:
    return definition_texts(ROS_DEFS, {p.name: p for p in sorted(ROS_DEFS.iterdir()) if p.is_dir()})


@lru_cache(maxsize=None)
def our_texts() -> dict[str, str]:
    return definition_texts(MSG_PKG, {OUR_PKG: MSG_PKG})


def all_texts() -> dict[str, str]:
    return {**vendored_texts(), **our_texts()}


def parse_msg(text: str, type_name: str) -> tuple:
    """rosbags (constants, fields) of one definition, named type_name.

    rosbags' parser files names not under /msg/ as pkg/srv/msg/Name and resolves relative
    field types against that, so a srv part is parsed as pkg/msg/Name and then renamed.
    """
    from rosbags.typesys import get_types_from_msg

    pkg, kind, name = type_name.split("/")
    parsed = get_types_from_msg(text, f"{pkg}/msg/{name}")
    ((_, defs),) = parsed.items()
    return defs


def strip_comments(text: str) -> list[str]:
    """Lines of a .msg without comments, trailing blanks and blank lines."""
    out = []
    for line in text.splitlines():
        # a string constant's value runs to the end of the line, '#' included
        if not re.match(r"^\s*string(<=\d+)?\s+\w+\s*=", line):
            line = line.split("#", 1)[0]
        line = line.rstrip()
        if line.strip():
            out.append(line)
    return out


@lru_cache(maxsize=None)
def defaults_of(type_name: str) -> dict:
    """{field: default literal} of the scalar fields with a default value in the .msg."""
    text = all_texts()[type_name]
    out = {}
    for line in strip_comments(text):
        m = re.match(r"^\s*([A-Za-z0-9_/\[\]<=]+)\s+([a-z][a-z0-9_]*)\s+(\S.*?)\s*$", line)
        if m and "=" not in line.split()[1]:
            typ, name, lit = m.groups()
            if "[" in typ or "string" in typ:
                raise NotImplementedError(f"{type_name}.{name}: default of an array or string field")
            out[name] = (typ, lit)
    return out


@lru_cache(maxsize=None)
def typestore():
    """rosbags' ROS2_JAZZY typestore plus std_srvs/Trigger and map_scorer_msgs; checked."""
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    vend = vendored_texts()
    add = {}
    for name, text in vend.items():
        if name not in ts.fielddefs:
            add[name] = parse_msg(text, name)
    for name, text in our_texts().items():
        add[name] = parse_msg(text, name)
    ts.register(add)
    missing = [t for t in ALL_TYPES if t not in ts.fielddefs]
    if missing:
        raise RuntimeError(f"typestore lacks {missing}")
    return ts


def registered_from_vendored() -> list[str]:
    from rosbags.typesys import Stores, get_typestore

    base = get_typestore(Stores.ROS2_JAZZY)
    return sorted(n for n in vendored_texts() if n not in base.fielddefs)


def check_store_against_vendored(ts=None) -> list[str]:
    """Differences between the typestore's standard types and the vendored definitions."""
    ts = ts or typestore()
    problems = []
    for name, text in sorted(vendored_texts().items()):
        want = parse_msg(text, name)
        got = ts.fielddefs.get(name)
        if got is None:
            problems.append(f"{name}: not in the typestore")
            continue
        want_consts = [tuple(c) for c in want[0]]
        got_consts = [tuple(c) for c in got[0]]
        if want_consts != got_consts:
            problems.append(f"{name}: constants {got_consts} != vendored {want_consts}")
        wf, gf = list(want[1]), list(got[1])
        if not wf:  # rosbags stores an empty message with its dummy field
            from rosbags.interfaces import Nodetype

            wf = [("structure_needs_at_least_one_member", (Nodetype.BASE, ("uint8", 0)))]
        if [n for n, _ in wf] != [n for n, _ in gf]:
            problems.append(f"{name}: fields {[n for n, _ in gf]} != vendored {[n for n, _ in wf]}")
            continue
        for (n, wd), (_, gd) in zip(wf, gf):
            if wd != gd:
                problems.append(f"{name}.{n}: typestore {gd!r} != vendored {wd!r}")
    return problems
