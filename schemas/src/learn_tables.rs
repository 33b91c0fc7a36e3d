//! The learning stages' tables: the training log (one row per epoch) and the latents
//! (one row per image).

use std::sync::Arc;

use arrow::array::{
    Array, ArrayRef, FixedSizeListArray, FixedSizeListBuilder, Float32Array, Float32Builder,
    Float64Array, Float64Builder, RecordBatch, StringBuilder, UInt32Builder, UInt64Builder,
};
use arrow::datatypes::{DataType, Field, SchemaRef};

use crate::columns::{TableError, batch, col, opt_str, required, schema, strings, u32s, u64s};

/// The training log's float columns, in order.
pub const TRAIN_LOG_COLUMNS: [&str; 12] = [
    "train_total",
    "train_reconstruction",
    "train_kl",
    "train_relation",
    "val_total",
    "val_reconstruction",
    "val_kl",
    "val_relation",
    "l1_inclusive",
    "l1_exclusive",
    "l1_independent",
    "images_per_sec",
];

/// One row of `model/training_log.parquet`: the mean loss terms of an epoch on the
/// training and validation pairs, the mean L1 distance of μ per relation on the
/// validation pairs after it (epoch 0 is before training), and the speed.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainLogRow {
    /// 0 = before training.
    pub epoch: u32,
    /// The values of [`TRAIN_LOG_COLUMNS`], in order (NaN where not measured).
    pub values: [f64; 12],
}

impl TrainLogRow {
    /// The table's name.
    pub const TABLE: &'static str = "training_log";

    /// The Arrow schema.
    pub fn schema() -> SchemaRef {
        let mut fields = vec![Field::new("epoch", DataType::UInt32, false)];
        fields.extend(
            TRAIN_LOG_COLUMNS
                .iter()
                .map(|c| Field::new(*c, DataType::Float64, false)),
        );
        schema(Self::TABLE, fields)
    }

    /// Rows to a batch.
    pub fn to_batch(rows: &[Self]) -> Result<RecordBatch, TableError> {
        let mut epoch = UInt32Builder::new();
        let mut cols: Vec<Float64Builder> = TRAIN_LOG_COLUMNS
            .iter()
            .map(|_| Float64Builder::new())
            .collect();
        for r in rows {
            epoch.append_value(r.epoch);
            for (b, v) in cols.iter_mut().zip(r.values) {
                b.append_value(v);
            }
        }
        let mut columns: Vec<ArrayRef> = vec![Arc::new(epoch.finish())];
        columns.extend(cols.iter_mut().map(|b| Arc::new(b.finish()) as ArrayRef));
        batch(Self::TABLE, Self::schema(), columns)
    }

    /// A batch back to rows.
    pub fn from_batch(b: &RecordBatch) -> Result<Vec<Self>, TableError> {
        let t = Self::TABLE;
        let epoch = u32s(b, t, "epoch")?;
        let cols: Vec<&Float64Array> = TRAIN_LOG_COLUMNS
            .iter()
            .map(|c| {
                b.column_by_name(c)
                    .and_then(|a| a.as_any().downcast_ref::<Float64Array>())
                    .ok_or(TableError::Column {
                        table: t,
                        column: c,
                        expected: "Float64",
                    })
            })
            .collect::<Result<_, _>>()?;
        Ok((0..b.num_rows())
            .map(|i| TrainLogRow {
                epoch: epoch.value(i),
                values: std::array::from_fn(|k| cols[k].value(i)),
            })
            .collect())
    }
}

/// One row of `latents.parquet`.
#[derive(Debug, Clone, PartialEq)]
pub struct LatentRow {
    /// The image.
    pub image_id: u64,
    /// Posterior mean.
    pub mu: Vec<f32>,
    /// Posterior log-variance.
    pub logvar: Vec<f32>,
    /// BLAKE3 hash of the model file that made it.
    pub model_hash: String,
}

impl LatentRow {
    /// The table's name.
    pub const TABLE: &'static str = "latents";

