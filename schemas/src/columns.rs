//! What every table shares: the column names (spelled here and nowhere else), the schema
//! version and table name in each schema's metadata, and the error of a batch that does
//! not hold its table's rows.

use crate::ParseError;

/// The version of the table layouts below; written into every table's metadata.
pub const TABLE_SCHEMA_VERSION: &str = "1";
/// Metadata key of the schema version.
pub const META_SCHEMA_VERSION: &str = "unbolt.schema_version";
/// Metadata key of the table's name.
pub const META_TABLE: &str = "unbolt.table";

/// Column names, the public interface users query with DuckDB or polars.
pub mod col {
    /// Episode id (all tables).
    pub const EPISODE_ID: &str = "episode_id";
    /// The MCAP file an episode came from.
    pub const SOURCE_FILE: &str = "source_file";
    /// Scenario family.
    pub const SCENARIO: &str = "scenario";
    /// Global seed.
    pub const SEED: &str = "seed";
    /// Episode index under the seed.
    pub const EPISODE_INDEX: &str = "episode_index";
    /// Scenario σ (mm).
    pub const SIGMA_MM: &str = "sigma_mm";
    /// Requested static type.
    pub const REQUESTED_TYPE: &str = "requested_type";
    /// Sequence type (AMID …).
    pub const SEQUENCE_TYPE: &str = "sequence_type";
    /// Steps including step 0.
    pub const NUM_STEPS: &str = "num_steps";
    /// Images in the episode.
    pub const NUM_IMAGES: &str = "num_images";
    /// Final symbolic state.
    pub const FINAL_SYMBOL: &str = "final_symbol";
    /// Log time of the episode start (ns).
    pub const START_TIME_NS: &str = "start_time_ns";
    /// Step index (0 = initial reading).
    pub const STEP: &str = "step";
    /// Action primitive that led to the step (null at step 0).
    pub const ACTION: &str = "action";
    /// `image` or `symbol`.
    pub const OBSERVATION: &str = "observation";
    /// Symbol observed (null for image steps).
    pub const SYMBOL: &str = "symbol";
    /// Image id (null for symbol steps).
    pub const IMAGE_ID: &str = "image_id";
    /// Log time of the observation (ns).
    pub const LOG_TIME_NS: &str = "log_time_ns";
    /// Image width (px).
    pub const WIDTH: &str = "width";
    /// Image height (px).
    pub const HEIGHT: &str = "height";
    /// Pixel encoding of `data`.
    pub const ENCODING: &str = "encoding";
    /// Pixel bytes.
    pub const DATA: &str = "data";
    /// Ground truth columns.
    pub const BOLT_OFFSET_X_MM: &str = "bolt_offset_x_mm";
    /// Ground truth.
    pub const BOLT_OFFSET_Y_MM: &str = "bolt_offset_y_mm";
    /// Ground truth.
    pub const MISALIGNMENT_MM: &str = "misalignment_mm";
    /// Ground truth.
    pub const ALIGNED: &str = "aligned";
    /// Ground truth.
    pub const BLOCKED: &str = "blocked";
    /// Ground truth.
    pub const SOCKET_FITTED: &str = "socket_fitted";
    /// Ground truth.
    pub const BOLT_REMOVED: &str = "bolt_removed";
    /// Ground truth.
    pub const OBSTACLE_PRESENT: &str = "obstacle_present";
    /// An image's subsequent action sequence (its class name).
    pub const SUFFIX: &str = "suffix";
    /// Class id.
    pub const CLASS_ID: &str = "class_id";
    /// Position of the image in its demonstration (its step).
    pub const POSITION: &str = "position";
    /// Group id: (sequence type, position).
    pub const GROUP_ID: &str = "group_id";
    /// First class of a class pair.
    pub const CLASS_A: &str = "class_a";
    /// Second class of a class pair.
    pub const CLASS_B: &str = "class_b";
    /// Suffix of class_a.
    pub const SUFFIX_A: &str = "suffix_a";
    /// Suffix of class_b.
    pub const SUFFIX_B: &str = "suffix_b";
    /// inclusive | exclusive | independent.
    pub const RELATION: &str = "relation";
    /// Number of unordered image pairs a class pair stands for.
    pub const IMAGE_PAIRS: &str = "image_pairs";
    /// First image of a pair.
    pub const IMAGE_A: &str = "image_a";
    /// Second image of a pair.
    pub const IMAGE_B: &str = "image_b";
    /// The item field of a list column (Arrow's default name).
    pub const ITEM: &str = "item";

    /// Training epoch (0 = before training).
    pub const EPOCH: &str = "epoch";
    /// Mean total loss on the training pairs.
    pub const TRAIN_TOTAL: &str = "train_total";
    /// Mean reconstruction loss on the training pairs.
    pub const TRAIN_RECONSTRUCTION: &str = "train_reconstruction";
    /// Mean KL term on the training pairs.
    pub const TRAIN_KL: &str = "train_kl";
    /// Mean relation loss on the training pairs.
    pub const TRAIN_RELATION: &str = "train_relation";
    /// Mean total loss on the validation pairs.
    pub const VAL_TOTAL: &str = "val_total";
    /// Mean reconstruction loss on the validation pairs.
    pub const VAL_RECONSTRUCTION: &str = "val_reconstruction";
    /// Mean KL term on the validation pairs.
    pub const VAL_KL: &str = "val_kl";
    /// Mean relation loss on the validation pairs.
    pub const VAL_RELATION: &str = "val_relation";
    /// Mean L1 distance of μ over inclusive validation pairs.
    pub const L1_INCLUSIVE: &str = "l1_inclusive";
    /// Mean L1 distance of μ over exclusive validation pairs.
    pub const L1_EXCLUSIVE: &str = "l1_exclusive";
    /// Mean L1 distance of μ over independent validation pairs.
    pub const L1_INDEPENDENT: &str = "l1_independent";
    /// Training speed.
    pub const IMAGES_PER_SEC: &str = "images_per_sec";

