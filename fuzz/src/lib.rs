//! What the fuzz targets share: one input run through ingest's public per-file entry
//! point ([`unbolt_dataset::IngestConfig::read_file`], the path `unbolt ingest` takes
//! for each MCAP file), and the structured input of `ingest_messages` (a list of
//! messages on ingest's topics, written as a valid MCAP file so the mutations reach
//! the CDR, episode and image decoding rather than the MCAP framing).

use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::PathBuf;
use std::sync::OnceLock;

use unbolt_dataset::{ImagePrep, IngestConfig, IngestParams};
use unbolt_schemas::{MessageType, Topics};

/// A per-process scratch directory in RAM: `read_file` takes a path, and writes the
/// images' Parquet part.
fn scratch() -> &'static PathBuf {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let base = if std::path::Path::new("/dev/shm").is_dir() {
            PathBuf::from("/dev/shm")
        } else {
            std::env::temp_dir()
        };
        let dir = base.join(format!("unbolt-fuzz-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("creating the scratch directory");
        dir
    })
}

/// The two ways ingest is run on every input: the defaults (stop at the first bad
/// episode, images as logged), and `--skip-bad-episodes` with a crop and resize, which
/// reads the whole file and takes the images through `crop_and_resize`.
fn configs() -> [IngestConfig; 2] {
    [
        IngestConfig::default(),
        IngestConfig {
            ingest: IngestParams {
                image: ImagePrep {
                    crop_px: Some(12),
                    resize_px: Some(20),
                },
                skip_bad_episodes: true,
                ..IngestParams::default()
            },
            topics: Topics::default(),
        },
    ]
}

/// Runs `bytes`, as an MCAP file, through ingest. Panics (a finding) when ingest panics,
/// when an error does not name the file, or when the rows it returns disagree.
pub fn ingest(bytes: &[u8]) {
    let dir = scratch();
    let input = dir.join("input.mcap");
    let images = dir.join("images.parquet");
    std::fs::write(&input, bytes).expect("writing the input");
    for config in configs() {
        match config.read_file(&input, &images) {
            Ok(rows) => {
                let image_steps = rows.steps.iter().filter(|s| s.image_id.is_some()).count();
                assert_eq!(rows.images as usize, image_steps, "images vs image steps");
                let steps: u32 = rows.episodes.iter().map(|e| e.num_steps).sum();
                assert_eq!(steps as usize, rows.steps.len(), "num_steps vs steps");
            }
            Err(e) => {
                let text = e.to_string();
                let names = |p: &PathBuf| text.contains(&p.display().to_string());
                assert!(
                    names(&input) || names(&images),
                    "an ingest error that names no file: {text}"
                );
            }
        }
    }
    let _ = std::fs::remove_file(&images);
}

/// The topics a structured input's messages go to: ingest's seven (in the order of the
/// `[topics]` table) and one it ignores.
const SLOTS: usize = 8;

fn slot(topics: &Topics, i: usize) -> (&str, MessageType) {
    match i {
        0 => (&topics.image, MessageType::IMAGE),
        1 => (&topics.compressed_image, MessageType::COMPRESSED_IMAGE),
        2 => (&topics.action, MessageType::ACTION_PRIMITIVE),
        3 => (&topics.symbol, MessageType::SYMBOLIC_READING),
        4 => (&topics.episode_start, MessageType::EPISODE_START),
        5 => (&topics.episode_end, MessageType::EPISODE_END),
        6 => (&topics.ground_truth, MessageType::GROUND_TRUTH),
        _ => (
            "/rosout",
            MessageType {
                name: "rcl_interfaces/msg/Log",
                definition: "",
            },
        ),
    }
}

/// The slot of a topic (the ignored slot for any other topic).
pub fn slot_of(topic: &str) -> u8 {
    let topics = Topics::default();
    (0..SLOTS - 1)
        .find(|&i| slot(&topics, i).0 == topic)
        .unwrap_or(SLOTS - 1) as u8
}

/// Encodes messages as a structured input (see [`structured_to_mcap`]).
pub fn encode_structured(flags: u8, messages: &[(u8, Vec<u8>)]) -> Vec<u8> {
    let mut out = vec![flags];
    for (slot, payload) in messages {
        let len = payload.len().min(usize::from(u16::MAX));
        out.push(*slot);
        out.extend_from_slice(&(len as u16).to_le_bytes());
        out.extend_from_slice(&payload[..len]);
    }
    out
}

/// A structured input as an MCAP file. Byte 0: flags (bit 0 zstd chunks, bit 1 no
/// chunks, bit 2 no summary); then messages, each `slot: u8` (mod 8), `len: u16 LE` and
/// `len` bytes of payload (the last one takes what is left). Log times count up by
/// 1 ms. `None` when the writer refuses.
pub fn structured_to_mcap(data: &[u8]) -> Option<Vec<u8>> {
    let (&flags, mut rest) = data.split_first()?;
    let compression = (flags & 1 != 0).then_some(mcap::Compression::Zstd);
    let mut w = mcap::WriteOptions::new()
        .profile("ros2")
        .compression(compression)
        .use_chunks(flags & 2 == 0)
        .chunk_size(Some(4096))
        .emit_summary_records(flags & 4 == 0)
        .create(Cursor::new(Vec::new()))
        .ok()?;
    let topics = Topics::default();
    let mut channels = Vec::with_capacity(SLOTS);
    for i in 0..SLOTS {
        let (topic, ty) = slot(&topics, i);
        let schema = w
            .add_schema(ty.name, "ros2msg", ty.definition.as_bytes())
            .ok()?;
        channels.push(w.add_channel(schema, topic, "cdr", &BTreeMap::new()).ok()?);
    }
    let mut t: u64 = 1_767_225_600_000_000_000;
    let mut sequence = 0u32;
    while let Some((&s, tail)) = rest.split_first() {
        let (len, tail) = match tail {
            [a, b, tail @ ..] => (usize::from(u16::from_le_bytes([*a, *b])), tail),
            _ => (0, &[][..]),
        };
        let (payload, tail) = tail.split_at(len.min(tail.len()));
        rest = tail;
        let header = mcap::records::MessageHeader {
            channel_id: channels[usize::from(s) % SLOTS],
            sequence,
            log_time: t,
            publish_time: t,
        };
        w.write_to_known_channel(&header, payload).ok()?;
        sequence = sequence.wrapping_add(1);
        t += 1_000_000;
    }
    w.finish().ok()?;
    drop(channels);
    Some(w.into_inner().into_inner())
}
