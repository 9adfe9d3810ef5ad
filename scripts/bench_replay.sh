#!/usr/bin/env bash
# Replay throughput beside the raw mcap-crate read and a Python rosbags read of the same
# bags, in one run. Needs the tools venv (scripts/python-env.sh tools).
# Usage: scripts/bench_replay.sh
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
out=$(cargo bench --bench replay 2>/dev/null | tee /dev/stderr | grep '^RAW_SECONDS=')
eval "$out"
.cache/venv/tools/bin/python - "$BAGS" "$RAW_SECONDS" "$STREAMING_SECONDS" "$MESSAGES" <<'PY'
import sys, time
from pathlib import Path
sys.path.insert(0, "tests/python")
import types_def
from rosbags.highlevel import AnyReader
root, raw, streaming, messages = Path(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3]), int(sys.argv[4])
store = types_def.typestore()
bags = sorted(p for p in root.iterdir() if (p / "metadata.yaml").exists())
start = time.perf_counter()
count = 0
with AnyReader(bags, default_typestore=store) as reader:
    for connection, _, data in reader.messages():
        reader.deserialize(data, connection.msgtype)
        count += 1
python = time.perf_counter() - start
print(f"  Python rosbags read + deserialize: {python:.2f} s = {count / python / 1e6:.3f} M msg/s ({count} messages)")
print(f"  ratios: replay streaming / raw mcap read = {streaming / raw:.2f}; rosbags read / replay streaming = {python / streaming:.1f}")
PY
