//! The `[train]` config table with its `[train.loss]` and `[train.jitter]` tables, their
//! defaults and their checks.

use serde::{Deserialize, Serialize};
use unbolt_run::{ParamError, ensure};
use unbolt_schemas::{Valid, params};

use crate::arch::{ArchParams, Preset};
use crate::device::DeviceChoice;

params! {
    /// The `[train]` config table.
    #[derive(Debug, Clone, PartialEq)]
    pub struct TrainParams in "train" {
        /// Architecture preset: small (64×64, CPU) or paper (256×256).
        pub preset: Preset = Preset::Small,
        /// Architecture values replacing the preset's (`[train.arch]`), if given.
        pub arch: Option<ArchParams> = None,
        /// Loss weights (`[train.loss]`).
        pub loss: LossParams = LossParams::default(),
        /// Epochs (the paper trains 75 on a GPU; 10 at the CPU default's learning rate reach the
        /// states 15 reached at 5e-4: docs/experiments/2026-12-25-training-time-to-quality.md).
        pub epochs: u32 = 10; valid: Valid::AtLeast(1.0),
        /// Pairs per batch (the default is the paper's; batch norm needs more than one).
        pub batch_size: usize = 24; valid: Valid::AtLeast(2.0),
        /// Adam's learning rate. The paper's 1e-4 is for 75 epochs on a GPU; on the CPU default's
        /// few epochs a higher rate separates the states far better (5e-4 against 1e-4: cluster
        /// purity 0.89 against 0.52 at k = 4 on the demo data; over three demonstration sets 1e-3
        /// in 10 epochs learns the states of 5e-4 in 15; 2e-3 collapsed them on the one set tried).
        pub learning_rate: f64 = 1e-3; valid: Valid::Positive,
        /// Pairs per epoch; 0 means as many as there are training images.
        pub pairs_per_epoch: usize = 0,
        /// Share of episodes held out for validation.
        pub validation_fraction: f64 = 0.1; valid: Valid::From(0.0, 1.0),
        /// Weights of inclusive, exclusive and independent pairs in a batch.
        pub relation_mix: [f64; 3] = [1.0, 1.0, 1.0],
        /// Colour jitter (`[train.jitter]`).
        pub jitter: JitterParams = JitterParams::default(),
        /// Seed of initialisation, sampling and jitter.
        pub seed: u64 = 0,
        /// auto, cpu or cuda.
        pub device: DeviceChoice = DeviceChoice::Auto,
        /// Pixels the training loader holds in memory at once (MiB). When the dataset's images fit,
        /// all are held and pairs are drawn from the whole split; when not, the loader reads
        /// windows of row groups that fit, one after another, and draws each window's share of the
        /// batches among its images. The default holds about 43 000 images at 64×64, 2 700 at
        /// 256×256.
        pub loader_buffer_mib: usize = 512; valid: Valid::Between(1.0, 1_048_576.0),
        /// fp32, or bf16: the forward passes in bfloat16 where libtorch's autocast lowers them
        /// (weights, gradients, optimiser and loss stay fp32); auto picks bf16 on a CUDA device
        /// or a CPU with bfloat16 units (AVX512-BF16), else fp32.
        pub precision: Precision = Precision::Auto,
        /// How the images and convolution weights lie in memory while training: contiguous (NCHW),
        /// or channels-last (NHWC), where libtorch's oneDNN convolutions take other kernels (the
        /// same arithmetic, rounded differently; the saved weights are contiguous either way);
        /// auto is channels-last on a CPU with AVX-512 and no AMX, contiguous elsewhere.
        /// Channels-last made the training step 1.15× faster on such a CPU, but learned worse
        /// states there on every demonstration set tried, so contiguous is the default
        /// (docs/experiments/2026-12-25-channels-last.md).
        pub memory_format: MemoryFormat = MemoryFormat::Contiguous,
        /// How the learning rate moves over the steps: constant, or one-cycle (up from
        /// learning_rate / 25 to learning_rate over `warmup_share` of the steps, then down to
        /// learning_rate / 250 000, both along a cosine, as PyTorch's OneCycleLR).
        pub schedule: Schedule = Schedule::Constant,
        /// The one-cycle schedule's share of the steps spent rising to the peak.
        pub warmup_share: f64 = 0.3; valid: Valid::Open(0.0, 1.0),
        /// Epochs without a lower validation relation loss after which training stops (the
        /// model is the last epoch's, as at the end of `epochs`); 0 trains every epoch.
        pub patience: u32 = 0,
    }
}

/// How training's learning rate moves over the steps.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Schedule {
    /// `train.learning_rate` at every step.
    #[default]
    Constant,
    /// Warm-up to `train.learning_rate`, then cosine annealing to nearly zero.
    OneCycle,
}

