#!/usr/bin/env bash
# Measures what docs/results.md and the README's headline table report, from nothing:
# for each of three demonstration sets (simulate seeds 0, 11, 22), today's defaults
# (Algorithm 1 and the contingent planner) and the paper's method
# (configs/paper-method.toml), each trained on its own demonstrations and evaluated on
# the report seed (evaluate.seed's default, 3000): static and dynamic, the defaults' run
# with the behaviour-cloning baseline trained on the same demonstrations beside ours
# (`unbolt imitate`, `evaluate --imitation`) and the learning curve of both
# (`evaluate learning-curve`). Each evaluation
# is kept as a record in docs/results/, then `unbolt report tables` writes the tables.
#
#   tools/reproduce_results.sh                  # about 3 hours on two idle CPU cores
#                                               # with AVX512-BF16 (bf16 training)
#   CURVES=0 tools/reproduce_results.sh         # without the learning curves: about 50
#                                               # minutes (the mirror views double evaluation)
#   SETS="0" tools/reproduce_results.sh         # one set
#   UNBOLT=path/to/unbolt RUNS=/scratch/runs tools/reproduce_results.sh
#
# Run directories go to $RUNS (default data/runs/results); a stage whose inputs and
# config are unchanged is skipped, so an interrupted run picks up where it stopped.
# Results are per CPU type: libtorch's kernels differ between CPUs (see
# docs/guide/libtorch-and-gpus.md). The tables are made from every record in
# docs/results/: image-alone-s*.json are the earlier defaults' records (each image
# grounded alone, no mirrored training), kept for their learning curves; this script
# does not make them, and they can go once the curves are measured with the defaults.
set -euo pipefail
cd "$(dirname "$0")/.."

unbolt="${UNBOLT:-target/release/unbolt}"
runs="${RUNS:-data/runs/results}"
records=docs/results

for seed in ${SETS:-0 11 22}; do
  defaults="$runs/defaults-s$seed"
  "$unbolt" --run-dir "$defaults" --set simulate.seed="$seed" demo
  "$unbolt" --run-dir "$defaults" --set simulate.seed="$seed" imitate
  for experiment in static dynamic; do
    "$unbolt" --run-dir "$defaults" --set simulate.seed="$seed" evaluate "$experiment" --imitation
  done
  # The learning curve (25 to 1200 demonstrations, both policies): about 45 minutes a
  # set; its point of 600 is this run. CURVES=0 leaves it out.
  if [ "${CURVES:-1}" != 0 ]; then
    "$unbolt" --run-dir "$defaults" --set simulate.seed="$seed" evaluate learning-curve
  fi
  "$unbolt" --run-dir "$defaults" report record --label "unbolt defaults" -o "$records/defaults-s$seed.json"

  # The contingent planner on the same operators: a hard-linked copy of the run (stages
  # replace files by renaming, so the copy never changes the original).
  contingent="$runs/defaults-contingent-s$seed"
  rm -rf "$contingent"
  cp -al "$defaults" "$contingent"
  rm -f "$contingent/.lock"
  for experiment in static dynamic; do
    "$unbolt" --run-dir "$contingent" --set simulate.seed="$seed" --set plan.mode=contingent \
      evaluate "$experiment"
  done
  "$unbolt" --run-dir "$contingent" report record --label "unbolt defaults" \
    -o "$records/defaults-contingent-s$seed.json"

  paper="$runs/paper-method-s$seed"
  "$unbolt" --config configs/paper-method.toml --run-dir "$paper" --set simulate.seed="$seed" demo
  "$unbolt" --config configs/paper-method.toml --run-dir "$paper" --set simulate.seed="$seed" \
    evaluate dynamic
  "$unbolt" --run-dir "$paper" report record --label "the paper's method" \
    -o "$records/paper-method-s$seed.json"
done

"$unbolt" report tables "$records"/*.json --out docs/results.md --readme README.md
