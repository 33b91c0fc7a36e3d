//! The `imitate` stage: the behaviour-cloning baseline, trained on the same
//! demonstrations as the symbolic pipeline. Every camera image of a demonstration,
//! with the primitive that led to it, is an example labelled with the expert's next
//! primitive; the network (`net`: the VAE's encoder family and a small head) learns
//! them by cross-entropy with Adam, colour jitter and an episode-wise validation split.
//! Where a demonstration observes no image (s0 before Approach, a symbol reading) the
//! policy does what the demonstrations do most often after that symbol (`examples`).
//! It writes `imitation/`: the weights, and a config with what they were trained on.

mod examples;
mod net;

use std::path::Path;
use std::time::Instant;

use indicatif::ProgressBar;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tch::nn::OptimizerConfig;
use tch::{Kind, Tensor, nn};
use unbolt_params::{ArchParams, ImitateParams};
use unbolt_run::{Input, ParamError, Params, Stage, StageContext, layout};
use unbolt_schemas::{ImagePrep, Primitive, StepRow, Symbol};

use crate::LearnError;
use crate::data::{ImageSet, Pixels, is_validation};
use crate::device::select_device;

pub use examples::{Example, SymbolRules, examples};
pub use net::{CLASSES, ImitationNet, class_of, one_hot};

/// The weights, in `imitation/`.
pub const POLICY_WEIGHTS: &str = "policy.safetensors";
/// The config, in `imitation/`.
pub const POLICY_CONFIG: &str = "config.json";
/// Memory for the demonstrations' images (they must all be held: MiB).
const IMAGE_BUFFER_MIB: usize = 4096;

/// What the stage records as its config: `{"imitate": {…}}`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ImitateStageParams {
    /// The `[imitate]` table.
    pub imitate: ImitateParams,
}

impl Params for ImitateStageParams {
    fn check(&self) -> Result<(), ParamError> {
        self.imitate.check()
    }
}

/// One epoch of the log.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ImitateEpoch {
    /// 1, 2, ….
    pub epoch: u32,
    /// Mean cross-entropy over the training batches.
    pub train_loss: f64,
    /// Share of training examples whose next primitive the batch predicted.
    pub train_accuracy: f64,
    /// The same on the validation examples (NaN without any).
    pub val_loss: f64,
    /// Share of validation examples predicted.
    pub val_accuracy: f64,
}

/// What the stage reports, as its manifest records it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ImitateSummary {
    /// Training examples (images with a next primitive).
    pub train_examples: usize,
    /// Validation examples.
    pub val_examples: usize,
    /// The next primitives of the training examples, by name.
    pub labels: std::collections::BTreeMap<String, usize>,
    /// One row per epoch.
    pub log: Vec<ImitateEpoch>,
    /// Wall time of training (s).
    pub train_secs: f64,
}

/// The policy's record in `imitation/config.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PolicyRecord {
    /// The `[imitate]` table it was trained with.
    pub imitate: ImitateParams,
    /// The encoder's architecture.
    pub arch: ArchParams,
    /// What the demonstrations do after an observation that is no image.
    pub symbols: SymbolRules,
    /// The image preparation of the dataset (`ingest.image`), which camera images get.
    pub image: Option<ImagePrep>,
}

/// The imitate stage, advancing `progress` once per batch.
pub struct ImitateStage<'a> {
    params: ImitateStageParams,
    progress: &'a ProgressBar,
}

impl<'a> ImitateStage<'a> {
    /// The stage with `params`.
    pub fn new(params: ImitateParams, progress: &'a ProgressBar) -> Self {
        Self {
            params: ImitateStageParams { imitate: params },
            progress,
        }
    }
}

