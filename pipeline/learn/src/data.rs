//! Training data: the images decoded once into memory, a split by episode, pairs drawn
//! from the relation tables stratified by relation, colour jitter, and a loader thread
//! that builds batches ahead of the training loop.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::mpsc::{Receiver, sync_channel};

use rand::distributions::{Distribution, WeightedIndex};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use unbolt_schemas::{
    ClassRelationRow, ClassRow, ImageRow, Relation, RowGroup, read_row_group, row_groups,
};

use crate::LearnError;
use crate::loss::relation_code;
pub use unbolt_params::JitterParams;

/// The images of the dataset: every image's id, episode and row group, and the pixels
/// of all of them when they fit the loader's buffer (`train.loader_buffer_mib`; the
/// demo's 1 233 images at 64×64 are 15 MB). When they do not, nothing is held: the
/// loader reads a window of row groups at a time ([`ImageSet::window`]), so memory is
/// bounded by the buffer whatever the dataset's size.
pub struct ImageSet {
    path: PathBuf,
    px: usize,
    ids: Vec<u64>,
    episodes: Vec<String>,
    index: HashMap<u64, usize>,
    groups: Vec<RowGroup>,
    /// The first position of each row group (positions are in table order), and the
    /// number of positions at the end.
    group_start: Vec<usize>,
    /// Images the buffer holds.
    buffer_images: usize,
    /// Every image's pixels, when they fit the buffer.
    resident: Option<Pixels>,
}

/// The rgb8 pixels of some of an [`ImageSet`]'s images.
pub struct Pixels {
    px: usize,
    /// The slot of each position in `bytes`, `u32::MAX` when not held.
    slot: Vec<u32>,
    bytes: Vec<u8>,
}

/// The slot of an image that is not held.
const NOT_HELD: u32 = u32::MAX;

impl ImageSet {
    /// Indexes `dataset/images` (every image must be `px`×`px` rgb8), keeping the pixels
    /// when all of them fit `buffer_bytes`.
    pub fn load(images: &Path, px: i64, buffer_bytes: usize) -> Result<Self, LearnError> {
        let groups = row_groups(images)?;
        let image_bytes = (px * px * 3) as usize;
        let total: usize = groups.iter().map(|g| g.rows).sum();
        let buffer_images = (buffer_bytes / image_bytes.max(1)).max(1);
        let mut set = Self {
            path: images.to_path_buf(),
            px: px as usize,
            ids: Vec::with_capacity(total),
            episodes: Vec::with_capacity(total),
            index: HashMap::with_capacity(total),
            groups,
            group_start: Vec::new(),
            buffer_images,
            resident: None,
        };
        let mut resident = (total <= buffer_images).then(|| Pixels {
            px: px as usize,
            slot: Vec::with_capacity(total),
            bytes: Vec::with_capacity(total * image_bytes),
        });
        for g in 0..set.groups.len() {
            set.group_start.push(set.ids.len());
            for row in set.read_group(g)? {
                set.index.insert(row.image_id, set.ids.len());
                if let Some(r) = resident.as_mut() {
                    r.slot.push(set.ids.len() as u32);
                    r.bytes.extend_from_slice(&row.data);
                }
                set.ids.push(row.image_id);
                set.episodes.push(row.episode_id);
            }
        }
        set.group_start.push(set.ids.len());
        if set.ids.is_empty() {
            return Err(LearnError::Data {
                path: images.to_path_buf(),
                problem: "the dataset has no images".into(),
            });
        }
        set.resident = resident;
        Ok(set)
    }

