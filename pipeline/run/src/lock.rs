//! One writer per run directory: an advisory lock on `<run>/.lock`, released by the
//! operating system when the process ends, however it ends.
//!
//! A stage takes the lock before it looks at its inputs and keeps it until its manifest
//! is written; a second process that wants to write fails at once, naming the holder's
//! process id and stage (it does not wait: a scheduler retries, a person sees who holds
//! it). Commands that only read (plan, execute, view) take no lock. Within one process
//! the lock is re-entrant, so `demo` can hold it across its whole chain of stages. The
//! shards of a stage (`shard` module) take it *shared* on the run directory they read
//! from, so they run side by side while no stage can write that directory; a shard
//! alone tries again for up to a second (`RunDir::lock_parent`), since another shard
//! may hold it alone for a moment to settle the directory.

use std::collections::BTreeMap;
use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::{Mutex, MutexGuard};

use crate::RunError;

/// The lock file's name in the run directory.
pub const LOCK_FILE: &str = ".lock";

/// One lock this process holds: the open lock file, how many holders share it in this
/// process, and whether it is shared with other processes.
type Held = (File, usize, bool);

/// The locks this process holds, by run directory.
static HELD: Mutex<BTreeMap<PathBuf, Held>> = Mutex::new(BTreeMap::new());

fn held() -> MutexGuard<'static, BTreeMap<PathBuf, Held>> {
    HELD.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// The lock on a run directory, held until dropped.
#[derive(Debug)]
pub struct RunLock {
    key: PathBuf,
}

/// Who holds a run directory's lock, as its lock file says.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Holder {
    /// The process id.
    pub pid: u32,
    /// What it runs (a stage's name).
    pub what: String,
}

impl std::fmt::Display for Holder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "process {} (running `{}`)", self.pid, self.what)
    }
}

/// Takes the lock on `root` for `what`, creating the directory if needed; fails at once
/// with [`RunError::Busy`] when another process holds it.
pub(crate) fn acquire(root: &Path, what: &str) -> Result<RunLock, RunError> {
    take(root, what, false)
}

/// Takes the lock on `root` shared with other processes that take it shared (the shards
/// of a stage reading this directory); fails at once with [`RunError::Busy`] while a
/// process holds it alone. Each holder writes its record, so a writer refused while
/// shards read names one of them; the last to leave does not empty it (others may
/// still hold it), and the next holder writes its own.
pub(crate) fn acquire_shared(root: &Path, what: &str) -> Result<RunLock, RunError> {
    take(root, what, true)
}

fn take(root: &Path, what: &str, shared: bool) -> Result<RunLock, RunError> {
    std::fs::create_dir_all(root).map_err(|e| RunError::io("creating directory", root, e))?;
    let key = std::fs::canonicalize(root).map_err(|e| RunError::io("resolving", root, e))?;
    let mut map = held();
    if let Some((_, holders, held_shared)) = map.get_mut(&key) {
        // Held alone, it covers a shared request too; held shared, it cannot become
        // exclusive while others may share it.
        if *held_shared && !shared {
            return Err(RunError::Busy {
                root: root.to_path_buf(),
                holder: None,
            });
        }
        *holders += 1;
        return Ok(RunLock { key });
    }
    let path = key.join(LOCK_FILE);
    let mut file = OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(&path)
        .map_err(|e| RunError::io("opening", &path, e))?;
    let attempt = if shared {
        file.try_lock_shared()
    } else {
        file.try_lock()
    };
    match attempt {
        Ok(()) => {}
        Err(TryLockError::WouldBlock) => {
            return Err(RunError::Busy {
                root: root.to_path_buf(),
                holder: read_holder(&mut file),
            });
        }
        Err(TryLockError::Error(e)) => return Err(RunError::io("locking", &path, e)),
    }
    let record = format!("{} {what}\n", std::process::id());
    file.set_len(0)
        .and_then(|()| file.seek(SeekFrom::Start(0)))
        .and_then(|_| file.write_all(record.as_bytes()))
        .map_err(|e| RunError::io("writing", &path, e))?;
    map.insert(key.clone(), (file, 1, shared));
    Ok(RunLock { key })
}

/// Takes the lock on `root` only if no other process holds it; `Ok(None)` when one does.
pub(crate) fn try_acquire(root: &Path, what: &str) -> Result<Option<RunLock>, RunError> {
    match acquire(root, what) {
        Ok(lock) => Ok(Some(lock)),
        Err(RunError::Busy { .. }) => Ok(None),
        Err(e) => Err(e),
    }
}

fn read_holder(file: &mut File) -> Option<Holder> {
    let mut text = String::new();
    file.read_to_string(&mut text).ok()?;
    let (pid, what) = text.trim().split_once(' ')?;
    Some(Holder {
        pid: pid.parse().ok()?,
        what: what.to_owned(),
    })
}

impl Drop for RunLock {
    fn drop(&mut self) {
        let mut map = held();
        let last = match map.get_mut(&self.key) {
            Some((_, holders, _)) => {
                *holders -= 1;
                *holders == 0
            }
            None => false,
        };
        if last && let Some((file, _, shared)) = map.remove(&self.key) {
            // Leave the file (another process may have it open to wait or read the
            // holder); emptying it says nobody holds it alone. Closing releases the lock.
            if !shared {
                let _ = file.set_len(0);
            }
            let _ = file.unlock();
        }
    }
}
