//! The cluster stage's tables: the k sweep (one row per k), the K-means labels of every
//! k (one row per k and image) and the chosen clustering's PSG (one row per image).

use std::sync::Arc;

use arrow::array::{
    Array, ArrayRef, FixedSizeListArray, FixedSizeListBuilder, Float64Array, Float64Builder,
    RecordBatch, UInt32Builder, UInt64Builder,
};
use arrow::datatypes::{DataType, Field, SchemaRef};

use crate::columns::{TableError, batch, col, f64s, schema, u32s, u64s};

/// One row of `clusters/sweep.parquet`.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepTableRow {
    /// Number of clusters.
    pub k: u32,
    /// K-means inertia (mean squared distance to the nearest centroid).
    pub inertia: f64,
    /// Demonstrations with two images in one cluster.
    pub incorrect: u64,
    /// The same as a share of the demonstrations that have images.
    pub incorrect_rate: f64,
    /// H(S_{t+1} | S_t, a) of the demonstrated transitions from images, in bits.
    pub transition_entropy_bits: f64,
}

impl SweepTableRow {
    /// The table's name.
    pub const TABLE: &'static str = "cluster_sweep";

    /// The Arrow schema.
    pub fn schema() -> SchemaRef {
        schema(
            Self::TABLE,
            vec![
                Field::new("k", DataType::UInt32, false),
                Field::new("inertia", DataType::Float64, false),
                Field::new("incorrect", DataType::UInt64, false),
                Field::new("incorrect_rate", DataType::Float64, false),
                Field::new("transition_entropy_bits", DataType::Float64, false),
            ],
        )
    }

    /// Rows to a batch.
    pub fn to_batch(rows: &[Self]) -> Result<RecordBatch, TableError> {
        let f64col = |f: fn(&Self) -> f64| -> ArrayRef {
            Arc::new(Float64Array::from_iter_values(rows.iter().map(f)))
        };
        let columns: Vec<ArrayRef> = vec![
            Arc::new(arrow::array::UInt32Array::from_iter_values(
                rows.iter().map(|r| r.k),
            )),
            f64col(|r| r.inertia),
            Arc::new(arrow::array::UInt64Array::from_iter_values(
                rows.iter().map(|r| r.incorrect),
            )),
            f64col(|r| r.incorrect_rate),
            f64col(|r| r.transition_entropy_bits),
        ];
        batch(Self::TABLE, Self::schema(), columns)
    }

    /// A batch back to rows.
    pub fn from_batch(b: &RecordBatch) -> Result<Vec<Self>, TableError> {
        let t = Self::TABLE;
        let (k, inertia, incorrect) = (
            u32s(b, t, "k")?,
            f64s(b, t, "inertia")?,
            u64s(b, t, "incorrect")?,
        );
        let (rate, entropy) = (
            f64s(b, t, "incorrect_rate")?,
            f64s(b, t, "transition_entropy_bits")?,
        );
        Ok((0..b.num_rows())
            .map(|i| Self {
                k: k.value(i),
                inertia: inertia.value(i),
                incorrect: incorrect.value(i),
                incorrect_rate: rate.value(i),
                transition_entropy_bits: entropy.value(i),
            })
            .collect())
    }
}

/// One row of `clusters/labels.parquet`: an image's K-means cluster for one k.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ClusterLabelRow {
    /// Number of clusters of that fit.
    pub k: u32,
    /// The image.
    pub image_id: u64,
    /// Its cluster, 0..k.
    pub cluster: u32,
}

impl ClusterLabelRow {
    /// The table's name.
    pub const TABLE: &'static str = "cluster_labels";

    /// The Arrow schema.
    pub fn schema() -> SchemaRef {
        schema(
            Self::TABLE,
            vec![
                Field::new("k", DataType::UInt32, false),
                Field::new(col::IMAGE_ID, DataType::UInt64, false),
                Field::new("cluster", DataType::UInt32, false),
            ],
        )
    }

    /// Rows to a batch.
    pub fn to_batch(rows: &[Self]) -> Result<RecordBatch, TableError> {
        let (mut k, mut id, mut c) = (
            UInt32Builder::new(),
            UInt64Builder::new(),
            UInt32Builder::new(),
        );
        for r in rows {
            k.append_value(r.k);
            id.append_value(r.image_id);
            c.append_value(r.cluster);
        }
        let columns: Vec<ArrayRef> = vec![
            Arc::new(k.finish()),
            Arc::new(id.finish()),
            Arc::new(c.finish()),
        ];
        batch(Self::TABLE, Self::schema(), columns)
    }

