//! Linear discriminant analysis: one Gaussian per state with one covariance shared by
//! all of them, shrunk towards a scaled identity by the Ledoit–Wolf formula (no
//! parameter to tune, well-conditioned in 64 dimensions with a few hundred images per
//! state). It is the classifier that tells demonstrated classes apart in the state
//! discovery, and — as a [`GmmModel`] with tied covariances — the grounding of the
//! states it finds. Also here: folds that keep a demonstration's images together, the
//! balanced accuracy of held-out predictions, and the temperature that makes held-out
//! posteriors calibrated.

use ndarray::{Array1, Array2, ArrayView1, Axis};

use crate::SymbolsError;
use crate::gmm::{GmmModel, Psg};

/// A fitted LDA: class weights, means and the shared (shrunk) covariance.
#[derive(Debug, Clone, PartialEq)]
pub struct Lda {
    /// Share of the training points in each class.
    pub weights: Vec<f64>,
    /// Class means (k × D).
    pub means: Array2<f64>,
    /// The shared covariance (D × D).
    pub covariance: Array2<f64>,
    /// The Ledoit–Wolf shrinkage used (0: the sample covariance, 1: a scaled identity).
    pub shrinkage: f64,
}

/// Fits an LDA with `k` classes to `points` whose class is `labels[i]`; every class must
/// have at least one point.
pub fn fit_lda(points: &Array2<f64>, labels: &[usize], k: usize) -> Result<Lda, SymbolsError> {
    let (n, dim) = points.dim();
    let mut counts = vec![0usize; k];
    for &l in labels {
        counts[l] += 1;
    }
    if labels.len() != n || k == 0 || counts.contains(&0) || n <= k {
        return Err(SymbolsError::TooFewPoints { points: n, k });
    }
    let mut means = Array2::<f64>::zeros((k, dim));
    for (row, &l) in points.axis_iter(Axis(0)).zip(labels) {
        let mut m = means.row_mut(l);
        m += &row;
    }
    for (mut m, &c) in means.axis_iter_mut(Axis(0)).zip(&counts) {
        m /= c as f64;
    }
    // Within-class residuals, standardised per dimension (as scikit-learn does before
    // Ledoit–Wolf), so that the shrinkage target treats every dimension alike.
    let mut residuals = points.clone();
    for (mut r, &l) in residuals.axis_iter_mut(Axis(0)).zip(labels) {
        r -= &means.row(l);
    }
    let scale: Array1<f64> = residuals
        .var_axis(Axis(0), 0.0)
        .mapv(|v| if v > 0.0 { v.sqrt() } else { 1.0 });
    residuals /= &scale;
    let (shrunk, shrinkage) = ledoit_wolf(&residuals);
    let covariance =
        Array2::from_shape_fn((dim, dim), |(i, j)| shrunk[[i, j]] * scale[i] * scale[j]);
    Ok(Lda {
        weights: counts.iter().map(|&c| c as f64 / n as f64).collect(),
        means,
        covariance,
        shrinkage,
    })
}

/// The Ledoit–Wolf shrunk covariance of centred data `x` (n × p) and its shrinkage:
/// (1 − s)·S + s·(tr S / p)·I with S = xᵀx / n.
fn ledoit_wolf(x: &Array2<f64>) -> (Array2<f64>, f64) {
    let (n, p) = x.dim();
    let nf = n as f64;
    let sample = x.t().dot(x) / nf;
    let mu = sample.diag().sum() / p as f64;
    // β̄ = (1/n²) Σ_k ‖x_k x_kᵀ − S‖²_F, bounded by δ = ‖S − μI‖²_F (both over p).
    let row_norms: f64 = x
        .axis_iter(Axis(0))
        .map(|r| {
            let s = r.dot(&r);
            s * s
        })
        .sum();
    let sample_norm = sample.iter().map(|v| v * v).sum::<f64>();
    let beta = (row_norms / nf - sample_norm) / (nf * p as f64);
    let delta = (sample_norm - 2.0 * mu * sample.diag().sum() + p as f64 * mu * mu) / p as f64;
    let shrinkage = if delta > 0.0 {
        (beta.min(delta) / delta).max(0.0)
    } else {
        1.0
    };
    let mut shrunk = sample * (1.0 - shrinkage);
    for i in 0..p {
        shrunk[[i, i]] += shrinkage * mu;
    }
    (shrunk, shrinkage)
}

impl Lda {
    /// The number of classes.
    pub fn k(&self) -> usize {
        self.weights.len()
    }

