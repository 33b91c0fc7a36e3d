//! The bolt-removal simulator: world, primitives, camera renderer, expert demonstrator and ROS 2 MCAP recorder.
//!
//! It stands in for the paper's Gazebo set-up (docs/design.md §1): a seeded world with a
//! bolt, a nut runner and an optional wood block; five primitives with stochastic
//! outcomes; an eye-in-hand camera rendered with tiny-skia; an expert that sees the
//! true state; and a recorder that writes episodes as `ros2 bag record -s mcap` would.
//! Every episode follows from (global seed, episode index) alone.

mod episode;
mod expert;
mod params;
mod primitives;
mod record;
mod render;
mod scenario;
mod stage;
mod summary_order;
mod world;

pub use episode::{
    EpisodeInfo, EpisodeLog, GroundTruth, Observation, Simulator, StepLog, demonstrate,
};
pub use expert::expert_action;
pub use params::{
    CameraParams, ImageEncoding, PrimitiveParams, RecorderParams, ScenarioKind, ScenarioParams,
    SimParams, StaticType, WorldParams,
};
pub use record::{CAMERA_FRAME, McapRecorder, Ros2Bag};
pub use render::RgbImage;
pub use scenario::{EpisodeSetup, Scene, Streak, setup_demonstration, setup_episode};
pub use stage::{
    Demonstrations, RAW_DIR, STAGE, STAGE_VERSION, Simulate, SimulateConfig, SimulateParams,
    SimulateSummary,
};
pub use summary_order::canonicalise_summary;
pub use world::{Obstacle, Vec2, World};

use std::path::PathBuf;

/// What can go wrong in the simulator and its recorder.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// A parameter is out of range.
    #[error("simulator parameter {name}: {reason}")]
    Param {
        /// The parameter's config path.
        name: &'static str,
        /// What is wrong with it.
        reason: String,
    },
    /// Writing MCAP failed.
    #[error("writing MCAP")]
    Mcap(#[from] mcap::McapError),
    /// A message could not be serialised as CDR.
    #[error("encoding a message as CDR: {0}")]
    Cdr(String),
    /// An image could not be encoded as PNG.
    #[error("encoding an image as PNG: {0}")]
    Png(String),
    /// A message definition is incomplete.
    #[error(transparent)]
    Schema(#[from] unbolt_schemas::SchemaError),
    /// Writing one of the recorded files failed (a full disk, say).
    #[error("writing {path}")]
    File {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: Box<SimError>,
    },
    /// A file or the run directory could not be written.
    #[error(transparent)]
    Artifact(#[from] unbolt_run::ArtifactError),
    /// Every generated episode was dropped.
    #[error(
        "all {generated} generated episodes were dropped (recorder.keep_repeated is off and every one retried a primitive)"
    )]
    NothingWritten {
        /// How many were generated.
        generated: u64,
    },
    /// More shards than files to split among them.
    #[error(
        "{shards} shards, but {episodes} episodes at recorder.episodes_per_file = {per_file} make only {files} files, and a shard makes whole files: use at most {files} shards"
    )]
    TooManyShards {
        /// Shards asked for.
        shards: u32,
        /// simulate.episodes.
        episodes: u64,
        /// recorder.episodes_per_file.
        per_file: u64,
        /// Files the run makes.
        files: u64,
    },
    /// A shard's manifest does not hold a simulate summary.
    #[error("shard {path}: its manifest's summary is not a simulate summary")]
    ShardSummary {
        /// The shard's run directory.
        path: PathBuf,
        /// Why.
        #[source]
        source: serde_json::Error,
    },
}

unbolt_run::artifact_sources!(SimError);

impl From<unbolt_schemas::OutOfRange> for SimError {
    fn from(e: unbolt_schemas::OutOfRange) -> Self {
        Self::Param {
            name: e.key,
            reason: e.reason,
        }
    }
}

impl unbolt_run::Classify for SimError {
    fn failure(&self) -> unbolt_run::Failure {
        use unbolt_run::Failure;
        match self {
            Self::Param { .. } | Self::NothingWritten { .. } | Self::TooManyShards { .. } => {
                Failure::BadConfig
            }
            Self::ShardSummary { .. } => Failure::BadInput,
            Self::Artifact(e) => e.failure(),
            Self::File { source, .. } => source.failure(),
            Self::Mcap(_) | Self::Cdr(_) | Self::Png(_) | Self::Schema(_) => Failure::Internal,
        }
    }
}
