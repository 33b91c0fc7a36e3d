//! The messages of one MCAP file, in file order, with their channel and schema: records
//! are read as they come (the sans-io reader fed in reads of 64 KiB or what it asks
//! for, chunks decompressed one at a time), so memory stays bounded by one chunk
//! whatever the file's size, and no record over [`MAX_RECORD_BYTES`] is accepted.
//! Chunks are decompressed here rather than by the reader, whose streaming
//! decompression spins forever on a zstd chunk that holds less than its header says.

use std::collections::HashMap;
use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use mcap::records::Record;
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};

use crate::DatasetError;

/// The largest MCAP record ingest accepts (a chunk of a 4K camera stream fits). A
/// corrupt length field must be an error, not an allocation of that length.
pub(crate) const MAX_RECORD_BYTES: usize = 1 << 30;

/// The smallest read handed to the reader.
const READ_BYTES: usize = 1 << 16;

/// A channel, as its Channel record declares it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct ChannelInfo {
    pub id: u16,
    pub topic: String,
    /// The name of its schema: empty when it has none (schema id 0) or when no Schema
    /// record with its id came before it.
    pub schema_name: String,
    /// Its schema's text (a ros2msg definition), lossily as UTF-8; empty when none.
    pub schema_text: String,
    pub message_encoding: String,
}

/// A message, with the channel it is on.
#[derive(Debug, Clone)]
pub(crate) struct McapMessage {
    /// Its position among the file's messages (1-based).
    pub index: u64,
    pub channel: Arc<ChannelInfo>,
    /// Log time (ns since the epoch, as MCAP stores it).
    pub log_time: u64,
    pub data: Vec<u8>,
}

/// What the file holds, in order: a channel is declared before its messages (and may
/// be declared again, e.g. in the summary section).
#[derive(Debug, Clone)]
pub(crate) enum McapEvent {
    Channel(Arc<ChannelInfo>),
    Message(McapMessage),
}

/// Reads one MCAP file's channels and messages; every error names the file. Ends after
/// the first error.
pub(crate) struct McapMessages {
    path: PathBuf,
    file: File,
    len_bytes: u64,
    /// Bytes of the file not yet handed to the reader.
    left: u64,
    reader: LinearReader,
    /// The records of the chunk being read, decompressed, and how far they were read.
    chunk: Vec<u8>,
    chunk_pos: usize,
    schemas: HashMap<u16, (String, String)>,
    channels: HashMap<u16, Arc<ChannelInfo>>,
    messages: u64,
    done: bool,
    header: Option<(String, String)>,
    chunk_compression: std::collections::BTreeMap<String, u64>,
}

impl McapMessages {
    /// Opens `path`, failing unless it is a non-empty file that starts with the MCAP
    /// magic.
    pub(crate) fn open(path: &Path) -> Result<Self, DatasetError> {
        let io = |e| DatasetError::io(path, e);
        let mut file = File::open(path).map_err(io)?;
        let len_bytes = file.metadata().map_err(io)?.len();
        if len_bytes == 0 {
            return Err(file_err(path, "the file is empty"));
        }
        let mut magic = [0u8; 8];
        let got = file.read(&mut magic).map_err(io)?;
        if magic.starts_with(b"#ROSBAG") {
            return Err(file_err(
                path,
                "is a ROS 1 bag (rosbag format), not MCAP; convert it to ROS 2 MCAP first, e.g. `rosbags-convert --src in.bag --dst out` (pip install rosbags)",
            ));
        }
        if got < 8 || magic.as_slice() != mcap::MAGIC {
            return Err(file_err(
                path,
                "not an MCAP file (its first bytes are not the MCAP magic)",
            ));
        }
        // The reader checks the magic itself: start again from the beginning.
        let file = File::open(path).map_err(io)?;
        // Chunks are decompressed and CRC-checked here (`decompress_chunk`); the reader
        // checks the data and summary sections' CRCs where the writer recorded them.
        let options = LinearReaderOptions::default()
            .with_record_length_limit(MAX_RECORD_BYTES)
            .with_emit_chunks(true)
            .with_validate_data_section_crc(true)
            .with_validate_summary_section_crc(true);
        Ok(Self {
            path: path.to_path_buf(),
            file,
            len_bytes,
            left: len_bytes,
            reader: LinearReader::new_with_options(options),
            chunk: Vec::new(),
            chunk_pos: 0,
            schemas: HashMap::new(),
            channels: HashMap::new(),
            messages: 0,
            done: false,
            header: None,
            chunk_compression: std::collections::BTreeMap::new(),
        })
    }

