//! Bags that other software recorded: the real files of `../shared/corpus/ros2-bags/`
//! (read in place, never copied into the repository), a bag with a String action topic
//! written by the Python `mcap-ros2-support` writer, and a rosbag2 bag directory with
//! per-message zstd written by the Python `mcap` writer.

use std::path::{Path, PathBuf};

use predicates::prelude::*;

use crate::support::{interop_python, repo_root, unbolt, unbolt_in};

/// The shared corpus, or `None` (with a visible message) when it is not beside the
/// checkout.
fn corpus() -> Option<PathBuf> {
    let dir = repo_root().join("../shared/corpus/ros2-bags");
    if dir.is_dir() {
        Some(dir)
    } else {
        eprintln!("SKIPPED: {} is absent", dir.display());
        None
    }
}

fn corpus_files(dir: &Path) -> Vec<PathBuf> {
    let mut files = Vec::new();
    for sub in ["real", "hybrid"] {
        let mut found: Vec<PathBuf> = std::fs::read_dir(dir.join(sub))
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
            .collect();
        found.sort();
        files.extend(found);
    }
    files
}

fn run_python(python: &str, script: &str, args: &[&Path]) -> String {
    let out = std::process::Command::new(python)
        .arg("-c")
        .arg(script)
        .args(args)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "python failed: {stderr}");
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// `unbolt --run-dir RUN --config CONFIG COMMAND BAG`.
fn run_with(run: &Path, config: &Path, command: &str, bag: &Path) -> assert_cmd::assert::Assert {
    unbolt_in(run)
        .arg("--config")
        .arg(config)
        .arg(command)
        .arg(bag)
        .assert()
}

/// Ingest refuses `bag` with exit 3 and a message holding both `needles`, writing no
/// dataset; inspect, which must agree, says "not ready" with the same message and exits
/// 3 too.
fn assert_refused(run: &Path, config: &Path, bag: &Path, needles: [&str; 2]) {
    let both = || predicate::str::contains(needles[0]).and(predicate::str::contains(needles[1]));
    run_with(run, config, "ingest", bag).code(3).stderr(both());
    assert!(!run.join("dataset").exists(), "nothing written");
    run_with(run, config, "inspect", bag)
        .code(3)
        .stdout(predicate::str::contains("not ready: ingest fails").and(both()))
        .stderr(both());
    assert!(!run.join("dataset").exists(), "inspect wrote nothing");
}

#[test]
fn inspect_agrees_with_ingest_on_every_corpus_file() {
    let Some(dir) = corpus() else { return };
    let files = corpus_files(&dir);
    assert!(files.len() >= 30, "{} corpus files", files.len());
    let mut ingested = Vec::new();
    for file in &files {
        let name = file.file_name().unwrap().to_string_lossy().into_owned();
        let out = unbolt().arg("inspect").arg(file).assert();
        let text = String::from_utf8_lossy(&out.get_output().stdout).into_owned();
        assert!(
            text.contains("ingest (source unbolt)") && text.contains(&name),
            "{name}: {text}"
        );
        let json = unbolt().args(["inspect", "--json"]).arg(file).assert();
        let report: serde_json::Value = serde_json::from_slice(&json.get_output().stdout).unwrap();
        assert!(report["bags"][0]["topics"].is_array(), "{name}");
        let inspect_code = json.get_output().status.code();
        assert_eq!(out.get_output().status.code(), inspect_code, "{name}");

        let run = tempfile::tempdir().unwrap();
        let result = unbolt_in(run.path()).arg("ingest").arg(file).assert();
        let output = result.get_output();
        let stderr = String::from_utf8_lossy(&output.stderr);
        // inspect agrees with ingest: the same exit code, "ready" exactly when ingest
        // reads the file, and otherwise ingest's own message.
        assert_eq!(
            inspect_code,
            output.status.code(),
            "{name}: {stderr}\n{text}"
        );
        let verdict = &report["ingest"];
        if output.status.success() {
            assert_eq!(verdict["status"], "ready", "{name}: {text}");
            assert!(
                stderr.contains(&format!(
                    "wrote {} episodes, {} steps, {} images",
                    verdict["episodes"], verdict["steps"], verdict["images"]
                )),
                "{name}: the counts agree: {stderr}\n{text}"
            );
            ingested.push(name);
            continue;
        }
        assert_eq!(verdict["status"], "fails", "{name}: {text}");
        let error = verdict["error"].as_str().unwrap();
        assert!(
            stderr.contains(error),
            "{name}: inspect's verdict `{error}` is ingest's error: {stderr}"
        );
        assert_eq!(output.status.code(), Some(3), "{name}: {stderr}");
        assert!(
            stderr.contains(&name),
            "{name}: the error names the file: {stderr}"
        );
        assert!(!stderr.contains("panicked"), "{name}: {stderr}");
        assert!(
            !run.path().join("dataset").exists(),
            "{name}: no Parquet left behind"
        );
    }
    // Our episodes carrying third-party camera payloads: the Gazebo frames as CDR, and
    // the same frames still zstd-compressed as rosbag2 recorded them.
    for expected in ["hybrid_gazebo_image.mcap", "hybrid_amber_zstd_payload.mcap"] {
        assert!(
            ingested.iter().any(|n| n == expected),
            "{expected} did not ingest: {ingested:?}"
        );
    }
}

