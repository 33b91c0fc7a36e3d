//! `--shard I/N` and `--gather N` through the binary: shards run side by side as
//! separate processes, and the gathered outputs are those of one run, byte for byte;
//! a gather names the shard that is missing or was made otherwise.

use std::path::Path;

use predicates::prelude::*;

use crate::support::{unbolt, unbolt_in};

const SIMULATE: [&str; 4] = [
    "--set",
    "simulate.episodes=24",
    "--set",
    "sim.recorder.episodes_per_file=5",
];

/// Runs `args` as shards 0..count of `run`, all at once, and then the gather.
fn in_shards(run: &Path, args: &[&str], count: u32) {
    let children: Vec<_> = (0..count)
        .map(|i| {
            std::process::Command::new(env!("CARGO_BIN_EXE_unbolt"))
                .arg("--run-dir")
                .arg(run)
                .args(["-q", "-j", "1"])
                .args(args)
                .args(["--shard", &format!("{i}/{count}")])
                .env_remove("RUST_LOG")
                .spawn()
                .unwrap()
        })
        .collect();
    for mut child in children {
        assert!(
            child.wait().unwrap().success(),
            "a shard of {args:?} failed"
        );
    }
    unbolt_in(run)
        .arg("-q")
        .args(args)
        .args(["--gather", &count.to_string()])
        .assert()
        .success();
}

fn whole(run: &Path, args: &[&str]) {
    unbolt_in(run).arg("-q").args(args).assert().success();
}

/// Every file under `rel` of `a` and `b`: the same names with the same bytes.
fn same_files(a: &Path, b: &Path, rel: &str) {
    let list = |root: &Path| {
        let mut names: Vec<_> = std::fs::read_dir(root.join(rel))
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        names.sort();
        names
    };
    let names = list(a);
    assert!(!names.is_empty());
    assert_eq!(names, list(b), "{rel}");
    for name in names {
        let (x, y) = (a.join(rel).join(&name), b.join(rel).join(&name));
        if x.is_dir() {
            continue;
        }
        assert!(
            std::fs::read(&x).unwrap() == std::fs::read(&y).unwrap(),
            "{} differs",
            x.display()
        );
    }
}

#[test]
fn simulate_and_ingest_in_shards_make_the_files_of_one_run() {
    let dir = tempfile::tempdir().unwrap();
    let (one, sharded) = (dir.path().join("one"), dir.path().join("sharded"));
    let simulate: Vec<&str> = SIMULATE.iter().copied().chain(["simulate"]).collect();
    whole(&one, &simulate);
    in_shards(&sharded, &simulate, 3);
    same_files(&one, &sharded, "raw");
    whole(&one, &["ingest"]);
    in_shards(&sharded, &["ingest"], 2);
    same_files(&one, &sharded, "dataset");
    same_files(&one, &sharded, "dataset/images");
    assert!(
        sharded
            .join("shards/ingest/1-of-2/dataset/episodes.parquet")
            .is_file()
    );
    // The stages after it read the gathered tables as always.
    whole(&sharded, &["relate"]);
}

#[test]
fn shard_and_gather_mistakes_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let simulate = |extra: &[&str]| {
        let mut cmd = unbolt_in(&run);
        cmd.args(SIMULATE).arg("simulate").args(extra);
        cmd.assert()
    };
    simulate(&["--shard", "3/3"])
        .code(2)
        .stderr(predicate::str::contains("below N"));
    simulate(&["--shard", "0/2", "--gather", "2"]).code(2);
    simulate(&["--gather", "0"]).code(2);
    simulate(&["--shard", "0/6"])
        .code(2)
        .stderr(predicate::str::contains("make only 5 files"));
    simulate(&["--shard", "0/2"]).success();
    simulate(&["--gather", "2"])
        .code(3)
        .stderr(predicate::str::contains("unbolt simulate --shard 1/2"));
    unbolt_in(&run)
        .args(SIMULATE)
        .args(["--set", "simulate.seed=9", "simulate", "--shard", "1/2"])
        .assert()
        .success();
    simulate(&["--gather", "2"]).code(3).stderr(
        predicate::str::contains("shard 1/2 of `simulate` was made with another config")
            .and(predicate::str::contains("unbolt simulate --shard 1/2")),
    );
    assert!(!run.join("raw").exists(), "nothing gathered");
    simulate(&["--shard", "1/2"]).success();
    simulate(&["--gather", "2"]).success();
    unbolt().args(["evaluate", "--help"]).assert().stdout(
        predicate::str::contains("--shard <I/N>").and(predicate::str::contains("--gather <N>")),
    );
}

