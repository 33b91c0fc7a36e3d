//! The audit's view of the latent space: every image's μ in the 2-D PCA plane, once
//! coloured by its relation class (the action suffix that followed it) and once by its
//! GMM cluster, with the class or cluster as each point's label.

use rerun::RecordingStream;

use crate::ViewerError;
use crate::paths::{LATENTS_BY_CLASS, LATENTS_BY_CLUSTER};
use crate::trace::PALETTE;

/// One image in the latent view.
pub struct LatentPoint {
    /// Its projected μ.
    pub xy: [f32; 2],
    /// Its relation class (e.g. "MID").
    pub class: String,
    /// Its GMM cluster.
    pub cluster: u32,
}

/// Logs the latent view (static: it has no time).
pub fn log_latents(rec: &RecordingStream, points: &[LatentPoint]) -> Result<(), ViewerError> {
    let mut classes: Vec<&str> = points.iter().map(|p| p.class.as_str()).collect();
    classes.sort_unstable();
    classes.dedup();
    let colour = |i: usize| PALETTE[i % PALETTE.len()];
    let xy: Vec<[f32; 2]> = points.iter().map(|p| p.xy).collect();
    let class_colours: Vec<u32> = points
        .iter()
        .map(|p| colour(classes.binary_search(&p.class.as_str()).unwrap_or(0)))
        .collect();
    rec.log_static(
        LATENTS_BY_CLASS,
        &rerun::Points2D::new(xy.clone())
            .with_colors(class_colours)
            .with_radii([0.03f32])
            .with_labels(points.iter().map(|p| p.class.clone())),
    )?;
    rec.log_static(
        LATENTS_BY_CLUSTER,
        &rerun::Points2D::new(xy)
            .with_colors(points.iter().map(|p| colour(p.cluster as usize)))
            .with_radii([0.03f32])
            .with_labels(points.iter().map(|p| format!("c{}", p.cluster))),
    )?;
    Ok(())
}
