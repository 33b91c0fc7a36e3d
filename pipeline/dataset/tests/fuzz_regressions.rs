//! Inputs the fuzz targets (`fuzz/`, see its README) found, minimised, each run through
//! the same public entry point the targets drive ([`IngestConfig::read_file`], the path
//! `unbolt ingest` takes for one file): each must give a clean error naming the file,
//! not a panic, a crash or a huge allocation.

#![allow(clippy::expect_used)]

use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::Duration;

use unbolt_dataset::{DatasetError, IngestConfig, IngestParams};

/// Writes `bytes` as `name` in a fresh directory; returns it and the images' part path.
fn write(name: &str, bytes: &[u8]) -> (tempfile::TempDir, PathBuf, PathBuf) {
    let dir = tempfile::tempdir().expect("a temporary directory");
    let path = dir.path().join(name);
    std::fs::write(&path, bytes).expect("writing the input");
    let images = dir.path().join("images.parquet");
    (dir, path, images)
}

/// The configs the fuzz targets run every input under: the defaults, and
/// `--skip-bad-episodes` (which reads the file to its end).
fn configs() -> [IngestConfig; 2] {
    [
        IngestConfig::default(),
        IngestConfig {
            ingest: IngestParams {
                skip_bad_episodes: true,
                ..IngestParams::default()
            },
            ..IngestConfig::default()
        },
    ]
}

/// The process's peak resident memory so far, in KiB (Linux; `None` elsewhere).
fn peak_rss_kib() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

fn assert_names(err: &DatasetError, path: &Path) {
    let text = err.to_string();
    assert!(
        text.contains(&path.display().to_string()),
        "the error names the file: {text}"
    );
}

/// ingest_mcap, run 1 (OOM after 2,933 executions): a chunk whose compression name
/// claims 0xfbfbfbfb bytes inside a 40-byte chunk record. The MCAP reader asks for the
/// whole header before it checks it against the record's length, and ingest handed it a
/// 4.2 GB zeroed buffer (4.3 GB resident, 7.6 s for a 6.5 KB file). Reads are now capped
/// at what the file has left, and ingest reads chunk headers itself, checking each length
/// against the record before allocating.
#[test]
fn regression_chunk_compression_length_past_the_file_is_an_error_not_a_4gb_read() {
    let mut bytes = mcap::MAGIC.to_vec();
    // A Header record: empty profile and library.
    bytes.push(0x01);
    bytes.extend_from_slice(&8u64.to_le_bytes());
    bytes.extend_from_slice(&[0; 8]);
    // A Chunk record of 40 bytes: start and end time, uncompressed size and CRC, then a
    // compression-name length far past the record and the file.
    bytes.push(0x06);
    bytes.extend_from_slice(&40u64.to_le_bytes());
    bytes.extend_from_slice(&[0; 28]);
    bytes.extend_from_slice(&0xfbfb_fbfb_u32.to_le_bytes());
    bytes.extend_from_slice(&[0; 8]);
    let (_dir, path, images) = write("chunk-compression-length.mcap", &bytes);
    for config in configs() {
        let before = peak_rss_kib();
        let err = config
            .read_file(&path, &images)
            .expect_err("a chunk past the file's end is an error");
        assert!(
            matches!(&err, DatasetError::File { path: p, problem }
                if *p == path && problem.contains("shorter than its fields say")),
            "{err:?}"
        );
        assert_names(&err, &path);
        if let (Some(before), Some(after)) = (before, peak_rss_kib()) {
            assert!(
                after.saturating_sub(before) < 256 * 1024,
                "reading a {}-byte file raised the peak resident memory by {} KiB",
                bytes.len(),
                after - before
            );
        }
    }
}

/// Runs `read_file` on another thread and fails if it takes longer than `limit`.
fn read_within(
    config: IngestConfig,
    path: &Path,
    images: &Path,
    limit: Duration,
) -> Result<(), DatasetError> {
    let (tx, rx) = mpsc::channel();
    let (path, images) = (path.to_path_buf(), images.to_path_buf());
    std::thread::spawn(move || {
        let _ = tx.send(config.read_file(&path, &images).map(|_| ()));
    });
    rx.recv_timeout(limit)
        .unwrap_or_else(|_| panic!("read_file did not return within {limit:?}"))
}

