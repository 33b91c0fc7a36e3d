#!/usr/bin/env python3
"""An independent Python reference of `unbolt ingest`: a speed and correctness yardstick
for the Rust ingest, not part of the pipeline.

It reads the simulator's ROS 2 MCAP bags (`RUN_DIR/raw/*.mcap`, as `unbolt simulate`
writes them) with the PyPI packages `mcap` and `mcap-ros2-support`, and writes the
tables `unbolt ingest` writes under `dataset/`, with the same schemas (field names,
Arrow types, nullability, schema metadata) and the same values, row for row:

  OUT_DIR/episodes.parquet      one row per episode, files in input order, episodes in
                                the order they end within a file
  OUT_DIR/steps.parquet         one row per step, in the same episode order
  OUT_DIR/ground_truth.parquet  one row per GroundTruth message (only when there are any)
  OUT_DIR/images/part-NNNN.parquet
                                one part per input file (NNNN = the file's ordinal),
                                image_id = ordinal << 32 | the image's ordinal in the file

What it mirrors of the Rust ingest (pipeline/dataset/src): the inputs are the `.mcap`
files of RUN_DIR/raw sorted by name; messages are read in file order (MCAP's linear
reader, not log-time order); a channel on one of the `[topics]` must carry that topic's
type as CDR; each primitive is followed by exactly one observation; an episode needs
its EpisodeEnd, at least one image, and the EpisodeEnd's sequence type (when given) must
be the logged one; `sigma_mm` is null when 0, `requested_type` null when empty;
`source_file` is relative to RUN_DIR; rosbag2's per-message zstd payloads are
decompressed. Raw images: rgb8 (copied as they are when unpadded), bgr8, rgba8, bgra8,
mono8 and padded rows become unpadded rgb8; png CompressedImage via Pillow. `--crop-px`
crops a centred square like `ingest.image.crop_px`. Not reproduced (the script stops
with an error): `--skip-bad-episodes` (any bad episode is an error here), resizing to
another size (`ingest.image.resize_px`: the `image` crate's triangle filter), jpeg
(decoders differ), mono16, non-default `[topics]` and the foreign sources
(`[ingest.source]`).

Parquet: zstd level 1 as in the Rust writer; no dictionary and no statistics on the
pixel column (`data`), dictionaries on the string columns; image row groups of 64
rows. Encodings and row-group boundaries may differ from the Rust files; the values
may not (tools/compare_ingest.py checks that). Unlike `unbolt ingest` it writes no
manifest and hashes nothing (the Rust stage BLAKE3-hashes raw/ and dataset/ for its
manifest).

With `--jobs N` (N > 1) N worker processes read the files (one file per task), each
writing its own image part; the parent puts the rows together in file order, as the
Rust ingest does with its rayon pool.

  usage: tools/ingest_reference.py RUN_DIR OUT_DIR [--jobs N] [--crop-px PX]

Needs: pip install mcap mcap-ros2-support pyarrow numpy (pillow for png images).
"""
import argparse
import multiprocessing
import shutil
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import zstandard
from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader
from mcap_ros2.decoder import DecoderFactory

# The `[topics]` defaults (schemas/src/topics.rs) and the type each must carry.
TOPICS = {
    "image": ("/camera/image_raw", "sensor_msgs/msg/Image"),
    "compressed_image": ("/camera/image_raw/compressed", "sensor_msgs/msg/CompressedImage"),
    "action": ("/unbolt/action", "unbolt_msgs/msg/ActionPrimitive"),
    "symbol": ("/unbolt/symbol", "unbolt_msgs/msg/SymbolicReading"),
    "start": ("/unbolt/episode_start", "unbolt_msgs/msg/EpisodeStart"),
    "end": ("/unbolt/episode_end", "unbolt_msgs/msg/EpisodeEnd"),
    "truth": ("/unbolt/ground_truth", "unbolt_msgs/msg/GroundTruth"),
}
KIND_OF_TOPIC = {topic: kind for kind, (topic, _) in TOPICS.items()}

# The task's words (schemas/src/task.rs).
LETTERS = {"Approach": "A", "Mate": "M", "Push": "P", "Insert": "I", "Disassemble": "D"}
SYMBOLS = ("s0", "s1", "s2")

IMAGE_ROWS_PER_GROUP = 64  # schemas/src/table_io.rs
ZSTD_MAGIC = b"\x28\xb5\x2f\xfd"
MAX_PAYLOAD_BYTES = 1 << 28


