//! Episodes from bags that other ROS 2 software recorded (`[ingest.source]` kinds
//! `string-topic` and `labels`): no `unbolt_msgs`, only a camera topic and either a
//! topic of primitive names or a labels table.
//!
//! A bag is read twice. The first pass indexes it: the log time of every camera message
//! (which topic, which file, which message), the names on the action topic and the
//! episode boundaries, all sorted by log time across channels and split files, not by
//! file order. From that index each episode is planned: step 0 is the initial reading
//! s0 (the task begins with the bolt's coarse position known), then per primitive one
//! observation: the symbol it ended in when the labels or the action topic say so, else
//! the first camera image logged at or after the primitive's end and within
//! `image_tolerance_ms`, before the next primitive ends. The second pass decodes only
//! the planned images (per-message zstd, either type spelling, the prepared size), so
//! memory holds the index and the prepared images of one bag, not its messages.

use std::collections::{BTreeMap, HashMap};

use image::RgbImage;
use unbolt_schemas::{
    CompressedImageMsg, EpisodeRow, ImageMsg, ImageRow, MessageType, ObservationKind, Primitive,
    SequenceType, StepRow, Symbol, Topics,
};

use crate::assemble::decode_cdr;
use crate::bags::Bag;
use crate::image_part::ImagePart;
use crate::images::{ImagePrep, crop_and_resize, decode_compressed, decode_raw_scaled};
use crate::labels::LabelRow;
use crate::messages::{McapEvent, McapMessages};
use crate::reader::FileRows;
use crate::ros_field::FieldReader;
use crate::ros_types::{normalize_type, payload, unsupported_encoding};
use crate::source::{SourceKind, SourceParams, Word};
use crate::{DatasetError, Skip};

/// Where a message is: which split file, which message of it (1-based).
type Key = (usize, u64);

/// A camera message in the index.
#[derive(Debug, Clone, Copy)]
struct Frame {
    log_time_ns: i64,
    key: Key,
    compressed: bool,
}

/// A name on the action topic, or a boundary.
#[derive(Debug, Clone)]
enum Mark {
    Word { word: Word, origin: String },
    Start,
    End,
}

/// The first pass over a bag.
#[derive(Debug, Default)]
struct Index {
    frames: Vec<Frame>,
    marks: Vec<(i64, Mark)>,
    first_ns: Option<i64>,
    last_ns: Option<i64>,
    ignored: BTreeMap<String, u64>,
    bytes: u64,
}

/// One primitive of a planned episode.
#[derive(Debug, Clone)]
struct Ended {
    primitive: Primitive,
    end_ns: i64,
    symbol: Option<Symbol>,
    origin: String,
}

/// An episode before its images are decoded.
#[derive(Debug)]
struct Plan {
    id: String,
    start_ns: i64,
    steps: Vec<StepRow>,
    /// Per image step: (step, camera message).
    frames: Vec<(u32, Frame)>,
}

/// Reads one bag with a foreign source.
pub(crate) struct ForeignBag<'a> {
    pub(crate) bag: &'a Bag,
    pub(crate) ordinal: u32,
    pub(crate) source: &'a SourceParams,
    pub(crate) topics: &'a Topics,
    pub(crate) prep: ImagePrep,
    pub(crate) skip_bad: bool,
    /// The labels table's rows for this bag (kind `labels`).
    pub(crate) labels: Vec<&'a LabelRow>,
}

