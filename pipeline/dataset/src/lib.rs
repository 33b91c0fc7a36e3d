//! MCAP-to-Parquet ingest, pair relations and the dataset audit.
//!
//! `ingest` turns ROS 2 MCAP bags (the simulator's, or a robot's with the same message
//! types) into the `dataset/` tables of docs/design.md §3; later modules derive the relation
//! tables and the audit from them. Each stage is an [`unbolt_run::Stage`]: [`Ingest`],
//! [`Relate`] and [`Audit`].
//!
//! Ingest reads a file in three layers: the MCAP messages in file order (`messages`),
//! the episodes they make (`assemble`, no file I/O) and the file's part of the images
//! table (`image_part`); `reader` joins them for one file and `ingest_stage` runs the
//! files in parallel and writes the tables.

mod assemble;
mod audit;
mod bags;
mod dry_run;
mod foreign;
mod image_part;
mod images;
mod ingest_shards;
mod ingest_stage;
mod inspect;
mod labels;
mod lerobot;
mod messages;
mod reader;
mod relate_stage;
mod relations;
mod ros_field;
mod ros_types;
mod source;
mod synthetic;

#[cfg(test)]
mod assemble_tests;
#[cfg(test)]
mod ingest_shard_tests;
#[cfg(test)]
mod ingest_tests;
#[cfg(test)]
mod test_msgs;

pub use assemble::EpisodeProblem;
pub use audit::{
    AUDIT_DIR, AUDIT_STAGE, Audit, AuditParams, AuditReport, build as build_audit, read_report,
    render as render_audit,
};
pub use bags::{Bag, METADATA_FILE, bags};
pub use dry_run::Verdict;
pub use images::{
    ImageError, ImagePrep, crop_and_resize, decode_compressed, decode_raw, decode_raw_scaled,
    prepare,
};
pub use ingest_stage::{DATASET_DIR, Ingest, IngestConfig, IngestParams, IngestSummary, STAGE};
pub use inspect::{BagReport, FileReport, IngestView, Inspection, TopicReport, inspect_bags};
pub use labels::{LabelRow, read_labels};
pub use lerobot::{LeRobotSummary, export_lerobot};
pub use reader::mcap_files;
pub use relate_stage::{
    META_PAIRS_SAMPLED, RELATE_STAGE, RELATIONS_DIR, Relate, RelateConfig, RelateParams,
    RelateSummary,
};
pub use relations::{Classes, PairsInfo, Retries, class_relations, classify, pair_counts, pairs};
pub use ros_field::FieldReader;
pub use ros_types::{normalize_type, unsupported_encoding};
pub use source::{SourceKind, SourceParams, Word};
pub use synthetic::demonstration_steps;
pub use unbolt_schemas::{TableWriter, for_each_batch, read_rows, table_files, write_table};

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use unbolt_run::{ArtifactError, Classify, Failure};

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
    /// An EpisodeStart does not decode, so no episode of the file can be placed.
    #[error("{}: message {index}: message on {topic} does not decode as CDR: {source}", .path.display())]
    Message {
        /// The file.
        path: PathBuf,
        /// Its position in the file (1-based).
        index: u64,
        /// Its topic.
        topic: String,
        /// The decoder's error.
        #[source]
        source: cdr::Error,
    },
    /// A message of an episode's topics with no episode open.
    #[error("{}: message {index} on {topic} lies outside any episode (no EpisodeStart before it)", .path.display())]
    OutsideEpisode {
        /// The file.
        path: PathBuf,
        /// Its position in the file (1-based).
        index: u64,
        /// Its topic.
        topic: String,
    },
    /// An episode is incomplete or inconsistent (skippable with --skip-bad-episodes).
    #[error("{}: episode {episode}: {problem} (use --skip-bad-episodes to leave such episodes out)", .path.display())]
    Episode {
        /// The file.
        path: PathBuf,
        /// The episode.
        episode: String,
        /// What is wrong: part of this message (and the reason a skip records), so it
        /// is not repeated as the source; its own source is the cause.
        problem: Box<EpisodeProblem>,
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
    /// Reading or writing a table or the run directory (`?` on a table read converts
    /// to this).
    #[error(transparent)]
    Artifact(#[from] ArtifactError),
    /// The audit report could not be encoded as JSON.
    #[error("encoding the audit report as JSON")]
    EncodeReport(#[source] serde_json::Error),
    /// An audit report on disk is not the report's JSON.
    #[error("{}: not an audit report", .path.display())]
    DecodeReport {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: serde_json::Error,
    },
    /// Every episode was skipped.
    #[error("no usable episode in the input: all {skipped} were skipped (see the warnings above)")]
    NothingLeft {
        /// How many were skipped.
        skipped: usize,
    },
    /// More shards than input files to split among them.
    #[error(
        "{shards} shards, but only {files} input files (bags): a shard reads whole files, so use at most {files}"
    )]
    TooManyShards {
        /// Shards asked for.
        shards: u32,
        /// Input files (bags).
        files: usize,
    },
    /// A shard's manifest does not hold an ingest summary.
    #[error("shard {path}: its manifest's summary is not an ingest summary")]
    ShardSummary {
        /// The shard's run directory.
        path: PathBuf,
        /// Why.
        #[source]
        source: serde_json::Error,
    },
}

fn display_paths(paths: &[PathBuf]) -> String {
    paths
        .iter()
        .map(|p| p.display().to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

impl DatasetError {
    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        Self::Io {
            path: path.to_path_buf(),
            source,
        }
    }
}

unbolt_run::artifact_sources!(DatasetError);

impl Classify for DatasetError {
    fn failure(&self) -> Failure {
        match self {
            Self::NoInput { .. }
            | Self::Mcap { .. }
            | Self::File { .. }
            | Self::Message { .. }
            | Self::OutsideEpisode { .. }
            | Self::Episode { .. }
            | Self::DuplicateEpisode { .. }
            | Self::DecodeReport { .. }
            | Self::NothingLeft { .. }
            | Self::ShardSummary { .. } => Failure::BadInput,
            Self::TooManyShards { .. } => Failure::BadConfig,
            Self::Artifact(e) => e.failure(),
            // An input named on the command line that is not there is bad input; any
            // other failure to read or write is the file system's.
            Self::Io { source, .. } if source.kind() == std::io::ErrorKind::NotFound => {
                Failure::BadInput
            }
            Self::Io { .. } | Self::EncodeReport(_) => Failure::Internal,
        }
    }
}
