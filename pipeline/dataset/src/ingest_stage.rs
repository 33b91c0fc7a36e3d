//! The `ingest` stage: MCAP bags → `dataset/` Parquet tables, several files in parallel.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use indicatif::ProgressBar;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use unbolt_run::{Input, ParamError, Params, Sharding, Stage, StageContext, layout};
use unbolt_schemas::{EpisodeRow, GroundTruthRow, StepRow, Topics};

use crate::bags::{Bag, bags};
use crate::foreign::ForeignBag;
use crate::images::ImagePrep;
use crate::labels::{LabelRow, read_labels};
use crate::reader::{FileIngest, FileRows, mcap_files};
use crate::source::{SourceKind, SourceParams};
use crate::{DatasetError, Skip};

/// The stage's name.
pub const STAGE: &str = layout::stage::INGEST;
/// Bumped when the tables change for the same input.
pub const STAGE_VERSION: u32 = 1;
/// Where the stage writes, relative to the run directory.
pub const DATASET_DIR: &str = layout::DATASET.path;

unbolt_schemas::params! {
    /// The `[ingest]` config table.
    #[derive(Debug, Clone, PartialEq, Eq)]
    pub struct IngestParams in "ingest" {
        /// Centre crop and resize applied to every image (`[ingest.image]`).
        pub image: ImagePrep = ImagePrep::default(),
        /// Leave out episodes that are incomplete or inconsistent instead of failing;
        /// every skip is reported.
        pub skip_bad_episodes: bool = false,
        /// Where episodes, primitives and images come from (`[ingest.source]`): unbolt's
        /// own messages by default, or a String topic or a labels table for bags that
        /// other software recorded.
        pub source: SourceParams = SourceParams::default(),
    }
}

/// What decides the dataset, as recorded in the manifest:
/// `{"ingest": {…}, "topics": {…}}`.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize)]
pub struct IngestConfig {
    /// `[ingest]`.
    pub ingest: IngestParams,
    /// `[topics]`: where each kind of message is.
    pub topics: Topics,
}

impl Params for IngestConfig {
    fn check(&self) -> Result<(), ParamError> {
        self.ingest.image.check_declared()?;
        self.ingest.source.check()?;
        check_topics(&self.topics)
    }
}

/// One topic carries one message type: no two kinds may share a (non-empty) topic.
fn check_topics(topics: &Topics) -> Result<(), ParamError> {
    let named = [
        ("topics.image", &topics.image),
        ("topics.compressed_image", &topics.compressed_image),
        ("topics.action", &topics.action),
        ("topics.symbol", &topics.symbol),
        ("topics.episode_start", &topics.episode_start),
        ("topics.episode_end", &topics.episode_end),
        ("topics.ground_truth", &topics.ground_truth),
    ];
    for (i, (key, topic)) in named.iter().enumerate() {
        if let Some((other, _)) = named[..i].iter().find(|(_, t)| !t.is_empty() && t == topic) {
            return Err(ParamError::new(
                *key,
                format!("`{topic}` is already {other}: one topic carries one message type"),
            ));
        }
    }
    Ok(())
}

/// What ingest read, as recorded in its manifest.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct IngestSummary {
    /// The MCAP files read.
    pub files: Vec<String>,
    /// Bytes read.
    pub bytes_read: u64,
    /// Episodes written.
    pub episodes: u64,
    /// Steps written.
    pub steps: u64,
    /// Images written.
    pub images: u64,
    /// Ground-truth rows written.
    pub ground_truth_rows: u64,
    /// Episodes per sequence type.
    pub sequence_types: BTreeMap<String, u64>,
    /// Episodes left out, with the reason.
    pub skipped: Vec<Skip>,
    /// Messages on topics ingest does not read, per topic.
    pub ignored_topics: BTreeMap<String, u64>,
}

/// The `ingest` stage: reads the given MCAP files and directories, or the run
/// directory's `raw/` when none are given. Sharded, shard I of N reads a contiguous
/// part of the files (bags) in the order it reads them (`ingest_shards`).
pub struct Ingest<'a> {
    params: IngestConfig,
    inputs: Vec<PathBuf>,
    progress: &'a ProgressBar,
    pub(crate) sharding: Option<Sharding>,
}

