//! The `train` stage: the augmented VAE on image pairs from the relation tables, with a
//! validation split by episode, a checkpoint after every epoch (weights as safetensors,
//! the config and the training log beside them, written atomically), `--resume`, and
//! the mean L1 distance of μ per relation before and after training.
//!
//! The `[train]` table is unbolt-params' `TrainParams`. `split` (training and validation pairs), `trainer`
//! (network, optimiser, loader: one epoch at a time), `checkpoint` (model directories,
//! per-epoch checkpoints, resuming).

mod checkpoint;
mod split;
mod summary;
mod trainer;

use std::sync::Arc;
use std::time::Instant;

use indicatif::ProgressBar;
use serde::Serialize;
use unbolt_run::{Input, ParamError, Params, Stage, StageContext, layout};
use unbolt_schemas::{ClassRelationRow, ClassRow, ImagePrep, TrainLogRow};

use crate::LearnError;
use crate::data::ImageSet;
use crate::device::select_device;
use unbolt_params::ArchParams;

pub use checkpoint::{
    CONFIG_FILE, DataRecord, FAULT_CHECKPOINT_STEP, KEPT_CHECKPOINTS, LOG_FILE, WEIGHTS_FILE,
};
pub use summary::{TrainSummary, l1_change_text, l1_text};
pub use unbolt_params::TrainParams;

use checkpoint::{Checkpointer, ModelFiles};
use split::{Split, ValPairs};
use trainer::{LossMeans, Trainer, Validation};

/// The stage's name.
pub const TRAIN_STAGE: &str = layout::stage::TRAIN;
/// Where the final model goes, relative to the run directory.
pub const MODEL_DIR: &str = layout::MODEL.path;
/// Where per-epoch checkpoints go (kept outside the stage's outputs, so that they
/// survive an interrupted run and `--resume` can continue from them).
pub const CHECKPOINT_DIR: &str = layout::CHECKPOINTS.path;

/// What the train stage records as its config: `{"train": {…}}`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrainStageParams {
    /// The `[train]` table.
    pub train: TrainParams,
}

impl Params for TrainStageParams {
    fn check(&self) -> Result<(), ParamError> {
        self.train.check()
    }
}

/// The train stage: its parameters, whether it resumes from the latest checkpoint, and
/// the progress bar it advances once per batch.
pub struct TrainStage<'a> {
    params: TrainStageParams,
    resume: bool,
    progress: &'a ProgressBar,
}

impl<'a> TrainStage<'a> {
    /// The stage with `params`; `resume` continues from the latest checkpoint when there
    /// is one made with the same config.
    pub fn new(params: TrainParams, resume: bool, progress: &'a ProgressBar) -> Self {
        Self {
            params: TrainStageParams { train: params },
            resume,
            progress,
        }
    }

    /// Whether the stage must run even when up to date: resuming always trains on from
    /// the checkpoint, which the up-to-date check does not look at.
    pub fn forces_run(&self) -> bool {
        self.resume
    }
}

/// The training log's row before training: only the L1 distances are measured.
fn before_row(l1: [f64; 3]) -> TrainLogRow {
    let nan = f64::NAN;
    TrainLogRow {
        epoch: 0,
        train_total: nan,
        train_reconstruction: nan,
        train_kl: nan,
        train_relation: nan,
        val_total: nan,
        val_reconstruction: nan,
        val_kl: nan,
        val_relation: nan,
        l1_inclusive: l1[0],
        l1_exclusive: l1[1],
        l1_independent: l1[2],
        images_per_sec: nan,
    }
}

/// The training log's row of one epoch.
fn epoch_row(epoch: u32, train: LossMeans, val: &Validation, images_per_sec: f64) -> TrainLogRow {
    let (v, d) = (val.losses, val.l1);
    TrainLogRow {
        epoch,
        train_total: train[0],
        train_reconstruction: train[1],
        train_kl: train[2],
        train_relation: train[3],
        val_total: v[0],
        val_reconstruction: v[1],
        val_kl: v[2],
        val_relation: v[3],
        l1_inclusive: d[0],
        l1_exclusive: d[1],
        l1_independent: d[2],
        images_per_sec,
    }
}

