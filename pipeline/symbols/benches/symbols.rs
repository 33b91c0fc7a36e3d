//! The symbolic stages at scale: the k sweep (K-means with 10 restarts — on a sample of
//! 10 000 points when there are more — and both scores
//! for k = 2..=8) on 10 000 and 100 000 synthetic 64-D latents, and the per-call latency
//! of PSG (GMM posterior of one latent), of one prediction S·P^a, and of planning by
//! depth in each mode (goal set unreachable, so every depth is searched in full).
//!
//! `cargo bench -p unbolt-symbols --bench symbols`

#![allow(missing_docs, clippy::unwrap_used)]

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use linfa::prelude::*;
use linfa_clustering::KMeans;
use ndarray::{Array1, Array2};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_xoshiro::Xoshiro256Plus;
use unbolt_run::Check;
use unbolt_schemas::Vocabulary;
use unbolt_schemas::{Primitive, Symbol};
use unbolt_symbols::{
    DemoStep, GmmParams, Matrices, Observed, PlannerParams, Psg, SearchMode, Successor, SweepRow,
    Transition, build_matrices, choose_k_by_entropy, choose_k_by_incorrect, fit_gmm, kmeans, plan,
    predict, sweep,
};

const DIM: usize = 64;

/// `n` latents around four centres (two images per demonstration), with their
/// demonstrations and transitions.
fn latents(n: usize) -> (Array2<f64>, Vec<usize>, Vec<Transition>) {
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let centres: Vec<Vec<f64>> = (0..4)
        .map(|_| (0..DIM).map(|_| rng.gen_range(-3.0..3.0)).collect())
        .collect();
    let mut v = Vec::with_capacity(n * DIM);
    for i in 0..n {
        v.extend(centres[i % 4].iter().map(|c| c + rng.gen_range(-1.0..1.0)));
    }
    let episodes = (0..n).map(|i| i / 2).collect();
    let transitions = (0..n / 2)
        .map(|e| Transition {
            from: 2 * e,
            action: 1,
            to: Successor::Image(2 * e + 1),
        })
        .collect();
    (
        Array2::from_shape_vec((n, DIM), v).unwrap(),
        episodes,
        transitions,
    )
}

fn bench_sweep(c: &mut Criterion) {
    let mut group = c.benchmark_group("k_sweep_2_to_8");
    group.sample_size(10);
    let (points, episodes, transitions) = latents(10_000);
    group.bench_function(BenchmarkId::from_parameter(10_000), |b| {
        b.iter(|| sweep(&points, &episodes, &transitions, 2..=8, 0).unwrap())
    });
    group.finish();
    // At 100 000 latents one sweep takes seconds, so criterion's ten samples would take
    // minutes: timed once instead, and only when criterion's name filter (the first
    // argument that is not a flag) selects it. `…/100000/all-restarts` times the sweep
    // as it was before the restarts ran on a sample (every restart on all points, about
    // three minutes on two cores) and compares the two; it runs only when named.
    const LARGE: &str = "k_sweep_2_to_8/100000";
    const BEFORE: &str = "k_sweep_2_to_8/100000/all-restarts";
    if !(selected(LARGE) || named(BEFORE)) {
        return;
    }
    let (points, episodes, transitions) = latents(100_000);
    let t = std::time::Instant::now();
    let rows = sweep(&points, &episodes, &transitions, 2..=8, 0).unwrap();
    eprintln!("{LARGE}: one run {:.1} s", t.elapsed().as_secs_f64());
    if !named(BEFORE) {
        return;
    }
    let t = std::time::Instant::now();
    let before: Vec<(usize, f64, Array1<usize>)> = (2..=8)
        .map(|k| {
            let model = KMeans::params_with_rng(k, Xoshiro256Plus::seed_from_u64(0))
                .n_runs(10)
                .max_n_iterations(300)
                .tolerance(1e-6)
                .fit(&DatasetBase::from(points.view()))
                .unwrap();
            (k, model.inertia(), model.predict(&points))
        })
        .collect();
    eprintln!("{BEFORE}: one run {:.1} s", t.elapsed().as_secs_f64());
    let threshold = 0.2;
    for ((k, inertia, labels), row) in before.iter().zip(&rows) {
        let now = kmeans(&points, *k, 0).unwrap().labels;
        eprintln!(
            "k = {k}: inertia {inertia:.4} before, {:.4} now ({:+.3} %); labels agree up to permutation on {:.2} % of points",
            row.inertia,
            100.0 * (row.inertia - inertia) / inertia,
            100.0 * agreement(labels, &now)
        );
    }
    let rows_before: Vec<SweepRow> = before
        .iter()
        .map(|(k, inertia, labels)| SweepRow {
            k: *k,
            inertia: *inertia,
            incorrect: 0,
            incorrect_rate: unbolt_symbols::incorrect_sequences(labels, &episodes) as f64
                / unbolt_symbols::demonstrations(&episodes) as f64,
            transition_entropy: unbolt_symbols::transition_entropy(labels, &transitions),
        })
        .collect();
    eprintln!(
        "chosen k (incorrect sequences, transition entropy): before {:?}, {:?}; now {:?}, {:?}",
        choose_k_by_incorrect(&rows_before, threshold),
        choose_k_by_entropy(&rows_before, threshold),
        choose_k_by_incorrect(&rows, threshold),
        choose_k_by_entropy(&rows, threshold)
    );
}

