#!/usr/bin/env bash
# Compares settings of the behaviour-cloning baseline ([imitate]) on a tuning seed, over
# three demonstration sets: for each set (simulate seeds 0, 11, 22) the defaults are
# learned once (`unbolt demo`), then every variant trains the policy (`unbolt imitate`)
# in a hard-linked copy of the run and evaluates it beside ours (`evaluate … --imitation`),
# and is kept as a record; `unbolt report tables` makes the tables from the records.
#
#   tools/imitation_variants.sh VARIANTS         # VARIANTS: one variant per line,
#                                                # `slug|label|--set imitate.k=v …`
#   SEED=2000 SETS="0" tools/imitation_variants.sh VARIANTS
#   env: UNBOLT (binary), RUNS (run directories, default data/runs/imitation),
#        RECORDS (record files, default $RUNS/records), SEED (default 1000, a tuning seed),
#        EXPERIMENTS (default "static dynamic")
#
# A variant whose record exists already is skipped, so an interrupted sweep picks up where
# it stopped. Results are per CPU type (docs/guide/libtorch-and-gpus.md).
set -euo pipefail
cd "$(dirname "$0")/.."

variants="${1:?usage: tools/imitation_variants.sh VARIANTS-FILE}"
unbolt="${UNBOLT:-target/release/unbolt}"
runs="${RUNS:-data/runs/imitation}"
records="${RECORDS:-$runs/records}"
seed="${SEED:-1000}"
# shellcheck source=tools/lib/variants.sh
. tools/lib/variants.sh

# The variant's policy, trained on the set's demonstrations, then the experiments.
variant() {
  local set="$1" run="$2" flags="$3" experiment
  # shellcheck disable=SC2086 # the flags are words
  "$unbolt" -q --run-dir "$run" --set simulate.seed="$set" $flags imitate > /dev/null
  for experiment in ${EXPERIMENTS:-static dynamic}; do
    # shellcheck disable=SC2086
    "$unbolt" -q --run-dir "$run" --set simulate.seed="$set" --set evaluate.seed="$seed" \
      $flags evaluate "$experiment" --imitation > /dev/null
  done
}

each_variant "$variants"
