//! The run directory: layout, atomic writes, stage manifests and up-to-date checks.
//!
//! Every stage reads its inputs from a run directory and writes its outputs there. This
//! crate is the one mechanism they share: a [`Stage`] declares its checked parameters,
//! its inputs (outputs of other stages, from [`layout`]) and outputs, writes its outputs
//! into a staging area, and [`run`] moves them into place only when the whole stage
//! succeeded, then writes the stage's manifest. A stage whose build, inputs, parameters
//! and outputs are unchanged since its manifest was written is skipped unless forced.

mod artifact;
mod atomic;
mod checked;
mod commit;
mod hash;
pub mod layout;
mod lock;
mod manifest;
mod protocol;
mod read;
mod shard;
mod stage;

pub use artifact::{
    ArtifactError, read_json, read_table, write_json, write_table, write_table_with_metadata,
};
pub use atomic::{AtomicFile, replace_dir, sync_tree, write_atomic};
pub use checked::{Check, Checked};
pub use commit::{FAULT_COMMIT_FAIL, FAULT_COMMIT_PAUSE, FAULT_COMMIT_STEP};
pub use hash::hash_path;
pub use layout::Artifact;
pub use lock::{Holder, LOCK_FILE, RunLock};
pub use manifest::Manifest;
pub use protocol::{
    Classify, Done, Failure, Input, ParamError, Params, RunOptions, Stage, StageError, ensure, run,
};
pub use shard::{SHARDING_KEY, SHARDS_DIR, Shard, ShardParseError, Sharding};
pub use stage::{RunDir, ShardRun, StageContext};
/// The table I/O error, for [`artifact_sources!`].
pub use unbolt_schemas::TableIoError;

use std::path::PathBuf;

/// What can go wrong while running a stage in a run directory.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// A declared input does not exist.
    #[error("stage `{stage}` needs {path}, which is missing{}", made_by_hint(.made_by))]
    MissingInput {
        /// The stage that needed the input.
        stage: String,
        /// The missing path.
        path: PathBuf,
        /// The stage that makes it, if it is made by a stage.
        made_by: Option<String>,
    },
    /// A file-system operation failed.
    #[error("{action} {path}")]
    Io {
        /// What was being done, e.g. "reading".
        action: &'static str,
        /// The path it was done to.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// A manifest could not be read or written as JSON.
    #[error("manifest {path} is not valid")]
    Manifest {
        /// The manifest's path.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: serde_json::Error,
    },
    /// Another process holds the run directory's lock.
    #[error("run directory {} is in use by {}; wait for it to finish, or use another run directory (--run-dir)", .root.display(), holder_text(.holder))]
    Busy {
        /// The run directory.
        root: PathBuf,
        /// Who holds it, as far as its lock file says.
        holder: Option<Holder>,
    },
    /// A shard that a gather would put together was not made as the gather asks.
    #[error("shard {shard} of `{stage}` was made {problem}: run `unbolt {command}` again")]
    ShardMismatch {
        /// The stage (its manifest's name).
        stage: String,
        /// Which shard.
        shard: Shard,
        /// The command that makes the shard.
        command: String,
        /// How it differs.
        problem: String,
    },
    /// A commit journal that recovery will not act on: unreadable, or naming a path
    /// outside the run directory.
    #[error(
        "commit journal {path} {problem}; nothing was changed. If no unbolt process is writing to this run directory, give that commit up: run the stage again with --force, or remove {path} and the staging directory beside it (the outputs stay as the journal found them)"
    )]
    BadJournal {
        /// The journal.
        path: PathBuf,
        /// What is wrong with it.
        problem: String,
    },
    /// A run directory with an unfinished commit that this process cannot recover.
    #[error("run directory {} holds {what} but cannot be written ({source}): run any unbolt command on it where it is writable (it finishes or rolls back the commit), or read a copy", .root.display())]
    NotRecoverable {
        /// The run directory.
        root: PathBuf,
        /// What is unfinished.
        what: String,
        /// Why it cannot be written.
        #[source]
        source: std::io::Error,
    },
    /// A stage that must run in a run directory it cannot write.
    #[error("run directory {} cannot be written ({source}), and {what}: run it where the run directory is writable, or on a copy", .root.display())]
    ReadOnly {
        /// The run directory.
        root: PathBuf,
        /// What would have to write.
        what: String,
        /// Why it cannot be written.
        #[source]
        source: std::io::Error,
    },
    /// A stage declared an output and did not write it.
    #[error("stage `{stage}` finished without writing its output {path}")]
    OutputNotWritten {
        /// The stage.
        stage: String,
        /// The output it declared.
        path: PathBuf,
    },
}

fn holder_text(holder: &Option<Holder>) -> String {
    match holder {
        Some(h) => h.to_string(),
        None => "another process (or the shards of a stage)".into(),
    }
}

fn made_by_hint(made_by: &Option<String>) -> String {
    match made_by {
        Some(stage) => format!(": run `unbolt {stage}` first"),
        None => String::new(),
    }
}

impl RunError {
    pub(crate) fn io(
        action: &'static str,
        path: impl Into<PathBuf>,
        source: std::io::Error,
    ) -> Self {
        Self::Io {
            action,
            path: path.into(),
            source,
        }
    }
}
