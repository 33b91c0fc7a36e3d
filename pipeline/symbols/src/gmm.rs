//! The Gaussian mixture behind probabilistic symbol grounding (PSG): fitted with linfa
//! (full covariances, initialised from K-means, covariance regularisation), stored as
//! plain numbers so the operators file is self-contained, and evaluated here — the
//! posterior over components by log-sum-exp over Cholesky-factored log-densities, so
//! that points far from every component still get a finite, normalised distribution.

use linfa::prelude::*;
use linfa_clustering::{GaussianMixtureModel, GmmInitMethod};
use linfa_linalg::cholesky::Cholesky;
use ndarray::{Array1, Array2, ArrayView1, Axis};
use rand_xoshiro::Xoshiro256Plus;
use rand_xoshiro::rand_core::SeedableRng;
use serde::{Deserialize, Serialize};
use unbolt_schemas::{Valid, params};

use crate::SymbolsError;

params! {
    /// The `[cluster.gmm]` config values.
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct GmmParams in "cluster.gmm" {
        /// Added to every covariance's diagonal (in latent units squared).
        pub reg_covariance: f64 = 1e-3; valid: Valid::Positive,
        /// EM iterations at most.
        pub max_iterations: u64 = 200; valid: Valid::AtLeast(1.0),
        /// EM stops when the lower bound improves by less.
        pub tolerance: f64 = 1e-4; valid: Valid::Positive,
    }
}

impl GmmParams {
    /// Validates the values.
    pub fn check(&self) -> Result<(), SymbolsError> {
        Ok(self.check_declared()?)
    }
}

/// A Gaussian mixture as numbers: what the operators file stores.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GmmModel {
    /// Mixing weights, one per component (sum 1).
    pub weights: Vec<f64>,
    /// Component means (k × D).
    pub means: Vec<Vec<f64>>,
    /// Full covariances (k × D × D), regularisation included.
    pub covariances: Vec<Vec<Vec<f64>>>,
    /// PSG divides the log-joints by this before normalising (1: the mixture's own
    /// posterior; above 1 softer). Fitted on held-out images where the states come
    /// from the state discovery; files without it are read as 1.
    #[serde(default = "unit_temperature")]
    pub temperature: f64,
    /// The [`FAMILIARITY_QUANTILE`] of the fitted images' log-likelihood log p(z): an
    /// image below it is unfamiliar. Absent in files of older runs (nothing is then
    /// unfamiliar).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub log_likelihood_floor: Option<f64>,
}

/// The share of the fitted images that fall below the familiarity floor.
pub const FAMILIARITY_QUANTILE: f64 = 0.01;

/// How familiar an image is next to the images the mixture was fitted to.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Familiarity {
    /// log p(z) under the mixture (nats, no temperature).
    pub log_likelihood: f64,
    /// Below the model's floor (false when it has none).
    pub unfamiliar: bool,
}

/// Sets `model`'s familiarity floor from the images it was fitted to (`points`).
pub fn set_familiarity_floor(
    model: &mut GmmModel,
    points: &Array2<f64>,
) -> Result<(), SymbolsError> {
    let psg = Psg::new(model)?;
    let mut ll = points
        .axis_iter(Axis(0))
        .map(|z| psg.log_likelihood(z))
        .collect::<Result<Vec<f64>, _>>()?;
    ll.sort_by(f64::total_cmp);
    let at = ((ll.len() as f64 * FAMILIARITY_QUANTILE) as usize).min(ll.len().saturating_sub(1));
    model.log_likelihood_floor = ll.get(at).copied();
    Ok(())
}

fn unit_temperature() -> f64 {
    1.0
}

