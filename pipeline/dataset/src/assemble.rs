//! Episodes from a file's messages, with no file I/O: a state machine fed the messages
//! of ingest's topics in file order, which yields each episode once it ends — its rows
//! and images — or the problem that makes it unusable. Within an episode each primitive
//! is followed by exactly one observation (an image or a symbolic reading).

use image::RgbImage;
use serde::de::DeserializeOwned;
use unbolt_schemas::{
    ActionPrimitiveMsg, CompressedImageMsg, EpisodeEndMsg, EpisodeRow, EpisodeStartMsg,
    GroundTruthMsg, GroundTruthRow, ImageMsg, ImageRow, MessageType, ObservationKind, ParseError,
    Primitive, SequenceType, StepRow, Symbol, SymbolicReadingMsg, Topics,
};

use crate::images::{ImageError, ImagePrep, crop_and_resize, decode_compressed, decode_raw};

/// The kinds of message ingest understands (each on its own topic).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub(crate) enum Kind {
    Image,
    CompressedImage,
    Action,
    Symbol,
    Start,
    End,
    Truth,
}

impl Kind {
    /// Every kind, in the order of the `[topics]` table.
    pub(crate) const ALL: [Self; 7] = [
        Self::Image,
        Self::CompressedImage,
        Self::Action,
        Self::Symbol,
        Self::Start,
        Self::End,
        Self::Truth,
    ];

    /// Its topic in `topics`.
    pub(crate) fn topic(self, topics: &Topics) -> &str {
        match self {
            Self::Image => &topics.image,
            Self::CompressedImage => &topics.compressed_image,
            Self::Action => &topics.action,
            Self::Symbol => &topics.symbol,
            Self::Start => &topics.episode_start,
            Self::End => &topics.episode_end,
            Self::Truth => &topics.ground_truth,
        }
    }

