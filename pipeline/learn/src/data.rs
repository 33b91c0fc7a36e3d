//! Training data: the images decoded once into memory, a split by episode, pairs drawn
//! from the relation tables stratified by relation, colour jitter, and a loader thread
//! that builds batches ahead of the training loop.

use std::collections::HashMap;
use std::path::Path;
use std::sync::Arc;
use std::sync::mpsc::{Receiver, sync_channel};

use rand::distributions::{Distribution, WeightedIndex};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use unbolt_schemas::{
    ClassRelationRow, ClassRow, ImageRow, Relation, Table, TableIoError, for_each_batch,
};

use crate::LearnError;
use crate::loss::relation_code;
pub use unbolt_params::JitterParams;

/// Every image of the dataset, as rgb8 bytes, with its episode.
pub struct ImageSet {
    px: usize,
    ids: Vec<u64>,
    episodes: Vec<String>,
    index: HashMap<u64, usize>,
    pixels: Vec<u8>,
}

impl ImageSet {
    /// Reads `dataset/images`; every image must be `px`×`px`.
    pub fn load(images: &Path, px: i64) -> Result<Self, LearnError> {
        let mut set = Self {
            px: px as usize,
            ids: Vec::new(),
            episodes: Vec::new(),
            index: HashMap::new(),
            pixels: Vec::new(),
        };
        for_each_batch(images, |b| -> Result<(), LearnError> {
            let rows = ImageRow::from_batch(&b).map_err(|source| TableIoError::Table {
                path: images.to_path_buf(),
                source,
            })?;
            for row in rows {
                if i64::from(row.width) != px
                    || i64::from(row.height) != px
                    || row.encoding != "rgb8"
                {
                    return Err(LearnError::Data {
                        path: images.to_path_buf(),
                        problem: format!(
                            "image {} is {}×{} {}, the network expects {px}×{px} rgb8 (set train.arch.input_px or `unbolt ingest --resize-px {px}`)",
                            row.image_id, row.width, row.height, row.encoding
                        ),
                    });
                }
                set.index.insert(row.image_id, set.ids.len());
                set.ids.push(row.image_id);
                set.episodes.push(row.episode_id);
                set.pixels.extend_from_slice(&row.data);
            }
            Ok(())
        })?;
        if set.ids.is_empty() {
            return Err(LearnError::Data {
                path: images.to_path_buf(),
                problem: "the dataset has no images".into(),
            });
        }
        Ok(set)
    }

    /// Number of images.
    pub fn len(&self) -> usize {
        self.ids.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.ids.is_empty()
    }

    /// The image ids, in load order.
    pub fn ids(&self) -> &[u64] {
        &self.ids
    }

    /// The position of an image id.
    pub fn position(&self, image_id: u64) -> Option<usize> {
        self.index.get(&image_id).copied()
    }

    /// The episode of the image at `i`.
    pub fn episode(&self, i: usize) -> &str {
        &self.episodes[i]
    }

    /// Side of the square images.
    pub fn px(&self) -> usize {
        self.px
    }

    /// The image at `i` as floats in [0, 1], CHW order, appended to `out`; jittered when
    /// a jitter and its random stream are given.
    pub fn push_chw(
        &self,
        i: usize,
        out: &mut Vec<f32>,
        jitter: Option<(&JitterParams, &mut ChaCha8Rng)>,
    ) {
        let n = self.px * self.px;
        let src = &self.pixels[i * n * 3..(i + 1) * n * 3];
        let (gain, contrast) = match jitter {
            Some((j, rng)) => (
                rng.gen_range(1.0 - j.brightness..=1.0 + j.brightness),
                rng.gen_range(1.0 - j.contrast..=1.0 + j.contrast),
            ),
            None => (1.0, 1.0),
        };
        let mean = if contrast != 1.0 {
            // Mean grey (ITU-R 601 luma) after the brightness change, as torchvision does.
            src.chunks_exact(3)
                .map(|p| {
                    0.299 * f64::from(p[0]) + 0.587 * f64::from(p[1]) + 0.114 * f64::from(p[2])
                })
                .sum::<f64>()
                / n as f64
                / 255.0
                * gain
        } else {
            0.0
        };
        for c in 0..3 {
            out.extend(src.chunks_exact(3).map(|p| {
                let v = f64::from(p[c]) / 255.0 * gain;
                ((v - mean) * contrast + mean).clamp(0.0, 1.0) as f32
            }));
        }
    }
}

/// Whether an episode belongs to the validation split: a hash of (seed, episode id), so
/// the split is stable and never cuts an episode.
pub fn is_validation(episode_id: &str, seed: u64, fraction: f64) -> bool {
    let mut h = blake3::Hasher::new();
    h.update(&seed.to_le_bytes());
    h.update(episode_id.as_bytes());
    let bytes = h.finalize();
    let v = u64::from_le_bytes(bytes.as_bytes()[..8].try_into().unwrap_or([0; 8]));
    (v as f64 / u64::MAX as f64) < fraction
}

