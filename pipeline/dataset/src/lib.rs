//! MCAP-to-Parquet ingest, pair relations and the dataset audit.
//!
//! `ingest` turns ROS 2 MCAP bags (the simulator's, or a robot's with the same message
//! types) into the `dataset/` tables of DESIGN.md §3; later modules derive the relation
//! tables and the audit from them.

mod audit;
mod images;
mod reader;
mod relate_stage;
mod relations;
mod stage;

#[cfg(test)]
mod ingest_tests;

pub use audit::{
    AUDIT_DIR, AUDIT_STAGE, AuditReport, build as build_audit, render as render_audit, run_audit,
};
pub use images::{ImagePrep, decode_compressed, decode_raw, prepare};
pub use reader::mcap_files;
pub use relate_stage::{
    META_PAIRS_SAMPLED, RELATE_STAGE, RELATIONS_DIR, RelateParams, RelateSummary, run_relate,
};
pub use relations::{Classes, PairsInfo, class_relations, classify, pair_counts, pairs};
pub use stage::{DATASET_DIR, IngestParams, IngestSummary, STAGE, run_ingest};
pub use unbolt_schemas::{TableWriter, for_each_batch, read_rows, table_files, write_table};

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// An episode left out under `--skip-bad-episodes`, and why.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Skip {
    /// The file it was in.
    pub file: String,
    /// The episode.
    pub episode: String,
    /// What was wrong.
    pub reason: String,
}

/// What can go wrong reading logs or writing tables. Every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    /// No MCAP file among the inputs.
    #[error("no MCAP files found in {}", display_paths(.searched))]
    NoInput {
        /// What was searched.
        searched: Vec<PathBuf>,
    },
    /// A file could not be read or written.
    #[error("{}: {source}", .path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The MCAP structure is broken (truncated, corrupt chunk, bad CRC).
    #[error("{}: not a readable MCAP file: {source}", .path.display())]
    Mcap {
        /// The file.
        path: PathBuf,
        /// The reader's error.
        #[source]
        source: mcap::McapError,
    },
    /// The file as a whole is unusable.
    #[error("{}: {problem}", .path.display())]
    File {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        problem: String,
    },
    /// A message cannot be used.
    #[error("{}: message {index}{}: {problem}", .path.display(), episode_hint(.episode))]
    Message {
        /// The file.
        path: PathBuf,
        /// The episode it belongs to, if any.
        episode: Option<String>,
        /// Its position in the file (1-based).
        index: u64,
        /// What is wrong.
        problem: String,
    },
    /// An episode is incomplete or inconsistent (skippable with --skip-bad-episodes).
    #[error("{}: episode {episode}: {problem} (use --skip-bad-episodes to leave such episodes out)", .path.display())]
    Episode {
        /// The file.
        path: PathBuf,
        /// The episode.
        episode: String,
        /// What is wrong.
        problem: String,
    },
    /// Two inputs hold the same episode id.
    #[error("episode {episode} appears twice: in {} and in {}", .first.display(), .second.display())]
    DuplicateEpisode {
        /// The episode.
        episode: String,
        /// Where it was first.
        first: PathBuf,
        /// Where it was again.
        second: PathBuf,
    },
    /// Arrow failed.
    #[error("{}: {source}", .path.display())]
    Arrow {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: arrow::error::ArrowError,
    },
    /// A table's layout is not the expected one.
    #[error("{}: {source}", .path.display())]
    Table {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: unbolt_schemas::TableError,
    },
    /// A table could not be read or written.
    #[error(transparent)]
    TableIo(#[from] unbolt_schemas::TableIoError),
    /// Every episode was skipped.
    #[error("no usable episode in the input: all {skipped} were skipped (see the warnings above)")]
    NothingLeft {
        /// How many were skipped.
        skipped: usize,
    },
}

fn display_paths(paths: &[PathBuf]) -> String {
    paths
        .iter()
        .map(|p| p.display().to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

fn episode_hint(episode: &Option<String>) -> String {
    episode
        .as_ref()
        .map(|e| format!(" (episode {e})"))
        .unwrap_or_default()
}

impl DatasetError {
    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        Self::Io {
            path: path.to_path_buf(),
            source,
        }
    }

    pub(crate) fn table(path: &Path, source: unbolt_schemas::TableError) -> Self {
        Self::Table {
            path: path.to_path_buf(),
            source,
        }
    }
}
