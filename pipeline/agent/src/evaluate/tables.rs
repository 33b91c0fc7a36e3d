//! Stages that put finished experiments side by side, each with its own output under
//! `eval/` and its own manifest (so they are up to date, or not, like every stage):
//!
//! - `evaluate <experiment> --compare OTHER`: this run's result minus another result of
//!   the same experiment, in `eval/<experiment>-compare/compare.md`;
//! - `evaluate ablation`: the static experiment of this run beside the same experiment
//!   of a run trained as a plain β-VAE (α = 0), in `eval/ablation/summary.md`.
//!
//! Neither runs an episode: they read the summaries the experiments wrote.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use unbolt_run::layout::{self, Artifact, EVAL};
use unbolt_run::{Input, ParamError, Params, Stage, StageContext, ensure, read_json};
use unbolt_schemas::{EvalSummary, MarkdownTable};
use unbolt_symbols::Operators;

use super::Experiment;
use crate::AgentError;
use crate::execute::Policy;

/// The file an experiment's summary is in, inside its directory.
const SUMMARY_JSON: &str = "summary.json";

/// What a comparison is of: the experiment, the other result (a run directory or a
/// `summary.json`) and the names the table gives the two.
#[derive(Debug, Clone, Serialize)]
pub struct CompareParams {
    /// The experiment compared.
    pub experiment: Experiment,
    /// The other result: a run directory, or an experiment's `summary.json`.
    pub other: PathBuf,
    /// How the table names this run and the other.
    pub names: (String, String),
}

impl CompareParams {
    /// The other result's `summary.json`: inside a run directory, at the experiment's
    /// place; else the file given.
    pub fn other_summary(&self) -> PathBuf {
        if self.other.is_dir() {
            self.other
                .join(self.experiment.artifact().path)
                .join(SUMMARY_JSON)
        } else {
            self.other.clone()
        }
    }
}

impl Params for CompareParams {
    fn check(&self) -> Result<(), ParamError> {
        let summary = self.other_summary();
        ensure(summary.is_file(), "--compare", || {
            format!("{} is not a file", summary.display())
        })
    }
}

/// The figures the comparison's manifest keeps (the table is in `compare.md`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CompareSummary {
    /// The conditions both results have.
    pub conditions: usize,
    /// The Markdown table.
    pub markdown: String,
}

/// `evaluate <experiment> --compare OTHER` as a stage.
pub struct CompareStage {
    params: CompareParams,
}

impl CompareStage {
    /// The comparison `params` describes.
    pub fn new(params: CompareParams) -> Self {
        Self { params }
    }
}

/// `eval/<experiment>-compare`: the comparison's output.
pub fn compare_artifact(experiment: Experiment) -> Artifact {
    let path = match experiment {
        Experiment::Static => "eval/static-compare",
        Experiment::KSweep => "eval/k-sweep-compare",
        Experiment::Dynamic => "eval/dynamic-compare",
    };
    Artifact::new(layout::stage::EVALUATE, path)
}

impl Stage for CompareStage {
    type Params = CompareParams;
    type Summary = CompareSummary;
    type Error = AgentError;
    const NAME: &'static str = layout::stage::EVALUATE;
    const VERSION: u32 = 1;

    fn manifest_name(&self) -> std::borrow::Cow<'static, str> {
        format!("{}-{}-compare", Self::NAME, self.params.experiment.name()).into()
    }

    fn command(&self) -> std::borrow::Cow<'static, str> {
        format!("{} {} --compare", Self::NAME, self.params.experiment.name()).into()
    }

    fn params(&self) -> &CompareParams {
        &self.params
    }

    fn inputs(&self) -> Vec<Input> {
        vec![
            self.params.experiment.artifact().into(),
            Input::external(self.params.other_summary()),
        ]
    }

    fn outputs(&self) -> Vec<Artifact> {
        vec![compare_artifact(self.params.experiment)]
    }

    fn run(&self, ctx: &mut StageContext) -> Result<CompareSummary, AgentError> {
        let experiment = self.params.experiment;
        let ours: EvalSummary =
            read_json(&ctx.input(Path::new(experiment.artifact().path).join(SUMMARY_JSON)))?;
        let other_path = self.params.other_summary();
        let theirs: EvalSummary = read_json(&other_path)?;
        if theirs.experiment != ours.experiment {
            return Err(AgentError::Run {
                path: other_path,
                problem: format!("is a {} result, not {}", theirs.experiment, ours.experiment),
            });
        }
        let (a, b) = (&self.params.names.0, &self.params.names.1);
        let markdown = super::compare(&ours, &theirs, (a, b));
        let out = ctx.output(Path::new(compare_artifact(experiment).path).join("compare.md"))?;
        unbolt_run::write_atomic(&out, markdown.as_bytes())?;
        let ours_policy = Policy::Ours.name();
        let conditions = match (ours.rates.get(ours_policy), theirs.rates.get(ours_policy)) {
            (Some(x), Some(y)) => x.keys().filter(|c| y.contains_key(*c)).count(),
            _ => 0,
        };
        Ok(CompareSummary {
            conditions,
            markdown,
        })
    }
}

/// What the ablation table is made from: the configured relation loss weight and the
/// plain β-VAE run (`<run-dir>/ablation-alpha0`).
#[derive(Debug, Clone, Serialize)]
pub struct AblationParams {
    /// α of this run (`train.loss.alpha`).
    pub alpha: f64,
    /// The run trained with α = 0.
    pub plain_run: PathBuf,
}

impl Params for AblationParams {
    fn check(&self) -> Result<(), ParamError> {
        ensure(self.alpha > 0.0, "train.loss.alpha", || {
            format!(
                "is {}: the ablation compares a relation loss with none, so α must be positive",
                self.alpha
            )
        })
    }
}

