//! A preview of the `cluster` stage's choice of k on a run directory that has been
//! through `embed`: K-means on μ for k = 2..=8, the incorrect-sequence rate and the
//! transition entropy of each k, the k each rule picks, and each k's purity against the
//! simulator's true states (aligned × blocked, or s-symbol).
//!
//! `cargo run --release -p unbolt-symbols --example k_sweep -- data/runs/default`

#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::collections::{BTreeMap, HashMap};
use std::path::PathBuf;

use ndarray::Array2;
use unbolt_schemas::{GroundTruthRow, LatentRow, StepRow, Table, read_rows};
use unbolt_symbols::{
    Successor, Transition, choose_k_by_entropy, choose_k_by_incorrect, sweep_with,
};

fn main() {
    let run = PathBuf::from(
        std::env::args()
            .nth(1)
            .unwrap_or_else(|| "data/runs/default".into()),
    );
    let latents =
        read_rows::<LatentRow>(&run.join(LatentRow::PATH)).expect("latents (run `unbolt embed`)");
    let steps = read_rows::<StepRow>(&run.join(StepRow::PATH)).expect("dataset steps");
    let dim = latents[0].mu.len();
    let point: HashMap<u64, usize> = latents
        .iter()
        .enumerate()
        .map(|(i, l)| (l.image_id, i))
        .collect();
    let points = Array2::from_shape_vec(
        (latents.len(), dim),
        latents
            .iter()
            .flat_map(|l| l.mu.iter().map(|v| f64::from(*v)))
            .collect(),
    )
    .unwrap();

    let mut by_episode: BTreeMap<&str, Vec<&StepRow>> = BTreeMap::new();
    for s in &steps {
        by_episode.entry(&s.episode_id).or_default().push(s);
    }
    let mut episodes = vec![0usize; latents.len()];
    let mut transitions = Vec::new();
    for (e, (_, mut ep)) in by_episode.into_iter().enumerate() {
        ep.sort_by_key(|s| s.step);
        for w in ep.windows(2) {
            let Some(from) = w[0].image_id.and_then(|id| point.get(&id).copied()) else {
                continue;
            };
            episodes[from] = e;
            let action = w[1].action.map_or(0, |p| p as u8);
            let to = match (
                w[1].image_id.and_then(|id| point.get(&id).copied()),
                w[1].symbol,
            ) {
                (Some(p), _) => Successor::Image(p),
                (None, Some(s)) => Successor::Symbol(s as u8),
                _ => continue,
            };
            transitions.push(Transition { from, action, to });
        }
    }
    let truth: HashMap<(String, u32), String> =
        read_rows::<GroundTruthRow>(&run.join(GroundTruthRow::PATH))
            .map(|rows| {
                rows.into_iter()
                    .map(|t| {
                        (
                            (t.episode_id.clone(), t.step),
                            format!("{}{}", t.aligned as u8, t.blocked as u8),
                        )
                    })
                    .collect()
            })
            .unwrap_or_default();
    let state_of: Vec<Option<String>> = {
        let mut v = vec![None; latents.len()];
        for s in &steps {
            if let Some(p) = s.image_id.and_then(|id| point.get(&id)) {
                v[*p] = truth.get(&(s.episode_id.clone(), s.step)).cloned();
            }
        }
        v
    };

    println!(
        "{:>3} {:>12} {:>10} {:>10} {:>9}",
        "k", "inertia", "incorrect", "entropy", "purity"
    );
    // One K-means per k: the sweep hands each fit over for the purity.
    let rows = sweep_with(&points, &episodes, &transitions, 2..=8, 0, |r, fit| {
        let mut counts: HashMap<(usize, &str), usize> = HashMap::new();
        for (label, state) in fit.labels.iter().zip(&state_of) {
            if let Some(s) = state {
                *counts.entry((*label, s.as_str())).or_default() += 1;
            }
        }
        let mut best: HashMap<usize, usize> = HashMap::new();
        for ((label, _), n) in &counts {
            let b = best.entry(*label).or_default();
            *b = (*b).max(*n);
        }
        let purity =
            best.values().sum::<usize>() as f64 / state_of.iter().flatten().count().max(1) as f64;
        println!(
            "{:>3} {:>12.1} {:>9.1}% {:>10.3} {:>9.3}",
            r.k,
            r.inertia,
            100.0 * r.incorrect_rate,
            r.transition_entropy,
            purity
        );
    })
    .unwrap();
    for threshold in [0.05, 0.1, 0.2, 0.4] {
        println!(
            "threshold {threshold}: incorrect-sequence rule k = {:?}, entropy rule k = {:?}",
            choose_k_by_incorrect(&rows, threshold),
            choose_k_by_entropy(&rows, threshold)
        );
    }
}
