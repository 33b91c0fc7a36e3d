//! An execution trace in Rerun: per step the camera image, μ as a bar chart, the
//! observed and predicted distributions and the belief's update (the filter's
//! prediction, the image's likelihood, the posterior) as bar charts over named states,
//! the belief's entropy and the KL
//! deviation as a time series, the plan as Markdown, re-plans in a text log, the
//! primitive on a state timeline, the ground truth, and the latent in a 2-D projection
//! of the training latents (coloured by cluster, with the cluster centres and the path
//! so far).

use rerun::RecordingStream;

use crate::ViewerError;
use crate::paths::{
    ACTIONS, BELIEF_ENTROPY, BELIEF_LIKELIHOOD, BELIEF_POSTERIOR, BELIEF_PREDICTION, CAMERA,
    EVENTS, KL_DEVIATION, LATENT_MU, PLAN, PSG_BELIEVED, PSG_OBSERVED, PSG_PREDICTED,
    SPACE_CENTRES, SPACE_CURRENT, SPACE_PATH, SPACE_TRAINING, STATE_NAMES, STEP, TRUTH_ALIGNED,
    TRUTH_BLOCKED, TRUTH_MISALIGNMENT,
};
use crate::projection::Projection;

/// One executed step, as plain data.
#[derive(Debug, Clone, PartialEq)]
pub struct TraceFrame {
    /// 1, 2, ….
    pub step: u32,
    /// The primitive executed.
    pub action: String,
    /// What was observed: "image" or a symbol.
    pub observed: String,
    /// The camera image (width, height, rgb8 bytes) when one was observed.
    pub image: Option<(u32, u32, Vec<u8>)>,
    /// μ of that image.
    pub mu: Option<Vec<f32>>,
    /// The observed distribution over states.
    pub observed_distribution: Vec<f64>,
    /// What the episode took the observation to be when it doubted some states.
    pub believed_distribution: Option<Vec<f64>>,
    /// The state whose reading the episode began to doubt at this step.
    pub doubted: Option<String>,
    /// The belief's update at this step (ours).
    pub belief: Option<TraceBelief>,
    /// The distribution the plan predicted for this step.
    pub predicted: Option<Vec<f64>>,
    /// D(observed ‖ predicted).
    pub kl_deviation: Option<f64>,
    /// A new plan was made after this step.
    pub replanned: bool,
    /// Contingent plans: the state whose branch of the policy the observation matched.
    pub branch: Option<String>,
    /// The remaining plan.
    pub plan: Vec<String>,
    /// It met the goal test.
    pub plan_meets_goal: bool,
    /// The cell's ground truth after the step, where it is known (a simulated cell).
    pub truth: Option<TraceTruth>,
}

/// The belief's update at a step: the filter's prediction, the observation's
/// likelihood and the posterior the episode planned from, each over the states.
#[derive(Debug, Clone, PartialEq)]
pub struct TraceBelief {
    /// b·P^a after the primitive.
    pub prediction: Vec<f64>,
    /// The observation's likelihood (normalised).
    pub likelihood: Vec<f64>,
    /// The belief after the step.
    pub posterior: Vec<f64>,
    /// Its entropy (bits).
    pub entropy_bits: f64,
}

/// The cell's ground truth at a step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TraceTruth {
    /// True tool-to-bolt distance (mm).
    pub misalignment_mm: f64,
    /// True: within tolerance.
    pub aligned: bool,
    /// True: blocked.
    pub blocked: bool,
}

/// What is logged of one execution.
pub struct TraceView<'a> {
    /// The episode.
    pub episode_id: &'a str,
    /// Names of the distribution's states.
    pub state_names: &'a [String],
    /// The steps.
    pub frames: &'a [TraceFrame],
    /// The latent-space projection with the training latents and their clusters.
    pub space: Option<&'a LatentSpace>,
}

/// The training latents in 2-D.
pub struct LatentSpace {
    /// The fitted projection.
    pub projection: Projection,
    /// Projected training latents.
    pub points: Vec<[f32; 2]>,
    /// Their clusters.
    pub clusters: Vec<u32>,
    /// Projected cluster centres.
    pub centres: Vec<[f32; 2]>,
}

/// Colours of classes and clusters, in order.
pub(crate) const PALETTE: [u32; 8] = [
    0x1f77b4ff, 0xff7f0eff, 0x2ca02cff, 0xd62728ff, 0x9467bdff, 0x8c564bff, 0xe377c2ff, 0x7f7f7fff,
];

/// Logs an execution trace.
pub fn log_trace(rec: &RecordingStream, view: &TraceView<'_>) -> Result<(), ViewerError> {
    rec.log_static(
        STATE_NAMES,
        &rerun::TextDocument::new(format!(
            "Bars of the distributions, left to right: {}",
            view.state_names.join(", ")
        )),
    )?;
    if let Some(space) = view.space {
        log_space(rec, space)?;
    }
    rec.set_time_sequence(STEP, 0);
    rec.log(ACTIONS, &rerun::StateChange::single("start"))?;
    let mut path: Vec<[f32; 2]> = Vec::new();
    for f in view.frames {
        rec.set_time_sequence(STEP, i64::from(f.step));
        rec.log(ACTIONS, &rerun::StateChange::single(f.action.as_str()))?;
        if let Some((w, h, data)) = &f.image {
            rec.log(CAMERA, &rerun::Image::from_rgb24(data.clone(), [*w, *h]))?;
        }
        if let Some(mu) = &f.mu {
            rec.log(LATENT_MU, &rerun::BarChart::new(mu.clone()))?;
            if let Some(space) = view.space {
                path.push(space.projection.project(mu));
                log_path(rec, &path)?;
            }
        }
        log_distributions(rec, f)?;
        log_plan(rec, view.episode_id, f)?;
        log_truth(rec, f)?;
    }
    Ok(())
}

