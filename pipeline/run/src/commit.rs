//! The commit of a stage's outputs, crash-safe at every step, and the recovery that
//! finishes or rolls back a commit a crashed process left behind.
//!
//! A stage writes its outputs into `.staging/<stage>-<pid>/`. Once they are complete the
//! commit writes a journal, `.staging/<stage>-<pid>.commit.json`, naming the outputs and
//! the manifest to write; from that moment the commit is decided and will be finished.
//! Then each output's previous version is moved aside into `.staging/<stage>-<pid>.old/`
//! and the staged one renamed into place, the manifest is written, and the aside copies,
//! the staging area and last the journal are removed.
//!
//! Recovery, run by the next process that holds the run directory's lock:
//! - a journal: the commit is rolled forward (each output not yet in place is moved in,
//!   the journal's manifest written), whatever step the crash came at;
//! - a staging area without a journal: the crash came before the commit was decided;
//!   the staged files are removed and the previous outputs, never touched, stay;
//! - temporary files of atomic writes (`.name.tmp-<pid>`) anywhere in the run
//!   directory: removed.
//!
//! So after any crash the next command finds, for every stage, either the old outputs
//! with the old manifest or the new outputs with the new manifest, complete.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::{Manifest, RunDir, RunError};

/// The record that decides a commit: written before the first output moves.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub(crate) struct Journal {
    /// The manifest name of the stage.
    pub(crate) stage: String,
    /// The process that committed.
    pub(crate) pid: u32,
    /// The outputs, relative to the run directory, in the order they are moved in.
    pub(crate) outputs: Vec<PathBuf>,
    /// The manifest to write once every output is in place.
    pub(crate) manifest: Manifest,
}

/// Where one commit keeps its files, all under `.staging/`.
#[derive(Debug, Clone)]
pub(crate) struct CommitPaths {
    /// The staged outputs (`<stage>-<pid>/`).
    pub(crate) staging: PathBuf,
    /// The previous outputs moved aside (`<stage>-<pid>.old/`).
    pub(crate) aside: PathBuf,
    /// The journal (`<stage>-<pid>.commit.json`).
    pub(crate) journal: PathBuf,
}

impl CommitPaths {
    /// The paths of a commit whose staging area is `staging`.
    pub(crate) fn of(staging: PathBuf) -> Self {
        let name = staging
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let parent = staging.parent().map(Path::to_path_buf).unwrap_or_default();
        Self {
            aside: parent.join(format!("{name}.old")),
            journal: parent.join(format!("{name}.commit.json")),
            staging,
        }
    }
}

/// A point where a test can stop a commit as a crash would. `UNBOLT_FAULT_COMMIT_STEP=N`
/// aborts the process at the Nth step of its next commit (the fault-injection tests kill
/// a real process there); unit tests stop the commit at step N with an error instead.
#[derive(Debug, Clone, Default)]
pub(crate) struct Faults {
    crash_at: Option<usize>,
    abort: bool,
    /// At that step, an I/O error as a full disk gives, instead of a crash.
    fail_at: Option<usize>,
    /// At that step, a pause of [`PAUSE`], so that a test can read in the middle.
    pause_at: Option<usize>,
    step: usize,
}

/// The environment variable that makes a process abort inside its next commit.
pub const FAULT_COMMIT_STEP: &str = "UNBOLT_FAULT_COMMIT_STEP";

/// The environment variable that pauses a process's next commit for [`PAUSE`] at its
/// Nth step, so that a test can read the run directory in the middle of the commit.
pub const FAULT_COMMIT_PAUSE: &str = "UNBOLT_FAULT_COMMIT_PAUSE";

/// How long [`FAULT_COMMIT_PAUSE`] pauses.
const PAUSE: std::time::Duration = std::time::Duration::from_secs(10);

/// The environment variable that makes the Nth step of a process's next commit fail
/// with an I/O error (ENOSPC), as a full disk would, instead of aborting.
pub const FAULT_COMMIT_FAIL: &str = "UNBOLT_FAULT_COMMIT_FAIL";

