//! The run directory's layout: every artifact a stage writes, with the stage that writes
//! it. Stages declare their inputs as these artifacts ("output X of stage Y") and their
//! outputs as the artifacts they own, so a path is spelled once; a table's path is the
//! one its declaration in `unbolt-schemas` gives.

use std::path::{Path, PathBuf};

use unbolt_schemas::{
    ClassRelationRow, ClassRow, ClusterLabelRow, EpisodeRow, GroundTruthRow, ImageRow, LatentRow,
    PairRow, PsgRow, StepRow, SweepTableRow, Table, TrainLogRow,
};

/// A file or directory of the run directory, and the stage that writes it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Artifact {
    /// The stage that writes it (its subcommand).
    pub made_by: &'static str,
    /// Relative to the run directory.
    pub path: &'static str,
}

impl Artifact {
    /// The artifact at `path`, written by `made_by`.
    pub const fn new(made_by: &'static str, path: &'static str) -> Self {
        Self { made_by, path }
    }

    /// Its path relative to the run directory.
    pub fn rel(&self) -> &'static Path {
        Path::new(self.path)
    }

    /// A file inside the artifact (a directory), relative to the run directory.
    pub fn join(&self, name: impl AsRef<Path>) -> PathBuf {
        Path::new(self.path).join(name)
    }
}

/// The stages' names, as subcommands and manifest names.
pub mod stage {
    /// Records demonstrations.
    pub const SIMULATE: &str = "simulate";
    /// MCAP → Parquet.
    pub const INGEST: &str = "ingest";
    /// Pair relations.
    pub const RELATE: &str = "relate";
    /// The dataset report.
    pub const AUDIT: &str = "audit";
    /// The augmented VAE.
    pub const TRAIN: &str = "train";
    /// Latents of every image.
    pub const EMBED: &str = "embed";
    /// k and the GMM.
    pub const CLUSTER: &str = "cluster";
    /// The transition matrices and the operators file.
    pub const OPERATORS: &str = "operators";
    /// The experiments.
    pub const EVALUATE: &str = "evaluate";
    /// The behaviour-cloning baseline policy.
    pub const IMITATE: &str = "imitate";
}

/// `raw/`: demonstrations as ROS 2 MCAP bags.
pub const RAW: Artifact = Artifact::new(stage::SIMULATE, "raw");
/// `dataset/`: the ingested tables.
pub const DATASET: Artifact = Artifact::new(stage::INGEST, "dataset");
/// `dataset/episodes.parquet`.
pub const EPISODES: Artifact = Artifact::new(stage::INGEST, EpisodeRow::PATH);
/// `dataset/steps.parquet`.
pub const STEPS: Artifact = Artifact::new(stage::INGEST, StepRow::PATH);
/// `dataset/images/`: the images, in parts.
pub const IMAGES: Artifact = Artifact::new(stage::INGEST, ImageRow::PATH);
/// `dataset/ground_truth.parquet` (when the logs have it; audit and evaluation only).
pub const GROUND_TRUTH: Artifact = Artifact::new(stage::INGEST, GroundTruthRow::PATH);
/// `relations/`: classes, class relations, pairs.
pub const RELATIONS: Artifact = Artifact::new(stage::RELATE, "relations");
/// `relations/classes.parquet`.
pub const CLASSES: Artifact = Artifact::new(stage::RELATE, ClassRow::PATH);
/// `relations/class_relations.parquet`.
pub const CLASS_RELATIONS: Artifact = Artifact::new(stage::RELATE, ClassRelationRow::PATH);
/// `relations/pairs.parquet`.
pub const PAIRS: Artifact = Artifact::new(stage::RELATE, PairRow::PATH);
/// `audit/`: report.md and report.json.
pub const AUDIT: Artifact = Artifact::new(stage::AUDIT, "audit");
/// `model/`: the trained network, its config and training log.
pub const MODEL: Artifact = Artifact::new(stage::TRAIN, "model");
/// `model/vae.safetensors`: the encoder (and decoder) weights.
pub const WEIGHTS: Artifact = Artifact::new(stage::TRAIN, "model/vae.safetensors");
/// `model/training_log.parquet`: one row per epoch.
pub const TRAINING_LOG: Artifact = Artifact::new(stage::TRAIN, TrainLogRow::PATH);
/// `checkpoints/train/`: per-epoch checkpoints (not a stage output: kept across runs).
pub const CHECKPOINTS: Artifact = Artifact::new(stage::TRAIN, "checkpoints/train");
/// `latents.parquet`.
pub const LATENTS: Artifact = Artifact::new(stage::EMBED, LatentRow::PATH);
/// `clusters/`: sweep, labels, PSG, GMM.
pub const CLUSTERS: Artifact = Artifact::new(stage::CLUSTER, "clusters");
/// `clusters/sweep.parquet`: one row per k.
pub const CLUSTER_SWEEP: Artifact = Artifact::new(stage::CLUSTER, SweepTableRow::PATH);
/// `clusters/labels.parquet`: the K-means labels of every k.
pub const CLUSTER_LABELS: Artifact = Artifact::new(stage::CLUSTER, ClusterLabelRow::PATH);
/// `clusters/psg.parquet`: the chosen clustering's PSG of every image.
pub const PSG: Artifact = Artifact::new(stage::CLUSTER, PsgRow::PATH);
/// `operators/`: operators.json and the P^a heatmaps.
pub const OPERATORS: Artifact = Artifact::new(stage::OPERATORS, "operators");
/// `operators/operators.json`.
pub const OPERATORS_FILE: Artifact = Artifact::new(stage::OPERATORS, "operators/operators.json");
/// `imitation/`: the behaviour-cloning baseline's weights and config.
pub const IMITATION: Artifact = Artifact::new(stage::IMITATE, "imitation");
/// `eval/`: one directory per experiment.
pub const EVAL: Artifact = Artifact::new(stage::EVALUATE, "eval");
