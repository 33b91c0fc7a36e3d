//! The `[execute.belief]` config table: how the episode's belief follows its
//! observations, and the filter's settings.

use serde::{Deserialize, Serialize};
use unbolt_run::ParamError;
use unbolt_schemas::{Valid, params};

/// What the episode plans from after each observation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum BeliefMode {
    /// The distribution of the last observation alone (the paper: each image grounded on
    /// its own).
    #[default]
    LastImage,
    /// The Bayes filter: the learned P^a predicts, the image's likelihood corrects.
    Filter,
}

unbolt_schemas::vocabulary!(BeliefMode {
    LastImage => "last-image": "the distribution of the last observation alone (the paper)",
    Filter => "filter": "a Bayes filter: the learned P^a predicts, the image's likelihood corrects",
});

/// What a prediction into ⊥ (a state and primitive never demonstrated) is taken to mean
/// when the filter predicts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum BottomRule {
    /// The primitive left the state as it was (a Mate from an aligned state, a Push with
    /// nothing to push).
    #[default]
    Stay,
    /// Nothing is known of where it went: the prior of the image states.
    Prior,
}

unbolt_schemas::vocabulary!(BottomRule {
    Stay => "stay": "an undemonstrated primitive left the state as it was",
    Prior => "prior": "nothing is known of where it went: the prior of the image states",
});

params! {
    /// The `[execute.belief]` config table.
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct BeliefParams in "execute.belief" {
        /// What the episode plans from after each observation: last-image (the PSG of the
        /// last observation, the paper) or filter (the Bayes filter over the learned P^a).
        pub mode: BeliefMode = BeliefMode::LastImage,
        /// τ in [0, 1]: how much the filter trusts the operators' prediction against the
        /// camera. Its prior is τ·(b·P^a) + (1 − τ)·π, π the states' prior; 0 is the PSG of
        /// the image alone.
        pub trust: f64 = 0.7; valid: Valid::Probability,
        /// What a prediction into ⊥ (a primitive never demonstrated from a state) means:
        /// stay (the state is unchanged) or prior (anywhere, by the states' prior).
        pub bottom: BottomRule = BottomRule::Stay,
        /// The exponent in [0, 1] of an unfamiliar image's likelihood (log p(μ) below the
        /// operators' floor): 1 weighs it as a familiar one, 0 makes it tell nothing.
        pub unfamiliar_weight: f64 = 0.5; valid: Valid::Probability,
    }
}

impl unbolt_run::Check for BeliefParams {
    type Error = ParamError;

    /// Validates the values.
    fn check(&self) -> Result<(), ParamError> {
        Ok(self.check_declared()?)
    }
}

#[cfg(test)]
mod tests {
    use unbolt_run::Check;

    use super::*;

    #[test]
    fn the_config_names_are_the_vocabulary() {
        unbolt_schemas::assert_serde_names::<BeliefMode>();
        unbolt_schemas::assert_serde_names::<BottomRule>();
    }

    #[test]
    fn trust_and_weight_are_shares() {
        assert!(BeliefParams::default().check().is_ok());
        for bad in [-0.1, 1.5, f64::NAN] {
            let p = BeliefParams {
                trust: bad,
                ..BeliefParams::default()
            };
            let err = p.check().unwrap_err().to_string();
            assert!(err.contains("execute.belief.trust"), "{err}");
            let p = BeliefParams {
                unfamiliar_weight: bad,
                ..BeliefParams::default()
            };
            let err = p.check().unwrap_err().to_string();
            assert!(err.contains("unfamiliar_weight"), "{err}");
        }
    }
}
