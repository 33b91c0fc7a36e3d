//! Symbolic states and operators: clustering, PSG, transition matrices, KL and the planner.
//!
//! Built so far: the choice of the number of states (`sweep`): K-means over a range of
//! k, scored by the paper's incorrect-sequence rule and by the conditional entropy of
//! demonstrated transitions (DESIGN.md §4). The GMM, the operators and the planner come
//! with issues #6 and #7.

mod sweep;

pub use sweep::{
    KMeansFit, Successor, SweepRow, Transition, choose_k_by_entropy, choose_k_by_incorrect,
    incorrect_sequences, kmeans, sweep, transition_entropy,
};

/// What can go wrong in the symbolic stages.
#[derive(Debug, thiserror::Error)]
pub enum SymbolsError {
    /// K-means could not be fitted.
    #[error("K-means with k = {k} failed: {message}")]
    KMeans {
        /// The number of clusters.
        k: usize,
        /// linfa's message.
        message: String,
    },
    /// Fewer points than clusters, or none.
    #[error("cannot cluster {points} latents into {k} clusters")]
    TooFewPoints {
        /// Points.
        points: usize,
        /// Clusters asked for.
        k: usize,
    },
}
