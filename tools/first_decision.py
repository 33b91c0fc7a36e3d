#!/usr/bin/env python3
"""Where an evaluation's unnecessary primitives happen: at the first decision (the
primitive right after Approach, chosen on the first image's belief) or later.

  python3 tools/first_decision.py RUN_DIR [RUN_DIR …]              # needs polars
  python3 tools/first_decision.py --dynamic SCENARIO RUN_DIR [RUN_DIR …]

Reads each run's eval/static/episodes.parquet (with --dynamic, eval/dynamic/'s episodes
of SCENARIO, bolt-shift or obstacle, per σ; the `sequence` column writes an
unnecessary primitive in lower case) and prints, for the learned policy, how many
unnecessary primitives there were and how many episodes spent one at the first decision,
and, per sequence type, which primitive that first decision wasted.
No filter over later observations can undo those: they bound rigorous success from above
unless the first image is grounded better.
"""
import sys

import polars as pl


def main() -> int:
    args = sys.argv[1:]
    experiment, scenario = "static", None
    if args[:1] == ["--dynamic"]:
        if len(args) < 2:
            print(__doc__, file=sys.stderr)
            return 2
        experiment, scenario, args = "dynamic", args[1], args[2:]
    if not args:
        print(__doc__, file=sys.stderr)
        return 2
    for run in args:
        path = f"{run}/eval/{experiment}/episodes.parquet"
        df = pl.read_parquet(path).filter(pl.col("policy") == "ours")
        if scenario is not None:
            df = df.filter(pl.col("scenario") == scenario)
            if df.height == 0:
                print(f"{path}: no episodes of scenario {scenario!r}", file=sys.stderr)
                return 1
        sequences = df["sequence"].to_list()
        wasted = sum(sum(c.islower() for c in s) for s in sequences)
        first = sum(1 for s in sequences if len(s) > 1 and s[1].islower())
        print(
            f"{run}: {len(sequences)} episodes, {wasted} unnecessary primitives, "
            f"{first} at the first decision ({100 * first / len(sequences):.1f} % of episodes), "
            f"{wasted - first} later"
        )
        # Which primitive the first decision wasted, per sequence type: what the first
        # image was misread as (e.g. a Mate in APMI: "blocked" read as "clear").
        by_type = (
            df.with_columns(pl.col("sequence").str.slice(1, 1).alias("first"))
            .filter(pl.col("first").str.to_lowercase() == pl.col("first"))
            .group_by(["condition", "first"])
            .len()
            .sort(["condition", "first"])
        )
        names = {"m": "Mate", "p": "Push", "i": "Insert", "d": "Disassemble"}
        for condition in sorted(set(by_type["condition"].to_list())):
            rows = by_type.filter(pl.col("condition") == condition)
            total = df.filter(pl.col("condition") == condition).height
            counts = ", ".join(
                f"{names.get(f, f)} {n}" for f, n in zip(rows["first"], rows["len"])
            )
            print(f"  {condition} ({total} episodes): {counts}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