impl Faults {
    /// Faults as the environment asks for (none unless [`FAULT_COMMIT_STEP`] is set).
    pub(crate) fn from_env() -> Self {
        let step = |name| std::env::var(name).ok().and_then(|s| s.parse().ok());
        Self {
            crash_at: step(FAULT_COMMIT_STEP),
            abort: true,
            fail_at: step(FAULT_COMMIT_FAIL),
            pause_at: step(FAULT_COMMIT_PAUSE),
            step: 0,
        }
    }

    /// Stops at step `n` with [`Injected`] (unit tests).
    #[cfg(test)]
    pub(crate) fn stop_at(n: usize) -> Self {
        Self {
            crash_at: Some(n),
            ..Self::default()
        }
    }

    /// Fails step `n` with an I/O error, as a full disk would (unit tests).
    #[cfg(test)]
    pub(crate) fn fail_at(n: usize) -> Self {
        Self {
            fail_at: Some(n),
            ..Self::default()
        }
    }

    fn step(&mut self) -> Result<(), CommitError> {
        self.step += 1;
        if self.pause_at == Some(self.step) {
            eprintln!("{FAULT_COMMIT_PAUSE}: pausing at commit step {}", self.step);
            std::thread::sleep(PAUSE);
        }
        if self.fail_at == Some(self.step) {
            let full = std::io::Error::from_raw_os_error(28);
            let at = PathBuf::from(format!("(commit step {}, {FAULT_COMMIT_FAIL})", self.step));
            return Err(CommitError::Run(RunError::io("writing", at, full)));
        }
        if self.crash_at == Some(self.step) {
            if self.abort {
                eprintln!("{FAULT_COMMIT_STEP}: aborting at commit step {}", self.step);
                std::process::abort();
            }
            return Err(CommitError::Injected);
        }
        Ok(())
    }
}

/// Why a commit did not finish.
#[derive(Debug)]
pub(crate) enum CommitError {
    /// The file system failed: the commit was undone where it could be (the previous
    /// outputs and manifest back, nothing of it left), else it is finished by the next
    /// recovery.
    Run(RunError),
    /// A test stopped it as a crash would: nothing was cleaned up.
    Injected,
}

impl From<RunError> for CommitError {
    fn from(e: RunError) -> Self {
        Self::Run(e)
    }
}

/// The number of fault points a commit of `outputs` outputs passes: the journal, two
/// renames per output, the manifest, three removals.
#[cfg(test)]
pub(crate) fn steps_of(outputs: usize) -> usize {
    1 + 2 * outputs + 1 + 3
}

/// Commits the staged outputs of `journal` and writes its manifest. The staged tree is
/// synced first, and every rename's directory after it, so that once the journal is on
/// disk a power loss leaves what recovery needs.
///
/// When the file system fails (a full disk, an I/O error) before the manifest is
/// written, the commit is undone: the previous outputs go back, and the journal, the
/// staging area and the temporary files are removed, so the run directory holds the
/// old version and nothing else. After the manifest the new version is complete; a
/// failure to remove the commit's files is then only warned about (the next command's
/// recovery removes them).
pub(crate) fn commit(
    run: &RunDir,
    paths: &CommitPaths,
    journal: &Journal,
    faults: &mut Faults,
) -> Result<(), CommitError> {
    let json = serde_json::to_vec_pretty(journal).map_err(|source| RunError::Manifest {
        path: paths.journal.clone(),
        source,
    })?;
    let decided = faults
        .step()
        .and_then(|()| Ok(crate::atomic::sync_tree(&paths.staging)?))
        .and_then(|()| Ok(crate::write_atomic(&paths.journal, &json)?));
    if let Err(e) = decided {
        if let CommitError::Run(_) = e {
            // Not decided: the previous outputs were never touched.
            let _ = remove_if_exists(&paths.journal);
            let _ = remove_if_exists(&paths.staging);
            let _ = remove_if_exists(&paths.aside);
            if let Some(root) = paths.journal.parent() {
                let _ = std::fs::remove_dir(root);
            }
        }
        return Err(e);
    }
    match move_in(run, paths, journal, faults) {
        Ok(()) => {}
        // The manifest was renamed into place and only its directory's sync failed: the
        // new version is complete, and undoing it would pair the new manifest with the
        // old outputs.
        Err(CommitError::Run(e)) if manifest_in_place(run, journal) => {
            tracing::warn!(
                "`{}` is committed, but syncing its manifest failed ({e})",
                journal.stage
            );
        }
        Err(CommitError::Run(e)) => {
            if let Err(undo) = undo(run, paths, journal) {
                tracing::warn!(
                    "the commit of `{}` failed and could not be undone ({undo}); the next command finishes it",
                    journal.stage
                );
            }
            return Err(CommitError::Run(e));
        }
        Err(injected) => return Err(injected),
    }
    match clean_up(paths, faults) {
        Err(CommitError::Run(e)) => {
            tracing::warn!(
                "`{}` is committed, but its staging files could not be removed ({e}); the next command removes them",
                journal.stage
            );
            Ok(())
        }
        other => other,
    }
}

