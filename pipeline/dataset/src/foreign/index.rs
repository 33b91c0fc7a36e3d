//! The first pass over a foreign bag: the log time of every camera message (which file,
//! which message), the names on the action topic and the episode boundaries, sorted by
//! log time across channels and split files.

use std::collections::HashMap;
use std::path::Path;

use unbolt_schemas::MessageType;

use super::{ForeignBag, Frame, Index, Mark};
use crate::DatasetError;
use crate::messages::{ChannelInfo, McapEvent, McapMessage, McapMessages};
use crate::ros_field::FieldReader;
use crate::ros_types::{normalize_type, payload, unsupported_encoding};
use crate::source::SourceKind;

/// What one file's channels say: which topics are the camera (and whether compressed),
/// and how to read the action topic's names.
struct FileIndexer<'a, 'b> {
    bag: &'a ForeignBag<'b>,
    file: &'a Path,
    ordinal: usize,
    cameras: &'a [&'a str],
    camera_kind: HashMap<String, bool>,
    action_readers: HashMap<String, FieldReader>,
}

impl ForeignBag<'_> {
    /// The first pass: camera frames, names and boundaries by log time.
    pub(super) fn index(&self) -> Result<Index, DatasetError> {
        let mut index = Index::default();
        let cameras = self.camera_topics();
        for (ordinal, file) in self.bag.files.iter().enumerate() {
            let messages = McapMessages::open(file)?;
            index.bytes += messages.len_bytes();
            let mut indexer = FileIndexer {
                bag: self,
                file,
                ordinal,
                cameras: &cameras,
                camera_kind: HashMap::new(),
                action_readers: HashMap::new(),
            };
            for event in messages {
                match event? {
                    McapEvent::Channel(c) => indexer.channel(&c)?,
                    McapEvent::Message(m) => indexer.message(&m, &mut index)?,
                }
            }
        }
        if index.frames.is_empty() {
            return Err(self.bad(format!(
                "no camera images on {} (see `unbolt inspect` for the bag's topics)",
                cameras.join(" or ")
            )));
        }
        self.check_topics_have_messages(&index)?;
        index.frames.sort_by_key(|f| (f.log_time_ns, f.key));
        index.marks.sort_by_key(|(t, _)| *t);
        Ok(index)
    }

    /// Each topic the string-topic source names has messages in the bag; a topic
    /// without any is a wrong name in the config, said as such with the topics the bag
    /// does have (not as episodes without primitives, which skipping cannot help).
    fn check_topics_have_messages(&self, index: &Index) -> Result<(), DatasetError> {
        let source = self.source;
        if source.kind != SourceKind::StringTopic {
            return Ok(());
        }
        let has = |want: fn(&Mark) -> bool| index.marks.iter().any(|(_, m)| want(m));
        let named = [
            (
                "action_topic",
                &source.action_topic,
                has(|m| matches!(m, Mark::Word { .. })),
            ),
            (
                "episode_start_topic",
                &source.episode_start_topic,
                has(|m| matches!(m, Mark::Start)),
            ),
            (
                "episode_end_topic",
                &source.episode_end_topic,
                has(|m| matches!(m, Mark::End)),
            ),
        ];
        let Some((key, topic, _)) = named
            .iter()
            .find(|(_, topic, present)| !topic.is_empty() && !present)
        else {
            return Ok(());
        };
        let others: Vec<String> = index
            .ignored
            .iter()
            .map(|(t, n)| format!("{t} ({n})"))
            .collect();
        let others = if others.is_empty() {
            "no other topics".to_owned()
        } else {
            format!("messages on {}", others.join(", "))
        };
        // Starts without any end may also be a bag cut off inside its first episode.
        let cut_off = if *key == "episode_end_topic" {
            ", or the bag ends inside its first episode"
        } else {
            ""
        };
        Err(self.bad(format!(
            "no messages on {topic} ([ingest.source] {key}){cut_off}; the bag has {others}"
        )))
    }
}

