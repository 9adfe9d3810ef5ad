#!/usr/bin/env bash
# map_scorer's test command: installs everything the tests need from scratch (cached under
# .cache/ for later runs), then runs every test. CI runs exactly this (.ci/run).
#
#   scripts/test.sh
#
# Steps: format and lint; Python venvs (rosbags; rclpy for Jazzy and Kilted with our msg/
# package built into each; colcon); golden cases from rosbags and rclpy; the repository built
# as colcon packages per distro (scripts/colcon-ws.sh, reusing the release build); the Rust
# tests, run inside a private network namespace holding only loopback (DDS must never leave
# the machine); then the Python side checks what Rust wrote, and the pytest suites (the node
# against rclpy, the colcon-installed node found as `ros2 run` finds it). Everything is built
# before entering the namespace, where there is no network.
set -euo pipefail

REPO=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$REPO"
export MAP_SCORER_CACHE=${MAP_SCORER_CACHE:-$REPO/.cache}
VENV=$MAP_SCORER_CACHE/venv
INTEROP=$REPO/target/interop
failures=()

# Each step's time, printed at the end (the profile of a run: where its minutes go).
step_times=()
current_step="" current_start=$SECONDS
end_step() {
    [[ -n $current_step ]] && step_times+=("$(printf '%6d s  %s' $((SECONDS - current_start)) "$current_step")")
    current_step=""
}
step() { end_step; current_step="$*" current_start=$SECONDS; printf '\n==> %s\n' "$*"; }
run() { # run NAME CMD...: records a failure but carries on, so one run shows everything
    local name=$1; shift
    if ! "$@"; then failures+=("$name"); printf 'FAILED: %s\n' "$name"; fi
}

# CI builds debug and release trees, two venvs with ROS 2 and two colcon workspaces: ~8 GB
# (a 7.1 GB target/ without incremental caches, measured on a clean clone).
# A disk that fills up mid-run shows as linker crashes ("ld terminated with signal 7 [Bus
# error]" when lld's mmapped output cannot be backed), so say the free space up front and
# at the end, and keep incremental-compilation caches (GBs that a clean run never reuses)
# out of CI's tree.
if [[ -n ${CI:-} ]]; then export CARGO_INCREMENTAL=${CARGO_INCREMENTAL:-0}; fi
disk_free() { df -h "$REPO" /tmp 2>/dev/null | sed 's/^/test.sh: disk: /'; }
disk_free

# The Python environments are built beside the lint: pip's downloads and unpacking wait on
# the network and the disk while clippy keeps both cores busy.
mkdir -p "$MAP_SCORER_CACHE"
venv_log=$MAP_SCORER_CACHE/python-env.log
scripts/python-env.sh tools kilted jazzy colcon >"$venv_log" 2>&1 &
venv_pid=$!
# The fleet venv (Ray) is needed by pytest only: it builds beside everything up to there.
fleet_venv_log=$MAP_SCORER_CACHE/python-env-fleet.log
scripts/python-env.sh fleet >"$fleet_venv_log" 2>&1 &
fleet_venv_pid=$!
# Not left building behind a run that stops early (a later run would collide with it).
trap 'kill "$venv_pid" "$fleet_venv_pid" 2>/dev/null || true' EXIT

step "cargo fmt --check, clippy, the crates' layering (the Python environments beside them)"
run fmt cargo fmt --all -- --check
run clippy cargo clippy --locked --workspace --all-targets -- -D warnings
# map_scorer_core and map_scorer_lab stay pure: no tokio, ros2-client, mcap, no file I/O.
run layers scripts/check-layers.sh

step "Python environments (tools, kilted, jazzy, colcon): the rest of their build"
venv_status=0
wait "$venv_pid" || venv_status=$?
cat "$venv_log"
if ((venv_status)); then
    printf 'test.sh: scripts/python-env.sh failed (exit %d): nothing below can run\n' "$venv_status" >&2
    exit 1
fi

