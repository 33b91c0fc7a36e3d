//! Fault injection on tiny data: a process killed at every step of a commit and in the
//! middle of a stage, two writers on one run directory, a full disk (a file-size limit,
//! no root needed), and training resumed on data that changed. What each must leave is
//! what docs/guide/run-directory.md, "What survives a crash", promises.

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use predicates::prelude::*;

use crate::support::unbolt_in;

fn manifest(run: &Path, stage: &str) -> serde_json::Value {
    let path = run.join(format!("manifests/{stage}.json"));
    serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap()
}

/// Every file of `dir` whose name says it is a leftover: a staging area, an atomic
/// write's temporary name.
fn leftovers(dir: &Path) -> Vec<String> {
    let mut found = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).unwrap() {
            let path = entry.unwrap().path();
            let name = path.file_name().unwrap().to_string_lossy().into_owned();
            if name == ".staging" || name.contains(".tmp-") {
                found.push(path.display().to_string());
            } else if path.is_dir() {
                stack.push(path);
            }
        }
    }
    found
}

fn simulate(run: &Path, seed: u32) -> assert_cmd::Command {
    let mut cmd = unbolt_in(run);
    cmd.args(["simulate", "--episodes", "6", "--seed"])
        .arg(seed.to_string());
    cmd
}

/// `UNBOLT_FAULT_COMMIT_STEP=N` aborts the process at the Nth step of its commit (the
/// journal, moving the old `raw/` aside, moving the new one in, the manifest, three
/// removals). After each, the next command finds the old `raw/` with the old manifest
/// (a crash before the journal) or the new ones, complete, and nothing left over.
#[test]
fn a_kill_at_every_step_of_a_commit_leaves_the_old_or_the_new_outputs_complete() {
    let template = tempfile::tempdir().unwrap();
    let old = template.path().join("run");
    simulate(&old, 0).assert().success();
    let old_raw = manifest(&old, "simulate")["outputs"]["raw"].clone();
    for step in 1..=7 {
        let dir = tempfile::tempdir().unwrap();
        let run = dir.path().join("run");
        copy_tree(&old, &run);
        simulate(&run, 9)
            .env(unbolt_run::FAULT_COMMIT_STEP, step.to_string())
            .assert()
            .failure()
            .stderr(predicate::str::contains(format!("commit step {step}")));
        // The next command of another stage recovers first, then reads raw/.
        unbolt_in(&run)
            .arg("ingest")
            .assert()
            .success()
            .stderr(predicate::str::contains("ingest: wrote 6 episodes"));
        let m = manifest(&run, "simulate");
        let expected_seed = if step == 1 { 0 } else { 9 };
        assert_eq!(
            m["config"]["simulate"]["seed"], expected_seed,
            "step {step}"
        );
        assert_eq!(m["outputs"]["raw"] == old_raw, step == 1, "step {step}");
        // The manifest describes the files in place: the stage is up to date.
        simulate(&run, expected_seed)
            .assert()
            .success()
            .stderr(predicate::str::contains("up to date"));
        assert_eq!(leftovers(&run), Vec::<String>::new(), "step {step}");
    }
}

