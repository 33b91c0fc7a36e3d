//! The evaluation's table: one row per executed episode, in `eval/<experiment>/`.

use crate::table::table;
use crate::{PerStep, Policy, Primitive};

table! {
    /// One evaluated episode.
    #[derive(Debug, Clone, PartialEq)]
    pub struct EvalEpisodeRow {
        const NAME = "eval_episodes";
        // Under `eval/<experiment>/`: the file name alone.
        const PATH = "episodes.parquet";
        /// static, k-sweep, dynamic.
        experiment: String,
        /// Who decided the primitives.
        policy: Policy,
        /// static, bolt-shift or obstacle.
        scenario: String,
        /// The condition: the static type (AI, …) or the σ as text.
        condition: String,
        /// The simulator's episode id.
        episode_id: String,
        /// The scenario's σ (mm), 0 for static episodes.
        sigma_mm: f64,
        /// Goal reached.
        success: bool,
        /// Reached with the first plan.
        first_success: bool,
        /// Reached after re-planning.
        rectified_success: bool,
        /// Reached with no unnecessary primitive (each one what the expert would have done
        /// in the true state it was taken in).
        rigorous_success: bool,
        /// Reached with no more primitives than the minimal sequence fixed after Approach.
        strict_rigorous_success: bool,
        /// The planner found no plan.
        no_plan: bool,
        /// Number of clusters of the operators used (0 for the baseline).
        k: u32,
        /// Primitives executed.
        actions: u32,
        /// Their letters in order, an unnecessary one in lower case: `APpMID` is an
        /// episode whose second Push was not needed.
        sequence: String,
        /// Primitives that were not necessary in the true state they were taken in.
        unnecessary_actions: u32,
        /// The true minimal number of primitives.
        minimal_actions: u32,
        /// Re-plans.
        replans: u32,
        /// Plans below the goal threshold.
        below_threshold_plans: u32,
        /// The step budget ran out before the goal.
        budget_exhausted: bool,
        /// Images grounded as unfamiliar (log p(μ) below the operators' floor).
        unfamiliar_images: u32,
        /// States whose camera reading the episode came to doubt (`execute.on_loop`).
        doubted_states: u32,
        /// Per step, the entropy (bits) of the belief the episode planned from after it
        /// (`execute.belief`): where the episode was unsure of the state. NaN at a step
        /// whose primitive has no learned P^a; empty for the baseline, which never looks.
        belief_entropy_bits: PerStep,
    }
}

impl EvalEpisodeRow {
    /// Whether the episode took `primitive` at least once where it was not necessary
    /// (its `sequence` holds the primitive's lower-case letter).
    pub fn took_unnecessary(&self, primitive: Primitive) -> bool {
        self.sequence.contains(primitive.marked_letter(false))
    }
}
