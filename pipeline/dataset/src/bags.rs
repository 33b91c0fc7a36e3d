//! What ingest reads: bags. A bag is one MCAP file, or a rosbag2 bag directory (its
//! `metadata.yaml` and the split files it lists, in that order). A directory without a
//! `metadata.yaml` holds bags: its `.mcap` files and its bag directories, sorted by name.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::DatasetError;

/// One bag: its name (the file's stem or the directory's name, what a labels table
/// calls it), where it is, and its files in order.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Bag {
    /// The name a labels table uses for it.
    pub name: String,
    /// The file, or the bag directory.
    pub path: PathBuf,
    /// Its MCAP files, in recording order.
    pub files: Vec<PathBuf>,
    /// rosbag2's per-message compression (`compression_mode: MESSAGE`), when its
    /// metadata says so: every payload is a compressed frame of this format.
    pub message_compression: Option<String>,
}

/// The part of rosbag2's `metadata.yaml` that says which files make the bag.
#[derive(Debug, Deserialize)]
struct Metadata {
    rosbag2_bagfile_information: BagInfo,
}

#[derive(Debug, Deserialize)]
struct BagInfo {
    #[serde(default)]
    storage_identifier: String,
    #[serde(default)]
    relative_file_paths: Vec<String>,
    #[serde(default)]
    compression_format: String,
    #[serde(default)]
    compression_mode: String,
}

/// The metadata file of a rosbag2 bag directory.
pub const METADATA_FILE: &str = "metadata.yaml";

/// Every bag among `inputs` (files and directories), in the order given; fails naming
/// an input that does not exist, or when there is no bag at all.
pub fn bags(inputs: &[PathBuf]) -> Result<Vec<Bag>, DatasetError> {
    let mut bags = Vec::new();
    for input in inputs {
        if input.join(METADATA_FILE).is_file() {
            bags.push(bag_directory(input)?);
        } else if input.is_dir() {
            let mut entries: Vec<PathBuf> = std::fs::read_dir(input)
                .map_err(|e| DatasetError::io(input, e))?
                .map(|e| e.map(|e| e.path()))
                .collect::<Result<_, _>>()
                .map_err(|e| DatasetError::io(input, e))?;
            entries.sort();
            for path in entries {
                if path.join(METADATA_FILE).is_file() {
                    bags.push(bag_directory(&path)?);
                } else if path.is_file() && path.extension().is_some_and(|x| x == "mcap") {
                    bags.push(single_file(&path));
                }
            }
        } else if input.exists() {
            bags.push(single_file(input));
        } else {
            return Err(DatasetError::io(
                input,
                std::io::Error::new(std::io::ErrorKind::NotFound, "no such file or directory"),
            ));
        }
    }
    if bags.is_empty() {
        return Err(DatasetError::NoInput {
            searched: inputs.to_vec(),
        });
    }
    Ok(bags)
}

fn single_file(path: &Path) -> Bag {
    Bag {
        name: path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default(),
        path: path.to_path_buf(),
        files: vec![path.to_path_buf()],
        message_compression: None,
    }
}

/// A rosbag2 bag directory: its split files as `metadata.yaml` lists them.
fn bag_directory(dir: &Path) -> Result<Bag, DatasetError> {
    let meta_path = dir.join(METADATA_FILE);
    let bad = |problem: String| DatasetError::File {
        path: meta_path.clone(),
        problem,
    };
    let text = std::fs::read_to_string(&meta_path).map_err(|e| DatasetError::io(&meta_path, e))?;
    let meta: Metadata = serde_yaml::from_str(&text)
        .map_err(|e| bad(format!("is not a rosbag2 metadata file: {e}")))?;
    let info = meta.rosbag2_bagfile_information;
    if !info.storage_identifier.is_empty() && info.storage_identifier != "mcap" {
        return Err(bad(format!(
            "the bag's storage is `{}`, not mcap; convert it first (`ros2 bag convert` with storage mcap, or rosbags-convert)",
            info.storage_identifier
        )));
    }
    let mode = info.compression_mode.to_ascii_uppercase();
    let message_compression = match (mode.as_str(), info.compression_format.as_str()) {
        ("" | "NONE", _) => None,
        ("MESSAGE", "zstd") => Some("zstd".to_owned()),
        ("FILE", format) => {
            return Err(bad(format!(
                "the bag's files are compressed whole ({format}); decompress them first (`ros2 bag decompress`, or `zstd -d` on each split)"
            )));
        }
        (_, format) => {
            return Err(bad(format!(
                "compression `{mode}` with format `{format}` is not supported (per-message zstd is)"
            )));
        }
    };
    if info.relative_file_paths.is_empty() {
        return Err(bad("lists no files (relative_file_paths is empty)".into()));
    }
    let mut files = Vec::new();
    for rel in &info.relative_file_paths {
        let file = dir.join(rel);
        if !file.is_file() {
            return Err(bad(format!(
                "lists {rel}, which is not in the bag directory"
            )));
        }
        files.push(file);
    }
    Ok(Bag {
        name: dir
            .file_name()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default(),
        path: dir.to_path_buf(),
        files,
        message_compression,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write_bag(dir: &Path, files: &[&str], mode: &str) {
        std::fs::create_dir_all(dir).unwrap();
        let list: String = files.iter().map(|f| format!("    - {f}\n")).collect();
        std::fs::write(
            dir.join(METADATA_FILE),
            format!(
                "rosbag2_bagfile_information:\n  version: 8\n  storage_identifier: mcap\n  relative_file_paths:\n{list}  compression_format: zstd\n  compression_mode: {mode}\n"
            ),
        )
        .unwrap();
        for f in files {
            std::fs::write(dir.join(f), b"x").unwrap();
        }
    }

    #[test]
    fn a_bag_directory_lists_its_splits_in_metadata_order() {
        let dir = tempfile::tempdir().unwrap();
        let bag = dir.path().join("cell_run");
        write_bag(&bag, &["cell_run_1.mcap", "cell_run_0.mcap"], "MESSAGE");
        std::fs::write(dir.path().join("b.mcap"), b"x").unwrap();
        std::fs::write(dir.path().join("notes.txt"), b"x").unwrap();
        let found = bags(&[dir.path().to_path_buf()]).unwrap();
        assert_eq!(found.len(), 2);
        assert_eq!(found[0].name, "b");
        assert_eq!(found[1].name, "cell_run");
        assert_eq!(
            found[1].files,
            vec![bag.join("cell_run_1.mcap"), bag.join("cell_run_0.mcap")]
        );
        assert_eq!(found[1].message_compression.as_deref(), Some("zstd"));
        assert_eq!(bags(std::slice::from_ref(&bag)).unwrap()[0].files.len(), 2);
    }

    #[test]
    fn a_bag_directory_that_cannot_be_read_is_named() {
        let dir = tempfile::tempdir().unwrap();
        let bag = dir.path().join("whole");
        write_bag(&bag, &["whole_0.mcap"], "FILE");
        let err = bags(std::slice::from_ref(&bag)).unwrap_err().to_string();
        assert!(
            err.contains("metadata.yaml") && err.contains("decompress"),
            "{err}"
        );
        std::fs::remove_file(bag.join("whole_0.mcap")).unwrap();
        write_bag(&bag, &[], "NONE");
        std::fs::write(
            bag.join(METADATA_FILE),
            "rosbag2_bagfile_information:\n  relative_file_paths: [gone.mcap]\n",
        )
        .unwrap();
        let err = bags(&[bag]).unwrap_err().to_string();
        assert!(err.contains("gone.mcap"), "{err}");
    }
}
