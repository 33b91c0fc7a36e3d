//! The `train` stage: the augmented VAE on image pairs from the relation tables, with a
//! validation split by episode, a checkpoint after every epoch (weights as safetensors,
//! the config and the training log beside them, written atomically), `--resume`, and
//! the mean L1 distance of μ per relation before and after training.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use indicatif::ProgressBar;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tch::nn::OptimizerConfig;
use tch::{Device, Kind, Tensor, nn};
use unbolt_run::{Input, Outcome, RunDir, RunError, StageSpec, run_stage, write_atomic};
use unbolt_schemas::{ClassRelationRow, ClassRow, TrainLogRow, read_rows, write_table};

use crate::LearnError;
use crate::arch::{ArchParams, Preset};
use crate::data::{ImageSet, JitterParams, PairSampler, is_validation, spawn_loader};
use crate::device::{DeviceChoice, select_device};
use crate::loss::LossParams;
use crate::model::{Vae, pair_pass};

/// The stage's name.
pub const TRAIN_STAGE: &str = "train";
/// Where the final model goes, relative to the run directory.
pub const MODEL_DIR: &str = "model";
/// Where per-epoch checkpoints go (kept outside the stage's outputs, so that they
/// survive an interrupted run and `--resume` can continue from them).
pub const CHECKPOINT_DIR: &str = "checkpoints/train";
/// The weights file inside a model or checkpoint directory.
pub const WEIGHTS_FILE: &str = "vae.safetensors";
/// The config file beside the weights.
pub const CONFIG_FILE: &str = "config.json";
/// The training log beside the weights.
pub const LOG_FILE: &str = "training_log.parquet";

/// Checkpoints kept on disk (older ones are removed as training goes on).
const KEPT_CHECKPOINTS: u32 = 2;

/// Pairs per relation in the fixed validation sample.
const VAL_PAIRS_PER_RELATION: usize = 64;

/// The `[train]` config table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainParams {
    /// Architecture preset: small (64×64, CPU) or paper (256×256). Default small.
    pub preset: Preset,
    /// Architecture values replacing the preset's (`[train.arch]`), if given.
    pub arch: Option<ArchParams>,
    /// Loss weights (`[train.loss]`).
    pub loss: LossParams,
    /// Epochs. Default 15 (the paper trains 75 on a GPU).
    pub epochs: u32,
    /// Pairs per batch. Default 24 (the paper's).
    pub batch_size: usize,
    /// Adam's learning rate. Default 5e-4: the paper's 1e-4 is for 75 epochs on a GPU;
    /// with the CPU default's 15 epochs, 5e-4 separates the states far better (cluster
    /// purity 0.89 against 0.52 at k = 4 on the demo data).
    pub learning_rate: f64,
    /// Pairs per epoch; 0 means as many as there are training images. Default 0.
    pub pairs_per_epoch: usize,
    /// Share of episodes held out for validation. Default 0.1.
    pub validation_fraction: f64,
    /// Weights of inclusive, exclusive and independent pairs in a batch. Default [1, 1, 1].
    pub relation_mix: [f64; 3],
    /// Colour jitter (`[train.jitter]`).
    pub jitter: JitterParams,
    /// Seed of initialisation, sampling and jitter. Default 0.
    pub seed: u64,
    /// auto, cpu or cuda. Default auto.
    pub device: DeviceChoice,
}

impl Default for TrainParams {
    fn default() -> Self {
        Self {
            preset: Preset::Small,
            arch: None,
            loss: LossParams::default(),
            epochs: 15,
            batch_size: 24,
            learning_rate: 5e-4,
            pairs_per_epoch: 0,
            validation_fraction: 0.1,
            relation_mix: [1.0, 1.0, 1.0],
            jitter: JitterParams::default(),
            seed: 0,
            device: DeviceChoice::Auto,
        }
    }
}

impl TrainParams {
    /// The architecture in effect.
    pub fn arch(&self) -> ArchParams {
        self.arch
            .clone()
            .unwrap_or_else(|| ArchParams::preset(self.preset))
    }

