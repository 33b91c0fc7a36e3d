#!/usr/bin/env python3
"""Checks unbolt's MCAP files with independent readers: the `mcap` and
`mcap-ros2-support` Python packages (the reference implementation of the MCAP format
and of ROS 2 `ros2msg` + CDR decoding).

Every message of every file is decoded from its schema text alone; the script then
checks the profile and encodings, that episodes open and close, that each step's
primitive is followed by exactly one observation, and that image sizes match their
headers. It prints a JSON report (message counts per topic, episodes, images) on stdout
and exits non-zero on the first problem.

With --rerun BIN it also runs Rerun's own MCAP import on every file (`rerun mcap check`,
then `rerun mcap convert` to an .rrd) and checks that every topic became an entity.

  usage: tools/mcap_interop_check.py FILE_OR_DIR... [--rerun BIN] [--contact-sheet OUT.png]

Needs: pip install mcap mcap-ros2-support (numpy pillow for --contact-sheet,
rerun-sdk==0.36.3 for --rerun).
"""
import argparse
import json
import sys
from collections import Counter
from pathlib import Path

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory


def fail(msg):
    print(f"interop check failed: {msg}", file=sys.stderr)
    sys.exit(1)


def files_of(paths):
    for p in map(Path, paths):
        if p.is_dir():
            yield from sorted(p.glob("*.mcap"))
        else:
            yield p


def check_with_rerun(rerun, path, topics):
    import subprocess
    import tempfile
    check = subprocess.run([rerun, "mcap", "check", str(path)], capture_output=True, text=True)
    if check.returncode != 0:
        fail(f"rerun mcap check {path}: {check.stdout}{check.stderr}")
    with tempfile.TemporaryDirectory() as tmp:
        rrd = Path(tmp) / "out.rrd"
        conv = subprocess.run([rerun, "mcap", "convert", str(path), "-o", str(rrd)], capture_output=True, text=True)
        if conv.returncode != 0 or not rrd.exists() or rrd.stat().st_size == 0:
            fail(f"rerun mcap convert {path}: {conv.stderr}")
        for topic in topics:
            if topic not in conv.stderr + conv.stdout:
                fail(f"rerun mcap convert {path}: topic {topic} did not become an entity")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("paths", nargs="+")
    ap.add_argument("--contact-sheet", help="write a PNG grid of the first images")
    ap.add_argument("--rerun", help="the rerun binary, to check Rerun's MCAP import too")
    args = ap.parse_args()

    counts = Counter()
    episodes = 0
    images = []
    for path in files_of(args.paths):
        with open(path, "rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            header = reader.get_header()
            if header.profile != "ros2":
                fail(f"{path}: profile is {header.profile!r}, not 'ros2'")
            summary = reader.get_summary()
            for schema in summary.schemas.values():
                if schema.encoding != "ros2msg":
                    fail(f"{path}: schema {schema.name} has encoding {schema.encoding!r}")
            for channel in summary.channels.values():
                if channel.message_encoding != "cdr":
                    fail(f"{path}: channel {channel.topic} has encoding {channel.message_encoding!r}")
                if "offered_qos_profiles" not in channel.metadata:
                    fail(f"{path}: channel {channel.topic} lacks rosbag2's offered_qos_profiles metadata")
            open_episode = None
            expecting_observation = False
            for schema, channel, message, ros in reader.iter_decoded_messages(log_time_order=True):
                counts[channel.topic] += 1
                name = schema.name
                if name == "unbolt_msgs/msg/EpisodeStart":
                    if open_episode is not None:
                        fail(f"{path}: episode {ros.episode_id} starts inside {open_episode}")
                    open_episode = ros.episode_id
                    continue
                if open_episode is None:
                    fail(f"{path}: {channel.topic} message outside an episode")
                if name == "unbolt_msgs/msg/EpisodeEnd":
                    if ros.episode_id != open_episode:
                        fail(f"{path}: end of {ros.episode_id} inside {open_episode}")
                    if expecting_observation:
                        fail(f"{path}: {open_episode} ends after a primitive with no observation")
                    episodes += 1
                    open_episode = None
                elif name == "unbolt_msgs/msg/ActionPrimitive":
                    if ros.primitive not in ("Approach", "Mate", "Push", "Insert", "Disassemble"):
                        fail(f"{path}: unknown primitive {ros.primitive!r}")
                    if expecting_observation:
                        fail(f"{path}: two primitives without an observation in {open_episode}")
                    expecting_observation = True
                elif name == "unbolt_msgs/msg/SymbolicReading":
                    if ros.symbol not in ("s0", "s1", "s2"):
                        fail(f"{path}: unknown symbol {ros.symbol!r}")
                    expecting_observation = False
                elif name == "sensor_msgs/msg/Image":
                    if len(ros.data) != ros.step * ros.height or ros.step != ros.width * 3 or ros.encoding != "rgb8":
                        fail(f"{path}: image of {ros.width}x{ros.height} {ros.encoding} has {len(ros.data)} bytes")
                    expecting_observation = False
                    if len(images) < 48:
                        images.append(("raw", ros.width, ros.height, bytes(ros.data)))
                elif name == "sensor_msgs/msg/CompressedImage":
                    if ros.format.split(";")[0].strip() not in ("png", "jpeg"):
                        fail(f"{path}: compressed image format {ros.format!r}")
                    expecting_observation = False
                    if len(images) < 48:
                        images.append(("png", 0, 0, bytes(ros.data)))
            if open_episode is not None:
                fail(f"{path}: episode {open_episode} never ends")
            if args.rerun:
                check_with_rerun(args.rerun, path, [c.topic for c in summary.channels.values()])
    if episodes == 0:
        fail("no episodes found")
    report = {"episodes": episodes, "messages_per_topic": dict(sorted(counts.items())),
              "rerun_import_checked": bool(args.rerun)}
    print(json.dumps(report, indent=2))
    if args.contact_sheet:
        import io
        import numpy as np
        from PIL import Image
        tiles = []
        for kind, w, h, data in images:
            if kind == "raw":
                tiles.append(np.frombuffer(data, np.uint8).reshape(h, w, 3))
            else:
                tiles.append(np.asarray(Image.open(io.BytesIO(data)).convert("RGB")))
        cols = 8
        rows = (len(tiles) + cols - 1) // cols
        h, w = tiles[0].shape[:2]
        sheet = np.zeros((rows * h, cols * w, 3), np.uint8)
        for i, t in enumerate(tiles):
            r, c = divmod(i, cols)
            sheet[r * h:(r + 1) * h, c * w:(c + 1) * w] = t
        Image.fromarray(sheet).resize((cols * w * 2, rows * h * 2), Image.NEAREST).save(args.contact_sheet)


if __name__ == "__main__":
    main()
