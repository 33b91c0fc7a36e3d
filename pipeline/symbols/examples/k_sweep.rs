//! A preview of the `cluster` stage's choice of k on a run directory that has been
//! through `embed`: K-means on μ for k = 2..=8, the incorrect-sequence rate and the
//! transition entropy of each k, the k each rule picks, and each k's purity against the
//! simulator's true states (aligned × blocked, or s-symbol).
//!
//! `cargo run --release -p unbolt-symbols --example k_sweep -- data/runs/default`

#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use unbolt_schemas::{GroundTruthRow, LatentRow, StepRow, Table, read_rows};
use unbolt_symbols::{SweepInputs, choose_k_by_entropy, choose_k_by_incorrect, sweep_with};

fn main() {
    let run = PathBuf::from(
        std::env::args()
            .nth(1)
            .unwrap_or_else(|| "data/runs/default".into()),
    );
    let inputs = SweepInputs::load(&run.join(LatentRow::PATH), &run.join(StepRow::PATH))
        .expect("latents and steps (run `unbolt embed`)");
    let state_of = true_states(&run, &inputs.latents.row_of);

    println!(
        "{:>3} {:>12} {:>10} {:>10} {:>9}",
        "k", "inertia", "incorrect", "entropy", "purity"
    );
    // One K-means per k: the sweep hands each fit over for the purity.
    let points = &inputs.latents.points;
    let rows = sweep_with(
        points,
        &inputs.episode_of,
        &inputs.transitions,
        2..=8,
        0,
        |r, fit| {
            println!(
                "{:>3} {:>12.1} {:>9.1}% {:>10.3} {:>9.3}",
                r.k,
                r.inertia,
                100.0 * r.incorrect_rate,
                r.transition_entropy,
                purity(fit.labels.as_slice().unwrap(), &state_of)
            );
        },
    )
    .unwrap();
    for threshold in [0.05, 0.1, 0.2, 0.4] {
        println!(
            "threshold {threshold}: incorrect-sequence rule k = {:?}, entropy rule k = {:?}",
            choose_k_by_incorrect(&rows, threshold),
            choose_k_by_entropy(&rows, threshold)
        );
    }
}

/// The true state ("aligned blocked" as two digits) of every latent row whose image has a
/// ground-truth row; none without `dataset/ground_truth.parquet`.
fn true_states(run: &Path, row_of: &HashMap<u64, usize>) -> Vec<Option<String>> {
    let truth: HashMap<(String, u32), String> =
        read_rows::<GroundTruthRow>(&run.join(GroundTruthRow::PATH))
            .map(|rows| {
                rows.into_iter()
                    .map(|t| {
                        let state = format!("{}{}", t.aligned as u8, t.blocked as u8);
                        ((t.episode_id, t.step), state)
                    })
                    .collect()
            })
            .unwrap_or_default();
    let steps = read_rows::<StepRow>(&run.join(StepRow::PATH)).expect("dataset steps");
    let mut state_of = vec![None; row_of.len()];
    for s in &steps {
        if let Some(row) = s.image_id.and_then(|id| row_of.get(&id)) {
            state_of[*row] = truth.get(&(s.episode_id.clone(), s.step)).cloned();
        }
    }
    state_of
}

/// The share of images whose cluster's most common true state is their own.
fn purity(labels: &[usize], state_of: &[Option<String>]) -> f64 {
    let mut counts: HashMap<(usize, &str), usize> = HashMap::new();
    for (label, state) in labels.iter().zip(state_of) {
        if let Some(s) = state {
            *counts.entry((*label, s.as_str())).or_default() += 1;
        }
    }
    let mut best: HashMap<usize, usize> = HashMap::new();
    for ((label, _), n) in &counts {
        let b = best.entry(*label).or_default();
        *b = (*b).max(*n);
    }
    best.values().sum::<usize>() as f64 / state_of.iter().flatten().count().max(1) as f64
}
