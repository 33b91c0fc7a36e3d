//! A trained model loaded from its directory (weights and config), and single images
//! through it: μ for grounding, the reconstruction for inspection.

use std::path::Path;

use tch::{Tensor, nn};
use unbolt_run::hash_path;

use crate::LearnError;
use crate::model::Vae;
use crate::train::{CONFIG_FILE, DataRecord, WEIGHTS_FILE};
use unbolt_params::ArchParams;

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
    /// What it was trained on, as its config records it (none for models trained
    /// before models recorded it).
    pub data: Option<DataRecord>,
}

/// The architecture a model directory's config describes, and the data it records.
fn read_config(config_path: &Path) -> Result<(ArchParams, Option<DataRecord>), LearnError> {
    let bytes = std::fs::read(config_path).map_err(|source| LearnError::Unreadable {
        path: config_path.to_path_buf(),
        source,
    })?;
    let record = |what| {
        move |source| LearnError::BadRecord {
            path: config_path.to_path_buf(),
            what,
            source,
        }
    };
    let config: serde_json::Value = serde_json::from_slice(&bytes).map_err(record("not JSON"))?;
    let arch: ArchParams =
        serde_json::from_value(config["arch"].clone()).map_err(record("no usable `arch`"))?;
    arch.check().map_err(|source| LearnError::BadArch {
        path: config_path.to_path_buf(),
        source,
    })?;
    let data = match config.get("data") {
        None | Some(serde_json::Value::Null) => None,
        Some(data) => {
            Some(serde_json::from_value(data.clone()).map_err(record("no usable `data` record"))?)
        }
    };
    Ok((arch, data))
}

/// Loads `model_dir` (weights and config) onto `device`; a damaged or mismatched file
/// is a clear error.
pub fn load_model(model_dir: &Path, device: tch::Device) -> Result<LoadedModel, LearnError> {
    let (arch, data) = read_config(&model_dir.join(CONFIG_FILE))?;
    let weights = model_dir.join(WEIGHTS_FILE);
    let mut vs = nn::VarStore::new(device);
    let vae = Vae::new(&vs.root(), &arch)?;
    vs.load(&weights).map_err(|source| LearnError::BadWeights {
        path: weights.clone(),
        network: "the network its config describes",
        source,
    })?;
    let hash = hash_path(&weights)?;
    Ok(LoadedModel {
        vs,
        vae,
        arch,
        hash,
        data,
    })
}

impl LoadedModel {
    /// The model must have been trained on images prepared as the run directory's
    /// dataset is now (`ingest.image`: crop and resize): a dataset ingested again with
    /// another preparation gives latents the model never learned, and grounding (which
    /// prepares camera images as the model's data were) would no longer match them.
    /// Models that do not record their data, and datasets without an ingest record,
    /// are not compared.
    pub fn check_image_prep(
        &self,
        run: &unbolt_run::RunDir,
        model_dir: &Path,
    ) -> Result<(), LearnError> {
        let Some(trained) = self.data.as_ref().and_then(|d| d.image) else {
            return Ok(());
        };
        let Some(now) = crate::train::dataset_image_prep(run)? else {
            return Ok(());
        };
        if now == trained {
            return Ok(());
        }
        Err(LearnError::OtherImagePrep {
            model_dir: model_dir.to_path_buf(),
            trained: trained.to_string(),
            dataset: now.to_string(),
        })
    }

    /// One `px`×`px` RGB image (row-major bytes) as a 1×3×px×px tensor in [0, 1] on
    /// `device`; an image of another size is an error.
    fn input_tensor(&self, rgb: &[u8], device: tch::Device) -> Result<Tensor, LearnError> {
        let px = self.arch.input_px;
        if rgb.len() != (px * px * 3) as usize {
            return Err(LearnError::ImageSize { len: rgb.len(), px });
        }
        let mut x = Vec::with_capacity(rgb.len());
        for c in 0..3 {
            x.extend(rgb.chunks_exact(3).map(|p| f32::from(p[c]) / 255.0));
        }
        Ok(Tensor::from_slice(&x)
            .view([1, 3, px, px])
            .to_device(device))
    }

    /// The network's reconstruction of one `px`×`px` RGB image (from μ, evaluation
    /// mode), as RGB bytes of the same size.
    pub fn reconstruct_rgb(&self, rgb: &[u8], device: tch::Device) -> Result<Vec<u8>, LearnError> {
        let input = self.input_tensor(rgb, device)?;
        let out = tch::no_grad(|| self.vae.forward_t(&input, false)).recon;
        // CHW floats in [0, 1] → HWC bytes.
        let chw = Vec::<f32>::try_from(out.to_device(tch::Device::Cpu).view([-1]))
            .map_err(LearnError::torch("copying the reconstruction to the host"))?;
        let px = self.arch.input_px;
        let n = (px * px) as usize;
        Ok((0..n)
            .flat_map(|i| (0..3).map(move |c| (i, c)))
            .map(|(i, c)| (chw[c * n + i].clamp(0.0, 1.0) * 255.0).round() as u8)
            .collect())
    }

    /// μ of one `px`×`px` RGB image (row-major bytes), with the same scaling to [0, 1]
    /// as training and embedding, through the encoder in evaluation mode.
    pub fn encode_rgb(&self, rgb: &[u8], device: tch::Device) -> Result<Vec<f32>, LearnError> {
        let input = self.input_tensor(rgb, device)?;
        let (mu, _) = tch::no_grad(|| self.vae.encode(&input, false));
        Vec::<f32>::try_from(mu.to_device(tch::Device::Cpu).view([-1]))
            .map_err(LearnError::torch("copying μ to the host"))
    }

    /// μ of one image and those of its three mirror images: left–right (columns
    /// reversed), top–bottom (rows reversed) and both, in that order. The four are
    /// encoded as one batch in evaluation mode, so each μ is the one [`Self::encode_rgb`]
    /// gives that view up to float rounding (a batch of four takes other kernels than one
    /// image: about 1e-7 apart).
    pub fn encode_rgb_mirrors(
        &self,
        rgb: &[u8],
        device: tch::Device,
    ) -> Result<(Vec<f32>, Vec<Vec<f32>>), LearnError> {
        let x = self.input_tensor(rgb, device)?;
        let batch = Tensor::cat(&[&x, &x.flip([3]), &x.flip([2]), &x.flip([2, 3])], 0);
        let (mu, _) = tch::no_grad(|| self.vae.encode(&batch, false));
        let mu = mu.to_device(tch::Device::Cpu).to_kind(tch::Kind::Float);
        let dim = self.arch.latent_dim as usize;
        let flat = Vec::<f32>::try_from(mu.view([-1]))
            .map_err(LearnError::torch("copying μ to the host"))?;
        let mut views = flat.chunks_exact(dim).map(<[f32]>::to_vec);
        let image = views.next().unwrap_or_default();
        Ok((image, views.collect()))
    }
}
