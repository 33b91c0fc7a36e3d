//! `unbolt inspect`: what a bag holds (like `ros2 bag info`) and what ingest would make
//! of it with the current config: which topic plays which role, what is missing, and
//! the verdict of a dry run of ingest itself ([`crate::dry_run`]), so that "ready"
//! means ingest will read the bag. A file that cannot be read to its end is reported as
//! far as it was read, with the error.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use indicatif::ProgressBar;
use serde::Serialize;
use unbolt_schemas::{CompressedImageMsg, ImageMsg, MessageType, Topics};

use crate::DatasetError;
use crate::assemble::{Kind, decode_cdr};
use crate::bags::Bag;
use crate::dry_run::{Verdict, dry_run};
use crate::images::decode_compressed;
use crate::ingest_stage::{IngestConfig, IngestSummary};
use crate::labels::LabelRow;
use crate::messages::{McapEvent, McapMessages};
use crate::ros_types::{is_compressed, normalize_type, payload, unsupported_encoding};
use crate::source::{SourceKind, SourceParams};

/// What one bag holds.
#[derive(Debug, Clone, Serialize)]
pub struct BagReport {
    /// The bag's name (what a labels table calls it).
    pub bag: String,
    /// The file or bag directory.
    pub path: PathBuf,
    /// rosbag2's per-message compression, from the bag's metadata.
    pub message_compression: Option<String>,
    /// Its files, in order.
    pub files: Vec<FileReport>,
    /// Its topics (over every file), by name.
    pub topics: Vec<TopicReport>,
    /// What ingest would make of it.
    pub ingest: IngestView,
}

/// One MCAP file.
#[derive(Debug, Clone, Serialize)]
pub struct FileReport {
    /// The file.
    pub path: PathBuf,
    /// Its size.
    pub bytes: u64,
    /// The header's profile (`ros2`, `ros1`, empty).
    pub profile: String,
    /// The header's writer library.
    pub library: String,
    /// Messages read.
    pub messages: u64,
    /// First and last log time (ns).
    pub time_range_ns: Option<(u64, u64)>,
    /// Chunks per compression, from the summary's chunk index (empty: no index).
    pub chunk_compression: BTreeMap<String, u64>,
    /// Why the file could not be read to its end.
    pub error: Option<String>,
}

/// One topic.
#[derive(Debug, Clone, Serialize)]
pub struct TopicReport {
    /// The topic.
    pub topic: String,
    /// Its message type as recorded (empty: no schema).
    pub message_type: String,
    /// Its message encoding (`cdr`, `json`, …).
    pub message_encoding: String,
    /// Messages.
    pub messages: u64,
    /// Messages per second over the topic's own time range.
    pub rate_hz: Option<f64>,
    /// Payloads that are zstd frames (rosbag2's per-message compression).
    pub compressed_payloads: u64,
    /// For image topics: the first image's encoding (or format) and size, or why it
    /// does not decode.
    pub first_image: Option<String>,
    /// What ingest would use it for with the current config.
    pub role: Option<String>,
}

/// What ingest would make of the bag with the current config.
#[derive(Debug, Clone, Serialize)]
pub struct IngestView {
    /// The source kind (`[ingest.source] kind`).
    pub source: String,
    /// Role → topic (or the labels table), as the config says.
    pub roles: BTreeMap<String, String>,
    /// What looks missing or wrong in the bag's topics and types, as hints to the
    /// config; the verdict is the dry run's.
    pub problems: Vec<String>,
    /// What ingest does with the bag: ready (with the counts) or the error it fails with.
    pub verdict: Verdict,
}

/// Every bag's report, and what ingest would make of them all.
#[derive(Debug, Serialize)]
pub struct Inspection {
    /// One report per bag, in input order.
    pub bags: Vec<BagReport>,
    /// The whole input (a failure may also be an episode in two bags, or nothing left
    /// after skipping).
    pub ingest: Verdict,
    /// Ingest's own result, for the caller to classify.
    #[serde(skip)]
    pub result: Result<IngestSummary, DatasetError>,
}

