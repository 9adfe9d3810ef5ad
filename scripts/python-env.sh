#!/usr/bin/env bash
# Python environments for map_scorer's interoperability tests (see tests/python/README.md).
#
#   scripts/python-env.sh [tools|kilted|jazzy|colcon|fleet|all]...   build the venvs (default: all)
#   scripts/python-env.sh lock [tools|kilted|jazzy|colcon|fleet|all]... re-resolve
#                                     tests/python/requirements/NAME.in into the full lock NAME.txt
#
# Venvs go to ${MAP_SCORER_CACHE:-<repo>/.cache}/venv/NAME and are installed from the fully
# pinned lock tests/python/requirements/NAME.txt (PyPI only). A stamp file in each venv holds a
# hash of the lock, of msg/ (ROS venvs) and of the interpreter; a matching stamp skips the venv,
# anything else deletes and rebuilds it. The ROS venvs (kilted, jazzy) also get msg/
# (map_scorer_msgs) built into them with plain CMake; the build dir is under the cache dir.
# The colcon venv holds colcon, colcon-ros-cargo and cargo-ament-build (the cargo subcommand,
# a PyPI wheel) for scripts/colcon-ws.sh, which builds the repository as colcon packages.
# The fleet venv holds Ray and fleet/ (map_scorer_fleet, installed editable: its sources are
# read from the repository, its pyproject.toml is part of the stamp).
#
# Environment: MAP_SCORER_CACHE (cache dir), MAP_SCORER_PYTHON (base interpreter, default
# python3; the ROS wheels exist for CPython 3.10-3.13), MAP_SCORER_JOBS (CMake build jobs, default 2).
set -euo pipefail

REPO=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
CACHE=${MAP_SCORER_CACHE:-$REPO/.cache}
REQ_DIR=$REPO/tests/python/requirements
PYTHON=${MAP_SCORER_PYTHON:-python3}
JOBS=${MAP_SCORER_JOBS:-2}
# Bump when the build steps below change in a way that needs every venv rebuilt.
RECIPE=1

log() { printf 'python-env: %s\n' "$*" >&2; }
die() { log "ERROR: $*"; exit 1; }

usage() {
    awk 'NR > 1 && /^#/ { print; next } NR > 1 { exit }' "${BASH_SOURCE[0]}" | sed 's/^# \{0,1\}//' >&2
    exit 2
}

is_ros() { [[ $1 == kilted || $1 == jazzy ]]; }

expand_names() {
    local n
    [[ $# -eq 0 ]] && set -- all
    for n in "$@"; do
        case $n in
            all) echo tools kilted jazzy colcon fleet ;;
            tools|kilted|jazzy|colcon|fleet) echo "$n" ;;
            -h|--help|help) usage ;;
            *) log "unknown venv name: $n"; usage ;;
        esac
    done
}

check_python() {
    command -v "$PYTHON" >/dev/null || die "no $PYTHON on PATH (set MAP_SCORER_PYTHON)"
    "$PYTHON" - <<'EOF' || die "$PYTHON is not usable (see above)"
import sys, sysconfig, os
if not ((3, 10) <= sys.version_info[:2] <= (3, 13)):
    sys.exit(f"CPython 3.10-3.13 needed (the ROS wheels' range), this is {sys.version.split()[0]}")
import venv, ensurepip  # noqa: F401  (Debian: apt-get install python3-venv)
EOF
}

# Hash of everything a venv is built from.
stamp_of() {
    local name=$1
    {
        echo "recipe $RECIPE"
        echo "venv $name"
        "$PYTHON" -c 'import sys; print("python", sys.version, sys.executable)'
        cat "$REQ_DIR/$name.txt"
        if is_ros "$name"; then
            (cd "$REPO" && find msg src/msgs/ros_defs -type f -print0 | LC_ALL=C sort -z | xargs -0 sha256sum)
            declare -p VENDORED_DEPS
        fi
        if [[ $name == fleet ]]; then cat "$REPO/fleet/pyproject.toml"; fi
    } | sha256sum | cut -d' ' -f1
}

verify_ros() {
    local V=$1
    RMW_IMPLEMENTATION=rmw_fastrtps_cpp "$V/bin/python" -c '
from map_scorer_msgs.msg import ScoredMap
from map_scorer_msgs.srv import PruneMap
from tf2_msgs.msg import TFMessage
from vision_msgs.msg import Detection3DArray
from rclpy.serialization import serialize_message
assert serialize_message(TFMessage())[:2] == b"\x00\x01"
assert serialize_message(Detection3DArray())[:2] == b"\x00\x01"
assert serialize_message(ScoredMap())[:2] == b"\x00\x01"
assert serialize_message(PruneMap.Response())[:2] == b"\x00\x01"
'
}

# colcon finds the ament_cargo extension and the cargo subcommand it calls runs.
verify_colcon() {
    local V=$1
    "$V/bin/python" -c '
import importlib.metadata as md
kinds = {e.name for e in md.entry_points(group="colcon_core.package_identification")}
assert {"ament_cargo", "ros"} <= kinds, kinds
' && PATH="$V/bin:$PATH" cargo ament-build --help >/dev/null
}