unbolt_schemas::vocabulary!(Schedule {
    Constant => "constant": "the learning rate at every step",
    OneCycle => "one-cycle": "cosine warm-up to the learning rate, then cosine annealing to nearly zero",
});

/// PyTorch's OneCycleLR defaults: the first step's rate is the peak over 25, the last
/// step's the first's over 10 000.
const ONE_CYCLE_DIV: f64 = 25.0;
const ONE_CYCLE_FINAL_DIV: f64 = 1e4;

impl Schedule {
    /// The learning rate of step `step` (0-based) of `steps`, for peak rate `peak` and a
    /// warm-up over `warmup_share` of the steps.
    pub fn rate(self, peak: f64, warmup_share: f64, step: usize, steps: usize) -> f64 {
        match self {
            Schedule::Constant => peak,
            Schedule::OneCycle => {
                let first = peak / ONE_CYCLE_DIV;
                let last = first / ONE_CYCLE_FINAL_DIV;
                let last_step = steps.saturating_sub(1) as f64;
                // PyTorch: the warm-up ends at step pct_start·total − 1.
                let rise = (warmup_share * steps as f64 - 1.0).max(0.0);
                let at = step as f64;
                let cos = |from: f64, to: f64, t: f64| {
                    to + (from - to) * (1.0 + (std::f64::consts::PI * t.clamp(0.0, 1.0)).cos())
                        / 2.0
                };
                if at <= rise && rise > 0.0 {
                    cos(first, peak, at / rise)
                } else if last_step > rise {
                    cos(peak, last, (at - rise) / (last_step - rise))
                } else {
                    peak
                }
            }
        }
    }
}

/// The arithmetic of training's forward passes.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Precision {
    /// 32-bit floats throughout.
    Fp32,
    /// bfloat16 autocast for the forward passes.
    Bf16,
    /// bf16 on a CUDA device or a CPU with bfloat16 units, else fp32.
    #[default]
    Auto,
}

unbolt_schemas::vocabulary!(Precision {
    Fp32 => "fp32": "32-bit floats throughout",
    Bf16 => "bf16": "bfloat16 autocast for the forward passes (weights and loss fp32)",
    Auto => "auto": "bf16 on a CUDA device or a CPU with AVX512-BF16, else fp32",
});

/// How training's images and convolution weights lie in memory.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MemoryFormat {
    /// NCHW, libtorch's default.
    #[default]
    Contiguous,
    /// NHWC strides under the same NCHW shapes.
    ChannelsLast,
    /// channels-last on a CPU with AVX-512 and no AMX, else contiguous.
    Auto,
}

unbolt_schemas::vocabulary!(MemoryFormat {
    Contiguous => "contiguous": "NCHW, libtorch's default",
    ChannelsLast => "channels-last": "NHWC strides under the same shapes",
    Auto => "auto": "channels-last on a CPU with AVX-512 and no AMX, else contiguous",
});

params! {
    /// The loss weights (the `[train.loss]` config table).
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct LossParams in "train.loss" {
        /// Weight of the relation loss; 0 gives a plain β-VAE (the ablation). The default is
        /// high so that L_r is not drowned by a reconstruction term summed over 12 288 pixel
        /// values.
        pub alpha: f64 = 10.0; valid: Valid::NonNegative,
        /// Weight of the KL term.
        pub beta: f64 = 1.0; valid: Valid::NonNegative,
        /// The margin d_m in L1 latent distance (exclusive pairs get 2·d_m). The default is above
        /// the L1 distance that independent pairs reach by reconstruction alone (20 is enough for
        /// that, 40 separates the four image states better:
        /// docs/experiments/2026-12-15-relation-loss-margin.md).
        pub margin_dm: f64 = 40.0; valid: Valid::NonNegative,
    }
}

params! {
    /// What is varied in each training image: colour jitter (torchvision's ColorJitter
    /// semantics) and mirroring.
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct JitterParams in "train.jitter" {
        /// Brightness factor drawn from [1 − b, 1 + b] (the default is the paper's).
        pub brightness: f64 = 0.04; valid: Valid::From(0.0, 1.0),
        /// Contrast factor drawn from [1 − c, 1 + c], around the image's mean grey (the default is
        /// the paper's).
        pub contrast: f64 = 0.08; valid: Valid::From(0.0, 1.0),
        /// Also mirror each image left–right and top–bottom, each with probability ½. Sound where
        /// the state does not depend on the side the scene is seen from (a camera looking down
        /// the tool axis); the images of a pair are mirrored independently. The encoder then
        /// reads the mirror images of `execute.views = "mirrors"` as it reads the images.
        pub mirror: bool = true,
    }
}