impl FileIndexer<'_, '_> {
    fn bad(&self, problem: String) -> DatasetError {
        DatasetError::File {
            path: self.file.to_path_buf(),
            problem,
        }
    }

    fn is_action_topic(&self, topic: &str) -> bool {
        let source = self.bag.source;
        source.kind == SourceKind::StringTopic && topic == source.action_topic
    }

    /// A camera channel must carry one image type, an action channel a readable name.
    fn channel(&mut self, c: &ChannelInfo) -> Result<(), DatasetError> {
        let is_camera = self.cameras.contains(&c.topic.as_str());
        if !is_camera && !self.is_action_topic(&c.topic) {
            return Ok(());
        }
        let role = if is_camera { "camera" } else { "action" };
        if let Some(why) = unsupported_encoding("", &c.message_encoding) {
            return Err(self.bad(format!("{role} topic {} {why}", c.topic)));
        }
        let ty = normalize_type(&c.schema_name).into_owned();
        if is_camera {
            let compressed = match ty.as_str() {
                t if t == MessageType::IMAGE.name => false,
                t if t == MessageType::COMPRESSED_IMAGE.name => true,
                other => {
                    return Err(self.bad(format!(
                        "camera topic {} has type `{other}`, expected {} or {}",
                        c.topic,
                        MessageType::IMAGE.name,
                        MessageType::COMPRESSED_IMAGE.name
                    )));
                }
            };
            if self
                .camera_kind
                .insert(c.topic.clone(), compressed)
                .is_some_and(|before| before != compressed)
            {
                return Err(self.bad(format!("camera topic {} carries two image types", c.topic)));
            }
            return Ok(());
        }
        let field = &self.bag.source.action_field;
        let reader = FieldReader::new(&ty, &c.schema_text, field)
            .or_else(|e| {
                // A String needs no definition; other types are read with theirs.
                if ty == "std_msgs/msg/String" && field == "data" {
                    FieldReader::new(&ty, "string data", "data")
                } else {
                    Err(e)
                }
            })
            .map_err(|e| {
                self.bad(format!(
                    "action topic {} ({ty}): field `{field}`: {e}",
                    c.topic
                ))
            })?;
        self.action_readers.insert(c.topic.clone(), reader);
        Ok(())
    }

    /// A message into the index: a camera frame, a name, a boundary, or counted ignored.
    fn message(&self, msg: &McapMessage, index: &mut Index) -> Result<(), DatasetError> {
        let source = self.bag.source;
        let t = i64::try_from(msg.log_time).unwrap_or(i64::MAX);
        index.first_ns = Some(index.first_ns.map_or(t, |x| x.min(t)));
        index.last_ns = Some(index.last_ns.map_or(t, |x| x.max(t)));
        let topic = msg.channel.topic.as_str();
        let is_topic = |name: &str| {
            source.kind == SourceKind::StringTopic && !name.is_empty() && topic == name
        };
        if let Some(&compressed) = self.camera_kind.get(topic) {
            index.frames.push(Frame {
                log_time_ns: t,
                key: (self.ordinal, msg.index),
                compressed,
            });
        } else if self.is_action_topic(topic) {
            let origin = format!("message {} on {topic}", msg.index);
            let reader = self
                .action_readers
                .get(topic)
                .ok_or_else(|| self.bad(format!("{origin} comes before its channel")))?;
            let name = payload(&msg.data)
                .and_then(|data| reader.read(&data))
                .map_err(|e| self.bad(format!("{origin}: field `{}`: {e}", source.action_field)))?;
            let word = source.word(&name).ok_or_else(|| {
                self.bad(format!(
                    "{origin}: `{name}` names no primitive or symbol (map it in [ingest.source.names])"
                ))
            })?;
            index.marks.push((t, Mark::Word { word, origin }));
        } else if is_topic(&source.episode_start_topic) {
            index.marks.push((t, Mark::Start));
        } else if is_topic(&source.episode_end_topic) {
            index.marks.push((t, Mark::End));
        } else {
            *index.ignored.entry(topic.to_owned()).or_default() += 1;
        }
        Ok(())
    }
}