/// The share of points whose label in `b` is the one most of `a`'s cluster got (labels
/// equal up to a permutation give 1).
fn agreement(a: &Array1<usize>, b: &Array1<usize>) -> f64 {
    let mut counts = std::collections::HashMap::<(usize, usize), usize>::new();
    for (x, y) in a.iter().zip(b) {
        *counts.entry((*x, *y)).or_default() += 1;
    }
    let mut best = std::collections::HashMap::<usize, usize>::new();
    for ((x, _), n) in &counts {
        let e = best.entry(*x).or_default();
        *e = (*e).max(*n);
    }
    best.values().sum::<usize>() as f64 / a.len() as f64
}

/// Whether criterion's name filter names `name` exactly (for the timings that run only
/// on request).
fn named(name: &str) -> bool {
    std::env::args()
        .skip(1)
        .find(|a| !a.starts_with('-'))
        .is_some_and(|filter| filter == name)
}

/// Whether criterion's name filter (the first argument that is not a flag) selects the
/// benchmark `name`, for the timings taken outside criterion.
fn selected(name: &str) -> bool {
    std::env::args()
        .skip(1)
        .find(|a| !a.starts_with('-'))
        .is_none_or(|filter| name.contains(filter.as_str()))
}

fn bench_psg_and_predict(c: &mut Criterion) {
    let (points, ..) = latents(4_000);
    let gmm = fit_gmm(&points, 4, &GmmParams::default(), 0).unwrap();
    let psg = Psg::new(&gmm).unwrap();
    let z = points.row(7).to_owned();
    c.bench_function("psg_one_latent_k4_64d", |b| {
        b.iter(|| psg.posterior(z.view()).unwrap())
    });
    let m = matrices();
    let p = &m.actions[&Primitive::Mate].p;
    let s = Array1::from_elem(m.space.len(), 1.0 / m.space.len() as f64);
    c.bench_function("predict_one_step_8_states", |b| {
        b.iter(|| predict(s.view(), p))
    });
}

/// Operators over 4 clusters (8 states) from synthetic demonstrations: an Approach to
/// any cluster, then either Insert, or Push, Mate and Insert.
fn matrices() -> Matrices {
    let step = |a: Option<Primitive>, o| DemoStep {
        action: a,
        observed: o,
    };
    let demos: Vec<_> = (0..200)
        .map(|i| {
            let mut d = vec![step(None, Observed::Symbol(Symbol::S0))];
            d.push(step(Some(Primitive::Approach), Observed::Image(i % 4)));
            if i % 4 != 1 {
                d.push(step(Some(Primitive::Push), Observed::Image((i / 4) % 2)));
                d.push(step(Some(Primitive::Mate), Observed::Image(1)));
            }
            d.push(step(Some(Primitive::Insert), Observed::Symbol(Symbol::S1)));
            d.push(step(
                Some(Primitive::Disassemble),
                Observed::Symbol(Symbol::S2),
            ));
            d
        })
        .collect();
    build_matrices(4, &demos).unwrap()
}

/// Plan latency by depth and mode on those operators: from cluster 2 to s1, with a goal
/// test that cannot be met, so every depth is searched in full.
fn bench_plan(c: &mut Criterion) {
    let m = matrices();
    let mats: Vec<(Primitive, &ndarray::Array2<f64>)> =
        m.actions.iter().map(|(a, x)| (*a, &x.p)).collect();
    let goal = m.space.one_hot(m.space.symbol(Symbol::S1));
    let start = m.space.one_hot(2);
    for mode in [
        SearchMode::BreadthFirst,
        SearchMode::BestFirst,
        SearchMode::Contingent,
    ] {
        let name = format!("plan_by_depth/{}", mode.name());
        let mut group = c.benchmark_group(&name);
        for depth in [2, 4, 6, 8] {
            let params = PlannerParams {
                max_depth: depth,
                goal_epsilon: 1e-9,
                mode,
                ..PlannerParams::default()
            }
            .checked()
            .unwrap();
            let once = || plan(start.view(), goal.view(), &mats, m.space.bottom(), &params);
            // Median and p99 of single calls, which criterion's mean does not give.
            if !selected(&format!("{name}/{depth}")) {
                continue;
            }
            let mut times: Vec<f64> = (0..2000)
                .map(|_| {
                    let t = std::time::Instant::now();
                    std::hint::black_box(once().unwrap());
                    t.elapsed().as_secs_f64() * 1e6
                })
                .collect();
            times.sort_by(f64::total_cmp);
            eprintln!(
                "plan {} depth {depth}: median {:.1} µs, p99 {:.1} µs over {} calls",
                mode.name(),
                times[times.len() / 2],
                times[times.len() * 99 / 100],
                times.len()
            );
            group.bench_with_input(BenchmarkId::from_parameter(depth), &depth, |b, _| {
                b.iter(|| once().unwrap())
            });
        }
        group.finish();
    }
}

criterion_group!(benches, bench_sweep, bench_psg_and_predict, bench_plan);
criterion_main!(benches);
