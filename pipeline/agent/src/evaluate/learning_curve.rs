//! `evaluate learning-curve`: how ours and the behaviour-cloning baseline do against the
//! number of demonstrations they learned from.
//!
//! Each point is a run directory of its own, `learning-curve/n<N>/` inside the run,
//! taken through the learning stages and both experiments by the command (so each of
//! its stages is skipped when up to date, and a point already run is not run again).
//! This stage only reads what the points wrote: it gathers their rates and learning
//! times into `eval/learning-curve/` (`summary.json`, `summary.md`, `curve.png`).
//! The curve's data, table and plot are unbolt-schemas' (`LearningCurve`,
//! `curve_table`, `curve_plot`), so `report tables` shows the same without the network.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use unbolt_run::layout::{self, Artifact};
use unbolt_run::{Input, ParamError, Params, Stage, StageContext, ensure, read_json};
use unbolt_schemas::{
    CURVE_CELLS, CurvePoint, CurveRates, EvalSummary, LearningCurve, Rates, curve_plot,
    curve_table, dynamic_condition_sigma, findings,
};
use unbolt_sim::ScenarioKind;

use super::Experiment;
use crate::AgentError;
use crate::execute::Policy;

/// `eval/learning-curve`: the stage's output.
pub const LEARNING_CURVE: Artifact = Artifact::new(layout::stage::EVALUATE, "eval/learning-curve");

/// The stages whose time counts as learning ours (from the demonstrations' relations to
/// the operators).
const OURS_LEARNING: [&str; 4] = [
    layout::stage::TRAIN,
    layout::stage::EMBED,
    layout::stage::CLUSTER,
    layout::stage::OPERATORS,
];

/// Where the point of `demonstrations` lives, relative to the run directory.
pub fn point_dir(demonstrations: u64) -> PathBuf {
    PathBuf::from(format!("learning-curve/n{demonstrations}"))
}

/// What the curve is gathered from: the demonstration counts, and the run directory
/// the points are in.
#[derive(Debug, Clone, Serialize)]
pub struct CurveParams {
    /// The demonstration counts (`learning_curve.demonstrations`).
    pub demonstrations: Vec<u64>,
    /// The run directory holding `learning-curve/` (not recorded: the inputs are, by
    /// hash).
    #[serde(skip)]
    pub root: PathBuf,
}

impl CurveParams {
    /// The files of the point of `n` the curve reads: both experiments' summaries and
    /// the manifests of the stages it times.
    fn point_files(&self, n: u64) -> Vec<PathBuf> {
        let dir = self.root.join(point_dir(n));
        let run = unbolt_run::RunDir::new(&dir);
        let mut files = vec![
            dir.join(Experiment::Static.artifact().path)
                .join("summary.json"),
            dir.join(Experiment::Dynamic.artifact().path)
                .join("summary.json"),
        ];
        let timed = OURS_LEARNING
            .iter()
            .chain(&[layout::stage::SIMULATE, layout::stage::IMITATE]);
        files.extend(timed.map(|s| run.manifest_path(s)));
        files
    }
}

impl Params for CurveParams {
    fn check(&self) -> Result<(), ParamError> {
        for n in &self.demonstrations {
            for file in self.point_files(*n) {
                ensure(file.is_file(), "learning_curve.demonstrations", || {
                    format!(
                        "the point of {n} demonstrations has no {}: run `unbolt evaluate learning-curve` without --gather (or its shards) first",
                        file.display()
                    )
                })?;
            }
        }
        Ok(())
    }
}

/// What the stage's manifest keeps.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CurveSummary {
    /// The curve.
    pub curve: LearningCurve,
    /// The Markdown table.
    pub markdown: String,
}

/// `evaluate learning-curve`'s gathering of its points, as a stage.
pub struct LearningCurveStage {
    params: CurveParams,
}

impl LearningCurveStage {
    /// The curve over `params`' points.
    pub fn new(params: CurveParams) -> Self {
        Self { params }
    }
}

impl Stage for LearningCurveStage {
    type Params = CurveParams;
    type Summary = CurveSummary;
    type Error = AgentError;
    const NAME: &'static str = layout::stage::EVALUATE;
    const VERSION: u32 = 1;

