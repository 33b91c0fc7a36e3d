#!/usr/bin/env python3
"""The reads of first images: called by tools/first_image_reads.sh RUN OUT, where OUT
holds episodes RUN never saw, embedded by RUN's encoder.

  python3 tools/first_image_reads.py RUN OUT     # needs polars, numpy, mcap-ros2-support

Grounds each episode's first image (after Approach) with RUN's mixture
(clusters/gmm.json: weights, means, covariances and temperature, as the operators
store them), maps each state to the true state most of RUN's own images in it have, and
prints the confusion of the true states and, for blocked images, how often they are read
as clear by the block's distance from the bolt and from the image centre (the tool).
"""
import glob
import json
import sys

import numpy as np
import polars as pl
from mcap_ros2.reader import read_ros2_messages

NAMES = ["aligned clear", "misaligned clear", "aligned blocked", "misaligned blocked"]


def mixture(path):
    g = json.load(open(path))["gmm"]
    log_w = np.log(np.array(g["weights"]))
    means = np.array(g["means"])
    chol = [np.linalg.cholesky(np.array(c)) for c in g["covariances"]]
    temperature = g["temperature"]

    def psg(z):
        scores = []
        for k, lc in enumerate(chol):
            d = np.linalg.solve(lc, (z - means[k]).T)
            scores.append(log_w[k] - 0.5 * (d**2).sum(0) - np.log(np.diag(lc)).sum())
        s = np.array(scores).T / temperature
        s -= s.max(1, keepdims=True)
        p = np.exp(s)
        return p / p.sum(1, keepdims=True)

    return psg


def truth_of(df):
    return (~df["aligned"].to_numpy()).astype(int) + 2 * df["blocked"].to_numpy().astype(int)


def first_images(run):
    steps = pl.read_parquet(f"{run}/dataset/steps.parquet")
    truth = pl.read_parquet(f"{run}/dataset/ground_truth.parquet")
    latents = pl.read_parquet(f"{run}/latents.parquet")
    return (
        steps.filter(pl.col("action") == "Approach")
        .join(truth, on=["episode_id", "step"])
        .join(latents, on="image_id")
    )


def block_gaps(run):
    """Per episode with a block at its first image: the block's nearest point's distance
    from the bolt and from the image centre (mm)."""
    rows = []
    for f in sorted(glob.glob(f"{run}/raw/*.mcap")):
        for m in read_ros2_messages(f, topics=["/unbolt/ground_truth"]):
            g = m.ros_msg
            if g.step != 1 or not g.obstacle_present:
                continue
            c = np.array([g.obstacle_offset_x_mm, g.obstacle_offset_y_mm])
            a = g.obstacle_yaw_rad
            rot = np.array([[np.cos(a), np.sin(a)], [-np.sin(a), np.cos(a)]])
            half = np.array([g.obstacle_length_mm / 2, g.obstacle_width_mm / 2])

            def gap(point):
                return float(np.hypot(*np.maximum(np.abs(rot @ (point - c)) - half, 0)))

            tool = -np.array([g.bolt_offset_x_mm, g.bolt_offset_y_mm])
            rows.append(
                {"episode_id": g.episode_id, "gap_mm": gap(np.zeros(2)), "from_centre_mm": gap(tool)}
            )
    return pl.DataFrame(rows)


def main() -> int:
    if len(sys.argv) != 3:
        print(__doc__, file=sys.stderr)
        return 2
    run, out = sys.argv[1:]
    psg = mixture(f"{run}/clusters/gmm.json")
    # The same grounding as the project's: RUN's own PSG table.
    own = pl.read_parquet(f"{run}/latents.parquet").join(
        pl.read_parquet(f"{run}/clusters/psg.parquet"), on="image_id"
    )
    diff = np.abs(psg(np.array(own["mu"].to_list(), dtype=float)) - np.array(own["psg"].to_list()))
    if diff.max() > 1e-9:
        print(f"the PSG differs from {run}/clusters/psg.parquet by {diff.max()}", file=sys.stderr)
        return 1
    # Each state's true state: the one most of RUN's own first images in it have.
    mine = first_images(run)
    read = psg(np.array(mine["mu"].to_list(), dtype=float)).argmax(1)
    t = truth_of(mine)
    state_truth = {s: int(np.bincount(t[read == s], minlength=4).argmax()) for s in set(read)}

    df = first_images(out)
    t = truth_of(df)
    r = np.array([state_truth[s] for s in psg(np.array(df["mu"].to_list(), dtype=float)).argmax(1)])
    print(f"{out}: {len(t)} first images, grounded by {run}")
    print("\n| true state | images | " + " | ".join(f"read {n}" for n in NAMES) + " |")
    print("|---" * (2 + len(NAMES)) + "|")
    for s, name in enumerate(NAMES):
        m = t == s
        print(f"| {name} | {m.sum()} | " + " | ".join(str(((r == j) & m).sum()) for j in range(4)) + " |")
    df = df.with_columns(pl.Series("read_clear", r < 2)).join(block_gaps(out), on="episode_id")
    blocked = df.filter(pl.col("blocked"))

    def by(column, width):
        t = (
            blocked.with_columns((pl.col(column) // width * width).alias("bin"))
            .group_by("bin")
            .agg(pl.len().alias("n"), pl.col("read_clear").sum().alias("clear"))
            .sort("bin")
        )
        for b, n, k in zip(t["bin"], t["n"], t["clear"]):
            print(f"| {b:.1f}–{b + width:.1f} | {n} | {k} ({100 * k / n:.0f} %) |")

    print("\nBlocked images read as clear, by the block's distance from the bolt (mm):\n")
    print("| distance | images | read as clear |\n|---|---|---|")
    by("gap_mm", 0.5)
    print("\n… and from the image centre (the tool; the view is ±14 mm wide at the default):\n")
    print("| distance | images | read as clear |\n|---|---|---|")
    by("from_centre_mm", 2.0)
    return 0


if __name__ == "__main__":
    sys.exit(main())
