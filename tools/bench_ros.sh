#!/usr/bin/env bash
# Latency of the closed loop over ROS 2: `unbolt cell` and `unbolt agent` as two
# processes on loopback DDS, inside a network namespace that holds only loopback (root
# needed: unshare --net), for EPISODES static episodes of a trained run directory. Prints
# the agent's figures: image received → next goal sent (grounding, belief, planning) and
# goal sent → observation received (what DDS and the cell add per step), p50 and p99, and
# names the CPU. CI does not run it.
#
#   usage: tools/bench_ros.sh RUN_DIR [EPISODES] [OUT.json]
#   env:   UNBOLT_BIN (default $CARGO_TARGET_DIR/release/unbolt)
set -euo pipefail
run="${1:?usage: tools/bench_ros.sh RUN_DIR [EPISODES] [OUT.json]}"
episodes="${2:-200}"
out="${3:-$(mktemp -d)/agent.json}"
bin="${UNBOLT_BIN:-${CARGO_TARGET_DIR:-target}/release/unbolt}"
bin="$(realpath "$bin")"
run="$(realpath "$run")"
cpu="$(lscpu | sed -n 's/^Model name:[[:space:]]*//p' | head -1)"
bf16="$(grep -qw avx512_bf16 /proc/cpuinfo && echo with || echo without)"
unshare --net sh -c "
  ip link set lo up
  '$bin' -q --run-dir '$run' cell 2>/dev/null & cell=\$!
  '$bin' -q --run-dir '$run' agent --episodes $episodes --json '$out' >/dev/null; rc=\$?
  kill -TERM \$cell; wait \$cell; exit \$rc"
python3 - "$out" "$episodes" "$cpu" "$bf16" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
print(f"{sys.argv[2]} static episodes over loopback DDS on {sys.argv[3]} ({sys.argv[4]} AVX512-BF16), "
      f"{s['successes']} successes, {s['faults']} faults")
for key, what in [("decide", "image received -> goal sent"), ("round_trip", "goal sent -> observation received")]:
    l = s[key]
    print(f"  {what}: p50 {l['p50_ms']:.2f} ms, p99 {l['p99_ms']:.2f} ms, max {l['max_ms']:.2f} ms over {l['steps']} steps")
PY
