//! The `ingest` stage: MCAP bags → `dataset/` Parquet tables, several files in parallel.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use indicatif::ProgressBar;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use unbolt_run::{Input, Outcome, RunDir, RunError, StageSpec, run_stage};
use unbolt_schemas::{EpisodeRow, GroundTruthRow, StepRow, Topics};

use crate::images::ImagePrep;
use crate::reader::{FileIngest, FileRows, mcap_files};
use crate::{DatasetError, Skip};
use unbolt_schemas::write_table;

/// The stage's name.
pub const STAGE: &str = "ingest";
/// Bumped when the tables change for the same input.
pub const STAGE_VERSION: u32 = 1;
/// Where the stage writes, relative to the run directory.
pub const DATASET_DIR: &str = "dataset";

/// The `[ingest]` config table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct IngestParams {
    /// Centre crop and resize applied to every image (`[ingest.image]`).
    pub image: ImagePrep,
    /// Leave out episodes that are incomplete or inconsistent instead of failing;
    /// every skip is reported. Default false.
    pub skip_bad_episodes: bool,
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

/// Runs the stage on `inputs` (files or directories), or on the run directory's `raw/`.
pub fn run_ingest(
    run: &RunDir,
    inputs: &[PathBuf],
    params: &IngestParams,
    topics: &Topics,
    force: bool,
    unbolt_version: &str,
    progress: &ProgressBar,
) -> Result<(Outcome, IngestSummary), RunError> {
    let (stage_inputs, search): (Vec<Input>, Vec<PathBuf>) = if inputs.is_empty() {
        (
            vec![Input::from_stage("raw", "simulate")],
            vec![run.path("raw")],
        )
    } else {
        (
            inputs.iter().map(Input::external).collect(),
            inputs.to_vec(),
        )
    };
    let spec = StageSpec {
        name: STAGE.into(),
        version: STAGE_VERSION,
        unbolt_version: unbolt_version.into(),
        inputs: stage_inputs,
        outputs: vec![PathBuf::from(DATASET_DIR)],
        config: serde_json::json!({ "ingest": params, "topics": topics }),
        force,
    };
    let mut summary = IngestSummary::default();
    let outcome = run_stage(run, &spec, |ctx| -> Result<(), DatasetError> {
        let files = mcap_files(&search)?;
        progress.set_length(files.len() as u64);
        let dataset = PathBuf::from(DATASET_DIR);
        let parts: Vec<PathBuf> = (0..files.len())
            .map(|i| ctx.output(dataset.join("images").join(format!("part-{i:04}.parquet"))))
            .collect::<Result<_, _>>()
            .map_err(|e| DatasetError::File {
                path: run.path(DATASET_DIR),
                problem: e.to_string(),
            })?;
        let results: Vec<FileRows> = files
            .par_iter()
            .zip(parts.par_iter())
            .enumerate()
            .map(|(i, (file, part))| {
                let rows = FileIngest::new(
                    file,
                    i as u32,
                    topics,
                    params.image,
                    params.skip_bad_episodes,
                )
                .run(part);
                progress.inc(1);
                rows
            })
            .collect::<Result<_, _>>()?;

        let display = |f: &Path| {
            f.strip_prefix(run.root())
                .unwrap_or(f)
                .display()
                .to_string()
        };
        let mut episodes: Vec<EpisodeRow> = Vec::new();
        let mut steps: Vec<StepRow> = Vec::new();
        let mut truth: Vec<GroundTruthRow> = Vec::new();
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
            episodes.extend(rows.episodes.into_iter().map(|mut e| {
                e.source_file = display(Path::new(&e.source_file));
                e
            }));
            steps.extend(rows.steps);
            truth.extend(rows.truth);
        }
        if episodes.is_empty() {
            return Err(DatasetError::NothingLeft {
                skipped: summary.skipped.len(),
            });
        }
        for e in &episodes {
            *summary
                .sequence_types
                .entry(e.sequence_type.clone())
                .or_default() += 1;
        }
        let out = |name: &str| {
            ctx.output(dataset.join(name))
                .map_err(|e| DatasetError::File {
                    path: run.path(DATASET_DIR),
                    problem: e.to_string(),
                })
        };
        let table = |path: &Path, b: Result<_, unbolt_schemas::TableError>| {
            b.map_err(|e| DatasetError::table(path, e))
        };
        let path = out("episodes.parquet")?;
        write_table(&path, &table(&path, EpisodeRow::to_batch(&episodes))?)?;
        let path = out("steps.parquet")?;
        write_table(&path, &table(&path, StepRow::to_batch(&steps))?)?;
        if !truth.is_empty() {
            let path = out("ground_truth.parquet")?;
            write_table(&path, &table(&path, GroundTruthRow::to_batch(&truth))?)?;
        }
        summary.episodes = episodes.len() as u64;
        summary.steps = steps.len() as u64;
        summary.ground_truth_rows = truth.len() as u64;
        ctx.set_summary(serde_json::to_value(&summary).unwrap_or_default());
        Ok(())
    })?;
    progress.finish_and_clear();
    let summary = outcome.summary_or(summary);
    Ok((outcome, summary))
}