/// The images and their split, read from the stage's inputs.
fn load_split(
    ctx: &StageContext,
    p: &TrainParams,
    arch: &ArchParams,
) -> Result<(Arc<ImageSet>, Split), LearnError> {
    let images = ImageSet::load(
        &ctx.input(layout::IMAGES.path),
        arch.input_px,
        p.loader_buffer_mib << 20,
    )?;
    if images.resident().is_none() {
        tracing::info!(
            "train: the {} images do not fit the loader's buffer of {} MiB: each epoch reads {} windows of row groups",
            images.len(),
            p.loader_buffer_mib,
            images.windows(None).len()
        );
    }
    let classes: Vec<ClassRow> = ctx.read_rows(layout::CLASSES)?;
    let relations: Vec<ClassRelationRow> = ctx.read_rows(layout::CLASS_RELATIONS)?;
    let split = Split::new(&images, &classes, &relations, p)?;
    if split.val_is_train {
        tracing::warn!(
            "train: the validation split has no image pairs; validation figures use training pairs"
        );
    }
    Ok((Arc::new(images), split))
}

/// The image preparation the run directory's dataset was made with (`ingest.image` in
/// the ingest stage's record); none when it has no such record.
pub fn dataset_image_prep(run: &unbolt_run::RunDir) -> Result<Option<ImagePrep>, LearnError> {
    let Some(manifest) = run.manifest(layout::stage::INGEST)? else {
        return Ok(None);
    };
    let Some(image) = manifest.config.get("ingest").and_then(|i| i.get("image")) else {
        return Ok(None);
    };
    let prep = serde_json::from_value(image.clone()).map_err(|source| {
        unbolt_run::ArtifactError::Json {
            path: run.manifest_path(layout::stage::INGEST),
            source,
        }
    })?;
    Ok(Some(prep))
}

/// What the model is trained on: the inputs' hashes, and the image preparation from the
/// ingest stage's record (null when the run directory has none, as in tests that write
/// the tables directly).
fn data_record(ctx: &StageContext) -> Result<DataRecord, LearnError> {
    let image = dataset_image_prep(&unbolt_run::RunDir::new(ctx.input("")))?;
    Ok(DataRecord {
        inputs: ctx.input_hashes().clone(),
        image,
    })
}

/// Whether the log's last epoch is `patience` epochs after the one with the lowest
/// validation relation loss (never when `patience` is 0 or nothing was trained).
fn patience_ran_out(log: &[TrainLogRow], patience: u32) -> bool {
    if patience == 0 {
        return false;
    }
    let mut trained = log.iter().filter(|r| r.epoch > 0);
    let best = trained
        .clone()
        .filter(|r| !r.val_relation.is_nan())
        .min_by(|a, b| a.val_relation.total_cmp(&b.val_relation));
    match (best, trained.next_back()) {
        (Some(best), Some(last)) => last.epoch - best.epoch >= patience,
        _ => false,
    }
}

impl TrainStage<'_> {
    /// The epoch to start after and the log so far: the latest checkpoint's when
    /// resuming from one, else epoch 0 with the L1 distances before training.
    fn start(
        &self,
        trainer: &mut Trainer,
        checkpoints: &Checkpointer,
        val: &ValPairs,
    ) -> Result<(u32, Vec<TrainLogRow>), LearnError> {
        let resumed = if self.resume {
            let resumed = checkpoints.resume(trainer.vs_mut())?;
            if resumed.is_none() {
                tracing::warn!("train: --resume found no checkpoint; training from the start");
            }
            resumed
        } else {
            None
        };
        Ok(match resumed {
            Some(r) => (r.epoch, r.log),
            None => (0, vec![before_row(trainer.validate(val)?.l1)]),
        })
    }

    /// Trains the epochs after `start`, logging and checkpointing each.
    fn train_epochs(
        &self,
        trainer: &mut Trainer,
        checkpoints: &Checkpointer,
        val: &ValPairs,
        (start, mut log): (u32, Vec<TrainLogRow>),
        data: &DataRecord,
    ) -> Result<Vec<TrainLogRow>, LearnError> {
        let p = &self.params.train;
        let epochs_to_run = p.epochs.saturating_sub(start);
        self.progress
            .set_length(u64::from(epochs_to_run) * trainer.batches() as u64);
        let started = Instant::now();
        for epoch in start + 1..=p.epochs {
            if patience_ran_out(&log, p.patience) {
                tracing::info!(
                    "train: stopping after epoch {}: no lower validation relation loss for {} epochs",
                    epoch - 1,
                    p.patience
                );
                break;
            }
            let at = Instant::now();
            let t = trainer.epoch(epoch, self.progress)?;
            let trained = at.elapsed();
            let v = trainer.validate(val)?;
            tracing::debug!(
                "train: epoch {epoch}: batches {:.2} s, validation {:.2} s",
                trained.as_secs_f64(),
                (at.elapsed() - trained).as_secs_f64()
            );
            let done = f64::from(epoch - start) * trainer.images_per_epoch() as f64;
            log.push(epoch_row(
                epoch,
                t,
                &v,
                done / started.elapsed().as_secs_f64(),
            ));
            tracing::info!(
                "train: epoch {epoch}/{}: loss {:.2} (recon {:.2}, kl {:.2}, relation {:.2}); val {:.2}; L1 {}",
                p.epochs,
                t[0],
                t[1],
                t[2],
                t[3],
                v.losses[0],
                summary::l1_text(&v.l1)
            );
            let files = ModelFiles {
                vs: trainer.vs(),
                params: p,
                log: &log,
                data,
            };
            let saving = Instant::now();
            checkpoints.save(&files, epoch)?;
            tracing::debug!(
                "train: epoch {epoch}: checkpoint {:.2} s",
                saving.elapsed().as_secs_f64()
            );
        }
        Ok(log)
    }
}