    /// The ROS 2 message type its topic must carry.
    pub(crate) fn message_type(self) -> MessageType {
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

/// One message of a known kind, its payload still CDR.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Message<'a> {
    /// Its position among the file's messages (1-based, every topic counted).
    pub index: u64,
    /// Its topic.
    pub topic: &'a str,
    /// What it is.
    pub kind: Kind,
    /// Log time (ns).
    pub log_time_ns: i64,
    /// The CDR payload.
    pub data: &'a [u8],
}

/// A finished episode.
#[derive(Debug)]
pub(crate) struct Episode {
    pub row: EpisodeRow,
    pub steps: Vec<StepRow>,
    pub truth: Vec<GroundTruthRow>,
    pub images: Vec<ImageRow>,
}

/// An episode that cannot be used, and why.
#[derive(Debug)]
pub(crate) struct BadEpisode {
    pub episode: String,
    pub problem: EpisodeProblem,
}

/// What feeding a message gave.
#[derive(Debug)]
pub(crate) enum Assembled {
    /// An episode ended and is usable.
    Episode(Episode),
    /// An episode is unusable (skippable with --skip-bad-episodes).
    Bad(BadEpisode),
}

/// What makes an episode unusable. The text is also the reason recorded for a skip.
#[derive(Debug, thiserror::Error)]
pub enum EpisodeProblem {
    /// A payload is not CDR of its topic's type.
    #[error("message {index} on {topic} does not decode as CDR: {source}")]
    Undecodable {
        /// The message (1-based).
        index: u64,
        /// Its topic.
        topic: String,
        /// The decoder's error.
        #[source]
        source: cdr::Error,
    },
    /// An action or symbol name that is not one of the task's.
    #[error("message {index}: {source}")]
    UnknownName {
        /// The message (1-based).
        index: u64,
        /// The name and what was expected.
        #[source]
        source: ParseError,
    },
    /// A camera message is not a usable image.
    #[error("message {index} on {topic}: {source}")]
    Image {
        /// The message (1-based).
        index: u64,
        /// Its topic.
        topic: String,
        /// Why.
        #[source]
        source: ImageError,
    },
    /// An EpisodeEnd names another episode.
    #[error("EpisodeEnd of {end} inside episode {episode}")]
    EndOfAnother {
        /// The episode the EpisodeEnd names.
        end: String,
        /// The open episode.
        episode: String,
    },
    /// A primitive before the initial symbolic reading.
    #[error("{0} comes before the initial symbolic reading")]
    ActionBeforeReading(Primitive),
    /// Two primitives with no observation between them.
    #[error("{primitive} follows {previous} with no observation between them")]
    ActionAfterAction {
        /// The second.
        primitive: Primitive,
        /// The first.
        previous: Primitive,
    },
    /// An observation after the first with no primitive before it.
    #[error("step {step}: {what} with no primitive before it")]
    ObservationWithoutAction {
        /// The step it would be.
        step: u32,
        /// "an image" or "a symbolic reading".
        what: &'static str,
    },
    /// The first observation is an image.
    #[error("the episode begins with an image, not the initial symbolic reading")]
    BeginsWithImage,
    /// The episode ends right after a primitive.
    #[error("the last primitive ({0}) has no observation")]
    LastActionUnobserved(Primitive),
    /// No image at all.
    #[error("the episode has no camera images")]
    NoImages,
    /// No symbolic reading at all (unreachable after the checks before it; kept explicit).
    #[error("the episode has no symbolic reading")]
    NoReading,
    /// The EpisodeEnd's sequence type is not the logged one.
    #[error("EpisodeEnd says sequence {said} but the logged primitives are {logged}")]
    SequenceMismatch {
        /// What the EpisodeEnd says.
        said: String,
        /// What the primitives make.
        logged: String,
    },
    /// The EpisodeStart's requested type is not a sequence of primitive letters.
    #[error("EpisodeStart's requested type: {0}")]
    RequestedType(#[source] ParseError),
    /// A new episode starts while this one is open.
    #[error("episode {next} starts before episode {episode} ended")]
    StartsBeforeEnd {
        /// The new episode.
        next: String,
        /// The open one.
        episode: String,
    },
    /// The file ends inside the episode.
    #[error("episode {0} has no EpisodeEnd (the file ends inside it)")]
    NoEnd(String),
}

/// A message that makes the whole file unusable.
#[derive(Debug)]
pub(crate) enum Fatal {
    /// An EpisodeStart that does not decode.
    UndecodableStart {
        index: u64,
        topic: String,
        source: cdr::Error,
    },
    /// A message of an episode's topics with no episode open.
    OutsideEpisode { index: u64, topic: String },
}

/// Decodes a file's images and numbers them: the file's ordinal in the high 32 bits of
/// an id, the image's in the low.
#[derive(Debug)]
struct Images {
    prep: ImagePrep,
    file_ordinal: u32,
    next: u32,
}

impl Images {
    /// The camera message decoded and prepared, and its id: taken once the image
    /// decodes, whether or not its step turns out valid.
    fn decode(&mut self, msg: &Message<'_>) -> Result<(RgbImage, u64), EpisodeProblem> {
        let decoded = if msg.kind == Kind::Image {
            decode_raw(decode::<ImageMsg>(msg)?)
        } else {
            decode_compressed(&decode::<CompressedImageMsg>(msg)?)
        }
        .and_then(|img| crop_and_resize(img, self.prep))
        .map_err(|source| EpisodeProblem::Image {
            index: msg.index,
            topic: msg.topic.to_owned(),
            source,
        })?;
        let id = (u64::from(self.file_ordinal) << 32) | u64::from(self.next);
        self.next += 1;
        Ok((decoded, id))
    }
}

/// Assembles the episodes of one file.
#[derive(Debug)]
pub(crate) struct Assembler {
    source_file: String,
    skip_bad: bool,
    images: Images,
    open: Option<Open>,
}

impl Assembler {
    /// For the `file_ordinal`-th input, recorded as `source_file`. With `skip_bad`, a
    /// broken episode is read to its end before it is reported (its EpisodeEnd is still
    /// checked); without, its first problem is reported at once.
    pub(crate) fn new(
        source_file: String,
        file_ordinal: u32,
        prep: ImagePrep,
        skip_bad: bool,
    ) -> Self {
        Self {
            source_file,
            skip_bad,
            images: Images {
                prep,
                file_ordinal,
                next: 0,
            },
            open: None,
        }
    }

