//! The `relate` stage: `dataset/` → `relations/` (classes, class relations, pairs).

use std::collections::{BTreeMap, HashMap};
use std::path::PathBuf;
use std::sync::Arc;

use serde::{Deserialize, Serialize};
use unbolt_run::{Input, Outcome, RunDir, RunError, StageSpec, run_stage};
use unbolt_schemas::{ClassRelationRow, ClassRow, EpisodeRow, PairRow, StepRow};

use crate::relations::{PairsInfo, class_relations, classify, pair_counts, pairs};
use crate::{DATASET_DIR, DatasetError, read_rows, write_table};

/// The stage's name.
pub const RELATE_STAGE: &str = "relate";
/// Bumped when the relation tables change for the same dataset.
pub const RELATE_STAGE_VERSION: u32 = 1;
/// Where the stage writes, relative to the run directory.
pub const RELATIONS_DIR: &str = "relations";
/// Metadata key on `relations/pairs`: "true" when the table is a stratified sample.
pub const META_PAIRS_SAMPLED: &str = "unbolt.pairs_sampled";

/// The `[relate]` config table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RelateParams {
    /// Up to this many image pairs, `pairs` holds every pair; above it, a stratified
    /// sample of cap/3 per relation. Default 1000000.
    pub pairs_cap: u64,
    /// Seed of the sample. Default 0.
    pub seed: u64,
}

impl Default for RelateParams {
    fn default() -> Self {
        Self {
            pairs_cap: 1_000_000,
            seed: 0,
        }
    }
}

/// What relate found, as recorded in its manifest.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RelateSummary {
    /// Images classified.
    pub images: u64,
    /// Classes (distinct suffixes).
    pub classes: u64,
    /// Groups (sequence type, position).
    pub groups: u64,
    /// Image pairs per relation, in the whole dataset.
    pub pairs_total: BTreeMap<String, u64>,
    /// Image pairs per relation in `relations/pairs`.
    pub pairs_written: BTreeMap<String, u64>,
    /// Whether `relations/pairs` is a sample.
    pub pairs_sampled: bool,
}

/// Runs the stage.
pub fn run_relate(
    run: &RunDir,
    params: &RelateParams,
    force: bool,
    unbolt_version: &str,
) -> Result<(Outcome, RelateSummary), RunError> {
    let dataset = PathBuf::from(DATASET_DIR);
    let spec = StageSpec {
        name: RELATE_STAGE.into(),
        version: RELATE_STAGE_VERSION,
        unbolt_version: unbolt_version.into(),
        inputs: vec![
            Input::from_stage(dataset.join("steps.parquet"), "ingest"),
            Input::from_stage(dataset.join("episodes.parquet"), "ingest"),
        ],
        outputs: vec![PathBuf::from(RELATIONS_DIR)],
        config: serde_json::json!({ "relate": params }),
        force,
    };
    let mut summary = RelateSummary::default();
    let outcome = run_stage(run, &spec, |ctx| -> Result<(), DatasetError> {
        let steps = read_rows(
            &ctx.input(dataset.join("steps.parquet")),
            StepRow::from_batch,
        )?;
        let episodes = read_rows(
            &ctx.input(dataset.join("episodes.parquet")),
            EpisodeRow::from_batch,
        )?;
        let types: HashMap<String, String> = episodes
            .into_iter()
            .map(|e| (e.episode_id, e.sequence_type))
            .collect();
        let classes = classify(&steps, &types);
        if classes.rows.is_empty() {
            return Err(DatasetError::File {
                path: ctx.input(dataset.join("steps.parquet")),
                problem: "the dataset has no images to relate".into(),
            });
        }
        let relations = class_relations(&classes);
        let (pair_rows, info) = pairs(&classes, &relations, params.pairs_cap, params.seed);
        let out = |name: &str| {
            ctx.output(PathBuf::from(RELATIONS_DIR).join(name))
                .map_err(|e| DatasetError::File {
                    path: run.path(RELATIONS_DIR),
                    problem: e.to_string(),
                })
        };
        let path = out("classes.parquet")?;
        write_table(
            &path,
            &ClassRow::to_batch(&classes.rows).map_err(|e| DatasetError::table(&path, e))?,
        )?;
        let path = out("class_relations.parquet")?;
        write_table(
            &path,
            &ClassRelationRow::to_batch(&relations).map_err(|e| DatasetError::table(&path, e))?,
        )?;
        let path = out("pairs.parquet")?;
        let batch = PairRow::to_batch(&pair_rows).map_err(|e| DatasetError::table(&path, e))?;
        let mut metadata = batch.schema().metadata().clone();
        metadata.insert(META_PAIRS_SAMPLED.to_owned(), info.sampled.to_string());
        let schema = Arc::new(batch.schema().as_ref().clone().with_metadata(metadata));
        let batch = batch.with_schema(schema).map_err(|e| DatasetError::Arrow {
            path: path.clone(),
            source: e,
        })?;
        write_table(&path, &batch)?;

        let PairsInfo {
            sampled,
            written,
            total,
        } = info;
        summary = RelateSummary {
            images: classes.rows.len() as u64,
            classes: classes.names.len() as u64,
            groups: classes.groups.len() as u64,
            pairs_total: total,
            pairs_written: written,
            pairs_sampled: sampled,
        };
        debug_assert_eq!(summary.pairs_total, pair_counts(&relations));
        ctx.set_summary(serde_json::to_value(&summary).unwrap_or_default());
        Ok(())
    })?;
    let summary = outcome.summary_or(summary);
    Ok((outcome, summary))
}
