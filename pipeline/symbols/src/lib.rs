//! Symbolic states and operators (paper §4.2–4.3, DESIGN.md §4).
//!
//! - `sweep`: K-means over a range of k, scored by the paper's incorrect-sequence rule
//!   and by the conditional entropy of the demonstrated transitions;
//! - `gmm`: the Gaussian mixture of probabilistic symbol grounding (PSG);
//! - `matrices`: N_cs, Q, K, T^a and P^a of state transition prediction;
//! - `operators`: the operators artifact and the planning API (ground, predict);
//! - `planner`: KL divergence, the goal and deviation tests, and Algorithm 1;
//! - `cluster_stage`, `operators_stage`: the `cluster` and `operators` stages, with
//!   their plots (`plots`).

mod cluster_stage;
mod demos;
mod gmm;
mod matrices;
mod operators;
mod operators_stage;
mod planner;
mod plots;
mod sweep;

use std::path::PathBuf;

pub use cluster_stage::{
    CLUSTER_STAGE, CLUSTERS_DIR, ClusterParams, ClusterSummary, GMM_FILE, KRule, run_cluster,
};
pub use gmm::{GmmModel, GmmParams, Psg, argmax_rows, fit_gmm};
pub use matrices::{
    ActionMatrices, BOTTOM, DemoStep, Demonstration, Group, Matrices, Observed, StateSpace,
    build_matrices, predict, sequence_type,
};
pub use operators::{
    ActionEntry, EncoderRef, OPERATOR_PARAMETER, OPERATORS_FORMAT, OPERATORS_FORMAT_VERSION,
    OperatorEntry, Operators, OperatorsFile,
};
pub use operators_stage::{
    OPERATORS_DIR, OPERATORS_FILE, OPERATORS_STAGE, OperatorsSummary, operators_for_k,
    run_operators,
};
pub use planner::{Plan, PlanOutcome, PlannerParams, SearchMode, deviation, kl_divergence, plan};
pub use plots::{Series, plot_lines};
pub use sweep::{
    KMeansFit, Successor, SweepRow, Transition, choose_k_by_entropy, choose_k_by_incorrect,
    demonstrations, incorrect_sequences, kmeans, sweep, sweep_with, transition_entropy,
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
    /// The GMM could not be fitted.
    #[error(
        "the GMM with k = {k} failed: {message} (try a larger cluster.gmm.reg_covariance or another k)"
    )]
    Gmm {
        /// The number of components.
        k: usize,
        /// linfa's message.
        message: String,
    },
    /// Stored GMM numbers that cannot be used.
    #[error("unusable GMM: {reason}")]
    BadGmm {
        /// What is wrong.
        reason: String,
    },
    /// Fewer points than clusters, or none.
    #[error("cannot cluster {points} latents into {k} clusters")]
    TooFewPoints {
        /// Points.
        points: usize,
        /// Clusters asked for.
        k: usize,
    },
    /// A latent of the wrong size.
    #[error("a latent has {got} dimensions; the GMM expects {expected}")]
    Dimension {
        /// The GMM's dimension.
        expected: usize,
        /// The latent's.
        got: usize,
    },
    /// A config value out of range.
    #[error("{name}: {reason}")]
    Param {
        /// The value's name.
        name: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// Nothing to learn from.
    #[error("there are no demonstrations to learn operators from")]
    NoDemonstrations,
    /// A file that cannot be read or used.
    #[error("{}: {problem}", path.display())]
    File {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        problem: String,
    },
    /// An encoder that is not the one the operators (or latents) were made with.
    #[error(
        "the encoder {} (hash {found}) is not the one these operators were learned with (hash {expected}); re-run `unbolt embed`, `unbolt cluster` and `unbolt operators`",
        encoder.display()
    )]
    EncoderMismatch {
        /// The encoder found.
        encoder: PathBuf,
        /// Its hash.
        found: String,
        /// The hash the operators expect.
        expected: String,
    },
    /// A table could not be read or written.
    #[error(transparent)]
    Table(#[from] unbolt_schemas::TableIoError),
}
