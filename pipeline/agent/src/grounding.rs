//! From a camera image to a distribution over symbolic states: the ingest stage's crop
//! and resize (read from its manifest, so execution sees images exactly as training
//! did), the trained encoder's μ, and the operators' PSG.

use std::path::PathBuf;

use ndarray::Array1;
use unbolt_dataset::{ImagePrep, prepare};
use unbolt_learn::{LoadedModel, MODEL_DIR, load_model};
use unbolt_params::GroundingViews;
use unbolt_run::RunDir;
use unbolt_sim::RgbImage;
use unbolt_symbols::{Familiarity, GroundedLatent, OPERATORS_DIR, OPERATORS_FILE, Operators};

use crate::AgentError;

/// What execution needs from perception: the operators, and an image grounded into a
/// distribution over their states.
pub trait Ground {
    /// The operators.
    fn operators(&self) -> &Operators;
    /// A camera image's μ and distribution.
    fn ground(&self, image: &RgbImage) -> Result<Grounding, AgentError>;
}

impl Ground for Grounder {
    fn operators(&self) -> &Operators {
        &self.operators
    }
    fn ground(&self, image: &RgbImage) -> Result<Grounding, AgentError> {
        Grounder::ground(self, image)
    }
}

/// The encoder, the operators learned with it, and the image preparation.
pub struct Grounder {
    model: LoadedModel,
    operators: Operators,
    prep: ImagePrep,
    device: tch::Device,
    views: GroundingViews,
}

/// A grounded image.
#[derive(Debug, Clone, PartialEq)]
pub struct Grounding {
    /// The encoder's μ.
    pub mu: Vec<f32>,
    /// The distribution over every state (PSG on the clusters).
    pub distribution: Array1<f64>,
    /// How familiar μ is next to the images the operators were learned from.
    pub familiarity: Familiarity,
    /// Each cluster's log score, whose softmax is the PSG: what grounding with a cluster
    /// left out starts from ([`Operators::ground_excluding`]).
    pub log_scores: Array1<f64>,
}

impl Grounding {
    /// A μ and what the operators made of it.
    pub fn new(mu: Vec<f32>, grounded: GroundedLatent) -> Self {
        Self {
            mu,
            distribution: grounded.distribution,
            familiarity: grounded.familiarity,
            log_scores: grounded.log_scores,
        }
    }
}

impl Grounder {
    /// Loads a run's operators and encoder and checks that they belong together.
    pub fn load(run: &RunDir, device: tch::Device) -> Result<Self, AgentError> {
        let operators = Operators::load(&run.path(OPERATORS_DIR).join(OPERATORS_FILE))?;
        Self::with_operators(run, operators, device)
    }

    /// Uses `operators` (e.g. learned for another k) with the run's encoder.
    pub fn with_operators(
        run: &RunDir,
        operators: Operators,
        device: tch::Device,
    ) -> Result<Self, AgentError> {
        let model_dir = run.path(MODEL_DIR);
        let model = load_model(&model_dir, device)?;
        operators.check_encoder(&model.hash, &model_dir)?;
        let recorded = model.data.as_ref().and_then(|d| d.image);
        let prep = image_prep(run, recorded)?;
        Ok(Self {
            model,
            operators,
            prep,
            device,
            views: GroundingViews::Image,
        })
    }

    /// Before grounding the dataset's own (already prepared) images: they must be
    /// prepared as the model's were.
    pub fn check_dataset(&self, run: &RunDir) -> Result<(), AgentError> {
        Ok(self.model.check_image_prep(run, &run.path(MODEL_DIR))?)
    }

    /// Grounds each image through `views` (`execute.views`) from now on.
    #[must_use]
    pub fn with_views(mut self, views: GroundingViews) -> Self {
        self.views = views;
        self
    }

    /// The operators.
    pub fn operators(&self) -> &Operators {
        &self.operators
    }

    /// Replaces the operators (same encoder), e.g. for another k.
    pub fn set_operators(&mut self, operators: Operators) -> Result<(), AgentError> {
        operators.check_encoder(&self.model.hash, &PathBuf::from(MODEL_DIR))?;
        self.operators = operators;
        Ok(())
    }

    /// The camera image prepared as ingest prepares images, its μ and its distribution.
    pub fn ground(&self, image: &RgbImage) -> Result<Grounding, AgentError> {
        self.ground_prepared(&prepared_rgb(image, self.prep)?)
    }