    /// The file's size.
    pub(crate) fn len_bytes(&self) -> u64 {
        self.len_bytes
    }

    /// The header's profile and library, once the header was read.
    pub(crate) fn header(&self) -> Option<&(String, String)> {
        self.header.as_ref()
    }

    /// Chunks per compression, as far as the summary's chunk indexes were read.
    pub(crate) fn chunk_compression(&self) -> &std::collections::BTreeMap<String, u64> {
        &self.chunk_compression
    }

    /// The next channel or message; `Ok(None)` at the end of the file.
    fn next_event(&mut self) -> Result<Option<McapEvent>, DatasetError> {
        loop {
            let in_chunk = self.chunk_pos < self.chunk.len();
            let (opcode, data) = if in_chunk {
                let (opcode, body) = self.next_chunk_record()?;
                (opcode, &self.chunk[body])
            } else {
                match self.reader.next_event() {
                    None => return Ok(None),
                    Some(Err(source)) => return Err(self.mcap_err(source)),
                    Some(Ok(LinearReadEvent::ReadRequest(n))) => {
                        // Never a buffer larger than what the file has left: a corrupt length
                        // inside a record the reader does not check against the record's own
                        // length (a chunk's compression name) asks for gigabytes, which a
                        // small file cannot hold; the reader then reports the file ending in
                        // the middle of a record.
                        let left = usize::try_from(self.left).unwrap_or(usize::MAX);
                        let buf = self.reader.insert(n.max(READ_BYTES).min(left));
                        let read = self
                            .file
                            .read(buf)
                            .map_err(|e| DatasetError::io(&self.path, e))?;
                        self.left = self.left.saturating_sub(read as u64);
                        self.reader.notify_read(read);
                        continue;
                    }
                    Some(Ok(LinearReadEvent::Record { data, opcode })) => (opcode, data),
                }
            };
            if opcode == mcap::records::op::CHUNK {
                if in_chunk {
                    return Err(file_err(&self.path, "a chunk holds another chunk"));
                }
                let records = decompress_chunk(&self.path, data)?;
                self.chunk = records;
                self.chunk_pos = 0;
                continue;
            }
            // Owned, so that the record outlives the chunk buffer it was read from (a
            // message's payload is copied once either way).
            let record = mcap::parse_record(opcode, data)
                .map_err(|source| DatasetError::Mcap {
                    path: self.path.clone(),
                    source,
                })?
                .into_owned();
            if let Some(event) = self.on_record(record)? {
                return Ok(Some(event));
            }
        }
    }

    /// Keeps what a record says (header, chunk index, schema, channel); a channel or a
    /// message is an event.
    fn on_record(&mut self, record: Record<'static>) -> Result<Option<McapEvent>, DatasetError> {
        match record {
            Record::Header(header) => {
                self.header = Some((header.profile, header.library));
            }
            Record::ChunkIndex(index) => {
                let name = if index.compression.is_empty() {
                    "none".to_owned()
                } else {
                    index.compression
                };
                *self.chunk_compression.entry(name).or_default() += 1;
            }
            Record::Schema { header, data } => {
                let text = String::from_utf8_lossy(&data).into_owned();
                self.schemas.insert(header.id, (header.name, text));
            }
            Record::Channel(channel) => {
                let (schema_name, schema_text) = self
                    .schemas
                    .get(&channel.schema_id)
                    .cloned()
                    .unwrap_or_default();
                let info = Arc::new(ChannelInfo {
                    id: channel.id,
                    schema_name,
                    schema_text,
                    topic: channel.topic,
                    message_encoding: channel.message_encoding,
                });
                self.channels.insert(info.id, Arc::clone(&info));
                return Ok(Some(McapEvent::Channel(info)));
            }
            Record::Message { header, data } => {
                self.messages += 1;
                let index = self.messages;
                let Some(channel) = self.channels.get(&header.channel_id) else {
                    return Err(file_err(
                        &self.path,
                        format!(
                            "message {index} is on unknown channel {}",
                            header.channel_id
                        ),
                    ));
                };
                return Ok(Some(McapEvent::Message(McapMessage {
                    index,
                    channel: Arc::clone(channel),
                    log_time: header.log_time,
                    data: data.into_owned(),
                })));
            }
            _ => {}
        }
        Ok(None)
    }

