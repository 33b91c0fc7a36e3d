//! The model one episode plans with: the learned P^a, updated by what the episode has
//! shown (a count-based posterior, `execute.experience_weight`).

use ndarray::{Array1, Array2};
use unbolt_schemas::Primitive;

/// The learned P^a, updated with what this episode has shown (`execute.experience_weight`):
/// row i of action a is (P^a[i] + w·n^a[i]) / (1 + w·Σ n^a[i]), where n^a[i, j] sums
/// belief(i) before a × observed(j) after it over the episode's steps.
pub(crate) struct EpisodeModel {
    learned: Vec<(Primitive, Array2<f64>)>,
    counts: Vec<Array2<f64>>,
    current: Vec<(Primitive, Array2<f64>)>,
    weight: f64,
}

impl EpisodeModel {
    pub(crate) fn new(learned: Vec<(Primitive, &Array2<f64>)>, weight: f64) -> Self {
        let learned: Vec<(Primitive, Array2<f64>)> =
            learned.into_iter().map(|(a, p)| (a, p.clone())).collect();
        Self {
            counts: learned
                .iter()
                .map(|(_, p)| Array2::zeros(p.dim()))
                .collect(),
            current: learned.clone(),
            learned,
            weight,
        }
    }

    /// Whether what the episode shows changes the model (a weight above 0).
    pub(crate) fn learns(&self) -> bool {
        self.weight > 0.0
    }

    pub(crate) fn transitions(&self) -> Vec<(Primitive, &Array2<f64>)> {
        self.current.iter().map(|(a, p)| (*a, p)).collect()
    }

    /// The current P^a of one primitive.
    pub(crate) fn transition(&self, action: Primitive) -> Option<&Array2<f64>> {
        self.current
            .iter()
            .find(|(a, _)| *a == action)
            .map(|(_, p)| p)
    }

    /// Counts `action` from `before` to `after` and updates that action's rows.
    pub(crate) fn observe(&mut self, action: Primitive, before: &Array1<f64>, after: &Array1<f64>) {
        let Some(a) = self.learned.iter().position(|(p, _)| *p == action) else {
            return;
        };
        if self.weight <= 0.0 || before.len() != after.len() || after.sum() <= 0.0 {
            return;
        }
        let (n, learned, current) = (
            &mut self.counts[a],
            &self.learned[a].1,
            &mut self.current[a].1,
        );
        for (i, b) in before.iter().enumerate().filter(|(_, b)| **b > 0.0) {
            n.row_mut(i).scaled_add(*b, after);
            let total = 1.0 + self.weight * n.row(i).sum();
            let row = (&learned.row(i) + &(self.weight * &n.row(i))) / total;
            current.row_mut(i).assign(&row);
        }
    }
}
