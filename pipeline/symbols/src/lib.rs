//! Symbolic states and operators (paper §4.2–4.3, docs/design.md §4).
//!
//! - `sweep`: K-means over a range of k, scored by the paper's incorrect-sequence rule
//!   and by the conditional entropy of the demonstrated transitions;
//! - `discover`: state discovery by distinguishable classes (the default rule), on
//!   `lda`, a shrunk linear discriminant with held-out folds and temperature fitting;
//! - `gmm`: the Gaussian mixture of probabilistic symbol grounding (PSG);
//! - `matrices`: N_cs, Q, K, T^a and P^a of state transition prediction;
//! - `operators`: the operators artifact and the planning API (ground, predict);
//! - `planner`: KL divergence, the goal and deviation tests, and Algorithm 1;
//! - `contingent`: the contingent mode, a policy that branches on what is observed;
//! - `cluster_stage`, `operators_stage`: the `cluster` and `operators` stages, with
//!   their plots (`plots`).

mod cluster_stage;
mod contingent;
mod demos;
mod discover;
mod gmm;
mod lda;
mod matrices;
mod operators;
mod operators_stage;
mod planner;
mod plots;
mod sweep;

use std::path::PathBuf;

use unbolt_run::{ArtifactError, Classify, Failure, ParamError};

pub use cluster_stage::{
    CLUSTER_STAGE, CLUSTERS_DIR, ClusterConfig, ClusterParams, ClusterStage, ClusterSummary,
    GMM_FILE, GmmFile, KRule,
};
pub use contingent::{ContingentPlan, Decision, Next, PolicyBranch, PolicyNode, PolicyTree, Then};
pub use demos::{LatentSet, SweepInputs, load_latents};
pub use discover::{Discovery, DiscoveryParams, DiscoveryReport, Heldout, Merge, discover};
pub use gmm::{
    FAMILIARITY_QUANTILE, Familiarity, GmmModel, GmmParams, Psg, argmax, argmax_rows, fit_gmm,
    set_familiarity_floor,
};
pub use lda::{
    Lda, balanced_accuracy, episode_folds, fit_lda, fit_temperature, heldout_log_joints,
    log_softmax, mean_nll, predictions,
};
pub use matrices::{
    ActionMatrices, BOTTOM, DemoStep, Demonstration, Group, Matrices, Observed, StateSpace,
    build_matrices, predict, sequence_type,
};
pub use operators::{
    ActionEntry, EncoderRef, GroundedLatent, OPERATOR_PARAMETER, OPERATORS_FORMAT,
    OPERATORS_FORMAT_VERSION, OperatorEntry, Operators, OperatorsFile,
};
pub use operators_stage::{
    OPERATORS_DIR, OPERATORS_FILE, OPERATORS_STAGE, OperatorsParams, OperatorsStage,
    OperatorsSummary, operators_for_k,
};
pub use planner::{
    DeviationTest, Plan, PlanOutcome, PlannerParams, SearchMode, deviation, kl_divergence, plan,
};
pub use plots::{Bars, Series, plot_curves, plot_grouped_bars, plot_lines};
pub use sweep::{
    KMEANS_RESTART_SAMPLE, KMEANS_RESTARTS, KMeansFit, Successor, SweepRow, Transition,
    choose_k_by_entropy, choose_k_by_incorrect, demonstrations, incorrect_sequences, kmeans, sweep,
    sweep_with, transition_entropy,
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
    /// State discovery found no demonstrated class with enough images to test.
    #[error(
        "state discovery needs a demonstrated class with at least {min_class_images} images (cluster.discovery.min_class_images); the largest of the {classes} classes among {points} latents has {largest}: record more demonstrations, lower cluster.discovery.min_class_images, or choose the states by cluster.rule = \"incorrect-sequences\""
    )]
    TooFewClassImages {
        /// Latents.
        points: usize,
        /// Classes among them.
        classes: usize,
        /// Images of the largest class.
        largest: usize,
        /// The minimum asked for.
        min_class_images: usize,
    },
    /// Fewer points than clusters, or none.
    #[error(
        "cannot cluster {points} latents into {k} clusters: k (cluster.k, or the sweep's cluster.k_max) can be at most the number of latents; lower it, or record more demonstrations"
    )]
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
    /// Reading or writing a table, a JSON file or the run directory.
    #[error(transparent)]
    Artifact(#[from] ArtifactError),
}

unbolt_run::artifact_sources!(SymbolsError);

impl SymbolsError {
    /// A parameter check's error as the stage protocol's [`ParamError`], named by its
    /// config key (`key` when it names none: only [`SymbolsError::Param`] does).
    pub fn into_param_error(self, key: &str) -> ParamError {
        match self {
            Self::Param { name, reason } => ParamError::new(name, reason),
            other => ParamError::new(key, other.to_string()),
        }
    }
}

impl From<unbolt_schemas::OutOfRange> for SymbolsError {
    fn from(e: unbolt_schemas::OutOfRange) -> Self {
        Self::Param {
            name: e.key,
            reason: e.reason,
        }
    }
}

impl Classify for SymbolsError {
    fn failure(&self) -> Failure {
        match self {
            Self::Param { .. } | Self::Gmm { .. } => Failure::BadConfig,
            Self::BadGmm { .. }
            | Self::TooFewPoints { .. }
            | Self::TooFewClassImages { .. }
            | Self::Dimension { .. }
            | Self::NoDemonstrations
            | Self::File { .. }
            | Self::EncoderMismatch { .. } => Failure::BadInput,
            Self::KMeans { .. } => Failure::Internal,
            Self::Artifact(e) => e.failure(),
        }
    }
}