    /// Feeds the next message; returns the episode it finished or found unusable.
    pub(crate) fn feed(&mut self, msg: &Message<'_>) -> Result<Option<Assembled>, Fatal> {
        let outside = || Fatal::OutsideEpisode {
            index: msg.index,
            topic: msg.topic.to_owned(),
        };
        match msg.kind {
            Kind::Start => return self.start(msg),
            Kind::End => {
                let ep = self.open.take().ok_or_else(outside)?;
                return Ok(Some(ep.end(msg, &self.source_file)));
            }
            _ => {}
        }
        let ep = self.open.as_mut().ok_or_else(outside)?;
        if ep.broken.is_some() {
            return Ok(None);
        }
        match ep.add(msg, &mut self.images) {
            Ok(()) => Ok(None),
            Err(problem) if self.skip_bad => {
                ep.broken = Some(problem);
                Ok(None)
            }
            Err(problem) => {
                let episode = ep.start.episode_id.clone();
                self.open = None;
                Ok(Some(Assembled::Bad(BadEpisode { episode, problem })))
            }
        }
    }

    /// At the end of the file: the episode left open, if any.
    pub(crate) fn finish(self) -> Option<BadEpisode> {
        self.open.map(|ep| BadEpisode {
            problem: EpisodeProblem::NoEnd(ep.start.episode_id.clone()),
            episode: ep.start.episode_id,
        })
    }

    fn start(&mut self, msg: &Message<'_>) -> Result<Option<Assembled>, Fatal> {
        let start: EpisodeStartMsg =
            decode_cdr(msg.data, MessageType::EPISODE_START).map_err(|source| {
                Fatal::UndecodableStart {
                    index: msg.index,
                    topic: msg.topic.to_owned(),
                    source,
                }
            })?;
        let next = start.episode_id.clone();
        let previous = self.open.replace(Open::new(start, msg.log_time_ns));
        Ok(previous.map(|prev| {
            Assembled::Bad(BadEpisode {
                problem: EpisodeProblem::StartsBeforeEnd {
                    next,
                    episode: prev.start.episode_id.clone(),
                },
                episode: prev.start.episode_id,
            })
        }))
    }
}

/// An episode being read.
#[derive(Debug)]
struct Open {
    start: EpisodeStartMsg,
    start_time_ns: i64,
    steps: Vec<StepRow>,
    /// The primitives of `steps`, in order.
    actions: Vec<Primitive>,
    truth: Vec<GroundTruthRow>,
    images: Vec<ImageRow>,
    pending_action: Option<Primitive>,
    /// Set under --skip-bad-episodes when a problem was found: the rest is ignored.
    broken: Option<EpisodeProblem>,
}

impl Open {
    fn new(start: EpisodeStartMsg, start_time_ns: i64) -> Self {
        Self {
            start,
            start_time_ns,
            steps: Vec::new(),
            actions: Vec::new(),
            truth: Vec::new(),
            images: Vec::new(),
            pending_action: None,
            broken: None,
        }
    }

    fn id(&self) -> String {
        self.start.episode_id.clone()
    }

