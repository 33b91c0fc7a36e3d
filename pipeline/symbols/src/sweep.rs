//! Choosing the number of symbolic states: K-means (linfa, seeded) for each k, scored by
//!
//! - the paper's rule: the number of *incorrect sequences*, demonstrations with two of
//!   their images in one cluster (images of one demonstration are pairwise exclusive);
//! - the rule docs/design.md §4 adds: the conditional entropy H(S_{t+1} | S_t, a) of the
//!   demonstrated transitions that start from an image, which merging two true states
//!   raises (mixed successors) and splitting one raises too (transitions into it split).

use std::collections::{BTreeMap, HashSet};

use linfa::prelude::*;
use linfa_clustering::{KMeans, KMeansInit};
use ndarray::{Array1, Array2, ArrayView2, Axis};
use rand_xoshiro::Xoshiro256Plus;
use rand_xoshiro::rand_core::SeedableRng;
use serde::{Deserialize, Serialize};

use crate::SymbolsError;

/// A fitted K-means.
#[derive(Debug, Clone)]
pub struct KMeansFit {
    /// The cluster of each point.
    pub labels: Array1<usize>,
    /// The centroids (k × D).
    pub centroids: Array2<f64>,
    /// linfa's inertia: the mean squared distance of a point to its nearest centroid.
    pub inertia: f64,
}

/// Restarts of K-means (k-means++ init each), the best by inertia kept.
pub const KMEANS_RESTARTS: usize = 10;

/// With more points than this, the restarts run on a seeded sample of this many points
/// (drawn without replacement) and the best of them starts one Lloyd run on all points:
/// the restarts only choose a starting point, and a sample of 10 000 shows the same
/// cluster structure at a tenth of the cost on 100 000 latents. At or below it (every
/// dataset of the demo's size), all restarts run on all points.
pub const KMEANS_RESTART_SAMPLE: usize = 10_000;

/// K-means with `k` clusters, seeded: [`KMEANS_RESTARTS`] k-means++ restarts (on a
/// sample of [`KMEANS_RESTART_SAMPLE`] points when there are more, then refined on all
/// points), up to 300 Lloyd iterations each, stopping when the centroids move less than
/// 1e-6.
pub fn kmeans(points: &Array2<f64>, k: usize, seed: u64) -> Result<KMeansFit, SymbolsError> {
    if k == 0 || points.nrows() < k {
        return Err(SymbolsError::TooFewPoints {
            points: points.nrows(),
            k,
        });
    }
    let lloyd = |init: KMeansInit<f64>, runs: usize, data: ArrayView2<f64>| {
        KMeans::params_with_rng(k, Xoshiro256Plus::seed_from_u64(seed))
            .n_runs(runs)
            .init_method(init)
            .max_n_iterations(300)
            .tolerance(1e-6)
            .fit(&DatasetBase::from(data))
            .map_err(|e| SymbolsError::KMeans {
                k,
                message: e.to_string(),
            })
    };
    let model = if points.nrows() <= KMEANS_RESTART_SAMPLE {
        lloyd(KMeansInit::KMeansPlusPlus, KMEANS_RESTARTS, points.view())?
    } else {
        let mut rng = Xoshiro256Plus::seed_from_u64(seed);
        let mut rows =
            rand::seq::index::sample(&mut rng, points.nrows(), KMEANS_RESTART_SAMPLE).into_vec();
        rows.sort_unstable();
        let sample = points.select(Axis(0), &rows);
        let start = lloyd(KMeansInit::KMeansPlusPlus, KMEANS_RESTARTS, sample.view())?;
        lloyd(
            KMeansInit::Precomputed(start.centroids().clone()),
            1,
            points.view(),
        )?
    };
    Ok(KMeansFit {
        labels: model.predict(points),
        centroids: model.centroids().clone(),
        inertia: model.inertia(),
    })
}

/// Demonstrations with two of their images in one cluster; `episodes[i]` is the
/// demonstration of point i.
pub fn incorrect_sequences(labels: &Array1<usize>, episodes: &[usize]) -> usize {
    let mut seen: HashSet<(usize, usize)> = HashSet::new();
    let mut incorrect: HashSet<usize> = HashSet::new();
    for (&label, &episode) in labels.iter().zip(episodes) {
        if !seen.insert((episode, label)) {
            incorrect.insert(episode);
        }
    }
    incorrect.len()
}

/// Where a demonstrated transition led: another image (a point) or a symbolic reading.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Successor {
    /// The point (image) observed next.
    Image(usize),
    /// A symbolic reading (its index: 0 = s0, 1 = s1, 2 = s2).
    Symbol(u8),
}

/// One demonstrated transition that starts from an image.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Transition {
    /// The point (image) it starts from.
    pub from: usize,
    /// The primitive applied (any stable code).
    pub action: u8,
    /// What followed.
    pub to: Successor,
}

