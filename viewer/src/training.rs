//! Training in Rerun: every loss term and the L1 distances per relation as time series
//! over the `epoch` timeline (sent as columns), and a few images beside the trained
//! network's reconstructions.

use rerun::RecordingStream;

use crate::ViewerError;
use crate::paths::{EPOCH, TRAINING};

/// What is logged of a training run.
pub struct TrainingView<'a> {
    /// The epochs of the log (0 = before training).
    pub epochs: &'a [u32],
    /// Each logged quantity: its name and one value per epoch (NaN where not measured).
    pub series: &'a [(String, Vec<f64>)],
    /// Images and their reconstructions: (width, height, input rgb8, reconstruction rgb8).
    pub reconstructions: &'a [(u32, u32, Vec<u8>, Vec<u8>)],
}

/// Logs a training run.
pub fn log_training(rec: &RecordingStream, view: &TrainingView<'_>) -> Result<(), ViewerError> {
    for (name, values) in view.series {
        let (epochs, values): (Vec<i64>, Vec<f64>) = view
            .epochs
            .iter()
            .zip(values)
            .filter(|(_, v)| v.is_finite())
            .map(|(e, v)| (i64::from(*e), *v))
            .unzip();
        if epochs.is_empty() {
            continue;
        }
        let times = rerun::TimeColumn::new_sequence(EPOCH, epochs);
        rec.send_columns(
            format!("{TRAINING}/{name}"),
            [times],
            rerun::Scalars::new(values).columns_of_unit_batches()?,
        )?;
    }
    for (i, (w, h, input, output)) in view.reconstructions.iter().enumerate() {
        rec.log_static(
            format!("{TRAINING}/reconstruction/{i}/input"),
            &rerun::Image::from_rgb24(input.clone(), [*w, *h]),
        )?;
        rec.log_static(
            format!("{TRAINING}/reconstruction/{i}/output"),
            &rerun::Image::from_rgb24(output.clone(), [*w, *h]),
        )?;
    }
    Ok(())
}