    /// The Arrow schema for latents of `dim` dimensions.
    pub fn schema(dim: i32) -> SchemaRef {
        let item = Arc::new(Field::new("item", DataType::Float32, false));
        schema(
            Self::TABLE,
            vec![
                Field::new(col::IMAGE_ID, DataType::UInt64, false),
                Field::new("mu", DataType::FixedSizeList(item.clone(), dim), false),
                Field::new("logvar", DataType::FixedSizeList(item, dim), false),
                Field::new("model_hash", DataType::Utf8, false),
            ],
        )
    }

    /// Rows (all of `dim` dimensions) to a batch.
    pub fn to_batch(rows: &[Self], dim: i32) -> Result<RecordBatch, TableError> {
        let item = Arc::new(Field::new("item", DataType::Float32, false));
        let mut id = UInt64Builder::new();
        let mut mu = FixedSizeListBuilder::new(Float32Builder::new(), dim).with_field(item.clone());
        let mut lv = FixedSizeListBuilder::new(Float32Builder::new(), dim).with_field(item);
        let mut hash = StringBuilder::new();
        for r in rows {
            if r.mu.len() != dim as usize || r.logvar.len() != dim as usize {
                return Err(TableError::Arrow {
                    table: Self::TABLE,
                    message: format!("image {} has a latent of the wrong size", r.image_id),
                });
            }
            id.append_value(r.image_id);
            mu.values().append_slice(&r.mu);
            mu.append(true);
            lv.values().append_slice(&r.logvar);
            lv.append(true);
            hash.append_value(&r.model_hash);
        }
        let columns: Vec<ArrayRef> = vec![
            Arc::new(id.finish()),
            Arc::new(mu.finish()),
            Arc::new(lv.finish()),
            Arc::new(hash.finish()),
        ];
        batch(Self::TABLE, Self::schema(dim), columns)
    }

    /// A batch back to rows.
    pub fn from_batch(b: &RecordBatch) -> Result<Vec<Self>, TableError> {
        let t = Self::TABLE;
        let id = u64s(b, t, col::IMAGE_ID)?;
        let list = |name: &'static str| {
            b.column_by_name(name)
                .and_then(|a| a.as_any().downcast_ref::<FixedSizeListArray>())
                .ok_or(TableError::Column {
                    table: t,
                    column: name,
                    expected: "FixedSizeList<Float32>",
                })
        };
        let (mu, lv) = (list("mu")?, list("logvar")?);
        let hash = strings(b, t, "model_hash")?;
        let floats = |l: &FixedSizeListArray, i: usize| -> Result<Vec<f32>, TableError> {
            let v = l.value(i);
            let f = v
                .as_any()
                .downcast_ref::<Float32Array>()
                .ok_or(TableError::Column {
                    table: t,
                    column: "mu",
                    expected: "Float32 items",
                })?;
            Ok(f.values().to_vec())
        };
        (0..b.num_rows())
            .map(|i| {
                Ok(LatentRow {
                    image_id: id.value(i),
                    mu: floats(mu, i)?,
                    logvar: floats(lv, i)?,
                    model_hash: required(opt_str(hash, i), t, "model_hash", i)?,
                })
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn latents_and_logs_round_trip() {
        let rows = vec![
            LatentRow {
                image_id: 1,
                mu: vec![0.5, -1.0],
                logvar: vec![0.0, 0.1],
                model_hash: "h".into(),
            },
            LatentRow {
                image_id: 2,
                mu: vec![1.5, 2.0],
                logvar: vec![-0.3, 0.2],
                model_hash: "h".into(),
            },
        ];
        assert_eq!(
            LatentRow::from_batch(&LatentRow::to_batch(&rows, 2).unwrap()).unwrap(),
            rows
        );
        assert!(LatentRow::to_batch(&rows, 3).is_err());
        let log = vec![
            TrainLogRow {
                epoch: 0,
                values: [1.0; 12],
            },
            TrainLogRow {
                epoch: 1,
                values: [2.0; 12],
            },
        ];
        assert_eq!(
            TrainLogRow::from_batch(&TrainLogRow::to_batch(&log).unwrap()).unwrap(),
            log
        );
    }
}
