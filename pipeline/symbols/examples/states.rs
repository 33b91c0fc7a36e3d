//! A diagnosis of the learned states, kept as a command: how well the learned states match the
//! simulator's true states on a run directory that has been through `embed`.
//!
//! 1. how well μ separates each pair of true states (an LDA probe per pair, balanced
//!    accuracy on held-out demonstrations) — the ceiling any grounding on μ can reach;
//! 2. what each rule picks (the paper's incorrect-sequence rule, the transition-entropy
//!    rule, state discovery by distinguishable classes) and the purity it reaches, the
//!    discovery also with retried demonstrations dropped;
//! 3. the calibration of each rule's grounding on held-out demonstrations (5 folds:
//!    states learned on four, the fifth grounded), through the state → true-state map
//!    of the training folds: expected calibration error, NLL of the true state, mean
//!    top PSG overall and near the Insert tolerance (1–2 mm), the share grounded in the
//!    right true state, and a reliability diagram.
//!
//! `cargo run --release -p unbolt-symbols --example states -- RUN_DIR [reliability.png]`
//! (`DISTINGUISHABLE=0.65` sets the discovery's separation threshold).

#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

#[path = "common/truth.rs"]
mod truth;

use std::path::PathBuf;

use ndarray::{Array2, Axis};
use truth::{STATE_NAMES, Truth, purity, true_states};
use unbolt_schemas::{LatentRow, StepRow, Table};
use unbolt_symbols::{
    DiscoveryParams, GmmModel, GmmParams, Psg, Series, SweepInputs, argmax, argmax_rows,
    balanced_accuracy, choose_k_by_entropy, choose_k_by_incorrect, discover, episode_folds,
    fit_gmm, heldout_log_joints, plot_lines, predictions, sweep,
};

const FOLDS: usize = 5;
const BINS: usize = 10;

fn main() {
    let mut args = std::env::args().skip(1);
    let run = PathBuf::from(args.next().unwrap_or_else(|| "data/runs/default".into()));
    let plot = args.next().map(PathBuf::from);
    let inputs = SweepInputs::load(&run.join(LatentRow::PATH), &run.join(StepRow::PATH))
        .expect("latents and steps (run `unbolt embed`)");
    let truth = true_states(&run, &inputs.latents.row_of);
    assert!(
        truth.iter().all(Option::is_some),
        "every image needs a ground-truth row (dataset/ground_truth.parquet)"
    );
    let truth: Vec<Truth> = truth.into_iter().flatten().collect();
    probes(&inputs, &truth);
    let rules = rules(&inputs, &truth);
    let mut series = vec![Series {
        name: "perfect calibration".into(),
        points: vec![(0.0, 0.0), (1.0, 1.0)],
    }];
    println!("\n## Calibration on held-out demonstrations ({FOLDS} folds)\n");
    println!("| grounding | ECE | NLL (nats) | mean top PSG | near tolerance | accuracy |");
    println!("| --- | --- | --- | --- | --- | --- |");
    for (name, learn) in [
        (
            format!("paper rule (k = {}, full-covariance GMM)", rules.k_paper),
            Learner::Gmm(rules.k_paper),
        ),
        (
            "distinguishable classes (LDA + temperature)".to_owned(),
            Learner::Discovery,
        ),
    ] {
        let c = calibration(&inputs, &truth, learn);
        println!(
            "| {name} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} |",
            c.ece, c.nll, c.mean_top, c.mean_top_near, c.accuracy
        );
        let [all, far] = c.familiarity.counts;
        println!(
            "|   unfamiliar (log-likelihood under the training 1st percentile): {} of {} held-out images ({} of them grounded right); far-misaligned clear images: {} of {} unfamiliar, {} grounded right | | | | | |",
            all.1, all.0, all.3, far.1, far.0, far.2
        );
        series.push(Series {
            name,
            points: c.reliability,
        });
    }
    if let Some(path) = plot {
        plot_lines(
            &path,
            "PSG reliability on held-out demonstrations",
            ("top PSG (confidence)", "share grounded in the true state"),
            None,
            1.0,
            &series,
        )
        .unwrap();
        println!("\nreliability diagram: {}", path.display());
    }
}

/// The discovery's parameters: the defaults, with the separation threshold from
/// `DISTINGUISHABLE` when set (to measure how the choice moves with it).
fn discovery_params() -> DiscoveryParams {
    let mut p = DiscoveryParams::default();
    if let Ok(v) = std::env::var("DISTINGUISHABLE") {
        p.distinguishable = v.parse().expect("DISTINGUISHABLE: a number in [0.5, 1]");
    }
    p
}