    /// A batch back to rows.
    pub fn from_batch(b: &RecordBatch) -> Result<Vec<Self>, TableError> {
        let t = Self::TABLE;
        let (k, id, c) = (
            u32s(b, t, "k")?,
            u64s(b, t, col::IMAGE_ID)?,
            u32s(b, t, "cluster")?,
        );
        Ok((0..b.num_rows())
            .map(|i| Self {
                k: k.value(i),
                image_id: id.value(i),
                cluster: c.value(i),
            })
            .collect())
    }
}

/// One row of `clusters/psg.parquet`: an image's GMM posterior over the chosen k
/// clusters, and its most probable cluster.
#[derive(Debug, Clone, PartialEq)]
pub struct PsgRow {
    /// The image.
    pub image_id: u64,
    /// The most probable cluster.
    pub cluster: u32,
    /// The posterior, one probability per cluster.
    pub psg: Vec<f64>,
}

impl PsgRow {
    /// The table's name.
    pub const TABLE: &'static str = "psg";

    /// The Arrow schema for `k` clusters.
    pub fn schema(k: i32) -> SchemaRef {
        let item = Arc::new(Field::new("item", DataType::Float64, false));
        schema(
            Self::TABLE,
            vec![
                Field::new(col::IMAGE_ID, DataType::UInt64, false),
                Field::new("cluster", DataType::UInt32, false),
                Field::new("psg", DataType::FixedSizeList(item, k), false),
            ],
        )
    }

    /// Rows (all over `k` clusters) to a batch.
    pub fn to_batch(rows: &[Self], k: i32) -> Result<RecordBatch, TableError> {
        let item = Arc::new(Field::new("item", DataType::Float64, false));
        let (mut id, mut c) = (UInt64Builder::new(), UInt32Builder::new());
        let mut psg = FixedSizeListBuilder::new(Float64Builder::new(), k).with_field(item);
        for r in rows {
            if r.psg.len() != k as usize {
                return Err(TableError::Arrow {
                    table: Self::TABLE,
                    message: format!(
                        "image {} has a PSG over {} clusters, not {k}",
                        r.image_id,
                        r.psg.len()
                    ),
                });
            }
            id.append_value(r.image_id);
            c.append_value(r.cluster);
            psg.values().append_slice(&r.psg);
            psg.append(true);
        }
        let columns: Vec<ArrayRef> = vec![
            Arc::new(id.finish()),
            Arc::new(c.finish()),
            Arc::new(psg.finish()),
        ];
        batch(Self::TABLE, Self::schema(k), columns)
    }

    /// A batch back to rows.
    pub fn from_batch(b: &RecordBatch) -> Result<Vec<Self>, TableError> {
        let t = Self::TABLE;
        let (id, c) = (u64s(b, t, col::IMAGE_ID)?, u32s(b, t, "cluster")?);
        let bad = TableError::Column {
            table: t,
            column: "psg",
            expected: "FixedSizeList<Float64>",
        };
        let list = b
            .column_by_name("psg")
            .and_then(|a| a.as_any().downcast_ref::<FixedSizeListArray>())
            .ok_or(bad.clone())?;
        (0..b.num_rows())
            .map(|i| {
                let v = list.value(i);
                let f = v
                    .as_any()
                    .downcast_ref::<Float64Array>()
                    .ok_or(bad.clone())?;
                Ok(Self {
                    image_id: id.value(i),
                    cluster: c.value(i),
                    psg: f.values().to_vec(),
                })
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cluster_tables_round_trip() {
        let sweep = vec![SweepTableRow {
            k: 4,
            inertia: 1.5,
            incorrect: 3,
            incorrect_rate: 0.01,
            transition_entropy_bits: 0.2,
        }];
        assert_eq!(
            SweepTableRow::from_batch(&SweepTableRow::to_batch(&sweep).unwrap()).unwrap(),
            sweep
        );
        let labels = vec![
            ClusterLabelRow {
                k: 2,
                image_id: 7,
                cluster: 1,
            },
            ClusterLabelRow {
                k: 3,
                image_id: 7,
                cluster: 2,
            },
        ];
        assert_eq!(
            ClusterLabelRow::from_batch(&ClusterLabelRow::to_batch(&labels).unwrap()).unwrap(),
            labels
        );
        let psg = vec![PsgRow {
            image_id: 7,
            cluster: 1,
            psg: vec![0.25, 0.75],
        }];
        assert_eq!(
            PsgRow::from_batch(&PsgRow::to_batch(&psg, 2).unwrap()).unwrap(),
            psg
        );
        assert!(PsgRow::to_batch(&psg, 3).is_err());
    }
}