/// Fits a GMM with `k` components to `points`, initialised from seeded K-means.
pub fn fit_gmm(
    points: &Array2<f64>,
    k: usize,
    params: &GmmParams,
    seed: u64,
) -> Result<GmmModel, SymbolsError> {
    params.check()?;
    if k == 0 || points.nrows() <= k {
        return Err(SymbolsError::TooFewPoints {
            points: points.nrows(),
            k,
        });
    }
    let data = DatasetBase::from(points.clone());
    let model = GaussianMixtureModel::params_with_rng(k, Xoshiro256Plus::seed_from_u64(seed))
        .init_method(GmmInitMethod::KMeans)
        .reg_covariance(params.reg_covariance)
        .max_n_iterations(params.max_iterations)
        .tolerance(params.tolerance)
        .n_runs(1)
        .fit(&data)
        .map_err(|e| SymbolsError::Gmm {
            k,
            message: e.to_string(),
        })?;
    Ok(GmmModel {
        weights: model.weights().to_vec(),
        means: model.means().outer_iter().map(|r| r.to_vec()).collect(),
        covariances: model
            .covariances()
            .outer_iter()
            .map(|c| c.outer_iter().map(|r| r.to_vec()).collect())
            .collect(),
        temperature: 1.0,
        log_likelihood_floor: None,
    })
}

/// A GMM ready to evaluate: each component's Cholesky factor and log-normaliser.
#[derive(Debug, Clone)]
pub struct Psg {
    means: Array2<f64>,
    /// Lower Cholesky factors of the covariances.
    chol: Vec<Array2<f64>>,
    /// log w_c − ½(D·log 2π + log |Σ_c|).
    log_norm: Array1<f64>,
    /// The posterior's temperature.
    temperature: f64,
    /// Below this log p(z) an image is unfamiliar.
    log_likelihood_floor: Option<f64>,
}

impl Psg {
    /// Checks the stored numbers (shapes, weights, positive-definite covariances) and
    /// factors them.
    pub fn new(model: &GmmModel) -> Result<Self, SymbolsError> {
        let bad = |reason: String| Err(SymbolsError::BadGmm { reason });
        let k = model.weights.len();
        if k == 0 || model.means.len() != k || model.covariances.len() != k {
            return bad(format!(
                "{k} weights, {} means and {} covariances: they must agree and be at least one",
                model.means.len(),
                model.covariances.len()
            ));
        }
        if !(model.temperature.is_finite() && model.temperature > 0.0) {
            return bad(format!(
                "temperature must be a finite number > 0, got {}",
                model.temperature
            ));
        }
        let dim = model.means[0].len();
        let weight_sum: f64 = model.weights.iter().sum();
        if model.weights.iter().any(|w| !(w.is_finite() && *w > 0.0))
            || (weight_sum - 1.0).abs() > 1e-6
        {
            return bad(format!(
                "weights must be positive and sum to 1 (they sum to {weight_sum})"
            ));
        }
        let mut means = Array2::zeros((k, dim));
        let mut chol = Vec::with_capacity(k);
        let mut log_norm = Array1::zeros(k);
        let log_2pi = (2.0 * std::f64::consts::PI).ln();
        for c in 0..k {
            if model.means[c].len() != dim
                || model.covariances[c].len() != dim
                || model.covariances[c].iter().any(|r| r.len() != dim)
            {
                return bad(format!("component {c} is not {dim}-dimensional"));
            }
            means.row_mut(c).assign(&ArrayView1::from(&model.means[c]));
            let cov = Array2::from_shape_fn((dim, dim), |(i, j)| model.covariances[c][i][j]);
            let l = cov.cholesky().map_err(|e| SymbolsError::BadGmm {
                reason: format!("covariance {c} is not positive definite: {e}"),
            })?;
            let log_det = 2.0 * l.diag().iter().map(|d| d.ln()).sum::<f64>();
            log_norm[c] = model.weights[c].ln() - 0.5 * (dim as f64 * log_2pi + log_det);
            chol.push(l);
        }
        Ok(Self {
            means,
            chol,
            log_norm,
            temperature: model.temperature,
            log_likelihood_floor: model.log_likelihood_floor,
        })
    }

    /// Number of components.
    pub fn k(&self) -> usize {
        self.chol.len()
    }

    /// Latent dimension.
    pub fn dim(&self) -> usize {
        self.means.ncols()
    }

