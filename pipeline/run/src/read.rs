//! Reading a run directory while another process may commit to it: a reader takes no
//! lock (so a finished run can be read from read-only media, and a long `evaluate` does
//! not keep `train` out), so it may meet a commit in the middle, with an output moved
//! aside or the model new and the operators old. [`RunDir::read_consistently`] notices
//! that a commit ran while it read (a journal in `.staging/` before or after, or the
//! manifests changed in between), waits for the commit to finish, and reads again.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use crate::RunDir;

/// How often a reader looks again for the end of a commit.
const POLL: Duration = Duration::from_millis(50);
/// How long a reader waits for a commit before reading anyway (a commit is renames and
/// one manifest: milliseconds, unless the disk is failing).
const WAIT_FOR_COMMIT: Duration = Duration::from_secs(30);
/// Reads before giving up on a consistent version (each after a commit finished).
const TRIES: usize = 5;

/// What a reader compares before and after reading.
#[derive(Debug, PartialEq, Eq)]
struct CommitState {
    /// A commit journal is present: a commit is under way.
    committing: bool,
    /// Every manifest, by name, with its bytes: a commit ends by writing one.
    manifests: Vec<(PathBuf, Vec<u8>)>,
    /// When the run directory and its staging area last changed: every commit creates
    /// its journal there and renames outputs, even one that is undone before it ends.
    changed: [Option<std::time::SystemTime>; 2],
}

impl RunDir {
    fn commit_state(&self) -> CommitState {
        let committing = std::fs::read_dir(self.staging_root()).is_ok_and(|entries| {
            entries
                .flatten()
                .any(|e| crate::commit::is_journal(&e.path()))
        });
        let mut manifests: Vec<(PathBuf, Vec<u8>)> =
            std::fs::read_dir(self.root().join("manifests"))
                .map(|entries| {
                    entries
                        .flatten()
                        .map(|e| (e.path(), std::fs::read(e.path()).unwrap_or_default()))
                        .collect()
                })
                .unwrap_or_default();
        manifests.sort();
        let modified = |p: PathBuf| std::fs::metadata(p).and_then(|m| m.modified()).ok();
        CommitState {
            committing,
            manifests,
            changed: [
                modified(self.root().to_path_buf()),
                modified(self.staging_root()),
            ],
        }
    }

    /// Waits until no commit is under way, for at most [`WAIT_FOR_COMMIT`].
    fn wait_for_commit(&self) {
        let started = Instant::now();
        while self.commit_state().committing && started.elapsed() < WAIT_FOR_COMMIT {
            std::thread::sleep(POLL);
        }
    }

    /// Runs `read` (which loads what it needs from this run directory) and returns what
    /// it gave, once no commit ran while it read; when one did, waits for the commit to
    /// finish and reads again, so the result is one consistent version, the old or the
    /// new. An error `read` met during a commit is such a case too (an output moved
    /// aside for a moment): it is read again, and only an error that stays is returned.
    pub fn read_consistently<T, E>(&self, mut read: impl FnMut() -> Result<T, E>) -> Result<T, E> {
        for _ in 0..TRIES {
            let before = self.commit_state();
            let attempt = read();
            let after = self.commit_state();
            if !before.committing && before == after {
                return attempt;
            }
            tracing::info!(
                "{} was committed to while it was read; reading it again",
                self.root().display()
            );
            self.wait_for_commit();
        }
        // Commits kept coming: read once more after the last one finished.
        read()
    }
}

#[cfg(test)]
mod tests {
    use std::cell::Cell;

    use super::*;

    #[test]
    fn a_read_that_met_a_commit_is_read_again() {
        let dir = tempfile::tempdir().unwrap();
        let run = RunDir::new(dir.path());
        std::fs::create_dir_all(dir.path().join("manifests")).unwrap();
        std::fs::write(dir.path().join("manifests/train.json"), "old").unwrap();
        let reads = Cell::new(0);
        // The first read meets a commit: the model it loaded is replaced and the
        // manifest rewritten before it ends. The second read sees the new version.
        let got: Result<&str, String> = run.read_consistently(|| {
            reads.set(reads.get() + 1);
            if reads.get() == 1 {
                std::fs::write(dir.path().join("manifests/train.json"), "new").unwrap();
                return Err("config.json cannot be read".into());
            }
            Ok("new model")
        });
        assert_eq!(got, Ok("new model"));
        assert_eq!(reads.get(), 2);
    }

    #[test]
    fn a_read_during_a_commit_waits_for_it() {
        let dir = tempfile::tempdir().unwrap();
        let run = RunDir::new(dir.path());
        let journal = dir.path().join(".staging/train-1.commit.json");
        std::fs::create_dir_all(journal.parent().unwrap()).unwrap();
        std::fs::write(&journal, "{}").unwrap();
        let finisher = {
            let journal = journal.clone();
            std::thread::spawn(move || {
                std::thread::sleep(Duration::from_millis(200));
                std::fs::remove_file(journal).unwrap();
            })
        };
        let reads = Cell::new(0);
        let got: Result<u32, ()> = run.read_consistently(|| {
            reads.set(reads.get() + 1);
            Ok(reads.get())
        });
        finisher.join().unwrap();
        assert_eq!(got, Ok(2), "read once during the commit, once after");
    }

    #[test]
    fn a_quiet_run_directory_is_read_once() {
        let dir = tempfile::tempdir().unwrap();
        let run = RunDir::new(dir.path());
        let reads = Cell::new(0);
        let got: Result<(), ()> = run.read_consistently(|| {
            reads.set(reads.get() + 1);
            Ok(())
        });
        assert_eq!((got, reads.get()), (Ok(()), 1));
    }
}
