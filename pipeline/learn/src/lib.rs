//! The augmented VAE: network, training and embedding (the only crate that links libtorch).
//!
//! Built so far: the architecture config with its shape check (`arch`), the network
//! (`model`) and the loss (`loss`); the train and embed stages come next (issue #5).

mod arch;
mod device;
mod loss;
mod model;

pub use arch::{ArchParams, Preset, Shapes};
pub use device::{DeviceChoice, select_device};
pub use loss::{LossParams, LossTerms, Side, pair_loss, relation_code, relation_loss, vae_terms};
pub use model::{Vae, VaeOutput};

/// Errors of the learning stages.
#[derive(Debug, thiserror::Error)]
pub enum LearnError {
    /// CUDA was asked for and libtorch sees no CUDA device.
    #[error(
        "--device cuda was asked for, but libtorch sees no CUDA device (is this a GPU machine, and is libtorch's CUDA build in use?)"
    )]
    NoCuda,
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
