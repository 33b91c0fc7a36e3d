"""Loads a LeRobot dataset with the `lerobot` package itself (0.4.4, dataset format
v3.0) from a local directory, offline, takes one item and one DataLoader batch, and
prints what it saw as JSON.

usage: lerobot_load.py DATASET_DIR
"""

import json
import os
import sys

os.environ["HF_HUB_OFFLINE"] = "1"

import torch  # noqa: E402
from lerobot.datasets.lerobot_dataset import LeRobotDataset  # noqa: E402


def main():
    root = sys.argv[1]
    ds = LeRobotDataset("unbolt/export", root=root)
    item = ds[0]
    loader = torch.utils.data.DataLoader(ds, batch_size=8, shuffle=False)
    batch = next(iter(loader))
    last = ds[len(ds) - 1]
    print(
        json.dumps(
            {
                "lerobot_version": __import__("importlib.metadata").metadata.version("lerobot"),
                "len": len(ds),
                "num_episodes": ds.num_episodes,
                "fps": ds.fps,
                "keys": sorted(item.keys()),
                "image_shape": list(item["observation.image"].shape),
                "image_dtype": str(item["observation.image"].dtype),
                "image_range": [
                    float(item["observation.image"].min()),
                    float(item["observation.image"].max()),
                ],
                "action": int(item["action"]),
                "last_primitive": int(item["observation.last_primitive"]),
                "task": item["task"],
                "batch_image_shape": list(batch["observation.image"].shape),
                "batch_actions": batch["action"].tolist(),
                "batch_episode_index": batch["episode_index"].tolist(),
                "last_episode_index": int(last["episode_index"]),
                "stats_keys": sorted((ds.meta.stats or {}).keys()),
            }
        )
    )


if __name__ == "__main__":
    main()