const TINY: &str = "[train]\nepochs = 1\nbatch_size = 4\npairs_per_epoch = 8\nvalidation_fraction = 0.3\n[train.arch]\ninput_px = 64\nheader_channels = 4\nencoder_modules = 3\nencoder_downsamplings = 3\npool_kernel_px = 2\nlatent_dim = 4\ncbam_reduction = 4\n[cluster]\nk_min = 2\nk_max = 4\n[cluster.gmm]\nreg_covariance = 0.01\n";

#[test]
fn evaluate_in_shards_gives_the_table_of_one_run() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("unbolt.toml");
    std::fs::write(&config, TINY).unwrap();
    let run = dir.path().join("run");
    let config_arg = config.to_str().unwrap();
    let with_config = |args: &[&str]| -> Vec<String> {
        ["--config", config_arg]
            .iter()
            .chain(args)
            .map(|s| s.to_string())
            .collect()
    };
    whole(&run, &["simulate", "--episodes", "30"]);
    for stage in ["ingest", "relate", "train", "embed", "cluster", "operators"] {
        unbolt_in(&run)
            .arg("-q")
            .args(with_config(&[stage]))
            .assert()
            .success();
    }
    // An experiment whole, then in shards: the rows and the summary, byte for byte.
    let gathers_like_one_run = |args: &[&str], experiment: &str, shards: u32| {
        whole(&run, args);
        let table = |name: &str| std::fs::read(run.join("eval").join(experiment).join(name));
        let (rows, summary) = (table("episodes.parquet"), table("summary.json"));
        in_shards(&run, args, shards);
        assert!(
            table("episodes.parquet").unwrap() == rows.unwrap(),
            "{experiment} rows"
        );
        assert!(
            table("summary.json").unwrap() == summary.unwrap(),
            "{experiment} summary"
        );
    };
    let static_ = with_config(&["evaluate", "static", "--episodes", "9"]);
    let args: Vec<&str> = static_.iter().map(String::as_str).collect();
    gathers_like_one_run(&args, "static", 4);
    // Dynamic: ten conditions of two episodes, split across conditions by three shards.
    let dynamic = with_config(&["evaluate", "dynamic", "--episodes", "2"]);
    gathers_like_one_run(
        &dynamic.iter().map(String::as_str).collect::<Vec<_>>(),
        "dynamic",
        3,
    );
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(run.join("manifests/evaluate-static.json")).unwrap())
            .unwrap();
    assert_eq!(manifest["config"]["sharding"]["gather"]["shards"], 4);
    unbolt_in(&run)
        .args(&args)
        .args(["--shard", "0/2", "--compare", "."])
        .assert()
        .code(2);
    unbolt_in(&run)
        .args(&args)
        .args(["--gather", "4", "--trace"])
        .arg(dir.path().join("traces"))
        .assert()
        .code(2)
        .stderr(predicate::str::contains("no trace to save"));
}

/// The lock across processes, with util-linux's flock(1) as the other process: while
/// something holds the run directory's lock shared (as running shards do), another
/// shard starts and a stage that writes the run directory is refused with exit 4; while
/// something holds it alone, a shard is refused too.
#[test]
fn shards_share_the_run_directory_and_writers_wait_for_none() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    std::fs::create_dir_all(&run).unwrap();
    let lock = run.join(".lock");
    std::fs::write(&lock, "").unwrap();
    let hold = |mode: &str| {
        let child = std::process::Command::new("flock")
            .args(["--no-fork", mode, lock.to_str().unwrap(), "sleep", "30"])
            .spawn()
            .expect("flock(1) from util-linux");
        // Wait until it holds the lock: an exclusive try from here fails then.
        let held = (0..100).any(|_| {
            std::thread::sleep(std::time::Duration::from_millis(20));
            let probe = std::process::Command::new("flock")
                .args(["-n", "-x", lock.to_str().unwrap(), "true"])
                .status()
                .unwrap();
            !probe.success()
        });
        assert!(held, "flock {mode} did not take the lock");
        child
    };
    let simulate = |extra: &[&str]| {
        let mut cmd = unbolt_in(&run);
        cmd.args(SIMULATE).arg("simulate").args(extra);
        cmd.assert()
    };
    let mut shared = hold("-s");
    simulate(&["--shard", "0/2"]).success();
    simulate(&[])
        .code(4)
        .stderr(predicate::str::contains("is in use"));
    shared.kill().unwrap();
    shared.wait().unwrap();
    let mut alone = hold("-x");
    simulate(&["--shard", "1/2"]).code(4);
    alone.kill().unwrap();
    alone.wait().unwrap();
    simulate(&["--shard", "1/2"]).success();
    simulate(&["--gather", "2"]).success();
}
