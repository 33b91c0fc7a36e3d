//! The command line's build script: libtorch's rpath for unbolt-torch (see
//! ../build/torch_rpath.rs), and
//! `UNBOLT_BUILD`, a hash of every source file of the workspace, which stage manifests
//! record so that results made by other code are never reused as up to date.

use std::path::{Path, PathBuf};

include!("../build/torch_rpath.rs");

/// The folders (relative to the workspace root) whose files make up the code.
const SOURCE_DIRS: [&str; 3] = ["schemas", "pipeline", "viewer"];
/// Single files that are part of the code.
const SOURCE_FILES: [&str; 2] = ["Cargo.toml", "Cargo.lock"];

fn main() {
    // Only unbolt-torch links libtorch; the front binary `unbolt` never loads it.
    link_libtorch("rustc-link-arg-bin=unbolt-torch=");
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let mut files: Vec<PathBuf> = SOURCE_FILES.iter().map(|f| root.join(f)).collect();
    for dir in SOURCE_DIRS {
        let dir = root.join(dir);
        println!("cargo:rerun-if-changed={}", dir.display());
        collect(&dir, &mut files);
    }
    for file in SOURCE_FILES {
        println!("cargo:rerun-if-changed={}", root.join(file).display());
    }
    files.sort();
    let mut hasher = blake3::Hasher::new();
    for file in &files {
        // A file that cannot be read still changes the hash through its name.
        let rel = file.strip_prefix(&root).unwrap_or(file);
        hasher.update(rel.to_string_lossy().as_bytes());
        hasher.update(&[0]);
        hasher.update(&std::fs::read(file).unwrap_or_default());
        hasher.update(&[0]);
    }
    let hex = hasher.finalize().to_hex();
    println!("cargo:rustc-env=UNBOLT_BUILD={}", &hex[..16]);
}

fn collect(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        let name = entry.file_name();
        if name.to_string_lossy().starts_with('.') {
            continue;
        }
        if path.is_dir() {
            collect(&path, out);
        } else if matches!(
            path.extension().and_then(|e| e.to_str()),
            Some("rs" | "toml" | "msg" | "txt" | "xml" | "py" | "sh")
        ) {
            out.push(path);
        }
    }
}