    /// Adds a message other than the start and end.
    fn add(&mut self, msg: &Message<'_>, images: &mut Images) -> Result<(), EpisodeProblem> {
        match msg.kind {
            Kind::Start | Kind::End => Ok(()),
            Kind::Action => {
                let action: ActionPrimitiveMsg = decode(msg)?;
                self.add_action(parse_name(msg, &action.primitive)?)
            }
            Kind::Symbol => {
                let reading: SymbolicReadingMsg = decode(msg)?;
                let symbol: Symbol = parse_name(msg, &reading.symbol)?;
                self.push_step(msg.log_time_ns, Some(symbol), None)
                    .map(|_| ())
            }
            Kind::Image | Kind::CompressedImage => {
                let (image, image_id) = images.decode(msg)?;
                self.add_image(msg.log_time_ns, image, image_id)
            }
            Kind::Truth => {
                let t: GroundTruthMsg = decode(msg)?;
                self.truth.push(GroundTruthRow {
                    episode_id: self.id(),
                    step: t.step,
                    bolt_offset_x_mm: t.bolt_offset_x_mm,
                    bolt_offset_y_mm: t.bolt_offset_y_mm,
                    misalignment_mm: t.misalignment_mm,
                    aligned: t.aligned,
                    blocked: t.blocked,
                    socket_fitted: t.socket_fitted,
                    bolt_removed: t.bolt_removed,
                    obstacle_present: t.obstacle_present,
                });
                Ok(())
            }
        }
    }

    fn add_action(&mut self, primitive: Primitive) -> Result<(), EpisodeProblem> {
        if self.steps.is_empty() {
            return Err(EpisodeProblem::ActionBeforeReading(primitive));
        }
        if let Some(previous) = self.pending_action {
            return Err(EpisodeProblem::ActionAfterAction {
                primitive,
                previous,
            });
        }
        self.pending_action = Some(primitive);
        Ok(())
    }

    fn add_image(
        &mut self,
        log_time_ns: i64,
        image: RgbImage,
        image_id: u64,
    ) -> Result<(), EpisodeProblem> {
        let step = self.push_step(log_time_ns, None, Some(image_id))?;
        self.images.push(ImageRow {
            image_id,
            episode_id: self.id(),
            step,
            width: image.width(),
            height: image.height(),
            encoding: "rgb8".into(),
            data: image.into_raw(),
        });
        Ok(())
    }

    /// Adds the observation of the pending action (or the initial reading) as a step.
    fn push_step(
        &mut self,
        log_time_ns: i64,
        symbol: Option<Symbol>,
        image_id: Option<u64>,
    ) -> Result<u32, EpisodeProblem> {
        let step = self.steps.len() as u32;
        let action = self.pending_action.take();
        if step > 0 && action.is_none() {
            let what = if symbol.is_some() {
                "a symbolic reading"
            } else {
                "an image"
            };
            return Err(EpisodeProblem::ObservationWithoutAction { step, what });
        }
        if step == 0 && image_id.is_some() {
            return Err(EpisodeProblem::BeginsWithImage);
        }
        self.actions.extend(action);
        self.steps.push(StepRow {
            episode_id: self.id(),
            step,
            action,
            observation: if image_id.is_some() {
                ObservationKind::Image
            } else {
                ObservationKind::Symbol
            },
            symbol,
            image_id,
            log_time_ns,
        });
        Ok(step)
    }

    /// Closes the episode at its EpisodeEnd.
    fn end(self, msg: &Message<'_>, source_file: &str) -> Assembled {
        let episode = self.id();
        let result = decode::<EpisodeEndMsg>(msg).and_then(|end| {
            if end.episode_id != episode {
                return Err(EpisodeProblem::EndOfAnother {
                    end: end.episode_id,
                    episode: episode.clone(),
                });
            }
            Ok(end)
        });
        let result = result.and_then(|end| match self.broken {
            Some(problem) => Err(problem),
            None => self.finish(&end, source_file),
        });
        match result {
            Ok(episode) => Assembled::Episode(episode),
            Err(problem) => Assembled::Bad(BadEpisode { episode, problem }),
        }
    }