    /// As a Gaussian mixture with tied covariances, its posteriors divided in log space
    /// by `temperature`.
    pub fn to_gmm(&self, temperature: f64) -> GmmModel {
        let covariance: Vec<Vec<f64>> = self.covariance.outer_iter().map(|r| r.to_vec()).collect();
        GmmModel {
            weights: self.weights.clone(),
            means: self.means.outer_iter().map(|r| r.to_vec()).collect(),
            covariances: vec![covariance; self.k()],
            temperature,
            log_likelihood_floor: None,
        }
    }

    /// log(w_c · N(z; μ_c, Σ)) of every row of `points` for every class (n × k).
    pub fn log_joints(&self, points: &Array2<f64>) -> Result<Array2<f64>, SymbolsError> {
        let psg = Psg::new(&self.to_gmm(1.0))?;
        let mut out = Array2::zeros((points.nrows(), self.k()));
        for (i, row) in points.axis_iter(Axis(0)).enumerate() {
            out.row_mut(i).assign(&psg.log_joint(row)?);
        }
        Ok(out)
    }
}

/// The fold (0..`folds`) of every point: its demonstration's index modulo `folds`, so a
/// demonstration is never split between training and held-out points.
pub fn episode_folds(episode_of: &[usize], folds: usize) -> Vec<usize> {
    episode_of.iter().map(|e| e % folds.max(1)).collect()
}

/// Cross-validated log-joints: each point's row from an LDA fitted on the other folds.
/// `None` when a training fold lacks a class (too few points to hold any out).
pub fn heldout_log_joints(
    points: &Array2<f64>,
    labels: &[usize],
    k: usize,
    folds: &[usize],
) -> Result<Option<Array2<f64>>, SymbolsError> {
    let n_folds = folds.iter().max().map_or(0, |m| m + 1);
    let mut out = Array2::zeros((points.nrows(), k));
    for f in 0..n_folds {
        let (train, test): (Vec<usize>, Vec<usize>) =
            (0..points.nrows()).partition(|&i| folds[i] != f);
        if test.is_empty() {
            continue;
        }
        let train_labels: Vec<usize> = train.iter().map(|&i| labels[i]).collect();
        if (0..k).any(|c| !train_labels.contains(&c)) {
            return Ok(None);
        }
        let lda = fit_lda(&points.select(Axis(0), &train), &train_labels, k)?;
        let lj = lda.log_joints(&points.select(Axis(0), &test))?;
        for (row, &i) in lj.axis_iter(Axis(0)).zip(&test) {
            out.row_mut(i).assign(&row);
        }
    }
    Ok(Some(out))
}

/// The mean over classes of the share of each class's points predicted as that class
/// (chance is 1/k whatever the class sizes).
pub fn balanced_accuracy(labels: &[usize], predicted: &[usize], k: usize) -> f64 {
    let mut hits = vec![0usize; k];
    let mut counts = vec![0usize; k];
    for (&l, &p) in labels.iter().zip(predicted) {
        counts[l] += 1;
        hits[l] += usize::from(l == p);
    }
    let present: Vec<f64> = (0..k)
        .filter(|&c| counts[c] > 0)
        .map(|c| hits[c] as f64 / counts[c] as f64)
        .collect();
    present.iter().sum::<f64>() / present.len().max(1) as f64
}

/// The most probable class of each row.
pub fn predictions(log_joints: &Array2<f64>) -> Vec<usize> {
    log_joints
        .axis_iter(Axis(0))
        .map(crate::gmm::argmax)
        .collect()
}

/// The mean negative log-likelihood of `labels` under softmax(log_joints / temperature).
pub fn mean_nll(log_joints: &Array2<f64>, labels: &[usize], temperature: f64) -> f64 {
    let n = labels.len().max(1) as f64;
    log_joints
        .axis_iter(Axis(0))
        .zip(labels)
        .map(|(row, &l)| -log_softmax(row, temperature)[l])
        .sum::<f64>()
        / n
}

/// log softmax(x / temperature).
pub fn log_softmax(x: ArrayView1<f64>, temperature: f64) -> Array1<f64> {
    let scaled = x.mapv(|v| v / temperature);
    let max = scaled.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let log_sum = max + scaled.iter().map(|v| (v - max).exp()).sum::<f64>().ln();
    scaled.mapv(|v| v - log_sum)
}