def _schema(table, fields):
    """A table's schema as schemas/src/table.rs makes it: nullable = an Option column."""
    return pa.schema(
        [pa.field(name, ty, nullable=nullable) for name, ty, nullable in fields],
        metadata={"unbolt.schema_version": "1", "unbolt.table": table},
    )


EPISODES = _schema("episodes", [
    ("episode_id", pa.utf8(), False),
    ("source_file", pa.utf8(), False),
    ("scenario", pa.utf8(), False),
    ("seed", pa.uint64(), True),
    ("episode_index", pa.uint64(), True),
    ("sigma_mm", pa.float64(), True),
    ("requested_type", pa.utf8(), True),
    ("sequence_type", pa.utf8(), False),
    ("num_steps", pa.uint32(), False),
    ("num_images", pa.uint32(), False),
    ("final_symbol", pa.utf8(), False),
    ("start_time_ns", pa.int64(), False),
])
STEPS = _schema("steps", [
    ("episode_id", pa.utf8(), False),
    ("step", pa.uint32(), False),
    ("action", pa.utf8(), True),
    ("observation", pa.utf8(), False),
    ("symbol", pa.utf8(), True),
    ("image_id", pa.uint64(), True),
    ("log_time_ns", pa.int64(), False),
])
IMAGES = _schema("images", [
    ("image_id", pa.uint64(), False),
    ("episode_id", pa.utf8(), False),
    ("step", pa.uint32(), False),
    ("width", pa.uint32(), False),
    ("height", pa.uint32(), False),
    ("encoding", pa.utf8(), False),
    ("data", pa.binary(), False),
])
GROUND_TRUTH = _schema("ground_truth", [
    ("episode_id", pa.utf8(), False),
    ("step", pa.uint32(), False),
    ("bolt_offset_x_mm", pa.float64(), False),
    ("bolt_offset_y_mm", pa.float64(), False),
    ("misalignment_mm", pa.float64(), False),
    ("aligned", pa.bool_(), False),
    ("blocked", pa.bool_(), False),
    ("socket_fitted", pa.bool_(), False),
    ("bolt_removed", pa.bool_(), False),
    ("obstacle_present", pa.bool_(), False),
])
TRUTH_FIELDS = GROUND_TRUTH.names[2:]  # after episode_id and step


class IngestError(Exception):
    """Input the reference cannot turn into tables; the text names the file."""


def writer_options(schema):
    """zstd level 1 (parquet-rs' default level); dictionaries on the string columns only;
    no statistics on the pixel bytes."""
    strings = [f.name for f in schema if f.type == pa.utf8()]
    stats = [f.name for f in schema if f.type != pa.binary()]
    return dict(compression="zstd", compression_level=1,
                use_dictionary=strings, write_statistics=stats)


def write_table(path, schema, columns):
    table = pa.Table.from_arrays(
        [pa.array(columns[f.name], type=f.type) for f in schema], schema=schema)
    pq.write_table(table, path, **writer_options(schema))


# --- images ---------------------------------------------------------------------------

RAW_LAYOUTS = {  # encoding: (bytes per pixel, channel order to rgb)
    "rgb8": (3, [0, 1, 2]), "8UC3": (3, [0, 1, 2]),
    "bgr8": (3, [2, 1, 0]),
    "rgba8": (4, [0, 1, 2]), "8UC4": (4, [0, 1, 2]),
    "bgra8": (4, [2, 1, 0]),
    "mono8": (1, [0, 0, 0]), "8UC1": (1, [0, 0, 0]),
}


def decode_raw(msg):
    """sensor_msgs/Image → (width, height, rgb8 bytes), as images.rs decode_raw."""
    w, h = msg.width, msg.height
    if w == 0 or h == 0:
        raise ValueError(f"image is {w}x{h}")
    if msg.encoding not in RAW_LAYOUTS:
        raise ValueError(f"image encoding `{msg.encoding}` is not supported by the reference")
    bpp, order = RAW_LAYOUTS[msg.encoding]
    row, step, data = w * bpp, msg.step, msg.data
    if step < row:
        raise ValueError(f"image step {step} is shorter than a row of {w} {msg.encoding} pixels")
    if len(data) != step * h:
        raise ValueError(f"image of {w}x{h} with step {step} needs {step * h} bytes, has {len(data)}")
    if bpp == 3 and order == [0, 1, 2] and step == row:
        return w, h, bytes(data)  # already the dataset's format
    pixels = np.frombuffer(data, np.uint8).reshape(h, step)[:, :row].reshape(h, w, bpp)
    return w, h, np.ascontiguousarray(pixels[:, :, order]).tobytes()


