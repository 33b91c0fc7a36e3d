//! The episode's belief as a Bayes filter over the learned model (docs/design.md §5,
//! "Belief tracking"): the operators' P^a predicts where a primitive took the state,
//! the camera's calibrated grounding corrects the prediction, and s1/s2 readings are
//! exact observations.
//!
//! b'(s') ∝ L(o | s') · m(s'), with the image's likelihood L(o | c) = PSG(c | o) / π(c)
//! (the calibrated posterior divided by the prior of the states the mixture was fitted
//! on) and the filter's prior m = τ · Σ_s P^a(s' | s) b(s) + (1 − τ) · π: τ is how much
//! the episode trusts the operators against the camera. τ = 0 gives the PSG of the image
//! alone (the paper's grounding); τ = 1 the prediction alone, corrected by the image.
//!
//! - `params`: the `[execute.belief]` config table and its check;
//! - `filter`: prediction (with the rule for ⊥), correction, and the record of one update.

mod filter;
mod params;

pub use filter::{Filter, FilterError, Update, entropy_bits};
pub use params::{BeliefMode, BeliefParams, BottomRule};
