//! The simulator's ground truth of every latent row, for the examples that measure
//! learned states against it (never read by a learning stage).

#![allow(dead_code)] // each example uses a part of it

use std::collections::HashMap;
use std::path::Path;

use unbolt_schemas::{GroundTruthRow, StepRow, Table, read_rows};

/// The four image states, in this order: aligned and clear, misaligned and clear,
/// aligned and blocked, misaligned and blocked.
pub const STATE_NAMES: [&str; 4] = [
    "aligned clear",
    "misaligned clear",
    "aligned blocked",
    "misaligned blocked",
];

/// One image's truth.
#[derive(Debug, Clone, Copy)]
pub struct Truth {
    /// Its state (an index of [`STATE_NAMES`]).
    pub state: usize,
    /// Tool-to-bolt misalignment in millimetres.
    pub misalignment_mm: f64,
}

/// The truth of every latent row whose image has a ground-truth row; none without
/// `dataset/ground_truth.parquet`.
pub fn true_states(run: &Path, row_of: &HashMap<u64, usize>) -> Vec<Option<Truth>> {
    let truth: HashMap<(String, u32), Truth> =
        read_rows::<GroundTruthRow>(&run.join(GroundTruthRow::PATH))
            .map(|rows| {
                rows.into_iter()
                    .map(|t| {
                        let state = 2 * usize::from(t.blocked) + usize::from(!t.aligned);
                        let truth = Truth {
                            state,
                            misalignment_mm: t.misalignment_mm,
                        };
                        ((t.episode_id, t.step), truth)
                    })
                    .collect()
            })
            .unwrap_or_default();
    let steps = read_rows::<StepRow>(&run.join(StepRow::PATH)).expect("dataset steps");
    let mut state_of = vec![None; row_of.len()];
    for s in &steps {
        if let Some(row) = s.image_id.and_then(|id| row_of.get(&id)) {
            state_of[*row] = truth.get(&(s.episode_id.clone(), s.step)).copied();
        }
    }
    state_of
}

/// The share of images whose cluster's most common true state is their own.
pub fn purity(labels: &[usize], truth: &[Option<Truth>]) -> f64 {
    let mut counts: HashMap<(usize, usize), usize> = HashMap::new();
    for (label, t) in labels.iter().zip(truth) {
        if let Some(t) = t {
            *counts.entry((*label, t.state)).or_default() += 1;
        }
    }
    let mut best: HashMap<usize, usize> = HashMap::new();
    for ((label, _), n) in &counts {
        let b = best.entry(*label).or_default();
        *b = (*b).max(*n);
    }
    best.values().sum::<usize>() as f64 / truth.iter().flatten().count().max(1) as f64
}
