//! The command line itself: help texts, usage errors, configuration.

use assert_cmd::Command;
use predicates::prelude::*;

fn unbolt() -> Command {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_unbolt"));
    cmd.env_remove("RUST_LOG");
    cmd
}

const SUBCOMMANDS: &[&str] = &[
    "simulate",
    "ingest",
    "relate",
    "audit",
    "train",
    "embed",
    "cluster",
    "operators",
    "plan",
    "execute",
    "evaluate",
    "view",
    "demo",
    "config",
];

#[test]
fn help_lists_every_stage_and_the_global_flags() {
    let out = unbolt()
        .arg("--help")
        .assert()
        .success()
        .get_output()
        .stdout
        .clone();
    let text = String::from_utf8(out).unwrap();
    for sub in SUBCOMMANDS {
        assert!(text.contains(sub), "--help does not mention {sub}:\n{text}");
    }
    for flag in [
        "--config",
        "--run-dir",
        "--quiet",
        "--verbose",
        "--force",
        "data/runs/default",
    ] {
        assert!(
            text.contains(flag),
            "--help does not mention {flag}:\n{text}"
        );
    }
}

#[test]
fn every_subcommand_has_help() {
    for sub in SUBCOMMANDS {
        unbolt()
            .args([sub, "--help"])
            .assert()
            .success()
            .stdout(predicate::str::contains("Usage: unbolt").and(predicate::str::contains(*sub)));
    }
}

#[test]
fn an_unknown_subcommand_is_a_usage_error() {
    unbolt()
        .arg("unbolt-everything")
        .assert()
        .code(2)
        .stderr(predicate::str::contains("unrecognized subcommand"));
}

#[test]
fn a_config_with_an_unknown_key_names_the_file_and_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.toml");
    std::fs::write(&path, "[no_such_stage]\nx = 1\n").unwrap();
    unbolt()
        .arg("--config")
        .arg(&path)
        .arg("config")
        .assert()
        .code(1)
        .stderr(
            predicate::str::contains("bad.toml").and(predicate::str::contains("no_such_stage")),
        );
}

#[test]
fn a_missing_config_file_is_an_error_naming_it() {
    unbolt()
        .args(["--config", "/nonexistent/unbolt.toml", "config"])
        .assert()
        .code(1)
        .stderr(predicate::str::contains("/nonexistent/unbolt.toml"));
}
