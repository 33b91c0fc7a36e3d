//! What a table is: a row type declared once with [`table!`] (name, path, columns with
//! their Rust types), from which its Arrow schema, encoder and decoder all follow. Column
//! order is declaration order, nullability is `Option`, and every table's schema carries
//! the schema version and its name in the metadata.

use std::collections::HashMap;
use std::sync::Arc;

use arrow::array::{Array, ArrayRef, RecordBatch};
use arrow::datatypes::{Field, Schema, SchemaRef};

use crate::cells::{Cell, Column, Problem};
use crate::{META_SCHEMA_VERSION, META_TABLE, TABLE_SCHEMA_VERSION, TableError};

/// A table: its rows, where it lives in the run directory, and its Arrow layout.
pub trait Table: Sized {
    /// Its name, in the schema metadata (`unbolt.table`) and in errors.
    const NAME: &'static str;
    /// Its path relative to the run directory (a file; the directory of part files for
    /// the images; the file name alone where the directory varies, as for evaluations).
    const PATH: &'static str;
    /// What the schema depends on besides the declaration: `()`, or the length of the
    /// table's fixed-size lists (the latent dimension, the number of clusters).
    type Shape: Copy;
    /// Its column names, in column order: each field's name.
    const COLUMNS: &'static [&'static str];
    /// The Arrow schema.
    fn schema(shape: Self::Shape) -> SchemaRef;
    /// Rows to a batch.
    fn to_batch(rows: &[Self], shape: Self::Shape) -> Result<RecordBatch, TableError>;
    /// A batch back to rows; a null in a non-null column or a word outside its
    /// vocabulary is an error naming the row and column.
    fn from_batch(batch: &RecordBatch) -> Result<Vec<Self>, TableError>;
}

/// The table shape a column needs: `()` from any table, a list length from a table of
/// that shape.
pub(crate) trait ShapeFor<C> {
    /// The column's part of the table's shape.
    fn for_column(self) -> C;
}

impl<T> ShapeFor<()> for T {
    fn for_column(self) {}
}

impl ShapeFor<i32> for i32 {
    fn for_column(self) -> i32 {
        self
    }
}

/// The schema of table `table` with these fields.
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

/// The shape of the cells of column type `C`.
type CellShape<C> = <<C as Column>::Cell as Cell>::Shape;
/// The array the cells of column type `C` are read from.
type CellArray<C> = <<C as Column>::Cell as Cell>::Array;

/// The field of column `name` of type `C` in a table of shape `S`.
pub(crate) fn field<C: Column, S: ShapeFor<CellShape<C>>>(name: &str, shape: S) -> Field {
    Field::new(name, C::Cell::data_type(shape.for_column()), C::NULLABLE)
}

/// Column `column` of `table` from the rows' values.
pub(crate) fn encode<'a, C: Column + 'a, S: ShapeFor<CellShape<C>>>(
    table: &'static str,
    column: &'static str,
    shape: S,
    values: impl Iterator<Item = &'a C>,
) -> Result<ArrayRef, TableError> {
    C::Cell::encode(values.map(C::cell), shape.for_column())
        .map_err(|(row, p)| located(p, table, column, row))
}

/// The batch of `table` from its columns in schema order.
pub(crate) fn batch(
    table: &'static str,
    schema: SchemaRef,
    columns: Vec<ArrayRef>,
) -> Result<RecordBatch, TableError> {
    RecordBatch::try_new(schema, columns).map_err(|source| TableError::Arrow { table, source })
}

/// Column `column` of `table` in `batch`, as the array its type is read from.
pub(crate) fn array<'b, C: Column>(
    batch: &'b RecordBatch,
    table: &'static str,
    column: &'static str,
) -> Result<&'b CellArray<C>, TableError> {
    batch
        .column_by_name(column)
        .and_then(|c| c.as_any().downcast_ref::<CellArray<C>>())
        .filter(|a| C::Cell::holds(a))
        .ok_or(TableError::Column {
            table,
            column,
            expected: C::Cell::ARROW,
        })
}

/// The value of column `column` of `table` at `row`.
pub(crate) fn decode<C: Column>(
    array: &CellArray<C>,
    table: &'static str,
    column: &'static str,
    row: usize,
) -> Result<C, TableError> {
    let cell = if array.is_null(row) {
        None
    } else {
        Some(C::Cell::decode(array, row).map_err(|p| located(p, table, column, row))?)
    };
    C::from_cell(cell).map_err(|p| located(p, table, column, row))
}

