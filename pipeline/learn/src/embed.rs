//! The `embed` stage: every image through the trained encoder into the `latents` table
//! (`image_id`, `mu`, `logvar`, the model's hash), in batches, on the CPU or a GPU.

use indicatif::ProgressBar;
use serde::{Deserialize, Serialize};
use tch::Tensor;
use unbolt_run::{Input, ParamError, Params, Stage, StageContext, layout};
use unbolt_schemas::LatentRow;

use crate::LearnError;
use crate::data::ImageSet;
use crate::device::select_device;
use crate::loaded::{LoadedModel, load_model};
pub use unbolt_params::EmbedParams;

/// The stage's name.
pub const EMBED_STAGE: &str = layout::stage::EMBED;
/// The latents table, relative to the run directory.
pub const LATENTS_FILE: &str = layout::LATENTS.path;

/// Pixels embed holds at once: all of the dataset's when they fit, else a window of row
/// groups at a time (the latents are the same either way).
const EMBED_BUFFER_BYTES: usize = 512 << 20;

/// What the embed stage records as its config: `{"embed": {…}}`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EmbedStageParams {
    /// The `[embed]` table.
    pub embed: EmbedParams,
}

impl Params for EmbedStageParams {
    fn check(&self) -> Result<(), ParamError> {
        self.embed.check()
    }
}

/// What embed did.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct EmbedSummary {
    /// Images encoded.
    pub images: usize,
    /// Latent dimension.
    pub latent_dim: i64,
    /// BLAKE3 of the weights.
    pub model_hash: String,
    /// The device used.
    pub device: String,
}

/// The embed stage: its parameters and the progress bar it advances once per image.
pub struct EmbedStage<'a> {
    params: EmbedStageParams,
    progress: &'a ProgressBar,
}

impl<'a> EmbedStage<'a> {
    /// The stage with `params`.
    pub fn new(params: EmbedParams, progress: &'a ProgressBar) -> Self {
        Self {
            params: EmbedStageParams { embed: params },
            progress,
        }
    }

    /// Every image's latent row, in table order, `embed.batch_size` consecutive images
    /// per forward pass (the same batches whether the images are held at once or read a
    /// window at a time).
    fn encode_all(
        &self,
        model: &LoadedModel,
        images: &ImageSet,
        device: tch::Device,
    ) -> Result<Vec<LatentRow>, LearnError> {
        let batch_size = self.params.embed.batch_size;
        self.progress.set_length(images.len() as u64);
        let mut rows = Vec::with_capacity(images.len());
        let mut x = Vec::new();
        let mut next = 0;
        for groups in images.windows(None) {
            let window;
            let pixels = match images.resident() {
                Some(p) => p,
                None => {
                    window = images.window(&groups)?;
                    &window
                }
            };
            for i in images.positions(&groups) {
                pixels.push_chw(i, &mut x, None);
                let pending = i + 1 - next;
                if pending == batch_size || i + 1 == images.len() {
                    self.encode(model, images, device, &x, next, &mut rows)?;
                    self.progress.inc(pending as u64);
                    next = i + 1;
                    x.clear();
                }
            }
        }
        Ok(rows)
    }

    /// The latent rows of the images at positions `first..` whose CHW floats are `x`.
    fn encode(
        &self,
        model: &LoadedModel,
        images: &ImageSet,
        device: tch::Device,
        x: &[f32],
        first: usize,
        rows: &mut Vec<LatentRow>,
    ) -> Result<(), LearnError> {
        let px = model.arch.input_px;
        let n = (x.len() / (3 * px * px) as usize) as i64;
        let input = Tensor::from_slice(x).view([n, 3, px, px]).to_device(device);
        let (mu, logvar) = tch::no_grad(|| model.vae.encode(&input, false));
        let to_rows = |t: Tensor| {
            Vec::<Vec<f32>>::try_from(t.to_device(tch::Device::Cpu).contiguous())
                .map_err(LearnError::torch("copying latents to the host"))
        };
        for (k, (m, l)) in to_rows(mu)?.into_iter().zip(to_rows(logvar)?).enumerate() {
            rows.push(LatentRow {
                image_id: images.ids()[first + k],
                mu: m,
                logvar: l,
                model_hash: model.hash.clone(),
            });
        }
        Ok(())
    }
}