/// H(S_{t+1} | S_t, a) in bits over `transitions`, with states given by `labels`.
pub fn transition_entropy(labels: &Array1<usize>, transitions: &[Transition]) -> f64 {
    // (from state, action) → successor state → count; BTreeMaps keep the sums ordered.
    let mut counts: BTreeMap<(usize, u8), BTreeMap<(u8, usize), usize>> = BTreeMap::new();
    for t in transitions {
        let to = match t.to {
            Successor::Image(p) => (0u8, labels[p]),
            Successor::Symbol(s) => (1u8, usize::from(s)),
        };
        *counts
            .entry((labels[t.from], t.action))
            .or_default()
            .entry(to)
            .or_default() += 1;
    }
    let total = transitions.len() as f64;
    if total == 0.0 {
        return 0.0;
    }
    counts
        .values()
        .map(|succ| {
            let n: usize = succ.values().sum();
            let h: f64 = succ
                .values()
                .map(|&c| c as f64 / n as f64)
                .map(|p| -p * p.log2())
                .sum();
            n as f64 / total * h
        })
        .sum()
}

/// The scores of one k.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepRow {
    /// Number of clusters.
    pub k: usize,
    /// K-means inertia (mean squared distance to the nearest centroid).
    pub inertia: f64,
    /// Demonstrations with two images in one cluster.
    pub incorrect: usize,
    /// The same as a share of the demonstrations that have images.
    pub incorrect_rate: f64,
    /// H(S_{t+1} | S_t, a) in bits.
    pub transition_entropy: f64,
}

/// Runs K-means for every k in `ks` and scores each.
pub fn sweep(
    points: &Array2<f64>,
    episodes: &[usize],
    transitions: &[Transition],
    ks: impl IntoIterator<Item = usize>,
    seed: u64,
) -> Result<Vec<SweepRow>, SymbolsError> {
    sweep_with(points, episodes, transitions, ks, seed, |_, _| {})
}

/// The number of distinct demonstrations in `episodes` (at least 1, the divisor of the
/// incorrect-sequence rate).
pub fn demonstrations(episodes: &[usize]) -> usize {
    episodes.iter().collect::<HashSet<_>>().len().max(1)
}

/// [`sweep`], handing each k's fit to `on_fit` as well (the cluster stage keeps the
/// labels of every k).
pub fn sweep_with(
    points: &Array2<f64>,
    episodes: &[usize],
    transitions: &[Transition],
    ks: impl IntoIterator<Item = usize>,
    seed: u64,
    mut on_fit: impl FnMut(&SweepRow, &KMeansFit),
) -> Result<Vec<SweepRow>, SymbolsError> {
    let demonstrations = demonstrations(episodes);
    ks.into_iter()
        .map(|k| {
            let fit = kmeans(points, k, seed)?;
            let incorrect = incorrect_sequences(&fit.labels, episodes);
            let row = SweepRow {
                k,
                inertia: fit.inertia,
                incorrect,
                incorrect_rate: incorrect as f64 / demonstrations as f64,
                transition_entropy: transition_entropy(&fit.labels, transitions),
            };
            on_fit(&row, &fit);
            Ok(row)
        })
        .collect()
}

/// The paper's rule: the smallest k whose incorrect-sequence rate is at most `threshold`.
pub fn choose_k_by_incorrect(rows: &[SweepRow], threshold: f64) -> Option<usize> {
    rows.iter()
        .filter(|r| r.incorrect_rate <= threshold)
        .map(|r| r.k)
        .min()
}

