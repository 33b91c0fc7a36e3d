//! The two binaries: `unbolt` starts without libtorch and hands the network commands to
//! `unbolt-torch` beside it. What a process loads is read from glibc's loader trace
//! (`LD_DEBUG=libs`), with libc as the control that the trace is there at all.

use predicates::prelude::*;

use crate::support::{unbolt, unbolt_in};

/// The libraries the dynamic loader reported loading, from `LD_DEBUG=libs` output.
fn loaded(stderr: &[u8]) -> String {
    let text = String::from_utf8_lossy(stderr);
    assert!(
        text.contains("libc.so"),
        "no loader trace (LD_DEBUG=libs) in:\n{text}"
    );
    text.into_owned()
}

#[test]
fn the_front_binary_never_loads_libtorch() {
    for args in [
        &["--version"][..],
        &["--help"],
        &["config"],
        &["train", "--help"],
        &["evaluate", "--help"],
    ] {
        let out = unbolt()
            .args(args)
            .env("LD_DEBUG", "libs")
            .assert()
            .success();
        let trace = loaded(&out.get_output().stderr);
        assert!(
            !trace.contains("libtorch") && !trace.contains("libc10"),
            "unbolt {args:?} loaded libtorch"
        );
    }
}

#[test]
fn network_commands_are_handed_to_unbolt_torch() {
    let dir = tempfile::tempdir().unwrap();
    for args in [
        &["train"][..],
        &["embed"],
        &["view", "training", "--save", "x.rrd"],
    ] {
        // Nothing to read yet: the failure is unbolt-torch's, with libtorch loaded, and
        // its exit code (bad input) comes through.
        let out = unbolt_in(dir.path())
            .args(args)
            .env("LD_DEBUG", "libs")
            .assert()
            .code(3);
        let trace = loaded(&out.get_output().stderr);
        assert!(
            trace.contains("libtorch_cpu"),
            "unbolt {args:?} did not run in unbolt-torch"
        );
    }
}

#[test]
fn without_unbolt_torch_beside_it_the_front_says_what_is_missing() {
    let dir = tempfile::tempdir().unwrap();
    let alone = dir.path().join("unbolt");
    std::fs::copy(env!("CARGO_BIN_EXE_unbolt"), &alone).unwrap();
    let run_dir = dir.path().join("run");
    assert_cmd::Command::new(&alone)
        .arg("--run-dir")
        .arg(&run_dir)
        .arg("train")
        .assert()
        .code(1)
        .stderr(
            predicate::str::contains(dir.path().join("unbolt-torch").display().to_string())
                .and(predicate::str::contains("cargo build --release")),
        );
    assert!(!run_dir.exists(), "nothing may be written");
    assert_cmd::Command::new(&alone)
        .arg("config")
        .assert()
        .success()
        .stdout(predicate::str::contains("[train]"));
}

#[test]
fn an_unbolt_torch_of_other_code_than_the_front_is_refused() {
    // What `cargo run` leaves after an edit: a rebuilt front beside an old unbolt-torch.
    let dir = tempfile::tempdir().unwrap();
    assert_cmd::Command::new(env!("CARGO_BIN_EXE_unbolt-torch"))
        .arg("--run-dir")
        .arg(dir.path().join("run"))
        .arg("train")
        .env("UNBOLT_FRONT_BUILD", "0000000000000000")
        .assert()
        .code(1)
        .stderr(
            predicate::str::contains("other code than unbolt")
                .and(predicate::str::contains("cargo build --release")),
        );
    assert!(!dir.path().join("run").exists(), "nothing may be written");
    // Handed over by its own front, it runs.
    unbolt().args(["train", "--help"]).assert().success();
    unbolt_in(dir.path())
        .arg("embed")
        .assert()
        .code(3)
        .stderr(predicate::str::contains("other code").not());
}
