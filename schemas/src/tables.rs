//! The dataset tables every later stage reads (`dataset/`), made by ingest.

use crate::table::table;
use crate::{ObservationKind, Primitive, SequenceType, Symbol, col};

table! {
    /// One row of `dataset/episodes`.
    #[derive(Debug, Clone, PartialEq)]
    pub struct EpisodeRow {
        const NAME = "episodes";
        const PATH = "dataset/episodes.parquet";
        /// Unique episode id.
        episode_id: String = col::EPISODE_ID,
        /// The MCAP file it came from (as given to ingest).
        source_file: String = col::SOURCE_FILE,
        /// Scenario family (static, bolt-shift, obstacle, or a free name).
        scenario: String = col::SCENARIO,
        /// Global seed, when the log says.
        seed: Option<u64> = col::SEED,
        /// Index under the seed, when the log says.
        episode_index: Option<u64> = col::EPISODE_INDEX,
        /// Scenario σ (mm), when the log says.
        sigma_mm: Option<f64> = col::SIGMA_MM,
        /// Requested static type, if any.
        requested_type: Option<SequenceType> = col::REQUESTED_TYPE,
        /// Sequence type (AMID …).
        sequence_type: SequenceType = col::SEQUENCE_TYPE,
        /// Steps including step 0.
        num_steps: u32 = col::NUM_STEPS,
        /// Images.
        num_images: u32 = col::NUM_IMAGES,
        /// Final symbolic state.
        final_symbol: Symbol = col::FINAL_SYMBOL,
        /// Log time of the start (ns).
        start_time_ns: i64 = col::START_TIME_NS,
    }
}

table! {
    /// One row of `dataset/steps`.
    #[derive(Debug, Clone, PartialEq, Eq)]
    pub struct StepRow {
        const NAME = "steps";
        const PATH = "dataset/steps.parquet";
        /// The episode.
        episode_id: String = col::EPISODE_ID,
        /// 0 = the initial reading; then one step per primitive.
        step: u32 = col::STEP,
        /// The primitive that led to this step (none at step 0).
        action: Option<Primitive> = col::ACTION,
        /// What it observed: an image or a symbol.
        observation: ObservationKind = col::OBSERVATION,
        /// The symbol for symbol steps.
        symbol: Option<Symbol> = col::SYMBOL,
        /// The image for image steps.
        image_id: Option<u64> = col::IMAGE_ID,
        /// Log time of the observation (ns).
        log_time_ns: i64 = col::LOG_TIME_NS,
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
        image_id: u64 = col::IMAGE_ID,
        /// The episode.
        episode_id: String = col::EPISODE_ID,
        /// The step whose observation it is.
        step: u32 = col::STEP,
        /// Width (px).
        width: u32 = col::WIDTH,
        /// Height (px).
        height: u32 = col::HEIGHT,
        /// Pixel encoding of `data`: always `rgb8` after ingest.
        encoding: String = col::ENCODING,
        /// `width * height * 3` bytes, row-major RGB.
        data: Vec<u8> = col::DATA,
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
        episode_id: String = col::EPISODE_ID,
        /// The step it follows.
        step: u32 = col::STEP,
        /// True bolt minus tool, x (mm).
        bolt_offset_x_mm: f64 = col::BOLT_OFFSET_X_MM,
        /// True bolt minus tool, y (mm).
        bolt_offset_y_mm: f64 = col::BOLT_OFFSET_Y_MM,
        /// Length of the offset (mm).
        misalignment_mm: f64 = col::MISALIGNMENT_MM,
        /// Within the Insert tolerance.
        aligned: bool = col::ALIGNED,
        /// An obstacle intrudes into the clearance zone.
        blocked: bool = col::BLOCKED,
        /// s1.
        socket_fitted: bool = col::SOCKET_FITTED,
        /// s2.
        bolt_removed: bool = col::BOLT_REMOVED,
        /// An obstacle exists.
        obstacle_present: bool = col::OBSTACLE_PRESENT,
    }
}