impl ForeignBag<'_> {
    fn camera_topics(&self) -> Vec<&str> {
        if self.source.camera_topic.is_empty() {
            vec![&self.topics.image, &self.topics.compressed_image]
        } else {
            vec![&self.source.camera_topic]
        }
    }

    fn bad(&self, problem: impl Into<String>) -> DatasetError {
        DatasetError::File {
            path: self.bag.path.clone(),
            problem: problem.into(),
        }
    }

    /// Reads the bag: its episodes' rows, its images into `images_out`.
    pub(crate) fn run(&self, images_out: &std::path::Path) -> Result<FileRows, DatasetError> {
        let index = self.index()?;
        let mut rows = FileRows {
            bytes: index.bytes,
            ignored: index.ignored.clone(),
            ..FileRows::default()
        };
        let mut plans = Vec::new();
        for (episode, prims) in self.episodes(&index)? {
            match self.plan(&index, &episode, &prims) {
                Ok(plan) => plans.push(plan),
                Err(problem) => self.skip_or_fail(&mut rows, &episode, problem)?,
            }
        }
        let mut images = self.decode(&plans)?;
        let mut part = ImagePart::create(images_out)?;
        let mut next_id = 0u32;
        for plan in plans {
            let decoded: Result<Vec<(u32, RgbImage)>, String> = plan
                .frames
                .iter()
                .map(|(step, frame)| {
                    images
                        .remove(&frame.key)
                        .unwrap_or_else(|| Err("the message was not found again".into()))
                        .map(|img| (*step, img))
                })
                .collect();
            match decoded {
                Ok(decoded) => {
                    self.add(&mut rows, &mut part, plan, decoded, &mut next_id)?;
                }
                Err(problem) => self.skip_or_fail(&mut rows, &plan.id, problem)?,
            }
        }
        part.finish()?;
        Ok(rows)
    }

    /// The first pass: camera frames, names and boundaries by log time.
    fn index(&self) -> Result<Index, DatasetError> {
        let mut index = Index::default();
        let cameras = self.camera_topics();
        let source = self.source;
        for (f, file) in self.bag.files.iter().enumerate() {
            let messages = McapMessages::open(file)?;
            index.bytes += messages.len_bytes();
            let mut camera_kind: HashMap<String, bool> = HashMap::new();
            let mut action_readers: HashMap<String, FieldReader> = HashMap::new();
            for event in messages {
                let msg = match event? {
                    McapEvent::Channel(c) => {
                        let file_bad = |problem: String| DatasetError::File {
                            path: file.clone(),
                            problem,
                        };
                        let ty = normalize_type(&c.schema_name).into_owned();
                        if cameras.contains(&c.topic.as_str()) {
                            if let Some(why) = unsupported_encoding("", &c.message_encoding) {
                                return Err(file_bad(format!("camera topic {} {why}", c.topic)));
                            }
                            let compressed = match ty.as_str() {
                                t if t == MessageType::IMAGE.name => false,
                                t if t == MessageType::COMPRESSED_IMAGE.name => true,
                                other => {
                                    return Err(file_bad(format!(
                                        "camera topic {} has type `{other}`, expected {} or {}",
                                        c.topic,
                                        MessageType::IMAGE.name,
                                        MessageType::COMPRESSED_IMAGE.name
                                    )));
                                }
                            };
                            if let Some(&before) = camera_kind.get(&c.topic)
                                && before != compressed
                            {
                                return Err(file_bad(format!(
                                    "camera topic {} carries two image types",
                                    c.topic
                                )));
                            }
                            camera_kind.insert(c.topic.clone(), compressed);
                        } else if source.kind == SourceKind::StringTopic
                            && c.topic == source.action_topic
                        {
                            if let Some(why) = unsupported_encoding("", &c.message_encoding) {
                                return Err(file_bad(format!("action topic {} {why}", c.topic)));
                            }
                            let reader =
                                FieldReader::new(&ty, &c.schema_text, &source.action_field)
                                    .or_else(|e| {
                                        // A String needs no definition; others are read with theirs.
                                        if ty == "std_msgs/msg/String"
                                            && source.action_field == "data"
                                        {
                                            FieldReader::new(&ty, "string data", "data")
                                        } else {
                                            Err(e)
                                        }
                                    })
                                    .map_err(|e| {
                                        file_bad(format!(
                                            "action topic {} ({ty}): field `{}`: {e}",
                                            c.topic, source.action_field
                                        ))
                                    })?;
                            action_readers.insert(c.topic.clone(), reader);
                        }
                        continue;
                    }
                    McapEvent::Message(m) => m,
                };
                let t = i64::try_from(msg.log_time).unwrap_or(i64::MAX);
                index.first_ns = Some(index.first_ns.map_or(t, |x| x.min(t)));
                index.last_ns = Some(index.last_ns.map_or(t, |x| x.max(t)));
                let topic = msg.channel.topic.as_str();
                if let Some(&compressed) = camera_kind.get(topic) {
                    index.frames.push(Frame {
                        log_time_ns: t,
                        key: (f, msg.index),
                        compressed,
                    });
                } else if source.kind == SourceKind::StringTopic && topic == source.action_topic {
                    let origin = format!("message {} on {topic}", msg.index);
                    let data = payload(&msg.data).map_err(|e| DatasetError::File {
                        path: file.clone(),
                        problem: format!("{origin}: {e}"),
                    })?;
                    let reader = action_readers
                        .get(topic)
                        .ok_or_else(|| DatasetError::File {
                            path: file.clone(),
                            problem: format!("{origin} comes before its channel"),
                        })?;
                    let name = reader.read(&data).map_err(|e| DatasetError::File {
                        path: file.clone(),
                        problem: format!("{origin}: field `{}`: {e}", source.action_field),
                    })?;
                    let word = source.word(&name).ok_or_else(|| DatasetError::File {
                        path: file.clone(),
                        problem: format!(
                            "{origin}: `{name}` names no primitive or symbol (map it in [ingest.source.names])"
                        ),
                    })?;
                    index.marks.push((t, Mark::Word { word, origin }));
                } else if source.kind == SourceKind::StringTopic
                    && !source.episode_start_topic.is_empty()
                    && topic == source.episode_start_topic
                {
                    index.marks.push((t, Mark::Start));
                } else if source.kind == SourceKind::StringTopic
                    && !source.episode_end_topic.is_empty()
                    && topic == source.episode_end_topic
                {
                    index.marks.push((t, Mark::End));
                } else {
                    *index.ignored.entry(topic.to_owned()).or_default() += 1;
                }
            }
        }
        if index.frames.is_empty() {
            return Err(self.bad(format!(
                "no camera images on {} (see `unbolt inspect` for the bag's topics)",
                cameras.join(" or ")
            )));
        }
        index.frames.sort_by_key(|f| (f.log_time_ns, f.key));
        index.marks.sort_by_key(|(t, _)| *t);
        Ok(index)
    }

    /// The episodes' primitives, in time order, from the labels or the action topic.
    fn episodes(&self, index: &Index) -> Result<Vec<(String, Vec<Ended>)>, DatasetError> {
        match self.source.kind {
            SourceKind::Labels => self.episodes_from_labels(index),
            _ => self.episodes_from_marks(index),
        }
    }

    fn episodes_from_labels(
        &self,
        index: &Index,
    ) -> Result<Vec<(String, Vec<Ended>)>, DatasetError> {
        let (first, last) = (index.first_ns.unwrap_or(0), index.last_ns.unwrap_or(0));
        let labels_path = std::path::Path::new(&self.source.labels);
        let mut order: Vec<String> = Vec::new();
        let mut by_episode: HashMap<String, Vec<Ended>> = HashMap::new();
        for r in &self.labels {
            let bad = |problem: String| DatasetError::File {
                path: labels_path.to_path_buf(),
                problem: format!("row {} ({} / {}): {problem}", r.row, r.bag, r.episode),
            };
            // The end must lie in the bag (the image that follows it is there); the
            // start may come before its first message.
            if r.end_time_ns < first || r.end_time_ns > last {
                return Err(bad(format!(
                    "its end {} ns is outside the bag's time range {first} … {last} ns",
                    r.end_time_ns
                )));
            }
            let primitive = match self.source.word(&r.primitive) {
                Some(Word::Primitive(p)) => p,
                _ => {
                    return Err(bad(format!(
                        "`{}` names no primitive (map it in [ingest.source.names])",
                        r.primitive
                    )));
                }
            };
            let symbol = match r.symbol.as_deref().map(|s| self.source.word(s)) {
                None => None,
                Some(Some(Word::Symbol(s))) => Some(s),
                Some(_) => {
                    return Err(bad(format!(
                        "symbol `{}` is not one of s0, s1, s2",
                        r.symbol.as_deref().unwrap_or("")
                    )));
                }
            };
            let id = format!("{}/{}", self.bag.name, r.episode);
            if !by_episode.contains_key(&id) {
                order.push(id.clone());
            }
            by_episode.entry(id).or_default().push(Ended {
                primitive,
                end_ns: r.end_time_ns,
                symbol,
                origin: format!("labels row {}", r.row),
            });
        }
        Ok(order
            .into_iter()
            .map(|id| {
                let mut prims = by_episode.remove(&id).unwrap_or_default();
                prims.sort_by_key(|p| p.end_ns);
                (id, prims)
            })
            .collect())
    }

    fn episodes_from_marks(
        &self,
        index: &Index,
    ) -> Result<Vec<(String, Vec<Ended>)>, DatasetError> {
        let per_bag = self.source.episode_start_topic.is_empty();
        let mut episodes: Vec<Vec<Ended>> = Vec::new();
        let mut open: Option<Vec<Ended>> = per_bag.then(Vec::new);
        for (t, mark) in &index.marks {
            match mark {
                Mark::Start => {
                    if let Some(prev) = open.replace(Vec::new()) {
                        episodes.push(prev);
                        tracing::warn!(
                            "ingest: {}: an episode starts at {t} ns before the previous one ended; the previous one ends there",
                            self.bag.path.display()
                        );
                    }
                }
                Mark::End => episodes.extend(open.take()),
                Mark::Word { word, origin } => {
                    let Some(current) = open.as_mut() else {
                        return Err(self.bad(format!("{origin} comes outside any episode")));
                    };
                    match *word {
                        Word::Primitive(primitive) => current.push(Ended {
                            primitive,
                            end_ns: *t,
                            symbol: None,
                            origin: origin.clone(),
                        }),
                        Word::Symbol(symbol) => match current.last_mut() {
                            Some(last) if last.symbol.is_none() => last.symbol = Some(symbol),
                            _ => {
                                return Err(self.bad(format!(
                                    "{origin}: symbol {} follows no primitive",
                                    symbol.name()
                                )));
                            }
                        },
                    }
                }
            }
        }
        if let Some(last) = open {
            if per_bag {
                episodes.push(last);
            } else {
                return Err(self
                    .bad("the bag ends inside an episode (no message on the episode end topic)"));
            }
        }
        let one = episodes.len() == 1 && per_bag;
        Ok(episodes
            .into_iter()
            .enumerate()
            .map(|(i, prims)| {
                let id = if one {
                    self.bag.name.clone()
                } else {
                    format!("{}/e{i:03}", self.bag.name)
                };
                (id, prims)
            })
            .collect())
    }

    /// Steps of one episode, and the camera message each image step takes.
    fn plan(&self, index: &Index, id: &str, prims: &[Ended]) -> Result<Plan, String> {
        let Some(first) = prims.first() else {
            return Err("the episode has no primitives".into());
        };
        let start_ns = first.end_ns;
        let step_row = |step: u32,
                        action: Option<Primitive>,
                        symbol: Option<Symbol>,
                        image_id: Option<u64>,
                        t: i64| StepRow {
            episode_id: id.to_owned(),
            step,
            action,
            observation: if symbol.is_some() {
                ObservationKind::Symbol
            } else {
                ObservationKind::Image
            },
            symbol,
            image_id,
            log_time_ns: t,
        };
        let mut steps = vec![step_row(0, None, Some(Symbol::S0), None, start_ns)];
        let mut frames = Vec::new();
        let tolerance = self.source.tolerance_ns();
        let mut taken = 0;
        for (i, p) in prims.iter().enumerate() {
            let step = steps.len() as u32;
            if let Some(symbol) = p.symbol {
                steps.push(step_row(
                    step,
                    Some(p.primitive),
                    Some(symbol),
                    None,
                    p.end_ns,
                ));
                continue;
            }
            // At or after its end, within the tolerance, not after the next primitive's
            // end, and not the image the previous primitive took.
            let until = prims
                .get(i + 1)
                .map_or(p.end_ns.saturating_add(tolerance), |next| {
                    next.end_ns.min(p.end_ns.saturating_add(tolerance))
                });
            let at = index
                .frames
                .partition_point(|f| f.log_time_ns < p.end_ns)
                .max(taken);
            let frame = index
                .frames
                .get(at)
                .filter(|f| f.log_time_ns <= until)
                .ok_or_else(|| {
                    format!(
                        "{} ({}, ends at {} ns): no camera image within {} ms after it",
                        p.origin,
                        p.primitive.name(),
                        p.end_ns,
                        self.source.image_tolerance_ms
                    )
                })?;
            taken = at + 1;
            steps.push(step_row(
                step,
                Some(p.primitive),
                None,
                None,
                frame.log_time_ns,
            ));
            frames.push((step, *frame));
        }
        if frames.is_empty() {
            return Err("the episode has no camera images".into());
        }
        Ok(Plan {
            id: id.to_owned(),
            start_ns,
            steps,
            frames,
        })
    }

    /// The second pass: the planned camera messages, decoded and prepared.
    fn decode(
        &self,
        plans: &[Plan],
    ) -> Result<HashMap<Key, Result<RgbImage, String>>, DatasetError> {
        let mut wanted: HashMap<Key, bool> = plans
            .iter()
            .flat_map(|p| p.frames.iter().map(|(_, f)| (f.key, f.compressed)))
            .collect();
        let mut out = HashMap::new();
        let mut first: Option<(String, String)> = None;
        for (f, file) in self.bag.files.iter().enumerate() {
            if !wanted.keys().any(|(wf, _)| *wf == f) {
                continue;
            }
            for event in McapMessages::open(file)? {
                let McapEvent::Message(msg) = event? else {
                    continue;
                };
                let Some(compressed) = wanted.remove(&(f, msg.index)) else {
                    continue;
                };
                let at = format!(
                    "message {} on {} of {}",
                    msg.index,
                    msg.channel.topic,
                    file.display()
                );
                let image = match self.decode_one(&msg.data, compressed) {
                    Ok((image, encoding)) => {
                        // One camera, one encoding: a topic whose images change encoding
                        // midway is two cameras or a misconfigured driver.
                        match &first {
                            None => first = Some((encoding, at)),
                            Some((e, where_)) if *e != encoding => {
                                return Err(self.bad(format!(
                                    "the camera's images come in two encodings: {e} ({where_}) and {encoding} ({at})"
                                )));
                            }
                            Some(_) => {}
                        }
                        Ok(image)
                    }
                    Err(e) => Err(format!("{at}: {e}")),
                };
                out.insert((f, msg.index), image);
                if !wanted.keys().any(|(wf, _)| *wf == f) {
                    break;
                }
            }
        }
        Ok(out)
    }

    /// The prepared image and its encoding (raw) or format (compressed).
    fn decode_one(&self, data: &[u8], compressed: bool) -> Result<(RgbImage, String), String> {
        let data = payload(data)?;
        let (image, encoding) = if compressed {
            let msg: CompressedImageMsg = decode_cdr(&data, MessageType::COMPRESSED_IMAGE)
                .map_err(|e| format!("not CDR of CompressedImage: {e}"))?;
            (decode_compressed(&msg), msg.format)
        } else {
            let msg: ImageMsg = decode_cdr(&data, MessageType::IMAGE)
                .map_err(|e| format!("not CDR of Image: {e}"))?;
            let scale = (self.source.mono16_max > 0).then_some(self.source.mono16_max);
            (decode_raw_scaled(&msg, scale), msg.encoding)
        };
        image
            .and_then(|img| crop_and_resize(img, self.prep))
            .map(|img| (img, encoding))
            .map_err(|e| e.to_string())
    }

    fn add(
        &self,
        rows: &mut FileRows,
        part: &mut ImagePart,
        plan: Plan,
        decoded: Vec<(u32, RgbImage)>,
        next_id: &mut u32,
    ) -> Result<(), DatasetError> {
        let Plan {
            id,
            start_ns,
            mut steps,
            ..
        } = plan;
        let mut images = Vec::new();
        for (step, image) in decoded {
            let image_id = (u64::from(self.ordinal) << 32) | u64::from(*next_id);
            *next_id += 1;
            steps[step as usize].image_id = Some(image_id);
            images.push(ImageRow {
                image_id,
                episode_id: id.clone(),
                step,
                width: image.width(),
                height: image.height(),
                encoding: "rgb8".into(),
                data: image.into_raw(),
            });
        }
        let actions: Vec<Primitive> = steps.iter().filter_map(|s| s.action).collect();
        let final_symbol = steps
            .iter()
            .rev()
            .find_map(|s| s.symbol)
            .unwrap_or(Symbol::S0);
        rows.episodes.push(EpisodeRow {
            episode_id: id,
            source_file: self.bag.path.display().to_string(),
            scenario: self.source.scenario.clone(),
            seed: None,
            episode_index: Some(rows.episodes.len() as u64),
            sigma_mm: None,
            requested_type: None,
            sequence_type: SequenceType::new(actions),
            num_steps: steps.len() as u32,
            num_images: images.len() as u32,
            final_symbol,
            start_time_ns: start_ns,
        });
        rows.images += images.len() as u64;
        rows.steps.extend(steps);
        part.push(images)
    }

    fn skip_or_fail(
        &self,
        rows: &mut FileRows,
        episode: &str,
        problem: String,
    ) -> Result<(), DatasetError> {
        if !self.skip_bad {
            return Err(self.bad(format!(
                "episode {episode}: {problem} (use --skip-bad-episodes to leave such episodes out)"
            )));
        }
        tracing::warn!(
            "skipping episode {episode} of {}: {problem}",
            self.bag.path.display()
        );
        rows.skipped.push(Skip {
            file: self.bag.path.display().to_string(),
            episode: episode.to_owned(),
            reason: problem,
        });
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frames(times_ms: &[i64]) -> Index {
        Index {
            frames: times_ms
                .iter()
                .enumerate()
                .map(|(i, t)| Frame {
                    log_time_ns: t * 1_000_000,
                    key: (0, i as u64 + 1),
                    compressed: false,
                })
                .collect(),
            ..Index::default()
        }
    }

    fn ended(primitive: Primitive, end_ms: i64, symbol: Option<Symbol>) -> Ended {
        Ended {
            primitive,
            end_ns: end_ms * 1_000_000,
            symbol,
            origin: format!("test {end_ms}"),
        }
    }

    fn plan_with(index: &Index, prims: &[Ended], tolerance_ms: u64) -> Result<Plan, String> {
        let bag = Bag {
            name: "b".into(),
            path: "b.mcap".into(),
            files: vec![],
            message_compression: None,
        };
        let source = SourceParams {
            kind: SourceKind::Labels,
            image_tolerance_ms: tolerance_ms,
            ..SourceParams::default()
        };
        let topics = Topics::default();
        let reader = ForeignBag {
            bag: &bag,
            ordinal: 0,
            source: &source,
            topics: &topics,
            prep: ImagePrep::default(),
            skip_bad: false,
            labels: vec![],
        };
        reader.plan(index, "b/1", prims)
    }

    #[test]
    fn each_primitive_takes_the_first_image_after_its_end_once() {
        let index = frames(&[90, 105, 110, 300, 320]);
        let prims = [
            ended(Primitive::Approach, 100, None),
            // Ends after the image Approach took (105): takes the next one.
            ended(Primitive::Mate, 107, None),
            ended(Primitive::Insert, 200, Some(Symbol::S1)),
            ended(Primitive::Disassemble, 310, None),
        ];
        let plan = plan_with(&index, &prims, 50).unwrap();
        let taken: Vec<(u32, i64)> = plan
            .frames
            .iter()
            .map(|(step, f)| (*step, f.log_time_ns / 1_000_000))
            .collect();
        assert_eq!(taken, vec![(1, 105), (2, 110), (4, 320)]);
        assert_eq!(
            plan.steps[0].symbol,
            Some(Symbol::S0),
            "step 0 is the reading s0"
        );
        assert_eq!(plan.steps[3].symbol, Some(Symbol::S1));
        assert_eq!(plan.steps.len(), 5);
    }

    #[test]
    fn no_image_within_the_tolerance_or_before_the_next_end_is_named() {
        let index = frames(&[100, 400]);
        let prims = [ended(Primitive::Approach, 150, None)];
        let err = plan_with(&index, &prims, 200).unwrap_err();
        assert!(
            err.contains("no camera image within 200 ms") && err.contains("test 150"),
            "{err}"
        );
        // The image after Approach comes only after Mate ended: not Approach's.
        let index = frames(&[100, 260, 270]);
        let prims = [
            ended(Primitive::Approach, 150, None),
            ended(Primitive::Mate, 250, None),
        ];
        let err = plan_with(&index, &prims, 500).unwrap_err();
        assert!(err.contains("Approach"), "{err}");
    }
}