fn located(problem: Problem, table: &'static str, column: &'static str, row: usize) -> TableError {
    match problem {
        Problem::Null => TableError::Null { table, column, row },
        Problem::Word(source) => TableError::Word {
            table,
            column,
            row,
            source: Box::new(source),
        },
        Problem::Length { len, expected } => TableError::Length {
            table,
            column,
            row,
            len: saturated(len),
            expected: saturated(expected),
        },
    }
}

/// A length for an error message; no list of a table is near `u32::MAX` long.
fn saturated(n: usize) -> u32 {
    u32::try_from(n).unwrap_or(u32::MAX)
}

/// Declares a table: the row struct (one field per column, in column order; a column is
/// named after its field) and its [`Table`] impl. `type Shape = i32;`
/// gives the length of its fixed-size list columns at run time; it is `()` otherwise.
macro_rules! table {
    (
        $(#[$meta:meta])*
        $vis:vis struct $name:ident {
            const NAME = $table:literal;
            const PATH = $path:literal;
            type Shape = $shape:ty;
            $( $(#[$field_meta:meta])* $field:ident : $ty:ty ),+ $(,)?
        }
    ) => {
        $(#[$meta])*
        $vis struct $name {
            $( $(#[$field_meta])* pub $field: $ty, )+
        }

        impl $crate::Table for $name {
            const NAME: &'static str = $table;
            const PATH: &'static str = $path;
            type Shape = $shape;
            const COLUMNS: &'static [&'static str] = &[$(stringify!($field)),+];

            fn schema(shape: $shape) -> ::arrow::datatypes::SchemaRef {
                $crate::table::schema(
                    $table,
                    vec![$( $crate::table::field::<$ty, $shape>(stringify!($field), shape) ),+],
                )
            }

            fn to_batch(
                rows: &[Self],
                shape: $shape,
            ) -> Result<::arrow::array::RecordBatch, $crate::TableError> {
                let columns = vec![$(
                    $crate::table::encode::<$ty, $shape>(
                        $table, stringify!($field), shape, rows.iter().map(|r| &r.$field),
                    )?
                ),+];
                $crate::table::batch($table, Self::schema(shape), columns)
            }

            fn from_batch(
                batch: &::arrow::array::RecordBatch,
            ) -> Result<Vec<Self>, $crate::TableError> {
                $( let $field = $crate::table::array::<$ty>(batch, $table, stringify!($field))?; )+
                (0..batch.num_rows())
                    .map(|row| {
                        Ok(Self {
                            $( $field: $crate::table::decode::<$ty>($field, $table, stringify!($field), row)?, )+
                        })
                    })
                    .collect()
            }
        }
    };
    (
        $(#[$meta:meta])*
        $vis:vis struct $name:ident {
            const NAME = $table:literal;
            const PATH = $path:literal;
            $($columns:tt)+
        }
    ) => {
        $crate::table::table! {
            $(#[$meta])*
            $vis struct $name {
                const NAME = $table;
                const PATH = $path;
                type Shape = ();
                $($columns)+
            }
        }
    };
}
pub(crate) use table;

/// The column `name` of table `T`, checked: a name that is not one of its columns is a
/// bug and stops the program (at compile time in a `const`).
pub const fn column<T: Table>(name: &str) -> &'static str {
    let mut i = 0;
    while i < T::COLUMNS.len() {
        if same(T::COLUMNS[i], name) {
            return T::COLUMNS[i];
        }
        i += 1;
    }
    panic!("the table has no such column")
}

const fn same(a: &str, b: &str) -> bool {
    let (a, b) = (a.as_bytes(), b.as_bytes());
    if a.len() != b.len() {
        return false;
    }
    let mut i = 0;
    while i < a.len() {
        if a[i] != b[i] {
            return false;
        }
        i += 1;
    }
    true
}

/// Round-trips rows through a batch and a Parquet file, for the tables' tests.
#[cfg(test)]
pub(crate) fn assert_round_trip<T: Table + PartialEq + std::fmt::Debug>(
    rows: &[T],
    shape: T::Shape,
) {
    let batch = T::to_batch(rows, shape).unwrap();
    assert_eq!(batch.schema(), T::schema(shape));
    assert_eq!(T::from_batch(&batch).unwrap(), rows);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("t.parquet");
    crate::write_table(&path, &batch).unwrap();
    assert_eq!(crate::read_rows::<T>(&path).unwrap(), rows);
}
