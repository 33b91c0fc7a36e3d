//! What the train stage reports. JSON has no NaN: serde_json writes a value that was
//! not measured (NaN) as null, and reading the manifest back turns null into NaN again,
//! so a skipped stage reports the same summary as the run that made it.

use serde::{Deserialize, Deserializer, Serialize};

fn null_as_nan<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

fn nulls_as_nan<'de, D: Deserializer<'de>>(d: D) -> Result<[f64; 3], D::Error> {
    Ok(<[Option<f64>; 3]>::deserialize(d)?.map(|v| v.unwrap_or(f64::NAN)))
}

/// What training did, as recorded in the manifest.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TrainSummary {
    /// The device used.
    pub device: String,
    /// Training images (after the validation split).
    pub train_images: usize,
    /// Validation images.
    pub val_images: usize,
    /// The epoch training resumed after (0 when it started fresh).
    pub resumed_from_epoch: u32,
    /// The last epoch.
    pub epochs: u32,
    /// Whether training stopped before `train.epochs` (`train.patience`).
    #[serde(default)]
    pub stopped_early: bool,
    /// The precision the forward passes ran at (`train.precision` resolved on this machine).
    #[serde(default)]
    pub precision: String,
    /// How the images and convolution weights lay in memory (`train.memory_format`
    /// resolved on this machine).
    #[serde(default)]
    pub memory_format: String,
    /// Training images per second over the epochs run (two per pair).
    #[serde(deserialize_with = "null_as_nan")]
    pub images_per_sec: f64,
    /// Mean L1 distance of μ per relation (inclusive, exclusive, independent) before
    /// training; NaN (null in the manifest) for a relation without validation pairs.
    #[serde(deserialize_with = "nulls_as_nan")]
    pub l1_before: [f64; 3],
    /// The same after the last epoch.
    #[serde(deserialize_with = "nulls_as_nan")]
    pub l1_after: [f64; 3],
    /// The last epoch's mean training loss.
    #[serde(deserialize_with = "null_as_nan")]
    pub final_train_total: f64,
}

/// The mean L1 distance of μ per relation for a log line: "inclusive 0.02, exclusive
/// 0.31, independent no validation pairs" (a relation without pairs was not measured).
pub fn l1_text(l1: &[f64; 3]) -> String {
    ["inclusive", "exclusive", "independent"]
        .iter()
        .zip(l1)
        .map(|(relation, v)| {
            if v.is_nan() {
                format!("{relation} no validation pairs")
            } else {
                format!("{relation} {v:.2}")
            }
        })
        .collect::<Vec<_>>()
        .join(", ")
}

/// Before → after per relation, as [`l1_text`] writes each.
pub fn l1_change_text(before: &[f64; 3], after: &[f64; 3]) -> String {
    ["inclusive", "exclusive", "independent"]
        .iter()
        .zip(before.iter().zip(after))
        .map(|(relation, (b, a))| {
            if b.is_nan() && a.is_nan() {
                format!("{relation} no validation pairs")
            } else {
                format!("{relation} {b:.2} → {a:.2}")
            }
        })
        .collect::<Vec<_>>()
        .join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_unmeasured_relation_is_said_so_in_the_log() {
        let l1 = [0.02, 0.31, f64::NAN];
        assert_eq!(
            l1_text(&l1),
            "inclusive 0.02, exclusive 0.31, independent no validation pairs"
        );
        assert_eq!(
            l1_change_text(&[0.5, 0.25, f64::NAN], &l1),
            "inclusive 0.50 → 0.02, exclusive 0.25 → 0.31, independent no validation pairs"
        );
        assert!(!l1_text(&l1).contains("NaN"));
    }

    #[test]
    fn regression_a_summary_with_unmeasured_values_reads_back_from_json() {
        let s = TrainSummary {
            l1_before: [0.5, f64::NAN, 1.0],
            final_train_total: f64::NAN,
            ..TrainSummary::default()
        };
        let value = serde_json::to_value(&s).unwrap();
        assert_eq!(value["l1_before"], serde_json::json!([0.5, null, 1.0]));
        let back: TrainSummary = serde_json::from_value(value).unwrap();
        assert!(back.l1_before[1].is_nan() && back.final_train_total.is_nan());
        assert_eq!((back.l1_before[0], back.l1_before[2]), (0.5, 1.0));
    }
}