/// Moves every output not yet in place into place, writes the manifest, removes the
/// commit's files: the second half of a commit, and what recovery does with a journal.
fn roll_forward(
    run: &RunDir,
    paths: &CommitPaths,
    journal: &Journal,
    faults: &mut Faults,
) -> Result<(), CommitError> {
    move_in(run, paths, journal, faults)?;
    clean_up(paths, faults)
}

/// Each output not yet in place moved in (the previous one aside), then the manifest.
fn move_in(
    run: &RunDir,
    paths: &CommitPaths,
    journal: &Journal,
    faults: &mut Faults,
) -> Result<(), CommitError> {
    use crate::atomic::{parent_of, sync_dir};
    for rel in &journal.outputs {
        let staged = paths.staging.join(rel);
        let dest = run.path(rel);
        faults.step()?;
        if staged.exists() && dest.exists() {
            // A directory cannot be renamed over a non-empty one: move the old one aside.
            let aside = paths.aside.join(rel);
            remove_if_exists(&aside)?;
            create_parent(&aside)?;
            std::fs::rename(&dest, &aside).map_err(|e| RunError::io("moving aside", &dest, e))?;
            sync_dir(&parent_of(&aside))?;
        }
        faults.step()?;
        if staged.exists() {
            create_parent(&dest)?;
            std::fs::rename(&staged, &dest)
                .map_err(|e| RunError::io("moving into place", &dest, e))?;
            sync_dir(&parent_of(&dest))?;
        }
    }
    faults.step()?;
    journal.manifest.save(&run.manifest_path(&journal.stage))?;
    Ok(())
}

/// Whether the stage's manifest on disk is the one `journal` writes.
fn manifest_in_place(run: &RunDir, journal: &Journal) -> bool {
    run.manifest(&journal.stage)
        .ok()
        .flatten()
        .is_some_and(|m| {
            serde_json::to_value(&m).ok() == serde_json::to_value(&journal.manifest).ok()
        })
}

/// Undoes a decided commit whose manifest was not written: each output already moved
/// in goes back to the staging area and its previous version back into place; then the
/// journal is removed (from there on the commit is undecided, and a crash leaves
/// staged files that recovery removes) and the commit's files with it.
fn undo(run: &RunDir, paths: &CommitPaths, journal: &Journal) -> Result<(), RunError> {
    use crate::atomic::{parent_of, sync_dir};
    for rel in journal.outputs.iter().rev() {
        let staged = paths.staging.join(rel);
        let dest = run.path(rel);
        let aside = paths.aside.join(rel);
        if !staged.exists() && dest.exists() {
            create_parent(&staged)?;
            std::fs::rename(&dest, &staged)
                .map_err(|e| RunError::io("moving back out", &dest, e))?;
        }
        if aside.exists() {
            create_parent(&dest)?;
            std::fs::rename(&aside, &dest).map_err(|e| RunError::io("moving back", &dest, e))?;
            sync_dir(&parent_of(&dest))?;
        }
    }
    remove_if_exists(&paths.journal)?;
    if let Some(root) = paths.journal.parent() {
        sync_dir(root)?;
    }
    remove_if_exists(&paths.aside)?;
    remove_if_exists(&paths.staging)?;
    if let Some(root) = paths.journal.parent() {
        let _ = std::fs::remove_dir(root);
    }
    Ok(())
}

/// The commit's files removed, the journal last.
fn clean_up(paths: &CommitPaths, faults: &mut Faults) -> Result<(), CommitError> {
    faults.step()?;
    remove_if_exists(&paths.aside)?;
    faults.step()?;
    remove_if_exists(&paths.staging)?;
    faults.step()?;
    remove_if_exists(&paths.journal)?;
    if let Some(staging_root) = paths.journal.parent() {
        // Only when empty: another stage's interrupted files stay for its recovery.
        let _ = std::fs::remove_dir(staging_root);
    }
    Ok(())
}

