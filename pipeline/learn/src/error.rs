//! The learning stages' error type, and which kind of failure each error is.

use std::path::{Path, PathBuf};

use unbolt_run::{ArtifactError, Classify, Failure, ParamError};

/// Errors of the learning stages.
#[derive(Debug, thiserror::Error)]
pub enum LearnError {
    /// CUDA was asked for and libtorch sees no CUDA device.
    #[error(
        "--device cuda was asked for, but libtorch sees no CUDA device (is this a GPU machine, and is libtorch's CUDA build in use?)"
    )]
    NoCuda,
    /// The training loader ended an epoch early (its thread stopped: a bug).
    #[error("the training loader served {served} of the epoch's {expected} batches")]
    Loader {
        /// Batches it served.
        served: usize,
        /// Batches the epoch has.
        expected: usize,
    },
    /// libtorch refused to enter an autocast region (`train.precision = "bf16"`).
    #[error("libtorch could not enter a bfloat16 autocast region on {device:?}")]
    Autocast {
        /// The device.
        device: tch::Device,
    },
    /// An architecture, loss or stage parameter makes no sense.
    #[error(transparent)]
    Param(#[from] ParamError),
    /// The training data does not fit the network, or has nothing to train on.
    #[error("{}: {problem}", .path.display())]
    Data {
        /// The file or directory.
        path: PathBuf,
        /// What is wrong.
        problem: String,
    },
    /// An image handed to the encoder is not the size it expects.
    #[error("{len} bytes is not a {px}×{px} RGB image, the size the encoder expects")]
    ImageSize {
        /// The image's length in bytes.
        len: usize,
        /// The side the encoder expects.
        px: i64,
    },
    /// A checkpoint record or a model's config is not the JSON it should be.
    #[error("checkpoint {}: {what}", .path.display())]
    BadRecord {
        /// The file.
        path: PathBuf,
        /// What it should have been.
        what: &'static str,
        /// Why it is not.
        #[source]
        source: serde_json::Error,
    },
    /// A model's architecture (from its config file) makes no sense.
    #[error("checkpoint {}: the architecture it describes", .path.display())]
    BadArch {
        /// The config file.
        path: PathBuf,
        /// Which value and why.
        #[source]
        source: ParamError,
    },
    /// Weights do not load into the network their config (or this run's config) describes.
    #[error("checkpoint {}: does not load into {network}", .path.display())]
    BadWeights {
        /// The weights file.
        path: PathBuf,
        /// Which network it was loaded into.
        network: &'static str,
        /// libtorch's reason.
        #[source]
        source: tch::TchError,
    },
    /// `--resume` found a checkpoint trained with other parameters.
    #[error(
        "checkpoint {}: the last checkpoint was trained with another config; train without --resume (or with --force) to start over",
        .path.display()
    )]
    OtherConfig {
        /// The checkpoint record.
        path: PathBuf,
    },
    /// `--resume` found a checkpoint trained on other images or relations.
    #[error(
        "checkpoint {}: the last checkpoint was trained on other data ({changed} changed since); train without --resume (or with --force) to start over",
        .path.display()
    )]
    OtherData {
        /// The checkpoint record.
        path: PathBuf,
        /// The inputs that differ, or what is missing from the record.
        changed: String,
    },
    /// The dataset's image preparation is not the one the model was trained on.
    #[error(
        "the model {} was trained on images prepared as {trained}, but the dataset is now prepared as {dataset} (ingested again with other [ingest.image] values): run `unbolt train` again, or ingest with the model's values",
        .model_dir.display()
    )]
    OtherImagePrep {
        /// The model directory.
        model_dir: PathBuf,
        /// `ingest.image` as the model records it.
        trained: String,
        /// `ingest.image` as the dataset is now.
        dataset: String,
    },
    /// The checkpoint record names a checkpoint that is not there.
    #[error(
        "checkpoint {}: the checkpoint it names has no weights ({} is missing); train without --resume to start again",
        .path.display(),
        .missing.display()
    )]
    MissingCheckpoint {
        /// The checkpoint record.
        path: PathBuf,
        /// The weights file it needs.
        missing: PathBuf,
    },
    /// A model or checkpoint file cannot be read.
    #[error("{}: cannot be read", .path.display())]
    Unreadable {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// A file could not be written, moved or removed.
    #[error("{action} {}", .path.display())]
    Io {
        /// What was being done, e.g. "reading".
        action: &'static str,
        /// The path.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// Weights could not be saved.
    #[error("saving the weights to {}", .path.display())]
    SaveWeights {
        /// The weights file.
        path: PathBuf,
        /// libtorch's error.
        #[source]
        source: tch::TchError,
    },
    /// libtorch failed.
    #[error("libtorch: {action}")]
    Torch {
        /// What was being done.
        action: &'static str,
        /// libtorch's error.
        #[source]
        source: tch::TchError,
    },
    /// Reading or writing a table, a JSON file or the run directory (an output path,
    /// a hash).
    #[error(transparent)]
    Artifact(#[from] ArtifactError),
}

unbolt_run::artifact_sources!(LearnError);

impl LearnError {
    /// The error for an I/O failure on `path` while doing `action`.
    pub(crate) fn io(action: &'static str, path: &Path) -> impl FnOnce(std::io::Error) -> Self {
        let path = path.to_path_buf();
        move |source| Self::Io {
            action,
            path,
            source,
        }
    }

    /// A libtorch error while doing `action`.
    pub(crate) fn torch(action: &'static str) -> impl FnOnce(tch::TchError) -> Self {
        move |source| Self::Torch { action, source }
    }
}

impl Classify for LearnError {
    fn failure(&self) -> Failure {
        match self {
            Self::NoCuda | Self::Param(_) => Failure::BadConfig,
            Self::Data { .. }
            | Self::ImageSize { .. }
            | Self::BadRecord { .. }
            | Self::BadArch { .. }
            | Self::BadWeights { .. }
            | Self::OtherConfig { .. }
            | Self::OtherData { .. }
            | Self::MissingCheckpoint { .. }
            | Self::OtherImagePrep { .. }
            | Self::Unreadable { .. } => Failure::BadInput,
            Self::Io { .. }
            | Self::Torch { .. }
            | Self::Autocast { .. }
            | Self::Loader { .. }
            | Self::SaveWeights { .. } => Failure::Internal,
            Self::Artifact(e) => e.failure(),
        }
    }
}
