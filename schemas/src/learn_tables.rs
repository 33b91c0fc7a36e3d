//! The learning stages' tables: the training log (one row per epoch, made by train) and
//! the latents (one row per image, made by embed).

use crate::table::column;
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
        epoch: u32,
        /// Mean total loss on the training pairs.
        train_total: f64,
        /// Mean reconstruction loss on the training pairs.
        train_reconstruction: f64,
        /// Mean KL term on the training pairs.
        train_kl: f64,
        /// Mean relation loss on the training pairs.
        train_relation: f64,
        /// Mean total loss on the validation pairs.
        val_total: f64,
        /// Mean reconstruction loss on the validation pairs.
        val_reconstruction: f64,
        /// Mean KL term on the validation pairs.
        val_kl: f64,
        /// Mean relation loss on the validation pairs.
        val_relation: f64,
        /// Mean L1 distance of μ over inclusive validation pairs.
        l1_inclusive: f64,
        /// Mean L1 distance of μ over exclusive validation pairs.
        l1_exclusive: f64,
        /// Mean L1 distance of μ over independent validation pairs.
        l1_independent: f64,
        /// Images per second of training.
        images_per_sec: f64,
    }
}

impl TrainLogRow {
    /// Every measured value with its column name, in column order (for plotting).
    pub fn measures(&self) -> [(&'static str, f64); 12] {
        [
            (column::<Self>("train_total"), self.train_total),
            (
                column::<Self>("train_reconstruction"),
                self.train_reconstruction,
            ),
            (column::<Self>("train_kl"), self.train_kl),
            (column::<Self>("train_relation"), self.train_relation),
            (column::<Self>("val_total"), self.val_total),
            (
                column::<Self>("val_reconstruction"),
                self.val_reconstruction,
            ),
            (column::<Self>("val_kl"), self.val_kl),
            (column::<Self>("val_relation"), self.val_relation),
            (column::<Self>("l1_inclusive"), self.l1_inclusive),
            (column::<Self>("l1_exclusive"), self.l1_exclusive),
            (column::<Self>("l1_independent"), self.l1_independent),
            (column::<Self>("images_per_sec"), self.images_per_sec),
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
        image_id: u64,
        /// Posterior mean.
        mu: Vec<f32>,
        /// Posterior log-variance.
        logvar: Vec<f32>,
        /// BLAKE3 hash of the model file that made it.
        model_hash: String,
    }
}