    /// The rows of row group `g`, each checked to be the size the network expects.
    fn read_group(&self, g: usize) -> Result<Vec<ImageRow>, LearnError> {
        let rows = read_row_group::<ImageRow>(&self.groups[g])?;
        let px = self.px;
        if let Some(row) = rows
            .iter()
            .find(|r| r.width as usize != px || r.height as usize != px || r.encoding != "rgb8")
        {
            return Err(LearnError::Data {
                path: self.path.clone(),
                problem: format!(
                    "image {} is {}×{} {}, the network expects {px}×{px} rgb8 (set train.arch.input_px or `unbolt ingest --resize-px {px}`)",
                    row.image_id, row.width, row.height, row.encoding
                ),
            });
        }
        Ok(rows)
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

    /// Every image's pixels, when they fit the buffer.
    pub fn resident(&self) -> Option<&Pixels> {
        self.resident.as_ref()
    }

    /// The row groups in windows that each fit the buffer: in table order, or shuffled
    /// by `seed` (a group larger than the buffer is a window of its own).
    pub fn windows(&self, shuffle: Option<u64>) -> Vec<Vec<usize>> {
        let mut order: Vec<usize> = (0..self.groups.len()).collect();
        if let Some(seed) = shuffle {
            order.shuffle(&mut ChaCha8Rng::seed_from_u64(seed));
        }
        let mut windows: Vec<Vec<usize>> = Vec::new();
        let mut held = 0;
        for g in order {
            let rows = self.groups[g].rows;
            match windows.last_mut() {
                Some(w) if held + rows <= self.buffer_images => w.push(g),
                _ => {
                    windows.push(vec![g]);
                    held = 0;
                }
            }
            held += rows;
        }
        windows
    }

    /// The pixels of the images in row groups `groups`, read from the table.
    pub fn window(&self, groups: &[usize]) -> Result<Pixels, LearnError> {
        let image_bytes = self.px * self.px * 3;
        let rows: usize = groups.iter().map(|&g| self.groups[g].rows).sum();
        let mut pixels = Pixels {
            px: self.px,
            slot: vec![NOT_HELD; self.len()],
            bytes: Vec::with_capacity(rows * image_bytes),
        };
        let mut held = 0u32;
        for &g in groups {
            let first = self.group_start[g];
            let rows = self.read_group(g)?;
            for (k, row) in rows.iter().enumerate() {
                if self.ids.get(first + k) != Some(&row.image_id) {
                    return Err(LearnError::Data {
                        path: self.path.clone(),
                        problem: "the images table changed while training read it".into(),
                    });
                }
                pixels.slot[first + k] = held;
                pixels.bytes.extend_from_slice(&row.data);
                held += 1;
            }
        }
        Ok(pixels)
    }

    /// The positions of the images in row groups `groups`.
    pub fn positions<'a>(&'a self, groups: &'a [usize]) -> impl Iterator<Item = usize> + 'a {
        groups
            .iter()
            .flat_map(|&g| self.group_start[g]..self.group_start[g + 1])
    }
}

impl Pixels {
    /// Whether the image at position `i` is held.
    pub fn holds(&self, i: usize) -> bool {
        self.slot.get(i).is_some_and(|s| *s != NOT_HELD)
    }

