//! Files that appear whole or not at all: written under a temporary name beside their
//! destination, synced, renamed over it, and the directory synced, so that the new
//! name survives a power loss once `commit` returns. Also the syncs of a staged tree
//! that the commit of a stage's outputs makes before it is decided.

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::RunError;

/// A file being written under a temporary name; [`AtomicFile::commit`] renames it into
/// place. Dropped without a commit, the temporary file is removed.
pub struct AtomicFile {
    dest: PathBuf,
    tmp: PathBuf,
    writer: Option<BufWriter<File>>,
}

impl AtomicFile {
    /// Starts writing `dest`; its parent directory is created if needed.
    pub fn create(dest: impl Into<PathBuf>) -> Result<Self, RunError> {
        let dest = dest.into();
        let parent = parent_of(&dest);
        std::fs::create_dir_all(&parent)
            .map_err(|e| RunError::io("creating directory", &parent, e))?;
        let tmp = temp_sibling(&dest);
        let file = File::create(&tmp).map_err(|e| RunError::io("creating", &tmp, e))?;
        Ok(Self {
            dest,
            tmp,
            writer: Some(BufWriter::new(file)),
        })
    }

    /// The path the file will have once committed.
    pub fn dest(&self) -> &Path {
        &self.dest
    }

    /// Flushes, syncs and renames the file into place, then syncs its directory. On a
    /// failure before the rename (a full disk, an I/O error) the temporary file is
    /// removed and the destination is as it was; when only the directory's sync fails,
    /// the new file is already in place.
    pub fn commit(mut self) -> Result<PathBuf, RunError> {
        let result = self.finish();
        if result.is_err() {
            let _ = std::fs::remove_file(&self.tmp);
        }
        result
    }

    fn finish(&mut self) -> Result<PathBuf, RunError> {
        if let Some(writer) = self.writer.take() {
            let file = writer
                .into_inner()
                .map_err(|e| RunError::io("writing", &self.tmp, e.into_error()))?;
            file.sync_all()
                .map_err(|e| RunError::io("syncing", &self.tmp, e))?;
        }
        std::fs::rename(&self.tmp, &self.dest)
            .map_err(|e| RunError::io("renaming into place", &self.dest, e))?;
        sync_dir(&parent_of(&self.dest))?;
        Ok(self.dest.clone())
    }
}