/// Decodes the amber bag with the reference readers (`mcap`, `zstandard`,
/// `mcap-ros2-support`) and compares every frame with the images table, byte for byte.
const COMPARE_AMBER: &str = r#"
import sys, zstandard, pyarrow.parquet as pq
from mcap.reader import make_reader
from mcap_ros2._dynamic import generate_dynamic
bag, images = sys.argv[1], sys.argv[2]
frames = []
with open(bag, "rb") as f:
    for schema, channel, message in make_reader(f).iter_messages(log_time_order=True):
        data = message.data
        if data[:4] == b"\x28\xb5\x2f\xfd":
            data = zstandard.ZstdDecompressor().decompress(data)
        img = generate_dynamic(schema.name, schema.data.decode())[schema.name](data)
        assert img.encoding == "rgb8", img.encoding
        rows = [bytes(img.data[y * img.step : y * img.step + img.width * 3]) for y in range(img.height)]
        frames.append((img.width, img.height, b"".join(rows)))
table = pq.read_table(images).sort_by("image_id").to_pylist()
assert len(table) == len(frames), (len(table), len(frames))
for row, (w, h, pixels) in zip(table, frames):
    assert (row["width"], row["height"]) == (w, h), (row["width"], row["height"], w, h)
    assert row["data"] == pixels, "pixels differ"
print(f"{len(frames)} frames equal")
"#;

