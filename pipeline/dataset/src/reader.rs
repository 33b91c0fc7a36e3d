//! Streaming one MCAP file into dataset rows: records are read as they come (chunks
//! decompressed one at a time), so memory stays bounded by one chunk and one episode
//! whatever the file's size. Messages are taken in file order; within an episode each
//! primitive is followed by exactly one observation (an image or a symbolic reading).

use std::collections::{BTreeMap, HashMap};
use std::io::Read;
use std::path::{Path, PathBuf};

use mcap::records::Record;
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader};
use serde::de::DeserializeOwned;
use unbolt_schemas::{
    ActionPrimitiveMsg, CompressedImageMsg, EpisodeEndMsg, EpisodeRow, EpisodeStartMsg,
    GroundTruthMsg, GroundTruthRow, ImageMsg, ImageRow, MessageType, Primitive, SequenceType,
    StepRow, Symbol, SymbolicReadingMsg, Topics,
};

use crate::images::{ImagePrep, decode_compressed, decode_raw, prepare};
use crate::{DatasetError, Skip};
use unbolt_schemas::TableWriter;

/// The kinds of message ingest understands, by topic.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Image,
    CompressedImage,
    Action,
    Symbol,
    Start,
    End,
    Truth,
}

impl Kind {
    fn message_type(self) -> MessageType {
        match self {
            Self::Image => MessageType::IMAGE,
            Self::CompressedImage => MessageType::COMPRESSED_IMAGE,
            Self::Action => MessageType::ACTION_PRIMITIVE,
            Self::Symbol => MessageType::SYMBOLIC_READING,
            Self::Start => MessageType::EPISODE_START,
            Self::End => MessageType::EPISODE_END,
            Self::Truth => MessageType::GROUND_TRUTH,
        }
    }
}

