#!/usr/bin/env python3
"""The table of a training sweep (tools/train_variants.sh): per variant and demonstration set
the train stage's wall time and epochs, the precision it ran at, the learned states' purity
and held-out ECE (the states example's state-discovery rows) and Algorithm 1's static
first-plan, overall and fair RSR; then the three-set mean and spread (max − min).

    tools/train_table.py RECORDS_DIR [SLUG ...]   # Markdown on stdout, variants in the
                                                  # order given (default: by name)

Reads RECORDS_DIR/<slug>-e<seed>-s<set>.json (report record), .states.md (states example)
and .train.json (the train stage's manifest).
"""

import json
import re
import sys
from collections import defaultdict
from pathlib import Path

NAME = re.compile(r"^(?P<slug>.+)-e(?P<seed>\d+)-s(?P<set>\d+)\.json$")


def states_figures(text: str, path: Path) -> tuple[float, float]:
    """Purity and held-out ECE of the state discovery (distinguishable classes)."""
    purity = re.search(r"^\| distinguishable classes \| \d+ \| ([0-9.]+) \|", text, re.M)
    ece = re.search(r"^\| distinguishable classes \(LDA \+ temperature\) \| ([0-9.]+) \|", text, re.M)
    if not purity or not ece:
        sys.exit(f"{path}: no state-discovery purity or ECE row (is it the states example's output?)")
    return float(purity.group(1)), float(ece.group(1))


def row_of(record_path: Path) -> dict:
    stem = record_path.with_suffix("")
    record = json.loads(record_path.read_text())
    train = json.loads(stem.with_suffix(".train.json").read_text())
    states_path = stem.with_suffix(".states.md")
    purity, ece = states_figures(states_path.read_text(), states_path)
    ours = record["experiments"]["static"]["ours"]["summary"]
    return {
        "label": record["label"],
        "seed": record["evaluate_seed"],
        "train_s": train["duration_secs"],
        "epochs": train["summary"]["epochs"],
        "precision": train["summary"].get("precision") or train["config"]["train"]["precision"],
        "purity": purity,
        "ece": ece,
        "first": ours["first"],
        "overall": ours["overall"],
        "rsr": ours["rigorous"],
    }


COLUMNS = [
    ("train s", "train_s", "{:.0f}"),
    ("epochs", "epochs", "{}"),
    ("purity", "purity", "{:.3f}"),
    ("ECE", "ece", "{:.3f}"),
    ("first SR", "first", "{:.1f}"),
    ("overall SR", "overall", "{:.1f}"),
    ("fair RSR", "rsr", "{:.1f}"),
]


def main() -> None:
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    records = Path(sys.argv[1])
    by_slug: dict[str, dict[int, dict]] = defaultdict(dict)
    for path in sorted(records.glob("*.json")):
        m = NAME.match(path.name)
        if not m or path.name.endswith((".train.json",)):
            continue
        by_slug[m["slug"]][int(m["set"])] = row_of(path)
    if not by_slug:
        sys.exit(f"{records}: no records of the form <slug>-e<seed>-s<set>.json")
    order = sys.argv[2:] or sorted(by_slug)
    missing = [s for s in order if s not in by_slug]
    if missing:
        sys.exit(f"{records}: no records for {', '.join(missing)}")
    head = ["variant", "sets", "precision"] + [c[0] for c in COLUMNS]
    print("| " + " | ".join(head) + " |")
    print("| " + " | ".join("---" for _ in head) + " |")
    for slug in order:
        sets = by_slug[slug]
        rows = [sets[k] for k in sorted(sets)]
        cells = [f"{rows[0]['label']} (`{slug}`)", "/".join(str(k) for k in sorted(sets)),
                 "/".join(sorted({r["precision"] for r in rows}))]
        for _, key, fmt in COLUMNS:
            values = [r[key] for r in rows]
            each = " / ".join(fmt.format(v) for v in values)
            if len(values) > 1 and key != "epochs":
                mean = sum(values) / len(values)
                spread = max(values) - min(values)
                each += f" (**{fmt.format(mean)}** ± {fmt.format(spread / 2)})"
            cells.append(each)
        print("| " + " | ".join(cells) + " |")
    print()
    print("Per set in set order, then the mean and half the spread (max − min) over the sets. "
          f"Evaluation seed {rows[0]['seed']}; purity and ECE from the states example "
          "(state discovery; ECE on held-out demonstrations, 5 folds); train s is the train "
          "stage's wall time.")


if __name__ == "__main__":
    main()
