//! The paper's experiments (§5; docs/design.md §5) as one stage per experiment, each writing
//! `eval/<experiment>/`: the episodes table, a Markdown and JSON summary with the
//! paper's figures beside ours, and a PNG plot. Evaluation episodes use
//! `evaluate.seed`, disjoint from the seed of the training demonstrations
//! (`simulate.seed`).
//!
//! - static: Table 2 (AI, API, AMI, APMI and the summary; first, rectified, overall SR);
//! - k-sweep: first and overall SR vs k (Fig. 5b), with the run's encoder and operators
//!   learned again for every k;
//! - dynamic: SSR and RSR vs σ for bolt shift and for obstacles, ours vs the baseline
//!   (Fig. 4).
//!
//! `experiments` says what each experiment runs and runs it; `report` turns the rows
//! into the summary and the plot.

mod experiments;
mod learning_curve;
mod report;
mod tables;

use std::borrow::Cow;
use std::path::{Path, PathBuf};

use indicatif::ProgressBar;
use serde::Serialize;
use unbolt_run::layout::{self, EPISODES, EVAL, LATENTS, MODEL, OPERATORS, STEPS};
use unbolt_run::{Input, ParamError, Params, RunDir, Sharding, Stage, StageContext};
use unbolt_schemas::{EpisodeRow, EvalEpisodeRow, Table, read_rows};
use unbolt_sim::{SimError, SimParams};
use unbolt_symbols::{GmmParams, PlannerParams};

pub use experiments::{Condition, Experiment, Label, OperatorsFor};
pub use learning_curve::{
    CurveParams, CurveSummary, LEARNING_CURVE, LearningCurveStage, point_dir,
};
pub use report::{compare, rates};
pub use tables::{
    ABLATION, AblationParams, AblationStage, AblationSummary, CompareParams, CompareStage,
    CompareSummary, compare_artifact,
};
pub use unbolt_params::EvalParams;
pub use unbolt_schemas::{EvalSummary, Intervals, Rates, difference_95, wilson_95};

use crate::AgentError;
use crate::execute::{EpisodeTrace, ExecParams};
use crate::grounding::Grounder;

/// What an experiment runs with, recorded in its manifest as `{"evaluate", "execute",
/// "plan", "sim", "gmm", "seed"}` (the experiment itself names the manifest).
#[derive(Debug, Clone, Serialize)]
pub struct EvalConfig {
    /// The experiment.
    #[serde(skip)]
    pub experiment: Experiment,
    /// The `[evaluate]` table.
    pub evaluate: EvalParams,
    /// Execution (`[execute]`).
    pub execute: ExecParams,
    /// Planning (`[plan]`).
    pub plan: PlannerParams,
    /// The simulator (`[sim]`), before each condition sets its scenario.
    pub sim: SimParams,
    /// The GMM settings used to learn operators for other k (`[cluster.gmm]`).
    pub gmm: GmmParams,
    /// The seed of those GMMs (`cluster.seed`).
    pub seed: u64,
}

/// A simulator parameter's error, named by its config key.
pub(crate) fn sim_param_error(e: SimError) -> ParamError {
    match e {
        SimError::Param { name, reason } => ParamError::new(name, reason),
        other => ParamError::new("sim", other.to_string()),
    }
}

impl Params for EvalConfig {
    fn check(&self) -> Result<(), ParamError> {
        self.evaluate.check()?;
        self.gmm
            .check()
            .map_err(|e| e.into_param_error("cluster.gmm"))?;
        self.conditions().map(|_| ())
    }
}

/// What `EvaluateStage::with_trace` takes: called with each of our episodes and the
/// grounder.
pub type TraceHook<'a> = dyn Fn(&EpisodeTrace, &Grounder) -> Result<(), String> + 'a;

/// One experiment as a stage: its config, the run whose encoder and operators it uses,
/// where the encoder runs, a hook for our episodes, and the bar it reports progress on
/// (one step per episode index; the caller clears it). Sharded, shard I of N runs a
/// contiguous part of the experiment's episodes in their fixed order (condition, episode)
/// and reports on them alone; the gather joins the shards' rows in shard order, which
/// is the order of one run, and reports on them all.
pub struct EvaluateStage<'a> {
    params: EvalConfig,
    run: &'a RunDir,
    device: tch::Device,
    on_trace: Option<&'a TraceHook<'a>>,
    progress: &'a ProgressBar,
    jobs: usize,
    sharding: Option<Sharding>,
}

impl<'a> EvaluateStage<'a> {
    /// The experiment `params.experiment` on `run`'s encoder and operators.
    pub fn new(
        run: &'a RunDir,
        params: EvalConfig,
        device: tch::Device,
        progress: &'a ProgressBar,
    ) -> Self {
        Self {
            params,
            run,
            device,
            on_trace: None,
            progress,
            jobs: 1,
            sharding: None,
        }
    }