/// `UNBOLT_FAULT_COMMIT_FAIL=N` fails the Nth step of the commit with ENOSPC, as a full
/// disk would at the journal, a rename or the manifest. Before the manifest the command
/// fails (exit 1), and the run directory holds the old `raw/` with the old manifest and
/// nothing else, with no recovery needed; after it, the new version is committed.
#[test]
fn a_full_disk_at_every_step_of_a_commit_cleans_up_at_once() {
    let template = tempfile::tempdir().unwrap();
    let old = template.path().join("run");
    simulate(&old, 0).assert().success();
    let manifest_step = 4;
    for step in 1..=7 {
        let dir = tempfile::tempdir().unwrap();
        let run = dir.path().join("run");
        copy_tree(&old, &run);
        let attempt = simulate(&run, 9)
            .env(unbolt_run::FAULT_COMMIT_FAIL, step.to_string())
            .assert();
        let expected_seed = if step <= manifest_step {
            attempt
                .code(1)
                .stderr(predicate::str::contains("No space left on device"));
            0
        } else {
            attempt.success();
            9
        };
        // Before any other command runs: the old version or the new, and nothing else
        // when the failure came before the manifest.
        if step <= manifest_step {
            assert_eq!(leftovers(&run), Vec::<String>::new(), "step {step}");
        }
        let m = manifest(&run, "simulate");
        assert_eq!(
            m["config"]["simulate"]["seed"], expected_seed,
            "step {step}"
        );
        simulate(&run, expected_seed)
            .assert()
            .success()
            .stderr(predicate::str::contains("up to date"));
        assert_eq!(leftovers(&run), Vec::<String>::new(), "step {step}");
    }
}

/// A background `simulate` large enough to be caught in the act, and its pid once it
/// holds the run directory's lock.
fn start_long_simulate(run: &Path) -> (Child, u32) {
    let child = Command::new(env!("CARGO_BIN_EXE_unbolt"))
        .arg("--run-dir")
        .arg(run)
        .args([
            "-q",
            "--force",
            "simulate",
            "--episodes",
            "100000",
            "--seed",
            "5",
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let pid = child.id();
    let started = Instant::now();
    let staging = run.join(format!(".staging/simulate-{pid}/raw"));
    while !staging.exists() {
        assert!(
            started.elapsed() < Duration::from_secs(60),
            "the background simulate never started writing"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    (child, pid)
}

#[test]
fn a_second_writer_fails_at_once_and_a_killed_stage_keeps_the_previous_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    simulate(&run, 0).assert().success();
    let before = manifest(&run, "simulate");
    let (mut child, pid) = start_long_simulate(&run);

    // Another writer: refused at once with exit 4, naming the holder.
    unbolt_in(&run)
        .arg("ingest")
        .assert()
        .code(4)
        .stderr(predicate::str::contains(format!(
            "in use by process {pid} (running `simulate`)"
        )));
    simulate(&run, 1).assert().code(4);
    assert!(
        !run.join("dataset").exists(),
        "the refused ingest wrote nothing"
    );

    child.kill().unwrap(); // SIGKILL: no destructor, no cleanup
    child.wait().unwrap();
    assert_eq!(manifest(&run, "simulate"), before, "the old record stays");
    assert!(
        !leftovers(&run).is_empty(),
        "the killed process left its staging"
    );

    // The next writer cleans up (and says so), and the old outputs are intact.
    unbolt_in(&run).arg("ingest").assert().success().stderr(
        predicate::str::contains(format!("simulate-{pid}, left by an interrupted run"))
            .and(predicate::str::contains("ingest: wrote 6 episodes")),
    );
    assert_eq!(leftovers(&run), Vec::<String>::new());
    simulate(&run, 0)
        .assert()
        .success()
        .stderr(predicate::str::contains("up to date"));
}

/// A full disk, simulated without root by a file-size limit (`ulimit -f`, with SIGXFSZ
/// ignored so that a write past it fails with EFBIG as on a full disk).
fn with_file_size_limit(run: &Path, kib: u32, args: &str) -> std::process::Output {
    let script = format!("ulimit -f {kib} && trap '' XFSZ && exec \"$0\" --run-dir \"$1\" {args}",);
    Command::new("sh")
        .arg("-c")
        .arg(script)
        .arg(env!("CARGO_BIN_EXE_unbolt"))
        .arg(run)
        .env_remove("RUST_LOG")
        .output()
        .unwrap()
}

#[test]
fn a_full_disk_is_an_error_naming_the_file_and_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    simulate(&run, 0).assert().success();
    let before = manifest(&run, "simulate");
    let out = with_file_size_limit(&run, 64, "--force simulate --episodes 60 --seed 2");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("demos-0000.mcap") && stderr.contains("File too large"),
        "{stderr}"
    );
    assert_eq!(manifest(&run, "simulate"), before);
    assert_eq!(leftovers(&run), Vec::<String>::new());

    unbolt_in(&run).args(["-q", "ingest"]).assert().success();
    unbolt_in(&run).args(["-q", "relate"]).assert().success();
    // Training: the checkpoint is the first file past the limit.
    let config = dir.path().join("tiny.toml");
    std::fs::write(&config, crate::train::TINY_TRAIN).unwrap();
    let out = with_file_size_limit(
        &run,
        16,
        &format!("--config {} train --device cpu", config.display()),
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_ne!(out.status.code(), Some(0), "{stderr}");
    assert!(stderr.contains("epoch-0001"), "{stderr}");
    assert_eq!(leftovers(&run), Vec::<String>::new(), "{stderr}");
    assert!(!run.join("model").exists());
}

pub(crate) fn copy_tree(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let target = to.join(entry.file_name());
        if entry.file_type().unwrap().is_dir() {
            copy_tree(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), target).unwrap();
        }
    }
}