/// Inspects `bags` with `config` (its `[topics]` and `[ingest]`), and runs ingest on
/// them without writing; counts bags on `progress`.
pub fn inspect_bags(bags: &[Bag], config: &IngestConfig, progress: &ProgressBar) -> Inspection {
    let run = dry_run(config, bags, progress);
    let source = &config.ingest.source;
    let reports = bags
        .iter()
        .zip(run.bags)
        .map(|(bag, verdict)| {
            let mut report = inspect(bag, &config.topics, source, run.labels.as_deref());
            report.ingest.verdict = verdict;
            report
        })
        .collect();
    let ingest = match &run.overall {
        Ok(summary) => Verdict::Ready {
            episodes: summary.episodes,
            steps: summary.steps,
            images: summary.images,
            skipped: summary.skipped.clone(),
        },
        Err(e) => Verdict::Fails {
            error: e.to_string(),
        },
    };
    Inspection {
        bags: reports,
        ingest,
        result: run.overall,
    }
}

#[derive(Debug, Default)]
struct TopicAcc {
    message_type: String,
    message_encoding: String,
    messages: u64,
    first_ns: Option<u64>,
    last_ns: u64,
    compressed: u64,
    first_image: Option<String>,
}

/// Inspects one bag's topics with the current config (the verdict is left to the dry
/// run); `labels` are the rows of the labels table when the source kind is `labels`
/// and the table could be read.
fn inspect(
    bag: &Bag,
    topics: &Topics,
    source: &SourceParams,
    labels: Option<&[LabelRow]>,
) -> BagReport {
    let mut files = Vec::new();
    let mut acc: BTreeMap<String, TopicAcc> = BTreeMap::new();
    for file in &bag.files {
        files.push(inspect_file(file, &mut acc));
    }
    let topics_out: Vec<TopicReport> = acc
        .into_iter()
        .map(|(topic, a)| TopicReport {
            rate_hz: a.first_ns.and_then(|first| {
                let secs = (a.last_ns - first) as f64 / 1e9;
                (a.messages > 1 && secs > 0.0).then(|| (a.messages - 1) as f64 / secs)
            }),
            topic,
            message_type: a.message_type,
            message_encoding: a.message_encoding,
            messages: a.messages,
            compressed_payloads: a.compressed,
            first_image: a.first_image,
            role: None,
        })
        .collect();
    let mut report = BagReport {
        bag: bag.name.clone(),
        path: bag.path.clone(),
        message_compression: bag.message_compression.clone(),
        files,
        topics: topics_out,
        ingest: IngestView {
            source: String::new(),
            roles: BTreeMap::new(),
            problems: Vec::new(),
            verdict: Verdict::Fails {
                error: "not checked".into(),
            },
        },
    };
    report.ingest = ingest_view(&mut report, topics, source, labels);
    report
}

fn inspect_file(path: &Path, acc: &mut BTreeMap<String, TopicAcc>) -> FileReport {
    let mut report = FileReport {
        path: path.to_path_buf(),
        bytes: std::fs::metadata(path).map(|m| m.len()).unwrap_or(0),
        profile: String::new(),
        library: String::new(),
        messages: 0,
        time_range_ns: None,
        chunk_compression: BTreeMap::new(),
        error: None,
    };
    let mut messages = match McapMessages::open(path) {
        Ok(m) => m,
        Err(e) => {
            report.error = Some(e.to_string());
            return report;
        }
    };
    for event in messages.by_ref() {
        match event {
            Err(e) => {
                report.error = Some(e.to_string());
                break;
            }
            Ok(McapEvent::Channel(c)) => {
                let a = acc.entry(c.topic.clone()).or_default();
                a.message_type = c.schema_name.clone();
                a.message_encoding = c.message_encoding.clone();
            }
            Ok(McapEvent::Message(m)) => {
                report.messages += 1;
                let t = m.log_time;
                report.time_range_ns = Some(match report.time_range_ns {
                    None => (t, t),
                    Some((a, b)) => (a.min(t), b.max(t)),
                });
                let a = acc.entry(m.channel.topic.clone()).or_default();
                a.messages += 1;
                a.first_ns = Some(a.first_ns.map_or(t, |x| x.min(t)));
                a.last_ns = a.last_ns.max(t);
                if is_compressed(&m.data) {
                    a.compressed += 1;
                }
                if a.first_image.is_none() {
                    a.first_image = describe_image(&a.message_type, &a.message_encoding, &m.data);
                }
            }
        }
    }
    if let Some((profile, library)) = messages.header() {
        report.profile = profile.clone();
        report.library = library.clone();
    }
    report.chunk_compression = messages.chunk_compression().clone();
    report
}