impl<'a> Ingest<'a> {
    /// The stage reading `inputs` (none: `raw/`), counting files on `progress`.
    pub fn new(params: IngestConfig, inputs: Vec<PathBuf>, progress: &'a ProgressBar) -> Self {
        Self {
            params,
            inputs,
            progress,
            sharding: None,
        }
    }

    /// The same stage as one shard, or as the gather of the shards.
    pub fn sharded(mut self, sharding: Option<Sharding>) -> Self {
        self.sharding = sharding;
        self
    }
}

impl Stage for Ingest<'_> {
    type Params = IngestConfig;
    type Summary = IngestSummary;
    type Error = DatasetError;
    const NAME: &'static str = STAGE;
    const VERSION: u32 = STAGE_VERSION;

    fn sharding(&self) -> Option<Sharding> {
        self.sharding
    }

    fn params(&self) -> &IngestConfig {
        &self.params
    }

    fn inputs(&self) -> Vec<Input> {
        let mut inputs = if self.inputs.is_empty() {
            vec![Input::Artifact(layout::RAW)]
        } else {
            self.inputs.iter().map(Input::external).collect()
        };
        let source = &self.params.ingest.source;
        if source.kind == SourceKind::Labels {
            inputs.push(Input::external(&source.labels));
        }
        inputs
    }

    fn outputs(&self) -> Vec<layout::Artifact> {
        vec![layout::DATASET]
    }

    fn run(&self, ctx: &mut StageContext) -> Result<IngestSummary, DatasetError> {
        if let Some(Sharding::Gather { .. }) = self.sharding {
            let (dataset, summary) = crate::ingest_shards::gather(ctx)?;
            dataset.write(ctx)?;
            return Ok(summary);
        }
        let search = if self.inputs.is_empty() {
            vec![ctx.input(layout::RAW.path)]
        } else {
            self.inputs.clone()
        };
        let (files, results) = if self.params.ingest.source.kind == SourceKind::Unbolt {
            let files = mcap_files(&search)?;
            let part = self.part(files.len())?;
            let results = self.read_files(ctx, &files[part.clone()], part.start)?;
            (files[part].to_vec(), results)
        } else {
            let bags = bags(&search)?;
            let part = self.part(bags.len())?;
            let results = self.read_bags(ctx, &bags, part.clone())?;
            (bags[part].iter().map(|b| b.path.clone()).collect(), results)
        };
        // File names are recorded relative to the run directory when inside it.
        let root = ctx.input("");
        let part = matches!(self.sharding, Some(Sharding::Part(_)));
        let (dataset, summary) = Dataset::merge(&root, &files, results, part)?;
        dataset.write(ctx)?;
        self.progress.finish_and_clear();
        Ok(summary)
    }
}

impl Ingest<'_> {
    /// Reads every file (in parallel), each writing its own part of `dataset/images`.
    /// `files` are the files from ordinal `first` on of the sorted list (a shard's part).
    fn read_files(
        &self,
        ctx: &StageContext,
        files: &[PathBuf],
        first: usize,
    ) -> Result<Vec<FileRows>, DatasetError> {
        let parts = image_parts(ctx, first..first + files.len())?;
        self.params.read_files(files, first, &parts, self.progress)
    }

    /// Reads the bags `part` of `bags` with the foreign source (in parallel), each
    /// writing its own part of `dataset/images`; the labels table, when the source is
    /// one, is read first and every row must belong to one of the bags.
    fn read_bags(
        &self,
        ctx: &StageContext,
        bags: &[Bag],
        part: std::ops::Range<usize>,
    ) -> Result<Vec<FileRows>, DatasetError> {
        let labels = self
            .params
            .labels_for(&ctx.input(&self.params.ingest.source.labels), bags)?;
        let parts = image_parts(ctx, part.clone())?;
        self.params
            .read_bags(bags, part, &labels, &parts, self.progress)
    }
}

