//! The data of one training run: the split by episode into training and validation
//! pairs, and the fixed sample of validation pairs every epoch is measured on.

use std::path::PathBuf;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tch::{Device, Tensor};
use unbolt_run::layout;
use unbolt_schemas::{ClassRelationRow, ClassRow};

use crate::LearnError;
use crate::data::{ImageSet, PairSampler, is_validation};
use crate::train::TrainParams;

/// Pairs per relation in the fixed validation sample.
const VAL_PAIRS_PER_RELATION: usize = 64;

/// The training and validation samplers, and how many images each split has.
pub(crate) struct Split {
    /// Draws training pairs.
    pub(crate) train: PairSampler,
    /// Draws validation pairs (training pairs when the validation split has none).
    pub(crate) val: PairSampler,
    /// Whether `val` draws training pairs.
    pub(crate) val_is_train: bool,
    /// Images outside the validation split.
    pub(crate) train_images: usize,
    /// Images in the validation split.
    pub(crate) val_images: usize,
}

/// The error for a split without pairs.
fn no_pairs(problem: &str) -> LearnError {
    LearnError::Data {
        path: PathBuf::from(layout::RELATIONS.path),
        problem: problem.into(),
    }
}

impl Split {
    /// Splits the images by episode (`train.validation_fraction`, `train.seed`).
    pub(crate) fn new(
        images: &ImageSet,
        classes: &[ClassRow],
        relations: &[ClassRelationRow],
        p: &TrainParams,
    ) -> Result<Self, LearnError> {
        let val = |e: &str| is_validation(e, p.seed, p.validation_fraction);
        let sampler = |keep: &dyn Fn(&str) -> bool| {
            PairSampler::new(images, classes, relations, keep, p.relation_mix)
        };
        let val_images = (0..images.len())
            .filter(|&i| val(images.episode(i)))
            .count();
        let train = sampler(&|e| !val(e)).ok_or_else(|| {
            no_pairs(&format!(
                "the training split has no image pairs: {} of the {} images are outside the validation split (train.validation_fraction = {}), and no two of them form a pair of the relation tables; record more demonstrations (a few per sequence type at least) or lower train.validation_fraction",
                images.len() - val_images,
                images.len(),
                p.validation_fraction
            ))
        })?;
        let (val_sampler, val_is_train) = match sampler(&val) {
            Some(s) => (s, false),
            None => (
                sampler(&|e| !val(e)).ok_or_else(|| no_pairs("no image pairs"))?,
                true,
            ),
        };
        Ok(Self {
            train,
            val: val_sampler,
            val_is_train,
            train_images: images.len() - val_images,
            val_images,
        })
    }
}

/// A fixed sample of validation pairs: per relation, the first pairs the sampler draws.
pub(crate) struct ValPairs {
    /// First images, N×3×H×W.
    pub(crate) x1: Tensor,
    /// Second images.
    pub(crate) x2: Tensor,
    /// Relation codes.
    pub(crate) relation: Tensor,
}

impl ValPairs {
    /// The same pairs with their images laid out as `format` (resolved), once for the
    /// whole training rather than at every validation.
    pub(crate) fn laid_out(self, format: unbolt_params::MemoryFormat) -> Self {
        use crate::memory_format::laid_out;
        Self {
            x1: laid_out(&self.x1, format),
            x2: laid_out(&self.x2, format),
            relation: self.relation,
        }
    }

    /// Draws the sample from `sampler` with a stream of its own (`seed ^ 0x7a1d`): from
    /// every image when all are held, else from the first window (of row groups
    /// shuffled by that seed) that holds pairs of the split.
    pub(crate) fn new(
        images: &ImageSet,
        sampler: &PairSampler,
        seed: u64,
        device: Device,
    ) -> Result<Self, LearnError> {
        let seed = seed ^ 0x7a1d;
        let (window, restricted);
        let (pixels, sampler) = match images.resident() {
            Some(p) => (p, sampler),
            None => {
                let mut found = None;
                for groups in images.windows(Some(seed)) {
                    let pixels = images.window(&groups)?;
                    if let Some(s) = sampler.restricted(|i| pixels.holds(i)) {
                        found = Some((pixels, s));
                        break;
                    }
                }
                let Some((p, s)) = found else {
                    return Err(no_pairs(
                        "no window of the loader holds a validation pair (raise train.loader_buffer_mib)",
                    ));
                };
                (window, restricted) = (p, s);
                (&window, &restricted)
            }
        };
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let (mut x1, mut x2, mut rel) = (Vec::new(), Vec::new(), Vec::new());
        let mut counts = [0usize; 3];
        for _ in 0..VAL_PAIRS_PER_RELATION * 60 {
            let (i, j, r) = sampler.sample(&mut rng);
            if counts[r as usize] < VAL_PAIRS_PER_RELATION {
                counts[r as usize] += 1;
                pixels.push_chw(i, &mut x1, None);
                pixels.push_chw(j, &mut x2, None);
                rel.push(r);
            }
            if counts.iter().all(|c| *c == VAL_PAIRS_PER_RELATION) {
                break;
            }
        }
        let px = images.px() as i64;
        let n = rel.len() as i64;
        let batch = |x: &[f32]| Tensor::from_slice(x).view([n, 3, px, px]).to_device(device);
        Ok(Self {
            x1: batch(&x1),
            x2: batch(&x2),
            relation: Tensor::from_slice(&rel).to_device(device),
        })
    }
}
