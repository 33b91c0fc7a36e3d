//! Tests of `report.rs`.

use super::*;

/// Rates with every success rate at `rate` over `episodes`.
fn rates(rate: f64, episodes: usize) -> Rates {
    let hits = (rate * episodes as f64 / 100.0).round() as usize;
    let w = wilson_95(hits, episodes);
    Rates {
        episodes,
        first: rate,
        rectified: 100.0 - rate,
        overall: rate,
        rigorous: rate - 10.0,
        strict_rigorous: rate - 20.0,
        wilson_95: unbolt_schemas::Intervals {
            first: w,
            rectified: w,
            overall: w,
            rigorous: w,
            strict_rigorous: w,
        },
        ..Rates::default()
    }
}

fn record(label: &str, planner: SearchMode, simulate_seed: u64, rate: f64) -> ResultRecord {
    let conditions = |r: f64| -> BTreeMap<String, Rates> {
        PAPER_STATIC
            .iter()
            .map(|p| (p.0.to_owned(), rates(r, 100)))
            .collect()
    };
    let dynamic = |r: f64| -> BTreeMap<String, Rates> {
        [
            ("bolt-shift σ=0.5", r),
            ("bolt-shift σ=4", r - 10.0),
            ("obstacle σ=5", r),
        ]
        .into_iter()
        .map(|(c, v)| (c.to_owned(), rates(v, 50)))
        .collect()
    };
    ResultRecord {
        label: label.into(),
        planner,
        evaluate_seed: 3000,
        seed_role: unbolt_params::SeedRole::Report,
        demonstration_seeds: vec![simulate_seed],
        experiments: BTreeMap::from([
            (
                "static".to_owned(),
                BTreeMap::from([
                    (Policy::Ours.name().to_owned(), conditions(rate)),
                    (Policy::Baseline.name().to_owned(), conditions(30.0)),
                ]),
            ),
            (
                "dynamic".to_owned(),
                BTreeMap::from([
                    (Policy::Ours.name().to_owned(), dynamic(rate)),
                    (Policy::Baseline.name().to_owned(), dynamic(20.0)),
                ]),
            ),
        ]),
        learning_curve: None,
    }
}

fn three_sets() -> Vec<ResultRecord> {
    // The contingent record first, as file names sort: the tables still put Algorithm 1
    // first.
    vec![
        record("defaults", SearchMode::Contingent, 0, 95.0),
        record("defaults", SearchMode::BreadthFirst, 0, 80.0),
        record("defaults", SearchMode::BreadthFirst, 11, 70.0),
        record("defaults", SearchMode::BreadthFirst, 22, 90.0),
    ]
}

#[test]
fn spread_is_the_mean_with_the_lowest_and_highest_set() {
    assert_eq!(spread(&[80.0, 70.0, 90.0]), "80.0 (70.0–90.0)");
    assert_eq!(spread(&[12.34]), "12.3");
    assert_eq!(spread(&[]), "—");
}

#[test]
fn pooled_rates_sum_the_episodes_of_every_set() {
    let (a, b) = (rates(80.0, 100), rates(60.0, 300));
    // 80 + 180 hits of 400: the Wilson interval of 0.65 over 400, worked by hand.
    assert_eq!(pooled(&[&a, &b], |r| r.first), "[60.2, 69.5]");
}

#[test]
fn headline_groups_by_label_and_planner_and_keeps_first_policy_apart() {
    let md = headline(&three_sets()).unwrap();
    let row = |name: &str| {
        md.lines()
            .find(|l| l.starts_with(&format!("| {name} |")))
            .unwrap_or_else(|| panic!("no row {name} in\n{md}"))
            .to_owned()
    };
    // Algorithm 1: three sets; first-plan SR in its column, none in first-policy SR.
    let linear = row("defaults, Algorithm 1");
    assert!(
        linear.starts_with("| defaults, Algorithm 1 | 3 | 80.0 (70.0–90.0) | — | 80.0 (70.0–90.0) | 70.0 (60.0–80.0) | 60.0 (50.0–70.0) |"),
        "{linear}"
    );
    // Bolt shift averages over σ per set (80 and 70 → 75 for set 0), then over sets.
    assert!(
        linear.contains("| 75.0 (65.0–85.0) / 65.0 (55.0–75.0) |"),
        "{linear}"
    );
    assert!(
        md.find("| defaults, Algorithm 1 |").unwrap()
            < md.find("| defaults, contingent policy |").unwrap(),
        "{md}"
    );
    let policy = row("defaults, contingent policy");
    assert!(
        policy.starts_with("| defaults, contingent policy | 1 | — | 95.0 |"),
        "{policy}"
    );
    let baseline = row("pre-programmed baseline");
    assert!(baseline.contains("| — | — | 30.0 |"), "{baseline}");
    let paper = row("the paper (its Gazebo cell, as reported)");
    assert!(paper.contains("| 79.3 | — | 95.4 |"), "{paper}");
    assert!(paper.contains("| 93 / 90 | 99 / 94 |"), "{paper}");
    assert!(
        md.starts_with("Evaluation seed 3000 (the report seed"),
        "{md}"
    );
    assert!(md.contains("simulate seeds 0, 11, 22"), "{md}");
}

