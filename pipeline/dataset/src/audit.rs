//! The `audit` stage: a report of a dataset's relationships a user can check by hand —
//! sequence types, classes and groups, the class relation matrix, pair counts, conflicts,
//! anomalies, and (where the simulator logged it) how classes line up with true states.
//! Written as Markdown and JSON under `audit/`, and printed.

use std::collections::{BTreeMap, HashMap, HashSet};
use std::fmt::Write as _;
use std::path::Path;

use serde::{Deserialize, Serialize};
use unbolt_run::{Input, ParamError, Params, RunDir, Stage, StageContext, layout, write_atomic};
use unbolt_schemas::{
    ClassRelationRow, ClassRow, EpisodeRow, GroundTruthRow, ImageRow, ObservationKind, Relation,
    StepRow, Symbol,
};

use crate::relations::pair_counts;
use crate::{DatasetError, for_each_batch, read_rows};

/// The stage's name.
pub const AUDIT_STAGE: &str = layout::stage::AUDIT;
/// Where the report goes, relative to the run directory.
pub const AUDIT_DIR: &str = layout::AUDIT.path;

/// The audit's findings (also `audit/report.json`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct AuditReport {
    /// Episodes.
    pub episodes: u64,
    /// Images.
    pub images: u64,
    /// Episodes per sequence type.
    pub sequence_types: BTreeMap<String, u64>,
    /// Images per class (suffix).
    pub images_per_class: BTreeMap<String, u64>,
    /// Images per group ("TYPE@position").
    pub images_per_group: BTreeMap<String, u64>,
    /// Class pair → relation (suffix_a, suffix_b, relation).
    pub class_relations: Vec<(String, String, String)>,
    /// Image pairs per relation.
    pub pair_counts: BTreeMap<String, u64>,
    /// Class pairs that would be both inclusive and exclusive.
    pub conflicts: Vec<(String, String)>,
    /// Episodes that retried a primitive, per sequence type.
    pub repeated_primitives: BTreeMap<String, u64>,
    /// Actions in the steps table that are not one of the five primitives: always empty,
    /// since such a table no longer reads (kept so the report keeps its layout).
    pub unknown_primitives: BTreeMap<String, u64>,
    /// Image steps whose image is not in the images table.
    pub missing_images: u64,
    /// Episodes that did not reach s2.
    pub incomplete_episodes: u64,
    /// Per class: true state ("aligned+clear", …) → images; empty without ground truth.
    pub truth_by_class: BTreeMap<String, BTreeMap<String, u64>>,
    /// Images whose class's majority true state is theirs, over all images with truth.
    pub class_purity: Option<f64>,
}

/// The audit has no parameters; its manifest records `{}`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct AuditParams {}

impl Params for AuditParams {
    fn check(&self) -> Result<(), ParamError> {
        Ok(())
    }
}

/// The `audit` stage: `dataset/` and `relations/` → `audit/report.md` and
/// `audit/report.json`. Its manifest's summary is empty: the report is its output (read
/// it back with [`read_report`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Audit {
    params: AuditParams,
}

impl Audit {
    /// The stage.
    pub fn new() -> Self {
        Self::default()
    }
}

impl Stage for Audit {
    type Params = AuditParams;
    type Summary = ();
    type Error = DatasetError;
    const NAME: &'static str = AUDIT_STAGE;
    const VERSION: u32 = 1;

    fn params(&self) -> &AuditParams {
        &self.params
    }

    fn inputs(&self) -> Vec<Input> {
        vec![
            Input::Artifact(layout::DATASET),
            Input::Artifact(layout::RELATIONS),
        ]
    }

    fn outputs(&self) -> Vec<layout::Artifact> {
        vec![layout::AUDIT]
    }

    fn run(&self, ctx: &mut StageContext) -> Result<(), DatasetError> {
        let input = |a: layout::Artifact| ctx.input(a.path);
        let episodes: Vec<EpisodeRow> = ctx.read_rows(layout::EPISODES)?;
        let steps: Vec<StepRow> = ctx.read_rows(layout::STEPS)?;
        let classes: Vec<ClassRow> = ctx.read_rows(layout::CLASSES)?;
        let class_rel: Vec<ClassRelationRow> = ctx.read_rows(layout::CLASS_RELATIONS)?;
        let truth_path = input(layout::GROUND_TRUTH);
        let truth = if truth_path.exists() {
            Some(read_rows::<GroundTruthRow>(&truth_path)?)
        } else {
            None
        };
        let image_ids = image_ids(&input(layout::IMAGES))?;
        let report = build(
            &episodes,
            &steps,
            &classes,
            &class_rel,
            truth.as_deref(),
            &image_ids,
        );
        let json = serde_json::to_vec_pretty(&report).map_err(DatasetError::EncodeReport)?;
        write_atomic(
            ctx.output(layout::AUDIT.join(REPORT_MD))?,
            render(&report).as_bytes(),
        )?;
        write_atomic(ctx.output(layout::AUDIT.join(REPORT_JSON))?, &json)?;
        Ok(())
    }
}

