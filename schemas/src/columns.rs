//! What every table shares: the column names (spelled here and nowhere else), the schema
//! version and table name in each schema's metadata, the layout error, and the helpers
//! that build and read typed columns.

use std::collections::HashMap;
use std::sync::Arc;

use arrow::array::{
    Array, ArrayRef, BinaryArray, BooleanArray, Float64Array, Int64Array, RecordBatch, StringArray,
    UInt32Array, UInt64Array,
};
use arrow::datatypes::{Field, Schema, SchemaRef};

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
}

/// A table's layout problem when reading a batch back.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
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
    /// Arrow refused the columns.
    #[error("table {table}: {message}")]
    Arrow {
        /// The table.
        table: &'static str,
        /// Arrow's message.
        message: String,
    },
}

pub(crate) fn schema(table: &'static str, fields: Vec<Field>) -> SchemaRef {
    let metadata = HashMap::from([
        (
            META_SCHEMA_VERSION.to_owned(),
            TABLE_SCHEMA_VERSION.to_owned(),
        ),
        (META_TABLE.to_owned(), table.to_owned()),
    ]);
    Arc::new(Schema::new_with_metadata(fields, metadata))
}

pub(crate) fn batch(
    table: &'static str,
    schema: SchemaRef,
    columns: Vec<ArrayRef>,
) -> Result<RecordBatch, TableError> {
    RecordBatch::try_new(schema, columns).map_err(|e| TableError::Arrow {
        table,
        message: e.to_string(),
    })
}

macro_rules! column_getter {
    ($name:ident, $array:ty, $expected:literal) => {
        pub(crate) fn $name<'a>(
            batch: &'a RecordBatch,
            table: &'static str,
            column: &'static str,
        ) -> Result<&'a $array, TableError> {
            batch
                .column_by_name(column)
                .and_then(|c| c.as_any().downcast_ref::<$array>())
                .ok_or(TableError::Column {
                    table,
                    column,
                    expected: $expected,
                })
        }
    };
}
column_getter!(strings, StringArray, "Utf8");
column_getter!(u64s, UInt64Array, "UInt64");
column_getter!(u32s, UInt32Array, "UInt32");
column_getter!(i64s, Int64Array, "Int64");
column_getter!(f64s, Float64Array, "Float64");
column_getter!(bools, BooleanArray, "Boolean");
column_getter!(binaries, BinaryArray, "Binary");

pub(crate) fn required<T>(
    value: Option<T>,
    table: &'static str,
    column: &'static str,
    row: usize,
) -> Result<T, TableError> {
    value.ok_or(TableError::Null { table, column, row })
}

pub(crate) fn opt_str(a: &StringArray, i: usize) -> Option<String> {
    a.is_valid(i).then(|| a.value(i).to_owned())
}

pub(crate) fn opt_u64(a: &UInt64Array, i: usize) -> Option<u64> {
    a.is_valid(i).then(|| a.value(i))
}

pub(crate) fn opt_f64(a: &Float64Array, i: usize) -> Option<f64> {
    a.is_valid(i).then(|| a.value(i))
}