impl Stage for ImitateStage<'_> {
    type Params = ImitateStageParams;
    type Summary = ImitateSummary;
    type Error = LearnError;
    const NAME: &'static str = layout::stage::IMITATE;
    const VERSION: u32 = 1;

    fn params(&self) -> &ImitateStageParams {
        &self.params
    }

    fn inputs(&self) -> Vec<Input> {
        vec![layout::IMAGES.into(), layout::STEPS.into()]
    }

    fn outputs(&self) -> Vec<layout::Artifact> {
        vec![layout::IMITATION]
    }

    fn run(&self, ctx: &mut StageContext) -> Result<ImitateSummary, LearnError> {
        let p = &self.params.imitate;
        let device = select_device(p.device)?;
        let arch = p.arch();
        let images = ImageSet::load(
            &ctx.input(layout::IMAGES.path),
            arch.input_px,
            IMAGE_BUFFER_MIB << 20,
        )?;
        let pixels = images.resident().ok_or_else(|| LearnError::Data {
            path: ctx.input(layout::IMAGES.path),
            problem: format!(
                "the behaviour-cloning policy holds every image, and {} do not fit {IMAGE_BUFFER_MIB} MiB",
                images.len()
            ),
        })?;
        let steps: Vec<StepRow> = ctx.read_rows(layout::STEPS)?;
        let (all, symbols) = examples(&steps);
        let (train, val) = split(&all, &images, p, &ctx.input(layout::STEPS.path))?;
        let started = Instant::now();
        let (vs, log) = train_policy(p, &arch, device, pixels, (&train, &val), self.progress)?;
        let dir = ctx.output(layout::IMITATION.path)?;
        std::fs::create_dir_all(&dir).map_err(LearnError::io("creating", &dir))?;
        let weights = dir.join(POLICY_WEIGHTS);
        vs.save(&weights)
            .map_err(|source| LearnError::SaveWeights {
                path: weights.clone(),
                source,
            })?;
        let record = PolicyRecord {
            imitate: p.clone(),
            arch,
            symbols,
            image: crate::train::dataset_image_prep(&unbolt_run::RunDir::new(ctx.input("")))?,
        };
        unbolt_run::write_json(&dir.join(POLICY_CONFIG), &record)?;
        let mut labels = std::collections::BTreeMap::new();
        for (_, e) in &train {
            *labels.entry(e.next.name().to_owned()).or_insert(0) += 1;
        }
        Ok(ImitateSummary {
            train_examples: train.len(),
            val_examples: val.len(),
            labels,
            log,
            train_secs: started.elapsed().as_secs_f64(),
        })
    }
}

/// An example with its image's position in the image set.
type Placed = (usize, Example);

/// The examples split by episode (`imitate.validation_fraction`), each with its
/// image's position; an image the images table lacks is an error naming the steps.
fn split(
    all: &[(String, Example)],
    images: &ImageSet,
    p: &ImitateParams,
    steps_path: &Path,
) -> Result<(Vec<Placed>, Vec<Placed>), LearnError> {
    let (mut train, mut val) = (Vec::new(), Vec::new());
    for (episode, e) in all {
        let at = images
            .position(e.image_id)
            .ok_or_else(|| LearnError::Data {
                path: steps_path.to_path_buf(),
                problem: format!(
                    "episode {episode}: image {} is not in the images table",
                    e.image_id
                ),
            })?;
        if is_validation(episode, p.seed, p.validation_fraction) {
            val.push((at, *e));
        } else {
            train.push((at, *e));
        }
    }
    if train.is_empty() {
        return Err(LearnError::Data {
            path: steps_path.to_path_buf(),
            problem: "no demonstration image is followed by a primitive: nothing to imitate".into(),
        });
    }
    Ok((train, val))
}

/// A batch's tensors: images, the primitive just run, the next primitive.
fn batch(
    pixels: &Pixels,
    examples: &[Placed],
    px: i64,
    device: tch::Device,
    jitter: Option<(&unbolt_params::JitterParams, &mut ChaCha8Rng)>,
) -> (Tensor, Tensor, Tensor) {
    let mut x = Vec::with_capacity(examples.len() * (px * px * 3) as usize);
    let mut jitter = jitter;
    for (at, _) in examples {
        let j = jitter.as_mut().map(|(p, rng)| (*p, &mut **rng));
        pixels.push_chw(*at, &mut x, j);
    }
    let n = examples.len() as i64;
    let x = Tensor::from_slice(&x)
        .view([n, 3, px, px])
        .to_device(device);
    let previous: Vec<Option<Primitive>> = examples.iter().map(|(_, e)| e.previous).collect();
    let labels: Vec<i64> = examples.iter().map(|(_, e)| class_of(e.next)).collect();
    (
        x,
        one_hot(&previous, device),
        Tensor::from_slice(&labels).to_device(device),
    )
}

/// How many rows of `logits` score their label `y` highest.
fn hits_of(logits: &Tensor, y: &Tensor) -> f64 {
    logits
        .argmax(1, false)
        .eq_tensor(y)
        .to_kind(Kind::Float)
        .sum(Kind::Float)
        .double_value(&[])
}

/// Mean loss and accuracy of `net` on `examples` (evaluation mode, no jitter).
fn measure(
    net: &ImitationNet,
    pixels: &Pixels,
    examples: &[Placed],
    px: i64,
    device: tch::Device,
) -> (f64, f64) {
    if examples.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let (mut loss, mut hits) = (0.0, 0.0);
    for chunk in examples.chunks(256) {
        let (x, prev, y) = batch(pixels, chunk, px, device, None);
        let logits = tch::no_grad(|| net.forward_t(&x, &prev, false));
        loss += logits.cross_entropy_for_logits(&y).double_value(&[]) * chunk.len() as f64;
        hits += hits_of(&logits, &y);
    }
    let n = examples.len() as f64;
    (loss / n, hits / n)
}

