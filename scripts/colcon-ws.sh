#!/usr/bin/env bash
# Builds this repository as colcon packages, map_scorer_msgs (msg/, ament_cmake + rosidl) and
# map_scorer (the crate, ament_cargo), in a colcon workspace per distro, the way README's
# "Build with colcon" tells a user to, against the ROS venv of that distro instead of a
# sourced ROS install:
#
#   scripts/colcon-ws.sh [jazzy|kilted]...        (default: jazzy kilted)
#
# Workspace: target/colcon/DISTRO/ with src/map_scorer a symlink to this repository; the
# install space is target/colcon/DISTRO/install. Needs the venvs DISTRO and colcon
# (scripts/python-env.sh DISTRO colcon), and, to reuse the build, the release build of the
# crate (cargo build --locked --release): colcon-ros-cargo passes `--target-dir
# build/map_scorer` to cargo (its flag wins over CARGO_TARGET_DIR and cargo's config), so
# build/map_scorer is made a symlink to this repository's target/ and `--cargo-args
# --release` makes colcon's cargo build the one already there (colcon writes its few
# colcon_* files into target/ then). A user's workspace needs none of this: see README.
#
# Environment: MAP_SCORER_CACHE (the venvs' cache dir, as scripts/python-env.sh),
# MAP_SCORER_JOBS (parallel jobs for the CMake build, default 2).
set -euo pipefail

REPO=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
CACHE=${MAP_SCORER_CACHE:-$REPO/.cache}
COLCON_VENV=$CACHE/venv/colcon
JOBS=${MAP_SCORER_JOBS:-2}

log() { printf 'colcon-ws: %s\n' "$*" >&2; }
die() { log "ERROR: $*"; exit 1; }

build_ws() {
    local distro=$1
    local V=$CACHE/venv/$distro
    local WS=$REPO/target/colcon/$distro
    local t0=$SECONDS stamp
    [[ -x $V/bin/python ]] || die "no $distro venv at $V (run: scripts/python-env.sh $distro)"
    [[ -x $COLCON_VENV/bin/colcon ]] || die "no colcon venv at $COLCON_VENV (run: scripts/python-env.sh colcon)"
    # A rebuilt venv invalidates what CMake cached about it: start the workspace afresh.
    stamp=$(cat "$V/.map_scorer_stamp" 2>/dev/null || echo none)
    if [[ ! -f $WS/.venv_stamp || $(cat "$WS/.venv_stamp") != "$stamp" ]]; then
        rm -rf "$WS"
    fi
    mkdir -p "$WS/src" "$WS/build"
    echo "$stamp" >"$WS/.venv_stamp"
    # (a real directory there, from a build without the link, would take the link inside it)
    [[ -L $WS/build/map_scorer || ! -e $WS/build/map_scorer ]] || rm -rf "$WS/build/map_scorer"
    ln -sfn "$REPO" "$WS/src/map_scorer"
    ln -sfn "$REPO/target" "$WS/build/map_scorer"
    log "$distro: colcon build in $WS (log: $WS/colcon-build.log)"
    # The venv's bin first: its python3 (ament, rosidl) and cmake; then colcon's, for
    # cargo-ament-build. The venv prefix is the underlay a sourced ROS install would be.
    if ! (
        cd "$WS" &&
        env PATH="$V/bin:$COLCON_VENV/bin:$PATH" AMENT_PREFIX_PATH="$V" CMAKE_PREFIX_PATH="$V" \
            COLCON_HOME="$WS/.colcon" CMAKE_BUILD_PARALLEL_LEVEL="$JOBS" \
            "$COLCON_VENV/bin/colcon" build --base-paths src src/map_scorer/msg \
            --cargo-args --release --locked \
            --cmake-args -DPython3_EXECUTABLE="$V/bin/python" -DBUILD_TESTING=OFF
    ) >"$WS/colcon-build.log" 2>&1; then
        tail -n 40 "$WS/colcon-build.log" >&2
        die "$distro: colcon build failed (full log: $WS/colcon-build.log; per package: $WS/log/latest_build/)"
    fi
    [[ -x $WS/install/map_scorer/lib/map_scorer/map_scorer ]] \
        || die "$distro: colcon build left no install/map_scorer/lib/map_scorer/map_scorer"
    log "$distro: built in $((SECONDS - t0)) s ($WS/install)"
}

main() {
    local d
    [[ $# -eq 0 ]] && set -- jazzy kilted
    for d in "$@"; do
        case $d in
            jazzy|kilted) build_ws "$d" ;;
            *) die "unknown distro: $d (jazzy or kilted)" ;;
        esac
    done
}

main "$@"
