#!/usr/bin/env python3
"""Reproduces the counts of `unbolt audit` with DuckDB and polars straight from the
Parquet tables, as a user would (docs/guide/relate-and-audit.md shows these queries).

  usage: tools/audit_queries.py RUN_DIR      (needs: pip install duckdb polars pyarrow)

Prints one JSON object: {"duckdb": {...}, "polars": {...}, "pyarrow": {...}}, each with
episodes per sequence type, images per class, and image pairs per relation.
"""
import json
import sys

import duckdb
import polars as pl
import pyarrow.parquet as pq

run = sys.argv[1]
d, r = f"{run}/dataset", f"{run}/relations"

# DuckDB
types = duckdb.sql(f"""
    SELECT sequence_type, count(*) AS episodes
    FROM '{d}/episodes.parquet' GROUP BY sequence_type ORDER BY sequence_type""").fetchall()
classes = duckdb.sql(f"""
    SELECT suffix, count(*) AS images
    FROM '{r}/classes.parquet' GROUP BY suffix ORDER BY suffix""").fetchall()
pairs = duckdb.sql(f"""
    SELECT relation, sum(image_pairs) AS image_pairs
    FROM '{r}/class_relations.parquet' GROUP BY relation ORDER BY relation""").fetchall()
images = duckdb.sql(f"SELECT count(*) FROM '{d}/images/*.parquet'").fetchall()[0][0]
duck = {"sequence_types": dict(types), "images_per_class": dict(classes),
        "pair_counts": {k: int(v) for k, v in pairs}, "images": images}

# polars
pl_types = pl.read_parquet(f"{d}/episodes.parquet").group_by("sequence_type").len()
pl_classes = pl.scan_parquet(f"{r}/classes.parquet").group_by("suffix").len().collect()
pl_pairs = pl.read_parquet(f"{r}/class_relations.parquet").group_by("relation").agg(pl.col("image_pairs").sum())
pol = {"sequence_types": dict(pl_types.iter_rows()), "images_per_class": dict(pl_classes.iter_rows()),
       "pair_counts": dict(pl_pairs.iter_rows()), "images": pl.scan_parquet(f"{d}/images/*.parquet").select(pl.len()).collect().item()}

# pyarrow: the schema version every table carries
meta = {name: pq.read_schema(path).metadata[b"unbolt.schema_version"].decode()
        for name, path in [("episodes", f"{d}/episodes.parquet"), ("steps", f"{d}/steps.parquet"),
                           ("classes", f"{r}/classes.parquet"), ("pairs", f"{r}/pairs.parquet")]}
print(json.dumps({"duckdb": duck, "polars": pol, "pyarrow": {"schema_versions": meta}}, sort_keys=True))
