//! The dataset tables every later stage reads (`dataset/`), made by ingest.

use crate::table::table;
use crate::{ObservationKind, Primitive, SequenceType, Symbol};

table! {
    /// One row of `dataset/episodes`.
    #[derive(Debug, Clone, PartialEq)]
    pub struct EpisodeRow {
        const NAME = "episodes";
        const PATH = "dataset/episodes.parquet";
        /// Unique episode id.
        episode_id: String,
        /// The MCAP file it came from (as given to ingest).
        source_file: String,
        /// Scenario family (static, bolt-shift, obstacle, or a free name).
        scenario: String,
        /// Global seed, when the log says.
        seed: Option<u64>,
        /// Index under the seed, when the log says.
        episode_index: Option<u64>,
        /// Scenario σ (mm), when the log says.
        sigma_mm: Option<f64>,
        /// Requested static type, if any.
        requested_type: Option<SequenceType>,
        /// Sequence type (AMID …).
        sequence_type: SequenceType,
        /// Steps including step 0.
        num_steps: u32,
        /// Images.
        num_images: u32,
        /// Final symbolic state.
        final_symbol: Symbol,
        /// Log time of the start (ns).
        start_time_ns: i64,
    }
}

table! {
    /// One row of `dataset/steps`.
    #[derive(Debug, Clone, PartialEq, Eq)]
    pub struct StepRow {
        const NAME = "steps";
        const PATH = "dataset/steps.parquet";
        /// The episode.
        episode_id: String,
        /// 0 = the initial reading; then one step per primitive.
        step: u32,
        /// The primitive that led to this step (none at step 0).
        action: Option<Primitive>,
        /// What it observed: an image or a symbol.
        observation: ObservationKind,
        /// The symbol for symbol steps.
        symbol: Option<Symbol>,
        /// The image for image steps.
        image_id: Option<u64>,
        /// Log time of the observation (ns).
        log_time_ns: i64,
    }
}

table! {
    /// One row of `dataset/images` (a directory of part files).
    #[derive(Debug, Clone, PartialEq, Eq)]
    pub struct ImageRow {
        const NAME = "images";
        const PATH = "dataset/images";
        /// Unique image id: (ordinal of the source file among ingest's inputs) << 32 |
        /// the image's ordinal within that file.
        image_id: u64,
        /// The episode.
        episode_id: String,
        /// The step whose observation it is.
        step: u32,
        /// Width (px).
        width: u32,
        /// Height (px).
        height: u32,
        /// Pixel encoding of `data`: always `rgb8` after ingest.
        encoding: String,
        /// `width * height * 3` bytes, row-major RGB.
        data: Vec<u8>,
    }
}

table! {
    /// One row of `dataset/ground_truth` (kept apart from the other tables so that
    /// training cannot read it by accident).
    #[derive(Debug, Clone, PartialEq)]
    pub struct GroundTruthRow {
        const NAME = "ground_truth";
        const PATH = "dataset/ground_truth.parquet";
        /// The episode.
        episode_id: String,
        /// The step it follows.
        step: u32,
        /// True bolt minus tool, x (mm).
        bolt_offset_x_mm: f64,
        /// True bolt minus tool, y (mm).
        bolt_offset_y_mm: f64,
        /// Length of the offset (mm).
        misalignment_mm: f64,
        /// Within the Insert tolerance.
        aligned: bool,
        /// An obstacle intrudes into the clearance zone.
        blocked: bool,
        /// s1.
        socket_fitted: bool,
        /// s2.
        bolt_removed: bool,
        /// An obstacle exists.
        obstacle_present: bool,
    }
}
