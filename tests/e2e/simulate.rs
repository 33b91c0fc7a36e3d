//! `unbolt simulate`: recording, the run-directory contract, determinism, bad input,
//! and the files read by an independent MCAP reader.

use predicates::prelude::*;

use crate::support::{interop_python, repo_root, rerun_binary, unbolt_in};

#[test]
fn simulate_records_mcap_with_a_manifest_and_skips_when_unchanged() {
    let dir = tempfile::tempdir().unwrap();
    unbolt_in(dir.path())
        .args(["simulate", "--episodes", "9", "--seed", "3"])
        .assert()
        .success();
    let file = dir.path().join("raw/demos-0000.mcap");
    assert!(file.exists());
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("manifests/simulate.json")).unwrap())
            .unwrap();
    assert_eq!(manifest["stage"], "simulate");
    assert_eq!(manifest["summary"]["episodes_written"], 9);
    assert_eq!(manifest["config"]["simulate"]["seed"], 3);
    assert!(manifest["outputs"]["raw"].as_str().unwrap().len() == 64);

    unbolt_in(dir.path())
        .args(["simulate", "--episodes", "9", "--seed", "3"])
        .assert()
        .success()
        .stderr(predicate::str::contains("up to date"));
    unbolt_in(dir.path())
        .args(["--force", "simulate", "--episodes", "9", "--seed", "3"])
        .assert()
        .success()
        .stderr(predicate::str::contains("recorded 9 episodes"));
    // A changed flag is a changed config: the stage runs again.
    unbolt_in(dir.path())
        .args(["simulate", "--episodes", "9", "--seed", "4"])
        .assert()
        .success()
        .stderr(predicate::str::contains("recorded 9 episodes"));
}

/// What this guarantees: the same seed and config record the same MCAP bytes, on the
/// machine the test runs on, whatever the run directory.
#[test]
fn the_same_seed_gives_the_same_bytes_in_another_run_directory() {
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    for dir in [&a, &b] {
        unbolt_in(dir.path())
            .args([
                "-q",
                "simulate",
                "--episodes",
                "6",
                "--scenario",
                "obstacle",
                "--sigma-mm",
                "6",
                "--encoding",
                "png",
            ])
            .assert()
            .success();
    }
    let read = |d: &tempfile::TempDir| std::fs::read(d.path().join("raw/demos-0000.mcap")).unwrap();
    assert!(read(&a) == read(&b));
}

#[test]
fn a_bad_config_value_is_named_and_nothing_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("unbolt.toml");
    std::fs::write(&config, "[sim.camera]\ndifficulty = 3.0\n").unwrap();
    unbolt_in(&dir.path().join("run"))
        .arg("--config")
        .arg(&config)
        .args(["simulate", "--episodes", "2"])
        .assert()
        .code(2)
        .stderr(predicate::str::contains("camera.difficulty"));
    assert!(!dir.path().join("run/raw").exists());
}

#[test]
fn a_bad_flag_value_is_a_usage_error() {
    let dir = tempfile::tempdir().unwrap();
    unbolt_in(dir.path())
        .args(["simulate", "--type", "AXI"])
        .assert()
        .code(2)
        .stderr(predicate::str::contains("AXI"));
}

#[test]
fn an_independent_ros2_mcap_reader_decodes_every_message() {
    let Some(python) = interop_python() else {
        eprintln!(
            "no Python with mcap + mcap-ros2-support here (CI provides one through UNBOLT_PYTHON); check not run"
        );
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    for (sub, encoding) in [("rgb", "rgb8"), ("png", "png")] {
        let run = dir.path().join(sub);
        unbolt_in(&run)
            .args(["-q", "simulate", "--episodes", "12", "--encoding", encoding])
            .assert()
            .success();
        let mut check = std::process::Command::new(&python);
        check
            .arg(repo_root().join("tools/mcap_interop_check.py"))
            .arg(run.join("raw"));
        if let Some(rerun) = rerun_binary() {
            check.arg("--rerun").arg(rerun);
        }
        let out = check.output().unwrap();
        assert!(
            out.status.success(),
            "interop check failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(report["episodes"], 12);
        assert_eq!(report["messages_per_topic"]["/unbolt/episode_start"], 12);
        if std::env::var_os("UNBOLT_RERUN").is_some() {
            assert_eq!(report["rerun_import_checked"], true);
        }
    }
}

#[test]
fn a_static_type_can_be_named_by_its_full_sequence() {
    let dir = tempfile::tempdir().unwrap();
    unbolt_in(dir.path())
        .args(["simulate", "--episodes", "5", "--type", "AMID"])
        .assert()
        .success()
        .stderr(predicate::str::contains("AMID"));
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("manifests/simulate.json")).unwrap())
            .unwrap();
    assert_eq!(manifest["config"]["sim"]["scenario"]["static_type"], "AMI");
}
