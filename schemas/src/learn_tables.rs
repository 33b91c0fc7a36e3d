//! The learning stages' tables: the training log (one row per epoch, made by train) and
//! the latents (one row per image, made by embed).

use crate::col;
use crate::table::table;

table! {
    /// One row of `model/training_log.parquet`: the mean loss terms of an epoch on the
    /// training and validation pairs, the mean L1 distance of μ per relation on the
    /// validation pairs after it (epoch 0 is before training), and the speed. NaN where
    /// not measured.
    #[derive(Debug, Clone, PartialEq)]
    pub struct TrainLogRow {
        const NAME = "training_log";
        const PATH = "model/training_log.parquet";
        /// 0 = before training.
        epoch: u32 = col::EPOCH,
        /// Mean total loss on the training pairs.
        train_total: f64 = col::TRAIN_TOTAL,
        /// Mean reconstruction loss on the training pairs.
        train_reconstruction: f64 = col::TRAIN_RECONSTRUCTION,
        /// Mean KL term on the training pairs.
        train_kl: f64 = col::TRAIN_KL,
        /// Mean relation loss on the training pairs.
        train_relation: f64 = col::TRAIN_RELATION,
        /// Mean total loss on the validation pairs.
        val_total: f64 = col::VAL_TOTAL,
        /// Mean reconstruction loss on the validation pairs.
        val_reconstruction: f64 = col::VAL_RECONSTRUCTION,
        /// Mean KL term on the validation pairs.
        val_kl: f64 = col::VAL_KL,
        /// Mean relation loss on the validation pairs.
        val_relation: f64 = col::VAL_RELATION,
        /// Mean L1 distance of μ over inclusive validation pairs.
        l1_inclusive: f64 = col::L1_INCLUSIVE,
        /// Mean L1 distance of μ over exclusive validation pairs.
        l1_exclusive: f64 = col::L1_EXCLUSIVE,
        /// Mean L1 distance of μ over independent validation pairs.
        l1_independent: f64 = col::L1_INDEPENDENT,
        /// Images per second of training.
        images_per_sec: f64 = col::IMAGES_PER_SEC,
    }
}

impl TrainLogRow {
    /// Every measured value with its column name, in column order (for plotting).
    pub fn measures(&self) -> [(&'static str, f64); 12] {
        [
            (col::TRAIN_TOTAL, self.train_total),
            (col::TRAIN_RECONSTRUCTION, self.train_reconstruction),
            (col::TRAIN_KL, self.train_kl),
            (col::TRAIN_RELATION, self.train_relation),
            (col::VAL_TOTAL, self.val_total),
            (col::VAL_RECONSTRUCTION, self.val_reconstruction),
            (col::VAL_KL, self.val_kl),
            (col::VAL_RELATION, self.val_relation),
            (col::L1_INCLUSIVE, self.l1_inclusive),
            (col::L1_EXCLUSIVE, self.l1_exclusive),
            (col::L1_INDEPENDENT, self.l1_independent),
            (col::IMAGES_PER_SEC, self.images_per_sec),
        ]
    }
}

table! {
    /// One row of `latents.parquet`; the table's shape is the latent dimension.
    #[derive(Debug, Clone, PartialEq)]
    pub struct LatentRow {
        const NAME = "latents";
        const PATH = "latents.parquet";
        type Shape = i32;
        /// The image.
        image_id: u64 = col::IMAGE_ID,
        /// Posterior mean.
        mu: Vec<f32> = col::MU,
        /// Posterior log-variance.
        logvar: Vec<f32> = col::LOGVAR,
        /// BLAKE3 hash of the model file that made it.
        model_hash: String = col::MODEL_HASH,
    }
}
