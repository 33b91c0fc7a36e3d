//! One training run's network, optimiser and loader: an epoch of optimiser steps on
//! freshly drawn pairs, and the measurement on the fixed validation pairs.

use std::sync::Arc;

use indicatif::ProgressBar;
use tch::nn::OptimizerConfig;
use tch::{Device, Kind, Tensor, nn};

use crate::LearnError;
use crate::data::{ImageSet, JitterParams, PairSampler, spawn_loader};
use crate::loss::LossParams;
use crate::memory_format::laid_out;
use crate::model::{Vae, pair_pass};
use crate::train::TrainParams;
use crate::train::split::ValPairs;
use unbolt_params::{ArchParams, MemoryFormat, Precision, Schedule};

/// Mean loss terms: total, reconstruction, KL, relation.
pub(crate) type LossMeans = [f64; 4];

/// What one measurement on the validation pairs gives.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Validation {
    /// Mean loss terms.
    pub(crate) losses: LossMeans,
    /// Mean L1 distance of μ per relation (inclusive, exclusive, independent).
    pub(crate) l1: [f64; 3],
}

/// The network, its optimiser and the source of its training batches.
pub(crate) struct Trainer {
    vs: nn::VarStore,
    vae: Vae,
    opt: nn::Optimizer,
    images: Arc<ImageSet>,
    sampler: Arc<PairSampler>,
    device: Device,
    px: i64,
    loss: LossParams,
    jitter: JitterParams,
    seed: u64,
    batch_size: usize,
    batches: usize,
    precision: Precision,
    memory_format: MemoryFormat,
    schedule: Schedule,
    peak_rate: f64,
    warmup_share: f64,
    steps: usize,
}

impl Trainer {
    /// Seeds libtorch's global generator with `train.seed` (once, here) and builds the
    /// network and Adam; an epoch is `batches` batches of `train.batch_size` pairs, and the
    /// learning rate follows `train.schedule` over `train.epochs` such epochs.
    pub(crate) fn new(
        p: &TrainParams,
        arch: &ArchParams,
        device: Device,
        images: Arc<ImageSet>,
        sampler: PairSampler,
        batches: usize,
    ) -> Result<Self, LearnError> {
        // An autocast region that cannot be entered fails here, before any training.
        let precision = crate::autocast::resolve_precision(p.precision, device);
        crate::autocast::at_precision(precision, device, || ())?;
        tch::manual_seed(p.seed as i64);
        let vs = nn::VarStore::new(device);
        let vae = Vae::new(&vs.root(), arch)?;
        let memory_format = crate::memory_format::resolve_memory_format(p.memory_format, device);
        if memory_format == MemoryFormat::ChannelsLast {
            crate::memory_format::vars_channels_last(&vs)?;
        }
        let opt = nn::Adam::default()
            .build(&vs, p.learning_rate)
            .map_err(LearnError::torch("building the optimiser"))?;
        Ok(Self {
            vs,
            vae,
            opt,
            images,
            sampler: Arc::new(sampler),
            device,
            px: arch.input_px,
            loss: p.loss,
            jitter: p.jitter,
            seed: p.seed,
            batch_size: p.batch_size,
            batches,
            precision,
            memory_format,
            schedule: p.schedule,
            peak_rate: p.learning_rate,
            warmup_share: p.warmup_share,
            steps: batches * p.epochs as usize,
        })
    }

    /// The weights.
    pub(crate) fn vs(&self) -> &nn::VarStore {
        &self.vs
    }

    /// The weights, to load a checkpoint into.
    pub(crate) fn vs_mut(&mut self) -> &mut nn::VarStore {
        &mut self.vs
    }

    /// The precision the forward passes run at (`train.precision` resolved on this machine).
    pub(crate) fn precision(&self) -> Precision {
        self.precision
    }

    /// How the images and convolution weights lie in memory (`train.memory_format`
    /// resolved on this machine).
    pub(crate) fn memory_format(&self) -> MemoryFormat {
        self.memory_format
    }

    /// Batches per epoch.
    pub(crate) fn batches(&self) -> usize {
        self.batches
    }

    /// Training images per epoch (two per pair).
    pub(crate) fn images_per_epoch(&self) -> usize {
        self.batches * self.batch_size * 2
    }

    /// One epoch: the loader's stream for (`train.seed`, `epoch`), one optimiser step per
    /// batch; returns the mean loss terms over the batches.
    pub(crate) fn epoch(
        &mut self,
        epoch: u32,
        progress: &ProgressBar,
    ) -> Result<LossMeans, LearnError> {
        let rx = spawn_loader(
            self.images.clone(),
            self.sampler.clone(),
            self.batch_size,
            self.batches,
            Some(self.jitter),
            self.seed ^ (u64::from(epoch) << 32),
        );
        let (px, device) = (self.px, self.device);
        let mut sums = [0f64; 4];
        let mut served = 0usize;
        let first_step = (epoch as usize).saturating_sub(1) * self.batches;
        for b in rx {
            let b = b?;
            let rate = self.schedule.rate(
                self.peak_rate,
                self.warmup_share,
                first_step + served,
                self.steps,
            );
            self.opt.set_lr(rate);
            served += 1;
            let n = b.relation.len() as i64;
            let images = |x: &[f32]| {
                let x = Tensor::from_slice(x).view([n, 3, px, px]).to_device(device);
                laid_out(&x, self.memory_format)
            };
            let (x1, x2) = (images(&b.x1), images(&b.x2));
            let rel = Tensor::from_slice(&b.relation).to_device(device);
            let (t, _, _) = pair_pass(&self.vae, &x1, &x2, &rel, &self.loss, true, self.precision)?;
            self.opt.backward_step(&t.total);
            for (s, v) in sums
                .iter_mut()
                .zip([&t.total, &t.reconstruction, &t.kl, &t.relation])
            {
                *s += v.double_value(&[]);
            }
            progress.inc(1);
        }
        if served != self.batches {
            return Err(LearnError::Loader {
                served,
                expected: self.batches,
            });
        }
        let m = served as f64;
        Ok(sums.map(|s| s / m))
    }

    /// Mean loss terms and per-relation L1 distances of μ on the validation pairs (laid out
    /// as the training images are: [`ValPairs::laid_out`]).
    pub(crate) fn validate(&self, v: &ValPairs) -> Result<Validation, LearnError> {
        tch::no_grad(|| {
            let (t, o1, o2) = pair_pass(
                &self.vae,
                &v.x1,
                &v.x2,
                &v.relation,
                &self.loss,
                false,
                self.precision,
            )?;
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
            Ok(Validation {
                losses: [s(&t.total), s(&t.reconstruction), s(&t.kl), s(&t.relation)],
                l1: [mean_for(0), mean_for(1), mean_for(2)],
            })
        })
    }
}