fn kinds_by_topic(topics: &Topics) -> HashMap<String, Kind> {
    HashMap::from([
        (topics.image.clone(), Kind::Image),
        (topics.compressed_image.clone(), Kind::CompressedImage),
        (topics.action.clone(), Kind::Action),
        (topics.symbol.clone(), Kind::Symbol),
        (topics.episode_start.clone(), Kind::Start),
        (topics.episode_end.clone(), Kind::End),
        (topics.ground_truth.clone(), Kind::Truth),
    ])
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

/// An episode being read.
struct Open {
    start: EpisodeStartMsg,
    start_time_ns: i64,
    steps: Vec<StepRow>,
    truth: Vec<GroundTruthRow>,
    images: Vec<ImageRow>,
    pending_action: Option<Primitive>,
    /// Set when a problem was found and the episode is being skipped.
    broken: Option<String>,
}

/// Reads one file; images go to `images_out` (a Parquet part), rows are returned.
pub struct FileIngest<'a> {
    path: &'a Path,
    display: String,
    file_ordinal: u32,
    prep: ImagePrep,
    skip_bad: bool,
    kinds: HashMap<String, Kind>,
    image_batch: usize,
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
            kinds: kinds_by_topic(topics),
            image_batch: unbolt_schemas::IMAGE_ROWS_PER_GROUP,
        }
    }

    fn file_err(&self, problem: impl Into<String>) -> DatasetError {
        DatasetError::File {
            path: self.path.to_path_buf(),
            problem: problem.into(),
        }
    }

    /// Reads the file.
    pub fn run(&self, images_out: &Path) -> Result<FileRows, DatasetError> {
        let mut file =
            std::fs::File::open(self.path).map_err(|e| DatasetError::io(self.path, e))?;
        let len = file
            .metadata()
            .map_err(|e| DatasetError::io(self.path, e))?
            .len();
        if len == 0 {
            return Err(self.file_err("the file is empty"));
        }
        let mut magic = [0u8; 8];
        let got = file
            .read(&mut magic)
            .map_err(|e| DatasetError::io(self.path, e))?;
        if got < 8 || &magic != b"\x89MCAP0\r\n" {
            return Err(self.file_err("not an MCAP file (its first bytes are not the MCAP magic)"));
        }
        let mut file =
            std::fs::File::open(self.path).map_err(|e| DatasetError::io(self.path, e))?;

        let mut rows = FileRows {
            bytes: len,
            ..FileRows::default()
        };
        let mut writer = TableWriter::create(
            images_out,
            ImageRow::schema(),
            unbolt_schemas::IMAGE_ROWS_PER_GROUP,
        )?;
        let mut pending_images: Vec<ImageRow> = Vec::new();
        let mut channels: HashMap<u16, (String, Option<Kind>)> = HashMap::new();
        let mut schemas: HashMap<u16, String> = HashMap::new();
        let mut seen_kinds: Vec<Kind> = Vec::new();
        let mut open: Option<Open> = None;
        let mut image_ordinal: u32 = 0;
        let mut message_index: u64 = 0;

        // A corrupt length field must not turn into a huge allocation.
        let options = mcap::sans_io::linear_reader::LinearReaderOptions::default()
            .with_record_length_limit(MAX_RECORD_BYTES);
        let mut reader = LinearReader::new_with_options(options);
        loop {
            let event = match reader.next_event() {
                None => break,
                Some(Ok(e)) => e,
                Some(Err(e)) => {
                    return Err(DatasetError::Mcap {
                        path: self.path.to_path_buf(),
                        source: e,
                    });
                }
            };
            let (opcode, data) = match event {
                LinearReadEvent::ReadRequest(n) => {
                    let buf = reader.insert(n.max(1 << 16));
                    let read = file.read(buf).map_err(|e| DatasetError::io(self.path, e))?;
                    reader.notify_read(read);
                    continue;
                }
                LinearReadEvent::Record { data, opcode } => (opcode, data),
            };
            let record = mcap::parse_record(opcode, data).map_err(|e| DatasetError::Mcap {
                path: self.path.to_path_buf(),
                source: e,
            })?;
            match record {
                Record::Schema { header, .. } => {
                    schemas.insert(header.id, header.name.clone());
                }
                Record::Channel(channel) => {
                    let kind = self.kinds.get(&channel.topic).copied();
                    if let Some(kind) = kind {
                        let schema = schemas.get(&channel.schema_id).cloned().unwrap_or_default();
                        let expected = kind.message_type().name;
                        if schema != expected {
                            return Err(self.file_err(format!(
                                "topic {} has message type `{schema}`, expected `{expected}`",
                                channel.topic
                            )));
                        }
                        if channel.message_encoding != "cdr" {
                            return Err(self.file_err(format!(
                                "topic {} has message encoding `{}`, expected `cdr`",
                                channel.topic, channel.message_encoding
                            )));
                        }
                    }
                    channels.insert(channel.id, (channel.topic.clone(), kind));
                }
                Record::Message { header, data } => {
                    message_index += 1;
                    let Some((topic, kind)) = channels.get(&header.channel_id) else {
                        return Err(self.file_err(format!(
                            "message {message_index} is on unknown channel {}",
                            header.channel_id
                        )));
                    };
                    let Some(kind) = *kind else {
                        *rows.ignored.entry(topic.clone()).or_default() += 1;
                        continue;
                    };
                    if !seen_kinds.contains(&kind) {
                        seen_kinds.push(kind);
                    }
                    let t_ns = i64::try_from(header.log_time).unwrap_or(i64::MAX);
                    let ctx = MsgCtx {
                        index: message_index,
                        topic,
                    };
                    if kind == Kind::Start {
                        let start: EpisodeStartMsg = self.decode(&ctx, &data, None)?;
                        if let Some(prev) = &open {
                            let problem = format!(
                                "episode {} starts before episode {} ended",
                                start.episode_id, prev.start.episode_id
                            );
                            self.skip_or_fail(&mut rows, &prev.start.episode_id, problem)?;
                        }
                        open = Some(Open {
                            start,
                            start_time_ns: t_ns,
                            steps: Vec::new(),
                            truth: Vec::new(),
                            images: Vec::new(),
                            pending_action: None,
                            broken: None,
                        });
                        continue;
                    }
                    let Some(ep) = open.as_mut() else {
                        return Err(self.file_err(format!("message {message_index} on {topic} lies outside any episode (no EpisodeStart before it)")));
                    };
                    if ep.broken.is_some() && kind != Kind::End {
                        continue;
                    }
                    let result = self.handle(kind, &ctx, &data, t_ns, ep, &mut image_ordinal);
                    match result {
                        Ok(Some(end)) => {
                            let ep = open
                                .take()
                                .ok_or_else(|| self.file_err("internal: no open episode"))?;
                            match self.finish_episode(ep, end) {
                                Ok((episode, steps, truth, images)) => {
                                    rows.episodes.push(episode);
                                    rows.steps.extend(steps);
                                    rows.truth.extend(truth);
                                    rows.images += images.len() as u64;
                                    pending_images.extend(images);
                                    if pending_images.len() >= self.image_batch {
                                        let batch = ImageRow::to_batch(&pending_images)
                                            .map_err(|e| DatasetError::table(images_out, e))?;
                                        writer.write(&batch)?;
                                        pending_images.clear();
                                    }
                                }
                                Err((id, problem)) => self.skip_or_fail(&mut rows, &id, problem)?,
                            }
                        }
                        Ok(None) => {}
                        Err(problem) if kind == Kind::End => {
                            let id = open
                                .take()
                                .map(|ep| ep.start.episode_id)
                                .unwrap_or_default();
                            self.skip_or_fail(&mut rows, &id, problem)?;
                        }
                        Err(problem) => {
                            if let (true, Some(ep)) = (self.skip_bad, open.as_mut()) {
                                ep.broken = Some(problem);
                            } else {
                                let episode = open
                                    .as_ref()
                                    .map(|ep| ep.start.episode_id.clone())
                                    .unwrap_or_default();
                                return Err(DatasetError::Episode {
                                    path: self.path.to_path_buf(),
                                    episode,
                                    problem,
                                });
                            }
                        }
                    }
                }
                _ => {}
            }
        }
        if let Some(ep) = open {
            let problem = format!(
                "episode {} has no EpisodeEnd (the file ends inside it)",
                ep.start.episode_id
            );
            self.skip_or_fail(&mut rows, &ep.start.episode_id, problem)?;
        }
        if !pending_images.is_empty() {
            let batch = ImageRow::to_batch(&pending_images)
                .map_err(|e| DatasetError::table(images_out, e))?;
            writer.write(&batch)?;
        }
        writer.finish()?;
        let missing: Vec<String> = [
            (Kind::Start, "episode starts"),
            (Kind::End, "episode ends"),
            (Kind::Action, "action primitives"),
            (Kind::Symbol, "symbolic readings"),
        ]
        .into_iter()
        .filter(|(k, _)| !seen_kinds.contains(k))
        .map(|(k, what)| format!("{what} ({})", self.topic_of(k)))
        .chain(
            (!seen_kinds.contains(&Kind::Image) && !seen_kinds.contains(&Kind::CompressedImage))
                .then(|| {
                    format!(
                        "camera images ({} or {})",
                        self.topic_of(Kind::Image),
                        self.topic_of(Kind::CompressedImage)
                    )
                }),
        )
        .collect();
        if !missing.is_empty() {
            return Err(self.file_err(format!(
                "no messages for: {} (check the [topics] config)",
                missing.join(", ")
            )));
        }
        Ok(rows)
    }

    fn topic_of(&self, kind: Kind) -> String {
        let mut topics: Vec<&String> = self
            .kinds
            .iter()
            .filter(|(_, k)| **k == kind)
            .map(|(t, _)| t)
            .collect();
        topics.sort();
        topics.first().map(|t| (*t).clone()).unwrap_or_default()
    }

    fn skip_or_fail(
        &self,
        rows: &mut FileRows,
        episode: &str,
        problem: String,
    ) -> Result<(), DatasetError> {
        if self.skip_bad {
            tracing::warn!("skipping episode {episode} of {}: {problem}", self.display);
            rows.skipped.push(Skip {
                file: self.display.clone(),
                episode: episode.to_owned(),
                reason: problem,
            });
            Ok(())
        } else {
            Err(DatasetError::Episode {
                path: self.path.to_path_buf(),
                episode: episode.to_owned(),
                problem,
            })
        }
    }

    fn decode<T: DeserializeOwned>(
        &self,
        ctx: &MsgCtx<'_>,
        data: &[u8],
        episode: Option<&str>,
    ) -> Result<T, DatasetError> {
        decode_cdr(data).map_err(|e| DatasetError::Message {
            path: self.path.to_path_buf(),
            episode: episode.map(str::to_owned),
            index: ctx.index,
            problem: format!("message on {} does not decode as CDR: {e}", ctx.topic),
        })
    }

    /// Handles one message of an open episode; `Ok(Some(end))` when it closes it.
    fn handle(
        &self,
        kind: Kind,
        ctx: &MsgCtx<'_>,
        data: &[u8],
        t_ns: i64,
        ep: &mut Open,
        image_ordinal: &mut u32,
    ) -> Result<Option<EpisodeEndMsg>, String> {
        let decode_err = |e: cdr::Error| {
            format!(
                "message {} on {} does not decode as CDR: {e}",
                ctx.index, ctx.topic
            )
        };
        let id = ep.start.episode_id.clone();
        match kind {
            Kind::Start => Ok(None),
            Kind::End => {
                let end: EpisodeEndMsg = decode_cdr(data).map_err(decode_err)?;
                if end.episode_id != id {
                    return Err(format!(
                        "EpisodeEnd of {} inside episode {id}",
                        end.episode_id
                    ));
                }
                if let Some(problem) = ep.broken.take() {
                    return Err(problem);
                }
                Ok(Some(end))
            }
            Kind::Action => {
                let msg: ActionPrimitiveMsg = decode_cdr(data).map_err(decode_err)?;
                let primitive: Primitive = msg
                    .primitive
                    .parse()
                    .map_err(|e| format!("message {}: {e}", ctx.index))?;
                if ep.steps.is_empty() {
                    return Err(format!(
                        "{primitive} comes before the initial symbolic reading"
                    ));
                }
                if let Some(prev) = ep.pending_action {
                    return Err(format!(
                        "{primitive} follows {prev} with no observation between them"
                    ));
                }
                ep.pending_action = Some(primitive);
                Ok(None)
            }
            Kind::Symbol => {
                let msg: SymbolicReadingMsg = decode_cdr(data).map_err(decode_err)?;
                let symbol: Symbol = msg
                    .symbol
                    .parse()
                    .map_err(|e| format!("message {}: {e}", ctx.index))?;
                self.push_step(ep, t_ns, Some(symbol), None)?;
                Ok(None)
            }
            Kind::Image | Kind::CompressedImage => {
                let decoded = if kind == Kind::Image {
                    decode_raw(&decode_cdr::<ImageMsg>(data).map_err(decode_err)?)
                } else {
                    decode_compressed(&decode_cdr::<CompressedImageMsg>(data).map_err(decode_err)?)
                }
                .and_then(|img| prepare(img, self.prep))
                .map_err(|e| format!("message {} on {}: {e}", ctx.index, ctx.topic))?;
                let image_id = (u64::from(self.file_ordinal) << 32) | u64::from(*image_ordinal);
                *image_ordinal += 1;
                let step = self.push_step(ep, t_ns, None, Some(image_id))?;
                ep.images.push(ImageRow {
                    image_id,
                    episode_id: id,
                    step,
                    width: decoded.width(),
                    height: decoded.height(),
                    encoding: "rgb8".into(),
                    data: decoded.into_raw(),
                });
                Ok(None)
            }
            Kind::Truth => {
                let msg: GroundTruthMsg = decode_cdr(data).map_err(decode_err)?;
                ep.truth.push(GroundTruthRow {
                    episode_id: id,
                    step: msg.step,
                    bolt_offset_x_mm: msg.bolt_offset_x_mm,
                    bolt_offset_y_mm: msg.bolt_offset_y_mm,
                    misalignment_mm: msg.misalignment_mm,
                    aligned: msg.aligned,
                    blocked: msg.blocked,
                    socket_fitted: msg.socket_fitted,
                    bolt_removed: msg.bolt_removed,
                    obstacle_present: msg.obstacle_present,
                });
                Ok(None)
            }
        }
    }

    /// Adds the observation of the pending action (or the initial reading) as a step.
    fn push_step(
        &self,
        ep: &mut Open,
        t_ns: i64,
        symbol: Option<Symbol>,
        image_id: Option<u64>,
    ) -> Result<u32, String> {
        let step = ep.steps.len() as u32;
        let action = ep.pending_action.take();
        if step > 0 && action.is_none() {
            let what = if symbol.is_some() {
                "a symbolic reading"
            } else {
                "an image"
            };
            return Err(format!("step {step}: {what} with no primitive before it"));
        }
        if step == 0 && image_id.is_some() {
            return Err(
                "the episode begins with an image, not the initial symbolic reading".into(),
            );
        }
        ep.steps.push(StepRow {
            episode_id: ep.start.episode_id.clone(),
            step,
            action: action.map(|a| a.name().to_owned()),
            observation: if image_id.is_some() {
                StepRow::OBSERVATION_IMAGE
            } else {
                StepRow::OBSERVATION_SYMBOL
            }
            .to_owned(),
            symbol: symbol.map(|s| s.name().to_owned()),
            image_id,
            log_time_ns: t_ns,
        });
        Ok(step)
    }

    #[allow(clippy::type_complexity)]
    fn finish_episode(
        &self,
        ep: Open,
        end: EpisodeEndMsg,
    ) -> Result<(EpisodeRow, Vec<StepRow>, Vec<GroundTruthRow>, Vec<ImageRow>), (String, String)>
    {
        let id = ep.start.episode_id.clone();
        let fail = |p: String| (id.clone(), p);
        if let Some(action) = ep.pending_action {
            return Err(fail(format!(
                "the last primitive ({action}) has no observation"
            )));
        }
        if ep.images.is_empty() {
            return Err(fail("the episode has no camera images".into()));
        }
        let actions: Vec<Primitive> = ep
            .steps
            .iter()
            .filter_map(|s| s.action.as_deref().and_then(|a| a.parse().ok()))
            .collect();
        let sequence_type = SequenceType::new(actions).to_string();
        if !end.sequence_type.is_empty() && end.sequence_type != sequence_type {
            return Err(fail(format!(
                "EpisodeEnd says sequence {} but the logged primitives are {sequence_type}",
                end.sequence_type
            )));
        }
        let final_symbol = ep
            .steps
            .iter()
            .rev()
            .find_map(|s| s.symbol.clone())
            .unwrap_or_else(|| "s0".into());
        let s = &ep.start;
        let episode = EpisodeRow {
            episode_id: id.clone(),
            source_file: self.display.clone(),
            scenario: s.scenario.clone(),
            seed: Some(s.seed),
            episode_index: Some(s.episode_index),
            sigma_mm: (s.sigma_mm != 0.0).then_some(s.sigma_mm),
            requested_type: (!s.requested_type.is_empty()).then(|| s.requested_type.clone()),
            sequence_type,
            num_steps: ep.steps.len() as u32,
            num_images: ep.images.len() as u32,
            final_symbol,
            start_time_ns: ep.start_time_ns,
        };
        Ok((episode, ep.steps, ep.truth, ep.images))
    }
}