/// The entropy rule: among the k that pass the incorrect-sequence threshold, the one
/// with the lowest transition entropy (the smallest such k on ties).
pub fn choose_k_by_entropy(rows: &[SweepRow], threshold: f64) -> Option<usize> {
    rows.iter()
        .filter(|r| r.incorrect_rate <= threshold)
        .min_by(|a, b| {
            a.transition_entropy
                .total_cmp(&b.transition_entropy)
                .then(a.k.cmp(&b.k))
        })
        .map(|r| r.k)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Four blobs (the "true states") and two kinds of demonstration, like APID and
    /// APMID after Approach: blob 1 →Push→ blob 2 →Insert→ s1, and blob 3 →Push→ blob 0
    /// →Mate→ blob 2 →Insert→ s1. Blobs 1 and 3 ("aligned but blocked", "misaligned and
    /// blocked") lie close together and never share a demonstration. Returns points,
    /// their demonstration and true state, and the transitions.
    fn blobs(demos: usize) -> (Array2<f64>, Vec<usize>, Vec<usize>, Vec<Transition>) {
        let centres = [[0.0, 0.0], [10.0, 0.0], [0.0, 10.0], [10.0, 3.0]];
        let (mate, push, insert) = (1u8, 2u8, 3u8);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let (mut pts, mut eps, mut truth, mut trans) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for d in 0..demos {
            let (path, actions): (&[usize], &[u8]) = if d % 2 == 0 {
                (&[1, 2], &[push, insert])
            } else {
                (&[3, 0, 2], &[push, mate, insert])
            };
            let first = truth.len();
            for &s in path {
                pts.push([
                    centres[s][0] + rng.gen_range(-0.5..0.5),
                    centres[s][1] + rng.gen_range(-0.5..0.5),
                ]);
                eps.push(d);
                truth.push(s);
            }
            for (i, &a) in actions.iter().enumerate() {
                let to = if i + 1 < path.len() {
                    Successor::Image(first + i + 1)
                } else {
                    Successor::Symbol(1)
                };
                trans.push(Transition {
                    from: first + i,
                    action: a,
                    to,
                });
            }
        }
        let flat: Vec<f64> = pts.iter().flatten().copied().collect();
        (
            Array2::from_shape_vec((pts.len(), 2), flat).unwrap(),
            eps,
            truth,
            trans,
        )
    }

    #[test]
    fn incorrect_sequences_count_demonstrations_not_pairs() {
        let labels = Array1::from(vec![0, 0, 1, 2, 2, 2, 0, 1]);
        let episodes = [0, 0, 0, 1, 1, 1, 2, 2];
        assert_eq!(incorrect_sequences(&labels, &episodes), 2);
    }

    #[test]
    fn entropy_is_zero_for_deterministic_transitions_and_one_bit_for_a_coin() {
        let labels = Array1::from(vec![0, 1, 0, 2]);
        let det = [
            Transition {
                from: 0,
                action: 0,
                to: Successor::Image(1),
            },
            Transition {
                from: 2,
                action: 0,
                to: Successor::Image(1),
            },
        ];
        assert_eq!(transition_entropy(&labels, &det), 0.0);
        let coin = [
            Transition {
                from: 0,
                action: 0,
                to: Successor::Image(1),
            },
            Transition {
                from: 2,
                action: 0,
                to: Successor::Image(3),
            },
        ];
        assert!((transition_entropy(&labels, &coin) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn both_rules_find_the_four_blobs() {
        let (points, episodes, truth, transitions) = blobs(60);
        let rows = sweep(&points, &episodes, &transitions, 2..=7, 0).unwrap();
        // Blobs 1 and 3 never share a demonstration, so k = 3 (merging them) already has
        // no incorrect sequence: the paper's rule stops one k early, as docs/design.md §4 warns.
        assert_eq!(choose_k_by_incorrect(&rows, 0.02), Some(3));
        // Merged, 1 and 3 make one state whose successor under Push is mixed (blob 2 or
        // blob 0): the entropy rule sees it, and splitting a blob (k = 5) raises it again.
        assert_eq!(choose_k_by_entropy(&rows, 0.02), Some(4), "{rows:?}");
        let fit = kmeans(&points, 4, 0).unwrap();
        // Every cluster is one true state.
        for c in 0..4 {
            let states: HashSet<usize> = fit
                .labels
                .iter()
                .zip(&truth)
                .filter(|(l, _)| **l == c)
                .map(|(_, t)| *t)
                .collect();
            assert_eq!(states.len(), 1);
        }
    }

    #[test]
    fn restarts_on_a_sample_find_what_restarts_on_all_points_find() {
        // Four blobs in 8-D, more points than the restart sample.
        let mut rng = Xoshiro256Plus::seed_from_u64(3);
        let n = KMEANS_RESTART_SAMPLE + 2_000;
        let mut v = Vec::with_capacity(n * 8);
        for i in 0..n {
            let centre = (i % 4) as f64 * 4.0;
            for d in 0..8 {
                let noise: f64 = rand::Rng::gen_range(&mut rng, -1.0..1.0);
                v.push(if d == i % 4 { centre } else { 0.0 } + noise);
            }
        }
        let points = Array2::from_shape_vec((n, 8), v).unwrap();
        let sampled = kmeans(&points, 4, 0).unwrap();
        let all = KMeans::params_with_rng(4, Xoshiro256Plus::seed_from_u64(0))
            .n_runs(KMEANS_RESTARTS)
            .max_n_iterations(300)
            .tolerance(1e-6)
            .fit(&DatasetBase::from(points.view()))
            .unwrap();
        let labels = all.predict(&points);
        // The same partition: a one-to-one map between the two labellings.
        let mut map = std::collections::HashMap::new();
        for (a, b) in sampled.labels.iter().zip(labels.iter()) {
            assert_eq!(*map.entry(*a).or_insert(*b), *b);
        }
        assert_eq!(map.len(), 4);
        assert!((sampled.inertia - all.inertia()).abs() <= 1e-9 * all.inertia());
        assert_eq!(kmeans(&points, 4, 0).unwrap().labels, sampled.labels);
    }

    #[test]
    fn kmeans_is_seeded() {
        let (points, ..) = blobs(20);
        assert_eq!(
            kmeans(&points, 5, 7).unwrap().labels,
            kmeans(&points, 5, 7).unwrap().labels
        );
        assert!(matches!(
            kmeans(&points, 1000, 0),
            Err(SymbolsError::TooFewPoints { .. })
        ));
    }
}
