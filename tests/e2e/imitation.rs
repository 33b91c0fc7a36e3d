//! The behaviour-cloning baseline: `unbolt imitate` trains it on the run's
//! demonstrations, `execute --imitation` runs one episode with it, and
//! `evaluate --imitation` runs it on every episode beside ours and the baseline.

use std::path::Path;

use predicates::prelude::*;

use crate::support::{TINY_LEARNING, unbolt_in};

/// The test's own tables; the network is [`TINY_LEARNING`].
const CONFIG: &str = "[imitate]\nepochs = 2\nbatch_size = 8\nvalidation_fraction = 0.3\n";

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

#[test]
fn a_policy_cloned_from_the_demonstrations_runs_beside_ours() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("unbolt.toml");
    std::fs::write(&config, format!("{CONFIG}{TINY_LEARNING}")).unwrap();
    let run = dir.path().join("run");
    let stage = |args: &[&str]| {
        unbolt_in(&run)
            .arg("--config")
            .arg(&config)
            .args(args)
            .assert()
    };
    // Before the demonstrations exist it names the stage that makes them.
    stage(&["imitate"])
        .code(3)
        .stderr(predicate::str::contains("unbolt ingest"));
    stage(&["-q", "simulate", "--episodes", "30"]).success();
    for s in ["ingest", "relate", "train", "embed", "cluster", "operators"] {
        stage(&["-q", s]).success();
    }
    // A bad value is refused before any work, naming its key; nothing is written.
    stage(&["--set", "imitate.learning_rate=0", "imitate"])
        .code(2)
        .stderr(predicate::str::contains("imitate.learning_rate"));
    assert!(!run.join("imitation").exists());

    stage(&["imitate"])
        .success()
        .stderr(predicate::str::contains("imitate: trained 2 epochs"));
    for file in ["policy.safetensors", "config.json"] {
        assert!(run.join("imitation").join(file).exists(), "{file}");
    }
    let manifest = json(&run.join("manifests/imitate.json"));
    let summary = &manifest["summary"];
    assert_eq!(summary["log"].as_array().unwrap().len(), 2);
    let examples =
        summary["train_examples"].as_u64().unwrap() + summary["val_examples"].as_u64().unwrap();
    // An image followed by a primitive is an example: at most one per image (an episode
    // that ran out of actions ends on an image that has none).
    let images = json(&run.join("manifests/ingest.json"))["summary"]["images"]
        .as_u64()
        .unwrap();
    assert!(examples > 0 && examples <= images, "{examples} of {images}");
    let record = json(&run.join("imitation/config.json"));
    assert_eq!(record["symbols"]["after_symbol"]["S0"], "Approach");
    // The same seed and config train the same weights.
    let weights = std::fs::read(run.join("imitation/policy.safetensors")).unwrap();
    stage(&["-q", "--force", "imitate"]).success();
    assert!(
        std::fs::read(run.join("imitation/policy.safetensors")).unwrap() == weights,
        "the same seed gave other weights"
    );

    // One episode with it: Approach first, then what the network picks.
    let trace = dir.path().join("trace.json");
    stage(&[
        "execute",
        "--imitation",
        "--type",
        "AMI",
        "--json",
        trace.to_str().unwrap(),
    ])
    .success();
    let t = json(&trace);
    assert_eq!(t["policy"], "imitation");
    assert_eq!(t["steps"][0]["action"], "Approach");

    // Beside ours and the baseline on the same episodes, with a table of its own.
    stage(&["evaluate", "static", "--episodes", "6", "--imitation"])
        .success()
        .stdout(predicate::str::contains("## Behaviour cloning"));
    let summary = json(&run.join("eval/static/summary.json"));
    for policy in ["ours", "baseline", "imitation"] {
        assert_eq!(
            summary["rates"][policy]["summary"]["episodes"], 6,
            "{policy}"
        );
    }
    let evaluate = json(&run.join("manifests/evaluate-static.json"));
    assert!(
        evaluate["inputs"]
            .as_object()
            .unwrap()
            .contains_key("imitation"),
        "{evaluate}"
    );
    // Without it, the experiment is ours and the baseline as before.
    stage(&["evaluate", "static", "--episodes", "6"])
        .success()
        .stdout(predicate::str::contains("## Behaviour cloning").not());
    let summary = json(&run.join("eval/static/summary.json"));
    assert!(summary["rates"].get("imitation").is_none());
}