/// The report's Markdown, in `audit/`.
const REPORT_MD: &str = "report.md";
/// The report's JSON, in `audit/`.
const REPORT_JSON: &str = "report.json";

/// Only the ids of the images table: the pixels are not needed.
fn image_ids(images: &Path) -> Result<HashSet<u64>, DatasetError> {
    let mut ids: HashSet<u64> = HashSet::new();
    for_each_batch(images, |b| -> Result<(), DatasetError> {
        let column = b
            .column_by_name(unbolt_schemas::column::<ImageRow>("image_id"))
            .and_then(|c| c.as_any().downcast_ref::<arrow::array::UInt64Array>())
            .ok_or_else(|| DatasetError::File {
                path: images.to_path_buf(),
                problem: "no image_id column".into(),
            })?;
        ids.extend(column.values().iter().copied());
        Ok(())
    })?;
    Ok(ids)
}

/// The report the audit wrote in `run`, and its Markdown.
pub fn read_report(run: &RunDir) -> Result<(AuditReport, String), DatasetError> {
    let read = |name: &str| {
        let path = run.path(layout::AUDIT.join(name));
        std::fs::read(&path)
            .map_err(|e| DatasetError::io(&path, e))
            .map(|bytes| (path, bytes))
    };
    let (_, md) = read(REPORT_MD)?;
    let (path, json) = read(REPORT_JSON)?;
    let report = serde_json::from_slice(&json)
        .map_err(|source| DatasetError::DecodeReport { path, source })?;
    Ok((report, String::from_utf8_lossy(&md).into_owned()))
}

fn truth_label(t: &GroundTruthRow) -> String {
    format!(
        "{}+{}",
        if t.aligned { "aligned" } else { "misaligned" },
        if t.blocked { "blocked" } else { "clear" }
    )
}

/// Computes the report from the tables.
pub fn build(
    episodes: &[EpisodeRow],
    steps: &[StepRow],
    classes: &[ClassRow],
    class_rel: &[ClassRelationRow],
    truth: Option<&[GroundTruthRow]>,
    image_ids: &HashSet<u64>,
) -> AuditReport {
    let mut r = AuditReport {
        episodes: episodes.len() as u64,
        images: classes.len() as u64,
        ..AuditReport::default()
    };
    for e in episodes {
        *r.sequence_types
            .entry(e.sequence_type.to_string())
            .or_default() += 1;
        if e.sequence_type.has_repeats() {
            *r.repeated_primitives
                .entry(e.sequence_type.to_string())
                .or_default() += 1;
        }
        if e.final_symbol != Symbol::S2 {
            r.incomplete_episodes += 1;
        }
    }
    for c in classes {
        *r.images_per_class.entry(c.suffix.clone()).or_default() += 1;
        *r.images_per_group
            .entry(format!("{}@{}", c.sequence_type, c.position))
            .or_default() += 1;
    }
    for rel in class_rel {
        r.class_relations.push((
            rel.suffix_a.clone(),
            rel.suffix_b.clone(),
            rel.relation.name().to_owned(),
        ));
        if rel.class_a == rel.class_b && rel.relation == Relation::Exclusive {
            r.conflicts
                .push((rel.suffix_a.clone(), rel.suffix_b.clone()));
        }
    }
    r.pair_counts = pair_counts(class_rel);
    for s in steps {
        if s.observation == ObservationKind::Image
            && !s.image_id.is_some_and(|id| image_ids.contains(&id))
        {
            r.missing_images += 1;
        }
    }
    if let Some(truth) = truth {
        r.truth_by_class = truth_by_class(classes, truth);
        r.class_purity = class_purity(&r.truth_by_class);
    }
    r
}

