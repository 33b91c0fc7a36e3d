//! Tests of `cluster_stage.rs`.

use std::path::PathBuf;

use unbolt_run::{Classify, RunDir, RunOptions, StageError};

use super::*;

fn row(k: usize, rate: f64, entropy: f64) -> SweepRow {
    SweepRow {
        k,
        inertia: 0.0,
        incorrect: 0,
        incorrect_rate: rate,
        transition_entropy: entropy,
    }
}

#[test]
fn k_is_given_chosen_by_a_rule_or_the_lowest_rate() {
    let rows = [
        row(2, 0.5, 0.9),
        row(3, 0.1, 0.5),
        row(4, 0.05, 0.2),
        row(5, 0.04, 0.3),
    ];
    let mut p = ClusterParams {
        incorrect_threshold: 0.15,
        rule: KRule::IncorrectSequences,
        ..ClusterParams::default()
    };
    assert_eq!(choose_k(&p, &rows, Some(6)).k, 3);
    p.rule = KRule::TransitionEntropy;
    assert_eq!(choose_k(&p, &rows, Some(6)).k, 4);
    p.rule = KRule::DistinguishableClasses;
    let choice = choose_k(&p, &rows, Some(6));
    assert_eq!(choice.k, 6);
    assert!(choice.is_discovery());
    p.k = Some(7);
    assert_eq!(choose_k(&p, &rows, Some(6)).k, 7);
    assert!(!choose_k(&p, &rows, Some(7)).is_discovery());
    p.k = None;
    p.incorrect_threshold = 0.01;
    // The discovery could not run: the fallback of every rule.
    let choice = choose_k(&p, &rows, None);
    assert_eq!(
        (choice.k, choice.chosen_by.as_str()),
        (5, "lowest-incorrect-rate")
    );
    assert_eq!((choice.by_incorrect, choice.by_entropy), (None, None));
}

#[test]
fn params_are_checked_and_name_their_key() {
    assert!(ClusterParams::default().check().is_ok());
    let key = |p: ClusterParams| p.check().unwrap_err().key;
    let p = ClusterParams {
        k_min: 5,
        k_max: 3,
        ..ClusterParams::default()
    };
    assert_eq!(key(p), "cluster.k_min/k_max");
    let p = ClusterParams {
        incorrect_threshold: 2.0,
        ..ClusterParams::default()
    };
    assert_eq!(key(p), "cluster.incorrect_threshold");
    let mut p = ClusterParams::default();
    p.gmm.reg_covariance = 0.0;
    assert_eq!(key(p), "cluster.gmm.reg_covariance");
}

#[test]
fn a_bad_parameter_fails_before_the_inputs_are_looked_at() {
    let dir = tempfile::tempdir().unwrap();
    let run = RunDir::new(dir.path());
    let bar = ProgressBar::hidden();
    let p = ClusterParams {
        k: Some(0),
        ..ClusterParams::default()
    };
    let options = RunOptions::new("test", "build");
    let err = unbolt_run::run(&run, &ClusterStage::new(p, &bar), &options).unwrap_err();
    assert!(
        matches!(&err, StageError::Params { source, .. } if source.key == "cluster.k"),
        "{err}"
    );
    assert_eq!(err.failure(), unbolt_run::Failure::BadConfig);
    let err = unbolt_run::run(
        &run,
        &ClusterStage::new(ClusterParams::default(), &bar),
        &options,
    )
    .unwrap_err();
    assert_eq!(err.failure(), unbolt_run::Failure::BadInput, "{err}");
}

#[test]
fn the_manifest_config_holds_every_value() {
    let bar = ProgressBar::hidden();
    let stage = ClusterStage::new(ClusterParams::default(), &bar);
    // `{"cluster": params}`, as the closure API recorded it, with the discovery's
    // values since the distinguishable-classes rule came.
    assert_eq!(
        serde_json::to_value(stage.params()).unwrap(),
        serde_json::json!({
            "cluster": {
                "gmm": { "max_iterations": 200, "reg_covariance": 0.001, "tolerance": 0.0001 },
                "discovery": { "min_class_images": 12, "distinguishable": 0.65, "folds": 5 },
                "incorrect_threshold": 0.2, "k": null, "k_max": 8, "k_min": 2,
                "rule": "distinguishable-classes", "seed": 0,
            }
        })
    );
    assert_eq!(
        stage.inputs().iter().map(Input::path).collect::<Vec<_>>(),
        [
            PathBuf::from("latents.parquet"),
            PathBuf::from("dataset/steps.parquet")
        ]
    );
    assert_eq!(stage.outputs(), [CLUSTERS]);
}
