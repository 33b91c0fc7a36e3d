//! A dataset episode in Rerun: its images per step, its primitives on a state timeline,
//! its symbolic readings and its ground truth (sent as columns), on the `step` timeline
//! and the recording's own `log_time_ns`.

use rerun::RecordingStream;
use unbolt_schemas::{GroundTruthRow, ImageRow, Primitive, StepRow};

use crate::ViewerError;
use crate::paths::{
    ACTIONS, CAMERA, LOG_TIME_NS, READINGS, STEP, TRUTH_ALIGNED, TRUTH_BLOCKED, TRUTH_MISALIGNMENT,
};

/// What is logged of one dataset episode.
pub struct EpisodeView<'a> {
    /// Its steps, in order.
    pub steps: &'a [StepRow],
    /// Its images (rgb8, as the dataset stores them).
    pub images: &'a [ImageRow],
    /// Its ground truth, if the dataset has it.
    pub truth: &'a [GroundTruthRow],
}

/// Logs an episode.
pub fn log_episode(rec: &RecordingStream, view: &EpisodeView<'_>) -> Result<(), ViewerError> {
    for step in view.steps {
        rec.set_time_sequence(STEP, i64::from(step.step));
        rec.set_timestamp_nanos_since_epoch(LOG_TIME_NS, step.log_time_ns);
        let action = step.action.map_or("start", Primitive::name);
        rec.log(ACTIONS, &rerun::StateChange::single(action))?;
        if let Some(symbol) = &step.symbol {
            rec.log(
                READINGS,
                &rerun::TextLog::new(format!("step {}: {action} → {symbol}", step.step))
                    .with_level(rerun::TextLogLevel::INFO),
            )?;
        }
        if let Some(id) = step.image_id {
            let image = view
                .images
                .iter()
                .find(|i| i.image_id == id)
                .ok_or_else(|| {
                    ViewerError::Data(format!("image {id} of step {} is missing", step.step))
                })?;
            if image.encoding != "rgb8" {
                return Err(ViewerError::Data(format!(
                    "image {id} is {}, the viewer shows rgb8",
                    image.encoding
                )));
            }
            rec.log(
                CAMERA,
                &rerun::Image::from_rgb24(image.data.clone(), [image.width, image.height]),
            )?;
        }
    }
    // The ground truth as three series, sent as columns in one batch each.
    let mut truth: Vec<&GroundTruthRow> = view.truth.iter().collect();
    truth.sort_by_key(|t| t.step);
    if !truth.is_empty() {
        let steps: Vec<i64> = truth.iter().map(|t| i64::from(t.step)).collect();
        for (path, values) in [
            (
                TRUTH_MISALIGNMENT,
                truth.iter().map(|t| t.misalignment_mm).collect::<Vec<_>>(),
            ),
            (
                TRUTH_BLOCKED,
                truth
                    .iter()
                    .map(|t| f64::from(u8::from(t.blocked)))
                    .collect(),
            ),
            (
                TRUTH_ALIGNED,
                truth
                    .iter()
                    .map(|t| f64::from(u8::from(t.aligned)))
                    .collect(),
            ),
        ] {
            rec.send_columns(
                path,
                [rerun::TimeColumn::new_sequence(STEP, steps.clone())],
                rerun::Scalars::new(values).columns_of_unit_batches()?,
            )?;
        }
    }
    Ok(())
}