    /// The next record of the current chunk: its opcode and where its body is.
    fn next_chunk_record(&mut self) -> Result<(u8, std::ops::Range<usize>), DatasetError> {
        let start = self.chunk_pos;
        let rest = &self.chunk[start..];
        let len = match rest.get(1..9) {
            Some(len) => u64::from_le_bytes(len.try_into().unwrap_or_default()),
            None => return Err(self.mcap_err(mcap::McapError::UnexpectedEoc)),
        };
        let end = usize::try_from(len)
            .ok()
            .and_then(|len| (start + 9).checked_add(len))
            .filter(|&end| end <= self.chunk.len());
        let Some(end) = end else {
            return Err(self.mcap_err(mcap::McapError::UnexpectedEoc));
        };
        self.chunk_pos = end;
        Ok((self.chunk[start], start + 9..end))
    }

    fn mcap_err(&self, source: mcap::McapError) -> DatasetError {
        DatasetError::Mcap {
            path: self.path.clone(),
            source,
        }
    }
}

impl Iterator for McapMessages {
    type Item = Result<McapEvent, DatasetError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        let event = self.next_event().transpose();
        self.done = !matches!(event, Some(Ok(_)));
        event
    }
}

/// A chunk record's records: as stored, or decompressed (zstd or lz4, MCAP's two
/// standard compressions) into exactly the size its header gives, which must be at
/// most [`MAX_RECORD_BYTES`], and checked against the chunk's CRC-32 of its records
/// where the writer gave one (0 means none). The header is read here, each length
/// checked against the record before anything is allocated (the MCAP crate's parser
/// reserves a string's stated length first: up to 4 GiB).
fn decompress_chunk(path: &Path, body: &[u8]) -> Result<Vec<u8>, DatasetError> {
    let records = decompress_chunk_records(path, body)?;
    let saved = body
        .get(24..28)
        .map_or(0, |b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]));
    let start_ns = body
        .get(0..8)
        .map_or(0, |b| u64::from_le_bytes(b.try_into().unwrap_or([0; 8])));
    if saved != 0 {
        let calculated = crc32fast::hash(&records);
        if calculated != saved {
            return Err(file_err(
                path,
                format!(
                    "the chunk starting at log time {start_ns} ns is corrupt: its records' CRC-32 is {calculated:#010x}, the chunk says {saved:#010x}"
                ),
            ));
        }
    }
    Ok(records)
}

fn decompress_chunk_records(path: &Path, body: &[u8]) -> Result<Vec<u8>, DatasetError> {
    let short = || file_err(path, "a chunk record is shorter than its fields say");
    let u64_at = |at: usize| -> Option<u64> {
        Some(u64::from_le_bytes(body.get(at..at + 8)?.try_into().ok()?))
    };
    // Start and end time (8 + 8), uncompressed size (8) and CRC (4), then the
    // compression name's length (4) and the name.
    let size = u64_at(16).ok_or_else(short)?;
    let name_len = body
        .get(28..32)
        .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize)
        .ok_or_else(short)?;
    let name_end = 32usize.checked_add(name_len).ok_or_else(short)?;
    let compression = body.get(32..name_end).ok_or_else(short)?;
    let records_len = u64_at(name_end).ok_or_else(short)?;
    let data = usize::try_from(records_len)
        .ok()
        .and_then(|len| body.get(name_end + 8..(name_end + 8).checked_add(len)?))
        .ok_or_else(short)?;
    let lz4 = match compression {
        b"" => return Ok(data.to_vec()),
        b"zstd" => false,
        b"lz4" => true,
        other => {
            return Err(DatasetError::Mcap {
                path: path.to_path_buf(),
                source: mcap::McapError::UnsupportedCompression(
                    String::from_utf8_lossy(other).into_owned(),
                ),
            });
        }
    };
    let Some(capacity) = usize::try_from(size)
        .ok()
        .filter(|&s| s <= MAX_RECORD_BYTES)
    else {
        return Err(DatasetError::Mcap {
            path: path.to_path_buf(),
            source: mcap::McapError::ChunkTooLarge(size),
        });
    };
    let name = if lz4 { "lz4" } else { "zstd" };
    let records = if lz4 {
        decompress_lz4(data, capacity)
    } else {
        zstd::bulk::decompress(data, capacity).map_err(|e| e.to_string())
    }
    .map_err(|e| {
        file_err(
            path,
            format!("a {name} chunk does not decompress to the {size} bytes its header gives: {e}"),
        )
    })?;
    if records.len() as u64 != size {
        return Err(file_err(
            path,
            format!(
                "a {name} chunk decompresses to {} bytes, its header gives {size}",
                records.len()
            ),
        ));
    }
    Ok(records)
}