/// The temperature in [0.01, 1000] that minimises the held-out NLL of `labels`
/// (golden-section search on log T; the NLL is unimodal in it).
pub fn fit_temperature(log_joints: &Array2<f64>, labels: &[usize]) -> f64 {
    let nll = |log_t: f64| mean_nll(log_joints, labels, log_t.exp());
    let ratio = (5f64.sqrt() - 1.0) / 2.0;
    let (mut lo, mut hi) = (0.01f64.ln(), 1000f64.ln());
    let mut a = hi - ratio * (hi - lo);
    let mut b = lo + ratio * (hi - lo);
    let (mut fa, mut fb) = (nll(a), nll(b));
    for _ in 0..80 {
        if fa <= fb {
            hi = b;
            b = a;
            fb = fa;
            a = hi - ratio * (hi - lo);
            fa = nll(a);
        } else {
            lo = a;
            a = b;
            fa = fb;
            b = lo + ratio * (hi - lo);
            fb = nll(b);
        }
    }
    ((lo + hi) / 2.0).exp()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    /// Two Gaussian classes in 8 dimensions whose means differ by `gap` along the first.
    fn two_classes(n: usize, gap: f64, seed: u64) -> (Array2<f64>, Vec<usize>) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let normal = Normal::new(0.0, 1.0).unwrap();
        let labels: Vec<usize> = (0..n).map(|i| i % 2).collect();
        let points = Array2::from_shape_fn((n, 8), |(i, j)| {
            normal.sample(&mut rng) + if j == 0 { gap * labels[i] as f64 } else { 0.0 }
        });
        (points, labels)
    }

    #[test]
    fn ledoit_wolf_matches_scikit_learn() {
        // Three correlated columns; scikit-learn 1.x `ledoit_wolf(x, assume_centered=True)`
        // gives shrinkage 0.2094844253894125, entry (0, 1) 0.2906086240743271 and
        // (2, 2) 0.3922012929150195.
        let x = ndarray::arr2(&[
            [-0.061, 0.087, -0.177],
            [-0.12, 0.278, -0.195],
            [-0.057, 0.441, 0.593],
            [0.039, 0.21, 0.267],
            [-0.909, -0.265, -0.471],
            [0.142, 0.39, 0.468],
            [1.141, 1.081, 1.108],
            [0.852, 0.671, 0.908],
            [-0.58, -0.841, -0.469],
            [-0.953, -1.199, -0.817],
        ]);
        let (cov, s) = ledoit_wolf(&x);
        assert!((s - 0.2094844253894125).abs() < 1e-12, "{s}");
        assert!((cov[[0, 1]] - 0.2906086240743271).abs() < 1e-12);
        assert!((cov[[2, 2]] - 0.3922012929150195).abs() < 1e-12);
    }

    #[test]
    fn separable_classes_are_told_apart_on_held_out_folds_and_mixed_ones_are_not() {
        let folds: Vec<usize> = episode_folds(&(0..400).map(|i| i / 4).collect::<Vec<_>>(), 5);
        for (gap, expect_high) in [(4.0, true), (0.0, false)] {
            let (points, labels) = two_classes(400, gap, 3);
            let lj = heldout_log_joints(&points, &labels, 2, &folds)
                .unwrap()
                .unwrap();
            let acc = balanced_accuracy(&labels, &predictions(&lj), 2);
            if expect_high {
                assert!(acc > 0.95, "gap {gap}: {acc}");
            } else {
                assert!((0.35..0.65).contains(&acc), "gap {gap}: {acc}");
            }
        }
    }

    #[test]
    fn the_fitted_temperature_lowers_the_held_out_nll() {
        let (points, labels) = two_classes(300, 1.5, 4);
        let folds = episode_folds(&(0..300).collect::<Vec<_>>(), 5);
        let lj = heldout_log_joints(&points, &labels, 2, &folds)
            .unwrap()
            .unwrap();
        // Sharpen the posteriors on purpose: the fitted temperature undoes it.
        let sharp = lj.mapv(|v| v * 5.0);
        let t = fit_temperature(&sharp, &labels);
        assert!((3.0..8.0).contains(&t), "{t}");
        assert!(mean_nll(&sharp, &labels, t) < mean_nll(&sharp, &labels, 1.0));
    }

    #[test]
    fn the_lda_as_a_gmm_gives_the_same_posteriors() {
        let (points, labels) = two_classes(200, 2.0, 5);
        let lda = fit_lda(&points, &labels, 2).unwrap();
        let psg = Psg::new(&lda.to_gmm(1.0)).unwrap();
        let lj = lda.log_joints(&points).unwrap();
        for i in 0..5 {
            let p = psg.posterior(points.row(i)).unwrap();
            let q = log_softmax(lj.row(i), 1.0).mapv(f64::exp);
            assert!((&p - &q).iter().all(|d| d.abs() < 1e-12));
        }
        assert!(matches!(
            fit_lda(&points, &vec![0; 200], 2),
            Err(SymbolsError::TooFewPoints { .. })
        ));
    }
}
