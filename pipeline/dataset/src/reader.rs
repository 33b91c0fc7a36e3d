//! One MCAP file into dataset rows: its messages (read as they come, see
//! [`crate::messages`]) are checked against the topics' message types, fed to the
//! episode assembler, and the episodes' images go to the file's part of
//! `dataset/images`, so memory stays bounded by one chunk and one episode whatever the
//! file's size.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use unbolt_schemas::{EpisodeRow, GroundTruthRow, StepRow, Topics};

use crate::assemble::{Assembled, Assembler, BadEpisode, Episode, Fatal, Kind, Message};
use crate::image_part::ImagePart;
use crate::images::ImagePrep;
use crate::ingest_stage::IngestConfig;
use crate::messages::{ChannelInfo, McapEvent, McapMessages};
use crate::ros_types::{normalize_type, payload, unsupported_encoding};
use crate::{DatasetError, Skip};

/// Each topic's kind; a topic named twice (which [`crate::IngestConfig`]'s check
/// refuses) keeps the later kind.
fn kinds_by_topic(topics: &Topics) -> HashMap<String, Kind> {
    Kind::ALL
        .into_iter()
        .map(|k| (k.topic(topics).to_owned(), k))
        .collect()
}

/// What one file gave.
#[derive(Debug, Default)]
pub struct FileRows {
    /// Episodes, in file order.
    pub episodes: Vec<EpisodeRow>,
    /// Their steps.
    pub steps: Vec<StepRow>,
    /// Their ground truth, when logged.
    pub truth: Vec<GroundTruthRow>,
    /// Images written to the file's part.
    pub images: u64,
    /// Episodes left out under --skip-bad-episodes.
    pub skipped: Vec<Skip>,
    /// Messages on topics ingest does not read, per topic.
    pub ignored: BTreeMap<String, u64>,
    /// Bytes read.
    pub bytes: u64,
}

/// Reads one file; images go to `images_out` (a Parquet part; none in a dry run), rows
/// are returned.
pub struct FileIngest<'a> {
    path: &'a Path,
    display: String,
    file_ordinal: u32,
    prep: ImagePrep,
    skip_bad: bool,
    topics: Topics,
    kinds: HashMap<String, Kind>,
}

impl<'a> FileIngest<'a> {
    /// Set up for `path`, the `file_ordinal`-th input.
    pub fn new(
        path: &'a Path,
        file_ordinal: u32,
        topics: &Topics,
        prep: ImagePrep,
        skip_bad: bool,
    ) -> Self {
        Self {
            path,
            display: path.display().to_string(),
            file_ordinal,
            prep,
            skip_bad,
            topics: topics.clone(),
            kinds: kinds_by_topic(topics),
        }
    }

    fn file_err(&self, problem: impl Into<String>) -> DatasetError {
        DatasetError::File {
            path: self.path.to_path_buf(),
            problem: problem.into(),
        }
    }

    /// Reads the file.
    pub fn run(&self, images_out: Option<&Path>) -> Result<FileRows, DatasetError> {
        let messages = McapMessages::open(self.path)?;
        let mut rows = FileRows {
            bytes: messages.len_bytes(),
            ..FileRows::default()
        };
        let mut images = ImagePart::create(images_out)?;
        let mut assembler = Assembler::new(
            self.display.clone(),
            self.file_ordinal,
            self.prep,
            self.skip_bad,
        );
        let mut seen: Vec<Kind> = Vec::new();
        let mut messages = messages;
        while let Some(event) = messages.next() {
            let msg = match event? {
                McapEvent::Channel(channel) => {
                    self.check_channel(&channel)?;
                    continue;
                }
                McapEvent::Message(msg) => msg,
            };
            let Some(&kind) = self.kinds.get(&msg.channel.topic) else {
                *rows.ignored.entry(msg.channel.topic.clone()).or_default() += 1;
                continue;
            };
            if !seen.contains(&kind) {
                seen.push(kind);
            }
            // rosbag2's per-message compression: the payload is a zstd frame.
            let data = payload(&msg.data).map_err(|e| {
                self.file_err(format!(
                    "message {} on {}: {e}",
                    msg.index, msg.channel.topic
                ))
            })?;
            let message = Message {
                index: msg.index,
                topic: &msg.channel.topic,
                kind,
                // Saturates: a log time past the year 2262 does not fit.
                log_time_ns: i64::try_from(msg.log_time).unwrap_or(i64::MAX),
                data: &data,
            };
            let fed = match assembler.feed(&message) {
                Ok(fed) => fed,
                Err(fatal) => return Err(self.fatal_or_missing(fatal, seen, &mut messages)),
            };
            match fed {
                None => {}
                Some(Assembled::Episode(episode)) => rows.add(episode, &mut images)?,
                Some(Assembled::Bad(bad)) => self.skip_or_fail(&mut rows, bad)?,
            }
        }
        if let Some(bad) = assembler.finish() {
            self.skip_or_fail(&mut rows, bad)?;
        }
        images.finish()?;
        self.check_seen(&seen)?;
        Ok(rows)
    }

