//! Everything Rerun: entity paths, timelines, blueprints and loggers.
//!
//! - `paths`: every entity path and timeline;
//! - `sink`: `--spawn`, `--save FILE.rrd`, `--serve` (gRPC + web viewer on 127.0.0.1);
//! - `episode`: a dataset episode; `trace`: an execution trace; `training`: loss curves
//!   and reconstructions; `projection`: the 2-D
//!   view of the latent space; `blueprint`: the layouts.

mod blueprint;
mod episode;
mod latents;
pub mod paths;
mod projection;
mod sink;
mod trace;
mod training;

use std::path::PathBuf;

pub use blueprint::{
    episode as episode_blueprint, latents as latents_blueprint, trace as trace_blueprint,
    training as training_blueprint,
};
pub use episode::{EpisodeView, log_episode};
pub use latents::{LatentPoint, log_latents};
pub use projection::Projection;
pub use sink::{RERUN_VERSION, Recording, Sink, open};
pub use trace::{LatentSpace, TraceBelief, TraceFrame, TraceTruth, TraceView, log_trace};
pub use training::{TrainingView, log_training};

/// What can go wrong while logging.
#[derive(Debug, thiserror::Error)]
pub enum ViewerError {
    /// The native viewer is not on PATH.
    #[error("cannot spawn the Rerun viewer: {0}")]
    NoViewer(String),
    /// The SDK refused.
    #[error("rerun")]
    Rerun(#[from] rerun::RecordingStreamError),
    /// Data could not be turned into Rerun's columns.
    #[error("rerun: serialising columns")]
    Serialize(#[from] rerun::SerializationError),
    /// The recording could not be flushed to its sink.
    #[error("rerun: flushing the recording")]
    Flush(#[from] rerun::sink::SinkFlushError),
    /// The web viewer could not be served.
    #[error("serving the web viewer")]
    WebViewer(#[source] Box<dyn std::error::Error + Send + Sync>),
    /// A file that cannot be written.
    #[error("{}: {problem}", path.display())]
    File {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        problem: String,
    },
    /// Data that cannot be shown.
    #[error("{0}")]
    Data(String),
}