/// An LZ4 frame, decompressed to at most `capacity` bytes (one more is read, so that a
/// frame longer than its chunk says is caught without decompressing all of it).
fn decompress_lz4(data: &[u8], capacity: usize) -> Result<Vec<u8>, String> {
    use std::io::Read as _;
    let mut out = Vec::with_capacity(capacity);
    lz4_flex::frame::FrameDecoder::new(data)
        .take(capacity as u64 + 1)
        .read_to_end(&mut out)
        .map_err(|e| e.to_string())?;
    Ok(out)
}

fn file_err(path: &Path, problem: impl Into<String>) -> DatasetError {
    DatasetError::File {
        path: path.to_path_buf(),
        problem: problem.into(),
    }
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;
    use std::io::Cursor;

    use super::*;

    /// A chunked file with two channels (one without a schema) and three messages.
    fn small_file() -> Vec<u8> {
        let mut w = mcap::WriteOptions::new()
            .profile("ros2")
            .create(Cursor::new(Vec::new()))
            .unwrap();
        let schema = w.add_schema("pkg/msg/A", "ros2msg", b"int32 a").unwrap();
        let a = w
            .add_channel(schema, "/a", "cdr", &BTreeMap::new())
            .unwrap();
        let b = w.add_channel(0, "/b", "json", &BTreeMap::new()).unwrap();
        for (i, (channel, payload)) in [(a, [1u8]), (b, [2]), (a, [3])].into_iter().enumerate() {
            let t = 10 + i as u64;
            let header = mcap::records::MessageHeader {
                channel_id: channel,
                sequence: i as u32,
                log_time: t,
                publish_time: t,
            };
            w.write_to_known_channel(&header, &payload).unwrap();
        }
        w.finish().unwrap();
        w.into_inner().into_inner()
    }

    fn write(name: &str, bytes: &[u8]) -> (tempfile::TempDir, PathBuf) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(name);
        std::fs::write(&path, bytes).unwrap();
        (dir, path)
    }

    #[test]
    fn messages_come_in_file_order_after_their_channel() {
        let (_dir, path) = write("small.mcap", &small_file());
        let reader = McapMessages::open(&path).unwrap();
        assert_eq!(reader.len_bytes(), std::fs::metadata(&path).unwrap().len());
        let mut declared: Vec<u16> = Vec::new();
        let mut messages = Vec::new();
        for event in reader {
            match event.unwrap() {
                McapEvent::Channel(c) => declared.push(c.id),
                McapEvent::Message(m) => {
                    assert!(
                        declared.contains(&m.channel.id),
                        "message before its channel"
                    );
                    messages.push((m.index, m.channel.topic.clone(), m.log_time, m.data));
                }
            }
        }
        assert_eq!(
            messages,
            vec![
                (1, "/a".to_owned(), 10, vec![1]),
                (2, "/b".to_owned(), 11, vec![2]),
                (3, "/a".to_owned(), 12, vec![3]),
            ]
        );
    }

    #[test]
    fn a_channel_carries_its_schema_name_and_encoding() {
        let (_dir, path) = write("small.mcap", &small_file());
        let channels: BTreeMap<String, (String, String)> = McapMessages::open(&path)
            .unwrap()
            .filter_map(|e| match e.unwrap() {
                McapEvent::Channel(c) => Some((
                    c.topic.clone(),
                    (c.schema_name.clone(), c.message_encoding.clone()),
                )),
                McapEvent::Message(_) => None,
            })
            .collect();
        assert_eq!(channels["/a"], ("pkg/msg/A".to_owned(), "cdr".to_owned()));
        assert_eq!(
            channels["/b"],
            (String::new(), "json".to_owned()),
            "no schema"
        );
    }

    /// A corrupt length field once asked for a 6 EB buffer: the reader must refuse any
    /// record over [`MAX_RECORD_BYTES`] before allocating it, and stop there.
    #[test]
    fn regression_corrupt_record_length_is_an_error_not_an_allocation() {
        let mut bytes = small_file();
        // The header record follows the magic: opcode at 8, its u64 length at 9..17.
        assert_eq!(bytes[8], 0x01, "a header record");
        bytes[9..17].copy_from_slice(&0x5a5a_5a5a_5a5a_5a5a_u64.to_le_bytes());
        let (_dir, path) = write("corrupt.mcap", &bytes);
        let mut reader = McapMessages::open(&path).unwrap();
        match reader.next() {
            Some(Err(DatasetError::Mcap {
                path: p,
                source: mcap::McapError::RecordTooLarge { len, .. },
            })) => {
                assert_eq!(p, path);
                assert_eq!(len, 0x5a5a_5a5a_5a5a_5a5a);
            }
            other => panic!("expected RecordTooLarge, got {other:?}"),
        }
        assert!(reader.next().is_none(), "the reader stops after an error");
    }

    /// A ros2 MCAP file written with `options`, holding one message whose payload is
    /// `PIXELS-PIXELS`, stored as it is (no compression).
    fn one_message_file(options: mcap::WriteOptions) -> Vec<u8> {
        let mut w = options
            .profile("ros2")
            .create(Cursor::new(Vec::new()))
            .unwrap();
        let a = w.add_channel(0, "/a", "cdr", &BTreeMap::new()).unwrap();
        let header = mcap::records::MessageHeader {
            channel_id: a,
            sequence: 0,
            log_time: 7,
            publish_time: 7,
        };
        w.write_to_known_channel(&header, b"PIXELS-PIXELS").unwrap();
        w.finish().unwrap();
        w.into_inner().into_inner()
    }

    #[test]
    fn a_chunk_whose_records_do_not_match_its_crc_is_refused() {
        let good = one_message_file(mcap::WriteOptions::new().compression(None));
        let (_dir, path) = write("good.mcap", &good);
        assert!(McapMessages::open(&path).unwrap().all(|e| e.is_ok()));
        // Eight bytes overwritten inside the chunk's message payload.
        let mut bad = good.clone();
        let at = good
            .windows(6)
            .position(|w| w == b"PIXELS")
            .expect("the payload is stored uncompressed");
        bad[at..at + 8].copy_from_slice(b"XXXXXXXX");
        let (_dir, path) = write("bad.mcap", &bad);
        let err = McapMessages::open(&path)
            .unwrap()
            .find_map(Result::err)
            .expect("the corrupt chunk is an error")
            .to_string();
        assert!(err.contains("bad.mcap"), "{err}");
        assert!(
            err.contains("log time 7 ns is corrupt") && err.contains("CRC-32"),
            "{err}"
        );
    }

    #[test]
    fn a_data_section_whose_bytes_do_not_match_its_crc_is_refused() {
        // No chunks, so only the data section's CRC covers the message.
        let good = one_message_file(
            mcap::WriteOptions::new()
                .use_chunks(false)
                .calculate_data_section_crc(true),
        );
        let (_dir, path) = write("good.mcap", &good);
        assert!(McapMessages::open(&path).unwrap().all(|e| e.is_ok()));
        let mut bad = good.clone();
        let at = good.windows(6).position(|w| w == b"PIXELS").unwrap();
        bad[at..at + 8].copy_from_slice(b"XXXXXXXX");
        let (_dir, path) = write("bad.mcap", &bad);
        let err = McapMessages::open(&path)
            .unwrap()
            .find_map(Result::err)
            .expect("the corrupt data section is an error")
            .to_string();
        assert!(
            err.contains("bad.mcap") && err.to_lowercase().contains("crc"),
            "{err}"
        );
    }

    #[test]
    fn empty_and_foreign_files_are_refused_on_open() {
        for (name, bytes, needle) in [
            ("empty.mcap", &b""[..], "the file is empty"),
            (
                "text.mcap",
                &b"hello world, not mcap"[..],
                "not an MCAP file",
            ),
            ("short.mcap", &b"\x89MC"[..], "not an MCAP file"),
            (
                "old.bag",
                &b"#ROSBAG V2.0\nE\x00\x00\x00"[..],
                "is a ROS 1 bag (rosbag format), not MCAP; convert it",
            ),
        ] {
            let (_dir, path) = write(name, bytes);
            let err = McapMessages::open(&path).err().expect(name).to_string();
            assert!(err.contains(needle) && err.contains(name), "{err}");
        }
    }
}
