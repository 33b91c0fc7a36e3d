//! The relation tables: each image's class and group, the relation of every class pair,
//! and materialised image pairs.

use std::sync::Arc;

use arrow::array::{ArrayRef, RecordBatch, StringBuilder, UInt32Builder, UInt64Builder};
use arrow::datatypes::{DataType, Field, SchemaRef};

use crate::columns::{TableError, batch, col, opt_str, required, schema, strings, u32s, u64s};

/// How two images relate (paper §4.2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Relation {
    /// Same class: should map to the same state.
    Inclusive,
    /// Classes seen at different positions of one demonstration: different states.
    Exclusive,
    /// Neither.
    Independent,
}

impl Relation {
    /// All three, in a fixed order.
    pub const ALL: [Relation; 3] = [Self::Inclusive, Self::Exclusive, Self::Independent];

    /// The name stored in tables.
    pub fn name(self) -> &'static str {
        match self {
            Self::Inclusive => "inclusive",
            Self::Exclusive => "exclusive",
            Self::Independent => "independent",
        }
    }
}

/// One row of `relations/classes`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ClassRow {
    /// The image.
    pub image_id: u64,
    /// Its episode.
    pub episode_id: String,
    /// Its step.
    pub step: u32,
    /// Its subsequent action sequence (the class name; empty after the last primitive).
    pub suffix: String,
    /// Class id (index of the suffix in sorted order).
    pub class_id: u32,
    /// Its episode's sequence type.
    pub sequence_type: String,
    /// Its position in the demonstration (the step).
    pub position: u32,
    /// Group id (index of (sequence type, position) in sorted order).
    pub group_id: u32,
}

impl ClassRow {
    /// The table's name.
    pub const TABLE: &'static str = "classes";

    /// The Arrow schema of `relations/classes`.
    pub fn schema() -> SchemaRef {
        schema(
            Self::TABLE,
            vec![
                Field::new(col::IMAGE_ID, DataType::UInt64, false),
                Field::new(col::EPISODE_ID, DataType::Utf8, false),
                Field::new(col::STEP, DataType::UInt32, false),
                Field::new(col::SUFFIX, DataType::Utf8, false),
                Field::new(col::CLASS_ID, DataType::UInt32, false),
                Field::new(col::SEQUENCE_TYPE, DataType::Utf8, false),
                Field::new(col::POSITION, DataType::UInt32, false),
                Field::new(col::GROUP_ID, DataType::UInt32, false),
            ],
        )
    }

    /// Rows to a batch.
    pub fn to_batch(rows: &[Self]) -> Result<RecordBatch, TableError> {
        let (mut img, mut ep, mut step, mut suffix) = (
            UInt64Builder::new(),
            StringBuilder::new(),
            UInt32Builder::new(),
            StringBuilder::new(),
        );
        let (mut class, mut ty, mut pos, mut group) = (
            UInt32Builder::new(),
            StringBuilder::new(),
            UInt32Builder::new(),
            UInt32Builder::new(),
        );
        for r in rows {
            img.append_value(r.image_id);
            ep.append_value(&r.episode_id);
            step.append_value(r.step);
            suffix.append_value(&r.suffix);
            class.append_value(r.class_id);
            ty.append_value(&r.sequence_type);
            pos.append_value(r.position);
            group.append_value(r.group_id);
        }
        let columns: Vec<ArrayRef> = vec![
            Arc::new(img.finish()),
            Arc::new(ep.finish()),
            Arc::new(step.finish()),
            Arc::new(suffix.finish()),
            Arc::new(class.finish()),
            Arc::new(ty.finish()),
            Arc::new(pos.finish()),
            Arc::new(group.finish()),
        ];
        batch(Self::TABLE, Self::schema(), columns)
    }

    /// A batch back to rows.
    pub fn from_batch(b: &RecordBatch) -> Result<Vec<Self>, TableError> {
        let t = Self::TABLE;
        let (img, ep, step, suffix) = (
            u64s(b, t, col::IMAGE_ID)?,
            strings(b, t, col::EPISODE_ID)?,
            u32s(b, t, col::STEP)?,
            strings(b, t, col::SUFFIX)?,
        );
        let (class, ty, pos, group) = (
            u32s(b, t, col::CLASS_ID)?,
            strings(b, t, col::SEQUENCE_TYPE)?,
            u32s(b, t, col::POSITION)?,
            u32s(b, t, col::GROUP_ID)?,
        );
        (0..b.num_rows())
            .map(|i| {
                Ok(Self {
                    image_id: img.value(i),
                    episode_id: required(opt_str(ep, i), t, col::EPISODE_ID, i)?,
                    step: step.value(i),
                    suffix: required(opt_str(suffix, i), t, col::SUFFIX, i)?,
                    class_id: class.value(i),
                    sequence_type: required(opt_str(ty, i), t, col::SEQUENCE_TYPE, i)?,
                    position: pos.value(i),
                    group_id: group.value(i),
                })
            })
            .collect()
    }
}