/// Puts `prefix.` before the key of a nested table's error.
fn under(prefix: &'static str) -> impl FnOnce(ParamError) -> ParamError {
    move |e| ParamError::new(format!("{prefix}.{}", e.key), e.reason)
}

impl TrainParams {
    /// The architecture in effect.
    pub fn arch(&self) -> ArchParams {
        self.arch
            .clone()
            .unwrap_or_else(|| ArchParams::preset(self.preset))
    }

    /// Validates everything before any work; the error names the config key.
    pub fn check(&self) -> Result<(), ParamError> {
        self.check_declared()?;
        self.loss.check_declared()?;
        self.jitter.check_declared()?;
        self.arch().check().map_err(under("train"))?;
        let mix = &self.relation_mix;
        ensure(
            mix.iter().all(|w| w.is_finite() && *w >= 0.0) && mix.iter().sum::<f64>() > 0.0,
            "train.relation_mix",
            || "must be three non-negative weights with a positive sum".into(),
        )
    }

    /// The part of the config a checkpoint must match to be resumed from: all but the
    /// number of epochs under a constant learning rate; everything under a schedule, whose
    /// rate at a step depends on the number of steps.
    pub fn resume_key(&self) -> Result<serde_json::Value, serde_json::Error> {
        let mut key = self.clone();
        if self.schedule == Schedule::Constant {
            key.epochs = 0;
        }
        serde_json::to_value(key)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_defaults_pass_the_check() {
        TrainParams::default().check().unwrap();
    }

    #[test]
    fn a_bad_value_is_named_by_its_config_key() {
        let key = |f: fn(&mut TrainParams)| {
            let mut p = TrainParams::default();
            f(&mut p);
            p.check().unwrap_err().key
        };
        assert_eq!(key(|p| p.epochs = 0), "train.epochs");
        assert_eq!(key(|p| p.batch_size = 1), "train.batch_size");
        assert_eq!(key(|p| p.learning_rate = f64::NAN), "train.learning_rate");
        assert_eq!(
            key(|p| p.validation_fraction = 1.0),
            "train.validation_fraction"
        );
        assert_eq!(key(|p| p.relation_mix = [0.0; 3]), "train.relation_mix");
        assert_eq!(
            key(|p| p.relation_mix = [1.0, -1.0, 1.0]),
            "train.relation_mix"
        );
        assert_eq!(key(|p| p.jitter.contrast = 1.0), "train.jitter.contrast");
        assert_eq!(key(|p| p.loss.beta = -1.0), "train.loss.beta");
        assert_eq!(
            key(|p| {
                p.arch = Some(ArchParams {
                    input_px: 48,
                    ..ArchParams::default()
                });
            }),
            "train.arch.input_px"
        );
    }

    #[test]
    fn the_resume_key_ignores_only_the_epochs() {
        let a = TrainParams::default();
        let mut b = a.clone();
        b.epochs = 99;
        assert_eq!(a.resume_key().unwrap(), b.resume_key().unwrap());
        b.seed = 1;
        assert_ne!(a.resume_key().unwrap(), b.resume_key().unwrap());
    }

    #[test]
    fn under_a_schedule_the_resume_key_keeps_the_epochs() {
        let a = TrainParams {
            schedule: Schedule::OneCycle,
            ..TrainParams::default()
        };
        let mut b = a.clone();
        b.epochs = 99;
        assert_ne!(a.resume_key().unwrap(), b.resume_key().unwrap());
    }

    #[test]
    fn one_cycle_rises_to_the_peak_and_falls_as_pytorch_does() {
        let s = Schedule::OneCycle;
        let (peak, steps) = (1e-3, 100);
        let rate = |step| s.rate(peak, 0.3, step, steps);
        // PyTorch's OneCycleLR(max_lr=1e-3, total_steps=100): step 0 at max_lr / 25, the
        // peak at step 29, the last step at max_lr / 25 / 1e4.
        assert!((rate(0) - 4e-5).abs() < 1e-12);
        assert!((rate(29) - peak).abs() < 1e-12);
        assert!((rate(99) - 4e-9).abs() < 1e-15);
        // Halfway up the cosine (step 1 of a warm-up that ends at step 2) gives the mean
        // of the two ends.
        assert!((s.rate(peak, 0.6, 1, 5) - (4e-5 + peak) / 2.0).abs() < 1e-12);
        assert!((1..30).all(|i| rate(i) > rate(i - 1)));
        assert!((30..100).all(|i| rate(i) < rate(i - 1)));
        assert_eq!(Schedule::Constant.rate(peak, 0.3, 57, steps), peak);
    }
}