    /// A channel on one of ingest's topics must carry that topic's type, as CDR.
    fn check_channel(&self, channel: &ChannelInfo) -> Result<(), DatasetError> {
        let Some(kind) = self.kinds.get(&channel.topic) else {
            return Ok(());
        };
        let schema = &channel.schema_name;
        let expected = kind.message_type().name;
        // The older spelling `pkg/Type` is the same type as `pkg/msg/Type`.
        if normalize_type(schema) != expected {
            return Err(self.file_err(format!(
                "topic {} has message type `{schema}`, expected `{expected}`",
                channel.topic
            )));
        }
        if let Some(why) = unsupported_encoding("", &channel.message_encoding) {
            return Err(self.file_err(format!("topic {} {why}", channel.topic)));
        }
        Ok(())
    }

    /// Fails naming the topics a file must have and had no message on.
    fn check_seen(&self, seen: &[Kind]) -> Result<(), DatasetError> {
        let missing: Vec<String> = [
            (Kind::Start, "episode starts"),
            (Kind::End, "episode ends"),
            (Kind::Action, "action primitives"),
            (Kind::Symbol, "symbolic readings"),
        ]
        .into_iter()
        .filter(|(k, _)| !seen.contains(k))
        .map(|(k, what)| format!("{what} ({})", self.topic_of(k)))
        .chain(
            (!seen.contains(&Kind::Image) && !seen.contains(&Kind::CompressedImage)).then(|| {
                format!(
                    "camera images ({} or {})",
                    self.topic_of(Kind::Image),
                    self.topic_of(Kind::CompressedImage)
                )
            }),
        )
        .collect();
        if missing.is_empty() {
            return Ok(());
        }
        Err(self.file_err(format!(
            "no messages for: {} (check the [topics] config)",
            missing.join(", ")
        )))
    }

    fn topic_of(&self, kind: Kind) -> &str {
        kind.topic(&self.topics)
    }

    /// A message outside any episode in a file that has no episode starts at all is a
    /// topic missing (a wrong `[topics]` entry, a bag not recorded by unbolt), so the
    /// rest of the file is scanned for the topics it has, and the missing ones are
    /// named; otherwise the fatal error as it is.
    fn fatal_or_missing(
        &self,
        fatal: Fatal,
        mut seen: Vec<Kind>,
        rest: &mut McapMessages,
    ) -> DatasetError {
        if !matches!(fatal, Fatal::OutsideEpisode { .. }) || seen.contains(&Kind::Start) {
            return self.fatal(fatal);
        }
        for event in rest {
            match event {
                Ok(McapEvent::Message(msg)) => {
                    if let Some(&kind) = self.kinds.get(&msg.channel.topic)
                        && !seen.contains(&kind)
                    {
                        seen.push(kind);
                    }
                }
                Ok(McapEvent::Channel(_)) => {}
                Err(e) => return e,
            }
        }
        match self.check_seen(&seen) {
            Err(missing) => missing,
            Ok(()) => self.fatal(fatal),
        }
    }

    fn fatal(&self, fatal: Fatal) -> DatasetError {
        let path = self.path.to_path_buf();
        match fatal {
            Fatal::UndecodableStart {
                index,
                topic,
                source,
            } => DatasetError::Message {
                path,
                index,
                topic,
                source,
            },
            Fatal::OutsideEpisode { index, topic } => {
                DatasetError::OutsideEpisode { path, index, topic }
            }
        }
    }

    fn skip_or_fail(&self, rows: &mut FileRows, bad: BadEpisode) -> Result<(), DatasetError> {
        let BadEpisode { episode, problem } = bad;
        if !self.skip_bad {
            return Err(DatasetError::Episode {
                path: self.path.to_path_buf(),
                episode,
                problem: Box::new(problem),
            });
        }
        let reason = problem.to_string();
        tracing::warn!("skipping episode {episode} of {}: {reason}", self.display);
        rows.skipped.push(Skip {
            file: self.display.clone(),
            episode,
            reason,
        });
        Ok(())
    }
}

impl IngestConfig {
    /// Reads one MCAP file as the `ingest` stage reads each of its inputs (as its first
    /// file, with this config's topics, image preparation and skipping), writing its
    /// images to the Parquet file `images_out` and returning its rows; no run directory
    /// is involved. For tools and the fuzz targets (`fuzz/`) that drive ingest's MCAP,
    /// CDR and image decoding on one file.
    pub fn read_file(&self, path: &Path, images_out: &Path) -> Result<FileRows, DatasetError> {
        FileIngest::new(
            path,
            0,
            &self.topics,
            self.ingest.image,
            self.ingest.skip_bad_episodes,
        )
        .run(Some(images_out))
    }
}

impl FileRows {
    fn add(&mut self, episode: Episode, images: &mut ImagePart) -> Result<(), DatasetError> {
        self.episodes.push(episode.row);
        self.steps.extend(episode.steps);
        self.truth.extend(episode.truth);
        self.images += episode.images.len() as u64;
        images.push(episode.images)
    }
}

/// The MCAP files among `inputs`, bag by bag (see [`crate::bags`]): files as given, a
/// rosbag2 bag directory's splits in its metadata order, other directories' bags sorted.
pub fn mcap_files(inputs: &[PathBuf]) -> Result<Vec<PathBuf>, DatasetError> {
    Ok(crate::bags::bags(inputs)?
        .into_iter()
        .flat_map(|bag| bag.files)
        .collect())
}
