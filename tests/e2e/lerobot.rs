//! `unbolt export lerobot`: a run's dataset as a LeRobot dataset (format v3.0), read
//! back by pyarrow against the run's own tables, and by the `lerobot` package itself
//! where a Python with it is given (`UNBOLT_LEROBOT_PYTHON`: its install is about 7.5 GB
//! with PyTorch's CUDA wheels, too heavy for CI's venv; `tools/lerobot_venv.sh` makes
//! one).

use std::path::Path;

use predicates::prelude::*;

use crate::support::{interop_python, repo_root, unbolt_in};

fn python_script(python: &str, script: &str, args: &[&Path]) -> serde_json::Value {
    let out = std::process::Command::new(python)
        .arg(repo_root().join("tests/e2e").join(script))
        .args(args)
        .env("HF_HOME", args[0].with_file_name("hf-home"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{script}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    serde_json::from_str(stdout.lines().last().unwrap()).unwrap()
}

#[test]
fn the_export_is_a_lerobot_dataset_of_the_run() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    unbolt_in(&run)
        .args(["-q", "simulate", "--episodes", "12"])
        .assert()
        .success();
    let out = dir.path().join("lerobot");
    // Before ingest there is no dataset to export.
    unbolt_in(&run)
        .args(["export", "lerobot"])
        .arg(&out)
        .assert()
        .code(3)
        .stderr(predicate::str::contains("run `unbolt ingest` first"));
    unbolt_in(&run).args(["-q", "ingest"]).assert().success();
    unbolt_in(&run)
        .args(["export", "lerobot"])
        .arg(&out)
        .assert()
        .success()
        .stderr(predicate::str::contains("12 episodes"));
    for file in [
        "meta/info.json",
        "meta/stats.json",
        "meta/tasks.parquet",
        "meta/episodes/chunk-000/file-000.parquet",
        "data/chunk-000/file-000.parquet",
    ] {
        assert!(out.join(file).is_file(), "{file}");
    }
    // An existing directory is not written over, and nothing is left beside it.
    unbolt_in(&run)
        .args(["export", "lerobot"])
        .arg(&out)
        .assert()
        .code(3)
        .stderr(predicate::str::contains("already exists"));
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    assert!(names.iter().all(|n| !n.contains(".tmp-")), "{names:?}");

    if let Some(python) = interop_python() {
        let seen = python_script(&python, "lerobot_check.py", &[&out, &run.join("dataset")]);
        assert_eq!(seen["episodes"], 12);
    } else {
        eprintln!("SKIPPED: the pyarrow check (no Python with pyarrow; set UNBOLT_PYTHON)");
    }
    let Ok(lerobot) = std::env::var("UNBOLT_LEROBOT_PYTHON") else {
        eprintln!(
            "SKIPPED: loading with lerobot (set UNBOLT_LEROBOT_PYTHON; tools/lerobot_venv.sh)"
        );
        return;
    };
    let seen = python_script(&lerobot, "lerobot_load.py", &[&out]);
    let info: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("meta/info.json")).unwrap()).unwrap();
    assert_eq!(seen["lerobot_version"], "0.4.4");
    assert_eq!(seen["len"], info["total_frames"]);
    assert_eq!(seen["num_episodes"], 12);
    assert_eq!(seen["image_shape"], serde_json::json!([3, 64, 64]));
    assert_eq!(seen["batch_image_shape"][0], 8);
    assert_eq!(seen["last_episode_index"], 11);
    assert!(
        seen["task"]
            .as_str()
            .unwrap()
            .starts_with("Remove the bolt")
    );
    assert!(seen["stats_keys"].as_array().unwrap().len() > 3);
}
