#!/usr/bin/env bash
# Whole-stage benchmark: runs every stage of the demo chain once on a named data size,
# each under GNU time, and writes a Markdown table of wall time, CPU time, peak RSS and
# the stage's own throughput. CI does not run it; re-run it to re-measure the figures of
# docs/experiments/2026-12-15-timings-setup-and-demo.md in one go (on an otherwise idle
# machine).
#
#   usage: tools/bench_stages.sh [SIZE] [RUN_DIR] [OUT.md]
#     SIZE: demo (600 demonstrations, the configured training, 3000 static episodes: what
#           `unbolt demo` runs; the default), small (120 demonstrations, 2 epochs, 300
#           episodes: a quick check)
#   env:   UNBOLT_BIN (default $CARGO_TARGET_DIR/release/unbolt), JOBS (evaluate's -j)
# Needs /usr/bin/time (Debian: apt install time).
set -euo pipefail
size="${1:-demo}"
run="${2:-/tmp/unbolt-bench-stages}"
out="${3:-$run/bench.md}"
bin="${UNBOLT_BIN:-${CARGO_TARGET_DIR:-target}/release/unbolt}"
case "$size" in
  demo)  episodes=600; epochs=; eval_episodes=3000 ;;
  small) episodes=120; epochs=2;  eval_episodes=300 ;;
  *) echo "unknown size $size (demo, small)" >&2; exit 2 ;;
esac
jobs=("${JOBS:+-j}" "${JOBS:-}")
[ -n "${JOBS:-}" ] || jobs=()

rm -rf "$run"
mkdir -p "$run"
table="$run/.bench-rows"
: > "$table"

# stage: name, then the command's arguments after --run-dir.
stage() {
  local name="$1"; shift
  local log="$run/.bench-$name.time"
  /usr/bin/time -f "%e %U %S %M" -o "$log" "$bin" -q --run-dir "$run" "$@" > /dev/null
  read -r wall user sys rss_kib < "$log"
  local cpu rate
  cpu=$(awk -v u="$user" -v s="$sys" 'BEGIN { printf "%.1f", u + s }')
  rate=$(throughput "$name" "$wall")
  printf '| %s | %s | %s | %d | %s |\n' "$name" "$wall" "$cpu" $((rss_kib / 1024)) "$rate" >> "$table"
}

# The stage's own unit of work per second of wall time, from its manifest.
throughput() {
  local name="$1" wall="$2" manifest
  manifest="$run/manifests/$name.json"
  [ "$name" = evaluate ] && manifest="$run/manifests/evaluate-static.json"
  python3 - "$manifest" "$name" "$wall" <<'PY'
import json, sys
path, name, wall = sys.argv[1], sys.argv[2], float(sys.argv[3])
s = json.load(open(path))["summary"] or {}
unit = {
    "simulate": ("episodes_written", "episodes"), "ingest": ("images", "images"),
    "relate": ("images", "images"), "audit": ("images", "images"),
    "train": ("images_per_sec", None), "embed": ("images", "images"),
}.get(name)
if name == "train":
    print(f"{s['images_per_sec']:.0f} training images/s")
elif name == "evaluate":
    n = s["rates"]["ours"]["summary"]["episodes"]
    print(f"{n / wall:.0f} episodes/s (both policies)")
elif unit and unit[0] in s:
    print(f"{s[unit[0]] / wall:.0f} {unit[1]}/s")
else:
    print("")
PY
}

stage simulate simulate --episodes "$episodes"
stage ingest ingest
stage relate relate
stage audit audit
stage train train ${epochs:+--epochs "$epochs"}
stage embed embed
stage cluster cluster
stage operators operators
stage evaluate "${jobs[@]}" evaluate static --episodes "$eval_episodes"

trained=$(python3 -c 'import json, sys; s = json.load(open(sys.argv[1]))["summary"]; print(str(s["epochs"]) + " epochs in " + (s.get("precision") or "fp32"))' "$run/manifests/train.json")
total=$(awk -F' [|] ' '{ t += $2 } END { printf "%.0f", t }' "$table")
cpu=$(lscpu | awk -F': *' '/^Model name/ { print $2; exit }')
if grep -qw avx512_bf16 /proc/cpuinfo; then units="AVX512-BF16"
elif grep -qw avx512f /proc/cpuinfo; then units="AVX-512 without bf16"
else units="no AVX-512"; fi
{
  echo "# unbolt stages, size \`$size\` ($episodes demonstrations, $trained, $eval_episodes static episodes)"
  echo
  echo "$cpu ($units), $(nproc) cores, $(awk '/MemTotal/ { printf "%.0f GiB", $2 / 1048576 }' /proc/meminfo); $("$bin" --version)"
  echo
  echo "| stage | wall s | CPU s | peak RSS MiB | throughput |"
  echo "| --- | --- | --- | --- | --- |"
  cat "$table"
  echo "| all stages | $total | | | |"
} > "$out"
cat "$out"