/// The training latents and the cluster centres, once per recording.
fn log_space(rec: &RecordingStream, space: &LatentSpace) -> Result<(), ViewerError> {
    let colours: Vec<u32> = space
        .clusters
        .iter()
        .map(|c| PALETTE[*c as usize % PALETTE.len()])
        .collect();
    rec.log_static(
        SPACE_TRAINING,
        &rerun::Points2D::new(space.points.clone())
            .with_colors(colours)
            .with_radii([0.02f32]),
    )?;
    let labels: Vec<String> = (0..space.centres.len()).map(|c| format!("c{c}")).collect();
    rec.log_static(
        SPACE_CENTRES,
        &rerun::Points2D::new(space.centres.clone())
            .with_radii([0.08f32])
            .with_colors([0x000000ffu32])
            .with_labels(labels),
    )?;
    Ok(())
}

/// The current latent and the path so far in the projected latent space.
fn log_path(rec: &RecordingStream, path: &[[f32; 2]]) -> Result<(), ViewerError> {
    if let Some(p) = path.last() {
        rec.log(
            SPACE_CURRENT,
            &rerun::Points2D::new([*p])
                .with_radii([0.1f32])
                .with_colors([0xff0000ffu32]),
        )?;
    }
    rec.log(
        SPACE_PATH,
        &rerun::LineStrips2D::new([path.to_vec()]).with_colors([0xff000080u32]),
    )?;
    Ok(())
}

/// The observed and predicted distributions and the KL deviation between them.
fn log_distributions(rec: &RecordingStream, f: &TraceFrame) -> Result<(), ViewerError> {
    rec.log(
        PSG_OBSERVED,
        &rerun::BarChart::new(f.observed_distribution.clone()),
    )?;
    rec.log(
        PSG_BELIEVED,
        &rerun::BarChart::new(
            f.believed_distribution
                .as_ref()
                .unwrap_or(&f.observed_distribution)
                .clone(),
        ),
    )?;
    if let Some(p) = &f.predicted {
        rec.log(PSG_PREDICTED, &rerun::BarChart::new(p.clone()))?;
    }
    if let Some(kl) = f.kl_deviation {
        rec.log(KL_DEVIATION, &rerun::Scalars::single(kl))?;
    }
    if let Some(b) = &f.belief {
        rec.log(
            BELIEF_PREDICTION,
            &rerun::BarChart::new(b.prediction.clone()),
        )?;
        rec.log(
            BELIEF_LIKELIHOOD,
            &rerun::BarChart::new(b.likelihood.clone()),
        )?;
        rec.log(BELIEF_POSTERIOR, &rerun::BarChart::new(b.posterior.clone()))?;
        rec.log(BELIEF_ENTROPY, &rerun::Scalars::single(b.entropy_bits))?;
    }
    Ok(())
}

/// The remaining plan, and the step as an event (a warning when it re-planned).
fn log_plan(rec: &RecordingStream, episode_id: &str, f: &TraceFrame) -> Result<(), ViewerError> {
    let plan = if f.plan.is_empty() {
        "(nothing left to execute)".to_owned()
    } else {
        format!(
            "{}{}",
            f.plan.join(" → "),
            if f.plan_meets_goal {
                ""
            } else {
                "  (below the goal threshold)"
            }
        )
    };
    rec.log(
        PLAN,
        &rerun::TextDocument::from_markdown(format!(
            "**{episode_id}** step {}: plan {plan}",
            f.step
        )),
    )?;
    let (level, text) = if let Some(d) = &f.doubted {
        (
            rerun::TextLogLevel::WARN,
            format!(
                "step {}: {} left {d} as it was too often: the camera's reading of {d} is doubted; re-plan → {plan}",
                f.step, f.action
            ),
        )
    } else if f.replanned {
        (
            rerun::TextLogLevel::WARN,
            format!(
                "step {}: {} observed {}, deviates: re-plan → {plan}",
                f.step, f.action, f.observed
            ),
        )
    } else {
        (
            rerun::TextLogLevel::INFO,
            match &f.branch {
                Some(b) => format!(
                    "step {}: {} observed {}: branch {b} of the policy",
                    f.step, f.action, f.observed
                ),
                None => format!("step {}: {} observed {}", f.step, f.action, f.observed),
            },
        )
    };
    rec.log(EVENTS, &rerun::TextLog::new(text).with_level(level))?;
    Ok(())
}

/// The simulator's ground truth at the step (nothing where it is not known).
fn log_truth(rec: &RecordingStream, f: &TraceFrame) -> Result<(), ViewerError> {
    let Some(f) = &f.truth else {
        return Ok(());
    };
    rec.log(
        TRUTH_MISALIGNMENT,
        &rerun::Scalars::single(f.misalignment_mm),
    )?;
    rec.log(
        TRUTH_BLOCKED,
        &rerun::Scalars::single(f64::from(u8::from(f.blocked))),
    )?;
    rec.log(
        TRUTH_ALIGNED,
        &rerun::Scalars::single(f64::from(u8::from(f.aligned))),
    )?;
    Ok(())
}