    /// The episode's rows, once its EpisodeEnd came and every check passed.
    fn finish(self, end: &EpisodeEndMsg, source_file: &str) -> Result<Episode, EpisodeProblem> {
        if let Some(action) = self.pending_action {
            return Err(EpisodeProblem::LastActionUnobserved(action));
        }
        if self.images.is_empty() {
            return Err(EpisodeProblem::NoImages);
        }
        let sequence_type = SequenceType::new(self.actions);
        if !end.sequence_type.is_empty() && end.sequence_type != sequence_type.to_string() {
            return Err(EpisodeProblem::SequenceMismatch {
                said: end.sequence_type.clone(),
                logged: sequence_type.to_string(),
            });
        }
        let final_symbol = self
            .steps
            .iter()
            .rev()
            .find_map(|s| s.symbol)
            .ok_or(EpisodeProblem::NoReading)?;
        let s = self.start;
        let requested_type = (!s.requested_type.is_empty())
            .then(|| s.requested_type.parse())
            .transpose()
            .map_err(EpisodeProblem::RequestedType)?;
        let row = EpisodeRow {
            episode_id: s.episode_id,
            source_file: source_file.to_owned(),
            scenario: s.scenario,
            seed: Some(s.seed),
            episode_index: Some(s.episode_index),
            sigma_mm: (s.sigma_mm != 0.0).then_some(s.sigma_mm),
            requested_type,
            sequence_type,
            num_steps: self.steps.len() as u32,
            num_images: self.images.len() as u32,
            final_symbol,
            start_time_ns: self.start_time_ns,
        };
        Ok(Episode {
            row,
            steps: self.steps,
            truth: self.truth,
            images: self.images,
        })
    }
}

fn decode<T: DeserializeOwned>(msg: &Message<'_>) -> Result<T, EpisodeProblem> {
    decode_cdr(msg.data, msg.kind.message_type()).map_err(|source| EpisodeProblem::Undecodable {
        index: msg.index,
        topic: msg.topic.to_owned(),
        source,
    })
}

fn parse_name<T: std::str::FromStr<Err = ParseError>>(
    msg: &Message<'_>,
    name: &str,
) -> Result<T, EpisodeProblem> {
    name.parse().map_err(|source| EpisodeProblem::UnknownName {
        index: msg.index,
        source,
    })
}

/// CDR decoding of a message of type `ty`, bounded by the message's own size: its
/// lengths are first checked against the payload with the type's definition (the `cdr`
/// crate allocates a string's or sequence's stated length before it checks its limit:
/// 2 GiB for a 19-byte message, found by fuzzing), so a corrupt length field is an
/// error, not an allocation of that length.
pub(crate) fn decode_cdr<T: DeserializeOwned>(
    data: &[u8],
    ty: MessageType,
) -> Result<T, cdr::Error> {
    if let Some(layout) = layouts().get(ty.name) {
        layout.check_lengths(data).map_err(cdr::Error::Message)?;
    }
    cdr::deserialize_from(data, cdr::Bounded(data.len() as u64))
}

/// The definitions of every message type ingest decodes, parsed once.
fn layouts() -> &'static std::collections::HashMap<&'static str, crate::ros_field::FieldReader> {
    static LAYOUTS: std::sync::OnceLock<
        std::collections::HashMap<&'static str, crate::ros_field::FieldReader>,
    > = std::sync::OnceLock::new();
    LAYOUTS.get_or_init(|| {
        Kind::ALL
            .into_iter()
            .map(Kind::message_type)
            .filter_map(|ty| {
                let text = unbolt_schemas::schema_text(ty).ok()?;
                let layout = crate::ros_field::FieldReader::definition(ty.name, &text).ok()?;
                Some((ty.name, layout))
            })
            .collect()
    })
}

#[cfg(test)]
mod layout_tests {
    use super::*;

    #[test]
    fn every_message_type_ingest_decodes_has_its_length_check() {
        for kind in Kind::ALL {
            assert!(
                layouts().contains_key(kind.message_type().name),
                "{}",
                kind.message_type().name
            );
        }
    }
}