verify() {
    local name=$1 V=$2
    if is_ros "$name"; then
        verify_ros "$V"
    elif [[ $name == colcon ]]; then
        verify_colcon "$V"
    elif [[ $name == fleet ]]; then
        "$V/bin/python" -c 'import ray, fsspec, mcap, map_scorer_fleet.plan'
    else
        "$V/bin/python" -c '
import importlib.util, rosbags.typesys, numpy
missing = [m for m in ("scipy", "sklearn", "pytest") if importlib.util.find_spec(m) is None]
assert not missing, missing
'
    fi
}

# The wheels' exported CMake files hard-code the manylinux build's Python and numpy include dirs.
fix_cmake_paths() {
    local V=$1
    "$V/bin/python" - "$V" <<'EOF'
import pathlib, re, sys, sysconfig
import numpy
root = pathlib.Path(sys.argv[1]) / "share"
py_inc = sysconfig.get_paths()["include"]
np_inc = numpy.get_include()
if not pathlib.Path(py_inc, "Python.h").is_file():
    sys.exit(f"no Python.h in {py_inc}: install the interpreter's headers (Debian: python3-dev)")
np_re = re.compile(r"/opt/python/cp3\d+-cp3\d+/lib/python3\.\d+/site-packages/numpy/(?:_core/|core/)?include")
py_re = re.compile(r"/opt/python/cp3\d+-cp3\d+/include/python3\.\d+")
changed = 0
for path in root.rglob("*.cmake"):
    text = path.read_text()
    if "/opt/python/" not in text:
        continue
    new = py_re.sub(lambda m: py_inc, np_re.sub(lambda m: np_inc, text))
    if "/opt/python/" in new:
        sys.exit(f"{path}: an /opt/python path that this script does not know how to rewrite")
    path.write_text(new)
    changed += 1
print(f"python-env:   rewrote include paths in {changed} CMake files", file=sys.stderr)
EOF
}

# Standard interface packages vendored in src/msgs/ros_defs that have no PyPI wheel: built
# from the vendored definitions (verbatim Jazzy) into the ROS venvs, as map_scorer_msgs is,
# each with the packages its messages depend on.
declare -A VENDORED_DEPS=([tf2_msgs]="geometry_msgs" [vision_msgs]="std_msgs geometry_msgs")