/// 1: an LDA probe per pair of true states.
fn probes(inputs: &SweepInputs, truth: &[Truth]) {
    println!("## How well μ separates the true states (LDA, held-out demonstrations)\n");
    println!("| pair | images | balanced accuracy |");
    println!("| --- | --- | --- |");
    let folds = episode_folds(&inputs.episode_of, FOLDS);
    for (a, name_a) in STATE_NAMES.iter().enumerate() {
        for (b, name_b) in STATE_NAMES.iter().enumerate().skip(a + 1) {
            let rows: Vec<usize> = (0..truth.len())
                .filter(|&i| truth[i].state == a || truth[i].state == b)
                .collect();
            let labels: Vec<usize> = rows
                .iter()
                .map(|&i| usize::from(truth[i].state == b))
                .collect();
            let fold: Vec<usize> = rows.iter().map(|&i| folds[i]).collect();
            let points = inputs.latents.points.select(Axis(0), &rows);
            let acc = heldout_log_joints(&points, &labels, 2, &fold)
                .unwrap()
                .map_or(f64::NAN, |lj| {
                    balanced_accuracy(&labels, &predictions(&lj), 2)
                });
            println!("| {name_a} / {name_b} | {} | {acc:.3} |", rows.len());
        }
    }
}

struct Rules {
    k_paper: usize,
}

/// 2: each rule's choice and purity.
fn rules(inputs: &SweepInputs, truth: &[Truth]) -> Rules {
    let points = &inputs.latents.points;
    let rows = sweep(points, &inputs.episode_of, &inputs.transitions, 2..=8, 0).unwrap();
    let k_paper = choose_k_by_incorrect(&rows, 0.2).unwrap_or(2);
    let k_entropy = choose_k_by_entropy(&rows, 0.2).unwrap_or(2);
    println!("\n## The rules (purity of the grounding's most probable state, all images)\n");
    println!("| rule | k | purity |");
    println!("| --- | --- | --- |");
    for (name, k) in [
        ("incorrect sequences (paper)", k_paper),
        ("transition entropy", k_entropy),
    ] {
        let gmm = fit_gmm(points, k, &GmmParams::default(), 0).unwrap();
        println!(
            "| {name} | {k} | {:.3} |",
            grounding_purity(&gmm, points, truth)
        );
    }
    let all: Vec<usize> = (0..truth.len()).collect();
    let retried: Vec<usize> = all
        .iter()
        .copied()
        .filter(|&i| !has_retry(&inputs.classes[i]))
        .collect();
    for (name, rows) in [
        ("distinguishable classes", all),
        ("  … retried demonstrations' images dropped", retried),
    ] {
        let pts = points.select(Axis(0), &rows);
        let eps: Vec<usize> = rows.iter().map(|&i| inputs.episode_of[i]).collect();
        let classes: Vec<String> = rows.iter().map(|&i| inputs.classes[i].clone()).collect();
        let found = discover(&pts, &eps, &classes, &discovery_params()).unwrap();
        let d = &found.report;
        println!(
            "| {name} | {} | {:.3} |",
            d.states.len(),
            grounding_purity(&found.gmm, points, truth)
        );
        println!(
            "|   states {:?}, min separation {:.3}, temperature {:.2}, held-out {} | | |",
            d.states,
            d.min_separation,
            d.temperature,
            d.heldout.map_or("not measured".into(), |h| format!(
                "NLL {:.3} → {:.3}, accuracy {:.3}",
                h.nll[0], h.nll[1], h.accuracy
            )),
        );
    }
    Rules { k_paper }
}

/// Whether a class repeats a primitive (a retried Mate or Push: MMID, PPID, …).
fn has_retry(class: &str) -> bool {
    class.as_bytes().windows(2).any(|w| w[0] == w[1])
}

fn grounding_purity(gmm: &GmmModel, points: &Array2<f64>, truth: &[Truth]) -> f64 {
    let labels = argmax_rows(&Psg::new(gmm).unwrap().posteriors(points).unwrap());
    purity(
        &labels,
        &truth.iter().copied().map(Some).collect::<Vec<_>>(),
    )
}

#[derive(Clone, Copy)]
enum Learner {
    Gmm(usize),
    Discovery,
}

struct Calibration {
    ece: f64,
    nll: f64,
    mean_top: f64,
    mean_top_near: f64,
    /// Share of held-out images whose most probable true state (through the map) is theirs.
    accuracy: f64,
    familiarity: Familiarity,
    reliability: Vec<(f64, f64)>,
}

