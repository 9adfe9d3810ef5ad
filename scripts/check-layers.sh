#!/usr/bin/env bash
# Holds the workspace to its layering (ARCHITECTURE.md, "Invariants"): map_scorer_core and
# map_scorer_lab are pure. Neither may have tokio, ros2-client, rustdds, mcap or memmap2 in its
# dependency tree (cargo tree, normal and build dependencies), the lab depends on no crate of
# the workspace but the core, and neither's sources touch files, sockets, processes or the clock.
#
#   scripts/check-layers.sh
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."

status=0
fail() { printf 'check-layers: %s\n' "$*" >&2; status=1; }

for crate in map_scorer_core map_scorer_lab; do
    before=$status status=0
    tree=$(cargo tree --locked --offline -p "$crate" -e normal,build --prefix none --format '{p}' | awk '{print $1}' | sort -u)
    [[ -n $tree ]] || fail "$crate: cargo tree printed nothing"
    for banned in tokio ros2-client rustdds mcap memmap2 map_scorer; do
        if grep -qx "$banned" <<<"$tree"; then
            fail "$crate depends on $banned: $(cargo tree --locked --offline -p "$crate" -e normal,build -i "$banned" 2>/dev/null | head -5 | tr '\n' ' ')"
        fi
    done
    dir=crates/$crate/src
    # Paths and grouped imports alike (`std::fs::read`, `use std::{fs, io}`, `Instant::now`).
    if grep -rnE 'std::(fs|net|process|env)\b|std::\{[^}]*\b(fs|net|process|env)\b|\b(Instant|SystemTime)\b|\b(File|OpenOptions|TcpStream|UdpSocket)::' "$dir"; then
        fail "$crate: I/O or a clock in $dir (above)"
    fi
    [[ $status == 1 ]] || printf 'check-layers: %s: %d crates in its tree, none of the banned; no I/O in %s\n' \
        "$crate" "$(wc -l <<<"$tree")" "$dir"
    status=$((status | before))
done
lab_deps=$(cargo tree --locked --offline -p map_scorer_lab -e normal --depth 1 --prefix none --format '{p}' | awk 'NR > 1 {print $1}')
grep -qx map_scorer_core <<<"$lab_deps" || fail "map_scorer_lab does not depend on map_scorer_core"
exit $status