# A rosidl package of the .msg files in SRC/msg (and SRC/srv), named NAME, depending on DEPS:
# CMakeLists.txt and package.xml written into DIR.
write_interface_package() {
    local dir=$1 name=$2 src=$3 deps=$4 f d
    mkdir -p "$dir"
    cp -r "$src"/. "$dir"/
    {
        echo "cmake_minimum_required(VERSION 3.8)"
        echo "project($name)"
        echo "find_package(ament_cmake REQUIRED)"
        echo "find_package(rosidl_default_generators REQUIRED)"
        for d in $deps; do echo "find_package($d REQUIRED)"; done
        echo "rosidl_generate_interfaces(\${PROJECT_NAME}"
        for f in "$dir"/msg/*.msg "$dir"/srv/*.srv; do
            if [[ -e $f ]]; then echo "  \"${f#"$dir"/}\""; fi
        done
        echo "  DEPENDENCIES $deps"
        echo ")"
        echo "ament_export_dependencies(rosidl_default_runtime)"
        echo "ament_package()"
    } >"$dir/CMakeLists.txt"
    {
        echo '<?xml version="1.0"?>'
        echo '<package format="3">'
        echo "  <name>$name</name><version>0.0.0</version>"
        echo "  <description>$name interfaces vendored verbatim from ROS 2 Jazzy (for tests)</description>"
        echo '  <maintainer email="none@example.com">map_scorer tests</maintainer><license>Apache-2.0</license>'
        echo '  <buildtool_depend>ament_cmake</buildtool_depend>'
        echo '  <buildtool_depend>rosidl_default_generators</buildtool_depend>'
        for d in $deps; do echo "  <depend>$d</depend>"; done
        echo '  <exec_depend>rosidl_default_runtime</exec_depend>'
        echo '  <member_of_group>rosidl_interface_packages</member_of_group>'
        echo '  <export><build_type>ament_cmake</build_type></export>'
        echo '</package>'
    } >"$dir/package.xml"
}

# Builds the CMake interface package in SRC_DIR into the venv V (the log named after PKG).
cmake_install_package() {
    local name=$1 V=$2 pkg=$3 src_dir=$4
    local build=$CACHE/build/$name-$pkg
    local logf=$CACHE/build/$name-$pkg.log
    rm -rf "$build"
    mkdir -p "$CACHE/build"
    log "  building $pkg with CMake into $V (log: $logf)"
    if ! {
        PATH="$V/bin:$PATH" cmake -S "$src_dir" -B "$build" \
            -DCMAKE_PREFIX_PATH="$V" -DCMAKE_INSTALL_PREFIX="$V" -DPython3_EXECUTABLE="$V/bin/python" &&
        PATH="$V/bin:$PATH" cmake --build "$build" -j "$JOBS" &&
        PATH="$V/bin:$PATH" cmake --install "$build"
    } >"$logf" 2>&1; then
        tail -n 40 "$logf" >&2
        die "building $pkg into the $name venv failed (full log: $logf)"
    fi
}

build_msgs() {
    local name=$1 V=$2 pkg
    command -v cc >/dev/null && command -v c++ >/dev/null \
        || die "no C/C++ compiler (cc, c++) on PATH: needed to build msg/ (Debian: apt-get install g++)"
    fix_cmake_paths "$V"
    for pkg in "${!VENDORED_DEPS[@]}"; do
        local src=$CACHE/build/$name-src/$pkg
        rm -rf "$src"
        write_interface_package "$src" "$pkg" "$REPO/src/msgs/ros_defs/$pkg" "${VENDORED_DEPS[$pkg]}"
        cmake_install_package "$name" "$V" "$pkg" "$src"
    done
    cmake_install_package "$name" "$V" map_scorer_msgs "$REPO/msg"
}

build_venv() {
    local name=$1
    local V=$CACHE/venv/$name
    local stamp want t0=$SECONDS
    want=$(stamp_of "$name")
    if [[ -f $V/.map_scorer_stamp && $(cat "$V/.map_scorer_stamp") == "$want" ]]; then
        if verify "$name" "$V" 2>/dev/null; then
            log "$name: up to date ($V)"
            return
        fi
        log "$name: stamp matches but the venv fails its check: rebuilding"
    fi
    log "$name: building $V"
    rm -rf "$V"
    mkdir -p "$CACHE/venv"
    "$PYTHON" -m venv "$V"
    log "  pip install -r tests/python/requirements/$name.txt"
    "$V/bin/python" -m pip install --quiet --disable-pip-version-check --no-input \
        -r "$REQ_DIR/$name.txt" \
        || die "pip install into the $name venv failed"
    if is_ros "$name"; then
        build_msgs "$name" "$V"
    fi
    if [[ $name == fleet ]]; then
        log "  pip install --no-deps -e fleet/"
        "$V/bin/python" -m pip install --quiet --disable-pip-version-check --no-input --no-deps \
            -e "$REPO/fleet" || die "pip install -e fleet/ failed"
    fi
    verify "$name" "$V" || die "$name venv check failed: $V"
    echo "$want" >"$V/.map_scorer_stamp"
    log "$name: ready in $((SECONDS - t0)) s ($V)"
}

# Resolve NAME.in in a scratch venv and write the full pin list to NAME.txt.
lock_venv() {
    local name=$1
    local tmp
    tmp=$(mktemp -d)
    log "lock $name: resolving requirements/$name.in"
    "$PYTHON" -m venv "$tmp/v"
    "$tmp/v/bin/python" -m pip install --quiet --disable-pip-version-check --no-input \
        -r "$REQ_DIR/$name.in" || { rm -rf "$tmp"; die "pip install -r $name.in failed"; }
    {
        echo "# Full lock of the $name venv: generated by 'scripts/python-env.sh lock $name'"
        echo "# from $name.in ($("$PYTHON" -c 'import platform; print("CPython", platform.python_version())')). Do not edit by hand."
        # Only distributions pip installed: the ROS wheels also carry *.egg-info of their
        # Python packages (rclpy, std_msgs, ...) that are not separate PyPI projects.
        "$tmp/v/bin/python" - <<'EOF'
import importlib.metadata as md
skip = {"pip", "setuptools", "wheel"}
pins = set()
for d in md.distributions():
    name = d.metadata["Name"]
    if (d.read_text("INSTALLER") or "").strip() != "pip" or name.lower() in skip:
        continue
    pins.add(f"{name}=={d.version}")
print("\n".join(sorted(pins, key=str.lower)))
EOF
    } >"$REQ_DIR/$name.txt.new"
    mv "$REQ_DIR/$name.txt.new" "$REQ_DIR/$name.txt"
    rm -rf "$tmp"
    log "lock $name: wrote tests/python/requirements/$name.txt ($(grep -vc '^#' "$REQ_DIR/$name.txt") pins)"
}

main() {
    local mode=build names n t0=$SECONDS
    if [[ ${1:-} == lock ]]; then
        mode=lock
        shift
    fi
    names=$(expand_names "$@")
    check_python
    mkdir -p "$CACHE/venv"
    for n in $names; do
        # One lock per venv: two runs never build the same venv at once, and different venvs
        # build side by side (test.sh builds the fleet venv beside the others).
        if command -v flock >/dev/null; then
            exec 9>"$CACHE/venv/.lock.$n"
            flock 9
        fi
        if [[ $mode == lock ]]; then
            lock_venv "$n"
        else
            [[ -f $REQ_DIR/$n.txt ]] || die "missing $REQ_DIR/$n.txt (run: scripts/python-env.sh lock $n)"
            build_venv "$n"
        fi
    done
    log "done in $((SECONDS - t0)) s"
}

main "$@"