/// Per class: true state → images.
fn truth_by_class(
    classes: &[ClassRow],
    truth: &[GroundTruthRow],
) -> BTreeMap<String, BTreeMap<String, u64>> {
    let by_step: HashMap<(&str, u32), &GroundTruthRow> = truth
        .iter()
        .map(|t| ((t.episode_id.as_str(), t.step), t))
        .collect();
    let mut by_class: BTreeMap<String, BTreeMap<String, u64>> = BTreeMap::new();
    for c in classes {
        if let Some(t) = by_step.get(&(c.episode_id.as_str(), c.step)) {
            *by_class
                .entry(c.suffix.clone())
                .or_default()
                .entry(truth_label(t))
                .or_default() += 1;
        }
    }
    by_class
}

/// Images in their class's majority true state, over all images with truth.
fn class_purity(by_class: &BTreeMap<String, BTreeMap<String, u64>>) -> Option<f64> {
    let total: u64 = by_class.values().flat_map(|m| m.values()).sum();
    let majority: u64 = by_class
        .values()
        .map(|m| m.values().copied().max().unwrap_or(0))
        .sum();
    (total > 0).then(|| majority as f64 / total as f64)
}

fn table(out: &mut String, header: &[&str], rows: impl IntoIterator<Item = Vec<String>>) {
    let mut table = unbolt_schemas::MarkdownTable::new(header.iter().copied());
    for row in rows {
        table.row(row);
    }
    out.push_str(&table.render());
    out.push('\n');
}

fn name(suffix: &str) -> String {
    if suffix.is_empty() {
        "∅".to_owned()
    } else {
        suffix.to_owned()
    }
}

/// The report as Markdown.
pub fn render(r: &AuditReport) -> String {
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# Dataset audit\n\n{} episodes, {} images.\n",
        r.episodes, r.images
    );
    render_counts(&mut md, r);
    render_relations(&mut md, r);
    render_anomalies(&mut md, r);
    render_truth(&mut md, r);
    md
}

/// Episodes per sequence type, images per class and per group.
fn render_counts(md: &mut String, r: &AuditReport) {
    md.push_str("## Episodes per sequence type\n\n");
    table(
        md,
        &["sequence type", "episodes"],
        r.sequence_types
            .iter()
            .map(|(t, n)| vec![t.clone(), n.to_string()]),
    );
    md.push_str("## Images per class\n\nAn image's class is the action sequence that follows it in its demonstration.\n\n");
    table(
        md,
        &["class", "images"],
        r.images_per_class
            .iter()
            .map(|(c, n)| vec![name(c), n.to_string()]),
    );
    md.push_str("## Images per group\n\nA group is (sequence type, position); the position is the image's step.\n\n");
    table(
        md,
        &["group", "images"],
        r.images_per_group
            .iter()
            .map(|(g, n)| vec![g.clone(), n.to_string()]),
    );
}

/// The class relation matrix, image pairs per relation, and conflicts.
fn render_relations(md: &mut String, r: &AuditReport) {
    md.push_str("## Class relation matrix\n\nI inclusive (same class), E exclusive (seen at different positions of one demonstration), · independent.\n\n");
    let names: Vec<&String> = r.images_per_class.keys().collect();
    let rel: HashMap<(&str, &str), &str> = r
        .class_relations
        .iter()
        .flat_map(|(a, b, x)| {
            [
                ((a.as_str(), b.as_str()), x.as_str()),
                ((b.as_str(), a.as_str()), x.as_str()),
            ]
        })
        .collect();
    let mut header = vec!["".to_owned()];
    header.extend(names.iter().map(|n| name(n)));
    let header_refs: Vec<&str> = header.iter().map(String::as_str).collect();
    table(
        md,
        &header_refs,
        names.iter().map(|a| {
            let mut row = vec![name(a)];
            row.extend(names.iter().map(|b| {
                match rel.get(&(a.as_str(), b.as_str())).copied() {
                    Some("inclusive") => "I",
                    Some("exclusive") => "E",
                    _ => "·",
                }
                .to_owned()
            }));
            row
        }),
    );
    md.push_str("## Image pairs per relation\n\nExact counts, from class sizes (no pair is enumerated).\n\n");
    table(
        md,
        &["relation", "image pairs"],
        r.pair_counts
            .iter()
            .map(|(k, n)| vec![k.clone(), n.to_string()]),
    );
    md.push_str("## Inclusive and exclusive at once\n\n");
    if r.conflicts.is_empty() {
        md.push_str(
            "None. Classes are suffixes, and the suffixes of two positions of one demonstration differ in length, so no class \
             is exclusive with itself; had one been, exclusive would have won over inclusive.\n\n",
        );
    } else {
        table(
            md,
            &["class", "class", "resolved as"],
            r.conflicts
                .iter()
                .map(|(a, b)| vec![name(a), name(b), "exclusive".into()]),
        );
    }
}

