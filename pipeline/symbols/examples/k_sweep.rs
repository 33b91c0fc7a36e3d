//! A preview of the `cluster` stage's choice of k on a run directory that has been
//! through `embed`: K-means on μ for k = 2..=8, the incorrect-sequence rate and the
//! transition entropy of each k, the k each rule picks, and each k's purity against the
//! simulator's true states (aligned × blocked, or s-symbol).
//!
//! `cargo run --release -p unbolt-symbols --example k_sweep -- data/runs/default`

#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

#[path = "common/truth.rs"]
mod truth;

use std::path::PathBuf;

use truth::{purity, true_states};
use unbolt_schemas::{LatentRow, StepRow, Table};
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
