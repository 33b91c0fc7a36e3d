//! The stages that run the network: train and embed.

use unbolt::args::GlobalArgs;
use unbolt::config::Config;
use unbolt::progress;
use unbolt::stages::{done_verb, run};
use unbolt_run::layout;

/// `unbolt train`.
pub fn train(global: &GlobalArgs, config: &Config, resume: bool) -> anyhow::Result<()> {
    let bar = progress::bar(global.quiet, layout::stage::TRAIN);
    let stage = unbolt_learn::TrainStage::new(config.train.clone(), resume, &bar);
    let forced = GlobalArgs {
        force: global.force || stage.forces_run(),
        ..global.clone()
    };
    let done = run(&forced, &stage)?;
    bar.finish_and_clear();
    let (s, verb) = (
        &done.summary,
        done_verb(done.ran, "trained", layout::stage::TRAIN),
    );
    tracing::info!(
        "train: {verb} {} epochs on {} ({} training, {} validation images, {:.0} images/s); mean L1 of μ {}",
        s.epochs,
        s.device,
        s.train_images,
        s.val_images,
        s.images_per_sec,
        unbolt_learn::l1_change_text(&s.l1_before, &s.l1_after)
    );
    Ok(())
}

/// `unbolt embed`.
pub fn embed(global: &GlobalArgs, config: &Config) -> anyhow::Result<()> {
    let bar = progress::bar(global.quiet, layout::stage::EMBED);
    let done = run(global, &unbolt_learn::EmbedStage::new(config.embed, &bar))?;
    bar.finish_and_clear();
    let (s, verb) = (
        &done.summary,
        done_verb(done.ran, "wrote", layout::stage::EMBED),
    );
    tracing::info!(
        "embed: {verb} {} latents of {} dimensions on {} into {} (model {})",
        s.images,
        s.latent_dim,
        s.device,
        global.run_dir.join(layout::LATENTS.path).display(),
        &s.model_hash.get(..12).unwrap_or("")
    );
    Ok(())
}