    /// log(w_c · N(z; μ_c, Σ_c)) for every component.
    pub fn log_joint(&self, z: ArrayView1<f64>) -> Result<Array1<f64>, SymbolsError> {
        if z.len() != self.dim() {
            return Err(SymbolsError::Dimension {
                expected: self.dim(),
                got: z.len(),
            });
        }
        let mut out = self.log_norm.clone();
        let mut y = vec![0.0; self.dim()];
        for (c, l) in self.chol.iter().enumerate() {
            // Forward substitution: L·y = z − μ_c, so ‖y‖² is the Mahalanobis distance.
            let mut mahalanobis = 0.0;
            for i in 0..self.dim() {
                let mut s = z[i] - self.means[[c, i]];
                for (j, yj) in y.iter().enumerate().take(i) {
                    s -= l[[i, j]] * yj;
                }
                y[i] = s / l[[i, i]];
                mahalanobis += y[i] * y[i];
            }
            out[c] -= 0.5 * mahalanobis;
        }
        Ok(out)
    }

    /// PSG(z): the posterior over components at the model's temperature, normalised by
    /// log-sum-exp.
    pub fn posterior(&self, z: ArrayView1<f64>) -> Result<Array1<f64>, SymbolsError> {
        let log_joint = self.log_joint(z)? / self.temperature;
        Ok(softmax_log(&log_joint))
    }

    /// log p(z) under the mixture (log-sum-exp of the log-joints, no temperature): how
    /// familiar an image is next to the images the mixture was fitted to.
    pub fn log_likelihood(&self, z: ArrayView1<f64>) -> Result<f64, SymbolsError> {
        Ok(log_sum_exp(&self.log_joint(z)?))
    }

    /// log p(z) and whether it is under the model's familiarity floor.
    pub fn familiarity(&self, z: ArrayView1<f64>) -> Result<Familiarity, SymbolsError> {
        Ok(self.familiarity_of(&self.log_joint(z)?))
    }

    /// The log scores log(w_c·N(z; μ_c, Σ_c))/T, whose softmax is PSG(z), and z's
    /// familiarity, from one evaluation of the log-joints (what grounding needs for
    /// every image).
    pub fn log_scores_and_familiarity(
        &self,
        z: ArrayView1<f64>,
    ) -> Result<(Array1<f64>, Familiarity), SymbolsError> {
        let log_joint = self.log_joint(z)?;
        let familiarity = self.familiarity_of(&log_joint);
        Ok((log_joint / self.temperature, familiarity))
    }

    fn familiarity_of(&self, log_joint: &Array1<f64>) -> Familiarity {
        let log_likelihood = log_sum_exp(log_joint);
        Familiarity {
            log_likelihood,
            unfamiliar: self
                .log_likelihood_floor
                .is_some_and(|f| log_likelihood < f),
        }
    }

    /// PSG for every row of `points` (n × k).
    pub fn posteriors(&self, points: &Array2<f64>) -> Result<Array2<f64>, SymbolsError> {
        let mut out = Array2::zeros((points.nrows(), self.k()));
        for (i, row) in points.axis_iter(Axis(0)).enumerate() {
            out.row_mut(i).assign(&self.posterior(row)?);
        }
        Ok(out)
    }
}

/// log Σ exp(x), computed around the largest entry.
fn log_sum_exp(x: &Array1<f64>) -> f64 {
    let max = x.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    max + x.iter().map(|v| (v - max).exp()).sum::<f64>().ln()
}

/// exp(x − logsumexp(x)).
pub(crate) fn softmax_log(x: &Array1<f64>) -> Array1<f64> {
    let max = x.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let shifted = x.mapv(|v| (v - max).exp());
    let sum = shifted.sum();
    shifted / sum
}

/// The index of the largest entry (the last of equals; 0 for an empty vector): the
/// most probable state of a distribution.
pub fn argmax(v: ArrayView1<f64>) -> usize {
    v.iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))
        .map_or(0, |(i, _)| i)
}

