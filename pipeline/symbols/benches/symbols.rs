//! The symbolic stages at scale: the k sweep (K-means with 10 restarts and both scores
//! for k = 2..=8) on 10 000 and 100 000 synthetic 64-D latents, and the per-call latency
//! of PSG (GMM posterior of one latent), of one prediction S·P^a, and of planning by
//! depth in each mode (goal set unreachable, so every depth is searched in full).
//!
//! `cargo bench -p unbolt-symbols --bench symbols`

#![allow(missing_docs, clippy::unwrap_used)]

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use ndarray::{Array1, Array2};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use unbolt_schemas::Vocabulary;
use unbolt_schemas::{Primitive, Symbol};
use unbolt_symbols::{
    DemoStep, GmmParams, Matrices, Observed, PlannerParams, Psg, SearchMode, Successor, Transition,
    build_matrices, fit_gmm, plan, predict, sweep,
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
    // At 100 000 latents one sweep takes minutes on two cores, so criterion's ten
    // samples would take half an hour: timed once instead, and only when criterion's
    // name filter (the first argument that is not a flag) selects it.
    const LARGE: &str = "k_sweep_2_to_8/100000";
    if !selected(LARGE) {
        return;
    }
    let (points, episodes, transitions) = latents(100_000);
    let t = std::time::Instant::now();
    std::hint::black_box(sweep(&points, &episodes, &transitions, 2..=8, 0).unwrap());
    eprintln!("{LARGE}: one run {:.1} s", t.elapsed().as_secs_f64());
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
            };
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