    /// The image at position `i` as floats in [0, 1], CHW order, appended to `out`;
    /// jittered (and mirrored, where the jitter asks for it) when a jitter and its random
    /// stream are given. `i` must be held.
    pub fn push_chw(
        &self,
        i: usize,
        out: &mut Vec<f32>,
        jitter: Option<(&JitterParams, &mut ChaCha8Rng)>,
    ) {
        let n = self.px * self.px;
        let s = self.slot[i] as usize;
        let src = &self.bytes[s * n * 3..(s + 1) * n * 3];
        let (gain, contrast, flip_cols, flip_rows) = match jitter {
            Some((j, rng)) => {
                let gain = rng.gen_range(1.0 - j.brightness..=1.0 + j.brightness);
                let contrast = rng.gen_range(1.0 - j.contrast..=1.0 + j.contrast);
                // Drawn only when asked for, so that without it the stream is as it was.
                let (cols, rows) = if j.mirror {
                    (rng.gen_bool(0.5), rng.gen_bool(0.5))
                } else {
                    (false, false)
                };
                (gain, contrast, cols, rows)
            }
            None => (1.0, 1.0, false, false),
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
        let value = |byte: u8| {
            let v = f64::from(byte) / 255.0 * gain;
            ((v - mean) * contrast + mean).clamp(0.0, 1.0) as f32
        };
        let px = self.px;
        for c in 0..3 {
            if flip_cols || flip_rows {
                out.extend((0..n).map(|at| {
                    let (y, x) = (at / px, at % px);
                    let y = if flip_rows { px - 1 - y } else { y };
                    let x = if flip_cols { px - 1 - x } else { x };
                    value(src[(y * px + x) * 3 + c])
                }));
            } else {
                out.extend(src.chunks_exact(3).map(|p| value(p[c])));
            }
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
#[derive(Clone)]
pub struct PairSampler {
    members: Vec<Vec<usize>>,
    strata: Vec<Stratum>,
    mix: WeightedIndex<f64>,
    /// What it was made from, to make it again over fewer images ([`Self::restricted`]).
    relations: Vec<(Relation, u32, u32)>,
    weights: [f64; 3],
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
        let relations = relations
            .iter()
            .map(|r| (r.relation, r.class_a, r.class_b))
            .collect();
        Self::from_members(members, relations, mix)
    }

    fn from_members(
        members: Vec<Vec<usize>>,
        relations: Vec<(Relation, u32, u32)>,
        mix: [f64; 3],
    ) -> Option<Self> {
        let mut strata = Vec::new();
        let mut weights = Vec::new();
        for (relation, w) in Relation::ALL.into_iter().zip(mix) {
            let pairs: Vec<((u32, u32), f64)> = relations
                .iter()
                .filter(|r| r.0 == relation)
                .map(|&(_, a, b)| {
                    let (na, nb) = (
                        members[a as usize].len() as f64,
                        members[b as usize].len() as f64,
                    );
                    let n = if a == b {
                        na * (na - 1.0) / 2.0
                    } else {
                        na * nb
                    };
                    ((a, b), n)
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
        let pick_relation = WeightedIndex::new(weights).ok()?;
        Some(Self {
            members,
            strata,
            mix: pick_relation,
            relations,
            weights: mix,
        })
    }

    /// The same sampler over the images at the positions `keep` accepts (a window of
    /// the loader); None when they hold no pair.
    pub fn restricted(&self, keep: impl Fn(usize) -> bool) -> Option<Self> {
        let members = self
            .members
            .iter()
            .map(|m| m.iter().copied().filter(|&i| keep(i)).collect())
            .collect();
        Self::from_members(members, self.relations.clone(), self.weights)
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

/// `batch_size` pairs from `sampler`, their images from `pixels`.
fn batch(
    sampler: &PairSampler,
    pixels: &Pixels,
    batch_size: usize,
    jitter: Option<&JitterParams>,
    rng: &mut ChaCha8Rng,
) -> Batch {
    let mut b = Batch {
        x1: Vec::new(),
        x2: Vec::new(),
        relation: Vec::with_capacity(batch_size),
    };
    for _ in 0..batch_size {
        let (i, j, r) = sampler.sample(rng);
        match jitter {
            Some(jp) => {
                pixels.push_chw(i, &mut b.x1, Some((jp, &mut *rng)));
                pixels.push_chw(j, &mut b.x2, Some((jp, &mut *rng)));
            }
            None => {
                pixels.push_chw(i, &mut b.x1, None);
                pixels.push_chw(j, &mut b.x2, None);
            }
        }
        b.relation.push(r);
    }
    b
}

/// Builds `batches` batches of `batch_size` pairs on a thread of its own, a few ahead of
/// the consumer; the stream is a function of `seed` alone.
///
/// When every image is held ([`ImageSet::resident`]), pairs are drawn from the whole
/// split. Otherwise the row groups are shuffled by `seed` into windows that fit the
/// buffer, read one after another, and each window serves a share of the batches in
/// proportion to its images, its pairs drawn among the images it holds (a window
/// without a pair passes its share on to the next). A read error ends the stream with
/// that error.
pub fn spawn_loader(
    images: Arc<ImageSet>,
    sampler: Arc<PairSampler>,
    batch_size: usize,
    batches: usize,
    jitter: Option<JitterParams>,
    seed: u64,
) -> Receiver<Result<Batch, LearnError>> {
    let (tx, rx) = sync_channel(4);
    std::thread::spawn(move || {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let jitter = jitter.as_ref();
        if let Some(pixels) = images.resident() {
            for _ in 0..batches {
                let b = batch(&sampler, pixels, batch_size, jitter, &mut rng);
                if tx.send(Ok(b)).is_err() {
                    return;
                }
            }
            return;
        }
        let (mut served, mut seen) = (0usize, 0usize);
        let mut last = None;
        for window in images.windows(Some(seed)) {
            seen += images.positions(&window).count();
            let share = batches * seen / images.len().max(1) - served;
            if share == 0 {
                continue;
            }
            let pixels = match images.window(&window) {
                Ok(p) => p,
                Err(e) => {
                    let _ = tx.send(Err(e));
                    return;
                }
            };
            let Some(sub) = sampler.restricted(|i| pixels.holds(i)) else {
                continue;
            };
            for _ in 0..share {
                let b = batch(&sub, &pixels, batch_size, jitter, &mut rng);
                if tx.send(Ok(b)).is_err() {
                    return;
                }
            }
            served += share;
            last = Some((pixels, sub));
        }
        // Windows at the end without a pair left their share: the last window that had
        // pairs serves it, so that an epoch always has its batches.
        if let Some((pixels, sub)) = last {
            for _ in served..batches {
                let b = batch(&sub, &pixels, batch_size, jitter, &mut rng);
                if tx.send(Ok(b)).is_err() {
                    return;
                }
            }
        }
    });
    rx
}

#[cfg(test)]
mod tests {
    use unbolt_run::layout;
    use unbolt_schemas::read_rows;

    use super::*;
    use crate::fixture;

    const IMAGE_BYTES: usize = (fixture::PX * fixture::PX * 3) as usize;

    #[test]
    fn windows_hold_every_image_once_with_the_pixels_the_whole_set_has() {
        let (_dir, run) = fixture::run_dir();
        let path = run.path(layout::IMAGES.path);
        let px = i64::from(fixture::PX);
        let all = ImageSet::load(&path, px, 1 << 20).unwrap();
        let resident = all.resident().expect("18 images fit a MiB");
        let few = ImageSet::load(&path, px, 7 * IMAGE_BYTES).unwrap();
        assert!(few.resident().is_none());
        assert_eq!(few.ids(), all.ids());
        let windows = few.windows(Some(5));
        assert!(windows.len() >= 3, "{windows:?}");
        let mut seen = vec![0; few.len()];
        for w in &windows {
            let pixels = few.window(w).unwrap();
            let inside: Vec<usize> = few.positions(w).collect();
            assert!(inside.len() <= 7);
            for i in 0..few.len() {
                assert_eq!(pixels.holds(i), inside.contains(&i));
            }
            for &i in &inside {
                seen[i] += 1;
                let (mut a, mut b) = (Vec::new(), Vec::new());
                pixels.push_chw(i, &mut a, None);
                resident.push_chw(i, &mut b, None);
                assert_eq!(a, b, "image {i}");
            }
        }
        assert!(seen.iter().all(|&n| n == 1), "{seen:?}");
        let in_order: Vec<usize> = few.windows(None).concat();
        assert_eq!(in_order, (0..6).collect::<Vec<_>>());
    }

    #[test]
    fn mirroring_serves_each_image_as_one_of_its_four_mirror_images() {
        let (_dir, run) = fixture::run_dir();
        let px = fixture::PX as usize;
        let set = ImageSet::load(&run.path(layout::IMAGES.path), px as i64, 1 << 20).unwrap();
        let pixels = set.resident().unwrap();
        let mut plain = Vec::new();
        pixels.push_chw(0, &mut plain, None);
        let n = px * px;
        // The CHW image with its rows and/or columns reversed.
        let mirrored = |rows: bool, cols: bool| -> Vec<f32> {
            (0..3 * n)
                .map(|at| {
                    let (c, y, x) = (at / n, at % n / px, at % px);
                    let y = if rows { px - 1 - y } else { y };
                    let x = if cols { px - 1 - x } else { x };
                    plain[c * n + y * px + x]
                })
                .collect()
        };
        let views = [(false, false), (false, true), (true, false), (true, true)]
            .map(|(r, c)| mirrored(r, c));
        // No colour change, so each draw is exactly one of the four.
        let jitter = JitterParams {
            brightness: 0.0,
            contrast: 0.0,
            mirror: true,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut seen = [0usize; 4];
        for _ in 0..40 {
            let mut out = Vec::new();
            pixels.push_chw(0, &mut out, Some((&jitter, &mut rng)));
            let view = views
                .iter()
                .position(|v| *v == out)
                .expect("a mirror image");
            seen[view] += 1;
        }
        assert!(seen.iter().all(|&k| k > 0), "{seen:?}");
        // Without mirroring, the same jitter leaves the image as it is.
        let still = JitterParams {
            mirror: false,
            ..jitter
        };
        let mut out = Vec::new();
        pixels.push_chw(0, &mut out, Some((&still, &mut rng)));
        assert_eq!(out, plain);
    }

    #[test]
    fn the_windowed_loader_serves_every_batch_the_same_way_for_a_seed() {
        let (_dir, run) = fixture::run_dir();
        let px = i64::from(fixture::PX);
        let few =
            Arc::new(ImageSet::load(&run.path(layout::IMAGES.path), px, 7 * IMAGE_BYTES).unwrap());
        let classes = read_rows::<ClassRow>(&run.path(layout::CLASSES.path)).unwrap();
        let relations =
            read_rows::<ClassRelationRow>(&run.path(layout::CLASS_RELATIONS.path)).unwrap();
        let sampler =
            Arc::new(PairSampler::new(&few, &classes, &relations, |_| true, [1.0; 3]).unwrap());
        let stream = |seed| {
            spawn_loader(
                few.clone(),
                sampler.clone(),
                4,
                10,
                Some(JitterParams::default()),
                seed,
            )
            .into_iter()
            .map(|b| {
                let b = b.unwrap();
                (b.x1, b.x2, b.relation)
            })
            .collect::<Vec<_>>()
        };
        let a = stream(3);
        assert_eq!(a.len(), 10);
        assert!(
            a.iter()
                .all(|b| b.2.len() == 4 && b.0.len() == 4 * IMAGE_BYTES)
        );
        assert_eq!(a, stream(3));
        assert_ne!(a, stream(4));
    }
}