impl Stage for TrainStage<'_> {
    type Params = TrainStageParams;
    type Summary = TrainSummary;
    type Error = LearnError;
    const NAME: &'static str = layout::stage::TRAIN;
    const VERSION: u32 = 1;

    fn params(&self) -> &TrainStageParams {
        &self.params
    }

    fn inputs(&self) -> Vec<Input> {
        vec![
            layout::IMAGES.into(),
            layout::CLASSES.into(),
            layout::CLASS_RELATIONS.into(),
        ]
    }

    fn outputs(&self) -> Vec<layout::Artifact> {
        vec![layout::MODEL]
    }

    fn run(&self, ctx: &mut StageContext) -> Result<TrainSummary, LearnError> {
        let p = &self.params.train;
        let device = select_device(p.device)?;
        let arch = p.arch();
        let (images, split) = load_split(ctx, p, &arch)?;
        let pairs = if p.pairs_per_epoch == 0 {
            split.train_images
        } else {
            p.pairs_per_epoch
        };
        let batches = pairs.div_ceil(p.batch_size).max(1);
        let mut trainer = Trainer::new(p, &arch, device, images.clone(), split.train, batches)?;
        let val =
            ValPairs::new(&images, &split.val, p.seed, device)?.laid_out(trainer.memory_format());
        let data = data_record(ctx)?;
        let checkpoints = Checkpointer::new(ctx.input(layout::CHECKPOINTS.path), p, &data.inputs)?;
        let started = self.start(&mut trainer, &checkpoints, &val)?;
        let start = started.0;
        let log = self.train_epochs(&mut trainer, &checkpoints, &val, started, &data)?;

        let model_dir = ctx.output(layout::MODEL.path)?;
        std::fs::create_dir_all(&model_dir).map_err(LearnError::io("creating", &model_dir))?;
        let files = ModelFiles {
            vs: trainer.vs(),
            params: p,
            log: &log,
            data: &data,
        };
        files.write(&model_dir)?;
        let l1 = |r: &TrainLogRow| [r.l1_inclusive, r.l1_exclusive, r.l1_independent];
        let last = log.last();
        let last_epoch = last.map_or(0, |r| r.epoch);
        Ok(TrainSummary {
            device: format!("{device:?}"),
            train_images: split.train_images,
            val_images: split.val_images,
            resumed_from_epoch: start,
            epochs: last_epoch,
            stopped_early: last_epoch < p.epochs,
            precision: unbolt_schemas::Vocabulary::name(trainer.precision()).to_owned(),
            memory_format: unbolt_schemas::Vocabulary::name(trainer.memory_format()).to_owned(),
            images_per_sec: last.map_or(f64::NAN, |r| r.images_per_sec),
            l1_before: log.first().map_or([f64::NAN; 3], l1),
            l1_after: last.map_or([f64::NAN; 3], l1),
            final_train_total: last.map_or(f64::NAN, |r| r.train_total),
        })
    }
}

#[cfg(test)]
mod tests;