impl Write for AtomicFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        match self.writer.as_mut() {
            Some(w) => w.write(buf),
            None => Err(io::Error::other("atomic file already committed")),
        }
    }

    fn flush(&mut self) -> io::Result<()> {
        match self.writer.as_mut() {
            Some(w) => w.flush(),
            None => Ok(()),
        }
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if self.writer.is_some() {
            self.writer = None;
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// Writes `bytes` to `dest` atomically.
pub fn write_atomic(dest: impl Into<PathBuf>, bytes: &[u8]) -> Result<PathBuf, RunError> {
    let mut file = AtomicFile::create(dest)?;
    let tmp = file.tmp.clone();
    file.write_all(bytes)
        .map_err(|e| RunError::io("writing", tmp, e))?;
    file.commit()
}

/// Puts the complete directory `new` at `dest`, so that `dest` names a complete
/// directory at every moment, even across a crash: when `dest` exists the two are
/// exchanged in one step (Linux `renameat2(RENAME_EXCHANGE)`) and the previous one, now
/// at `new`, is removed. On a file system without the exchange (some network and
/// overlay file systems), the previous one is moved aside first and put back if the new
/// one cannot take its place; a crash between those two renames leaves neither at
/// `dest`, both under temporary names that recovery removes.
pub fn replace_dir(new: &Path, dest: &Path) -> Result<(), RunError> {
    use rustix::fs::{CWD, RenameFlags, renameat_with};
    let put = |e: io::Error| RunError::io("moving into place", dest, e);
    if !dest.exists() {
        std::fs::rename(new, dest).map_err(put)?;
    } else {
        match renameat_with(CWD, new, CWD, dest, RenameFlags::EXCHANGE) {
            Ok(()) => {}
            Err(e) if e == rustix::io::Errno::INVAL || e == rustix::io::Errno::NOSYS => {
                let aside = temp_sibling(&parent_of(dest).join(format!(
                    "{}.old",
                    dest.file_name().unwrap_or_default().to_string_lossy()
                )));
                std::fs::rename(dest, &aside).map_err(put)?;
                if let Err(e) = std::fs::rename(new, dest) {
                    let _ = std::fs::rename(&aside, dest);
                    return Err(put(e));
                }
                std::fs::rename(&aside, new).map_err(put)?;
            }
            Err(e) => return Err(put(e.into())),
        }
    }
    sync_dir(&parent_of(dest))?;
    match std::fs::remove_dir_all(new) {
        Err(e) if e.kind() != io::ErrorKind::NotFound => {
            Err(RunError::io("removing the previous version", new, e))
        }
        _ => Ok(()),
    }
}

/// Syncs a directory, so that the names created, renamed or removed in it so far
/// survive a power loss.
pub(crate) fn sync_dir(dir: &Path) -> Result<(), RunError> {
    File::open(dir)
        .and_then(|d| d.sync_all())
        .map_err(|e| RunError::io("syncing directory", dir, e))
}

/// Syncs every file under `root` and every directory, `root` included: a staged tree
/// is on disk before the commit that moves it in is decided.
pub fn sync_tree(root: &Path) -> Result<(), RunError> {
    let meta = std::fs::symlink_metadata(root).map_err(|e| RunError::io("reading", root, e))?;
    if meta.is_dir() {
        for entry in std::fs::read_dir(root).map_err(|e| RunError::io("listing", root, e))? {
            let entry = entry.map_err(|e| RunError::io("listing", root, e))?;
            sync_tree(&entry.path())?;
        }
        sync_dir(root)
    } else if meta.is_file() {
        File::open(root)
            .and_then(|f| f.sync_all())
            .map_err(|e| RunError::io("syncing", root, e))
    } else {
        Ok(())
    }
}

pub(crate) fn parent_of(path: &Path) -> PathBuf {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// `dir/name` → `dir/.name.tmp-<pid>`: hidden, and unique per process.
pub(crate) fn temp_sibling(dest: &Path) -> PathBuf {
    let name = dest
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    parent_of(dest).join(format!(".{name}.tmp-{}", std::process::id()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn committed_file_appears_whole() {
        let dir = tempfile::tempdir().unwrap();
        let dest = dir.path().join("sub/out.txt");
        let mut f = AtomicFile::create(&dest).unwrap();
        f.write_all(b"hello").unwrap();
        assert!(!dest.exists(), "nothing at the destination before commit");
        f.commit().unwrap();
        assert_eq!(std::fs::read(&dest).unwrap(), b"hello");
        assert_eq!(
            std::fs::read_dir(dest.parent().unwrap()).unwrap().count(),
            1
        );
    }

    #[test]
    fn dropped_file_leaves_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let dest = dir.path().join("out.txt");
        {
            let mut f = AtomicFile::create(&dest).unwrap();
            f.write_all(b"half").unwrap();
        }
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    }

    #[test]
    fn a_failed_rename_leaves_no_temporary_file() {
        let dir = tempfile::tempdir().unwrap();
        // A file cannot be renamed over a non-empty directory.
        let dest = dir.path().join("taken");
        std::fs::create_dir_all(dest.join("inside")).unwrap();
        let err = write_atomic(&dest, b"1").unwrap_err();
        assert!(err.to_string().contains("renaming into place"), "{err}");
        let names: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, ["taken"], "the temporary file was left");
    }

    #[test]
    fn a_directory_is_replaced_whole() {
        let dir = tempfile::tempdir().unwrap();
        let (new, dest) = (dir.path().join(".d.tmp-1"), dir.path().join("d"));
        std::fs::create_dir_all(&new).unwrap();
        std::fs::write(new.join("w"), b"1").unwrap();
        replace_dir(&new, &dest).unwrap();
        assert_eq!(std::fs::read(dest.join("w")).unwrap(), b"1");
        std::fs::create_dir_all(&new).unwrap();
        std::fs::write(new.join("w"), b"2").unwrap();
        replace_dir(&new, &dest).unwrap();
        assert_eq!(std::fs::read(dest.join("w")).unwrap(), b"2");
        let names: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, ["d"]);
    }

    #[test]
    fn a_tree_is_synced_file_by_file() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::create_dir_all(dir.path().join("a/b")).unwrap();
        std::fs::write(dir.path().join("a/b/c"), b"x").unwrap();
        sync_tree(dir.path()).unwrap();
        assert!(sync_tree(&dir.path().join("missing")).is_err());
    }

    #[test]
    fn write_atomic_replaces() {
        let dir = tempfile::tempdir().unwrap();
        let dest = dir.path().join("a");
        write_atomic(&dest, b"1").unwrap();
        write_atomic(&dest, b"22").unwrap();
        assert_eq!(std::fs::read(&dest).unwrap(), b"22");
    }
}