/// A zstd-chunked file of one message, with the first chunk's uncompressed size (its
/// header's third field) replaced by `uncompressed_size`.
fn zstd_chunk_claiming(uncompressed_size: u64) -> Vec<u8> {
    let mut w = mcap::WriteOptions::new()
        .profile("ros2")
        .compression(Some(mcap::Compression::Zstd))
        .create(Cursor::new(Vec::new()))
        .expect("a writer");
    let schema = w
        .add_schema("pkg/msg/A", "ros2msg", b"int32 a")
        .expect("a schema");
    let channel = w
        .add_channel(schema, "/a", "cdr", &BTreeMap::new())
        .expect("a channel");
    let header = mcap::records::MessageHeader {
        channel_id: channel,
        sequence: 0,
        log_time: 1,
        publish_time: 1,
    };
    w.write_to_known_channel(&header, &[0, 1, 0, 0, 7, 0, 0, 0])
        .expect("a message");
    w.finish().expect("finishing");
    let mut bytes = w.into_inner().into_inner();
    // The header record follows the magic; the chunk follows the header record.
    let header_len = u64::from_le_bytes(bytes[9..17].try_into().expect("8 bytes"));
    let chunk = 8 + 9 + header_len as usize;
    assert_eq!(bytes[chunk], mcap::records::op::CHUNK, "a chunk");
    let size_at = chunk + 9 + 16;
    bytes[size_at..size_at + 8].copy_from_slice(&uncompressed_size.to_le_bytes());
    bytes
}

/// ingest_mcap, run 2 (timeout after 7,894 executions): a zstd chunk whose header says
/// it holds more bytes than its frame decompresses to. The MCAP reader's streaming
/// decompression then loops forever waiting for the rest (a 12.9 KB file hung ingest
/// for good). Chunks are now decompressed by ingest itself, to exactly the stated size.
#[test]
fn regression_zstd_chunk_smaller_than_its_header_says_is_an_error_not_a_hang() {
    for claimed in [1_000, 667_174] {
        let bytes = zstd_chunk_claiming(claimed);
        let (_dir, path, images) = write("zstd-chunk-short.mcap", &bytes);
        for config in configs() {
            let err = read_within(config, &path, &images, Duration::from_secs(20))
                .expect_err("a chunk shorter than its header says is an error");
            assert_names(&err, &path);
            let text = err.to_string();
            assert!(
                text.contains(&format!("its header gives {claimed}")),
                "{text}"
            );
        }
    }
}

/// ingest_mcap, run 3 (a slow unit: 13 s under the fuzzer, 1.6 s and 1.9 GB resident in
/// a release build, for a 17 KB file): a CDR string whose length field says 2 GiB. The
/// `cdr` crate (0.2.4) allocates and zero-fills a string's or byte array's stated length
/// before it checks the size limit `decode_cdr` gives it, so the bound on the message's
/// own size does not bound the allocation (up to 4 GiB per message, per file read in
/// parallel). `decode_cdr` now first walks the message with its type's definition and
/// checks every length against the payload (`FieldReader::check_lengths`).
#[test]
fn regression_cdr_string_length_past_the_message_is_an_error_not_a_2gb_allocation() {
    let topics = unbolt_schemas::Topics::default();
    let start = unbolt_schemas::MessageType::EPISODE_START;
    let mut w = mcap::WriteOptions::new()
        .profile("ros2")
        .create(Cursor::new(Vec::new()))
        .expect("a writer");
    let schema = w
        .add_schema(start.name, "ros2msg", start.definition.as_bytes())
        .expect("a schema");
    let channel = w
        .add_channel(schema, &topics.episode_start, "cdr", &BTreeMap::new())
        .expect("a channel");
    // Little-endian CDR: the encapsulation header, the stamp (sec, nanosec), then the
    // episode id's length (2 GiB) and three bytes of it.
    let mut payload = vec![0, 1, 0, 0];
    payload.extend_from_slice(&[0; 8]);
    payload.extend_from_slice(&0x7fff_ffff_u32.to_le_bytes());
    payload.extend_from_slice(b"abc");
    let header = mcap::records::MessageHeader {
        channel_id: channel,
        sequence: 0,
        log_time: 1,
        publish_time: 1,
    };
    w.write_to_known_channel(&header, &payload)
        .expect("a message");
    w.finish().expect("finishing");
    let bytes = w.into_inner().into_inner();
    let (_dir, path, images) = write("cdr-string-length.mcap", &bytes);
    let before = peak_rss_kib();
    let err = IngestConfig::default()
        .read_file(&path, &images)
        .expect_err("a string past the message's end is an error");
    assert_names(&err, &path);
    if let (Some(before), Some(after)) = (before, peak_rss_kib()) {
        assert!(
            after.saturating_sub(before) < 256 * 1024,
            "decoding a {}-byte message raised the peak resident memory by {} KiB",
            payload.len(),
            after - before
        );
    }
}
