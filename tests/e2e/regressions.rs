//! Regression tests, each named after the bug it pins (as ripgrep keeps its
//! regressions): if one fails, that bug is back.

use predicates::prelude::*;

use crate::support::unbolt_in;

/// A corrupt record length in an MCAP file once asked for a 6 EB allocation; it must be a
/// clean error naming the file, with no table left behind.
#[test]
fn regression_corrupt_mcap_record_length_is_an_error_not_a_6_eb_allocation() {
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("huge-length.mcap");
    let mut bytes = b"\x89MCAP0\r\n".to_vec();
    bytes.push(0x01); // a Header record…
    bytes.extend_from_slice(&0x5000_0000_0000_0000u64.to_le_bytes()); // …of 6 EB
    bytes.extend_from_slice(&[0; 64]);
    std::fs::write(&bag, &bytes).unwrap();
    let run = dir.path().join("run");
    unbolt_in(&run)
        .arg("ingest")
        .arg(&bag)
        .assert()
        .code(3)
        .stderr(predicate::str::contains("huge-length.mcap"));
    assert!(!run.join("dataset").exists());
}

/// The mcap writer put schemas and channels into the summary in hash-map order, so two
/// recordings of the same seed differed byte for byte.
#[test]
fn regression_mcap_summary_is_not_in_hash_map_order() {
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    for dir in [&a, &b] {
        unbolt_in(dir.path())
            .args(["-q", "simulate", "--episodes", "4", "--seed", "9"])
            .assert()
            .success();
    }
    let read = |d: &tempfile::TempDir| std::fs::read(d.path().join("raw/demos-0000.mcap")).unwrap();
    assert!(read(&a) == read(&b), "two recordings of one seed differ");
}

/// The linker's --as-needed dropped libtorch_cuda (nothing calls into it directly), so
/// libtorch never registered CUDA and GPU machines trained on the CPU.
#[test]
fn regression_libtorch_cuda_stays_a_needed_library() {
    let out = std::process::Command::new("readelf")
        .args(["-d", env!("CARGO_BIN_EXE_unbolt-torch")])
        .output();
    let Some(out) = out.ok().filter(|o| o.status.success()) else {
        eprintln!("SKIPPED: readelf is not available");
        return;
    };
    let dynamic = String::from_utf8_lossy(&out.stdout).into_owned();
    let rpath = dynamic
        .lines()
        .find(|l| l.contains("(RUNPATH)") || l.contains("(RPATH)"))
        .and_then(|l| l.split('[').nth(1))
        .and_then(|l| l.split(']').next())
        .expect("the binary carries an rpath to libtorch");
    let has_cuda = rpath
        .split(':')
        .any(|dir| std::path::Path::new(dir).join("libtorch_cuda.so").exists());
    assert!(dynamic.contains("[libtorch_cpu.so]"), "{dynamic}");
    if has_cuda {
        assert!(
            dynamic.contains("[libtorch_cuda.so]"),
            "libtorch_cuda.so is not NEEDED:\n{dynamic}"
        );
    }
}

/// Stages were skipped as up to date after a code change, reporting results of the old
/// code: a manifest made by another build must not count as up to date.
#[test]
fn regression_stale_skip_a_changed_build_reruns_the_stage() {
    let dir = tempfile::tempdir().unwrap();
    let simulate = || {
        unbolt_in(dir.path())
            .args(["simulate", "--episodes", "3"])
            .assert()
            .success()
    };
    simulate();
    simulate().stderr(predicate::str::contains("up to date"));
    let path = dir.path().join("manifests/simulate.json");
    let mut manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    let build = manifest["build"].as_str().unwrap().to_owned();
    assert!(!build.is_empty(), "the manifest records the build");
    manifest["build"] = "an older build".into();
    std::fs::write(&path, serde_json::to_vec(&manifest).unwrap()).unwrap();
    simulate().stderr(predicate::str::contains("recorded 3 episodes"));
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    assert_eq!(manifest["build"], build.as_str());
}

/// `unbolt --run-dir R ingest x.mcap` looked for `R/x.mcap`: a path given on the command
/// line is relative to the working directory.
#[test]
fn regression_ingest_reads_relative_paths_from_the_working_directory() {
    let dir = tempfile::tempdir().unwrap();
    let made = dir.path().join("made");
    unbolt_in(&made)
        .args(["-q", "simulate", "--episodes", "2"])
        .assert()
        .success();
    unbolt_in(&dir.path().join("other"))
        .current_dir(dir.path())
        .args(["ingest", "made/raw/demos-0000.mcap"])
        .assert()
        .success();
    assert!(dir.path().join("other/dataset/steps.parquet").exists());
}