#[test]
fn the_real_gazebo_bag_ingests_with_a_labels_table_pixel_for_pixel() {
    let Some(dir) = corpus() else { return };
    let bag = dir.join("real/amber__soccer_goal_12.mcap");
    let work = tempfile::tempdir().unwrap();
    let labels = work.path().join("labels.csv");
    // The bag's two frames are logged at 8297777777 and 8331088888 ns.
    std::fs::write(
        &labels,
        "bag,episode,primitive,start_time_ns,end_time_ns,symbol\n\
         amber__soccer_goal_12,1,approach_bolt,8200000000,8297777777,\n\
         amber__soccer_goal_12,1,Mate,8297777778,8331088888,\n\
         amber__soccer_goal_12,1,Insert,8331088888,8331088888,s1\n",
    )
    .unwrap();
    let config = work.path().join("unbolt.toml");
    std::fs::write(
        &config,
        format!(
            "[ingest.source]\nkind = \"labels\"\nlabels = \"{}\"\n[ingest.source.names]\napproach_bolt = \"Approach\"\n",
            labels.display()
        ),
    )
    .unwrap();
    let run = work.path().join("run");
    run_with(&run, &config, "inspect", &bag).success().stdout(
        predicate::str::contains("first image rgb8 640x480")
            .and(predicate::str::contains("2 zstd payloads"))
            .and(predicate::str::contains(
                "3 rows for bag amber__soccer_goal_12",
            ))
            .and(predicate::str::contains("ready")),
    );
    run_with(&run, &config, "ingest", &bag)
        .success()
        .stderr(predicate::str::contains(
            "wrote 1 episodes, 4 steps, 2 images",
        ));
    let episodes = std::fs::read(run.join("manifests/ingest.json")).unwrap();
    let manifest: serde_json::Value = serde_json::from_slice(&episodes).unwrap();
    assert_eq!(
        manifest["summary"]["sequence_types"],
        serde_json::json!({"AMI": 1})
    );
    assert!(
        manifest["inputs"]
            .as_object()
            .unwrap()
            .keys()
            .any(|k| k.ends_with("labels.csv")),
        "the labels table is an input: {}",
        manifest["inputs"]
    );
    if let Some(python) = interop_python() {
        let out = run_python(&python, COMPARE_AMBER, &[&bag, &run.join("dataset/images")]);
        assert!(out.contains("2 frames equal"), "{out}");
    }

    // The same bag with a labels row outside its time range: named, nothing written.
    std::fs::write(
        &labels,
        "bag,episode,primitive,start_time_ns,end_time_ns\namber__soccer_goal_12,1,Approach,1,9000000000\n",
    )
    .unwrap();
    let other = work.path().join("run2");
    assert_refused(
        &other,
        &config,
        &bag,
        ["labels.csv", "outside the bag's time range"],
    );
}

