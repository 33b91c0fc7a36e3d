#!/usr/bin/env bash
# Compares ways of training ([train]: schedule, epochs, precision, patience, batch size) on a
# tuning seed, over three demonstration sets: for each set (simulate seeds 0, 11, 22) the
# demonstrations are made once (`unbolt demo` with the defaults), then every variant
# retrains from them in a hard-linked copy of the run (`unbolt demo` with the variant's
# flags runs train, embed, cluster, operators and the static experiment again, and skips
# the rest), is diagnosed by the states example (purity, held-out ECE) and kept as a
# record; `tools/train_table.py` makes the table from them.
#
#   tools/train_variants.sh VARIANTS             # VARIANTS: one variant per line,
#                                                # `slug|label|--set k=v --set …`
#   SETS="0" tools/train_variants.sh VARIANTS
#   env: UNBOLT (binary), STATES (the states example's binary), RUNS (run directories,
#        default data/runs/training), RECORDS (records, default $RUNS/records),
#        SEED (default 1000, a tuning seed)
#
# A variant whose record exists already is skipped, so an interrupted sweep picks up where
# it stopped. Training times are the train stage's wall time in its manifest: run nothing
# else beside a sweep whose times you report. Results are per CPU type
# (docs/guide/libtorch-and-gpus.md).
set -euo pipefail
cd "$(dirname "$0")/.."

variants="${1:?usage: tools/train_variants.sh VARIANTS-FILE}"
unbolt="${UNBOLT:-target/release/unbolt}"
states="${STATES:-target/release/examples/states}"
runs="${RUNS:-data/runs/training}"
records="${RECORDS:-$runs/records}"
seed="${SEED:-1000}"
# shellcheck source=tools/lib/variants.sh
. tools/lib/variants.sh

# The variant's flags retrain from the defaults' demonstrations (`demo` runs train and
# what follows, and skips the rest); the states example and the train manifest are kept
# beside the record.
variant() {
  local set="$1" run="$2" flags="$3" stem="$4"
  rm -rf "$run/checkpoints"
  # shellcheck disable=SC2086 # the flags are words
  "$unbolt" -q --run-dir "$run" --set simulate.seed="$set" --set evaluate.seed="$seed" \
    $flags demo > /dev/null
  "$states" "$run" > "$stem.states.md"
  cp "$run/manifests/train.json" "$stem.train.json"
}

each_variant "$variants"
