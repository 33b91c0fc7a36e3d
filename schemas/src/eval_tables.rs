//! The evaluation's table: one row per executed episode (`eval/<experiment>/episodes.parquet`).

use std::sync::Arc;

use arrow::array::{ArrayRef, BooleanArray, Float64Array, RecordBatch, StringArray, UInt32Array};
use arrow::datatypes::{DataType, Field, SchemaRef};

use crate::columns::{TableError, batch, bools, f64s, opt_str, required, schema, strings, u32s};

/// One evaluated episode.
#[derive(Debug, Clone, PartialEq)]
pub struct EvalEpisodeRow {
    /// static, k-sweep, dynamic.
    pub experiment: String,
    /// ours or baseline.
    pub policy: String,
    /// static, bolt-shift or obstacle.
    pub scenario: String,
    /// The condition: the static type (AI, …) or the σ as text.
    pub condition: String,
    /// The scenario's σ (mm), 0 for static episodes.
    pub sigma_mm: f64,
    /// Number of clusters of the operators used (0 for the baseline).
    pub k: u32,
    /// The simulator's episode id.
    pub episode_id: String,
    /// Goal reached.
    pub success: bool,
    /// Reached with the first plan.
    pub first_success: bool,
    /// Reached after re-planning.
    pub rectified_success: bool,
    /// Reached with no redundant primitive.
    pub rigorous_success: bool,
    /// Primitives executed.
    pub actions: u32,
    /// The true minimal number of primitives.
    pub minimal_actions: u32,
    /// Re-plans.
    pub replans: u32,
    /// Plans below the goal threshold.
    pub below_threshold_plans: u32,
    /// The planner found no plan.
    pub no_plan: bool,
}

const STRINGS: [&str; 5] = [
    "experiment",
    "policy",
    "scenario",
    "condition",
    "episode_id",
];
const FLAGS: [&str; 5] = [
    "success",
    "first_success",
    "rectified_success",
    "rigorous_success",
    "no_plan",
];
const COUNTS: [&str; 5] = [
    "k",
    "actions",
    "minimal_actions",
    "replans",
    "below_threshold_plans",
];

impl EvalEpisodeRow {
    /// The table's name.
    pub const TABLE: &'static str = "eval_episodes";

    fn strings(&self) -> [&str; 5] {
        [
            &self.experiment,
            &self.policy,
            &self.scenario,
            &self.condition,
            &self.episode_id,
        ]
    }
    fn flags(&self) -> [bool; 5] {
        [
            self.success,
            self.first_success,
            self.rectified_success,
            self.rigorous_success,
            self.no_plan,
        ]
    }
    fn counts(&self) -> [u32; 5] {
        [
            self.k,
            self.actions,
            self.minimal_actions,
            self.replans,
            self.below_threshold_plans,
        ]
    }

    /// The Arrow schema.
    pub fn schema() -> SchemaRef {
        let mut fields: Vec<Field> = STRINGS
            .iter()
            .map(|c| Field::new(*c, DataType::Utf8, false))
            .collect();
        fields.push(Field::new("sigma_mm", DataType::Float64, false));
        fields.extend(
            FLAGS
                .iter()
                .map(|c| Field::new(*c, DataType::Boolean, false)),
        );
        fields.extend(
            COUNTS
                .iter()
                .map(|c| Field::new(*c, DataType::UInt32, false)),
        );
        schema(Self::TABLE, fields)
    }

    /// Rows to a batch.
    pub fn to_batch(rows: &[Self]) -> Result<RecordBatch, TableError> {
        let mut columns: Vec<ArrayRef> = (0..5)
            .map(|i| {
                Arc::new(StringArray::from_iter_values(
                    rows.iter().map(|r| r.strings()[i]),
                )) as ArrayRef
            })
            .collect();
        columns.push(Arc::new(Float64Array::from_iter_values(
            rows.iter().map(|r| r.sigma_mm),
        )));
        columns.extend((0..5).map(|i| {
            Arc::new(BooleanArray::from(
                rows.iter().map(|r| r.flags()[i]).collect::<Vec<_>>(),
            )) as ArrayRef
        }));
        columns.extend((0..5).map(|i| {
            Arc::new(UInt32Array::from_iter_values(
                rows.iter().map(|r| r.counts()[i]),
            )) as ArrayRef
        }));
        batch(Self::TABLE, Self::schema(), columns)
    }

    /// A batch back to rows.
    pub fn from_batch(b: &RecordBatch) -> Result<Vec<Self>, TableError> {
        let t = Self::TABLE;
        let s: Vec<&StringArray> = STRINGS
            .iter()
            .map(|c| strings(b, t, c))
            .collect::<Result<_, _>>()?;
        let sigma = f64s(b, t, "sigma_mm")?;
        let f: Vec<&BooleanArray> = FLAGS
            .iter()
            .map(|c| bools(b, t, c))
            .collect::<Result<_, _>>()?;
        let n: Vec<&UInt32Array> = COUNTS
            .iter()
            .map(|c| u32s(b, t, c))
            .collect::<Result<_, _>>()?;
        (0..b.num_rows())
            .map(|i| {
                let text = |k: usize| required(opt_str(s[k], i), t, STRINGS[k], i);
                Ok(Self {
                    experiment: text(0)?,
                    policy: text(1)?,
                    scenario: text(2)?,
                    condition: text(3)?,
                    episode_id: text(4)?,
                    sigma_mm: sigma.value(i),
                    success: f[0].value(i),
                    first_success: f[1].value(i),
                    rectified_success: f[2].value(i),
                    rigorous_success: f[3].value(i),
                    no_plan: f[4].value(i),
                    k: n[0].value(i),
                    actions: n[1].value(i),
                    minimal_actions: n[2].value(i),
                    replans: n[3].value(i),
                    below_threshold_plans: n[4].value(i),
                })
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eval_rows_round_trip() {
        let row = EvalEpisodeRow {
            experiment: "static".into(),
            policy: "ours".into(),
            scenario: "static".into(),
            condition: "AMI".into(),
            sigma_mm: 0.0,
            k: 4,
            episode_id: "static-s1-e000001".into(),
            success: true,
            first_success: false,
            rectified_success: true,
            rigorous_success: false,
            actions: 5,
            minimal_actions: 3,
            replans: 1,
            below_threshold_plans: 0,
            no_plan: false,
        };
        let rows = vec![
            row.clone(),
            EvalEpisodeRow {
                policy: "baseline".into(),
                k: 0,
                ..row
            },
        ];
        assert_eq!(
            EvalEpisodeRow::from_batch(&EvalEpisodeRow::to_batch(&rows).unwrap()).unwrap(),
            rows
        );
    }
}
