//! The stages that run the network: train, embed and imitate.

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
        "train: {verb} {} epochs on {} in {}, {} ({} training, {} validation images, {:.0} images/s); mean L1 of μ {}",
        s.epochs,
        s.device,
        s.precision,
        s.memory_format,
        s.train_images,
        s.val_images,
        s.images_per_sec,
        unbolt_learn::l1_change_text(&s.l1_before, &s.l1_after)
    );
    Ok(())
}

/// `unbolt imitate`.
pub fn imitate(global: &GlobalArgs, config: &Config) -> anyhow::Result<()> {
    let bar = progress::bar(global.quiet, layout::stage::IMITATE);
    let stage = unbolt_learn::ImitateStage::new(config.imitate.clone(), &bar);
    let done = run(global, &stage)?;
    bar.finish_and_clear();
    let s = &done.summary;
    let last = s.log.last();
    tracing::info!(
        "imitate: {} {} epochs on {} training and {} validation examples in {:.0} s; accuracy {:.3}, validation {:.3}; policy in {}",
        done_verb(done.ran, "trained", layout::stage::IMITATE),
        s.log.len(),
        s.train_examples,
        s.val_examples,
        s.train_secs,
        last.map_or(f64::NAN, |r| r.train_accuracy),
        last.map_or(f64::NAN, |r| r.val_accuracy),
        global.run_dir.join(layout::IMITATION.path).display()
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
