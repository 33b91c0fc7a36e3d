//! One step of the filter: the prediction of where a primitive took the state (with the
//! rule for ⊥), the correction by what was observed, and the record of the update.

use ndarray::{Array1, ArrayView1, ArrayView2};
use unbolt_run::Checked;

use crate::params::{BeliefMode, BeliefParams, BottomRule};

/// A filter that cannot be made for the state space it is given.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("belief filter: {0}")]
pub struct FilterError(String);

/// The filter over a state space whose first `k` states are the image states (the
/// clusters), with their prior π.
#[derive(Debug, Clone)]
pub struct Filter {
    params: BeliefParams,
    k: usize,
    bottom: usize,
    /// π over every state: the clusters' prior, 0 on the symbolic states and ⊥.
    prior: Array1<f64>,
}

/// One update of the belief, as a person inspects it.
#[derive(Debug, Clone, PartialEq)]
pub struct Update {
    /// The filter's prediction b·P^a over every state (⊥ resolved by the rule).
    pub prediction: Array1<f64>,
    /// The observation's likelihood over every state, normalised to sum to 1 (an
    /// image's on the clusters, a symbol's one-hot).
    pub likelihood: Array1<f64>,
    /// The belief after the observation: what the episode plans from.
    pub posterior: Array1<f64>,
}

impl Filter {
    /// A filter over `states` states, ⊥ at `bottom`, the first `cluster_prior.len()` of
    /// them image states with that prior (normalised here; every entry must be > 0).
    pub fn new(
        params: &Checked<BeliefParams>,
        cluster_prior: &[f64],
        states: usize,
        bottom: usize,
    ) -> Result<Self, FilterError> {
        let k = cluster_prior.len();
        if k == 0 || k > states || bottom >= states || bottom < k {
            return Err(FilterError(format!(
                "{k} image states and ⊥ at {bottom} do not fit a space of {states} states"
            )));
        }
        if let Some(p) = cluster_prior.iter().find(|p| !(p.is_finite() && **p > 0.0)) {
            return Err(FilterError(format!(
                "the image states' prior must be positive, got {p}"
            )));
        }
        let total: f64 = cluster_prior.iter().sum();
        let mut prior = Array1::zeros(states);
        for (c, p) in cluster_prior.iter().enumerate() {
            prior[c] = p / total;
        }
        Ok(Self {
            params: **params,
            k,
            bottom,
            prior,
        })
    }

    /// Whether the episode plans from the filter's posterior (else from the last
    /// observation).
    pub fn filters(&self) -> bool {
        self.params.mode == BeliefMode::Filter
    }

    /// Where `transition` (P^a, states × states) takes `belief`: Σ_s P^a(s' | s) b(s),
    /// the mass a row sends to ⊥ resolved by `execute.belief.bottom` (kept on its own
    /// state, or spread by the prior). Mass already on ⊥ stays there.
    pub fn predict(
        &self,
        belief: ArrayView1<f64>,
        transition: ArrayView2<f64>,
    ) -> Result<Array1<f64>, FilterError> {
        let n = self.prior.len();
        if belief.len() != n || transition.dim() != (n, n) {
            return Err(FilterError(format!(
                "a belief over {} states and a {}×{} transition matrix in a space of {n} states",
                belief.len(),
                transition.nrows(),
                transition.ncols()
            )));
        }
        let mut predicted = Array1::zeros(n);
        for (i, b) in belief.iter().enumerate().filter(|(_, b)| **b > 0.0) {
            let row = transition.row(i);
            predicted.scaled_add(*b, &row);
            if i == self.bottom {
                continue;
            }
            let lost = b * row[self.bottom];
            predicted[self.bottom] -= lost;
            match self.params.bottom {
                BottomRule::Stay => predicted[i] += lost,
                BottomRule::Prior => predicted.scaled_add(lost, &self.prior),
            }
        }
        predicted.mapv_inplace(|v: f64| v.max(0.0));
        Ok(predicted)
    }

    /// The correction by an image grounded as `psg` (the calibrated PSG over every
    /// state, mass on the clusters alone). The likelihood is PSG / π on the clusters,
    /// raised to `execute.belief.unfamiliar_weight` for an unfamiliar image; the prior
    /// τ·prediction + (1 − τ)·π, on the clusters (an image is never s1, s2 or ⊥). When
    /// the product has no mass (τ = 1 and a prediction off the clusters), the posterior
    /// is the PSG.
    pub fn image(&self, prediction: Array1<f64>, psg: ArrayView1<f64>, unfamiliar: bool) -> Update {
        let weight = if unfamiliar {
            self.params.unfamiliar_weight
        } else {
            1.0
        };
        let mut likelihood = Array1::zeros(self.prior.len());
        for c in 0..self.k.min(psg.len()) {
            likelihood[c] = (psg[c] / self.prior[c]).powf(weight);
        }
        let trust = self.params.trust;
        let mut posterior = Array1::zeros(self.prior.len());
        for c in 0..self.k {
            let prior = trust * prediction[c] + (1.0 - trust) * self.prior[c];
            posterior[c] = likelihood[c] * prior;
        }
        // In last-image mode the posterior is the observation as it is, to the bit.
        let posterior = match (self.filters(), posterior.sum()) {
            (false, _) => psg.to_owned(),
            (true, total) if total.is_finite() && total > 0.0 => posterior / total,
            _ => normalised(psg.to_owned()),
        };
        Update {
            prediction,
            likelihood: normalised(likelihood),
            posterior,
        }
    }

    /// The correction by a symbolic state read exactly (s1, s2): the posterior is that
    /// state.
    pub fn symbol(&self, prediction: Array1<f64>, state: usize) -> Update {
        let mut exact = Array1::zeros(self.prior.len());
        if let Some(v) = exact.get_mut(state) {
            *v = 1.0;
        }
        Update {
            prediction,
            likelihood: exact.clone(),
            posterior: exact,
        }
    }
}

/// `v` scaled to sum to 1 (as it is when it sums to 0).
fn normalised(v: Array1<f64>) -> Array1<f64> {
    let total = v.sum();
    if total.is_finite() && total > 0.0 {
        v / total
    } else {
        v
    }
}

/// The entropy of a distribution in bits (0 for one-hot; log2 of the number of states
/// for a uniform one).
pub fn entropy_bits(p: ArrayView1<f64>) -> f64 {
    let bits = -p
        .iter()
        .filter(|v| **v > 0.0)
        .map(|v| v * v.log2())
        .sum::<f64>();
    // A one-hot distribution sums to -0.0, and rounding can leave a little below 0.
    if bits > 0.0 { bits } else { 0.0 }
}

#[cfg(test)]
#[path = "filter_tests.rs"]
mod tests;
