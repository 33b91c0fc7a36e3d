//! The Rerun side of the command line without the network: where to show a recording
//! (`--spawn | --save | --serve`), `unbolt view episode` and `unbolt view latents`.
//! Execution traces and `view training` are unbolt-torch's (`traces.rs`).

use anyhow::Context;
use unbolt_run::RunDir;
use unbolt_run::layout::{self, Artifact};
use unbolt_schemas::{
    ClassRow, GroundTruthRow, ImageRow, LatentRow, PsgRow, StepRow, Table, for_each_batch,
    read_rows,
};
use unbolt_viewer::{
    EpisodeView, LatentPoint, Projection, Sink, episode_blueprint, latents_blueprint, log_episode,
    log_latents, open,
};

use crate::args::{GlobalArgs, SinkArgs, ViewSinkArgs};

/// The sink the flags ask for, if any.
pub fn sink(args: &SinkArgs, grpc_port: u16, web_port: u16) -> Option<Sink> {
    if args.spawn {
        Some(Sink::Spawn)
    } else if let Some(path) = &args.save {
        Some(Sink::Save(path.clone()))
    } else if args.serve {
        Some(Sink::Serve {
            grpc_port,
            web_port,
        })
    } else {
        None
    }
}

/// The sink of `unbolt view`'s flags, if any.
pub fn sink_of(args: &ViewSinkArgs) -> Option<Sink> {
    sink(&args.sink, args.grpc_port, args.web_port)
}

/// The rows of the table `artifact` of the run, a missing or unreadable table being
/// bad input that names the file and the command that makes it.
pub fn read_table<T: Table>(run: &RunDir, artifact: Artifact) -> anyhow::Result<Vec<T>> {
    debug_assert_eq!(artifact.path, T::PATH, "{artifact:?} is not {}", T::PATH);
    let path = run.path(artifact.path);
    read_rows::<T>(&path).map_err(|e| {
        crate::exit::classified(
            e,
            format!(
                "reading {} (run `unbolt {}`)",
                path.display(),
                artifact.made_by
            ),
        )
    })
}

/// `unbolt view episode E`.
pub fn episode(global: &GlobalArgs, id: &str, sink: Option<Sink>) -> anyhow::Result<()> {
    let sink = sink.context("say where to show it: --spawn, --save FILE.rrd or --serve")?;
    let run = RunDir::new(&global.run_dir);
    let steps_path = run.path(StepRow::PATH);
    let mut steps: Vec<StepRow> = read_table::<StepRow>(&run, layout::STEPS)?
        .into_iter()
        .filter(|s| s.episode_id == id)
        .collect();
    anyhow::ensure!(
        !steps.is_empty(),
        "{} has no episode {id}",
        steps_path.display()
    );
    steps.sort_by_key(|s| s.step);
    let images_path = run.path(ImageRow::PATH);
    let mut images = Vec::new();
    for_each_batch(&images_path, |b| -> anyhow::Result<()> {
        images.extend(
            ImageRow::from_batch(&b)?
                .into_iter()
                .filter(|r| r.episode_id == id),
        );
        Ok(())
    })
    .with_context(|| format!("reading {}", images_path.display()))?;
    let truth_path = run.path(GroundTruthRow::PATH);
    let truth: Vec<GroundTruthRow> = if truth_path.exists() {
        read_rows::<GroundTruthRow>(&truth_path)
            .with_context(|| format!("reading {}", truth_path.display()))?
            .into_iter()
            .filter(|t| t.episode_id == id)
            .collect()
    } else {
        Vec::new()
    };
    let recording = open("unbolt", id, episode_blueprint(), &sink)?;
    log_episode(
        &recording.rec,
        &EpisodeView {
            steps: &steps,
            images: &images,
            truth: &truth,
        },
    )?;
    tracing::info!(
        "view: episode {id}: {} steps, {} images",
        steps.len(),
        images.len()
    );
    recording.finish()?;
    Ok(())
}

/// `unbolt view latents`.
pub fn latents(global: &GlobalArgs, sink: Option<Sink>) -> anyhow::Result<()> {
    let sink = sink.context("say where to show it: --spawn, --save FILE.rrd or --serve")?;
    let run = RunDir::new(&global.run_dir);
    let latents = read_table::<LatentRow>(&run, layout::LATENTS)?;
    let classes: std::collections::HashMap<u64, String> =
        read_table::<ClassRow>(&run, layout::CLASSES)?
            .into_iter()
            .map(|c| (c.image_id, c.suffix))
            .collect();
    let clusters: std::collections::HashMap<u64, u32> = read_table::<PsgRow>(&run, layout::PSG)?
        .into_iter()
        .map(|r| (r.image_id, r.cluster))
        .collect();
    let mus: Vec<Vec<f32>> = latents.iter().map(|l| l.mu.clone()).collect();
    let projection = Projection::fit(&mus).context("there are no latents")?;
    let points = latents
        .iter()
        .map(|l| {
            Ok(LatentPoint {
                xy: projection.project(&l.mu),
                class: classes.get(&l.image_id).cloned().with_context(|| {
                    format!(
                        "image {} has no relation class; re-run `unbolt relate`",
                        l.image_id
                    )
                })?,
                cluster: *clusters.get(&l.image_id).with_context(|| {
                    format!(
                        "image {} has no cluster; re-run `unbolt cluster`",
                        l.image_id
                    )
                })?,
            })
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    let recording = open("unbolt", "latents", latents_blueprint(), &sink)?;
    log_latents(&recording.rec, &points)?;
    tracing::info!("view: {} latents by class and by cluster", points.len());
    recording.finish()?;
    Ok(())
}