/// Every size, count and budget that makes no sense is refused before anything runs,
/// naming its key (exit 2), and nothing is written — checked before any input is read,
/// so an empty run directory is enough.
#[test]
fn values_that_would_poison_a_run_are_refused_naming_the_key() {
    let cases: &[(&str, &[&str])] = &[
        ("simulate.episodes=0", &["simulate"]),
        ("sim.camera.resolution_px=0", &["simulate"]),
        ("sim.recorder.episodes_per_file=0", &["simulate"]),
        ("sim.primitives.max_actions=0", &["simulate"]),
        ("ingest.image.crop_px=0", &["ingest"]),
        ("ingest.image.resize_px=0", &["ingest"]),
        ("ingest.source.image_tolerance_ms=0", &["ingest"]),
        ("relate.pairs_cap=0", &["relate"]),
        ("train.epochs=0", &["train"]),
        ("train.batch_size=1", &["train"]),
        ("embed.batch_size=0", &["embed"]),
        ("cluster.discovery.folds=1", &["cluster"]),
        ("execute.step_budget=0", &["execute"]),
        ("plan.max_depth=0", &["execute"]),
        ("evaluate.static_episodes=0", &["evaluate", "static"]),
    ];
    for (set, command) in cases {
        let dir = tempfile::tempdir().unwrap();
        let run = dir.path().join("run");
        let key = set.split('=').next().unwrap();
        unbolt_in(&run)
            .args(["--set", set])
            .args(*command)
            .assert()
            .code(2)
            .stderr(predicate::str::contains(key));
        let written: Vec<_> = std::fs::read_dir(&run)
            .map(|d| d.map(|e| e.unwrap().file_name()).collect())
            .unwrap_or_default();
        assert!(
            written.iter().all(|n| n == ".lock"),
            "{set}: wrote {written:?}"
        );
    }
}

/// An empty (corrupt) commit journal stops every command, naming it and the ways out;
/// a stage run with `--force` gives that commit up and runs.
#[test]
fn an_invalid_journal_is_named_and_given_up_under_force() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    simulate(&run, 0).assert().success();
    let journal = run.join(".staging/simulate-1.commit.json");
    std::fs::create_dir_all(run.join(".staging/simulate-1")).unwrap();
    std::fs::write(&journal, b"").unwrap();
    unbolt_in(&run).arg("ingest").assert().code(3).stderr(
        predicate::str::contains("is not a valid commit journal")
            .and(predicate::str::contains("--force"))
            .and(predicate::str::contains("simulate-1.commit.json")),
    );
    assert!(journal.exists(), "nothing changed without --force");
    unbolt_in(&run)
        .args(["--force", "ingest"])
        .assert()
        .success()
        .stderr(predicate::str::contains(
            "gave up the commit of the invalid journal",
        ));
    assert_eq!(leftovers(&run), Vec::<String>::new());
}