/// What a recovery found and did, one line each (empty: the run directory was clean).
/// With `give_up_invalid` (a stage run with `--force`), a journal that cannot be read or
/// names a path outside the run directory is given up: it is removed with its staging
/// and aside directories (paths made from the journal's own file name, never from its
/// content), instead of stopping the command.
pub(crate) fn recover(run: &RunDir, give_up_invalid: bool) -> Result<Vec<String>, RunError> {
    match recover_with(run, &mut Faults::default(), give_up_invalid) {
        Ok(done) => Ok(done),
        Err(CommitError::Run(e)) => Err(e),
        Err(CommitError::Injected) => unreachable!("no faults injected"),
    }
}

fn recover_with(
    run: &RunDir,
    faults: &mut Faults,
    give_up_invalid: bool,
) -> Result<Vec<String>, CommitError> {
    let mut done = Vec::new();
    let staging_root = run.staging_root();
    let mut entries: Vec<PathBuf> = match std::fs::read_dir(&staging_root) {
        Ok(rd) => rd
            .map(|e| e.map(|e| e.path()))
            .collect::<Result<_, _>>()
            .map_err(|e| RunError::io("listing", &staging_root, e))?,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Vec::new(),
        Err(e) => return Err(RunError::io("listing", &staging_root, e).into()),
    };
    entries.sort();
    // Journals first: they decide what their staging and aside directories are for.
    // Every journal is read and checked before any is acted on.
    let mut journals = Vec::new();
    for journal_path in entries.iter().filter(|p| is_journal(p)) {
        match read_journal(run, journal_path) {
            Ok(journal) => journals.push((journal_path, journal)),
            Err(RunError::BadJournal { path, problem }) if give_up_invalid => {
                let name = path.to_string_lossy();
                let staging = PathBuf::from(name.trim_end_matches(".commit.json"));
                let paths = CommitPaths::of(staging);
                // Outputs already moved aside are the only copy of their old version:
                // giving the commit up would lose them, so that is left to a person.
                if std::fs::read_dir(&paths.aside).is_ok_and(|mut d| d.next().is_some()) {
                    return Err(RunError::BadJournal {
                        path,
                        problem: format!(
                            "{problem}, and its commit has moved previous outputs aside into {} (--force does not give up such a commit: move them back by hand)",
                            paths.aside.display()
                        ),
                    }
                    .into());
                }
                remove_if_exists(&paths.journal)?;
                remove_if_exists(&paths.aside)?;
                remove_if_exists(&paths.staging)?;
                done.push(format!(
                    "gave up the commit of the invalid journal {} ({problem}; --force): removed it and its staging area",
                    path.display()
                ));
            }
            Err(e) => return Err(e.into()),
        }
    }
    for (journal_path, journal) in journals {
        let name = journal_path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let staging = staging_root.join(name.trim_end_matches(".commit.json"));
        let paths = CommitPaths::of(staging);
        roll_forward(run, &paths, &journal, faults)?;
        done.push(format!(
            "finished the commit of `{}` that process {} left half done",
            journal.stage, journal.pid
        ));
    }
    for path in &entries {
        if is_journal(path) || !path.exists() {
            continue;
        }
        remove_if_exists(path)?;
        done.push(format!(
            "removed {}, left by an interrupted run",
            path.display()
        ));
    }
    let _ = std::fs::remove_dir(&staging_root);
    let mut temps = Vec::new();
    collect_temp_files(run.root(), &mut temps)?;
    for tmp in temps {
        remove_if_exists(&tmp)?;
        done.push(format!(
            "removed {}, a temporary file of an interrupted write",
            tmp.display()
        ));
    }
    Ok(done)
}