/// The image parts of files (or bags) `ordinals`, in the staging area.
fn image_parts(
    ctx: &StageContext,
    ordinals: std::ops::Range<usize>,
) -> Result<Vec<Option<PathBuf>>, DatasetError> {
    ordinals
        .map(|i| {
            ctx.output(layout::IMAGES.join(format!("part-{i:04}.parquet")))
                .map(Some)
                .map_err(DatasetError::from)
        })
        .collect()
}

/// Every row of the labels table at `path` must belong to one of `bags`.
pub(crate) fn check_label_bags(
    path: &Path,
    rows: &[LabelRow],
    bags: &[Bag],
) -> Result<(), DatasetError> {
    match rows.iter().find(|r| !bags.iter().any(|b| b.name == r.bag)) {
        None => Ok(()),
        Some(r) => Err(DatasetError::File {
            path: path.to_path_buf(),
            problem: format!(
                "row {}: bag `{}` is not among the inputs ({})",
                r.row,
                r.bag,
                bags.iter()
                    .map(|b| b.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        }),
    }
}

impl IngestConfig {
    /// Reads `files` (the unbolt source), the first being the `first`-th input, in
    /// parallel; file `i`'s images go to `parts[i]` (none: a dry run).
    pub(crate) fn read_files(
        &self,
        files: &[PathBuf],
        first: usize,
        parts: &[Option<PathBuf>],
        progress: &ProgressBar,
    ) -> Result<Vec<FileRows>, DatasetError> {
        progress.set_length(files.len() as u64);
        let (ingest, topics) = (&self.ingest, &self.topics);
        files
            .par_iter()
            .zip(parts.par_iter())
            .enumerate()
            .map(|(i, (file, part))| {
                let rows = FileIngest::new(
                    file,
                    (first + i) as u32,
                    topics,
                    ingest.image,
                    ingest.skip_bad_episodes,
                )
                .run(part.as_deref());
                progress.inc(1);
                rows
            })
            .collect()
    }

    /// The labels table at `path` when the source is one (every row must belong to one
    /// of `bags`), else no rows.
    pub(crate) fn labels_for(
        &self,
        path: &Path,
        bags: &[Bag],
    ) -> Result<Vec<LabelRow>, DatasetError> {
        if self.ingest.source.kind != SourceKind::Labels {
            return Ok(Vec::new());
        }
        let rows = read_labels(path)?;
        check_label_bags(path, &rows, bags)?;
        Ok(rows)
    }

    /// Reads the bags `part` of `bags` with the foreign source, in parallel; bag `i` of
    /// the part writes its images to `parts[i]` (none: a dry run).
    pub(crate) fn read_bags(
        &self,
        bags: &[Bag],
        part: std::ops::Range<usize>,
        labels: &[LabelRow],
        parts: &[Option<PathBuf>],
        progress: &ProgressBar,
    ) -> Result<Vec<FileRows>, DatasetError> {
        let ingest = &self.ingest;
        progress.set_length(part.len() as u64);
        let first = part.start;
        bags[part]
            .par_iter()
            .zip(parts.par_iter())
            .enumerate()
            .map(|(i, (bag, out))| {
                let reader = ForeignBag {
                    bag,
                    ordinal: (first + i) as u32,
                    source: &ingest.source,
                    topics: &self.topics,
                    prep: ingest.image,
                    skip_bad: ingest.skip_bad_episodes,
                    labels: labels.iter().filter(|r| r.bag == bag.name).collect(),
                };
                let rows = reader.run(out.as_deref());
                progress.inc(1);
                rows
            })
            .collect()
    }
}

/// The rows of every file, in input order.
#[derive(Default)]
pub(crate) struct Dataset {
    pub(crate) episodes: Vec<EpisodeRow>,
    pub(crate) steps: Vec<StepRow>,
    pub(crate) truth: Vec<GroundTruthRow>,
}

impl Dataset {
    /// Joins the files' rows and counts them; fails on an episode id in two files, or
    /// when nothing is left (unless this is one shard's part: the gather says so).
    pub(crate) fn merge(
        root: &Path,
        files: &[PathBuf],
        results: Vec<FileRows>,
        part: bool,
    ) -> Result<(Self, IngestSummary), DatasetError> {
        let display = |f: &Path| f.strip_prefix(root).unwrap_or(f).display().to_string();
        let mut summary = IngestSummary::default();
        let mut dataset = Self {
            episodes: Vec::new(),
            steps: Vec::new(),
            truth: Vec::new(),
        };
        let mut seen: HashMap<String, PathBuf> = HashMap::new();
        for (file, rows) in files.iter().zip(results) {
            for episode in &rows.episodes {
                if let Some(first) = seen.insert(episode.episode_id.clone(), file.clone()) {
                    return Err(DatasetError::DuplicateEpisode {
                        episode: episode.episode_id.clone(),
                        first,
                        second: file.clone(),
                    });
                }
            }
            summary.files.push(display(file));
            summary.bytes_read += rows.bytes;
            summary.images += rows.images;
            summary.skipped.extend(rows.skipped);
            for (topic, n) in rows.ignored {
                *summary.ignored_topics.entry(topic).or_default() += n;
            }
            dataset
                .episodes
                .extend(rows.episodes.into_iter().map(|mut e| {
                    e.source_file = display(Path::new(&e.source_file));
                    e
                }));
            dataset.steps.extend(rows.steps);
            dataset.truth.extend(rows.truth);
        }
        if part {
            dataset.count(&mut summary);
            return Ok((dataset, summary));
        }
        dataset.finish(summary)
    }

    /// Fails when nothing is left, else counts the rows into `summary`.
    pub(crate) fn finish(
        self,
        mut summary: IngestSummary,
    ) -> Result<(Self, IngestSummary), DatasetError> {
        if self.episodes.is_empty() {
            return Err(DatasetError::NothingLeft {
                skipped: summary.skipped.len(),
            });
        }
        self.count(&mut summary);
        Ok((self, summary))
    }

    /// The summary's counts of the rows (the rest comes from the files).
    fn count(&self, summary: &mut IngestSummary) {
        summary.sequence_types.clear();
        for e in &self.episodes {
            *summary
                .sequence_types
                .entry(e.sequence_type.to_string())
                .or_default() += 1;
        }
        summary.episodes = self.episodes.len() as u64;
        summary.steps = self.steps.len() as u64;
        summary.ground_truth_rows = self.truth.len() as u64;
    }

    /// Writes the episodes, steps and (when logged) ground-truth tables.
    pub(crate) fn write(&self, ctx: &StageContext) -> Result<(), DatasetError> {
        ctx.write_rows(layout::EPISODES, &self.episodes, ())?;
        ctx.write_rows(layout::STEPS, &self.steps, ())?;
        if !self.truth.is_empty() {
            ctx.write_rows(layout::GROUND_TRUTH, &self.truth, ())?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use unbolt_run::{Classify, Failure, RunDir, StageError};

    use super::*;

    #[test]
    fn the_manifest_records_the_whole_config() {
        // As the closure-era stage recorded it for default parameters, and the source.
        let before: serde_json::Value = serde_json::from_str(
            r#"{"ingest": {"image": {"crop_px": null, "resize_px": null}, "skip_bad_episodes": false,
                           "source": {"kind": "unbolt", "camera_topic": "", "action_topic": "", "action_field": "data",
                                      "episode_start_topic": "", "episode_end_topic": "", "labels": "",
                                      "image_tolerance_ms": 500, "mono16_max": 0, "names": {},
                                      "scenario": "recorded"}},
                "topics": {"action": "/unbolt/action", "compressed_image": "/camera/image_raw/compressed",
                           "episode_end": "/unbolt/episode_end", "episode_start": "/unbolt/episode_start",
                           "ground_truth": "/unbolt/ground_truth", "image": "/camera/image_raw",
                           "symbol": "/unbolt/symbol"}}"#,
        )
        .unwrap();
        assert_eq!(
            serde_json::to_value(IngestConfig::default()).unwrap(),
            before
        );
        assert_eq!(IngestConfig::default().check(), Ok(()));
    }

    #[test]
    fn nonsense_parameters_are_named_before_anything_runs() {
        let mut zero_crop = IngestConfig::default();
        zero_crop.ingest.image.crop_px = Some(0);
        let mut zero_resize = IngestConfig::default();
        zero_resize.ingest.image.resize_px = Some(0);
        let mut shared = IngestConfig::default();
        shared.topics.symbol = shared.topics.action.clone();
        for (config, key) in [
            (zero_crop, "ingest.image.crop_px"),
            (zero_resize, "ingest.image.resize_px"),
            (shared, "topics.symbol"),
        ] {
            let dir = tempfile::tempdir().unwrap();
            let bar = ProgressBar::hidden();
            let stage = Ingest::new(config, vec![dir.path().join("missing.mcap")], &bar);
            let options = unbolt_run::RunOptions::new("t", "");
            let err = unbolt_run::run(&RunDir::new(dir.path()), &stage, &options).unwrap_err();
            assert!(
                matches!(&err, StageError::Params { source, .. } if source.key == key),
                "{key}: {err:?}"
            );
            assert_eq!(err.failure(), Failure::BadConfig);
        }
    }

    #[test]
    fn a_file_that_is_not_mcap_is_bad_input() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("x.mcap");
        std::fs::write(&file, b"not an mcap file").unwrap();
        let bar = ProgressBar::hidden();
        let stage = Ingest::new(IngestConfig::default(), vec![file], &bar);
        let options = unbolt_run::RunOptions::new("t", "");
        let err = unbolt_run::run(&RunDir::new(dir.path()), &stage, &options).unwrap_err();
        assert!(matches!(
            &err,
            StageError::Failed {
                source: DatasetError::File { .. },
                ..
            }
        ));
        assert_eq!(err.failure(), Failure::BadInput);
    }

    fn rows_of(ids: &[&str]) -> FileRows {
        FileRows {
            episodes: ids
                .iter()
                .map(|id| EpisodeRow {
                    episode_id: (*id).into(),
                    source_file: "/run/raw/a.mcap".into(),
                    scenario: "static".into(),
                    seed: None,
                    episode_index: None,
                    sigma_mm: None,
                    requested_type: None,
                    sequence_type: "AID".parse().unwrap(),
                    num_steps: 4,
                    num_images: 1,
                    final_symbol: unbolt_schemas::Symbol::S2,
                    start_time_ns: 0,
                })
                .collect(),
            bytes: 10,
            ..FileRows::default()
        }
    }

    #[test]
    fn merging_names_files_from_the_run_directory_and_counts() {
        let files = [
            PathBuf::from("/run/raw/a.mcap"),
            PathBuf::from("/elsewhere/b.mcap"),
        ];
        let (dataset, summary) = Dataset::merge(
            Path::new("/run/"),
            &files,
            vec![rows_of(&["e1", "e2"]), rows_of(&["e3"])],
            false,
        )
        .unwrap();
        assert_eq!(summary.files, ["raw/a.mcap", "/elsewhere/b.mcap"]);
        assert_eq!(dataset.episodes[0].source_file, "raw/a.mcap");
        assert_eq!((summary.episodes, summary.bytes_read), (3, 20));
        assert_eq!(summary.sequence_types["AID"], 3);
    }

    #[test]
    fn duplicate_episode_ids_in_one_file_or_two() {
        let a = PathBuf::from("/run/raw/a.mcap");
        let b = PathBuf::from("/run/raw/b.mcap");
        let one = Dataset::merge(
            Path::new("/run"),
            std::slice::from_ref(&a),
            vec![rows_of(&["x", "x"])],
            false,
        );
        assert!(matches!(
            one,
            Err(DatasetError::DuplicateEpisode { first, second, .. }) if first == a && second == a
        ));
        let two = Dataset::merge(
            Path::new("/run"),
            &[a.clone(), b.clone()],
            vec![rows_of(&["x"]), rows_of(&["x"])],
            false,
        );
        assert!(matches!(
            two,
            Err(DatasetError::DuplicateEpisode { first, second, .. }) if first == a && second == b
        ));
    }

    #[test]
    fn nothing_left_after_skipping_is_an_error() {
        let mut rows = rows_of(&[]);
        rows.skipped.push(Skip {
            file: "a".into(),
            episode: "e".into(),
            reason: "r".into(),
        });
        let err = Dataset::merge(Path::new("/run"), &[PathBuf::from("a")], vec![rows], false);
        assert!(matches!(err, Err(DatasetError::NothingLeft { skipped: 1 })));
    }
}