def decode_compressed(msg):
    fmt = msg.format.split(";")[0].strip().lower()
    if fmt != "png":
        raise ValueError(f"compressed format `{fmt}` is not reproduced by the reference (png only)")
    import io
    from PIL import Image
    img = Image.open(io.BytesIO(bytes(msg.data)))
    if img.mode not in ("RGB", "RGBA", "L"):
        raise ValueError(f"png mode {img.mode} is not reproduced by the reference")
    img = img.convert("RGB")
    return img.width, img.height, img.tobytes()


def prepare(w, h, data, crop_px, resize_px):
    """The centre crop of images.rs crop_and_resize; a resize only when it is a no-op."""
    if crop_px is not None:
        if crop_px > w or crop_px > h:
            raise ValueError(f"cannot crop {crop_px}x{crop_px} from a {w}x{h} image")
        x, y = (w - crop_px) // 2, (h - crop_px) // 2
        pixels = np.frombuffer(data, np.uint8).reshape(h, w, 3)
        data = pixels[y:y + crop_px, x:x + crop_px].tobytes()
        w = h = crop_px
    if resize_px is not None and (resize_px != w or resize_px != h):
        raise IngestError("resizing (ingest.image.resize_px) is not reproduced by the reference")
    return w, h, data


# --- one file ---------------------------------------------------------------------------

def _columns(schema):
    return {name: [] for name in schema.names}


def _append(columns, row):
    for name, value in zip(columns, row):
        columns[name].append(value)


class ImagePart:
    """A file's part of dataset/images, written a row group of 64 rows at a time, so at
    most one row group and one episode of images wait in memory (image_part.rs; the
    same row groups as the Rust ArrowWriter's)."""

    def __init__(self, path):
        self.writer = pq.ParquetWriter(path, IMAGES, **writer_options(IMAGES))
        self.pending = []

    def push(self, rows):
        self.pending.extend(rows)
        while len(self.pending) >= IMAGE_ROWS_PER_GROUP:
            self.write(self.pending[:IMAGE_ROWS_PER_GROUP])
            del self.pending[:IMAGE_ROWS_PER_GROUP]

    def write(self, rows):
        columns = list(zip(*rows))
        batch = pa.RecordBatch.from_arrays(
            [pa.array(col, type=f.type) for col, f in zip(columns, IMAGES)], schema=IMAGES)
        self.writer.write_batch(batch)

    def close(self):
        if self.pending:
            self.write(self.pending)
        self.writer.close()


class Episode:
    """An open episode (assemble.rs Open): steps, ground truth and images so far."""

    def __init__(self, start, log_time):
        self.start, self.start_time = start, log_time
        self.id = start.episode_id
        self.steps, self.truth, self.images, self.actions = [], [], [], []
        self.pending = None  # the primitive waiting for its observation

    def action(self, name):
        if name not in LETTERS:
            raise ValueError(f"`{name}` is not a known action primitive")
        if not self.steps:
            raise ValueError(f"{name} comes before the initial symbolic reading")
        if self.pending is not None:
            raise ValueError(f"{name} follows {self.pending} with no observation between them")
        self.pending = name

    def observe(self, log_time, symbol=None, image_id=None):
        step, action = len(self.steps), self.pending
        if step > 0 and action is None:
            raise ValueError(f"step {step}: an observation with no primitive before it")
        if step == 0 and image_id is not None:
            raise ValueError("the episode begins with an image, not the initial symbolic reading")
        self.pending = None
        if action is not None:
            self.actions.append(action)
        observation = "image" if image_id is not None else "symbol"
        self.steps.append((self.id, step, action, observation, symbol, image_id, log_time))
        return step

    def finish(self, end, source_file):
        """The episode's row, once its EpisodeEnd came (assemble.rs Open::finish)."""
        if end.episode_id != self.id:
            raise ValueError(f"EpisodeEnd of {end.episode_id} inside episode {self.id}")
        if self.pending is not None:
            raise ValueError(f"the last primitive ({self.pending}) has no observation")
        if not self.images:
            raise ValueError("the episode has no camera images")
        sequence = "".join(LETTERS[a] for a in self.actions)
        if end.sequence_type and end.sequence_type != sequence:
            raise ValueError(f"EpisodeEnd says sequence {end.sequence_type} but the logged primitives are {sequence}")
        final = next(s[4] for s in reversed(self.steps) if s[4] is not None)
        s = self.start
        requested = s.requested_type or None
        if requested is not None and any(c not in "AMPID" for c in requested):
            raise ValueError(f"EpisodeStart's requested type `{requested}` is not a sequence type")
        return (self.id, source_file, s.scenario, s.seed, s.episode_index,
                s.sigma_mm if s.sigma_mm != 0.0 else None, requested, sequence,
                len(self.steps), len(self.images), final, self.start_time)