/// "rgb8 640x480", "jpeg 64x64", or why the first image does not decode.
fn describe_image(message_type: &str, encoding: &str, data: &[u8]) -> Option<String> {
    let ty = normalize_type(message_type);
    let is_raw = ty == MessageType::IMAGE.name;
    if !is_raw && ty != MessageType::COMPRESSED_IMAGE.name {
        return None;
    }
    if encoding != "cdr" {
        return Some(format!("not read ({encoding} encoding)"));
    }
    let data = match payload(data) {
        Ok(d) => d,
        Err(e) => return Some(format!("unreadable: {e}")),
    };
    Some(if is_raw {
        match decode_cdr::<ImageMsg>(&data, MessageType::IMAGE) {
            Ok(img) => match crate::images::decode_raw(img.clone()) {
                Ok(_) => format!("{} {}x{}", img.encoding, img.width, img.height),
                Err(e) => format!(
                    "{} {}x{}, not usable: {e}",
                    img.encoding, img.width, img.height
                ),
            },
            Err(e) => format!("unreadable: not CDR of Image: {e}"),
        }
    } else {
        match decode_cdr::<CompressedImageMsg>(&data, MessageType::COMPRESSED_IMAGE) {
            Ok(msg) => match decode_compressed(&msg) {
                Ok(img) => format!("{} {}x{}", msg.format, img.width(), img.height()),
                Err(e) => format!("{}: {e}", msg.format),
            },
            Err(e) => format!("unreadable: not CDR of CompressedImage: {e}"),
        }
    })
}

/// Roles and problems, marking each topic with its role.
fn ingest_view(
    report: &mut BagReport,
    topics: &Topics,
    source: &SourceParams,
    labels: Option<&[LabelRow]>,
) -> IngestView {
    let mut view = IngestView {
        source: serde_json::to_value(source.kind)
            .ok()
            .and_then(|v| v.as_str().map(str::to_owned))
            .unwrap_or_default(),
        roles: BTreeMap::new(),
        problems: Vec::new(),
        verdict: report.ingest.verdict.clone(),
    };
    for f in &report.files {
        if let Some(e) = &f.error {
            view.problems.push(e.clone());
        }
        if let Some(why) = unsupported_encoding(&f.profile, "cdr") {
            view.problems.push(format!("{} {why}", f.path.display()));
        }
    }
    camera_role(report, &mut view, &source.camera_topics(topics));
    for want in wanted_topics(report, &mut view, topics, source, labels) {
        view.roles.insert(want.role.into(), want.topic.clone());
        if report.topics.iter().any(|t| t.topic == want.topic) {
            check_type(report, &want.topic, &want.types, &mut view.problems);
            mark(report, &want.topic, want.role);
        } else if want.required {
            view.problems.push(format!(
                "no topic {} for {} (check the [topics] or [ingest.source] config)",
                want.topic, want.role
            ));
        }
    }
    view
}

/// A topic the source reads, with the types it may carry (none: any).
struct Want {
    role: &'static str,
    topic: String,
    types: Vec<&'static str>,
    required: bool,
}