    /// Validates everything before any work.
    pub fn check(&self) -> Result<(), LearnError> {
        self.arch().check()?;
        self.loss.check()?;
        let bad = |name: &'static str, reason: &str| {
            Err(LearnError::Arch {
                name,
                reason: reason.into(),
            })
        };
        if self.epochs == 0 {
            return bad("train.epochs", "must be at least 1");
        }
        if self.batch_size < 2 {
            return bad(
                "train.batch_size",
                "must be at least 2 (batch norm needs more than one sample)",
            );
        }
        if !(self.learning_rate.is_finite() && self.learning_rate > 0.0) {
            return bad("train.learning_rate", "must be a positive number");
        }
        if !(0.0..1.0).contains(&self.validation_fraction) {
            return bad("train.validation_fraction", "must be in [0, 1)");
        }
        if self.relation_mix.iter().any(|w| !w.is_finite() || *w < 0.0)
            || self.relation_mix.iter().sum::<f64>() <= 0.0
        {
            return bad(
                "train.relation_mix",
                "must be three non-negative weights with a positive sum",
            );
        }
        let j = &self.jitter;
        if !(0.0..1.0).contains(&j.brightness) || !(0.0..1.0).contains(&j.contrast) {
            return bad("train.jitter", "brightness and contrast must be in [0, 1)");
        }
        Ok(())
    }

    /// The part of the config a checkpoint must match to be resumed from (all but the
    /// number of epochs).
    fn resume_key(&self) -> serde_json::Value {
        let mut key = self.clone();
        key.epochs = 0;
        serde_json::to_value(key).unwrap_or_default()
    }
}

/// What training did, as recorded in the manifest.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TrainSummary {
    /// The device used.
    pub device: String,
    /// Training images (after the validation split).
    pub train_images: usize,
    /// Validation images.
    pub val_images: usize,
    /// The epoch training resumed after (0 when it started fresh).
    pub resumed_from_epoch: u32,
    /// The last epoch.
    pub epochs: u32,
    /// Training images per second over the epochs run (two per pair).
    pub images_per_sec: f64,
    /// Mean L1 distance of μ per relation (inclusive, exclusive, independent) before training.
    pub l1_before: [f64; 3],
    /// The same after the last epoch.
    pub l1_after: [f64; 3],
    /// The last epoch's mean training loss.
    pub final_train_total: f64,
}

/// The checkpoint record `checkpoints/train/latest.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct Latest {
    epoch: u32,
    dir: String,
    resume_key: serde_json::Value,
}

struct Split {
    train: PairSampler,
    val: PairSampler,
    val_is_train: bool,
    train_images: usize,
    val_images: usize,
}

fn split(
    images: &ImageSet,
    classes: &[ClassRow],
    relations: &[ClassRelationRow],
    p: &TrainParams,
) -> Result<Split, LearnError> {
    let val = |e: &str| is_validation(e, p.seed, p.validation_fraction);
    let train = PairSampler::new(images, classes, relations, |e| !val(e), p.relation_mix)
        .ok_or_else(|| LearnError::Data {
            path: PathBuf::from("relations"),
            problem: "the training split has no image pairs".into(),
        })?;
    let val_images = (0..images.len())
        .filter(|&i| val(images.episode(i)))
        .count();
    let (val_sampler, val_is_train) =
        match PairSampler::new(images, classes, relations, val, p.relation_mix) {
            Some(s) => (s, false),
            None => (
                PairSampler::new(images, classes, relations, |e| !val(e), p.relation_mix)
                    .ok_or_else(|| LearnError::Data {
                        path: PathBuf::from("relations"),
                        problem: "no image pairs".into(),
                    })?,
                true,
            ),
        };
    Ok(Split {
        train,
        val: val_sampler,
        val_is_train,
        train_images: images.len() - val_images,
        val_images,
    })
}

/// A fixed sample of validation pairs: per relation, the first pairs the sampler draws.
struct ValPairs {
    x1: Tensor,
    x2: Tensor,
    relation: Tensor,
}

