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
//!
//! `index` is the first pass, `plan` the episodes, this module the second pass and the
//! rows.

mod index;
mod plan;

use std::collections::{BTreeMap, HashMap};

use image::RgbImage;
use unbolt_schemas::{
    CompressedImageMsg, EpisodeRow, ImageMsg, ImageRow, MessageType, Primitive, SequenceType,
    StepRow, Symbol, Topics,
};

use crate::assemble::decode_cdr;
use crate::bags::Bag;
use crate::image_part::ImagePart;
use crate::images::{ImagePrep, crop_and_resize, decode_compressed, decode_raw_scaled};
use crate::labels::LabelRow;
use crate::messages::{McapEvent, McapMessages};
use crate::reader::FileRows;
use crate::ros_types::payload;
use crate::source::{SourceParams, Word};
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
        self.source.camera_topics(self.topics)
    }

    fn bad(&self, problem: impl Into<String>) -> DatasetError {
        DatasetError::File {
            path: self.bag.path.clone(),
            problem: problem.into(),
        }
    }

    /// Reads the bag: its episodes' rows, its images into `images_out` (none: a dry run).
    pub(crate) fn run(
        &self,
        images_out: Option<&std::path::Path>,
    ) -> Result<FileRows, DatasetError> {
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

    /// The second pass: the planned camera messages, decoded and prepared.
    fn decode(
        &self,
        plans: &[Plan],
    ) -> Result<HashMap<Key, Result<RgbImage, String>>, DatasetError> {
        let mut wanted: HashMap<Key, bool> = plans
            .iter()
            .flat_map(|p| p.frames.iter().map(|(_, f)| (f.key, f.compressed)))
            .collect();
        // Planned frames per file: a file with none is not read again, and reading one
        // stops after its last.
        let mut left = vec![0usize; self.bag.files.len()];
        for (f, _) in wanted.keys() {
            left[*f] += 1;
        }
        let mut out = HashMap::new();
        let mut first: Option<(String, String)> = None;
        for (f, file) in self.bag.files.iter().enumerate() {
            if left[f] == 0 {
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
                left[f] -= 1;
                if left[f] == 0 {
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
            let encoding = msg.encoding.clone();
            (decode_raw_scaled(msg, scale), encoding)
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