    fn manifest_name(&self) -> std::borrow::Cow<'static, str> {
        format!("{}-learning-curve", Self::NAME).into()
    }

    fn command(&self) -> std::borrow::Cow<'static, str> {
        format!("{} learning-curve", Self::NAME).into()
    }

    fn params(&self) -> &CurveParams {
        &self.params
    }

    fn inputs(&self) -> Vec<Input> {
        self.params
            .demonstrations
            .iter()
            .flat_map(|n| self.params.point_files(*n))
            .map(Input::external)
            .collect()
    }

    fn outputs(&self) -> Vec<Artifact> {
        vec![LEARNING_CURVE]
    }

    fn run(&self, ctx: &mut StageContext) -> Result<CurveSummary, AgentError> {
        let mut points = Vec::new();
        let mut seeds: Option<(u64, u64)> = None;
        for n in &self.params.demonstrations {
            let dir = self.params.root.join(point_dir(*n));
            let (point, point_seeds) = read_point(&dir, *n)?;
            if let Some(first) = seeds.filter(|s| *s != point_seeds) {
                return Err(AgentError::Run {
                    path: dir,
                    problem: format!(
                        "was evaluated on seed {} from demonstrations of simulate seed {}, the first point on {} from {}: a curve has one of each",
                        point_seeds.0, point_seeds.1, first.0, first.1
                    ),
                });
            }
            seeds = Some(point_seeds);
            points.push(point);
        }
        let (evaluate_seed, simulate_seed) = seeds.unwrap_or_default();
        let curve = LearningCurve {
            evaluate_seed,
            simulate_seed,
            points,
        };
        let markdown = format!(
            "# Learning curve: ours and behaviour cloning against the number of demonstrations\n\nEvaluation seed {evaluate_seed}; the demonstrations of simulate seed {simulate_seed}. {}\n\n{}\n{}",
            CURVE_CELLS,
            curve_table(&[&curve]).render(),
            findings(&[&curve])
        );
        let dir = Path::new(LEARNING_CURVE.path);
        let json = serde_json::to_vec_pretty(&curve).map_err(|e| AgentError::Run {
            path: dir.join("summary.json"),
            problem: format!("rendering the curve: {e}"),
        })?;
        unbolt_run::write_atomic(&ctx.output(dir.join("summary.json"))?, &json)?;
        unbolt_run::write_atomic(&ctx.output(dir.join("summary.md"))?, markdown.as_bytes())?;
        let png = unbolt_symbols::plot_curves("demonstrations", &curve_plot(&[&curve])).map_err(
            |problem| AgentError::Run {
                path: dir.join("curve.png"),
                problem: format!("drawing the plot: {problem}"),
            },
        )?;
        unbolt_run::write_atomic(&ctx.output(dir.join("curve.png"))?, &png)?;
        Ok(CurveSummary { curve, markdown })
    }
}

/// Reads the point in `dir` (of `n` demonstrations): its rates and learning times, and
/// the (evaluation, simulate) seeds it was made with.
fn read_point(dir: &Path, n: u64) -> Result<(CurvePoint, (u64, u64)), AgentError> {
    let run = unbolt_run::RunDir::new(dir);
    let manifest = |stage: &str| -> Result<unbolt_run::Manifest, AgentError> {
        let path = run.manifest_path(stage);
        run.manifest(stage)
            .map_err(|e| AgentError::Run {
                path: path.clone(),
                problem: e.to_string(),
            })?
            .ok_or(AgentError::Run {
                path,
                problem: "is missing".into(),
            })
    };
    let mut rates = BTreeMap::new();
    for experiment in [Experiment::Static, Experiment::Dynamic] {
        let path = dir.join(experiment.artifact().path).join("summary.json");
        let summary: EvalSummary = read_json(&path)?;
        for policy in [Policy::Ours, Policy::Imitation] {
            let Some(by_condition) = summary.rates.get(policy.name()) else {
                return Err(AgentError::Run {
                    path,
                    problem: format!(
                        "has no rates of the {} policy (the point's evaluation must run with evaluate.imitation)",
                        policy.name()
                    ),
                });
            };
            for (group, kept) in groups_of(experiment, by_condition) {
                rates
                    .entry(group.to_owned())
                    .or_insert_with(BTreeMap::new)
                    .insert(policy.name().to_owned(), kept);
            }
        }
    }
    let simulate = manifest(layout::stage::SIMULATE)?;
    let count = |key: &str| simulate.summary[key].as_u64().unwrap_or(0);
    let secs = |stages: &[&str]| -> Result<f64, AgentError> {
        stages
            .iter()
            .map(|s| manifest(s).map(|m| m.duration_secs))
            .sum()
    };
    let evaluated = manifest(&format!("{}-static", layout::stage::EVALUATE))?;
    let evaluate_seed = evaluated.config["evaluate"]["seed"].as_u64().unwrap_or(0);
    let simulate_seed = simulate.config["simulate"]["seed"].as_u64().unwrap_or(0);
    let point = CurvePoint {
        demonstrations: n,
        demonstrations_kept: count("episodes_written"),
        images: count("images"),
        ours_learning_secs: secs(&OURS_LEARNING)?,
        imitation_learning_secs: secs(&[layout::stage::IMITATE])?,
        rates,
    };
    Ok((point, (evaluate_seed, simulate_seed)))
}

/// An experiment's rates as the curve keeps them: the static summary, or each dynamic
/// scenario over its σ.
fn groups_of(
    experiment: Experiment,
    by_condition: &BTreeMap<String, Rates>,
) -> Vec<(&'static str, CurveRates)> {
    match experiment {
        Experiment::Dynamic => [ScenarioKind::BoltShift, ScenarioKind::Obstacle]
            .into_iter()
            .map(|s| {
                let sigmas = by_condition
                    .iter()
                    .filter(|(c, _)| dynamic_condition_sigma(c, s.name()).is_some())
                    .map(|(_, r)| r);
                (s.name(), CurveRates::pooled(sigmas))
            })
            .collect(),
        Experiment::Static | Experiment::KSweep => by_condition
            .get("summary")
            .map(|r| vec![("static", CurveRates::pooled([r]))])
            .unwrap_or_default(),
    }
}
