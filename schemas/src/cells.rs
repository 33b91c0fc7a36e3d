//! How each Rust type of a table column is stored in Arrow: its data type, how a column of
//! values is built, and how a value is read back. `Option<T>` is the nullable column of
//! `T`; every other column is non-null, and a null in it is an error, numbers included.
//! The task's words (primitives, symbols, relations …) are stored by name as Utf8 and
//! parsed back, so that a word outside the vocabulary is an error, never dropped.

use std::convert::identity;
use std::sync::Arc;

use arrow::array::{
    Array, ArrayRef, BinaryArray, BinaryBuilder, BooleanArray, BooleanBuilder, FixedSizeListArray,
    FixedSizeListBuilder, Float32Array, Float32Builder, Float64Array, Float64Builder, Int64Array,
    Int64Builder, ListArray, ListBuilder, StringArray, StringBuilder, UInt32Array, UInt32Builder,
    UInt64Array, UInt64Builder,
};
use arrow::datatypes::{DataType, Field};

use crate::{ObservationKind, ParseError, Policy, Primitive, Relation, SequenceType, Symbol};

/// Why a cell could not be written or read.
#[derive(Debug)]
pub(crate) enum Problem {
    /// A null in a non-null column.
    Null,
    /// A word outside its vocabulary.
    Word(ParseError),
    /// A list of another length than the column's.
    Length { len: usize, expected: usize },
}

/// A problem at a row.
pub(crate) type AtRow = (usize, Problem);

/// A non-null value of a column.
pub(crate) trait Cell: Sized {
    /// What the column's Arrow type depends on: `()`, or the length of a fixed-size list.
    type Shape: Copy;
    /// The array a column of it is read as.
    type Array: Array + 'static;
    /// The Arrow type, as error messages name it.
    const ARROW: &'static str;
    /// The Arrow type of the column.
    fn data_type(shape: Self::Shape) -> DataType;
    /// The column of `values` (`None` is a null).
    fn encode<'a>(
        values: impl Iterator<Item = Option<&'a Self>>,
        shape: Self::Shape,
    ) -> Result<ArrayRef, AtRow>
    where
        Self: 'a;
    /// Whether a column of the right array type holds the right items (lists).
    fn holds(_array: &Self::Array) -> bool {
        true
    }
    /// The value at a row that is not null.
    fn decode(array: &Self::Array, row: usize) -> Result<Self, Problem>;
}

/// A column's Rust type: a [`Cell`] (non-null) or an `Option` of one (nullable).
pub(crate) trait Column: Sized {
    /// The values it holds.
    type Cell: Cell;
    /// Whether the column may hold nulls.
    const NULLABLE: bool;
    /// Its value, `None` for a null.
    fn cell(&self) -> Option<&Self::Cell>;
    /// The column's value from a cell, `None` for a null.
    fn from_cell(cell: Option<Self::Cell>) -> Result<Self, Problem>;
}

impl<T: Cell> Column for T {
    type Cell = T;
    const NULLABLE: bool = false;
    fn cell(&self) -> Option<&T> {
        Some(self)
    }
    fn from_cell(cell: Option<T>) -> Result<T, Problem> {
        cell.ok_or(Problem::Null)
    }
}

impl<T: Cell> Column for Option<T> {
    type Cell = T;
    const NULLABLE: bool = true;
    fn cell(&self) -> Option<&T> {
        self.as_ref()
    }
    fn from_cell(cell: Option<T>) -> Result<Self, Problem> {
        Ok(cell)
    }
}

/// Scalars held as-is in a primitive or Utf8/Binary array, built with the array's builder
/// (as the tables always were: no null buffer unless there is a null).
macro_rules! plain_cells {
    ($($ty:ty => $data_type:ident, $array:ty, $builder:ty, $encode:expr, $decode:expr;)+) => {$(
        impl Cell for $ty {
            type Shape = ();
            type Array = $array;
            const ARROW: &'static str = stringify!($data_type);
            fn data_type((): ()) -> DataType {
                DataType::$data_type
            }
            fn encode<'a>(
                values: impl Iterator<Item = Option<&'a Self>>,
                (): (),
            ) -> Result<ArrayRef, AtRow> {
                let mut b = <$builder>::new();
                for v in values {
                    b.append_option($encode(v));
                }
                Ok(Arc::new(b.finish()))
            }
            fn decode(array: &$array, row: usize) -> Result<Self, Problem> {
                Ok($decode(array.value(row)))
            }
        }
    )+};
}

plain_cells! {
    String => Utf8, StringArray, StringBuilder, identity, str::to_owned;
    u32 => UInt32, UInt32Array, UInt32Builder, Option::<&_>::copied, identity;
    u64 => UInt64, UInt64Array, UInt64Builder, Option::<&_>::copied, identity;
    i64 => Int64, Int64Array, Int64Builder, Option::<&_>::copied, identity;
    f64 => Float64, Float64Array, Float64Builder, Option::<&_>::copied, identity;
    bool => Boolean, BooleanArray, BooleanBuilder, Option::<&_>::copied, identity;
    Vec<u8> => Binary, BinaryArray, BinaryBuilder, identity, <[u8]>::to_vec;
}

