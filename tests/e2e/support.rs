//! Helpers shared by the end-to-end tests.

use std::path::{Path, PathBuf};

use assert_cmd::Command;

/// The built binary, with a clean log environment.
pub fn unbolt() -> Command {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_unbolt"));
    cmd.env_remove("RUST_LOG");
    cmd
}

/// `unbolt --run-dir DIR …`.
pub fn unbolt_in(run_dir: &Path) -> Command {
    let mut cmd = unbolt();
    cmd.arg("--run-dir").arg(run_dir);
    cmd
}

/// The repository's root.
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// A Python interpreter that has the independent MCAP readers (`mcap`,
/// `mcap-ros2-support`): `$UNBOLT_PYTHON` when set (CI sets it, and then the check is
/// required), else `python3` if it has them, else none.
pub fn interop_python() -> Option<String> {
    if let Ok(python) = std::env::var("UNBOLT_PYTHON") {
        return Some(python);
    }
    let ok = std::process::Command::new("python3")
        .args(["-c", "import mcap, mcap_ros2"])
        .output()
        .is_ok_and(|o| o.status.success());
    ok.then(|| "python3".to_owned())
}

/// The `rerun` binary (from the PyPI rerun-sdk 0.36.3 wheel) for checking Rerun's MCAP
/// import: `$UNBOLT_RERUN` when set (CI), else `rerun` on PATH, else none.
pub fn rerun_binary() -> Option<String> {
    if let Ok(rerun) = std::env::var("UNBOLT_RERUN") {
        return Some(rerun);
    }
    let ok = std::process::Command::new("rerun")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    ok.then(|| "rerun".to_owned())
}