/// Retries, unknown primitives, missing images, incomplete episodes.
fn render_anomalies(md: &mut String, r: &AuditReport) {
    md.push_str("## Anomalies\n\n");
    let repeated: u64 = r.repeated_primitives.values().sum();
    let unknown: u64 = r.unknown_primitives.values().sum();
    table(
        md,
        &["anomaly", "count", "detail"],
        [
            vec![
                "episodes with a retried primitive".into(),
                repeated.to_string(),
                fmt_map(&r.repeated_primitives),
            ],
            vec![
                "unknown primitives".into(),
                unknown.to_string(),
                fmt_map(&r.unknown_primitives),
            ],
            vec![
                "image steps without their image".into(),
                r.missing_images.to_string(),
                String::new(),
            ],
            vec![
                "episodes that did not reach s2".into(),
                r.incomplete_episodes.to_string(),
                String::new(),
            ],
        ],
    );
}

/// Classes against the simulator's true states, when it logged them.
fn render_truth(md: &mut String, r: &AuditReport) {
    md.push_str("## Classes against the simulator's true states\n\n");
    let Some(purity) = r.class_purity else {
        md.push_str("No ground truth in this dataset.\n");
        return;
    };
    let states = [
        "aligned+clear",
        "aligned+blocked",
        "misaligned+clear",
        "misaligned+blocked",
    ];
    let mut header = vec!["class"];
    header.extend(states);
    table(
        md,
        &header,
        r.truth_by_class.iter().map(|(c, m)| {
            let mut row = vec![name(c)];
            row.extend(
                states
                    .iter()
                    .map(|s| m.get(*s).copied().unwrap_or(0).to_string()),
            );
            row
        }),
    );
    let _ = writeln!(
        md,
        "Class purity (images in their class's majority true state): {:.3}",
        purity
    );
}

fn fmt_map(m: &BTreeMap<String, u64>) -> String {
    m.iter()
        .map(|(k, v)| format!("{k} {v}"))
        .collect::<Vec<_>>()
        .join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;
    use unbolt_schemas::Primitive;

    fn step(ep: &str, step: u32, action: Option<Primitive>, image: Option<u64>) -> StepRow {
        StepRow {
            episode_id: ep.into(),
            step,
            action,
            observation: if image.is_some() {
                ObservationKind::Image
            } else {
                ObservationKind::Symbol
            },
            symbol: None,
            image_id: image,
            log_time_ns: 0,
        }
    }

    #[test]
    fn the_manifest_records_an_empty_config_and_no_summary_as_before() {
        assert_eq!(
            serde_json::to_value(AuditParams::default()).unwrap(),
            serde_json::json!({})
        );
        // The stage's summary type reads the manifest's null and writes null again: a
        // summary with fields would refuse the null of the manifests written before.
        fn through_null<T: Serialize + serde::de::DeserializeOwned>() -> serde_json::Value {
            let summary: T = serde_json::from_value(serde_json::Value::Null).unwrap();
            serde_json::to_value(summary).unwrap()
        }
        assert_eq!(
            through_null::<<Audit as Stage>::Summary>(),
            serde_json::Value::Null
        );
    }

    #[test]
    fn anomalies_are_counted() {
        let episodes = vec![EpisodeRow {
            episode_id: "e".into(),
            source_file: "f".into(),
            scenario: "robot".into(),
            seed: None,
            episode_index: None,
            sigma_mm: None,
            requested_type: None,
            sequence_type: "AMMI".parse().unwrap(),
            num_steps: 5,
            num_images: 3,
            final_symbol: Symbol::S1,
            start_time_ns: 0,
        }];
        let steps = vec![
            step("e", 0, None, None),
            step("e", 1, Some(Primitive::Approach), Some(1)),
            step("e", 2, Some(Primitive::Mate), Some(2)),
            step("e", 3, Some(Primitive::Mate), Some(3)),
        ];
        let ids: HashSet<u64> = [1, 2].into_iter().collect();
        let r = build(&episodes, &steps, &[], &[], None, &ids);
        assert_eq!(r.repeated_primitives["AMMI"], 1);
        assert!(r.unknown_primitives.is_empty());
        assert_eq!(r.missing_images, 1);
        assert_eq!(r.incomplete_episodes, 1);
        assert!(r.class_purity.is_none());
        let md = render(&r);
        assert!(md.contains("| unknown primitives | 0 |  |"), "{md}");
    }
}