/// The topics the source reads besides the camera; roles that are no topic (episodes
/// per bag, the labels table) go straight into `view`.
fn wanted_topics(
    report: &BagReport,
    view: &mut IngestView,
    topics: &Topics,
    source: &SourceParams,
    labels: Option<&[LabelRow]>,
) -> Vec<Want> {
    match source.kind {
        SourceKind::Unbolt => Kind::ALL
            .into_iter()
            .filter_map(|kind| {
                let (role, required) = match kind {
                    Kind::Image | Kind::CompressedImage => return None,
                    Kind::Truth => ("ground truth", false),
                    Kind::Action => ("action primitives", true),
                    Kind::Symbol => ("symbolic readings", true),
                    Kind::Start => ("episode starts", true),
                    Kind::End => ("episode ends", true),
                };
                Some(Want {
                    role,
                    topic: kind.topic(topics).to_owned(),
                    types: vec![kind.message_type().name],
                    required,
                })
            })
            .collect(),
        SourceKind::StringTopic => {
            // A String, unless a field of another type is named (read with its definition).
            let types = if source.action_field == "data" {
                vec!["std_msgs/msg/String"]
            } else {
                Vec::new()
            };
            let mut wants = vec![Want {
                role: "action primitives",
                topic: source.action_topic.clone(),
                types,
                required: true,
            }];
            if source.episode_start_topic.is_empty() {
                view.roles.insert("episodes".into(), "one per bag".into());
            }
            for (role, topic) in [
                ("episode starts", &source.episode_start_topic),
                ("episode ends", &source.episode_end_topic),
            ] {
                if !topic.is_empty() {
                    wants.push(Want {
                        role,
                        topic: topic.clone(),
                        types: Vec::new(),
                        required: true,
                    });
                }
            }
            wants
        }
        SourceKind::Labels => {
            let rows = labels.map(|l| l.iter().filter(|r| r.bag == report.bag).count());
            view.roles.insert(
                "action primitives".into(),
                format!(
                    "{} ({} rows for bag {})",
                    source.labels,
                    rows.map_or("unreadable".into(), |n| n.to_string()),
                    report.bag
                ),
            );
            if rows == Some(0) {
                view.problems.push(format!(
                    "the labels table has no rows for bag `{}`",
                    report.bag
                ));
            }
            Vec::new()
        }
    }
}

/// The camera: the first of its topics the bag has, checked for an image type; when
/// none, anything that looks like images (ROS 2 or not) is named as a hint.
fn camera_role(report: &mut BagReport, view: &mut IngestView, cameras: &[&str]) {
    let image_types = [MessageType::IMAGE.name, MessageType::COMPRESSED_IMAGE.name];
    let camera = cameras
        .iter()
        .find(|c| report.topics.iter().any(|t| t.topic == **c));
    if let Some(c) = camera {
        view.roles.insert("camera".into(), (*c).to_owned());
        check_type(report, c, &image_types, &mut view.problems);
        mark(report, c, "camera");
        return;
    }
    let images: Vec<String> = report
        .topics
        .iter()
        .filter(|t| t.message_type.to_ascii_lowercase().contains("image"))
        .map(|t| format!("{} ({}, {})", t.topic, t.message_type, t.message_encoding))
        .collect();
    let hint = if images.is_empty() {
        String::new()
    } else {
        format!(
            "; the bag has images on {} (set ingest.source.camera_topic)",
            images.join(", ")
        )
    };
    view.problems
        .push(format!("no camera topic {}{hint}", cameras.join(" or ")));
}

fn check_type(report: &BagReport, topic: &str, types: &[&str], problems: &mut Vec<String>) {
    let Some(t) = report.topics.iter().find(|t| t.topic == topic) else {
        return;
    };
    let ty = normalize_type(&t.message_type);
    if !types.is_empty() && !types.contains(&ty.as_ref()) {
        problems.push(format!(
            "topic {topic} has type `{}`, expected {}",
            t.message_type,
            types.join(" or ")
        ));
    }
    if let Some(why) = unsupported_encoding("", &t.message_encoding) {
        problems.push(format!("topic {topic} {why}"));
    }
}