#[test]
fn a_configuration_whose_records_ran_the_clone_gets_its_row() {
    let mut records = three_sets();
    assert!(!headline(&records).unwrap().contains("behaviour cloning"));
    // Sets 0 and 11 of Algorithm 1 ran the behaviour-cloning policy (60 and 50 %).
    for (r, rate) in records[1..3].iter_mut().zip([60.0, 50.0]) {
        let statics: BTreeMap<String, Rates> = PAPER_STATIC
            .iter()
            .map(|p| (p.0.to_owned(), rates(rate, 100)))
            .collect();
        r.experiments
            .get_mut("static")
            .unwrap()
            .insert(Policy::Imitation.name().to_owned(), statics);
    }
    let md = headline(&records).unwrap();
    let row = md
        .lines()
        .find(|l| l.starts_with("| behaviour cloning on the demonstrations of defaults |"))
        .unwrap_or_else(|| panic!("no clone row in\n{md}"));
    // Two sets; no first-plan or first-policy figure; its static and no dynamic rates.
    assert!(
        row.starts_with(
            "| behaviour cloning on the demonstrations of defaults | 2 | — | — | 55.0 (50.0–60.0) | 45.0 (40.0–50.0) |"
        ),
        "{row}"
    );
    assert!(row.ends_with("| — | — |"), "{row}");
}

#[test]
fn records_of_different_seeds_do_not_share_a_table() {
    let mut records = three_sets();
    records[1].evaluate_seed = 1000;
    let err = headline(&records).unwrap_err().to_string();
    assert!(err.contains("3000 and 1000"), "{err}");
}

#[test]
fn a_tuning_seed_is_named_as_such() {
    let mut records = three_sets();
    for r in &mut records {
        r.evaluate_seed = 1000;
        r.seed_role = unbolt_params::SeedRole::Tuning;
    }
    let md = headline(&records).unwrap();
    assert!(
        md.starts_with("Evaluation seed 1000 (a tuning seed"),
        "{md}"
    );
}

#[test]
fn results_page_has_every_table() {
    let md = results_page(&three_sets(), "unbolt report tables x", "design.md").unwrap();
    for heading in [
        "## Summary",
        "## Static environment (paper Table 2)",
        "### defaults, Algorithm 1",
        "### defaults, contingent policy",
        "## Static environment, per demonstration set",
        "## Dynamic environment (paper Fig. 4)",
        "## Dynamic averages over σ",
    ] {
        assert!(md.contains(heading), "no {heading} in\n{md}");
    }
    assert!(md.contains("Generated by `unbolt report tables x`"), "{md}");
    // The contingent table names its first column for what it is.
    let contingent = &md[md.find("### defaults, contingent policy").unwrap()..];
    assert!(
        contingent.contains("| type | episodes per set | first-policy SR |"),
        "{contingent}"
    );
    // Per σ rows, sorted by σ, and strict RSR beside RSR in the averages.
    assert!(md.contains("| bolt shift | 0.5 | 50, 50, 50 |"), "{md}");
    assert!(
        md.find("| bolt shift | 0.5 |").unwrap() < md.find("| bolt shift | 4 |").unwrap(),
        "{md}"
    );
    assert!(md.contains("| bolt shift SSR | RSR | strict RSR | obstacle SSR | RSR | strict RSR |"));
}

