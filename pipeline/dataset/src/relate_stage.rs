//! The `relate` stage: `dataset/` → `relations/` (classes, class relations, pairs).

use std::collections::{BTreeMap, HashMap};
use unbolt_schemas::params;

use serde::{Deserialize, Serialize};
use unbolt_run::{Input, ParamError, Params, Stage, StageContext, layout};
use unbolt_schemas::{ClassRelationRow, EpisodeRow, PairRow, Relation, SequenceType, StepRow};

use crate::relations::{
    Classes, PairsInfo, Retries, class_relations, classify, pair_counts, pairs,
};
use crate::{DatasetError, read_rows};

/// The stage's name.
pub const RELATE_STAGE: &str = layout::stage::RELATE;
/// Bumped when the relation tables change for the same dataset.
pub const RELATE_STAGE_VERSION: u32 = 1;
/// Where the stage writes, relative to the run directory.
pub const RELATIONS_DIR: &str = layout::RELATIONS.path;
/// Metadata key on `relations/pairs`: "true" when the table is a stratified sample.
pub const META_PAIRS_SAMPLED: &str = "unbolt.pairs_sampled";

params! {
    /// The `[relate]` config table.
    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    pub struct RelateParams in "relate" {
        /// Up to this many image pairs, `pairs` holds every pair; above it, a stratified sample of
        /// cap/3 per relation.
        pub pairs_cap: u64 = 1_000_000,
        /// Seed of the sample.
        pub seed: u64 = 0,
        /// What a retried primitive (MMID, PPMID, …) does to an image's class (the paper's is
        /// distinct).
        pub retries: Retries = Retries::default(),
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

/// What decides the relation tables, as recorded in the manifest: `{"relate": {…}}`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct RelateConfig {
    /// `[relate]`.
    pub relate: RelateParams,
}

impl Params for RelateConfig {
    fn check(&self) -> Result<(), ParamError> {
        let per_relation = Relation::ALL.len() as u64;
        unbolt_run::ensure(
            self.relate.pairs_cap >= per_relation,
            "relate.pairs_cap",
            || {
                format!(
                    "must be at least {per_relation} (a sample holds cap/{per_relation} pairs per relation), got {}",
                    self.relate.pairs_cap
                )
            },
        )
    }
}

/// The `relate` stage: `dataset/` steps and episodes → `relations/`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Relate {
    params: RelateConfig,
}

impl Relate {
    /// The stage with these parameters.
    pub fn new(params: RelateConfig) -> Self {
        Self { params }
    }
}

impl Stage for Relate {
    type Params = RelateConfig;
    type Summary = RelateSummary;
    type Error = DatasetError;
    const NAME: &'static str = RELATE_STAGE;
    const VERSION: u32 = RELATE_STAGE_VERSION;

    fn params(&self) -> &RelateConfig {
        &self.params
    }

    fn inputs(&self) -> Vec<Input> {
        vec![
            Input::Artifact(layout::STEPS),
            Input::Artifact(layout::EPISODES),
        ]
    }

    fn outputs(&self) -> Vec<layout::Artifact> {
        vec![layout::RELATIONS]
    }

    fn run(&self, ctx: &mut StageContext) -> Result<RelateSummary, DatasetError> {
        let steps_path = ctx.input(layout::STEPS.path);
        let steps = read_rows::<StepRow>(&steps_path)?;
        let episodes: Vec<EpisodeRow> = ctx.read_rows(layout::EPISODES)?;
        let types: HashMap<String, SequenceType> = episodes
            .into_iter()
            .map(|e| (e.episode_id, e.sequence_type))
            .collect();
        let classes = classify(&steps, &types, self.params.relate.retries);
        if classes.rows.is_empty() {
            return Err(DatasetError::File {
                path: steps_path,
                problem: "the dataset has no images to relate".into(),
            });
        }
        let relations = class_relations(&classes);
        let params = &self.params.relate;
        let (pair_rows, info) = pairs(&classes, &relations, params.pairs_cap, params.seed);
        write_tables(ctx, &classes, &relations, &pair_rows, info.sampled)?;
        debug_assert_eq!(info.total, pair_counts(&relations));
        let PairsInfo {
            sampled,
            written,
            total,
        } = info;
        Ok(RelateSummary {
            images: classes.rows.len() as u64,
            classes: classes.names.len() as u64,
            groups: classes.groups.len() as u64,
            pairs_total: total,
            pairs_written: written,
            pairs_sampled: sampled,
        })
    }
}

/// Writes classes, class relations and pairs (marked as a sample or not).
fn write_tables(
    ctx: &StageContext,
    classes: &Classes,
    relations: &[ClassRelationRow],
    pair_rows: &[PairRow],
    sampled: bool,
) -> Result<(), DatasetError> {
    ctx.write_rows(layout::CLASSES, &classes.rows, ())?;
    ctx.write_rows(layout::CLASS_RELATIONS, relations, ())?;
    Ok(unbolt_run::write_table_with_metadata(
        &ctx.output(layout::PAIRS.path)?,
        pair_rows,
        (),
        &[(META_PAIRS_SAMPLED, sampled.to_string())],
    )?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_manifest_records_every_relate_value() {
        let before: serde_json::Value = serde_json::from_str(
            r#"{"relate": {"pairs_cap": 1000000, "seed": 0, "retries": "collapsed"}}"#,
        )
        .unwrap();
        assert_eq!(
            serde_json::to_value(RelateConfig::default()).unwrap(),
            before
        );
    }

    #[test]
    fn a_cap_below_one_pair_per_relation_is_refused() {
        for (cap, ok) in [(0, false), (2, false), (3, true), (1_000_000, true)] {
            let config = RelateConfig {
                relate: RelateParams {
                    pairs_cap: cap,
                    ..RelateParams::default()
                },
            };
            match config.check() {
                Ok(()) => assert!(ok, "cap {cap} accepted"),
                Err(e) => {
                    assert!(!ok, "cap {cap} refused: {e}");
                    assert_eq!(e.key, "relate.pairs_cap");
                }
            }
        }
    }
}
