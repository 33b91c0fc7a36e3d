#!/usr/bin/env python3
"""Compares two `dataset/` directories value for value: the Rust ingest's and the Python
reference's (tools/ingest_reference.py), or any two ingests of the same bags.

Every table must be in both or in neither (episodes, steps, ground_truth; images as a
directory of the same part files). For each table the schemas must match (field names
and order, Arrow types, nullability, the `unbolt.*` schema metadata), then the rows, in
the order the Rust ingest defines (files in input order, then file order; images part by
part), must hold the same values. Floats are compared bit for bit; nulls must be at the
same rows. Parquet encodings, compression and row-group boundaries are not compared.

Exits 0 printing the row counts, or 1 naming the first difference (table, row, column).

  usage: tools/compare_ingest.py RUST_DATASET REFERENCE_DATASET
         (e.g. RUN/dataset  RUN/ref-dataset)
"""
import argparse
import sys
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

TABLES = ("episodes", "steps", "ground_truth")
SLICE = 256  # rows compared at a time while narrowing a difference down


class Difference(Exception):
    pass


def schema_of(table):
    meta = {k: v for k, v in (table.schema.metadata or {}).items() if k.startswith(b"unbolt.")}
    return [(f.name, str(f.type), f.nullable) for f in table.schema], meta


def comparable(column):
    """Floats as their bits, so that -0.0 ≠ 0.0 and NaN = NaN of the same bits."""
    column = column.combine_chunks() if isinstance(column, pa.ChunkedArray) else column
    if pa.types.is_float64(column.type):
        return column.view(pa.int64())
    if pa.types.is_float32(column.type):
        return column.view(pa.int32())
    return column


def show(value):
    if isinstance(value, bytes):
        return f"<{len(value)} bytes {value[:8].hex()}…>"
    return repr(value)


def first_difference(a, b):
    """The first row at which two arrays of equal length differ."""
    for start in range(0, len(a), SLICE):
        sa, sb = a.slice(start, SLICE), b.slice(start, SLICE)
        if not sa.equals(sb):
            for i in range(len(sa)):
                if not sa.slice(i, 1).equals(sb.slice(i, 1)):
                    return start + i
    return None


def compare_tables(name, rust, ref, row_offset=0):
    """Raises Difference at the first difference; rows are numbered from row_offset."""
    if schema_of(rust) != schema_of(ref):
        raise Difference(f"table {name}: schemas differ:\n  rust:      {schema_of(rust)}\n"
                         f"  reference: {schema_of(ref)}")
    if rust.num_rows != ref.num_rows:
        n = min(rust.num_rows, ref.num_rows)
        # Name the first differing row within the common length if there is one.
        compare_tables(name, rust.slice(0, n), ref.slice(0, n), row_offset)
        raise Difference(f"table {name}: rust has {rust.num_rows} rows, reference "
                         f"{ref.num_rows} (the first {n} are equal)")
    for column in rust.column_names:
        a, b = comparable(rust[column]), comparable(ref[column])
        if a.equals(b):
            continue
        row = first_difference(a, b)
        va, vb = rust[column][row].as_py(), ref[column][row].as_py()
        where = ""
        if isinstance(va, bytes) and isinstance(vb, bytes):
            at = next((i for i, (x, y) in enumerate(zip(va, vb)) if x != y), min(len(va), len(vb)))
            where = f" (first differing byte at {at})"
        raise Difference(f"table {name}, row {row_offset + row}, column {column}: rust "
                         f"{show(va)}, reference {show(vb)}{where}")


def compare(rust_dir, ref_dir):
    rust_dir, ref_dir = Path(rust_dir), Path(ref_dir)
    counts = {}
    for name in TABLES:
        a, b = rust_dir / f"{name}.parquet", ref_dir / f"{name}.parquet"
        if a.exists() != b.exists():
            raise Difference(f"table {name}: only in {'rust' if a.exists() else 'reference'}")
        if not a.exists():
            continue
        rust, ref = pq.read_table(a), pq.read_table(b)
        compare_tables(name, rust, ref)
        counts[name] = rust.num_rows
    parts = [sorted(p.name for p in (d / "images").glob("*.parquet")) for d in (rust_dir, ref_dir)]
    if parts[0] != parts[1]:
        raise Difference(f"table images: part files differ: rust {parts[0]}, reference {parts[1]}")
    rows = 0
    for part in parts[0]:  # one part at a time: memory stays at about two parts
        rust = pq.read_table(rust_dir / "images" / part)
        ref = pq.read_table(ref_dir / "images" / part)
        compare_tables(f"images ({part})", rust, ref, row_offset=rows)
        rows += rust.num_rows
    counts["images"] = rows
    return counts


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("rust_dataset")
    ap.add_argument("reference_dataset")
    args = ap.parse_args()
    try:
        counts = compare(args.rust_dataset, args.reference_dataset)
    except Difference as e:
        print(f"DIFFERENT: {e}", file=sys.stderr)
        return 1
    print("equal: " + ", ".join(f"{k} {v} rows" for k, v in counts.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