#[test]
fn the_headline_replaces_what_lies_between_the_markers() {
    let readme = format!("intro\n{HEADLINE_BEGIN}\nold table\n{HEADLINE_END}\nrest\n");
    let new = with_headline(&readme, "new table\n", Path::new("README.md")).unwrap();
    assert_eq!(
        new,
        format!("intro\n{HEADLINE_BEGIN}\nnew table\n{HEADLINE_END}\nrest\n")
    );
    // Idempotent: the same table again changes nothing.
    assert_eq!(
        with_headline(&new, "new table\n", Path::new("README.md")).unwrap(),
        new
    );
    let err = with_headline("no markers", "t", Path::new("README.md"))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("README.md") && err.contains("markers"),
        "{err}"
    );
}

#[test]
fn a_record_round_trips_through_json() {
    let r = record("paper-method", SearchMode::BreadthFirst, 11, 60.0);
    let json = serde_json::to_string(&r).unwrap();
    assert!(json.contains(r#""planner":"breadth-first""#), "{json}");
    assert!(json.contains(r#""seed_role":"report""#), "{json}");
    assert_eq!(serde_json::from_str::<ResultRecord>(&json).unwrap(), r);
}

#[test]
fn the_page_links_to_the_design_from_where_it_is_written() {
    use std::path::Path;
    assert_eq!(design_link(Some(Path::new("docs/results.md"))), "design.md");
    assert_eq!(
        design_link(Some(Path::new("docs/experiments/x/static.md"))),
        "../../design.md"
    );
    assert_eq!(
        design_link(Some(Path::new("out/page.md"))),
        "../docs/design.md"
    );
    assert_eq!(design_link(Some(Path::new("page.md"))), "docs/design.md");
    assert_eq!(design_link(None), "docs/design.md");
}

/// A learning curve of one set: ours at `ours` % and the clone 5 points below, at 25 and
/// 100 demonstrations.
fn curve(simulate_seed: u64, ours: f64) -> LearningCurve {
    let text = format!(
        r#"{{"evaluate_seed": 3000, "simulate_seed": {simulate_seed}, "points": [{}]}}"#,
        [25, 100]
            .map(|n| {
                let r = |v: f64| {
                    format!(r#"{{"episodes": 100, "first": {v}, "overall": {v}, "rigorous": {v}}}"#)
                };
                let both = format!(r#"{{"ours": {}, "imitation": {}}}"#, r(ours), r(ours - 5.0));
                format!(
                    r#"{{"demonstrations": {n}, "demonstrations_kept": {n}, "images": {}, "ours_learning_secs": 10.0, "imitation_learning_secs": 5.0, "rates": {{"static": {both}, "bolt-shift": {both}, "obstacle": {both}}}}}"#,
                    2 * n
                )
            })
            .join(", ")
    );
    serde_json::from_str(&text).unwrap()
}

#[test]
fn records_with_learning_curves_get_their_table_and_the_plot_beside_the_page() {
    let mut records = three_sets();
    for (r, ours) in records.iter_mut().skip(1).zip([90.0, 99.5, 95.0]) {
        let seed = r.demonstration_seeds[0];
        r.learning_curve = Some(curve(seed, ours));
    }
    let dir = tempfile::tempdir().unwrap();
    let page = dir.path().join("results.md");
    let files = outputs(&records, "unbolt report tables", Some(&page), None).unwrap();
    assert_eq!(files.len(), 2);
    let md = String::from_utf8(files[0].1.clone()).unwrap();
    assert!(
        md.contains("## Learning curve: defaults, Algorithm 1 against behaviour cloning"),
        "{md}"
    );
    assert!(
        md.contains("![The learning curves](learning-curve.png)"),
        "{md}"
    );
    // Three sets of 100 episodes at 90, 99.5 and 95 %: the mean and the spread.
    assert!(md.contains("| 25 | 3 | 50 | 94.8 (90.0–99.5) ["), "{md}");
    assert!(md.contains("does not reach 99 %"), "{md}");
    assert_eq!(files[1].0, dir.path().join("learning-curve.png"));
    assert_eq!(&files[1].1[1..4], b"PNG");
    // A record keeps its curve through its file.
    let json = serde_json::to_string(&records[1]).unwrap();
    assert_eq!(
        serde_json::from_str::<ResultRecord>(&json).unwrap(),
        records[1]
    );
    // Records without curves make no plot and keep their files as they were.
    let plain = outputs(&three_sets(), "unbolt report tables", Some(&page), None).unwrap();
    assert_eq!(plain.len(), 1);
    assert!(
        !serde_json::to_string(&three_sets()[0])
            .unwrap()
            .contains("learning_curve")
    );
}
