//! The augmented VAE: network, training and embedding (the only crate that links libtorch).
//!
//! The config tables (`TrainParams`, `EmbedParams`, `ArchParams`, …) live in unbolt-params
//! and are re-exported here. `model` (the network), `loss`
//! (the pair loss), `data` (images, split, pair sampling, jitter, loader thread),
//! `train` and `embed` (the stages), `imitation` (the behaviour-cloning baseline: its
//! network, stage and loaded policy), `loaded` (a trained model from its directory),
//! `autocast` and `memory_format` (the training step's precision and layout),
//! `error` (the crate's error and its failure classes).

mod autocast;
mod data;
mod device;
mod embed;
mod error;
#[cfg(test)]
mod fixture;
mod imitation;
mod loaded;
mod loss;
mod memory_format;
mod model;
mod train;

pub use autocast::{at_precision, cpu_has_bf16, resolve_precision};
pub use data::{ImageSet, JitterParams, PairSampler, is_validation};
pub use device::{DeviceChoice, select_device};
pub use embed::{
    EMBED_STAGE, EmbedParams, EmbedStage, EmbedStageParams, EmbedSummary, LATENTS_FILE,
};
pub use error::LearnError;
pub use imitation::{
    ImitateEpoch, ImitateStage, ImitateStageParams, ImitateSummary, LoadedPolicy, POLICY_CONFIG,
    POLICY_WEIGHTS, PolicyRecord, SymbolRules,
};
pub use loaded::{LoadedModel, load_model};
pub use loss::{LossParams, LossTerms, Side, pair_loss, relation_code, relation_loss, vae_terms};
pub use memory_format::{
    cpu_prefers_channels_last, laid_out, resolve_memory_format, vars_channels_last,
};
pub use model::{Vae, VaeOutput, pair_pass};
pub use train::{
    CHECKPOINT_DIR, CONFIG_FILE, FAULT_CHECKPOINT_STEP, KEPT_CHECKPOINTS, LOG_FILE, MODEL_DIR,
    TRAIN_STAGE, TrainParams, TrainStage, TrainStageParams, TrainSummary, WEIGHTS_FILE,
    dataset_image_prep, l1_change_text, l1_text,
};
pub use unbolt_params::{ArchParams, ImitateParams, MemoryFormat, Precision, Preset, Shapes};

/// libtorch's random generator is global: tests that seed it take this lock so that
/// tests running in parallel threads do not draw from each other's stream.
#[cfg(test)]
pub(crate) fn tch_rng_lock() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    LOCK.lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}
