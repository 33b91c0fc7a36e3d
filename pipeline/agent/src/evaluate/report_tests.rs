//! Tests of `report.rs`.

use super::*;

fn ep(first: bool, rectified: bool, rigorous: bool, below: u32) -> EvalEpisodeRow {
    EvalEpisodeRow {
        experiment: Experiment::Static.name().into(),
        policy: Policy::Ours,
        scenario: ScenarioKind::Static.name().into(),
        condition: "AI".into(),
        sigma_mm: 0.0,
        k: 4,
        episode_id: "e".into(),
        success: first || rectified,
        first_success: first,
        rectified_success: rectified,
        rigorous_success: rigorous,
        strict_rigorous_success: rigorous && !rectified,
        actions: 3,
        sequence: if rigorous { "AI" } else { "AmI" }.into(),
        unnecessary_actions: u32::from(!rigorous),
        minimal_actions: 3,
        replans: u32::from(rectified),
        below_threshold_plans: below,
        no_plan: false,
        budget_exhausted: !(first || rectified),
        unfamiliar_images: u32::from(below > 0),
        doubted_states: 0,
        belief_entropy_bits: unbolt_schemas::PerStep::default(),
    }
}

#[test]
fn unnecessary_primitives_are_counted_from_the_sequences() {
    let mut rows = [
        ep(true, false, true, 0),
        ep(true, false, false, 0),
        ep(false, true, false, 0),
        ep(false, false, false, 0),
    ];
    rows[2].sequence = "APpmppMI".into();
    rows[3].sequence = "APpppppppp".into();
    let r = rates(&rows);
    // Successful episodes only (the fourth failed), each once per kind.
    let counts: Vec<(&str, usize)> = r
        .unnecessary
        .iter()
        .map(|(k, v)| (k.as_str(), *v))
        .collect();
    assert_eq!(counts, [("Mate", 2), ("Push", 1)]);
    assert_eq!(unnecessary_counts(&r.unnecessary), "Mate 2, Push 1");
    assert_eq!(unnecessary_counts(&rates(&rows[..1]).unnecessary), "none");
    let md = unnecessary_paragraph([("AI", &r.unnecessary)]);
    assert!(md.contains("AI: Mate 2, Push 1."), "{md}");
}

#[test]
fn rates_of_hand_made_episodes() {
    let rows = [
        ep(true, false, true, 0),
        ep(true, false, false, 1),
        ep(false, true, false, 0),
        ep(false, false, false, 2),
    ];
    let r = rates(&rows);
    assert_eq!(r.episodes, 4);
    assert_eq!(
        (
            r.first,
            r.rectified,
            r.overall,
            r.rigorous,
            r.below_threshold
        ),
        (50.0, 25.0, 75.0, 25.0, 50.0)
    );
    assert_eq!((r.strict_rigorous, r.budget_exhausted), (25.0, 25.0));
    // Two episodes met an unfamiliar image (the ones with a below-threshold plan
    // here); one of them succeeded.
    assert_eq!((r.met_unfamiliar, r.overall_when_unfamiliar), (50.0, 50.0));
    assert_eq!(rates(&[]).overall, 0.0);
    let mut mixed = rows.to_vec();
    mixed[3].condition = "AMI".into();
    mixed[3].policy = Policy::Baseline;
    let ours = by_condition(&mixed, Policy::Ours);
    assert_eq!(ours["AI"].episodes, 3);
    assert_eq!(ours["summary"].episodes, 3);
    assert!(!ours.contains_key("AMI"));
}

#[test]
fn wilson_intervals_match_independently_computed_values() {
    // Reference values computed independently (the score formula in Python).
    let close = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).abs() < 0.05 && (a[1] - b[1]).abs() < 0.05;
    for (hits, n, expected) in [
        (0, 10, [0.0, 27.8]),
        (5, 10, [23.7, 76.3]),
        (10, 10, [72.2, 100.0]),
        (728, 1000, [69.96, 75.47]),
    ] {
        let got = wilson_95(hits, n);
        assert!(close(got, expected), "{hits}/{n}: {got:?}");
    }
    assert_eq!(wilson_95(0, 0), [0.0, 100.0]);
    let r = rates(&[ep(true, false, true, 0), ep(false, false, false, 0)]);
    assert!(close(r.wilson_95.first, wilson_95(1, 2)));
}

#[test]
fn differences_carry_newcombe_intervals() {
    // Newcombe (1998), Table II example (a): 56/70 − 48/80 = 0.2000, interval
    // 0.0524 to 0.3339.
    let [lo, hi] = difference_95(100.0 * 56.0 / 70.0, 70, 100.0 * 48.0 / 80.0, 80);
    assert!(
        (lo - 5.24).abs() < 0.02 && (hi - 33.39).abs() < 0.02,
        "{lo} {hi}"
    );
    let summary = |first: f64| EvalSummary {
        experiment: "static".into(),
        rates: BTreeMap::from([(
            Policy::Ours.name().into(),
            BTreeMap::from([(
                "summary".into(),
                Rates {
                    episodes: 3000,
                    first,
                    overall: 95.0,
                    ..Rates::default()
                },
            )]),
        )]),
        markdown: String::new(),
    };
    let md = compare(&summary(80.0), &summary(72.8), ("a", "b"));
    assert!(
        md.contains("| summary | 3000 / 3000 | 80.0, 72.8, +7.2 ["),
        "{md}"
    );
    assert!(md.contains("] * | 95.0, 95.0, +0.0 ["), "{md}");
}