def payload(data):
    """rosbag2's per-message compression: a zstd frame holds the CDR payload."""
    if not data.startswith(ZSTD_MAGIC):
        return data
    out = zstandard.ZstdDecompressor().decompressobj().decompress(data)
    if len(out) > MAX_PAYLOAD_BYTES:
        raise ValueError("a zstd-compressed payload is too large")
    return out


def normalize_type(name):
    parts = name.split("/")
    return f"{parts[0]}/msg/{parts[1]}" if len(parts) == 2 and all(parts) else name


def _readable(messages, path):
    """The file's messages; a broken MCAP structure is an IngestError naming the file."""
    try:
        yield from messages
    except (McapError, zstandard.ZstdError) as e:
        raise IngestError(f"{path}: not a readable MCAP file: {type(e).__name__}: {e}") from None


def read_file(task):
    """Reads one MCAP file (reader.rs FileIngest::run): writes its image part, returns
    its episodes, steps and ground-truth rows as column lists, in file order."""
    path, ordinal, source_file, images_out, crop_px, resize_px = task
    episodes, steps, truth = _columns(EPISODES), _columns(STEPS), _columns(GROUND_TRUTH)
    part = ImagePart(images_out)
    decoders, seen = {}, set()
    factory = DecoderFactory()
    next_image, open_ep = 0, None
    index = 0

    def fail(problem):
        raise IngestError(f"{path}: {problem}")

    with open(path, "rb") as f:
        messages = NonSeekingReader(f).iter_messages(log_time_order=False)
        for schema, channel, message in _readable(messages, path):
            index += 1
            kind = KIND_OF_TOPIC.get(channel.topic)
            if kind is None:
                continue  # a topic ingest does not read
            decode = decoders.get(channel.id)
            if decode is None:
                expected = TOPICS[kind][1]
                name = schema.name if schema is not None else ""
                if normalize_type(name) != expected:
                    fail(f"topic {channel.topic} has message type `{name}`, expected `{expected}`")
                if channel.message_encoding != "cdr":
                    fail(f"topic {channel.topic} has message encoding `{channel.message_encoding}`, not CDR")
                decode = decoders[channel.id] = factory.decoder_for(channel.message_encoding, schema)
            seen.add(kind)
            where = f"message {index} on {channel.topic}"
            try:
                msg = decode(payload(message.data))
            except Exception as e:  # noqa: BLE001 - any decoder failure names the message
                fail(f"{where} does not decode as CDR: {e}")
            log_time = min(message.log_time, (1 << 63) - 1)
            if kind == "start":
                if open_ep is not None:
                    fail(f"episode {msg.episode_id} starts before episode {open_ep.id} ended")
                open_ep = Episode(msg, log_time)
                continue
            if open_ep is None:
                fail(f"{where} lies outside any episode (no EpisodeStart before it)")
            try:
                if kind == "end":
                    _append(episodes, open_ep.finish(msg, source_file))
                    for row in open_ep.steps:
                        _append(steps, row)
                    for row in open_ep.truth:
                        _append(truth, row)
                    part.push(open_ep.images)
                    open_ep = None
                elif kind == "action":
                    open_ep.action(msg.primitive)
                elif kind == "symbol":
                    if msg.symbol not in SYMBOLS:
                        raise ValueError(f"`{msg.symbol}` is not a known symbol")
                    open_ep.observe(log_time, symbol=msg.symbol)
                elif kind == "truth":
                    open_ep.truth.append(
                        (open_ep.id, msg.step, *(getattr(msg, k) for k in TRUTH_FIELDS)))
                else:  # an image
                    w, h, data = decode_raw(msg) if kind == "image" else decode_compressed(msg)
                    w, h, data = prepare(w, h, data, crop_px, resize_px)
                    image_id = (ordinal << 32) | next_image
                    next_image += 1
                    step = open_ep.observe(log_time, image_id=image_id)
                    open_ep.images.append((image_id, open_ep.id, step, w, h, "rgb8", data))
            except ValueError as e:
                fail(f"episode {open_ep.id}: {where}: {e}")
    if open_ep is not None:
        fail(f"episode {open_ep.id} has no EpisodeEnd (the file ends inside it)")
    part.close()
    needed = [("start", "episode starts"), ("end", "episode ends"),
              ("action", "action primitives"), ("symbol", "symbolic readings")]
    missing = [f"{what} ({TOPICS[k][0]})" for k, what in needed if k not in seen]
    if not seen & {"image", "compressed_image"}:
        missing.append("camera images")
    if missing:
        fail(f"no messages for: {', '.join(missing)}")
    return episodes, steps, truth