/// The figures the ablation's manifest keeps (the table is in `summary.md`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct AblationSummary {
    /// The number of states the plain β-VAE's clustering found.
    pub k_plain: usize,
    /// Our overall success over all types, %.
    pub ours_overall: f64,
    /// The plain β-VAE's, %.
    pub plain_overall: f64,
    /// The Markdown table.
    pub markdown: String,
}

/// `eval/ablation`: the ablation's output.
pub const ABLATION: Artifact = Artifact::new(layout::stage::EVALUATE, "eval/ablation");

/// `evaluate ablation`'s table as a stage: run after both static experiments.
pub struct AblationStage {
    params: AblationParams,
}

impl AblationStage {
    /// The table for `params`.
    pub fn new(params: AblationParams) -> Self {
        Self { params }
    }

    fn plain_summary(&self) -> PathBuf {
        self.params
            .plain_run
            .join(Experiment::Static.artifact().path)
            .join(SUMMARY_JSON)
    }

    fn plain_operators(&self) -> PathBuf {
        self.params.plain_run.join(layout::OPERATORS_FILE.path)
    }
}

impl Stage for AblationStage {
    type Params = AblationParams;
    type Summary = AblationSummary;
    type Error = AgentError;
    const NAME: &'static str = layout::stage::EVALUATE;
    const VERSION: u32 = 1;

    fn manifest_name(&self) -> std::borrow::Cow<'static, str> {
        format!("{}-ablation", Self::NAME).into()
    }

    fn command(&self) -> std::borrow::Cow<'static, str> {
        format!("{} ablation", Self::NAME).into()
    }

    fn params(&self) -> &AblationParams {
        &self.params
    }

    fn inputs(&self) -> Vec<Input> {
        vec![
            Experiment::Static.artifact().into(),
            Input::external(self.plain_summary()),
            Input::external(self.plain_operators()),
        ]
    }

    fn outputs(&self) -> Vec<Artifact> {
        vec![ABLATION]
    }

    fn run(&self, ctx: &mut StageContext) -> Result<AblationSummary, AgentError> {
        let ours: EvalSummary = read_json(
            &ctx.input(Path::new(Experiment::Static.artifact().path).join(SUMMARY_JSON)),
        )?;
        let plain: EvalSummary = read_json(&self.plain_summary())?;
        let k_plain = Operators::load(&self.plain_operators())?.space().k;
        let markdown = ablation_table(self.params.alpha, &ours, &plain, k_plain);
        let out = ctx.output(EVAL.join("ablation/summary.md"))?;
        unbolt_run::write_atomic(&out, markdown.as_bytes())?;
        let overall = |s: &EvalSummary| overall_rates(s, "summary").overall;
        Ok(AblationSummary {
            k_plain,
            ours_overall: overall(&ours),
            plain_overall: overall(&plain),
            markdown,
        })
    }
}

/// Our policy's rates for sequence type `t` (zero where the summary has none).
fn overall_rates(s: &EvalSummary, t: &str) -> unbolt_schemas::Rates {
    s.rates
        .get(Policy::Ours.name())
        .and_then(|r| r.get(t))
        .cloned()
        .unwrap_or_default()
}

/// The ablation's Markdown table: ours against the plain β-VAE per type.
fn ablation_table(alpha: f64, ours: &EvalSummary, plain: &EvalSummary, k_plain: usize) -> String {
    let mut table = MarkdownTable::new([
        "type",
        "episodes",
        "ours first %",
        "ours overall %",
        "plain VAE first %",
        "plain VAE overall %",
        "plain VAE k",
    ]);
    for t in ["AI", "API", "AMI", "APMI", "summary"] {
        let (x, y) = (overall_rates(ours, t), overall_rates(plain, t));
        table.row([
            t.to_owned(),
            x.episodes.to_string(),
            format!("{:.1}", x.first),
            format!("{:.1}", x.overall),
            format!("{:.1}", y.first),
            format!("{:.1}", y.overall),
            k_plain.to_string(),
        ]);
    }
    format!(
        "# Ablation: the relation loss (α = {alpha}) against a plain β-VAE (α = 0), static environment\n\n{table}"
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_tables_outputs_are_evaluates_and_apart_from_the_experiments() {
        let experiments = [Experiment::Static, Experiment::KSweep, Experiment::Dynamic];
        for e in experiments {
            let c = compare_artifact(e);
            assert_eq!(c.made_by, layout::stage::EVALUATE);
            assert_eq!(c.path, format!("{}-compare", e.artifact().path));
            assert!(experiments.iter().all(|x| x.artifact() != c));
        }
        assert!(experiments.iter().all(|x| x.artifact() != ABLATION));
    }

    #[test]
    fn a_comparison_needs_the_other_summary() {
        let dir = tempfile::tempdir().unwrap();
        let params = |experiment, other: &Path| CompareParams {
            experiment,
            other: other.to_path_buf(),
            names: ("a".into(), "b".into()),
        };
        let missing = params(Experiment::Static, dir.path());
        let e = missing.check().unwrap_err();
        assert!(e.reason.contains("eval/static/summary.json"), "{e}");
        let file = dir.path().join("summary.json");
        std::fs::write(&file, "{}").unwrap();
        assert!(params(Experiment::Dynamic, &file).check().is_ok());
    }

    #[test]
    fn the_ablation_needs_a_relation_loss_to_take_away() {
        let params = |alpha| AblationParams {
            alpha,
            plain_run: PathBuf::from("x"),
        };
        assert!(params(10.0).check().is_ok());
        assert_eq!(params(0.0).check().unwrap_err().key, "train.loss.alpha");
    }
}