/// The class pairs of one relation, and how to pick among them.
type Stratum = (Relation, Vec<(u32, u32)>, WeightedIndex<f64>);

/// Draws image pairs of one split: a relation by the configured mix (among those the
/// split has pairs of), a class pair weighted by the image pairs it stands for, then an
/// image of each class.
pub struct PairSampler {
    members: Vec<Vec<usize>>,
    strata: Vec<Stratum>,
    mix: WeightedIndex<f64>,
}

impl PairSampler {
    /// The sampler of the images for which `keep(episode)` holds.
    pub fn new(
        images: &ImageSet,
        classes: &[ClassRow],
        relations: &[ClassRelationRow],
        keep: impl Fn(&str) -> bool,
        mix: [f64; 3],
    ) -> Option<Self> {
        let k = relations
            .iter()
            .map(|r| r.class_b as usize + 1)
            .max()
            .unwrap_or(0);
        let mut members: Vec<Vec<usize>> = vec![Vec::new(); k];
        for c in classes {
            if let Some(i) = images.position(c.image_id)
                && keep(&c.episode_id)
                && (c.class_id as usize) < k
            {
                members[c.class_id as usize].push(i);
            }
        }
        let mut strata = Vec::new();
        let mut weights = Vec::new();
        for (relation, w) in Relation::ALL.into_iter().zip(mix) {
            let pairs: Vec<((u32, u32), f64)> = relations
                .iter()
                .filter(|r| r.relation == relation)
                .map(|r| {
                    let (na, nb) = (
                        members[r.class_a as usize].len() as f64,
                        members[r.class_b as usize].len() as f64,
                    );
                    (
                        (r.class_a, r.class_b),
                        if r.class_a == r.class_b {
                            na * (na - 1.0) / 2.0
                        } else {
                            na * nb
                        },
                    )
                })
                .filter(|(_, n)| *n > 0.0)
                .collect();
            if pairs.is_empty() || w <= 0.0 {
                continue;
            }
            let Ok(pick) = WeightedIndex::new(pairs.iter().map(|p| p.1)) else {
                continue;
            };
            strata.push((relation, pairs.into_iter().map(|p| p.0).collect(), pick));
            weights.push(w);
        }
        let mix = WeightedIndex::new(weights).ok()?;
        Some(Self {
            members,
            strata,
            mix,
        })
    }

    /// One pair: two image positions and the relation code.
    pub fn sample(&self, rng: &mut ChaCha8Rng) -> (usize, usize, i64) {
        let (relation, pairs, pick) = &self.strata[self.mix.sample(rng)];
        let (a, b) = pairs[pick.sample(rng)];
        let (ma, mb) = (&self.members[a as usize], &self.members[b as usize]);
        loop {
            let (i, j) = (
                ma[rng.gen_range(0..ma.len())],
                mb[rng.gen_range(0..mb.len())],
            );
            if i != j {
                return (i, j, relation_code(*relation));
            }
        }
    }
}

/// One batch of pairs, as flat CHW floats.
pub struct Batch {
    /// First images, N×3×H×W.
    pub x1: Vec<f32>,
    /// Second images.
    pub x2: Vec<f32>,
    /// Relation codes.
    pub relation: Vec<i64>,
}

/// Builds `batches` batches of `batch_size` pairs on a thread of its own, a few ahead of
/// the consumer; the stream is a function of `seed` alone.
pub fn spawn_loader(
    images: Arc<ImageSet>,
    sampler: Arc<PairSampler>,
    batch_size: usize,
    batches: usize,
    jitter: Option<JitterParams>,
    seed: u64,
) -> Receiver<Batch> {
    let (tx, rx) = sync_channel(4);
    std::thread::spawn(move || {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        for _ in 0..batches {
            let mut b = Batch {
                x1: Vec::new(),
                x2: Vec::new(),
                relation: Vec::with_capacity(batch_size),
            };
            for _ in 0..batch_size {
                let (i, j, r) = sampler.sample(&mut rng);
                match jitter.as_ref() {
                    Some(jp) => {
                        images.push_chw(i, &mut b.x1, Some((jp, &mut rng)));
                        images.push_chw(j, &mut b.x2, Some((jp, &mut rng)));
                    }
                    None => {
                        images.push_chw(i, &mut b.x1, None);
                        images.push_chw(j, &mut b.x2, None);
                    }
                }
                b.relation.push(r);
            }
            if tx.send(b).is_err() {
                return;
            }
        }
    });
    rx
}