/// One row of `relations/class_relations`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ClassRelationRow {
    /// The first class (class_a ≤ class_b).
    pub class_a: u32,
    /// The second class.
    pub class_b: u32,
    /// class_a's suffix.
    pub suffix_a: String,
    /// class_b's suffix.
    pub suffix_b: String,
    /// inclusive | exclusive | independent.
    pub relation: String,
    /// Unordered image pairs it stands for.
    pub image_pairs: u64,
}

impl ClassRelationRow {
    /// The table's name.
    pub const TABLE: &'static str = "class_relations";

    /// The Arrow schema of `relations/class_relations`.
    pub fn schema() -> SchemaRef {
        schema(
            Self::TABLE,
            vec![
                Field::new(col::CLASS_A, DataType::UInt32, false),
                Field::new(col::CLASS_B, DataType::UInt32, false),
                Field::new(col::SUFFIX_A, DataType::Utf8, false),
                Field::new(col::SUFFIX_B, DataType::Utf8, false),
                Field::new(col::RELATION, DataType::Utf8, false),
                Field::new(col::IMAGE_PAIRS, DataType::UInt64, false),
            ],
        )
    }

    /// Rows to a batch.
    pub fn to_batch(rows: &[Self]) -> Result<RecordBatch, TableError> {
        let (mut a, mut b, mut sa, mut sb) = (
            UInt32Builder::new(),
            UInt32Builder::new(),
            StringBuilder::new(),
            StringBuilder::new(),
        );
        let (mut rel, mut n) = (StringBuilder::new(), UInt64Builder::new());
        for r in rows {
            a.append_value(r.class_a);
            b.append_value(r.class_b);
            sa.append_value(&r.suffix_a);
            sb.append_value(&r.suffix_b);
            rel.append_value(&r.relation);
            n.append_value(r.image_pairs);
        }
        let columns: Vec<ArrayRef> = vec![
            Arc::new(a.finish()),
            Arc::new(b.finish()),
            Arc::new(sa.finish()),
            Arc::new(sb.finish()),
            Arc::new(rel.finish()),
            Arc::new(n.finish()),
        ];
        batch(Self::TABLE, Self::schema(), columns)
    }

    /// A batch back to rows.
    pub fn from_batch(b: &RecordBatch) -> Result<Vec<Self>, TableError> {
        let t = Self::TABLE;
        let (ca, cb, sa, sb) = (
            u32s(b, t, col::CLASS_A)?,
            u32s(b, t, col::CLASS_B)?,
            strings(b, t, col::SUFFIX_A)?,
            strings(b, t, col::SUFFIX_B)?,
        );
        let (rel, n) = (strings(b, t, col::RELATION)?, u64s(b, t, col::IMAGE_PAIRS)?);
        (0..b.num_rows())
            .map(|i| {
                Ok(Self {
                    class_a: ca.value(i),
                    class_b: cb.value(i),
                    suffix_a: required(opt_str(sa, i), t, col::SUFFIX_A, i)?,
                    suffix_b: required(opt_str(sb, i), t, col::SUFFIX_B, i)?,
                    relation: required(opt_str(rel, i), t, col::RELATION, i)?,
                    image_pairs: n.value(i),
                })
            })
            .collect()
    }
}

/// One row of `relations/pairs`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PairRow {
    /// The smaller image id.
    pub image_a: u64,
    /// The larger image id.
    pub image_b: u64,
    /// inclusive | exclusive | independent.
    pub relation: String,
}

impl PairRow {
    /// The table's name.
    pub const TABLE: &'static str = "pairs";

    /// The Arrow schema of `relations/pairs`.
    pub fn schema() -> SchemaRef {
        schema(
            Self::TABLE,
            vec![
                Field::new(col::IMAGE_A, DataType::UInt64, false),
                Field::new(col::IMAGE_B, DataType::UInt64, false),
                Field::new(col::RELATION, DataType::Utf8, false),
            ],
        )
    }

    /// Rows to a batch.
    pub fn to_batch(rows: &[Self]) -> Result<RecordBatch, TableError> {
        let (mut a, mut b, mut rel) = (
            UInt64Builder::new(),
            UInt64Builder::new(),
            StringBuilder::new(),
        );
        for r in rows {
            a.append_value(r.image_a);
            b.append_value(r.image_b);
            rel.append_value(&r.relation);
        }
        batch(
            Self::TABLE,
            Self::schema(),
            vec![
                Arc::new(a.finish()),
                Arc::new(b.finish()),
                Arc::new(rel.finish()),
            ],
        )
    }

    /// A batch back to rows.
    pub fn from_batch(b: &RecordBatch) -> Result<Vec<Self>, TableError> {
        let t = Self::TABLE;
        let (a, bb, rel) = (
            u64s(b, t, col::IMAGE_A)?,
            u64s(b, t, col::IMAGE_B)?,
            strings(b, t, col::RELATION)?,
        );
        (0..b.num_rows())
            .map(|i| {
                Ok(Self {
                    image_a: a.value(i),
                    image_b: bb.value(i),
                    relation: required(opt_str(rel, i), t, col::RELATION, i)?,
                })
            })
            .collect()
    }
}
