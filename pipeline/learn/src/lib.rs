//! The augmented VAE: network, training and embedding (the only crate that links libtorch).
//!
//! `arch` (architecture values and their shape check), `model` (the network), `loss`
//! (the pair loss), `data` (images, split, pair sampling, jitter, loader thread),
//! `train` and `embed` (the stages).

mod arch;
mod data;
mod device;
mod embed;
mod loss;
mod model;
mod train;

pub use arch::{ArchParams, Preset, Shapes};
pub use data::{ImageSet, JitterParams, PairSampler, is_validation};
pub use device::{DeviceChoice, select_device};
pub use embed::{
    EMBED_STAGE, EmbedParams, EmbedSummary, LATENTS_FILE, LoadedModel, load_model, run_embed,
};
pub use loss::{LossParams, LossTerms, Side, pair_loss, relation_code, relation_loss, vae_terms};
pub use model::{Vae, VaeOutput, pair_pass};
pub use train::{
    CHECKPOINT_DIR, CONFIG_FILE, LOG_FILE, MODEL_DIR, TRAIN_STAGE, TrainParams, TrainSummary,
    WEIGHTS_FILE, run_train,
};

/// Errors of the learning stages.
#[derive(Debug, thiserror::Error)]
pub enum LearnError {
    /// CUDA was asked for and libtorch sees no CUDA device.
    #[error(
        "--device cuda was asked for, but libtorch sees no CUDA device (is this a GPU machine, and is libtorch's CUDA build in use?)"
    )]
    NoCuda,
    /// Training data is missing or does not fit the network.
    #[error("{}: {problem}", .path.display())]
    Data {
        /// The file or directory.
        path: std::path::PathBuf,
        /// What is wrong.
        problem: String,
    },
    /// A checkpoint cannot be written, read, or used.
    #[error("checkpoint {}: {problem}", .path.display())]
    Checkpoint {
        /// The file.
        path: std::path::PathBuf,
        /// What is wrong.
        problem: String,
    },
    /// A table could not be read or written.
    #[error(transparent)]
    TableIo(#[from] unbolt_schemas::TableIoError),
    /// An architecture or loss value does not fit.
    #[error("network parameter {name} {reason}")]
    Arch {
        /// The parameter's config path.
        name: &'static str,
        /// What is wrong.
        reason: String,
    },
}

/// libtorch's random generator is global: tests that seed it take this lock so that
/// tests running in parallel threads do not draw from each other's stream.
#[cfg(test)]
pub(crate) fn tch_rng_lock() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    LOCK.lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}
