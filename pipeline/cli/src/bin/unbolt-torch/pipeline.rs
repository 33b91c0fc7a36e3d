//! The chains of stages that `demo` and `evaluate ablation` run, as lists: a stage is
//! named once here and run by the same code as its own subcommand.

use unbolt_agent::Experiment;

use unbolt::args::GlobalArgs;
use unbolt::config::Config;
use unbolt::stages;

/// One stage of a chain.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Step {
    /// `simulate`.
    Simulate,
    /// `ingest` of the run directory's raw/.
    Ingest,
    /// `relate`.
    Relate,
    /// `audit`, without printing the report.
    Audit,
    /// `train` (not resumed).
    Train,
    /// `embed`.
    Embed,
    /// `cluster`.
    Cluster,
    /// `operators`.
    Operators,
    /// `evaluate <experiment>`.
    Evaluate(Experiment),
}

/// What `unbolt demo` runs.
pub const DEMO: &[Step] = &[
    Step::Simulate,
    Step::Ingest,
    Step::Relate,
    Step::Audit,
    Step::Train,
    Step::Embed,
    Step::Cluster,
    Step::Operators,
    Step::Evaluate(Experiment::Static),
];

/// What the ablation runs again with α = 0 on a copy of the dataset and relations.
pub const LEARN_AND_EVALUATE: &[Step] = &[
    Step::Train,
    Step::Embed,
    Step::Cluster,
    Step::Operators,
    Step::Evaluate(Experiment::Static),
];

impl Step {
    /// Its subcommand.
    pub fn name(self) -> &'static str {
        match self {
            Self::Simulate => "simulate",
            Self::Ingest => "ingest",
            Self::Relate => "relate",
            Self::Audit => "audit",
            Self::Train => "train",
            Self::Embed => "embed",
            Self::Cluster => "cluster",
            Self::Operators => "operators",
            Self::Evaluate(_) => "evaluate",
        }
    }

    /// Runs it as its subcommand does on the defaults.
    pub fn run(self, global: &GlobalArgs, config: &Config) -> anyhow::Result<()> {
        match self {
            Self::Simulate => stages::simulate(global, config, None),
            Self::Ingest => stages::ingest(global, config, &[], None),
            Self::Relate => stages::relate(global, config),
            Self::Audit => stages::audit(global, false),
            Self::Train => crate::network::train(global, config, false),
            Self::Embed => crate::network::embed(global, config),
            Self::Cluster => stages::cluster(global, config),
            Self::Operators => stages::operators(global),
            Self::Evaluate(e) => crate::acting::evaluate(global, config, e, None, None),
        }
    }
}

/// Runs `steps` in order; the first failure stops the chain.
pub fn run_steps(steps: &[Step], global: &GlobalArgs, config: &Config) -> anyhow::Result<()> {
    steps.iter().try_for_each(|s| s.run(global, config))
}
