//! The evaluation's table: one row per executed episode, in `eval/<experiment>/`.

use crate::table::table;
use crate::{Policy, Primitive, col};

table! {
    /// One evaluated episode.
    #[derive(Debug, Clone, PartialEq)]
    pub struct EvalEpisodeRow {
        const NAME = "eval_episodes";
        // Under `eval/<experiment>/`: the file name alone.
        const PATH = "episodes.parquet";
        /// static, k-sweep, dynamic.
        experiment: String = col::EXPERIMENT,
        /// Who decided the primitives.
        policy: Policy = col::POLICY,
        /// static, bolt-shift or obstacle.
        scenario: String = col::SCENARIO,
        /// The condition: the static type (AI, …) or the σ as text.
        condition: String = col::CONDITION,
        /// The simulator's episode id.
        episode_id: String = col::EPISODE_ID,
        /// The scenario's σ (mm), 0 for static episodes.
        sigma_mm: f64 = col::SIGMA_MM,
        /// Goal reached.
        success: bool = col::SUCCESS,
        /// Reached with the first plan.
        first_success: bool = col::FIRST_SUCCESS,
        /// Reached after re-planning.
        rectified_success: bool = col::RECTIFIED_SUCCESS,
        /// Reached with no unnecessary primitive (each one what the expert would have done
        /// in the true state it was taken in).
        rigorous_success: bool = col::RIGOROUS_SUCCESS,
        /// Reached with no more primitives than the minimal sequence fixed after Approach.
        strict_rigorous_success: bool = col::STRICT_RIGOROUS_SUCCESS,
        /// The planner found no plan.
        no_plan: bool = col::NO_PLAN,
        /// Number of clusters of the operators used (0 for the baseline).
        k: u32 = col::K,
        /// Primitives executed.
        actions: u32 = col::ACTIONS,
        /// Their letters in order, an unnecessary one in lower case: `APpMID` is an
        /// episode whose second Push was not needed.
        sequence: String = col::SEQUENCE,
        /// Primitives that were not necessary in the true state they were taken in.
        unnecessary_actions: u32 = col::UNNECESSARY_ACTIONS,
        /// The true minimal number of primitives.
        minimal_actions: u32 = col::MINIMAL_ACTIONS,
        /// Re-plans.
        replans: u32 = col::REPLANS,
        /// Plans below the goal threshold.
        below_threshold_plans: u32 = col::BELOW_THRESHOLD_PLANS,
        /// The step budget ran out before the goal.
        budget_exhausted: bool = col::BUDGET_EXHAUSTED,
        /// Images grounded as unfamiliar (log p(μ) below the operators' floor).
        unfamiliar_images: u32 = col::UNFAMILIAR_IMAGES,
        /// States whose camera reading the episode came to doubt (`execute.on_loop`).
        doubted_states: u32 = col::DOUBTED_STATES,
    }
}

impl EvalEpisodeRow {
    /// Whether the episode took `primitive` at least once where it was not necessary
    /// (its `sequence` holds the primitive's lower-case letter).
    pub fn took_unnecessary(&self, primitive: Primitive) -> bool {
        self.sequence.contains(primitive.marked_letter(false))
    }
}
