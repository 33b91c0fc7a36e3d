# Sourced by tools/belief_variants.sh and tools/train_variants.sh: the loop they share.
#
#   each_variant VARIANTS-FILE   with $unbolt, $runs, $records and $seed set, and a
#                                function `variant SET RUN FLAGS STEM` defined
#
# For each set in $SETS (default 0 11 22) the defaults are learned once into
# $runs/defaults-s<set> (`unbolt demo`); then for each line `slug|label|flags` of the
# variants file whose record $records/<slug>-e<seed>-s<set>.json does not exist yet, a
# hard-linked copy of that run (stages replace files by renaming, so the copy never
# changes the original) is handed to `variant`, and the run is kept as a record.

each_variant() {
  local variants="$1" set defaults slug label flags stem run
  mkdir -p "$records"
  for set in ${SETS:-0 11 22}; do
    defaults="$runs/defaults-s$set"
    if [ ! -f "$defaults/operators/operators.json" ]; then
      "$unbolt" -q --run-dir "$defaults" --set simulate.seed="$set" demo > /dev/null
    fi
    while IFS='|' read -r slug label flags; do
      case "$slug" in ''|'#'*) continue ;; esac
      stem="$records/$slug-e$seed-s$set"
      [ -f "$stem.json" ] && continue
      run="$runs/$slug-e$seed-s$set"
      rm -rf "$run"
      cp -al "$defaults" "$run"
      rm -f "$run/.lock"
      variant "$set" "$run" "$flags" "$stem"
      "$unbolt" --run-dir "$run" report record --label "$label" -o "$stem.json"
    done < "$variants"
  done
}