/// The most probable component of each row of a posterior matrix.
pub fn argmax_rows(posteriors: &Array2<f64>) -> Vec<usize> {
    posteriors.axis_iter(Axis(0)).map(argmax).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn blobs() -> Array2<f64> {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let centres = [[0.0, 0.0, 0.0], [6.0, 0.0, 1.0], [0.0, 6.0, -1.0]];
        let mut v = Vec::new();
        for i in 0..300 {
            let c = centres[i % 3];
            for x in c {
                v.push(x + rng.gen_range(-1.0..1.0));
            }
        }
        Array2::from_shape_vec((300, 3), v).unwrap()
    }

    #[test]
    fn posterior_matches_linfa_and_is_near_one_hot_at_a_centre() {
        let points = blobs();
        let params = GmmParams::default();
        let model = fit_gmm(&points, 3, &params, 0).unwrap();
        let psg = Psg::new(&model).unwrap();
        // The same numbers through linfa's own predict_proba.
        let linfa_model =
            GaussianMixtureModel::params_with_rng(3, Xoshiro256Plus::seed_from_u64(0))
                .init_method(GmmInitMethod::KMeans)
                .reg_covariance(params.reg_covariance)
                .max_n_iterations(params.max_iterations)
                .tolerance(params.tolerance)
                .fit(&DatasetBase::from(points.clone()))
                .unwrap();
        let ours = psg.posteriors(&points).unwrap();
        let theirs = linfa_model.predict_proba(&points);
        let diff = (&ours - &theirs)
            .mapv(f64::abs)
            .fold(0.0f64, |a, b| a.max(*b));
        assert!(diff < 1e-9, "max difference {diff}");
        for c in 0..3 {
            let p = psg.posterior(ArrayView1::from(&model.means[c])).unwrap();
            assert!(p[c] > 0.999, "{p}");
            assert!((p.sum() - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn far_points_get_a_finite_distribution() {
        let model = fit_gmm(&blobs(), 3, &GmmParams::default(), 0).unwrap();
        let psg = Psg::new(&model).unwrap();
        let far = Array1::from(vec![1e6, -1e6, 1e6]);
        let log_joint = psg.log_joint(far.view()).unwrap();
        // Every component's density underflows to 0 in linear space ...
        assert!(log_joint.iter().all(|l| l.exp() == 0.0));
        // ... but the posterior is still a distribution.
        let p = psg.posterior(far.view()).unwrap();
        assert!(p.iter().all(|v| v.is_finite()));
        assert!((p.sum() - 1.0).abs() < 1e-12);
        // Between two components, the posterior splits between them.
        let mid = Array1::from_iter(
            model.means[1]
                .iter()
                .zip(&model.means[2])
                .map(|(a, b)| (a + b) / 2.0),
        );
        let p = psg.posterior(mid.view()).unwrap();
        let mut sorted = p.to_vec();
        sorted.sort_by(|a, b| b.total_cmp(a));
        assert!(sorted[1] > 0.01, "{p}");
    }

    #[test]
    fn bad_models_and_dimensions_are_errors() {
        let mut model = fit_gmm(&blobs(), 3, &GmmParams::default(), 0).unwrap();
        let psg = Psg::new(&model).unwrap();
        assert!(matches!(
            psg.posterior(Array1::zeros(2).view()),
            Err(SymbolsError::Dimension {
                expected: 3,
                got: 2
            })
        ));
        model.covariances[1][0][0] = -1.0;
        assert!(matches!(Psg::new(&model), Err(SymbolsError::BadGmm { .. })));
        model.weights[0] = 0.9;
        assert!(matches!(Psg::new(&model), Err(SymbolsError::BadGmm { .. })));
    }

    #[test]
    fn the_familiarity_floor_flags_the_least_likely_percent_and_far_points() {
        let points = blobs();
        let mut model = fit_gmm(&points, 3, &GmmParams::default(), 0).unwrap();
        let psg = Psg::new(&model).unwrap();
        assert!(
            !psg.familiarity(points.row(0)).unwrap().unfamiliar,
            "no floor: nothing is"
        );
        set_familiarity_floor(&mut model, &points).unwrap();
        let psg = Psg::new(&model).unwrap();
        let flagged = points
            .axis_iter(Axis(0))
            .filter(|z| psg.familiarity(*z).unwrap().unfamiliar)
            .count();
        assert_eq!(flagged, 3, "1 % of 300");
        let far = Array1::from(vec![40.0, -40.0, 40.0]);
        let f = psg.familiarity(far.view()).unwrap();
        assert!(f.unfamiliar && f.log_likelihood < model.log_likelihood_floor.unwrap());
    }

    #[test]
    fn the_fit_is_seeded() {
        let a = fit_gmm(&blobs(), 3, &GmmParams::default(), 5).unwrap();
        let b = fit_gmm(&blobs(), 3, &GmmParams::default(), 5).unwrap();
        assert_eq!(a, b);
    }
}
