//! Closed-loop execution, the pre-programmed baseline and the evaluation experiments
//! (paper §4.3 and §5, Algorithm 2; docs/design.md §5).
//!
//! - `grounding`: camera image → μ → distribution over states, with the run's encoder
//!   and operators (checked to belong together);
//! - `execute`: one episode in the simulator, ours or the baseline, every step recorded
//!   (`episode`: the episode in progress, step by step);
//! - `imitation`: the behaviour-cloning baseline's episode (`unbolt imitate`'s policy);
//! - `evaluate`: the static, k-sweep and dynamic experiments as stages writing eval/.

mod cell;
mod episode;
mod episode_model;
mod evaluate;
mod execute;
mod following;
mod grounding;
mod imitation;

use std::path::PathBuf;

use unbolt_run::{Classify, Failure};

pub use cell::{Cell, CellFault, FaultKind, SimulatedCell};
pub use evaluate::{
    ABLATION, AblationParams, AblationStage, AblationSummary, CompareParams, CompareStage,
    CompareSummary, Condition, CurveParams, CurveSummary, EvalConfig, EvalParams, EvalSummary,
    EvaluateStage, Experiment, Intervals, LEARNING_CURVE, Label, LearningCurveStage, OperatorsFor,
    Rates, TraceHook, compare, compare_artifact, difference_95, point_dir, rates, wilson_95,
};
pub use execute::{
    BeliefRecord, CellRun, EpisodeTrace, ExecParams, Goal, LoopResponse, Policy, StepRecord,
    TruthRecord, run_episode, run_in_cell,
};
pub use grounding::{Ground, Grounder, Grounding};
pub use imitation::{Imitate, Imitator, run_imitation_episode};

/// What can go wrong while acting.
#[derive(Debug, thiserror::Error)]
pub enum AgentError {
    /// The symbolic side (operators, planner).
    #[error(transparent)]
    Symbols(#[from] unbolt_symbols::SymbolsError),
    /// The encoder (boxed: the error is large).
    #[error(transparent)]
    Learn(Box<unbolt_learn::LearnError>),
    /// The simulator.
    #[error(transparent)]
    Sim(#[from] unbolt_sim::SimError),
    /// The belief's filter does not fit the operators' state space.
    #[error(transparent)]
    Belief(#[from] unbolt_belief::FilterError),
    /// A value of `[execute]` that makes no sense.
    #[error(transparent)]
    Param(#[from] unbolt_run::ParamError),
    /// Reading or writing a table, a JSON file or the run directory.
    #[error(transparent)]
    Artifact(#[from] unbolt_run::ArtifactError),
    /// A file of the run that cannot be used.
    #[error("{}: {problem}", path.display())]
    Run {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        problem: String,
    },
    /// The cell could not run a primitive or show what followed it.
    #[error("the cell: {0}")]
    Cell(#[from] CellFault),
    /// A camera image that cannot be used.
    #[error("camera image: {0}")]
    Image(String),
    /// An episode's trace could not be recorded (the evaluation's trace hook failed).
    #[error("recording the trace of {episode}: {problem}")]
    Trace {
        /// The episode.
        episode: String,
        /// What the hook reported.
        problem: String,
    },
}

unbolt_run::artifact_sources!(AgentError);

impl From<unbolt_learn::LearnError> for AgentError {
    fn from(e: unbolt_learn::LearnError) -> Self {
        Self::Learn(Box::new(e))
    }
}

impl Classify for AgentError {
    fn failure(&self) -> Failure {
        match self {
            Self::Symbols(e) => e.failure(),
            Self::Artifact(e) => e.failure(),
            Self::Sim(unbolt_sim::SimError::Param { .. }) | Self::Param(_) => Failure::BadConfig,
            Self::Learn(e) => e.failure(),
            Self::Run { .. } | Self::Cell(_) => Failure::BadInput,
            Self::Sim(_) | Self::Image(_) | Self::Trace { .. } | Self::Belief(_) => {
                Failure::Internal
            }
        }
    }
}