impl Stage for EmbedStage<'_> {
    type Params = EmbedStageParams;
    type Summary = EmbedSummary;
    type Error = LearnError;
    const NAME: &'static str = layout::stage::EMBED;
    const VERSION: u32 = 1;

    fn params(&self) -> &EmbedStageParams {
        &self.params
    }

    fn inputs(&self) -> Vec<Input> {
        vec![layout::MODEL.into(), layout::IMAGES.into()]
    }

    fn outputs(&self) -> Vec<layout::Artifact> {
        vec![layout::LATENTS]
    }

    fn run(&self, ctx: &mut StageContext) -> Result<EmbedSummary, LearnError> {
        let device = select_device(self.params.embed.device)?;
        let model_dir = ctx.input(layout::MODEL.path);
        let model = load_model(&model_dir, device)?;
        model.check_image_prep(&unbolt_run::RunDir::new(ctx.input("")), &model_dir)?;
        let images = ImageSet::load(
            &ctx.input(layout::IMAGES.path),
            model.arch.input_px,
            EMBED_BUFFER_BYTES,
        )?;
        let rows = self.encode_all(&model, &images, device)?;
        ctx.write_rows(layout::LATENTS, &rows, model.arch.latent_dim as i32)?;
        Ok(EmbedSummary {
            images: rows.len(),
            latent_dim: model.arch.latent_dim,
            model_hash: model.hash,
            device: format!("{device:?}"),
        })
    }
}

#[cfg(test)]
mod tests {
    use unbolt_run::{Classify, Failure, RunDir, RunOptions, StageError};
    use unbolt_schemas::read_rows;

    use super::*;
    use crate::fixture;

    #[allow(clippy::result_large_err)]
    fn embed(run: &RunDir, params: EmbedParams) -> Result<EmbedSummary, StageError<LearnError>> {
        let bar = ProgressBar::hidden();
        let options = RunOptions::new("test", "test").forced(true);
        unbolt_run::run(run, &EmbedStage::new(params, &bar), &options).map(|d| d.summary)
    }

    /// A run with a trained model, and libtorch's generator held for the test: loading a
    /// model initialises a network before its weights are read, which draws from the
    /// generator that seeded tests beside it draw from.
    fn trained() -> (
        tempfile::TempDir,
        RunDir,
        std::sync::MutexGuard<'static, ()>,
    ) {
        let (dir, run) = fixture::run_dir();
        let rng = crate::tch_rng_lock();
        let bar = ProgressBar::hidden();
        let stage = crate::TrainStage::new(fixture::train_params(1), false, &bar);
        unbolt_run::run(&run, &stage, &RunOptions::new("test", "test")).unwrap();
        (dir, run, rng)
    }

    fn cpu() -> EmbedParams {
        EmbedParams {
            batch_size: 7,
            device: crate::DeviceChoice::Cpu,
        }
    }

    #[test]
    fn regression_the_recorded_config_keeps_its_shape() {
        let bar = ProgressBar::hidden();
        let stage = EmbedStage::new(EmbedParams::default(), &bar);
        assert_eq!(
            serde_json::to_value(stage.params()).unwrap(),
            serde_json::json!({"embed": {"batch_size": 256, "device": "auto"}})
        );
    }

