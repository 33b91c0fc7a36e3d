//! What every table shares: the schema version and table name in each schema's metadata, and the error of a batch that does
//! not hold its table's rows.

use crate::ParseError;

/// The version of the table layouts below; written into every table's metadata.
pub const TABLE_SCHEMA_VERSION: &str = "2";
/// Metadata key of the schema version.
pub const META_SCHEMA_VERSION: &str = "unbolt.schema_version";
/// Metadata key of the table's name.
pub const META_TABLE: &str = "unbolt.table";

/// The name of a list column's items.
pub(crate) const LIST_ITEM: &str = "item";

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
