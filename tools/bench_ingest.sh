#!/usr/bin/env bash
# Ingest throughput and peak memory on a large input: simulates EPISODES episodes at
# 256×256 rgb8 (5000 give about 1.6 GB of MCAP), then times `unbolt ingest` with GNU time.
#   usage: tools/bench_ingest.sh [EPISODES] [RUN_DIR]     (needs /usr/bin/time)
set -euo pipefail
episodes="${1:-5000}"
run="${2:-/tmp/unbolt-bench-ingest}"
bin="${UNBOLT_BIN:-${CARGO_TARGET_DIR:-target}/release/unbolt}"
"$bin" -q --run-dir "$run" simulate --episodes "$episodes" --resolution-px 256
du -sh "$run/raw"
/usr/bin/time -v "$bin" -q --run-dir "$run" --force ingest 2>&1 | grep -E "Elapsed|Maximum resident"
grep -E '"duration_secs"|"bytes_read"|"images"' "$run/manifests/ingest.json"