fn val_pairs(images: &ImageSet, sampler: &PairSampler, seed: u64, device: Device) -> ValPairs {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x7a1d);
    let (mut x1, mut x2, mut rel) = (Vec::new(), Vec::new(), Vec::new());
    let mut counts = [0usize; 3];
    for _ in 0..VAL_PAIRS_PER_RELATION * 60 {
        let (i, j, r) = sampler.sample(&mut rng);
        if counts[r as usize] < VAL_PAIRS_PER_RELATION {
            counts[r as usize] += 1;
            images.push_chw(i, &mut x1, None);
            images.push_chw(j, &mut x2, None);
            rel.push(r);
        }
        if counts.iter().all(|c| *c == VAL_PAIRS_PER_RELATION) {
            break;
        }
    }
    let px = images.px() as i64;
    let n = rel.len() as i64;
    ValPairs {
        x1: Tensor::from_slice(&x1)
            .view([n, 3, px, px])
            .to_device(device),
        x2: Tensor::from_slice(&x2)
            .view([n, 3, px, px])
            .to_device(device),
        relation: Tensor::from_slice(&rel).to_device(device),
    }
}

/// Mean loss terms and per-relation L1 distances of μ on the validation pairs.
fn evaluate(vae: &Vae, v: &ValPairs, loss: &LossParams) -> ([f64; 4], [f64; 3]) {
    tch::no_grad(|| {
        let (t, o1, o2) = pair_pass(vae, &v.x1, &v.x2, &v.relation, loss, false);
        let d = (&o1.mu - &o2.mu)
            .abs()
            .sum_dim_intlist(&[1i64][..], false, Kind::Float);
        let mean_for = |code: i64| {
            let mask = v.relation.eq(code).to_kind(Kind::Float);
            let n = mask.sum(Kind::Float).double_value(&[]);
            if n > 0.0 {
                (&d * &mask).sum(Kind::Float).double_value(&[]) / n
            } else {
                f64::NAN
            }
        };
        let s = |x: &Tensor| x.double_value(&[]);
        (
            [s(&t.total), s(&t.reconstruction), s(&t.kl), s(&t.relation)],
            [mean_for(0), mean_for(1), mean_for(2)],
        )
    })
}

fn save_checkpoint(
    run: &RunDir,
    vs: &nn::VarStore,
    p: &TrainParams,
    log: &[TrainLogRow],
    epoch: u32,
) -> Result<(), LearnError> {
    let root = run.path(CHECKPOINT_DIR);
    let name = format!("epoch-{epoch:04}");
    let tmp = root.join(format!(".{name}.tmp-{}", std::process::id()));
    let dir = root.join(&name);
    let io = |path: &Path, e: std::io::Error| LearnError::Data {
        path: path.to_path_buf(),
        problem: e.to_string(),
    };
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp).map_err(|e| io(&tmp, e))?;
    write_model_files(&tmp, vs, p, log)?;
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::rename(&tmp, &dir).map_err(|e| io(&dir, e))?;
    let latest = Latest {
        epoch,
        dir: name,
        resume_key: p.resume_key(),
    };
    let bytes = serde_json::to_vec_pretty(&latest).unwrap_or_default();
    write_atomic(root.join("latest.json"), &bytes).map_err(|e| LearnError::Data {
        path: root.join("latest.json"),
        problem: e.to_string(),
    })?;
    // Keep the last two epochs: the latest, and one more in case it is damaged.
    if let Some(old) = epoch.checked_sub(KEPT_CHECKPOINTS) {
        let _ = std::fs::remove_dir_all(root.join(format!("epoch-{old:04}")));
    }
    Ok(())
}

/// Writes weights, config and log into `dir`.
fn write_model_files(
    dir: &Path,
    vs: &nn::VarStore,
    p: &TrainParams,
    log: &[TrainLogRow],
) -> Result<(), LearnError> {
    let weights = dir.join(WEIGHTS_FILE);
    vs.save(&weights).map_err(|e| LearnError::Checkpoint {
        path: weights.clone(),
        problem: e.to_string(),
    })?;
    let config = serde_json::json!({ "train": p, "arch": p.arch() });
    let bytes = serde_json::to_vec_pretty(&config).unwrap_or_default();
    std::fs::write(dir.join(CONFIG_FILE), bytes).map_err(|e| LearnError::Data {
        path: dir.join(CONFIG_FILE),
        problem: e.to_string(),
    })?;
    let batch = TrainLogRow::to_batch(log).map_err(|e| LearnError::Data {
        path: dir.join(LOG_FILE),
        problem: e.to_string(),
    })?;
    write_table(&dir.join(LOG_FILE), &batch)?;
    Ok(())
}