# --- the whole run --------------------------------------------------------------------------

def ingest(run_dir, out_dir, jobs=1, crop_px=None, resize_px=None):
    """Reads RUN_DIR/raw/*.mcap into OUT_DIR's tables; returns the row counts."""
    run_dir, out_dir = Path(run_dir), Path(out_dir)
    files = sorted(p for p in (run_dir / "raw").iterdir() if p.is_file() and p.suffix == ".mcap")
    if not files:
        raise IngestError(f"no MCAP files found in {run_dir / 'raw'}")
    if out_dir.exists():
        shutil.rmtree(out_dir)
    (out_dir / "images").mkdir(parents=True)
    tasks = [(str(f), i, str(f.relative_to(run_dir)),
              str(out_dir / "images" / f"part-{i:04}.parquet"), crop_px, resize_px)
             for i, f in enumerate(files)]
    if jobs <= 1:
        results = map(read_file, tasks)
        pool = None
    else:
        pool = multiprocessing.get_context("fork").Pool(min(jobs, len(tasks)))
        results = pool.imap(read_file, tasks, chunksize=1)  # in file order
    episodes, steps, truth = _columns(EPISODES), _columns(STEPS), _columns(GROUND_TRUTH)
    try:
        for file_episodes, file_steps, file_truth in results:
            for into, part in ((episodes, file_episodes), (steps, file_steps), (truth, file_truth)):
                for name, values in part.items():
                    into[name].extend(values)
    finally:
        if pool is not None:
            pool.close()
            pool.join()
    ids = episodes["episode_id"]
    if len(set(ids)) != len(ids):
        dup = next(i for n, i in enumerate(ids) if i in ids[:n])
        raise IngestError(f"episode {dup} appears twice")
    if not ids:
        raise IngestError("no usable episode in the input")
    write_table(out_dir / "episodes.parquet", EPISODES, episodes)
    write_table(out_dir / "steps.parquet", STEPS, steps)
    if truth["episode_id"]:
        write_table(out_dir / "ground_truth.parquet", GROUND_TRUTH, truth)
    images = sum(v is not None for v in steps["image_id"])
    return {"files": len(files), "episodes": len(ids), "steps": len(steps["step"]),
            "images": images, "ground_truth_rows": len(truth["step"])}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run_dir", help="a run directory: its raw/*.mcap are read")
    ap.add_argument("out_dir", help="where the tables go (replaced): the dataset/ equivalent")
    ap.add_argument("--jobs", "-j", type=int, default=1,
                    help="worker processes, one file per task (default 1: no workers)")
    ap.add_argument("--crop-px", type=int, default=None, help="as ingest.image.crop_px")
    ap.add_argument("--resize-px", type=int, default=None,
                    help="as ingest.image.resize_px; only a size the images already have")
    ap.add_argument("--quiet", "-q", action="store_true", help="print nothing on success")
    args = ap.parse_args()
    try:
        counts = ingest(args.run_dir, args.out_dir, args.jobs, args.crop_px, args.resize_px)
    except IngestError as e:
        shutil.rmtree(args.out_dir, ignore_errors=True)  # no half-written tables left
        print(f"ingest_reference: {e}", file=sys.stderr)
        return 1
    if not args.quiet:
        print(" ".join(f"{k}={v}" for k, v in counts.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
