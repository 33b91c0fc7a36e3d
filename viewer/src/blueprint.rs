//! The layouts each kind of recording opens in.

use rerun::blueprint::{
    BarChartView, Blueprint, Horizontal, Spatial2DView, StateTimelineView, TextDocumentView,
    TextLogView, TimePanel, TimeSeriesView, Vertical,
};

use crate::paths::{
    ACTIONS, BELIEF_ENTROPY, BELIEF_LIKELIHOOD, BELIEF_POSTERIOR, BELIEF_PREDICTION, CAMERA, EPOCH,
    EVENTS, KL_DEVIATION, LATENT_MU, LATENTS_BY_CLASS, LATENTS_BY_CLUSTER, PLAN, PSG_BELIEVED,
    PSG_OBSERVED, PSG_PREDICTED, READINGS, STEP, TRAINING,
};

/// A dataset episode: the camera beside the primitives, readings and ground truth.
pub fn episode() -> Blueprint {
    Blueprint::new(Horizontal::new([
        Spatial2DView::new("camera")
            .with_origin(format!("/{CAMERA}"))
            .into(),
        Vertical::new([
            StateTimelineView::new("primitives")
                .with_origin(format!("/{ACTIONS}"))
                .into(),
            TimeSeriesView::new("ground truth")
                .with_origin("/truth")
                .into(),
            TextLogView::new("readings")
                .with_origin(format!("/{READINGS}"))
                .into(),
        ])
        .into(),
    ]))
    .with_time_panel(TimePanel::new().with_timeline(STEP))
}

/// An execution trace: camera and latent space on the left; distributions, the belief's
/// update (prediction, likelihood, posterior), KL, plan and events on the right.
pub fn trace() -> Blueprint {
    Blueprint::new(Horizontal::new([
        Vertical::new([
            Spatial2DView::new("camera")
                .with_origin(format!("/{CAMERA}"))
                .into(),
            Spatial2DView::new("latent space (PCA of the training latents)")
                .with_origin("/latent_space")
                .into(),
        ])
        .into(),
        Vertical::new([
            Horizontal::new([
                BarChartView::new("observed distribution")
                    .with_origin(format!("/{PSG_OBSERVED}"))
                    .into(),
                BarChartView::new("predicted distribution")
                    .with_origin(format!("/{PSG_PREDICTED}"))
                    .into(),
                BarChartView::new("believed distribution")
                    .with_origin(format!("/{PSG_BELIEVED}"))
                    .into(),
            ])
            .into(),
            Horizontal::new([
                BarChartView::new("belief: prediction b·P^a")
                    .with_origin(format!("/{BELIEF_PREDICTION}"))
                    .into(),
                BarChartView::new("belief: the image's likelihood")
                    .with_origin(format!("/{BELIEF_LIKELIHOOD}"))
                    .into(),
                BarChartView::new("belief: posterior (planned from)")
                    .with_origin(format!("/{BELIEF_POSTERIOR}"))
                    .into(),
            ])
            .into(),
            BarChartView::new("latent μ")
                .with_origin(format!("/{LATENT_MU}"))
                .into(),
            TimeSeriesView::new("KL deviation, belief entropy (bits) and ground truth")
                .with_contents([
                    format!("/{KL_DEVIATION}"),
                    format!("/{BELIEF_ENTROPY}"),
                    "/truth/**".to_owned(),
                ])
                .into(),
            StateTimelineView::new("primitives")
                .with_origin(format!("/{ACTIONS}"))
                .into(),
            Horizontal::new([
                TextDocumentView::new("plan")
                    .with_origin(format!("/{PLAN}"))
                    .into(),
                TextLogView::new("events")
                    .with_origin(format!("/{EVENTS}"))
                    .into(),
            ])
            .into(),
        ])
        .into(),
    ]))
    .with_time_panel(TimePanel::new().with_timeline(STEP))
}

/// Training: the loss terms, the L1 distances per relation, and the reconstructions.
pub fn training() -> Blueprint {
    Blueprint::new(Horizontal::new([
        Vertical::new([
            TimeSeriesView::new("training loss")
                .with_contents([format!("/{TRAINING}/train_*")])
                .into(),
            TimeSeriesView::new("validation loss")
                .with_contents([format!("/{TRAINING}/val_*")])
                .into(),
            TimeSeriesView::new("mean L1 of μ per relation")
                .with_contents([format!("/{TRAINING}/l1_*")])
                .into(),
        ])
        .into(),
        Spatial2DView::new("images and reconstructions")
            .with_origin(format!("/{TRAINING}/reconstruction"))
            .into(),
    ]))
    .with_time_panel(TimePanel::new().with_timeline(EPOCH))
}

/// The audit's latents: by relation class beside by GMM cluster.
pub fn latents() -> Blueprint {
    Blueprint::new(Horizontal::new([
        Spatial2DView::new("latents by relation class")
            .with_origin(format!("/{LATENTS_BY_CLASS}"))
            .into(),
        Spatial2DView::new("latents by GMM cluster")
            .with_origin(format!("/{LATENTS_BY_CLUSTER}"))
            .into(),
    ]))
}