/// Loads the latest checkpoint when it was made with the same config; returns its epoch
/// and log.
fn resume(
    run: &RunDir,
    vs: &mut nn::VarStore,
    p: &TrainParams,
) -> Result<Option<(u32, Vec<TrainLogRow>)>, LearnError> {
    let latest_path = run.path(CHECKPOINT_DIR).join("latest.json");
    let Ok(bytes) = std::fs::read(&latest_path) else {
        return Ok(None);
    };
    let latest: Latest = serde_json::from_slice(&bytes).map_err(|e| LearnError::Checkpoint {
        path: latest_path.clone(),
        problem: format!("not a checkpoint record: {e}"),
    })?;
    if latest.resume_key != p.resume_key() {
        return Err(LearnError::Checkpoint {
            path: latest_path,
            problem: "the last checkpoint was trained with another config; train without --resume (or with --force) to start over".into(),
        });
    }
    let dir = run.path(CHECKPOINT_DIR).join(&latest.dir);
    let weights = dir.join(WEIGHTS_FILE);
    vs.load(&weights).map_err(|e| LearnError::Checkpoint {
        path: weights.clone(),
        problem: format!("does not load into this network: {e}"),
    })?;
    let log = read_rows(&dir.join(LOG_FILE), TrainLogRow::from_batch)?;
    Ok(Some((latest.epoch, log)))
}

