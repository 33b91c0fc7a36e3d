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
mkdir -p "$records"

for set in ${SETS:-0 11 22}; do
  defaults="$runs/defaults-s$set"
  if [ ! -f "$defaults/operators/operators.json" ]; then
    "$unbolt" -q --run-dir "$defaults" --set simulate.seed="$set" demo > /dev/null
  fi
  while IFS='|' read -r slug label flags; do
    case "$slug" in ''|'#'*) continue ;; esac
    record="$records/$slug-e$seed-s$set.json"
    [ -f "$record" ] && continue
    run="$runs/$slug-e$seed-s$set"
    rm -rf "$run"
    cp -al "$defaults" "$run"
    rm -rf "$run/.lock" "$run/checkpoints"
    # shellcheck disable=SC2086 # the flags are words
    "$unbolt" -q --run-dir "$run" --set simulate.seed="$set" --set evaluate.seed="$seed" \
      $flags demo > /dev/null
    "$states" "$run" > "$records/$slug-e$seed-s$set.states.md"
    cp "$run/manifests/train.json" "$records/$slug-e$seed-s$set.train.json"
    "$unbolt" --run-dir "$run" report record --label "$label" -o "$record"
  done < "$variants"
done