/// 3: states learned on the other folds, each held-out image grounded, its PSG summed
/// per true state through the training images' state → true-state majority map.
fn calibration(inputs: &SweepInputs, truth: &[Truth], learner: Learner) -> Calibration {
    let points = &inputs.latents.points;
    let folds = episode_folds(&inputs.episode_of, FOLDS);
    // (confidence, correct, p of the true state, near tolerance)
    let mut graded: Vec<(f64, bool, f64, bool)> = Vec::new();
    let mut familiarity = Familiarity::default();
    for f in 0..FOLDS {
        let (train, test): (Vec<usize>, Vec<usize>) =
            (0..truth.len()).partition(|&i| folds[i] != f);
        let pts = points.select(Axis(0), &train);
        let gmm = match learner {
            Learner::Gmm(k) => fit_gmm(&pts, k, &GmmParams::default(), 0).unwrap(),
            Learner::Discovery => {
                let eps: Vec<usize> = train.iter().map(|&i| inputs.episode_of[i]).collect();
                let classes: Vec<String> =
                    train.iter().map(|&i| inputs.classes[i].clone()).collect();
                discover(&pts, &eps, &classes, &discovery_params())
                    .unwrap()
                    .gmm
            }
        };
        let psg = Psg::new(&gmm).unwrap();
        let map = state_map(&psg.posteriors(&pts).unwrap(), &train, truth, psg.k());
        let floor = familiarity_floor(&psg, &pts);
        for &i in &test {
            let p = psg.posterior(points.row(i)).unwrap();
            let mut per_true = [0.0; 4];
            for (s, v) in p.iter().enumerate() {
                per_true[map[s]] += v;
            }
            let best = argmax(ndarray::ArrayView1::from(&per_true));
            let t = truth[i];
            let near = (1.0..=2.0).contains(&t.misalignment_mm);
            graded.push((per_true[best], best == t.state, per_true[t.state], near));
            let unfamiliar = psg.log_likelihood(points.row(i)).unwrap() < floor;
            let far = t.state == 1 && t.misalignment_mm > 5.0;
            familiarity.count(unfamiliar, far, best == t.state);
        }
    }
    let n = graded.len() as f64;
    let mut bins = vec![(0.0, 0.0, 0usize); BINS];
    for (conf, correct, ..) in &graded {
        let b = ((conf * BINS as f64) as usize).min(BINS - 1);
        bins[b].0 += conf;
        bins[b].1 += f64::from(u8::from(*correct));
        bins[b].2 += 1;
    }
    let ece = bins
        .iter()
        .filter(|b| b.2 > 0)
        .map(|b| (b.0 - b.1).abs() / n)
        .sum();
    let near: Vec<f64> = graded.iter().filter(|g| g.3).map(|g| g.0).collect();
    Calibration {
        ece,
        nll: graded.iter().map(|g| -g.2.max(1e-12).ln()).sum::<f64>() / n,
        mean_top: graded.iter().map(|g| g.0).sum::<f64>() / n,
        mean_top_near: near.iter().sum::<f64>() / near.len().max(1) as f64,
        accuracy: graded.iter().filter(|g| g.1).count() as f64 / n,
        familiarity,
        reliability: bins
            .iter()
            .filter(|b| b.2 > 0)
            .map(|b| (b.0 / b.2 as f64, b.1 / b.2 as f64))
            .collect(),
    }
}

/// Held-out images below the familiarity floor, overall and among the clear images
/// misaligned by more than 5 mm (which the expert never lets happen, but a Push that
/// disturbs the tool does), with how many of each were grounded right.
#[derive(Default)]
struct Familiarity {
    /// [all, far-misaligned clear] × (images, unfamiliar, right, right among unfamiliar)
    counts: [(usize, usize, usize, usize); 2],
}

impl Familiarity {
    fn count(&mut self, unfamiliar: bool, far: bool, right: bool) {
        for (i, c) in self.counts.iter_mut().enumerate() {
            if i == 1 && !far {
                continue;
            }
            c.0 += 1;
            c.1 += usize::from(unfamiliar);
            c.2 += usize::from(right);
            c.3 += usize::from(unfamiliar && right);
        }
    }
}

/// The 1st percentile of the training images' log-likelihood under the mixture: the
/// floor under which an image counts as unfamiliar.
fn familiarity_floor(psg: &Psg, points: &Array2<f64>) -> f64 {
    let mut ll: Vec<f64> = points
        .axis_iter(Axis(0))
        .map(|r| psg.log_likelihood(r).unwrap())
        .collect();
    ll.sort_by(f64::total_cmp);
    ll[ll.len() / 100]
}

/// The true state most of a state's training images have (the audit's map).
fn state_map(posteriors: &Array2<f64>, rows: &[usize], truth: &[Truth], k: usize) -> Vec<usize> {
    let mut counts = vec![[0usize; 4]; k];
    for (r, &i) in posteriors.axis_iter(Axis(0)).zip(rows) {
        counts[argmax(r)][truth[i].state] += 1;
    }
    counts
        .iter()
        .map(|c| argmax(ndarray::ArrayView1::from(&c.map(|v| v as f64))))
        .collect()
}