    /// The same experiment as one shard, or as the gather of the shards.
    pub fn sharded(mut self, sharding: Option<Sharding>) -> Self {
        self.sharding = sharding;
        self
    }

    /// The rows: the episodes run here (all, or a shard's), or the shards' joined.
    fn rows(&self, ctx: &StageContext) -> Result<Vec<EvalEpisodeRow>, AgentError> {
        match self.sharding {
            None => self.run_conditions(&self.params.conditions()?),
            Some(Sharding::Part(shard)) => {
                let conditions = experiments::shard_of(self.params.conditions()?, shard)?;
                self.run_conditions(&conditions)
            }
            Some(Sharding::Gather { .. }) => {
                let mut rows = Vec::new();
                for shard in ctx.shards() {
                    let table = shard.root.join(self.dir()).join(EvalEpisodeRow::PATH);
                    rows.extend(read_rows::<EvalEpisodeRow>(&table)?);
                }
                Ok(rows)
            }
        }
    }

    /// Runs the episodes on `jobs` workers (each with its own encoder, one libtorch
    /// thread each); the rows are the same as with one, in the same order, since every
    /// episode is seeded by its index alone. With a trace hook episodes run one after
    /// another (the hook sees them in order).
    pub fn with_jobs(mut self, jobs: usize) -> Self {
        self.jobs = jobs.max(1);
        self
    }

    /// Calls `hook` with every episode our policy runs (e.g. to record traces in
    /// Rerun); an error stops the experiment.
    pub fn with_trace(mut self, hook: &'a TraceHook<'a>) -> Self {
        self.on_trace = Some(hook);
        self
    }

    /// `eval/<experiment>/`.
    fn dir(&self) -> PathBuf {
        EVAL.join(self.params.experiment.name())
    }
}

impl Stage for EvaluateStage<'_> {
    type Params = EvalConfig;
    type Summary = EvalSummary;
    type Error = AgentError;
    const NAME: &'static str = layout::stage::EVALUATE;
    const VERSION: u32 = 1;

    fn manifest_name(&self) -> Cow<'static, str> {
        Cow::Owned(format!("{}-{}", Self::NAME, self.params.experiment.name()))
    }

    fn command(&self) -> Cow<'static, str> {
        Cow::Owned(format!("{} {}", Self::NAME, self.params.experiment.name()))
    }

    fn sharding(&self) -> Option<Sharding> {
        self.sharding
    }

    fn params(&self) -> &EvalConfig {
        &self.params
    }

    fn inputs(&self) -> Vec<Input> {
        let mut inputs = vec![OPERATORS.into(), MODEL.into()];
        if self.params.evaluate.imitation && self.params.experiment != Experiment::KSweep {
            inputs.push(layout::IMITATION.into());
        }
        if self.params.experiment == Experiment::KSweep {
            // Operators for every k are learned again from the latents and the
            // demonstrations; the other experiments use the run's operators only.
            inputs.push(LATENTS.into());
            inputs.push(STEPS.into());
        }
        inputs
    }

    fn outputs(&self) -> Vec<layout::Artifact> {
        vec![self.params.experiment.artifact()]
    }

    fn run(&self, ctx: &mut StageContext) -> Result<EvalSummary, AgentError> {
        refuse_demonstration_seed(self.run, &self.params.evaluate)?;
        let rows = self.rows(ctx)?;
        let dir = self.dir();
        unbolt_run::write_table(&ctx.output(dir.join(EvalEpisodeRow::PATH))?, &rows, ())?;
        let summary = self.params.experiment.report(
            &rows,
            &ctx.output(dir.join("plot.png"))?,
            self.params.plan.mode,
        )?;
        write_file(
            &ctx.output(dir.join("summary.md"))?,
            summary.markdown.as_bytes(),
        )?;
        unbolt_run::write_json(&ctx.output(dir.join("summary.json"))?, &summary)?;
        Ok(summary)
    }
}

