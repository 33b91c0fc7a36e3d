//! The configuration file: one TOML table per stage, each with documented defaults, so
//! that an empty file (or none) means "all defaults". Unknown keys are errors, so a typo
//! cannot silently fall back to a default.

use std::path::Path;

use anyhow::Context;
use serde::{Deserialize, Serialize};

/// Every stage's parameters.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    /// Topic names of demonstration logs (`[topics]`), shared by simulate and ingest.
    pub topics: unbolt_schemas::Topics,
    /// The simulator (`[sim.world]`, `[sim.primitives]`, `[sim.camera]`,
    /// `[sim.scenario]`, `[sim.recorder]`), shared by simulate, execute and evaluate.
    pub sim: unbolt_sim::SimParams,
    /// The simulate stage (`[simulate]`).
    pub simulate: unbolt_sim::SimulateParams,
    /// The ingest stage (`[ingest]`, `[ingest.image]`).
    pub ingest: unbolt_dataset::IngestParams,
    /// The relate stage (`[relate]`).
    pub relate: unbolt_dataset::RelateParams,
    /// The train stage (`[train]`, `[train.loss]`, `[train.jitter]`, `[train.arch]`).
    pub train: unbolt_learn::TrainParams,
    /// The embed stage (`[embed]`).
    pub embed: unbolt_learn::EmbedParams,
    /// The cluster stage (`[cluster]`, `[cluster.gmm]`).
    pub cluster: unbolt_symbols::ClusterParams,
    /// The planner (`[plan]`): depth, KL smoothing, goal and deviation ε, pruning.
    pub plan: unbolt_symbols::PlannerParams,
    /// Execution (`[execute]`): goal and step budget.
    pub execute: unbolt_agent::ExecParams,
    /// The experiments (`[evaluate]`).
    pub evaluate: unbolt_agent::EvalParams,
}

impl Config {
    /// Reads `path`, or the defaults when there is none.
    pub fn load(path: Option<&Path>) -> anyhow::Result<Self> {
        let Some(path) = path else {
            return Ok(Self::default());
        };
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("reading config {}", path.display()))?;
        toml::from_str(&text).with_context(|| format!("config {} is not valid", path.display()))
    }

    /// The configuration as TOML.
    pub fn to_toml(&self) -> anyhow::Result<String> {
        toml::to_string_pretty(self).context("rendering the configuration as TOML")
    }
}
