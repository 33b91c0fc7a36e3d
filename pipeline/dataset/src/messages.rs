//! The messages of one MCAP file, in file order, with their channel and schema: records
//! are read as they come (the sans-io reader fed in reads of 64 KiB or what it asks
//! for, chunks decompressed one at a time), so memory stays bounded by one chunk
//! whatever the file's size, and no record over [`MAX_RECORD_BYTES`] is accepted.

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
    schemas: HashMap<u16, String>,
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
        if got < 8 || magic.as_slice() != mcap::MAGIC {
            return Err(file_err(
                path,
                "not an MCAP file (its first bytes are not the MCAP magic)",
            ));
        }
        // The reader checks the magic itself: start again from the beginning.
        let file = File::open(path).map_err(io)?;
        let options = LinearReaderOptions::default().with_record_length_limit(MAX_RECORD_BYTES);
        Ok(Self {
            path: path.to_path_buf(),
            file,
            len_bytes,
            left: len_bytes,
            reader: LinearReader::new_with_options(options),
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
            let (opcode, data) = match self.reader.next_event() {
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
            };
            let record = mcap::parse_record(opcode, data).map_err(|source| DatasetError::Mcap {
                path: self.path.clone(),
                source,
            })?;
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
                Record::Schema { header, .. } => {
                    self.schemas.insert(header.id, header.name);
                }
                Record::Channel(channel) => {
                    let info = Arc::new(ChannelInfo {
                        id: channel.id,
                        schema_name: self
                            .schemas
                            .get(&channel.schema_id)
                            .cloned()
                            .unwrap_or_default(),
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
        }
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
        ] {
            let (_dir, path) = write(name, bytes);
            let err = McapMessages::open(&path).err().expect(name).to_string();
            assert!(err.contains(needle) && err.contains(name), "{err}");
        }
    }
}