/// Runs the stage.
pub fn run_train(
    run: &RunDir,
    params: &TrainParams,
    resume_training: bool,
    force: bool,
    unbolt_version: &str,
    progress: &ProgressBar,
) -> Result<(Outcome, TrainSummary), RunError> {
    let stage_err = |e: LearnError| RunError::Stage {
        stage: TRAIN_STAGE.into(),
        source: Box::new(e),
    };
    params.check().map_err(stage_err)?;
    let spec = StageSpec {
        name: TRAIN_STAGE.into(),
        version: 1,
        unbolt_version: unbolt_version.into(),
        inputs: vec![
            Input::from_stage("dataset/images", "ingest"),
            Input::from_stage("relations/classes.parquet", "relate"),
            Input::from_stage("relations/class_relations.parquet", "relate"),
        ],
        outputs: vec![PathBuf::from(MODEL_DIR)],
        config: serde_json::json!({ "train": params }),
        force: force || resume_training,
    };
    let mut summary = TrainSummary::default();
    let outcome = run_stage(run, &spec, |ctx| -> Result<(), LearnError> {
        let device = select_device(params.device)?;
        let arch = params.arch();
        let images = Arc::new(ImageSet::load(&ctx.input("dataset/images"), arch.input_px)?);
        let classes = read_rows(
            &ctx.input("relations/classes.parquet"),
            ClassRow::from_batch,
        )?;
        let relations = read_rows(
            &ctx.input("relations/class_relations.parquet"),
            ClassRelationRow::from_batch,
        )?;
        let split = split(&images, &classes, &relations, params)?;
        if split.val_is_train {
            tracing::warn!(
                "train: the validation split has no image pairs; validation figures use training pairs"
            );
        }

        tch::manual_seed(params.seed as i64);
        let mut vs = nn::VarStore::new(device);
        let vae = Vae::new(&vs.root(), &arch)?;
        let mut opt = nn::Adam::default()
            .build(&vs, params.learning_rate)
            .map_err(|e| LearnError::Checkpoint {
                path: PathBuf::from("<optimizer>"),
                problem: e.to_string(),
            })?;
        let val = val_pairs(&images, &split.val, params.seed, device);

        let (start, mut log) = match if resume_training {
            resume(run, &mut vs, params)?
        } else {
            None
        } {
            Some((epoch, log)) => (epoch, log),
            None => {
                let (_, d) = evaluate(&vae, &val, &params.loss);
                let nan = f64::NAN;
                (
                    0,
                    vec![TrainLogRow {
                        epoch: 0,
                        values: [
                            nan, nan, nan, nan, nan, nan, nan, nan, d[0], d[1], d[2], nan,
                        ],
                    }],
                )
            }
        };
        let before = log
            .first()
            .map(|r| [r.values[8], r.values[9], r.values[10]])
            .unwrap_or([f64::NAN; 3]);
        let pairs = if params.pairs_per_epoch == 0 {
            split.train_images
        } else {
            params.pairs_per_epoch
        };
        let batches = pairs.div_ceil(params.batch_size).max(1);
        let train_sampler = Arc::new(split.train);
        let px = arch.input_px;
        let epochs_to_run = params.epochs.saturating_sub(start);
        progress.set_length(u64::from(epochs_to_run) * batches as u64);
        let started = Instant::now();
        for epoch in start + 1..=params.epochs {
            let rx = spawn_loader(
                images.clone(),
                train_sampler.clone(),
                params.batch_size,
                batches,
                Some(params.jitter),
                params.seed ^ (u64::from(epoch) << 32),
            );
            let mut sums = [0f64; 4];
            for b in rx {
                let n = b.relation.len() as i64;
                let x1 = Tensor::from_slice(&b.x1)
                    .view([n, 3, px, px])
                    .to_device(device);
                let x2 = Tensor::from_slice(&b.x2)
                    .view([n, 3, px, px])
                    .to_device(device);
                let rel = Tensor::from_slice(&b.relation).to_device(device);
                let (t, _, _) = pair_pass(&vae, &x1, &x2, &rel, &params.loss, true);
                opt.backward_step(&t.total);
                for (s, v) in sums
                    .iter_mut()
                    .zip([&t.total, &t.reconstruction, &t.kl, &t.relation])
                {
                    *s += v.double_value(&[]);
                }
                progress.inc(1);
            }
            let (vl, d) = evaluate(&vae, &val, &params.loss);
            let m = batches as f64;
            let elapsed = started.elapsed().as_secs_f64();
            let done = f64::from(epoch - start) * (batches * params.batch_size * 2) as f64;
            log.push(TrainLogRow {
                epoch,
                values: [
                    sums[0] / m,
                    sums[1] / m,
                    sums[2] / m,
                    sums[3] / m,
                    vl[0],
                    vl[1],
                    vl[2],
                    vl[3],
                    d[0],
                    d[1],
                    d[2],
                    done / elapsed,
                ],
            });
            tracing::info!(
                "train: epoch {epoch}/{}: loss {:.2} (recon {:.2}, kl {:.2}, relation {:.2}); val {:.2}; L1 inclusive {:.2} exclusive {:.2} independent {:.2}",
                params.epochs,
                sums[0] / m,
                sums[1] / m,
                sums[2] / m,
                sums[3] / m,
                vl[0],
                d[0],
                d[1],
                d[2]
            );
            save_checkpoint(run, &vs, params, &log, epoch)?;
        }
        let model_dir = ctx.output(MODEL_DIR).map_err(|e| LearnError::Data {
            path: run.path(MODEL_DIR),
            problem: e.to_string(),
        })?;
        std::fs::create_dir_all(&model_dir).map_err(|e| LearnError::Data {
            path: model_dir.clone(),
            problem: e.to_string(),
        })?;
        write_model_files(&model_dir, &vs, params, &log)?;
        let last = log.last().map(|r| r.values).unwrap_or([f64::NAN; 12]);
        summary = TrainSummary {
            device: format!("{device:?}"),
            train_images: split.train_images,
            val_images: split.val_images,
            resumed_from_epoch: start,
            epochs: params.epochs,
            images_per_sec: last[11],
            l1_before: before,
            l1_after: [last[8], last[9], last[10]],
            final_train_total: last[0],
        };
        ctx.set_summary(serde_json::to_value(&summary).unwrap_or_default());
        Ok(())
    })?;
    progress.finish_and_clear();
    let summary = outcome.summary_or(summary);
    Ok((outcome, summary))
}
