#!/usr/bin/env bash
# How a run's grounding reads the first image of episodes it never saw, drawn as the
# evaluation draws them (no block over the bolt), against the simulator's truth: the
# confusion of the four true states, and how often a blocked image is read as clear by
# the block's distance from the bolt and from the image centre.
#
#   tools/first_image_reads.sh RUN OUT [SEED] [EPISODES]
#   env: UNBOLT (binary), PYTHON (with polars, numpy and mcap-ros2-support),
#        FLAGS (more flags for simulate, e.g. the run's --config)
#
# OUT is a scratch run directory: the episodes are simulated there (seed SEED, default
# 1000, a tuning seed; EPISODES, default 600), ingested and embedded by RUN's encoder
# (hard-linked), and grounded by RUN's mixture (clusters/gmm.json). The grounding is
# done again in Python and checked against RUN's own clusters/psg.parquet first.
set -euo pipefail
cd "$(dirname "$0")/.."

run="${1:?usage: tools/first_image_reads.sh RUN OUT [SEED] [EPISODES]}"
out="${2:?usage: tools/first_image_reads.sh RUN OUT [SEED] [EPISODES]}"
seed="${3:-1000}"
episodes="${4:-600}"
unbolt="${UNBOLT:-target/release/unbolt}"
python="${PYTHON:-python3}"

rm -rf "$out"
# shellcheck disable=SC2086 # the flags are words
"$unbolt" -q --run-dir "$out" --set simulate.seed="$seed" --set simulate.episodes="$episodes" \
  --set simulate.covering_block_share=0 ${FLAGS:-} simulate
"$unbolt" -q --run-dir "$out" ingest
cp -al "$run/model" "$out/model"
"$unbolt" -q --run-dir "$out" embed
"$python" tools/first_image_reads.py "$run" "$out"