/// The largest MCAP record ingest accepts (a chunk of a 4K camera stream fits).
const MAX_RECORD_BYTES: usize = 1 << 30;

/// CDR decoding bounded by the message's own size, so that a corrupt length field is an
/// error, not an allocation of that length.
fn decode_cdr<T: DeserializeOwned>(data: &[u8]) -> Result<T, cdr::Error> {
    cdr::deserialize_from(data, cdr::Bounded(data.len() as u64))
}

struct MsgCtx<'a> {
    index: u64,
    topic: &'a str,
}

/// The MCAP files among `inputs` (files as given, directories' `*.mcap` sorted).
pub fn mcap_files(inputs: &[PathBuf]) -> Result<Vec<PathBuf>, DatasetError> {
    let mut files = Vec::new();
    for input in inputs {
        if input.is_dir() {
            let mut found: Vec<PathBuf> = std::fs::read_dir(input)
                .map_err(|e| DatasetError::io(input, e))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
                .collect();
            found.sort();
            files.extend(found);
        } else if input.exists() {
            files.push(input.clone());
        } else {
            return Err(DatasetError::io(
                input,
                std::io::Error::new(std::io::ErrorKind::NotFound, "no such file or directory"),
            ));
        }
    }
    if files.is_empty() {
        return Err(DatasetError::NoInput {
            searched: inputs.to_vec(),
        });
    }
    Ok(files)
}