fn mark(report: &mut BagReport, topic: &str, role: &str) {
    if let Some(t) = report.topics.iter_mut().find(|t| t.topic == topic) {
        t.role = Some(role.to_owned());
    }
}

impl BagReport {
    /// The report as text, like `ros2 bag info`.
    pub fn render(&self) -> String {
        let mut out = format!("bag {} ({})\n", self.bag, self.path.display());
        if let Some(c) = &self.message_compression {
            out.push_str(&format!("  per-message compression: {c}\n"));
        }
        for f in &self.files {
            let range = f.time_range_ns.map_or("no messages".into(), |(a, b)| {
                format!("{a} … {b} ns ({:.3} s)", (b - a) as f64 / 1e9)
            });
            let chunks = if f.chunk_compression.is_empty() {
                "no chunk index".to_owned()
            } else {
                f.chunk_compression
                    .iter()
                    .map(|(c, n)| format!("{n}× {c}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            };
            out.push_str(&format!(
                "  file {} ({} bytes): profile `{}`, library `{}`, {} messages, {range}; chunks: {chunks}\n",
                f.path.display(),
                f.bytes,
                f.profile,
                f.library,
                f.messages
            ));
            if let Some(e) = &f.error {
                out.push_str(&format!("    read error: {e}\n"));
            }
        }
        out.push_str("  topics:\n");
        for t in &self.topics {
            let rate = t.rate_hz.map_or(String::new(), |r| format!(", {r:.2} Hz"));
            let compressed = if t.compressed_payloads > 0 {
                format!(", {} zstd payloads", t.compressed_payloads)
            } else {
                String::new()
            };
            let image = t
                .first_image
                .as_ref()
                .map_or(String::new(), |i| format!(", first image {i}"));
            let role = t
                .role
                .as_ref()
                .map_or(String::new(), |r| format!("  ← {r}"));
            out.push_str(&format!(
                "    {} [{} / {}]: {} messages{rate}{compressed}{image}{role}\n",
                t.topic,
                if t.message_type.is_empty() {
                    "no schema"
                } else {
                    &t.message_type
                },
                t.message_encoding,
                t.messages
            ));
        }
        out.push_str(&format!("  ingest (source {}):\n", self.ingest.source));
        for (role, topic) in &self.ingest.roles {
            out.push_str(&format!("    {role}: {topic}\n"));
        }
        // Hints are problems when ingest fails, notes when it reads the bag anyway.
        let hint = if self.ingest.verdict.is_ready() {
            "note"
        } else {
            "problem"
        };
        for p in &self.ingest.problems {
            out.push_str(&format!("    {hint}: {p}\n"));
        }
        out.push_str(&format!("    {}\n", self.ingest.verdict.render()));
        out
    }
}

impl Inspection {
    /// Every bag's report, then the verdict on them all.
    pub fn render(&self) -> String {
        let mut out: String = self.bags.iter().map(BagReport::render).collect();
        out.push_str(&format!(
            "all {} bag(s): {}\n",
            self.bags.len(),
            self.ingest.render()
        ));
        out
    }
}

impl Verdict {
    /// "ready: ingest would write …", or "not ready: ingest fails: …".
    pub fn render(&self) -> String {
        match self {
            Self::Ready {
                episodes,
                steps,
                images,
                skipped,
            } => {
                let mut text = format!(
                    "ready: ingest would write {episodes} episodes, {steps} steps, {images} images"
                );
                for s in skipped {
                    text.push_str(&format!(
                        "\n    would skip episode {} of {}: {}",
                        s.episode, s.file, s.reason
                    ));
                }
                text
            }
            Self::Fails { error } => format!("not ready: ingest fails: {error}"),
        }
    }
}