/// What a run directory holds that recovery would act on (an interrupted commit or
/// write), described for a message; None when it is clean.
pub(crate) fn pending(run: &RunDir) -> Result<Option<String>, RunError> {
    let staging_root = run.staging_root();
    let staged = match std::fs::read_dir(&staging_root) {
        Ok(mut rd) => rd.next().is_some(),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => false,
        Err(e) => return Err(RunError::io("listing", &staging_root, e)),
    };
    if staged {
        return Ok(Some(format!(
            "an unfinished commit ({})",
            staging_root.display()
        )));
    }
    let mut temps = Vec::new();
    collect_temp_files(run.root(), &mut temps)?;
    Ok(temps.first().map(|t| {
        format!(
            "the temporary file of an interrupted write ({})",
            t.display()
        )
    }))
}

/// Reads a journal and checks that everything it names lies inside the run directory:
/// its outputs are relative paths of plain components that reach no symbolic link out
/// of it, and its stage is a plain name (its manifest goes to `manifests/<stage>.json`).
fn read_journal(run: &RunDir, path: &Path) -> Result<Journal, RunError> {
    let bad = |problem: String| RunError::BadJournal {
        path: path.to_path_buf(),
        problem,
    };
    let bytes = std::fs::read(path).map_err(|e| RunError::io("reading", path, e))?;
    let journal: Journal = serde_json::from_slice(&bytes)
        .map_err(|e| bad(format!("is not a valid commit journal ({e})")))?;
    let plain = |p: &Path| {
        !p.as_os_str().is_empty()
            && p.components()
                .all(|c| matches!(c, std::path::Component::Normal(_)))
    };
    if !plain(Path::new(&journal.stage)) || Path::new(&journal.stage).components().count() != 1 {
        return Err(bad(format!(
            "names the stage {:?}, which is not a plain name",
            journal.stage
        )));
    }
    let root =
        std::fs::canonicalize(run.root()).map_err(|e| RunError::io("resolving", run.root(), e))?;
    for rel in &journal.outputs {
        if !plain(rel) {
            return Err(bad(format!(
                "names the output {}, which is not a path inside the run directory",
                rel.display()
            )));
        }
        // The deepest ancestor that exists must resolve inside the run directory.
        let mut at = run.path(rel);
        while !at.exists() && at.pop() {}
        let resolved = std::fs::canonicalize(&at).map_err(|e| RunError::io("resolving", &at, e))?;
        if !resolved.starts_with(&root) {
            return Err(bad(format!(
                "names the output {}, which leads outside the run directory (through {})",
                rel.display(),
                at.display()
            )));
        }
    }
    Ok(journal)
}

pub(crate) fn is_journal(path: &Path) -> bool {
    path.file_name()
        .is_some_and(|n| n.to_string_lossy().ends_with(".commit.json"))
}

/// Whether `name` is an atomic write's temporary name (`.name.tmp-<pid>`).
pub(crate) fn is_temp_name(name: &str) -> bool {
    name.starts_with('.')
        && name
            .rsplit_once(".tmp-")
            .is_some_and(|(_, pid)| !pid.is_empty() && pid.bytes().all(|b| b.is_ascii_digit()))
}

fn collect_temp_files(dir: &Path, out: &mut Vec<PathBuf>) -> Result<(), RunError> {
    let entries = match std::fs::read_dir(dir) {
        Ok(rd) => rd,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(RunError::io("listing", dir, e)),
    };
    for entry in entries {
        let entry = entry.map_err(|e| RunError::io("listing", dir, e))?;
        let path = entry.path();
        let kind = entry
            .file_type()
            .map_err(|e| RunError::io("listing", &path, e))?;
        if is_temp_name(&entry.file_name().to_string_lossy()) {
            // A file, or a directory written whole and renamed (a checkpoint).
            out.push(path);
        } else if kind.is_dir() && !path.join(crate::LOCK_FILE).exists() {
            // A directory with a lock of its own is another run directory (the
            // ablation's): its writer, not this one, cleans it.
            collect_temp_files(&path, out)?;
        }
    }
    Ok(())
}

fn create_parent(path: &Path) -> Result<(), RunError> {
    match path.parent() {
        Some(parent) => std::fs::create_dir_all(parent)
            .map_err(|e| RunError::io("creating directory", parent, e)),
        None => Ok(()),
    }
}

