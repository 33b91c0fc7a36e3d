//! Closed-loop execution, the pre-programmed baseline and the evaluation experiments
//! (paper §4.3 and §5, Algorithm 2; DESIGN.md §5).
//!
//! - `grounding`: camera image → μ → distribution over states, with the run's encoder
//!   and operators (checked to belong together);
//! - `execute`: one episode in the simulator, ours or the baseline, every step recorded;
//! - `evaluate`: the static, k-sweep and dynamic experiments as stages writing eval/.

mod evaluate;
mod execute;
mod grounding;

use std::path::PathBuf;

pub use evaluate::{EvalContext, EvalParams, EvalSummary, Experiment, Rates, rates, run_evaluate};
pub use execute::{EpisodeTrace, ExecParams, Goal, Policy, StepRecord, TruthRecord, run_episode};
pub use grounding::{Ground, Grounder, Grounding};

/// What can go wrong while acting.
#[derive(Debug, thiserror::Error)]
pub enum AgentError {
    /// The symbolic side (operators, planner).
    #[error(transparent)]
    Symbols(#[from] unbolt_symbols::SymbolsError),
    /// The encoder.
    #[error(transparent)]
    Learn(#[from] unbolt_learn::LearnError),
    /// The simulator.
    #[error(transparent)]
    Sim(#[from] unbolt_sim::SimError),
    /// The run directory.
    #[error(transparent)]
    RunDir(#[from] unbolt_run::RunError),
    /// A table.
    #[error(transparent)]
    Table(#[from] unbolt_schemas::TableIoError),
    /// A file of the run that cannot be used.
    #[error("{}: {problem}", path.display())]
    Run {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        problem: String,
    },
    /// A camera image that cannot be used.
    #[error("camera image: {0}")]
    Image(String),
    /// A config value out of range.
    #[error("{name}: {reason}")]
    Param {
        /// The value's name.
        name: &'static str,
        /// What is wrong.
        reason: String,
    },
}
