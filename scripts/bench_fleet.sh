#!/usr/bin/env bash
# The fleet-scale benchmark, in one run: generates the workload with the shared
# generator (../shared/tools/bench/synth_bags.py, rosbags: independent of us) unless it is
# there already, then times, side by side on the same bags:
#   - the raw read (examples/read_bags.rs: mcap + CDR decode of every match, nothing else),
#     on one thread and on --jobs threads;
#   - `map_scorer replay` (release build) into a fresh state, and the state's size per
#     landmark per session;
#   - the Python pipeline (../shared/tools/bench/python_pipeline.py), when the tools venv
#     exists (scripts/python-env.sh tools).
#
# Usage: scripts/bench_fleet.sh [--large] [--no-python] [--jobs N] [WORK_DIR]
#   default: 20 weekly 10-minute drives over a 2,000-landmark map (seed 11): 600k poses,
#            120k scans, 13.5M matches;
#   --large: 10x the drives' length (20 drives of 100 minutes: 6M poses, 135M matches).
# WORK_DIR defaults to target/bench/fleet; bags are kept there between runs.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
root=$PWD
large=0 python=1 jobs=$(nproc) work=""
while [ $# -gt 0 ]; do
  case "$1" in
    --large) large=1 ;;
    --no-python) python=0 ;;
    --jobs) jobs="$2"; shift ;;
    -*) echo "unknown option $1" >&2; exit 2 ;;
    *) work="$1" ;;
  esac
  shift
done
minutes=10
[ "$large" = 1 ] && minutes=100
work=${work:-target/bench/fleet}
bags="$work/w20x${minutes}min"
shared="$root/../shared/tools/bench"
venv="$root/.cache/venv/tools/bin/python"

cargo build --release --quiet --bin map_scorer --example read_bags
bin="$root/target/release/map_scorer"
reader="$root/target/release/examples/read_bags"

if ! ls "$bags"/week_19/metadata.yaml >/dev/null 2>&1; then
  [ -x "$venv" ] || { echo "the generator needs the tools venv: scripts/python-env.sh tools" >&2; exit 1; }
  echo "generating the workload in $bags (Python, a few minutes)..."
  rm -rf "$bags"
  "$venv" "$shared/synth_bags.py" "$bags" --sessions 20 --minutes "$minutes" --landmarks 2000 --seed 11 >/dev/null
fi

seconds() { # runs "$@", prints its wall time in seconds on fd 3, its output on stderr
  local start end
  start=$(date +%s.%N)
  "$@" >&2
  end=$(date +%s.%N)
  awk -v a="$start" -v b="$end" 'BEGIN { print b - a }' >&3
}

calc() { awk "BEGIN { print $1 }"; }
echo "fleet benchmark: $(ls -d "$bags"/week_* | wc -l) bags, $(du -shL "$bags" | cut -f1), $(nproc) cores; $bags"
raw1=$( { seconds "$reader" --jobs 1 "$bags"/week_*; } 3>&1 2>/dev/null )
rawn=$( { seconds "$reader" --jobs "$jobs" "$bags"/week_*; } 3>&1 2>/dev/null )
state="$work/state" out="$work/out"
rm -rf "$state" "$out"
jobs_flag=()
if "$bin" replay --help 2>/dev/null | grep -q -- '--jobs'; then jobs_flag=(--jobs "$jobs"); fi
replay=$( { seconds "$bin" replay "${jobs_flag[@]}" --state "$state" --out "$out" "$bags"/week_*; } 3>&1 2>"$work/replay.log" )
grep '^replayed' "$work/replay.log" || true
state_bytes=$(du -sb "$state" | cut -f1)
landmarks=$(($(wc -l < "$out/scored_map.csv") - 1))
sessions=$(ls -d "$bags"/week_* | wc -l)
printf '  raw read (mcap + CDR, every match): %8.2f s on 1 thread, %8.2f s on %s\n' "$raw1" "$rawn" "$jobs"
printf '  map_scorer replay %-18s %8.2f s\n' "${jobs_flag[*]:-(sequential)}:" "$replay"
printf '  state: %s bytes = %.0f bytes per landmark per session (%s landmarks x %s sessions)\n' \
  "$state_bytes" "$(calc "$state_bytes / ($landmarks * $sessions)")" "$landmarks" "$sessions"
if [ "$python" = 1 ] && [ -x "$venv" ]; then
  py=$( { seconds "$venv" "$shared/python_pipeline.py" "$work/python_scored.csv" "$bags"/week_*; } 3>&1 2>/dev/null )
  printf '  Python pipeline (rosbags+numpy+scipy+sklearn): %8.2f s\n' "$py"
  printf '  ratios: Python / replay = %.1fx; replay / raw read on %s = %.2fx\n' \
    "$(calc "$py / $replay")" "$jobs" "$(calc "$replay / $rawn")"
else
  printf '  ratio: replay / raw read on %s = %.2fx (Python pipeline skipped)\n' "$jobs" "$(calc "$replay / $rawn")"
fi