step "Golden cases from rosbags and rclpy"
rm -rf "$INTEROP" && mkdir -p "$INTEROP"
"$VENV/tools/bin/python" tests/python/gen_rosbags_cases.py "$INTEROP/rosbags_cases.json"
run golden-up-to-date cmp "$INTEROP/rosbags_cases.json" tests/golden/rosbags_cases.json
"$VENV/tools/bin/python" tests/python/gen_rosbags_cases.py --big-endian "$INTEROP/rosbags_be_cases.json"
run golden-be-up-to-date cmp "$INTEROP/rosbags_be_cases.json" tests/golden/rosbags_be_cases.json
for distro in jazzy kilted; do
    # Raw bytes as rclpy writes them (Fast CDR leaves padding uninitialised), and the same
    # with padding zeroed for a byte comparison.
    RMW_IMPLEMENTATION=rmw_fastrtps_cpp "$VENV/$distro/bin/python" \
        tests/python/gen_rclpy_cases.py "$distro" "$INTEROP/rclpy_${distro}_raw_cases.json"
    RMW_IMPLEMENTATION=rmw_fastrtps_cpp "$VENV/$distro/bin/python" \
        tests/python/gen_rclpy_cases.py "$distro" "$INTEROP/rclpy_${distro}_cases.json" --zero-padding
done

step "Build the Rust tests and the release binary (outside the namespace: it has no network)"
# The tests are built in the release profile, the one users run: the dependencies are then
# compiled once for the tests, the binary and colcon (a test-profile build beside the release
# one cost 6.5 min more), and the node the Python suites drive is the one users get.
cargo test --locked --workspace --release --no-run
# The build after the tests must compile nothing: Cargo.toml turns on in the build the
# features the dev-dependencies need, so both share one set of compiled dependencies.
build_log=$MAP_SCORER_CACHE/build-release.log
cargo build --locked --release 2>&1 | tee "$build_log"
if grep -q '^ *Compiling ' "$build_log"; then
    printf 'test.sh: `cargo build --release` compiled again what `cargo test --release` had built (above):\n'
    printf '  a dependency is built with other features for the tests; turn them on in Cargo.toml too\n'
    failures+=(build-reuses-test-build)
fi
RELEASE_BIN=$REPO/target/release/map_scorer

step "colcon workspaces (Jazzy, Kilted): map_scorer_msgs and map_scorer as colcon packages"
# target/colcon/DISTRO/install: what `ros2 run` and launch_ros find (test_colcon_package.py).
run colcon-ws scripts/colcon-ws.sh jazzy kilted

step "Rust tests, inside a private network namespace"
# Every ignored test runs too (the DDS and rclpy ones).
run cargo-test scripts/netns-run "MAP_SCORER_INTEROP_DIR='$INTEROP' MAP_SCORER_REQUIRE_INTEROP=1 \
    MAP_SCORER_BIN='$RELEASE_BIN' cargo test --locked --offline --workspace --release --no-fail-fast -- \
    --include-ignored"

step "Python side: rosbags and rclpy decode what Rust wrote"
run rust-cases-rosbags "$VENV/tools/bin/python" tests/python/check_cases.py --with rosbags --bytes strict "$INTEROP/rust_cases.json"
for distro in jazzy kilted; do
    run "rust-cases-rclpy-$distro" env RMW_IMPLEMENTATION=rmw_fastrtps_cpp "$VENV/$distro/bin/python" \
        tests/python/check_cases.py --with rclpy --bytes padding "$INTEROP/rust_cases.json"
done

step "Python tests (pytest)"
fleet_venv_status=0
wait "$fleet_venv_pid" || fleet_venv_status=$?
cat "$fleet_venv_log"
if ((fleet_venv_status)); then
    printf 'test.sh: scripts/python-env.sh fleet failed (exit %d): the fleet tests cannot run\n' "$fleet_venv_status" >&2
    failures+=(fleet-venv)
fi
# MAP_SCORER_NO_SKIPS: a skipped test fails (tests/python/conftest.py).
run pytest env MAP_SCORER_NO_SKIPS=1 MAP_SCORER_VENV_JAZZY="$VENV/jazzy" MAP_SCORER_VENV_KILTED="$VENV/kilted" \
    MAP_SCORER_VENV_COLCON="$VENV/colcon" MAP_SCORER_COLCON_WS="$REPO/target/colcon" \
    MAP_SCORER_VENV_FLEET="$VENV/fleet" \
    MAP_SCORER_BIN="$RELEASE_BIN" MAP_SCORER_LARGE_BIN="$RELEASE_BIN" \
    "$VENV/tools/bin/python" -m pytest -q --durations=15 tests/python

end_step
disk_free
printf '\ntest.sh: time per step\n'
printf '  %s\n' "${step_times[@]}"
printf '%8d s  in all\n' "$SECONDS"
if ((${#failures[@]})); then
    printf '\ntest.sh: %d step(s) failed: %s\n' "${#failures[@]}" "${failures[*]}"
    exit 1
fi
printf '\ntest.sh: all steps passed\n'