/// The task's words, stored as their names (`Display`) and parsed back (`FromStr`).
macro_rules! word_cells {
    ($($ty:ty),+) => {$(
        impl Cell for $ty {
            type Shape = ();
            type Array = StringArray;
            const ARROW: &'static str = "Utf8";
            fn data_type((): ()) -> DataType {
                DataType::Utf8
            }
            fn encode<'a>(
                values: impl Iterator<Item = Option<&'a Self>>,
                (): (),
            ) -> Result<ArrayRef, AtRow> {
                let mut b = StringBuilder::new();
                for v in values {
                    b.append_option(v.map(ToString::to_string));
                }
                Ok(Arc::new(b.finish()))
            }
            fn decode(array: &StringArray, row: usize) -> Result<Self, Problem> {
                array.value(row).parse().map_err(Problem::Word)
            }
        }
    )+};
}

word_cells!(
    Primitive,
    Symbol,
    Relation,
    ObservationKind,
    Policy,
    SequenceType
);

/// Floats held as a fixed-size list of non-null items named `item`, as long as the
/// table's shape says (a latent's dimension, the number of clusters).
macro_rules! list_cells {
    ($($item:ty => $data_type:ident, $array:ty, $builder:ty;)+) => {$(
        impl Cell for Vec<$item> {
            type Shape = i32;
            type Array = FixedSizeListArray;
            const ARROW: &'static str = concat!("FixedSizeList<", stringify!($data_type), ">");
            fn data_type(len: i32) -> DataType {
                DataType::FixedSizeList(item_field(DataType::$data_type), len)
            }
            fn encode<'a>(
                values: impl Iterator<Item = Option<&'a Self>>,
                len: i32,
            ) -> Result<ArrayRef, AtRow> {
                let expected = len as usize;
                let mut b = FixedSizeListBuilder::new(<$builder>::new(), len)
                    .with_field(item_field(DataType::$data_type));
                for (row, v) in values.enumerate() {
                    match v {
                        Some(v) if v.len() == expected => {
                            b.values().append_slice(v);
                            b.append(true);
                        }
                        Some(v) => return Err((row, Problem::Length { len: v.len(), expected })),
                        // A null slot still holds `len` (unread) items.
                        None => {
                            b.values().append_slice(&vec![<$item>::default(); expected]);
                            b.append(false);
                        }
                    }
                }
                Ok(Arc::new(b.finish()))
            }
            fn holds(array: &FixedSizeListArray) -> bool {
                array.values().as_any().is::<$array>()
            }
            fn decode(array: &FixedSizeListArray, row: usize) -> Result<Self, Problem> {
                let items = array.value(row);
                // `holds` checked the items' type when the column was read.
                let values = items.as_any().downcast_ref::<$array>().map_or(&[][..], |a| a.values());
                let expected = array.value_length() as usize;
                if values.len() != expected {
                    return Err(Problem::Length { len: values.len(), expected });
                }
                Ok(values.to_vec())
            }
        }
    )+};
}

list_cells! {
    f32 => Float32, Float32Array, Float32Builder;
    f64 => Float64, Float64Array, Float64Builder;
}

/// One number per step of an episode: a column of lists whose length is the row's own
/// (Arrow `List<Float64>` of non-null items named `item`), as the per-step belief
/// entropy of an evaluated episode.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PerStep(pub Vec<f64>);

impl Cell for PerStep {
    type Shape = ();
    type Array = ListArray;
    const ARROW: &'static str = "List<Float64>";
    fn data_type((): ()) -> DataType {
        DataType::List(item_field(DataType::Float64))
    }
    fn encode<'a>(
        values: impl Iterator<Item = Option<&'a Self>>,
        (): (),
    ) -> Result<ArrayRef, AtRow> {
        let mut b =
            ListBuilder::new(Float64Builder::new()).with_field(item_field(DataType::Float64));
        for v in values {
            match v {
                Some(v) => {
                    b.values().append_slice(&v.0);
                    b.append(true);
                }
                None => b.append(false),
            }
        }
        Ok(Arc::new(b.finish()))
    }
    fn holds(array: &ListArray) -> bool {
        array.values().as_any().is::<Float64Array>()
    }
    fn decode(array: &ListArray, row: usize) -> Result<Self, Problem> {
        let items = array.value(row);
        if items.null_count() > 0 {
            return Err(Problem::Null);
        }
        // `holds` checked the items' type when the column was read.
        let values = items
            .as_any()
            .downcast_ref::<Float64Array>()
            .map_or(&[][..], |a| a.values());
        Ok(Self(values.to_vec()))
    }
}

fn item_field(data_type: DataType) -> Arc<Field> {
    Arc::new(Field::new(crate::columns::LIST_ITEM, data_type, false))
}
