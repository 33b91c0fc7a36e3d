use super::*;

fn rates(overall: f64, rigorous: f64) -> CurveRates {
    CurveRates {
        episodes: 1000,
        first: overall - 10.0,
        overall,
        rigorous,
    }
}

/// A curve whose ours and clone success are `ours` and `clone` at each count.
fn curve(seed: u64, points: &[(u64, f64, f64)]) -> LearningCurve {
    LearningCurve {
        evaluate_seed: 3000,
        simulate_seed: seed,
        points: points
            .iter()
            .map(|&(n, ours, clone)| {
                let both = |g: &str| {
                    let m = BTreeMap::from([
                        ("ours".to_owned(), rates(ours, ours - 20.0)),
                        ("imitation".to_owned(), rates(clone, clone - 5.0)),
                    ]);
                    (g.to_owned(), m)
                };
                CurvePoint {
                    demonstrations: n,
                    demonstrations_kept: n,
                    images: 2 * n,
                    ours_learning_secs: n as f64,
                    imitation_learning_secs: n as f64 / 2.0,
                    rates: ["static", "bolt-shift", "obstacle"].map(both).into(),
                }
            })
            .collect(),
    }
}

#[test]
fn the_table_has_a_row_per_count_with_the_spread_over_sets() {
    let a = curve(0, &[(25, 50.0, 60.0), (100, 99.0, 90.0)]);
    let b = curve(11, &[(25, 60.0, 70.0), (100, 99.4, 92.0)]);
    let md = curve_table(&[&a, &b]).render();
    let rows: Vec<&str> = md.lines().skip(2).collect();
    assert_eq!(rows.len(), 2, "{md}");
    assert!(
        rows[0].starts_with("| 25 | 2 | 50 | 55.0 (50.0–60.0) ["),
        "{md}"
    );
    // 1000 + 1000 episodes at 50 % and 60 %: 1100 of 2000 pooled.
    let [lo, hi] = wilson_95(1100, 2000);
    assert!(rows[0].contains(&format!("[{lo:.1}, {hi:.1}]")), "{md}");
    assert!(rows[1].contains("| 99.2 (99.0–99.4) ["), "{md}");
    assert!(rows[1].ends_with("| 100.0 / 50.0 |"), "{md}");
}

#[test]
fn the_findings_name_the_count_that_reaches_99_and_the_clones_best() {
    let a = curve(0, &[(25, 50.0, 60.0), (100, 99.0, 90.0), (400, 99.5, 96.0)]);
    let text = findings(&[&a]);
    assert!(
        text.contains("first at 100 demonstrations (99.0 %), where the clone has 90.0 %"),
        "{text}"
    );
    assert!(
        text.contains("The clone's best is 96.0 % (at 400); ours matches or beats it from 100"),
        "{text}"
    );
    let low = curve(0, &[(25, 50.0, 97.0)]);
    let text = findings(&[&low]);
    assert!(text.contains("does not reach 99 %"), "{text}");
    assert!(
        text.contains("ours does not reach it at any count"),
        "{text}"
    );
}

#[test]
fn pooling_conditions_counts_their_episodes_together() {
    let r = |overall: f64, episodes: usize| Rates {
        episodes,
        first: overall,
        overall,
        rigorous: overall / 2.0,
        ..Rates::default()
    };
    let pooled = CurveRates::pooled([&r(100.0, 200), &r(50.0, 200), &r(0.0, 100)]);
    assert_eq!(pooled.episodes, 500);
    assert!((pooled.overall - 60.0).abs() < 1e-9);
    assert!((pooled.rigorous - 30.0).abs() < 1e-9);
}

#[test]
fn the_plot_draws_one_set_with_its_interval_and_sets_with_their_range() {
    let a = curve(0, &[(25, 50.0, 60.0), (100, 99.0, 90.0)]);
    let b = curve(11, &[(25, 60.0, 70.0), (100, 99.4, 92.0)]);
    let one = curve_plot(&[&a]);
    let (_, mean, range) = one[0].series[0].points[0];
    assert_eq!(mean, 50.0);
    assert_eq!(range, pooled_95(&[&rates(50.0, 30.0)], |r| r.overall));
    let two = curve_plot(&[&a, &b]);
    assert_eq!(two[0].series[0].points[0], (25.0, 55.0, Some([50.0, 60.0])));
    assert_eq!(two.len(), 4);
}
