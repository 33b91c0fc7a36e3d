//! The `[evaluate]` config table: seeds, episode counts, the k values and σ of the
//! paper's experiments.
//!
//! Evaluation seeds have two roles. Variants are compared, and defaults chosen, on the
//! tuning seeds (`evaluate.tuning_seeds`); the report seed (the default of
//! `evaluate.seed`) is never used to choose anything, so the figures reported on it
//! were not tuned on the episodes they count.

use serde::{Deserialize, Serialize};
use unbolt_run::{ParamError, Params, ensure};
use unbolt_schemas::{Valid, params};

params! {
    /// The `[evaluate]` config table.
    #[derive(Debug, Clone, PartialEq)]
    pub struct EvalParams in "evaluate" {
        /// Seed of the evaluation episodes. The default is the report seed, on which nothing is
        /// chosen; a seed of the demonstrations (`simulate.seed`) is refused.
        pub seed: u64 = 3000,
        /// The tuning seeds: the evaluation seeds on which variants are compared and defaults
        /// chosen (`--set evaluate.seed=1000`). A result on one of them is labelled "tuning", any
        /// other "report".
        pub tuning_seeds: Vec<u64> = vec![1000, 2000],
        /// Episodes of the static experiment (types drawn with sim.scenario.static_mix); the
        /// default is about the paper's 3004.
        pub static_episodes: usize = 3000; valid: Valid::AtLeast(1.0),
        /// Static episodes per k in the k sweep.
        pub k_sweep_episodes: usize = 400; valid: Valid::AtLeast(1.0),
        /// k values of the k sweep.
        pub k_sweep: Vec<usize> = (2..=8).collect(),
        /// Episodes per σ in the dynamic experiment.
        pub dynamic_episodes: usize = 200; valid: Valid::AtLeast(1.0),
        /// σ of the bolt shift (mm).
        pub bolt_shift_sigmas_mm: Vec<f64> = vec![0.5, 1.0, 2.0, 3.0, 4.0],
        /// σ of the obstacle position around the bolt (mm).
        pub obstacle_sigmas_mm: Vec<f64> = vec![5.0, 10.0, 15.0, 20.0, 25.0],
        /// Also run the behaviour-cloning policy (`unbolt imitate`'s `imitation/`) on every
        /// episode of the static and dynamic experiments, beside ours and the baseline.
        pub imitation: bool = false,
    }
}

/// The role of an evaluation seed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SeedRole {
    /// One of `evaluate.tuning_seeds`: variants were compared on it.
    Tuning,
    /// Any other seed: nothing was chosen on it.
    Report,
}

unbolt_schemas::vocabulary!(SeedRole {
    Tuning => "tuning": "one of evaluate.tuning_seeds, on which variants are compared",
    Report => "report": "a seed nothing was chosen on",
});

impl EvalParams {
    /// The role of `evaluate.seed`.
    pub fn seed_role(&self) -> SeedRole {
        if self.tuning_seeds.contains(&self.seed) {
            SeedRole::Tuning
        } else {
            SeedRole::Report
        }
    }
}

impl Params for EvalParams {
    fn check(&self) -> Result<(), ParamError> {
        self.check_declared()?;
        ensure(
            !(self.k_sweep.is_empty() || self.k_sweep.contains(&0)),
            "evaluate.k_sweep",
            || format!("needs k values >= 1, got {:?}", self.k_sweep),
        )?;
        for (key, sigmas) in [
            ("evaluate.bolt_shift_sigmas_mm", &self.bolt_shift_sigmas_mm),
            ("evaluate.obstacle_sigmas_mm", &self.obstacle_sigmas_mm),
        ] {
            for s in sigmas {
                ensure(s.is_finite() && *s >= 0.0, key, || {
                    format!("σ must be finite and >= 0, got {s}")
                })?;
            }
        }
        Ok(())
    }
}
