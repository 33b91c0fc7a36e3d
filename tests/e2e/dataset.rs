//! `unbolt ingest`, `relate` and `audit` through the command line: the chain on
//! simulated data, the missing-input errors, and the tables as DuckDB, polars and
//! pyarrow read them, with the audit's counts reproduced from the Parquet files.

use std::path::Path;

use predicates::prelude::*;

use crate::support::{repo_root, unbolt_in};

fn simulate(run: &Path, episodes: &str) {
    unbolt_in(run)
        .args(["-q", "simulate", "--episodes", episodes, "--seed", "2"])
        .assert()
        .success();
}

#[test]
fn ingest_relate_audit_on_simulated_data() {
    let dir = tempfile::tempdir().unwrap();
    simulate(dir.path(), "30");
    unbolt_in(dir.path())
        .arg("ingest")
        .assert()
        .success()
        .stderr(predicate::str::contains("wrote 30 episodes"));
    for table in [
        "episodes.parquet",
        "steps.parquet",
        "ground_truth.parquet",
        "images/part-0000.parquet",
    ] {
        assert!(dir.path().join("dataset").join(table).exists(), "{table}");
    }
    unbolt_in(dir.path())
        .arg("relate")
        .assert()
        .success()
        .stderr(predicate::str::contains("every pair"));
    unbolt_in(dir.path())
        .arg("audit")
        .assert()
        .success()
        .stdout(
            predicate::str::contains("# Dataset audit")
                .and(predicate::str::contains("Class relation matrix")),
        );
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("audit/report.json")).unwrap())
            .unwrap();
    assert_eq!(report["episodes"], 30);
    assert!(report["class_purity"].as_f64().unwrap() > 0.8);
    // A sampled pairs table is smaller and says so.
    unbolt_in(dir.path())
        .args(["relate", "--pairs-cap", "300"])
        .assert()
        .success()
        .stderr(predicate::str::contains("stratified sample"));
}

#[test]
fn stages_name_the_stage_that_makes_a_missing_input() {
    let dir = tempfile::tempdir().unwrap();
    unbolt_in(dir.path())
        .arg("ingest")
        .assert()
        .code(3)
        .stderr(predicate::str::contains("unbolt simulate"));
    unbolt_in(dir.path())
        .arg("relate")
        .assert()
        .code(3)
        .stderr(predicate::str::contains("unbolt ingest"));
    simulate(dir.path(), "3");
    unbolt_in(dir.path()).arg("ingest").assert().success();
    unbolt_in(dir.path())
        .arg("audit")
        .assert()
        .code(3)
        .stderr(predicate::str::contains("unbolt relate"));
}

#[test]
fn a_bad_input_file_is_named_and_no_table_is_left() {
    let dir = tempfile::tempdir().unwrap();
    let junk = dir.path().join("junk.mcap");
    std::fs::write(&junk, b"this is not a bag").unwrap();
    let run = dir.path().join("run");
    unbolt_in(&run)
        .arg("ingest")
        .arg(&junk)
        .assert()
        .code(3)
        .stderr(
            predicate::str::contains("junk.mcap").and(predicate::str::contains("not an MCAP file")),
        );
    assert!(!run.join("dataset").exists());
}

/// DuckDB, polars and pyarrow read the tables as they are, and their counts are the
/// audit's. Needs a Python with duckdb, polars and pyarrow ($UNBOLT_PYTHON in CI).
#[test]
fn duckdb_and_polars_reproduce_the_audit_counts() {
    let python = match std::env::var("UNBOLT_PYTHON") {
        Ok(p) => p,
        Err(_) => {
            let ok = std::process::Command::new("python3")
                .args(["-c", "import duckdb, polars, pyarrow"])
                .output()
                .is_ok_and(|o| o.status.success());
            if !ok {
                eprintln!(
                    "no Python with duckdb, polars and pyarrow here (CI provides one through UNBOLT_PYTHON); check not run"
                );
                return;
            }
            "python3".to_owned()
        }
    };
    let dir = tempfile::tempdir().unwrap();
    simulate(dir.path(), "25");
    for stage in ["ingest", "relate", "audit"] {
        unbolt_in(dir.path()).args(["-q", stage]).assert().success();
    }
    let out = std::process::Command::new(&python)
        .arg(repo_root().join("tools/audit_queries.py"))
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let queried: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("audit/report.json")).unwrap())
            .unwrap();
    for engine in ["duckdb", "polars"] {
        for key in ["sequence_types", "images_per_class", "pair_counts"] {
            assert_eq!(queried[engine][key], report[key], "{engine} {key}");
        }
        assert_eq!(
            queried[engine]["images"], report["images"],
            "{engine} images"
        );
    }
    assert_eq!(
        queried["pyarrow"]["schema_versions"]["pairs"],
        unbolt_schemas::TABLE_SCHEMA_VERSION
    );
}

#[test]
fn ingest_reads_a_bag_from_the_python_ros2_writer() {
    let dir = tempfile::tempdir().unwrap();
    let fixture = repo_root().join("data/fixtures/ros2_writer_fixture.mcap");
    unbolt_in(dir.path())
        .arg("ingest")
        .arg(&fixture)
        .assert()
        .success()
        .stderr(predicate::str::contains(
            "wrote 2 episodes, 9 steps, 3 images",
        ));
    unbolt_in(dir.path()).arg("relate").assert().success();
    let report = dir.path().join("audit/report.json");
    unbolt_in(dir.path())
        .args(["-q", "audit"])
        .assert()
        .success();
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(report).unwrap()).unwrap();
    assert_eq!(
        report["sequence_types"],
        serde_json::json!({"AID": 1, "AMID": 1})
    );
    assert_eq!(
        report["images_per_class"],
        serde_json::json!({"ID": 2, "MID": 1})
    );
    // Two ID images in different episodes: inclusive; MID and ID in one episode: exclusive.
    assert_eq!(
        report["pair_counts"],
        serde_json::json!({"exclusive": 2, "inclusive": 1, "independent": 0})
    );
    assert!(
        report["class_purity"].is_null(),
        "no ground truth in that bag"
    );
}
