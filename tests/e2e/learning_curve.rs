//! `evaluate learning-curve`: ours and the clone learned from two demonstration counts,
//! the points split over two shards, the run's own count started from its stages, the
//! table and plot gathered, and the curve carried into `report`.

use std::os::unix::fs::MetadataExt;
use std::path::Path;

use predicates::prelude::*;

use crate::support::{TINY_LEARNING, unbolt_in};

/// The test's own tables; the network is [`TINY_LEARNING`].
const CONFIG: &str = "[simulate]\nepisodes = 24\n[learning_curve]\ndemonstrations = [12, 24]\n[evaluate]\nstatic_episodes = 8\ndynamic_episodes = 2\nbolt_shift_sigmas_mm = [1.0]\nobstacle_sigmas_mm = [10.0]\n[imitate]\nepochs = 1\nbatch_size = 8\nvalidation_fraction = 0.3\n";

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

#[test]
fn a_learning_curve_learns_both_policies_at_each_count_and_gathers_them() {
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
    for s in [
        "simulate",
        "ingest",
        "relate",
        "train",
        "embed",
        "cluster",
        "operators",
    ] {
        stage(&["-q", s]).success();
    }
    // Counts out of order are refused before any work, naming the key.
    stage(&[
        "--set",
        "learning_curve.demonstrations=[24, 12]",
        "evaluate",
        "learning-curve",
    ])
    .code(2)
    .stderr(predicate::str::contains("learning_curve.demonstrations"));
    assert!(!run.join("learning-curve").exists());

    // Shard 0 of 2 takes the first count only.
    stage(&["-q", "evaluate", "learning-curve", "--shard", "0/2"]).success();
    let point = |n: u64| run.join(format!("learning-curve/n{n}"));
    assert!(point(12).join("eval/static/summary.json").exists());
    assert!(point(12).join("eval/dynamic/summary.json").exists());
    assert!(point(12).join("imitation/policy.safetensors").exists());
    assert!(!point(24).exists());
    assert!(!run.join("eval/learning-curve").exists());
    let simulated = json(&point(12).join("manifests/simulate.json"));
    assert_eq!(simulated["summary"]["episodes_generated"], 12);
    // The gather needs every point, and says which is missing.
    stage(&["evaluate", "learning-curve", "--gather", "2"])
        .failure()
        .stderr(predicate::str::contains("24 demonstrations"));

    // The run's own count starts from the run's stages: what the run learned is not
    // learned again, but its evaluation (without the clone) is not taken over.
    stage(&["-q", "evaluate", "static"]).success();
    stage(&["-q", "evaluate", "learning-curve", "--shard", "1/2"]).success();
    let ino = |p: &Path| std::fs::metadata(p).unwrap().ino();
    assert_eq!(
        ino(&point(24).join("model/vae.safetensors")),
        ino(&run.join("model/vae.safetensors"))
    );
    assert_eq!(
        std::fs::read(point(24).join("manifests/train.json")).unwrap(),
        std::fs::read(run.join("manifests/train.json")).unwrap()
    );
    let own = json(&run.join("eval/static/summary.json"));
    let at_24 = json(&point(24).join("eval/static/summary.json"));
    assert!(own["rates"].get("imitation").is_none());
    assert!(at_24["rates"].get("imitation").is_some());

    stage(&["evaluate", "learning-curve", "--gather", "2"])
        .success()
        .stdout(predicate::str::contains("| 12 | 1 |"))
        .stdout(predicate::str::contains("| 24 | 1 |"));
    let out = run.join("eval/learning-curve");
    let curve = json(&out.join("summary.json"));
    let points = curve["points"].as_array().unwrap();
    assert_eq!(points.len(), 2);
    assert_eq!(curve["evaluate_seed"], 3000);
    for (p, n) in points.iter().zip([12, 24]) {
        assert_eq!(p["demonstrations"], n);
        assert!(p["images"].as_u64().unwrap() > 0, "{p}");
        assert!(p["ours_learning_secs"].as_f64().unwrap() > 0.0, "{p}");
        assert!(p["imitation_learning_secs"].as_f64().unwrap() > 0.0, "{p}");
        for (group, episodes) in [("static", 8), ("bolt-shift", 2), ("obstacle", 2)] {
            for policy in ["ours", "imitation"] {
                assert_eq!(
                    p["rates"][group][policy]["episodes"], episodes,
                    "{group} {p}"
                );
            }
        }
    }
    let png = std::fs::read(out.join("curve.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    assert!(
        std::fs::read_to_string(out.join("summary.md"))
            .unwrap()
            .contains("clone SR")
    );
    let manifest = json(&run.join("manifests/evaluate-learning-curve.json"));
    assert_eq!(
        manifest["config"]["demonstrations"],
        serde_json::json!([12, 24])
    );

    // Run whole, nothing has changed: every point and the curve are up to date.
    stage(&["evaluate", "learning-curve"])
        .success()
        .stderr(predicate::str::contains("evaluate learning-curve: table"));
    assert_eq!(
        json(&run.join("manifests/evaluate-learning-curve.json"))["started_unix_secs"],
        manifest["started_unix_secs"]
    );

    // The run's record carries the curve.
    let record = dir.path().join("record.json");
    stage(&[
        "report",
        "record",
        "--label",
        "tiny",
        "-o",
        record.to_str().unwrap(),
    ])
    .success();
    assert_eq!(json(&record)["learning_curve"], curve);
    let page = dir.path().join("results.md");
    unbolt_in(&run)
        .args(["report", "tables", record.to_str().unwrap(), "--out"])
        .arg(&page)
        .assert()
        .success();
    assert!(
        std::fs::read_to_string(&page)
            .unwrap()
            .contains("## Learning curve: tiny, Algorithm 1 against behaviour cloning")
    );
    assert!(dir.path().join("learning-curve.png").exists());
}
