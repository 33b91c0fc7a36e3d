//! The `embed` stage: every image through the trained encoder into the `latents` table
//! (`image_id`, `mu`, `logvar`, the model's hash), in batches, on the CPU or a GPU.

use std::path::PathBuf;

use indicatif::ProgressBar;
use serde::{Deserialize, Serialize};
use tch::{Tensor, nn};
use unbolt_run::{Input, Outcome, RunDir, RunError, StageSpec, hash_path, run_stage};
use unbolt_schemas::{LatentRow, write_table};

use crate::LearnError;
use crate::arch::ArchParams;
use crate::data::ImageSet;
use crate::device::{DeviceChoice, select_device};
use crate::model::Vae;
use crate::train::{CONFIG_FILE, MODEL_DIR, WEIGHTS_FILE};

/// The stage's name.
pub const EMBED_STAGE: &str = "embed";
/// The latents table, relative to the run directory.
pub const LATENTS_FILE: &str = "latents.parquet";

/// The `[embed]` config table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EmbedParams {
    /// Images per forward pass. Default 256.
    pub batch_size: usize,
    /// auto, cpu or cuda. Default auto.
    pub device: DeviceChoice,
}

impl Default for EmbedParams {
    fn default() -> Self {
        Self {
            batch_size: 256,
            device: DeviceChoice::Auto,
        }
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

/// A trained model loaded from a model directory.
pub struct LoadedModel {
    /// Keeps the weights alive.
    pub vs: nn::VarStore,
    /// The network.
    pub vae: Vae,
    /// Its architecture.
    pub arch: ArchParams,
    /// BLAKE3 of the weights file.
    pub hash: String,
}

/// Loads `model_dir` (weights and config) onto `device`; a damaged or mismatched file
/// is a clear error.
pub fn load_model(
    model_dir: &std::path::Path,
    device: tch::Device,
) -> Result<LoadedModel, LearnError> {
    let config_path = model_dir.join(CONFIG_FILE);
    let bad = |path: &std::path::Path, problem: String| LearnError::Checkpoint {
        path: path.to_path_buf(),
        problem,
    };
    let bytes = std::fs::read(&config_path).map_err(|e| bad(&config_path, e.to_string()))?;
    let config: serde_json::Value =
        serde_json::from_slice(&bytes).map_err(|e| bad(&config_path, format!("not JSON: {e}")))?;
    let arch: ArchParams = serde_json::from_value(config["arch"].clone())
        .map_err(|e| bad(&config_path, format!("no usable `arch`: {e}")))?;
    let weights = model_dir.join(WEIGHTS_FILE);
    let mut vs = nn::VarStore::new(device);
    let vae = Vae::new(&vs.root(), &arch)?;
    vs.load(&weights).map_err(|e| {
        bad(
            &weights,
            format!("does not load into the network its config describes: {e}"),
        )
    })?;
    let hash = hash_path(&weights).map_err(|e| bad(&weights, e.to_string()))?;
    Ok(LoadedModel {
        vs,
        vae,
        arch,
        hash,
    })
}

impl LoadedModel {
    /// One `px`×`px` RGB image (row-major bytes, already checked for size) as a 1×3×px×px
    /// tensor in [0, 1] on `device`.
    fn input_tensor(&self, rgb: &[u8], device: tch::Device) -> Tensor {
        let px = self.arch.input_px;
        let mut x = Vec::with_capacity(rgb.len());
        for c in 0..3 {
            x.extend(rgb.chunks_exact(3).map(|p| f32::from(p[c]) / 255.0));
        }
        Tensor::from_slice(&x)
            .view([1, 3, px, px])
            .to_device(device)
    }

    /// The network's reconstruction of one `px`×`px` RGB image (from μ, evaluation
    /// mode), as RGB bytes of the same size.
    pub fn reconstruct_rgb(&self, rgb: &[u8], device: tch::Device) -> Result<Vec<u8>, LearnError> {
        let px = self.arch.input_px;
        if rgb.len() != (px * px * 3) as usize {
            return Err(LearnError::Data {
                path: std::path::PathBuf::from("<image>"),
                problem: format!("{} bytes is not a {px}×{px} RGB image", rgb.len()),
            });
        }
        let input = self.input_tensor(rgb, device);
        let out = tch::no_grad(|| self.vae.forward_t(&input, false)).recon;
        // CHW floats in [0, 1] → HWC bytes.
        let chw =
            Vec::<f32>::try_from(out.to_device(tch::Device::Cpu).view([-1])).map_err(|e| {
                LearnError::Data {
                    path: std::path::PathBuf::from("<image>"),
                    problem: e.to_string(),
                }
            })?;
        let n = (px * px) as usize;
        Ok((0..n)
            .flat_map(|i| (0..3).map(move |c| (i, c)))
            .map(|(i, c)| (chw[c * n + i].clamp(0.0, 1.0) * 255.0).round() as u8)
            .collect())
    }

    /// μ of one `px`×`px` RGB image (row-major bytes), with the same scaling to [0, 1]
    /// as training and embedding, through the encoder in evaluation mode.
    pub fn encode_rgb(&self, rgb: &[u8], device: tch::Device) -> Result<Vec<f32>, LearnError> {
        let px = self.arch.input_px;
        let n = (px * px) as usize;
        if rgb.len() != n * 3 {
            return Err(LearnError::Data {
                path: std::path::PathBuf::from("<camera image>"),
                problem: format!(
                    "{} bytes is not a {px}×{px} RGB image, the size the encoder expects",
                    rgb.len()
                ),
            });
        }
        let input = self.input_tensor(rgb, device);
        let (mu, _) = tch::no_grad(|| self.vae.encode(&input, false));
        Vec::<f32>::try_from(mu.to_device(tch::Device::Cpu).view([-1])).map_err(|e| {
            LearnError::Data {
                path: std::path::PathBuf::from("<camera image>"),
                problem: e.to_string(),
            }
        })
    }
}

/// Runs the stage.
pub fn run_embed(
    run: &RunDir,
    params: &EmbedParams,
    force: bool,
    unbolt_version: &str,
    progress: &ProgressBar,
) -> Result<(Outcome, EmbedSummary), RunError> {
    let spec = StageSpec {
        name: EMBED_STAGE.into(),
        version: 1,
        unbolt_version: unbolt_version.into(),
        inputs: vec![
            Input::from_stage(MODEL_DIR, "train"),
            Input::from_stage("dataset/images", "ingest"),
        ],
        outputs: vec![PathBuf::from(LATENTS_FILE)],
        config: serde_json::json!({ "embed": params }),
        force,
    };
    let mut summary = EmbedSummary::default();
    let outcome = run_stage(run, &spec, |ctx| -> Result<(), LearnError> {
        if params.batch_size == 0 {
            return Err(LearnError::Arch {
                name: "embed.batch_size",
                reason: "must be at least 1".into(),
            });
        }
        let device = select_device(params.device)?;
        let model = load_model(&ctx.input(MODEL_DIR), device)?;
        let images = ImageSet::load(&ctx.input("dataset/images"), model.arch.input_px)?;
        let px = model.arch.input_px;
        progress.set_length(images.len() as u64);
        let mut rows = Vec::with_capacity(images.len());
        for start in (0..images.len()).step_by(params.batch_size) {
            let end = (start + params.batch_size).min(images.len());
            let mut x = Vec::new();
            for i in start..end {
                images.push_chw(i, &mut x, None);
            }
            let n = (end - start) as i64;
            let input = Tensor::from_slice(&x)
                .view([n, 3, px, px])
                .to_device(device);
            let (mu, logvar) = tch::no_grad(|| model.vae.encode(&input, false));
            let to_rows = |t: Tensor| -> Result<Vec<Vec<f32>>, LearnError> {
                Vec::<Vec<f32>>::try_from(t.to_device(tch::Device::Cpu).contiguous()).map_err(|e| {
                    LearnError::Checkpoint {
                        path: ctx.input(MODEL_DIR),
                        problem: e.to_string(),
                    }
                })
            };
            for (k, (m, l)) in to_rows(mu)?.into_iter().zip(to_rows(logvar)?).enumerate() {
                rows.push(LatentRow {
                    image_id: images.ids()[start + k],
                    mu: m,
                    logvar: l,
                    model_hash: model.hash.clone(),
                });
            }
            progress.inc(n as u64);
        }
        let path = ctx.output(LATENTS_FILE).map_err(|e| LearnError::Data {
            path: run.path(LATENTS_FILE),
            problem: e.to_string(),
        })?;
        let batch = LatentRow::to_batch(&rows, model.arch.latent_dim as i32).map_err(|e| {
            LearnError::Data {
                path: path.clone(),
                problem: e.to_string(),
            }
        })?;
        write_table(&path, &batch)?;
        summary = EmbedSummary {
            images: rows.len(),
            latent_dim: model.arch.latent_dim,
            model_hash: model.hash.clone(),
            device: format!("{device:?}"),
        };
        ctx.set_summary(serde_json::to_value(&summary).unwrap_or_default());
        Ok(())
    })?;
    progress.finish_and_clear();
    let summary = outcome.summary_or(summary);
    Ok((outcome, summary))
}
