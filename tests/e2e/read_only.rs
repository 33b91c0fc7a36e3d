//! Readers of a finished run. On a read-only mount (an archive, a container volume, a
//! colleague's run) every command that only reads, and every stage that is up to date,
//! works without writing; a stage that must run, and a directory holding an unfinished
//! commit, are refused saying why. The mount is a real read-only bind mount made in a
//! private user and mount namespace (`unshare -rm`), so no root is needed; where the
//! system does not allow one, the test says it was skipped. And a reader that meets a
//! commit in the middle reads the old version or the new, never half of each.

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::support::unbolt_in;

const CONFIG: &str = "[train]\nepochs = 1\nbatch_size = 4\npairs_per_epoch = 8\nvalidation_fraction = 0.3\n[train.arch]\ninput_px = 64\nheader_channels = 4\nencoder_modules = 3\nencoder_downsamplings = 3\npool_kernel_px = 2\nlatent_dim = 4\ncbam_reduction = 4\n[cluster]\nrule = \"incorrect-sequences\"\nk_min = 2\nk_max = 4\n[cluster.gmm]\nreg_covariance = 0.01\n";

/// Runs `commands` (one per line, each `name: args…`) with the run directory bind-mounted
/// read-only at `ro`; returns per command its exit code and stderr, or None when no
/// read-only mount can be made here.
fn on_read_only_mount(
    run: &Path,
    ro: &Path,
    config: &Path,
    commands: &[(&str, &str)],
) -> Option<Vec<(i32, String)>> {
    let bin = env!("CARGO_BIN_EXE_unbolt");
    let out = ro.parent().unwrap().join("out");
    std::fs::create_dir_all(&out).unwrap();
    let mut script = format!(
        "mount --bind '{}' '{}' && mount -o remount,bind,ro '{}' || {{ echo no-mount; exit 0; }}\n",
        run.display(),
        ro.display(),
        ro.display()
    );
    for (i, (_, args)) in commands.iter().enumerate() {
        script.push_str(&format!(
            "'{bin}' -q --run-dir '{}' --config '{}' {args} >/dev/null 2>'{}/{i}.err'; echo $? > '{}/{i}.code'\n",
            ro.display(),
            config.display(),
            out.display(),
            out.display()
        ));
    }
    let status = Command::new("unshare")
        .args(["-rm", "sh", "-c", &script])
        .output();
    let output = match status {
        Ok(o) if o.status.success() => o,
        other => {
            eprintln!("SKIPPED: no private mount namespace here ({other:?})");
            return None;
        }
    };
    if String::from_utf8_lossy(&output.stdout).contains("no-mount") {
        eprintln!("SKIPPED: a read-only bind mount cannot be made here");
        return None;
    }
    Some(
        (0..commands.len())
            .map(|i| {
                let code = std::fs::read_to_string(out.join(format!("{i}.code"))).unwrap();
                let err = std::fs::read_to_string(out.join(format!("{i}.err"))).unwrap();
                (code.trim().parse().unwrap(), err)
            })
            .collect(),
    )
}

/// A run through operators, with its config, in a temporary directory.
fn finished_run() -> (tempfile::TempDir, PathBuf, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("unbolt.toml");
    std::fs::write(&config, CONFIG).unwrap();
    let run = dir.path().join("run");
    unbolt_in(&run)
        .args(["-q", "simulate", "--episodes", "30"])
        .assert()
        .success();
    for stage in ["ingest", "relate", "train", "embed", "cluster", "operators"] {
        unbolt_in(&run)
            .arg("--config")
            .arg(&config)
            .args(["-q", stage])
            .assert()
            .success();
    }
    (dir, run, config)
}

#[test]
fn a_finished_run_on_a_read_only_mount_is_read_and_up_to_date_stages_skip() {
    let (dir, run, config) = finished_run();
    let ro = dir.path().join("ro");
    std::fs::create_dir_all(&ro).unwrap();
    let rrd = dir.path().join("episode.rrd");
    let view = format!("view training --save '{}'", rrd.display());
    let commands = [
        ("cluster, up to date", "cluster"),
        ("operators, up to date", "operators"),
        ("relate, up to date", "relate"),
        ("plan", "plan --episode static-s0-e000000 --step 1"),
        ("execute", "execute --type AID --seed 5"),
        ("view", view.as_str()),
        ("cluster, forced", "--force cluster"),
    ];
    let Some(results) = on_read_only_mount(&run, &ro, &config, &commands) else {
        return;
    };
    for ((what, _), (code, err)) in commands.iter().zip(&results).take(6) {
        assert_eq!(*code, 0, "{what} on a read-only run: {err}");
    }
    let (code, err) = &results[6];
    assert_eq!(*code, 1, "a stage that must write: {err}");
    assert!(
        err.contains("cannot be written")
            && err.contains("`cluster`, which is not up to date, must write"),
        "{err}"
    );

    // An unfinished commit on read-only media: refused, with what to do.
    std::fs::create_dir_all(run.join(".staging/cluster-1")).unwrap();
    let Some(results) = on_read_only_mount(
        &run,
        &ro,
        &config,
        &[("plan", "plan --episode static-s0-e000000 --step 1")],
    ) else {
        return;
    };
    let (code, err) = &results[0];
    assert_eq!(*code, 3, "{err}");
    assert!(
        err.contains("an unfinished commit") && err.contains("where it is writable"),
        "{err}"
    );
}

/// `execute` started while `train` commits a new model, paused with the old model moved
/// aside and the new one not yet in place (commit step 3: the journal, `model/` aside):
/// it waits for the commit and plans with the new model, instead of failing on a
/// missing `config.json`.
#[test]
fn a_reader_in_the_middle_of_a_commit_reads_a_whole_version() {
    let (_dir, run, config) = finished_run();
    let train = std::process::Command::new(env!("CARGO_BIN_EXE_unbolt"))
        .arg("--run-dir")
        .arg(&run)
        .arg("--config")
        .arg(&config)
        .args(["-q", "--force", "train"])
        .env("UNBOLT_FAULT_COMMIT_PAUSE", "3")
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let started = std::time::Instant::now();
    let journal = |run: &Path| {
        std::fs::read_dir(run.join(".staging")).is_ok_and(|entries| {
            entries
                .flatten()
                .any(|e| e.file_name().to_string_lossy().ends_with(".commit.json"))
        })
    };
    while !journal(&run) || run.join("model").exists() {
        assert!(
            started.elapsed() < std::time::Duration::from_secs(120),
            "train never reached its commit"
        );
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    unbolt_in(&run)
        .arg("--config")
        .arg(&config)
        .args(["execute", "--type", "AID", "--seed", "5"])
        .assert()
        .success();
    let out = train.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}