/// Refuses an evaluation seed that is also a seed of the run's demonstrations
/// (`dataset/episodes.parquet`): episode i under one seed is the same episode whether
/// it is recorded or evaluated, so those episodes would be evaluated on what was learned
/// from them. A run without a dataset (operators and model copied from elsewhere) has
/// nothing to compare with.
fn refuse_demonstration_seed(run: &RunDir, evaluate: &EvalParams) -> Result<(), AgentError> {
    let seed = evaluate.seed;
    let path = run.path(EPISODES.rel());
    if !path.exists() {
        tracing::warn!(
            "{} is missing: cannot check that evaluate.seed {seed} is not a seed of the demonstrations",
            path.display()
        );
        return Ok(());
    }
    let episodes = read_rows::<EpisodeRow>(&path)?;
    if episodes.iter().any(|e| e.seed == Some(seed)) {
        return Err(AgentError::Param(ParamError::new(
            "evaluate.seed",
            format!(
                "{seed} is also the seed of demonstrations in {}: the evaluation would repeat the episodes learned from; choose another seed (the report seed is {}, the tuning seeds {:?})",
                path.display(),
                EvalParams::default().seed,
                evaluate.tuning_seeds
            ),
        )));
    }
    Ok(())
}

fn write_file(path: &Path, bytes: &[u8]) -> Result<(), AgentError> {
    std::fs::write(path, bytes).map_err(unbolt_run::ArtifactError::write(path))?;
    Ok(())
}

/// A config of `experiment` with `evaluate` and the defaults otherwise.
#[cfg(test)]
fn test_config(experiment: Experiment, evaluate: EvalParams) -> EvalConfig {
    EvalConfig {
        experiment,
        evaluate,
        execute: ExecParams::default(),
        plan: PlannerParams::default(),
        sim: SimParams::default(),
        gmm: GmmParams::default(),
        seed: 0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config(experiment: Experiment) -> EvalConfig {
        test_config(experiment, EvalParams::default())
    }

    #[test]
    fn regression_manifest_config_is_unchanged() {
        // What the closure API recorded, for every experiment.
        let recorded = serde_json::json!({
            "evaluate": EvalParams::default(), "execute": ExecParams::default(),
            "plan": PlannerParams::default(), "sim": SimParams::default(),
            "gmm": GmmParams::default(), "seed": 0,
        });
        for experiment in [Experiment::Static, Experiment::KSweep, Experiment::Dynamic] {
            assert_eq!(serde_json::to_value(config(experiment)).unwrap(), recorded);
        }
        assert_eq!(
            recorded["evaluate"],
            serde_json::json!({
                "seed": 3000, "tuning_seeds": [1000, 2000], "static_episodes": 3000, "k_sweep_episodes": 400,
                "k_sweep": [2, 3, 4, 5, 6, 7, 8], "dynamic_episodes": 200,
                "bolt_shift_sigmas_mm": [0.5, 1.0, 2.0, 3.0, 4.0],
                "obstacle_sigmas_mm": [5.0, 10.0, 15.0, 20.0, 25.0],
                // Since the behaviour-cloning baseline: an experiment recorded before it
                // runs once more, with the same rows.
                "imitation": false,
            })
        );
    }

    #[test]
    fn params_are_checked_and_name_their_key() {
        let key = |c: EvalConfig| c.check().unwrap_err().key;
        for experiment in [Experiment::Static, Experiment::KSweep, Experiment::Dynamic] {
            assert!(config(experiment).check().is_ok());
        }
        let mut c = config(Experiment::Static);
        c.evaluate.k_sweep_episodes = 0;
        assert_eq!(key(c), "evaluate.k_sweep_episodes");
        let mut c = config(Experiment::KSweep);
        c.evaluate.k_sweep = vec![3, 0];
        assert_eq!(key(c), "evaluate.k_sweep");
        let mut c = config(Experiment::Dynamic);
        c.evaluate.obstacle_sigmas_mm = vec![f64::NAN];
        assert_eq!(key(c), "evaluate.obstacle_sigmas_mm");
        let mut c = config(Experiment::Static);
        c.plan.max_depth = 0;
        assert_eq!(key(c), "plan.max_depth");
        let mut c = config(Experiment::Static);
        c.sim.camera.resolution_px = 1;
        assert_eq!(key(c), "sim.camera.resolution_px");
    }

    #[test]
    fn manifests_are_named_by_experiment_and_only_the_k_sweep_reads_latents_and_steps() {
        let run = RunDir::new("run");
        let bar = ProgressBar::hidden();
        let stage = |e| EvaluateStage::new(&run, config(e), tch::Device::Cpu, &bar);
        let s = stage(Experiment::KSweep);
        assert_eq!(s.manifest_name(), "evaluate-k-sweep");
        assert_eq!(s.outputs(), [Experiment::KSweep.artifact()]);
        assert!(s.inputs().contains(&Input::Artifact(STEPS)));
        assert!(s.inputs().contains(&Input::Artifact(LATENTS)));
        for experiment in [Experiment::Static, Experiment::Dynamic] {
            assert_eq!(
                stage(experiment)
                    .inputs()
                    .iter()
                    .map(Input::path)
                    .collect::<Vec<_>>(),
                ["operators", "model"].map(PathBuf::from)
            );
        }
    }
}