/// Writes a bag as a cell would record it with `ros2 bag record`: a camera topic
/// (sensor_msgs/msg/Image rgb8, 8×8) and std_msgs/msg/String topics for the primitives
/// and the episode boundaries, two episodes, with the camera messages written after
/// the names in the file so that only their log times place them. With "mixed" the
/// third frame is mono8; with "transport" every frame goes as image_transport's
/// compressed transport publishes it: sensor_msgs/msg/CompressedImage on
/// `/camera/image_raw/compressed`, format "rgb8; png compressed bgr8" (the file holds
/// the image as OpenCV writes a BGR image, an ordinary colour PNG); with "lz4" the
/// chunks are lz4-compressed instead of zstd, with "plain" not compressed.
const WRITE_STRING_BAG: &str = r#"
import struct, sys, zlib
from mcap_ros2.writer import Writer
HEADER = """
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec"""
COMPRESSED = "std_msgs/Header header\nstring format\nuint8[] data" + HEADER
def png(width, height, rgb):
    chunk = lambda kind, data: struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
    rows = b"".join(b"\x00" + rgb[y * width * 3:(y + 1) * width * 3] for y in range(height))
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(rows)) + chunk(b"IEND", b""))
IMAGE = """std_msgs/Header header
uint32 height
uint32 width
string encoding
uint8 is_bigendian
uint32 step
uint8[] data""" + HEADER
S = 1_000_000_000
names = [  # (time, topic, text)
    (1.00, "/cell/start", "go"), (1.10, "/cell/primitive", "approach_bolt"),
    (1.30, "/cell/primitive", "mate"), (1.50, "/cell/primitive", "insert"),
    (1.50, "/cell/primitive", "fitted"), (1.70, "/cell/primitive", "unscrew"),
    (1.70, "/cell/primitive", "bolt_out"), (1.80, "/cell/end", "done"),
    (2.00, "/cell/start", "go"), (2.10, "/cell/primitive", "approach_bolt"),
    (2.30, "/cell/primitive", "push"), (2.50, "/cell/primitive", "insert"),
    (2.50, "/cell/primitive", "fitted"), (2.70, "/cell/primitive", "unscrew"),
    (2.70, "/cell/primitive", "bolt_out"), (2.80, "/cell/end", "done"),
]
frames = [0.95, 1.12, 1.31, 2.05, 2.14, 2.33]
from mcap.writer import CompressionType
with open(sys.argv[1], "wb") as f:
    mode = sys.argv[2] if len(sys.argv) > 2 else ""
    compression = {"lz4": CompressionType.LZ4, "plain": CompressionType.NONE}.get(mode, CompressionType.ZSTD)
    w = Writer(f, compression=compression)
    string = w.register_msgdef("std_msgs/msg/String", "string data")
    image = w.register_msgdef("sensor_msgs/msg/Image", IMAGE)
    compressed = w.register_msgdef("sensor_msgs/msg/CompressedImage", COMPRESSED)
    transport = len(sys.argv) > 2 and sys.argv[2] == "transport"
    for t, topic, text in names:
        w.write_message(topic, string, {"data": text}, log_time=int(t * S), publish_time=int(t * S))
    for i, t in enumerate(frames):
        ns = int(t * S)
        # With "mixed", the third frame is mono8: one topic, two encodings.
        mono = len(sys.argv) > 2 and sys.argv[2] == "mixed" and i == 2
        channels = 1 if mono else 3
        pixels = bytes((i * 40 + k) % 256 for k in range(8 * 8 * channels))
        if transport:
            msg = {"header": {"stamp": {"sec": ns // S, "nanosec": ns % S}, "frame_id": "cam"},
                   "format": "rgb8; png compressed bgr8", "data": png(8, 8, pixels)}
            w.write_message("/camera/image_raw/compressed", compressed, msg, log_time=ns, publish_time=ns)
            continue
        msg = {"header": {"stamp": {"sec": ns // S, "nanosec": ns % S}, "frame_id": "cam"},
               "height": 8, "width": 8, "encoding": "mono8" if mono else "rgb8", "is_bigendian": 0,
               "step": 8 * channels, "data": pixels}
        w.write_message("/camera/image_raw", image, msg, log_time=ns, publish_time=ns)
    w.finish()
"#;

const STRING_SOURCE: &str = "[ingest.source]\nkind = \"string-topic\"\naction_topic = \"/cell/primitive\"\nepisode_start_topic = \"/cell/start\"\nepisode_end_topic = \"/cell/end\"\nimage_tolerance_ms = 100\n[ingest.source.names]\napproach_bolt = \"Approach\"\nunscrew = \"Disassemble\"\nfitted = \"s1\"\nbolt_out = \"s2\"\n";

#[test]
fn a_bag_with_a_string_action_topic_from_the_python_writer_ingests() {
    let Some(python) = interop_python() else {
        eprintln!("SKIPPED: no Python with mcap-ros2-support (set UNBOLT_PYTHON)");
        return;
    };
    let work = tempfile::tempdir().unwrap();
    let bag = work.path().join("cell_run.mcap");
    run_python(&python, WRITE_STRING_BAG, &[&bag]);
    let config = work.path().join("unbolt.toml");
    std::fs::write(&config, STRING_SOURCE).unwrap();
    let run = work.path().join("run");
    run_with(&run, &config, "ingest", &bag)
        .success()
        .stderr(predicate::str::contains(
            "wrote 2 episodes, 10 steps, 4 images",
        ));
    unbolt_in(&run).args(["-q", "relate"]).assert().success();
    unbolt_in(&run).args(["-q", "audit"]).assert().success();
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(run.join("audit/report.json")).unwrap()).unwrap();
    assert_eq!(
        report["sequence_types"],
        serde_json::json!({"AMID": 1, "APID": 1})
    );
    // Each image is the first after its primitive ended: 1.12 s after Approach at 1.10,
    // 1.31 s after Mate at 1.30 (not 0.95, before the episode, nor 2.05).
    let steps = run_python(
        &python,
        "import sys, pyarrow.parquet as pq\nfor r in pq.read_table(sys.argv[1]).to_pylist():\n    print(r['episode_id'], r['step'], r['action'], r['observation'], r['symbol'], r['log_time_ns'])",
        &[&run.join("dataset/steps.parquet")],
    );
    for line in [
        "cell_run/e000 1 Approach image None 1120000000",
        "cell_run/e000 2 Mate image None 1310000000",
        "cell_run/e000 3 Insert symbol s1 1500000000",
        "cell_run/e000 4 Disassemble symbol s2 1700000000",
        "cell_run/e001 2 Push image None 2330000000",
    ] {
        assert!(steps.contains(line), "{line} missing from\n{steps}");
    }

    // The camera switches encoding midway: named, nothing written.
    let mixed = work.path().join("mixed.mcap");
    let flag = Path::new("mixed");
    run_python(&python, WRITE_STRING_BAG, &[&mixed, flag]);
    let third = work.path().join("run3");
    assert_refused(
        &third,
        &config,
        &mixed,
        ["mixed.mcap", "two encodings: rgb8"],
    );

    // The same bag with the camera as image_transport's compressed transport sends it:
    // inspect names the format, and ingest stores the very pixels the raw bag has.
    let transported = work.path().join("transport.mcap");
    run_python(
        &python,
        WRITE_STRING_BAG,
        &[&transported, Path::new("transport")],
    );
    run_with(&work.path().join("run4"), &config, "inspect", &transported)
        .success()
        .stdout(predicate::str::contains("rgb8; png compressed bgr8 8x8"));
    let via_transport = work.path().join("run4");
    run_with(&via_transport, &config, "ingest", &transported)
        .success()
        .stderr(predicate::str::contains(
            "wrote 2 episodes, 10 steps, 4 images",
        ));
    let pixels = |run: &Path| {
        run_python(
            &python,
            "import sys, pyarrow.parquet as pq, pyarrow.dataset as ds\nt = ds.dataset(sys.argv[1]).to_table().to_pylist()\nfor r in sorted(t, key=lambda r: r['image_id']):\n    print(r['width'], r['height'], r['encoding'], bytes(r['data']).hex())",
            &[&run.join("dataset/images")],
        )
    };
    assert_eq!(pixels(&via_transport), pixels(&run));

    // lz4 chunks, MCAP's other standard compression: inspect and ingest read them.
    let lz4 = work.path().join("lz4.mcap");
    run_python(&python, WRITE_STRING_BAG, &[&lz4, Path::new("lz4")]);
    let from_lz4 = work.path().join("run5");
    run_with(&from_lz4, &config, "inspect", &lz4)
        .success()
        .stdout(predicate::str::contains("lz4").and(predicate::str::contains("read error").not()));
    run_with(&from_lz4, &config, "ingest", &lz4)
        .success()
        .stderr(predicate::str::contains(
            "wrote 2 episodes, 10 steps, 4 images",
        ));
    assert_eq!(pixels(&from_lz4), pixels(&run));

    // A name the table does not map: named with its message, nothing written.
    std::fs::write(
        &config,
        STRING_SOURCE.replace("unscrew = \"Disassemble\"\n", ""),
    )
    .unwrap();
    let other = work.path().join("run2");
    assert_refused(
        &other,
        &config,
        &bag,
        ["cell_run.mcap", "`unscrew` names no primitive"],
    );
}

#[test]
fn inspect_is_not_ready_wherever_ingest_would_fail() {
    let Some(python) = interop_python() else {
        eprintln!("SKIPPED: no Python with mcap-ros2-support (set UNBOLT_PYTHON)");
        return;
    };
    let work = tempfile::tempdir().unwrap();
    let bag = work.path().join("cell.mcap");
    run_python(&python, WRITE_STRING_BAG, &[&bag]);
    let config = work.path().join("unbolt.toml");
    let labels_source = |table: &str, csv: &str| {
        let path = work.path().join(table);
        if !csv.is_empty() {
            std::fs::write(&path, csv).unwrap();
        }
        format!(
            "[ingest.source]\nkind = \"labels\"\nlabels = \"{}\"\n",
            path.display()
        )
    };
    let head = "bag,episode,primitive,start_time_ns,end_time_ns\n";
    let cases: Vec<(String, [&str; 2])> = vec![
        (labels_source("nope.csv", ""), ["nope.csv", "missing"]),
        (
            labels_source(
                "nocol.csv",
                "bag,episode,primitive,start_time_ns\ncell,1,Approach,1\n",
            ),
            ["nocol.csv", "no `end_time_ns` column"],
        ),
        (
            labels_source("secs.csv", &format!("{head}cell,1,Approach,1.0,1.1\n")),
            ["secs.csv", "`1.0` is not a time in ns"],
        ),
        (
            labels_source(
                "end.csv",
                &format!(
                    "{head}cell,1,Approach,1000000000,1100000000\ncell,1,Mate,1100000000,9300000000\n"
                ),
            ),
            ["end.csv", "outside the bag's time range"],
        ),
        (
            labels_source(
                "unknown.csv",
                &format!(
                    "{head}cell,1,Approach,1000000000,1100000000\ncell,1,Wiggle,1100000000,1300000000\n"
                ),
            ),
            ["unknown.csv", "`Wiggle` names no primitive"],
        ),
        (
            labels_source("other.csv", &format!("{head}other_bag,1,Approach,1,2\n")),
            ["other.csv", "bag `other_bag` is not among the inputs"],
        ),
        (
            STRING_SOURCE.replace(
                "image_tolerance_ms",
                "action_field = \"name\"\nimage_tolerance_ms",
            ),
            ["cell.mcap", "has no field `name`"],
        ),
        (
            STRING_SOURCE.replace("bolt_out = \"s2\"\n", ""),
            ["cell.mcap", "`bolt_out` names no primitive"],
        ),
        // A topic named wrong is named as the topic without messages, with the ones
        // the bag has, not as episodes without primitives.
        (
            STRING_SOURCE.replace("/cell/primitive", "/cell/primitives"),
            [
                "no messages on /cell/primitives ([ingest.source] action_topic)",
                "/cell/primitive (12)",
            ],
        ),
        (
            STRING_SOURCE.replace("/cell/start", "/cell/begin"),
            [
                "no messages on /cell/begin ([ingest.source] episode_start_topic)",
                "/cell/start (2)",
            ],
        ),
    ];
    for (i, (source, needles)) in cases.iter().enumerate() {
        std::fs::write(&config, source).unwrap();
        assert_refused(
            &work.path().join(format!("run{i}")),
            &config,
            &bag,
            *needles,
        );
    }

    // Eight bytes overwritten inside a frame of an uncompressed chunk: the chunk's CRC
    // no longer matches, and both refuse the file.
    let plain = work.path().join("plain.mcap");
    run_python(&python, WRITE_STRING_BAG, &[&plain, Path::new("plain")]);
    let mut bytes = std::fs::read(&plain).unwrap();
    let frame: Vec<u8> = (0..192u8).collect();
    let at = bytes
        .windows(frame.len())
        .position(|w| w == frame.as_slice())
        .expect("the first frame's pixels are in the file");
    bytes[at + 64..at + 72].copy_from_slice(&[0xff; 8]);
    std::fs::write(&plain, &bytes).unwrap();
    std::fs::write(&config, STRING_SOURCE).unwrap();
    assert_refused(
        &work.path().join("crc"),
        &config,
        &plain,
        ["plain.mcap", "CRC-32"],
    );
}

/// A rosbag2 bag directory of two splits, listed in metadata.yaml, with every payload a
/// zstd frame (`compression_mode: MESSAGE`), written with the Python `mcap` writer and
/// mcap-ros2-support's serializer; the primitives come as the `name` field of a cell's
/// own message type (after a header); the splits' names sort the other way round from
/// their order (messages are placed by log time across the splits either way).
const WRITE_BAG_DIRECTORY: &str = r#"
import sys, os, zstandard
from mcap.writer import Writer
from mcap_ros2._dynamic import serialize_dynamic
IMAGE = "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\nuint8 is_bigendian\nuint32 step\nuint8[] data\n================================================================================\nMSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n================================================================================\nMSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec"
d = sys.argv[1]
os.makedirs(d, exist_ok=True)
DONE = "std_msgs/Header header\nstring name\n================================================================================\nMSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n================================================================================\nMSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec"
enc_d = serialize_dynamic("my_cell/msg/PrimitiveDone", DONE)["my_cell/msg/PrimitiveDone"]
enc_i = serialize_dynamic("sensor_msgs/Image", IMAGE)["sensor_msgs/Image"]
z = zstandard.ZstdCompressor()
S = 1_000_000_000
splits = {"run_b.mcap": [(1.1, "approach_bolt", 1.15), (1.3, "Mate", 1.35)],
          "run_a.mcap": [(1.5, "Insert", 1.55), (1.7, "Disassemble", 1.75)]}
for name, events in splits.items():
    with open(os.path.join(d, name), "wb") as f:
        w = Writer(f); w.start(profile="ros2", library="test rosbag2-like")
        s = w.register_schema("my_cell/msg/PrimitiveDone", "ros2msg", DONE.encode())
        i = w.register_schema("sensor_msgs/Image", "ros2msg", IMAGE.encode())
        cs = w.register_channel("/arm/primitive", "cdr", s)
        ci = w.register_channel("/wrist/image", "cdr", i)
        for t, text, frame in events:
            stamp = {"sec": int(t), "nanosec": int(t * S) % S}
            done = {"header": {"stamp": stamp, "frame_id": "arm"}, "name": text}
            w.add_message(cs, int(t * S), z.compress(enc_d(done)), int(t * S))
            ns = int(frame * S)
            msg = {"header": {"stamp": {"sec": ns // S, "nanosec": ns % S}, "frame_id": "c"}, "height": 4,
                   "width": 4, "encoding": "bgra8", "is_bigendian": 0, "step": 16, "data": bytes(range(64))}
            w.add_message(ci, ns, z.compress(enc_i(msg)), ns)
        w.finish()
with open(os.path.join(d, "metadata.yaml"), "w") as f:
    f.write("rosbag2_bagfile_information:\n  version: 8\n  storage_identifier: mcap\n  relative_file_paths:\n    - run_b.mcap\n    - run_a.mcap\n  compression_format: zstd\n  compression_mode: MESSAGE\n")
"#;

#[test]
fn a_rosbag2_directory_with_per_message_zstd_ingests_across_its_splits() {
    let Some(python) = interop_python() else {
        eprintln!("SKIPPED: no Python with mcap and mcap-ros2-support (set UNBOLT_PYTHON)");
        return;
    };
    let work = tempfile::tempdir().unwrap();
    let bag = work.path().join("cell_bag");
    run_python(&python, WRITE_BAG_DIRECTORY, &[&bag]);
    let config = work.path().join("unbolt.toml");
    std::fs::write(
        &config,
        "[ingest.source]\nkind = \"string-topic\"\naction_topic = \"/arm/primitive\"\naction_field = \"name\"\ncamera_topic = \"/wrist/image\"\n[ingest.source.names]\napproach_bolt = \"Approach\"\n",
    )
    .unwrap();
    let run = work.path().join("run");
    run_with(&run, &config, "inspect", &bag).success().stdout(
        predicate::str::contains("per-message compression: zstd")
            .and(predicate::str::contains("first image bgra8 4x4"))
            .and(predicate::str::contains("episodes: one per bag")),
    );
    run_with(&run, &config, "ingest", &bag)
        .success()
        .stderr(predicate::str::contains(
            "wrote 1 episodes, 5 steps, 4 images",
        ));
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(run.join("manifests/ingest.json")).unwrap()).unwrap();
    assert_eq!(
        manifest["summary"]["sequence_types"],
        serde_json::json!({"AMID": 1})
    );
    // bgra8 → rgb8: the first pixel's bytes 0 1 2 (3 = alpha) become 2 1 0.
    let first = run_python(
        &python,
        "import sys, pyarrow.parquet as pq\nr = pq.read_table(sys.argv[1]).sort_by('image_id').to_pylist()[0]\nprint(list(r['data'][:6]))",
        &[&run.join("dataset/images")],
    );
    assert_eq!(first.trim(), "[2, 1, 0, 6, 5, 4]");
}
