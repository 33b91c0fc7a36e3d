//! The Rerun recordings that need the network: execution traces (with the latent space
//! of the run's encoder) and `unbolt view training` (with the trained network's
//! reconstructions).

use anyhow::Context;
use unbolt::args::GlobalArgs;
use unbolt_agent::{EpisodeTrace, Grounder};
use unbolt_run::RunDir;
use unbolt_schemas::{ImageRow, LatentRow, Table, TrainLogRow, for_each_batch, read_rows};
use unbolt_viewer::{
    LatentSpace, Projection, Sink, TraceFrame, TraceView, TrainingView, log_trace, log_training,
    open, trace_blueprint, training_blueprint,
};

/// The training latents in the PCA plane, coloured by the grounder's own GMM (so the
/// colours match the centres for any k), with the cluster centres; None when the run
/// has no latents. Computed once per run and k, not per trace.
pub fn latent_space(run: &RunDir, grounder: &Grounder) -> Option<LatentSpace> {
    let latents = read_rows::<LatentRow>(&run.path(unbolt_learn::LATENTS_FILE)).ok()?;
    let mus: Vec<Vec<f32>> = latents.into_iter().map(|l| l.mu).collect();
    let projection = Projection::fit(&mus)?;
    let points = mus.iter().map(|m| projection.project(m)).collect();
    let ops = grounder.operators();
    let clusters = mus
        .iter()
        .map(|m| {
            ops.psg(m).ok().map_or(0, |p| {
                p.iter()
                    .enumerate()
                    .max_by(|a, b| a.1.total_cmp(b.1))
                    .map_or(0, |(c, _)| c as u32)
            })
        })
        .collect();
    let centres = ops
        .file()
        .gmm
        .means
        .iter()
        .map(|m| projection.project_f64(m))
        .collect();
    Some(LatentSpace {
        projection,
        points,
        clusters,
        centres,
    })
}

/// Records an executed episode to `sink`; `space` is [`latent_space`] of the run.
pub fn trace(
    trace: &EpisodeTrace,
    grounder: Option<&Grounder>,
    space: Option<&LatentSpace>,
    sink: &Sink,
) -> anyhow::Result<()> {
    let names: Vec<String> = grounder
        .map(|g| g.operators().display_names())
        .unwrap_or_default();
    let frames: Vec<TraceFrame> = trace
        .steps
        .iter()
        .map(|s| TraceFrame {
            step: s.step as u32,
            action: s.action.name().to_owned(),
            observed: s.observed.clone(),
            image: s
                .image
                .as_ref()
                .map(|i| (i.width, i.height, i.data.clone())),
            mu: s.mu.clone(),
            observed_distribution: s.observed_distribution.clone(),
            believed_distribution: s.believed_distribution.clone(),
            doubted: s.doubted.and_then(|j| names.get(j).cloned()),
            belief: s.belief.as_ref().map(|b| unbolt_viewer::TraceBelief {
                prediction: b.prediction.clone(),
                likelihood: b.likelihood.clone(),
                posterior: b.posterior.clone(),
                entropy_bits: b.entropy_bits,
            }),
            predicted: s.predicted.clone(),
            kl_deviation: s.kl_deviation,
            replanned: s.replanned,
            branch: s.branch.and_then(|j| names.get(j).cloned()),
            plan: s.plan.iter().map(|p| p.name().to_owned()).collect(),
            plan_meets_goal: s.plan_meets_goal,
            truth: s.truth.map(|t| unbolt_viewer::TraceTruth {
                misalignment_mm: t.misalignment_mm,
                aligned: t.aligned,
                blocked: t.blocked,
            }),
        })
        .collect();
    let recording = open("unbolt", &trace.episode_id, trace_blueprint(), sink)?;
    log_trace(
        &recording.rec,
        &TraceView {
            episode_id: &trace.episode_id,
            state_names: &names,
            frames: &frames,
            space,
        },
    )?;
    recording.finish()?;
    Ok(())
}

/// Images per `view training` reconstruction panel.
const RECONSTRUCTIONS: usize = 4;

/// `unbolt view training`.
pub fn training(
    global: &GlobalArgs,
    config: &unbolt::config::Config,
    sink: Option<Sink>,
) -> anyhow::Result<()> {
    let sink = sink.context("say where to show it: --spawn, --save FILE.rrd or --serve")?;
    let run = RunDir::new(&global.run_dir);
    let model_dir = run.path(unbolt_run::layout::MODEL.path);
    let log = unbolt::view::read_table::<TrainLogRow>(&run, unbolt_run::layout::TRAINING_LOG)?;
    let epochs: Vec<u32> = log.iter().map(|r| r.epoch).collect();
    let series: Vec<(String, Vec<f64>)> = log.first().map_or_else(Vec::new, |first| {
        first
            .measures()
            .iter()
            .enumerate()
            .map(|(i, (name, _))| {
                (
                    (*name).to_owned(),
                    log.iter().map(|r| r.measures()[i].1).collect(),
                )
            })
            .collect()
    });
    let device = unbolt_learn::select_device(config.embed.device)?;
    let model = unbolt_learn::load_model(&model_dir, device)?;
    model
        .check_image_prep(&run, &model_dir)
        .map_err(|e| unbolt::exit::classified(e, "view training"))?;
    let px = model.arch.input_px as u32;
    let images_path = run.path(ImageRow::PATH);
    let mut picked: Vec<ImageRow> = Vec::new();
    for_each_batch(&images_path, |b| -> anyhow::Result<()> {
        for r in ImageRow::from_batch(&b)? {
            let is_val = unbolt_learn::is_validation(
                &r.episode_id,
                config.train.seed,
                config.train.validation_fraction,
            );
            if picked.len() < RECONSTRUCTIONS
                && is_val
                && r.width == px
                && r.height == px
                && r.encoding == "rgb8"
            {
                picked.push(r);
            }
        }
        Ok(())
    })
    .with_context(|| format!("reading {}", images_path.display()))?;
    let reconstructions = picked
        .iter()
        .map(|r| {
            Ok((
                px,
                px,
                r.data.clone(),
                model.reconstruct_rgb(&r.data, device)?,
            ))
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    let recording = open("unbolt", "training", training_blueprint(), &sink)?;
    log_training(
        &recording.rec,
        &TrainingView {
            epochs: &epochs,
            series: &series,
            reconstructions: &reconstructions,
        },
    )?;
    tracing::info!(
        "view: training log of {} epochs, {} reconstructions",
        epochs.len().saturating_sub(1),
        reconstructions.len()
    );
    recording.finish()?;
    Ok(())
}
