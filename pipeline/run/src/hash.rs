//! Content hashes of files and directory trees, for manifests and up-to-date checks.

use std::io::Read;
use std::path::Path;

use crate::RunError;

/// The BLAKE3 hash (hex) of a file, or of a directory tree: its files in sorted order of
/// their relative paths, each path and content hash folded in. Hidden entries (names
/// starting with '.', such as temporary files) are left out.
pub fn hash_path(path: &Path) -> Result<String, RunError> {
    let meta = std::fs::metadata(path).map_err(|e| RunError::io("reading", path, e))?;
    if meta.is_dir() {
        let mut files = Vec::new();
        collect_files(path, path, &mut files)?;
        files.sort();
        let mut tree = blake3::Hasher::new();
        for rel in files {
            let file_hash = hash_file(&path.join(&rel))?;
            tree.update(rel.as_bytes());
            tree.update(&[0]);
            tree.update(file_hash.as_bytes());
        }
        Ok(tree.finalize().to_hex().to_string())
    } else {
        hash_file(path)
    }
}

/// A file's hash, read a MiB at a time and each MiB hashed on every core: the same value
/// as hashing the bytes in one go. Read, not memory-mapped: an input outside the run
/// directory (a user's recording) may be written to meanwhile, which a map turns into a
/// SIGBUS instead of an error.
fn hash_file(path: &Path) -> Result<String, RunError> {
    let mut hasher = blake3::Hasher::new();
    let mut file = std::fs::File::open(path).map_err(|e| RunError::io("opening", path, e))?;
    let mut buf = vec![0u8; HASH_CHUNK_BYTES];
    loop {
        match file.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => {
                hasher.update_rayon(&buf[..n]);
            }
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(RunError::io("reading", path, e)),
        }
    }
    Ok(hasher.finalize().to_hex().to_string())
}

/// Bytes read and hashed at a time.
const HASH_CHUNK_BYTES: usize = 1 << 20;

fn collect_files(root: &Path, dir: &Path, out: &mut Vec<String>) -> Result<(), RunError> {
    let entries = std::fs::read_dir(dir).map_err(|e| RunError::io("listing", dir, e))?;
    for entry in entries {
        let entry = entry.map_err(|e| RunError::io("listing", dir, e))?;
        let name = entry.file_name();
        if name.to_string_lossy().starts_with('.') {
            continue;
        }
        let path = entry.path();
        if path.is_dir() {
            collect_files(root, &path, out)?;
        } else {
            let rel = path.strip_prefix(root).unwrap_or(&path);
            out.push(rel.to_string_lossy().replace('\\', "/"));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tree_hash_follows_content_and_names() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::create_dir(dir.path().join("d")).unwrap();
        std::fs::write(dir.path().join("d/a"), b"1").unwrap();
        std::fs::write(dir.path().join("b"), b"2").unwrap();
        let h1 = hash_path(dir.path()).unwrap();
        std::fs::write(dir.path().join(".ignored.tmp-1"), b"x").unwrap();
        assert_eq!(
            h1,
            hash_path(dir.path()).unwrap(),
            "hidden files do not count"
        );
        std::fs::write(dir.path().join("d/a"), b"3").unwrap();
        assert_ne!(h1, hash_path(dir.path()).unwrap(), "content counts");
        std::fs::write(dir.path().join("d/a"), b"1").unwrap();
        std::fs::rename(dir.path().join("b"), dir.path().join("c")).unwrap();
        assert_ne!(h1, hash_path(dir.path()).unwrap(), "names count");
    }
}