    /// A decoded image (any size), prepared as ingest prepares images, then grounded.
    pub fn ground_decoded(&self, img: image::RgbImage) -> Result<Grounding, AgentError> {
        let img = prepare(img, self.prep).map_err(AgentError::Image)?;
        self.ground_prepared(img.as_raw())
    }

    /// An image already prepared (e.g. from the dataset's images table), as RGB bytes.
    pub fn ground_prepared(&self, rgb: &[u8]) -> Result<Grounding, AgentError> {
        match self.views {
            GroundingViews::Image => {
                let mu = self.model.encode_rgb(rgb, self.device)?;
                let grounded = self.operators.ground_familiar(&mu)?;
                Ok(Grounding::new(mu, grounded))
            }
            GroundingViews::Mirrors => {
                let (mu, mirrors) = self.model.encode_rgb_mirrors(rgb, self.device)?;
                let grounded = self.operators.ground_views(&mu, &mirrors)?;
                Ok(Grounding::new(mu, grounded))
            }
        }
    }
}

/// A camera image's RGB bytes prepared as ingest prepared the dataset's images (`prep`:
/// crop, then resize). Where there is nothing to prepare (the CPU default) the bytes
/// are the image's own, with no copy on the loop's path.
pub(crate) fn prepared_rgb(
    image: &RgbImage,
    prep: ImagePrep,
) -> Result<std::borrow::Cow<'_, [u8]>, AgentError> {
    let unchanged = prep.crop_px.is_none()
        && prep
            .resize_px
            .is_none_or(|r| r == image.width && r == image.height);
    if unchanged {
        return Ok(std::borrow::Cow::Borrowed(&image.data));
    }
    let img = image::RgbImage::from_raw(image.width, image.height, image.data.clone()).ok_or_else(
        || AgentError::Image("the camera image's buffer does not match its size".into()),
    )?;
    Ok(std::borrow::Cow::Owned(
        prepare(img, prep).map_err(AgentError::Image)?.into_raw(),
    ))
}

/// The image preparation the model's images had: the model's own record of its data
/// (`data.image` in `model/config.json`), so that a dataset ingested again with another
/// crop after training does not change what grounding does; the ingest stage's record
/// for models trained before they recorded it.
fn image_prep(run: &RunDir, recorded: Option<ImagePrep>) -> Result<ImagePrep, AgentError> {
    if let Some(prep) = recorded {
        return Ok(prep);
    }
    unbolt_learn::dataset_image_prep(run)?.ok_or_else(|| AgentError::Run {
        path: run.manifest_path(unbolt_run::layout::stage::INGEST),
        problem: "is missing: the model does not record its image preparation, and the ingest stage's record is gone (run `unbolt ingest`)".into(),
    })
}

#[cfg(test)]
mod tests {
    use unbolt_run::Manifest;

    use super::*;

    /// The ingest stage's record as it stands after a dataset was ingested again with a
    /// 40 px crop.
    fn ingest_recorded_crop(run: &RunDir, crop_px: u32) {
        let manifest = Manifest {
            stage: "ingest".into(),
            stage_version: 1,
            unbolt_version: "test".into(),
            build: "test".into(),
            config: serde_json::json!({ "ingest": { "image": { "crop_px": crop_px } } }),
            inputs: Default::default(),
            outputs: Default::default(),
            started_unix_secs: 0,
            duration_secs: 0.0,
            summary: serde_json::Value::Null,
        };
        manifest.save(&run.manifest_path("ingest")).unwrap();
    }

    #[test]
    fn the_image_preparation_is_the_models_own_record() {
        let dir = tempfile::tempdir().unwrap();
        let run = RunDir::new(dir.path());
        let recorded = ImagePrep {
            crop_px: Some(48),
            resize_px: Some(32),
        };
        ingest_recorded_crop(&run, 40);
        let prep = image_prep(&run, Some(recorded)).unwrap();
        assert_eq!((prep.crop_px, prep.resize_px), (Some(48), Some(32)));

        // A model from before models recorded it: the ingest stage's record.
        assert_eq!(image_prep(&run, None).unwrap().crop_px, Some(40));
        std::fs::remove_file(run.manifest_path("ingest")).unwrap();
        let err = image_prep(&run, None).unwrap_err();
        assert!(err.to_string().contains("ingest"), "{err}");
    }
}