pub(crate) fn remove_if_exists(path: &Path) -> Result<(), RunError> {
    let result = match std::fs::symlink_metadata(path) {
        Ok(meta) if meta.is_dir() => std::fs::remove_dir_all(path),
        Ok(_) => std::fs::remove_file(path),
        Err(e) => Err(e),
    };
    match result {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(RunError::io("removing", path, e)),
    }
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;

    use super::*;

    const OUTPUTS: [&str; 2] = ["out", "b.txt"];

    fn manifest(tag: &str) -> Manifest {
        Manifest {
            stage: "make".into(),
            stage_version: 1,
            unbolt_version: "test".into(),
            build: "b".into(),
            config: serde_json::json!({ "tag": tag }),
            inputs: BTreeMap::new(),
            outputs: BTreeMap::new(),
            started_unix_secs: 0,
            duration_secs: 0.0,
            summary: serde_json::Value::Null,
        }
    }

    /// Writes one version of the outputs under `root`: a directory and a file.
    fn write_outputs(root: &Path, tag: &str) {
        std::fs::create_dir_all(root.join("out/deep")).unwrap();
        std::fs::write(root.join("out/a.txt"), tag).unwrap();
        std::fs::write(root.join("out/deep/c.txt"), tag).unwrap();
        std::fs::write(root.join("b.txt"), tag).unwrap();
    }

    /// A run directory with the old outputs and manifest in place and the new ones
    /// staged, and the commit that would move them in.
    fn prepared() -> (tempfile::TempDir, RunDir, CommitPaths, Journal) {
        let dir = tempfile::tempdir().unwrap();
        let run = RunDir::new(dir.path());
        write_outputs(dir.path(), "old");
        manifest("old").save(&run.manifest_path("make")).unwrap();
        let paths = CommitPaths::of(run.staging_root().join("make-1"));
        write_outputs(&paths.staging, "new");
        let journal = Journal {
            stage: "make".into(),
            pid: 1,
            outputs: OUTPUTS.iter().map(PathBuf::from).collect(),
            manifest: manifest("new"),
        };
        (dir, run, paths, journal)
    }

    /// Which version the run directory holds; panics unless outputs and manifest agree
    /// and are complete, and nothing of the commit is left.
    fn version(run: &RunDir) -> String {
        let read = |rel: &str| std::fs::read_to_string(run.path(rel)).unwrap();
        let tag = read("b.txt");
        assert_eq!(read("out/a.txt"), tag);
        assert_eq!(read("out/deep/c.txt"), tag);
        let m = run.manifest("make").unwrap().unwrap();
        assert_eq!(
            m.config,
            serde_json::json!({ "tag": tag }),
            "manifest and outputs differ"
        );
        assert!(!run.staging_root().exists(), "the commit left its files");
        tag
    }

    /// Writes `journal` as an interrupted commit would have left it.
    fn leave_journal(paths: &CommitPaths, journal: &serde_json::Value) {
        std::fs::create_dir_all(paths.journal.parent().unwrap()).unwrap();
        std::fs::write(&paths.journal, serde_json::to_vec(journal).unwrap()).unwrap();
    }

    #[test]
    fn regression_a_journal_cannot_reach_outside_the_run_directory() {
        let outside = tempfile::tempdir().unwrap();
        let victim = outside.path().join("victim");
        std::fs::create_dir_all(victim.join("keep")).unwrap();
        std::fs::write(victim.join("keep/file"), "mine").unwrap();
        for bad in [
            victim.join("keep").display().to_string(),
            "../victim/keep".to_owned(),
            "out/../../victim".to_owned(),
            "linked/keep".to_owned(),
        ] {
            let (_dir, run, paths, journal) = prepared();
            // A link inside the run directory to a directory outside it.
            std::os::unix::fs::symlink(&victim, run.path("linked")).unwrap();
            let mut planted = serde_json::to_value(&journal).unwrap();
            planted["outputs"] = serde_json::json!(["b.txt", bad]);
            leave_journal(&paths, &planted);
            let err = recover(&run, false).unwrap_err();
            assert!(
                matches!(&err, RunError::BadJournal { path, .. } if *path == paths.journal),
                "{bad}: {err}"
            );
            let text = err.to_string();
            assert!(
                text.contains("names the output") && text.contains("remove"),
                "{text}"
            );
            assert_eq!(
                std::fs::read_to_string(victim.join("keep/file")).unwrap(),
                "mine"
            );
            // Nothing of the run was changed either: the old outputs and the staging
            // area are as the journal found them.
            assert_eq!(std::fs::read_to_string(run.path("b.txt")).unwrap(), "old");
            assert!(paths.staging.exists() && paths.journal.exists());
        }
    }

    #[test]
    fn with_force_an_invalid_journal_is_given_up_and_the_rest_recovered() {
        let (_dir, run, paths, _journal) = prepared();
        std::fs::create_dir_all(paths.journal.parent().unwrap()).unwrap();
        std::fs::write(&paths.journal, b"").unwrap();
        let done = recover(&run, true).unwrap();
        assert!(
            done[0].contains("gave up the commit of the invalid journal"),
            "{done:?}"
        );
        assert!(!run.staging_root().exists(), "{done:?}");
        // The outputs stay as the journal found them: the old version.
        assert_eq!(version(&run), "old");
    }

    #[test]
    fn with_force_an_invalid_journal_that_moved_outputs_aside_is_still_refused() {
        let (_dir, run, paths, journal) = prepared();
        // A commit that moved its first output aside, then its journal was damaged.
        let _ = commit(&run, &paths, &journal, &mut Faults::stop_at(3));
        assert!(paths.aside.exists());
        std::fs::write(&paths.journal, b"{").unwrap();
        let err = recover(&run, true).unwrap_err().to_string();
        assert!(err.contains("moved previous outputs aside"), "{err}");
        assert!(paths.aside.exists(), "the only old copy is kept");
    }

    #[test]
    fn a_manifest_in_place_is_recognised() {
        let (_dir, run, _paths, journal) = prepared();
        // The old manifest is in place: undoing is right.
        assert!(!manifest_in_place(&run, &journal));
        // As if the manifest's rename succeeded and its directory's sync failed.
        journal.manifest.save(&run.manifest_path("make")).unwrap();
        assert!(manifest_in_place(&run, &journal));
    }

    #[test]
    fn a_journal_naming_a_stage_that_is_a_path_is_refused() {
        let (_dir, run, paths, journal) = prepared();
        let mut planted = serde_json::to_value(&journal).unwrap();
        planted["stage"] = serde_json::json!("../../elsewhere");
        leave_journal(&paths, &planted);
        let err = recover(&run, false).unwrap_err().to_string();
        assert!(err.contains("not a plain name"), "{err}");
    }

    #[test]
    fn a_garbage_journal_is_named_as_a_journal_with_the_way_out() {
        let (_dir, run, paths, _journal) = prepared();
        std::fs::create_dir_all(paths.journal.parent().unwrap()).unwrap();
        std::fs::write(&paths.journal, b"").unwrap();
        let err = recover(&run, false).unwrap_err();
        let text = err.to_string();
        assert!(text.starts_with("commit journal "), "{text}");
        assert!(text.contains("is not a valid commit journal"), "{text}");
        assert!(
            text.contains(&format!("remove {}", paths.journal.display())),
            "{text}"
        );
        assert_eq!(crate::Classify::failure(&err), crate::Failure::BadInput);
    }

    #[test]
    fn a_clean_run_directory_is_settled_without_writing() {
        let (dir, run, paths, journal) = prepared();
        commit(&run, &paths, &journal, &mut Faults::default()).unwrap();
        let lock = dir.path().join(crate::LOCK_FILE);
        let _ = std::fs::remove_file(&lock);
        assert_eq!(pending(&run).unwrap(), None);
        run.settle().unwrap();
        assert!(
            !lock.exists(),
            "settling a clean run directory created its lock file"
        );
        // With something to recover, settling takes the lock and recovers.
        std::fs::write(dir.path().join("out/.a.txt.tmp-1"), "half").unwrap();
        assert!(pending(&run).unwrap().unwrap().contains(".a.txt.tmp-1"));
        run.settle().unwrap();
        assert!(!dir.path().join("out/.a.txt.tmp-1").exists());
    }

    #[test]
    fn a_commit_moves_every_output_in_and_leaves_nothing() {
        let (_dir, run, paths, journal) = prepared();
        commit(&run, &paths, &journal, &mut Faults::default()).unwrap();
        assert_eq!(version(&run), "new");
    }

    #[test]
    fn a_crash_at_any_step_of_a_commit_leaves_old_or_new_complete() {
        for step in 1..=steps_of(OUTPUTS.len()) {
            let (_dir, run, paths, journal) = prepared();
            let stopped = commit(&run, &paths, &journal, &mut Faults::stop_at(step));
            assert!(matches!(stopped, Err(CommitError::Injected)), "step {step}");
            let done = recover(&run, false).unwrap();
            assert!(!done.is_empty(), "step {step}: recovery had nothing to do");
            let expected = if step == 1 { "old" } else { "new" };
            assert_eq!(version(&run), expected, "crash at step {step}");
        }
    }

    #[test]
    fn a_full_disk_at_any_step_of_a_commit_leaves_old_or_new_and_nothing_else() {
        let manifest_step = 1 + 2 * OUTPUTS.len() + 1;
        for step in 1..=steps_of(OUTPUTS.len()) {
            let (dir, run, paths, journal) = prepared();
            let result = commit(&run, &paths, &journal, &mut Faults::fail_at(step));
            // Before the manifest is written the commit fails and is undone; after it,
            // the new version is complete and the commit succeeds.
            let expected = if step <= manifest_step {
                assert!(matches!(result, Err(CommitError::Run(_))), "step {step}");
                "old"
            } else {
                assert!(result.is_ok(), "step {step}: {result:?}");
                "new"
            };
            if step > manifest_step {
                // What could not be removed is removed by the next command.
                recover(&run, false).unwrap();
            }
            assert_eq!(version(&run), expected, "a full disk at step {step}");
            let mut temps = Vec::new();
            collect_temp_files(dir.path(), &mut temps).unwrap();
            assert!(temps.is_empty(), "step {step}: {temps:?}");
            assert!(
                recover(&run, false).unwrap().is_empty(),
                "step {step}: left work"
            );
        }
    }

    #[test]
    fn a_crash_inside_recovery_is_recovered_by_the_next_one() {
        for first in 2..=steps_of(OUTPUTS.len()) {
            for second in 1..=steps_of(OUTPUTS.len()) {
                let (_dir, run, paths, journal) = prepared();
                let _ = commit(&run, &paths, &journal, &mut Faults::stop_at(first));
                let _ = recover_with(&run, &mut Faults::stop_at(second), false);
                recover(&run, false).unwrap();
                assert_eq!(version(&run), "new", "crashes at {first}, then {second}");
            }
        }
    }

    #[test]
    fn staging_without_a_journal_is_rolled_back() {
        let (dir, run, paths, _journal) = prepared();
        // A process that died while its stage ran: staged files, no journal.
        assert!(paths.staging.exists());
        std::fs::write(dir.path().join("out/.a.txt.tmp-99"), "half").unwrap();
        std::fs::create_dir_all(dir.path().join("manifests")).unwrap();
        std::fs::write(dir.path().join("manifests/.make.json.tmp-7"), "{").unwrap();
        std::fs::create_dir_all(dir.path().join("ckpt/.epoch-0002.tmp-5")).unwrap();
        // Another run directory inside this one keeps its own temporary files.
        std::fs::create_dir_all(dir.path().join("sub/manifests")).unwrap();
        std::fs::write(dir.path().join("sub/.lock"), "").unwrap();
        std::fs::write(dir.path().join("sub/manifests/.x.json.tmp-3"), "{").unwrap();
        std::fs::write(dir.path().join("ckpt/.epoch-0002.tmp-5/w"), "half").unwrap();
        let done = recover(&run, false).unwrap();
        assert_eq!(done.len(), 4, "{done:?}");
        assert!(!dir.path().join("ckpt/.epoch-0002.tmp-5").exists());
        assert!(dir.path().join("sub/manifests/.x.json.tmp-3").exists());
        assert_eq!(version(&run), "old");
        assert!(!dir.path().join("out/.a.txt.tmp-99").exists());
        assert!(!dir.path().join("manifests/.make.json.tmp-7").exists());
        assert!(
            recover(&run, false).unwrap().is_empty(),
            "a second recovery finds nothing"
        );
    }

    #[test]
    fn temporary_names_are_recognised() {
        assert!(is_temp_name(".epoch-0003.safetensors.tmp-1234"));
        assert!(is_temp_name(".make.json.tmp-7"));
        assert!(!is_temp_name("make.json"));
        assert!(!is_temp_name(".lock"));
        assert!(!is_temp_name(".x.tmp-"));
        assert!(!is_temp_name(".x.tmp-12a"));
    }
}