    /// Posterior mean of a latent.
    pub const MU: &str = "mu";
    /// Posterior log-variance of a latent.
    pub const LOGVAR: &str = "logvar";
    /// BLAKE3 hash of the model file that made a latent.
    pub const MODEL_HASH: &str = "model_hash";

    /// Number of clusters.
    pub const K: &str = "k";
    /// K-means inertia.
    pub const INERTIA: &str = "inertia";
    /// Demonstrations with two images in one cluster.
    pub const INCORRECT: &str = "incorrect";
    /// The same as a share of the demonstrations.
    pub const INCORRECT_RATE: &str = "incorrect_rate";
    /// H(S_{t+1} | S_t, a) in bits.
    pub const TRANSITION_ENTROPY_BITS: &str = "transition_entropy_bits";
    /// An image's cluster.
    pub const CLUSTER: &str = "cluster";
    /// An image's GMM posterior over the clusters.
    pub const PSG: &str = "psg";

    /// Evaluation experiment (static, k-sweep, dynamic).
    pub const EXPERIMENT: &str = "experiment";
    /// `ours` or `baseline`.
    pub const POLICY: &str = "policy";
    /// Evaluation condition (static type or σ).
    pub const CONDITION: &str = "condition";
    /// Goal reached.
    pub const SUCCESS: &str = "success";
    /// Goal reached with the first plan.
    pub const FIRST_SUCCESS: &str = "first_success";
    /// Goal reached after re-planning.
    pub const RECTIFIED_SUCCESS: &str = "rectified_success";
    /// Goal reached with no unnecessary primitive.
    pub const RIGOROUS_SUCCESS: &str = "rigorous_success";
    /// Goal reached with no more primitives than the minimal sequence.
    pub const STRICT_RIGOROUS_SUCCESS: &str = "strict_rigorous_success";
    /// Primitives executed.
    pub const ACTIONS: &str = "actions";
    /// The true minimal number of primitives.
    pub const MINIMAL_ACTIONS: &str = "minimal_actions";
    /// Re-plans.
    pub const REPLANS: &str = "replans";
    /// Plans below the goal threshold.
    pub const BELOW_THRESHOLD_PLANS: &str = "below_threshold_plans";
    /// The planner found no plan.
    pub const NO_PLAN: &str = "no_plan";
    /// The step budget ran out before the goal.
    pub const BUDGET_EXHAUSTED: &str = "budget_exhausted";
    /// Images grounded as unfamiliar.
    pub const UNFAMILIAR_IMAGES: &str = "unfamiliar_images";
    /// States whose camera reading the episode came to doubt.
    pub const DOUBTED_STATES: &str = "doubted_states";
    /// The primitives' letters, an unnecessary one in lower case.
    pub const SEQUENCE: &str = "sequence";
    /// Primitives not necessary in the true state they were taken in.
    pub const UNNECESSARY_ACTIONS: &str = "unnecessary_actions";
}

/// A batch that does not hold its table's rows, or rows that do not fit its layout.
#[derive(Debug, thiserror::Error)]
pub enum TableError {
    /// A column is missing or has another type.
    #[error("table {table}: column `{column}` is missing or is not {expected}")]
    Column {
        /// The table.
        table: &'static str,
        /// The column.
        column: &'static str,
        /// Its expected Arrow type.
        expected: &'static str,
    },
    /// A non-null column holds a null.
    #[error("table {table}: column `{column}` has a null at row {row}")]
    Null {
        /// The table.
        table: &'static str,
        /// The column.
        column: &'static str,
        /// The row.
        row: usize,
    },
    /// A column of task words (primitives, symbols, relations …) holds another word.
    #[error("table {table}: column `{column}` at row {row}: {source}")]
    Word {
        /// The table.
        table: &'static str,
        /// The column.
        column: &'static str,
        /// The row.
        row: usize,
        /// The word and the accepted ones (boxed: it is the largest variant).
        #[source]
        source: Box<ParseError>,
    },
    /// A value of a fixed-size list column has another length than the table's.
    #[error("table {table}: column `{column}` at row {row} has {len} values, not {expected}")]
    Length {
        /// The table.
        table: &'static str,
        /// The column.
        column: &'static str,
        /// The row.
        row: usize,
        /// Its length (u32, saturated, so that the error stays small).
        len: u32,
        /// The table's list length.
        expected: u32,
    },
    /// Arrow refused the columns.
    #[error("table {table}: {source}")]
    Arrow {
        /// The table.
        table: &'static str,
        /// Arrow's error.
        #[source]
        source: arrow::error::ArrowError,
    },
}