/// Trains the network (seeded by `imitate.seed`): `epochs` passes over the shuffled
/// training examples; returns the weights and the log.
fn train_policy(
    p: &ImitateParams,
    arch: &ArchParams,
    device: tch::Device,
    pixels: &Pixels,
    (train, val): (&[Placed], &[Placed]),
    progress: &ProgressBar,
) -> Result<(nn::VarStore, Vec<ImitateEpoch>), LearnError> {
    tch::manual_seed(p.seed as i64);
    let vs = nn::VarStore::new(device);
    let net = ImitationNet::new(&vs.root(), arch, p.hidden as i64, p.previous_primitive)?;
    let mut opt = nn::Adam::default()
        .build(&vs, p.learning_rate)
        .map_err(LearnError::torch("building the optimiser"))?;
    let px = arch.input_px;
    let batches = train.len().div_ceil(p.batch_size);
    progress.set_length(u64::from(p.epochs) * batches as u64);
    let mut log = Vec::new();
    let mut order: Vec<Placed> = train.to_vec();
    for epoch in 1..=p.epochs {
        let mut rng = ChaCha8Rng::seed_from_u64(p.seed ^ (u64::from(epoch) << 32));
        order.shuffle(&mut rng);
        let (mut loss, mut hits) = (0.0, 0.0);
        for chunk in order.chunks(p.batch_size) {
            // A last batch of one cannot pass batch norm in training mode.
            if chunk.len() < 2 {
                continue;
            }
            let (x, prev, y) = batch(pixels, chunk, px, device, Some((&p.jitter, &mut rng)));
            let logits = net.forward_t(&x, &prev, true);
            let l = logits.cross_entropy_for_logits(&y);
            opt.backward_step(&l);
            loss += l.double_value(&[]) * chunk.len() as f64;
            hits += hits_of(&logits, &y);
            progress.inc(1);
        }
        let n = order.len() as f64;
        let (val_loss, val_accuracy) = measure(&net, pixels, val, px, device);
        let row = ImitateEpoch {
            epoch,
            train_loss: loss / n,
            train_accuracy: hits / n,
            val_loss,
            val_accuracy,
        };
        tracing::info!(
            "imitate: epoch {epoch}/{}: loss {:.3}, accuracy {:.3}; validation {:.3}, {:.3}",
            p.epochs,
            row.train_loss,
            row.train_accuracy,
            row.val_loss,
            row.val_accuracy
        );
        log.push(row);
    }
    Ok((vs, log))
}

/// A trained policy loaded from `imitation/`.
pub struct LoadedPolicy {
    _vs: nn::VarStore,
    net: ImitationNet,
    /// Its record.
    pub record: PolicyRecord,
    device: tch::Device,
}

impl LoadedPolicy {
    /// Loads `dir` (weights and config) onto `device`.
    pub fn load(dir: &Path, device: tch::Device) -> Result<Self, LearnError> {
        let config = dir.join(POLICY_CONFIG);
        let record: PolicyRecord = unbolt_run::read_json(&config)?;
        record.arch.check().map_err(|source| LearnError::BadArch {
            path: config.clone(),
            source,
        })?;
        let mut vs = nn::VarStore::new(device);
        let net = ImitationNet::new(
            &vs.root(),
            &record.arch,
            record.imitate.hidden as i64,
            record.imitate.previous_primitive,
        )?;
        let weights = dir.join(POLICY_WEIGHTS);
        vs.load(&weights).map_err(|source| LearnError::BadWeights {
            path: weights.clone(),
            network: "the policy its config describes",
            source,
        })?;
        Ok(Self {
            _vs: vs,
            net,
            record,
            device,
        })
    }

    /// The next primitive after `previous` for one prepared `px`×`px` RGB image
    /// (row-major bytes), the network's most probable.
    pub fn choose(&self, rgb: &[u8], previous: Primitive) -> Result<Primitive, LearnError> {
        let px = self.record.arch.input_px;
        if rgb.len() != (px * px * 3) as usize {
            return Err(LearnError::ImageSize { len: rgb.len(), px });
        }
        let mut x = Vec::with_capacity(rgb.len());
        for c in 0..3 {
            x.extend(rgb.chunks_exact(3).map(|p| f32::from(p[c]) / 255.0));
        }
        let x = Tensor::from_slice(&x)
            .view([1, 3, px, px])
            .to_device(self.device);
        let prev = one_hot(&[Some(previous)], self.device);
        let logits = tch::no_grad(|| self.net.forward_t(&x, &prev, false));
        let class = logits.argmax(1, false).int64_value(&[0]);
        Ok(CLASSES[class.clamp(0, CLASSES.len() as i64 - 1) as usize])
    }

    /// What the demonstrations do after reading `symbol` (None: they never went on).
    pub fn after_symbol(&self, symbol: Symbol) -> Option<Primitive> {
        self.record.symbols.after_symbol.get(&symbol).copied()
    }
}