    #[test]
    fn every_image_gets_one_latent_of_the_model() {
        let (_dir, run, _rng) = trained();
        let s = embed(&run, cpu()).unwrap();
        assert_eq!((s.images, s.latent_dim), (18, 4));
        let rows = read_rows::<LatentRow>(&run.path(LATENTS_FILE)).unwrap();
        assert_eq!(rows.len(), 18);
        assert!(
            rows.iter()
                .all(|r| r.mu.len() == 4 && r.model_hash == s.model_hash)
        );
        let first = std::fs::read(run.path(LATENTS_FILE)).unwrap();
        embed(&run, cpu()).unwrap();
        assert_eq!(first, std::fs::read(run.path(LATENTS_FILE)).unwrap());
    }

    #[test]
    fn latents_are_the_same_read_a_window_at_a_time() {
        let (_dir, run, _rng) = trained();
        let model = load_model(&run.path(layout::MODEL.path), tch::Device::Cpu).unwrap();
        let bar = ProgressBar::hidden();
        let stage = EmbedStage::new(cpu(), &bar);
        let images = |buffer| {
            ImageSet::load(&run.path(layout::IMAGES.path), model.arch.input_px, buffer).unwrap()
        };
        let (all, few) = (images(1 << 20), images(4 * 16 * 16 * 3));
        assert!(all.resident().is_some() && few.resident().is_none());
        let a = stage.encode_all(&model, &all, tch::Device::Cpu).unwrap();
        let b = stage.encode_all(&model, &few, tch::Device::Cpu).unwrap();
        assert_eq!(a.len(), 18);
        assert_eq!(a, b);
    }

    #[test]
    fn the_mirror_views_are_the_mirrored_images_own_latents() {
        let (_dir, run, _rng) = trained();
        let model = load_model(&run.path(layout::MODEL.path), tch::Device::Cpu).unwrap();
        let px = fixture::PX as usize;
        let rgb: Vec<u8> = (0..px * px * 3).map(|i| (i * 37 % 251) as u8).collect();
        let mirrored = |flip_rows: bool, flip_cols: bool| -> Vec<u8> {
            let mut out = Vec::with_capacity(rgb.len());
            for y in 0..px {
                for x in 0..px {
                    let (sy, sx) = (
                        if flip_rows { px - 1 - y } else { y },
                        if flip_cols { px - 1 - x } else { x },
                    );
                    out.extend_from_slice(&rgb[(sy * px + sx) * 3..][..3]);
                }
            }
            out
        };
        let cpu = tch::Device::Cpu;
        let (own, mirrors) = model.encode_rgb_mirrors(&rgb, cpu).unwrap();
        let close = |a: &[f32], b: &[f32]| {
            a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-4)
        };
        assert!(close(&own, &model.encode_rgb(&rgb, cpu).unwrap()));
        assert_eq!(mirrors.len(), 3);
        for (view, (rows, cols)) in mirrors
            .iter()
            .zip([(false, true), (true, false), (true, true)])
        {
            assert!(close(
                view,
                &model.encode_rgb(&mirrored(rows, cols), cpu).unwrap()
            ));
        }
        // A noise image is not its own mirror image.
        assert!(!close(&own, &mirrors[0]));
    }

    #[test]
    fn a_zero_batch_size_is_named_before_anything_runs() {
        let (_dir, run) = fixture::run_dir();
        let err = embed(
            &run,
            EmbedParams {
                batch_size: 0,
                ..cpu()
            },
        )
        .unwrap_err();
        assert!(
            matches!(&err, StageError::Params { source, .. } if source.key == "embed.batch_size"),
            "{err}"
        );
    }

    #[test]
    fn a_damaged_model_is_a_bad_input_and_no_cuda_a_bad_config() {
        let (_dir, run, _rng) = trained();
        std::fs::write(run.path("model/config.json"), b"{\"arch\": 3}").unwrap();
        let err = embed(&run, cpu()).unwrap_err();
        assert!(
            matches!(fixture::stage_failure(&err), LearnError::BadRecord { .. }),
            "{err}"
        );
        assert_eq!(err.failure(), Failure::BadInput);
        assert_eq!(LearnError::NoCuda.failure(), Failure::BadConfig);
    }
}
