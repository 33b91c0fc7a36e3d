"""Reads a LeRobot export with pyarrow alone (no unbolt code) and checks its layout and
its frames against the run's own tables: every episode's frames, in order, carry the
primitive that led to each image and the primitive run next.

usage: lerobot_check.py EXPORT_DIR RUN_DATASET_DIR
"""

import json
import sys

import pyarrow.parquet as pq


def main():
    out, dataset = sys.argv[1], sys.argv[2]
    info = json.load(open(f"{out}/meta/info.json"))
    assert info["codebase_version"] == "v3.0", info
    data = pq.read_table(f"{out}/data/chunk-000/file-000.parquet")
    features = {k for k, f in info["features"].items() if f["dtype"] != "video"}
    assert set(data.column_names) == features, (data.column_names, features)
    assert data.num_rows == info["total_frames"]
    assert data.column("index").to_pylist() == list(range(data.num_rows))
    image = data.schema.field("observation.image").type
    assert str(image) == "struct<bytes: binary, path: string>", image
    png = data.column("observation.image")[0].as_py()["bytes"]
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    tasks = pq.read_table(f"{out}/meta/tasks.parquet")
    pandas = json.loads(tasks.schema.metadata[b"pandas"])
    assert pandas["index_columns"] == ["task"], pandas
    eps = pq.read_table(f"{out}/meta/episodes/chunk-000/file-000.parquet").to_pylist()
    assert len(eps) == info["total_episodes"]
    run_eps = pq.read_table(f"{dataset}/episodes.parquet").to_pylist()
    letters = "AMPID"
    names = info["unbolt"]["primitives"]
    assert [n[0] for n in names] == list(letters), names
    rows = data.to_pylist()
    for meta, run_ep in zip(eps, run_eps):
        assert meta["unbolt.episode_id"] == run_ep["episode_id"]
        frames = rows[meta["dataset_from_index"] : meta["dataset_to_index"]]
        assert len(frames) == meta["length"]
        assert all(f["episode_index"] == meta["episode_index"] for f in frames)
        seq = run_ep["sequence_type"]
        n = len(frames)
        assert "".join(letters[f["observation.last_primitive"]] for f in frames) == seq[:n], (seq, frames)
        assert "".join(letters[f["action"]] for f in frames if f["action"] >= 0) == seq[1 : n + 1], seq
    print(json.dumps({"frames": data.num_rows, "episodes": len(eps)}))


if __name__ == "__main__":
    main()
