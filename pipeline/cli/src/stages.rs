//! Each stage's command: turn flags into params over the config, run the stage, report.

use anyhow::Context;
use unbolt_run::{Outcome, RunDir};
use unbolt_sim::{ImageEncoding, run_simulate};

use crate::args::{
    ClusterArgs, DeviceArg, EmbedArgs, EncodingArg, GlobalArgs, IngestArgs, PresetArg, RelateArgs,
    RuleArg, SimulateArgs, TrainArgs,
};
use crate::config::Config;
use crate::progress;

/// The version recorded in manifests.
pub const UNBOLT_VERSION: &str = env!("CARGO_PKG_VERSION");

/// Applies `unbolt simulate`'s flags to the config.
pub fn apply_simulate_args(config: &mut Config, args: &SimulateArgs) {
    if let Some(n) = args.episodes {
        config.simulate.episodes = n;
    }
    if let Some(seed) = args.seed {
        config.simulate.seed = seed;
    }
    if let Some(kind) = args.scenario {
        config.sim.scenario.kind = kind;
    }
    if let Some(ty) = args.static_type {
        config.sim.scenario.static_type = Some(ty);
    }
    if let Some(sigma) = args.sigma_mm {
        config.sim.scenario.sigma_mm = sigma;
    }
    if let Some(px) = args.resolution_px {
        config.sim.camera.resolution_px = px;
    }
    if let Some(encoding) = args.encoding {
        config.sim.camera.encoding = match encoding {
            EncodingArg::Rgb8 => ImageEncoding::Rgb8,
            EncodingArg::Png => ImageEncoding::Png,
        };
    }
}

/// `unbolt simulate`.
pub fn simulate(global: &GlobalArgs, config: &Config) -> anyhow::Result<()> {
    let run = RunDir::new(&global.run_dir);
    let bar = progress::bar(global.quiet, "simulate");
    let (outcome, summary) = run_simulate(
        &run,
        &config.sim,
        &config.simulate,
        &config.topics,
        global.force,
        UNBOLT_VERSION,
        &bar,
    )
    .with_context(|| {
        format!(
            "simulating into {}",
            run.path(unbolt_sim::RAW_DIR).display()
        )
    })?;
    let verb = verb(&outcome, "recorded", "record");
    let types: Vec<String> = summary
        .sequence_types
        .iter()
        .map(|(t, n)| format!("{t} {n}"))
        .collect();
    tracing::info!(
        "simulate: {verb} {} episodes ({} images) in {} file(s) under {}; types: {}",
        summary.episodes_written,
        summary.images,
        summary.files.len(),
        run.path(unbolt_sim::RAW_DIR).display(),
        types.join(", ")
    );
    if summary.episodes_dropped_repeated > 0 {
        tracing::warn!(
            "simulate: dropped {} episodes that retried a primitive (sim.recorder.keep_repeated = false)",
            summary.episodes_dropped_repeated
        );
    }
    if summary.episodes_incomplete > 0 {
        tracing::warn!(
            "simulate: {} episodes ran out of actions before the bolt came out; they are recorded with their final symbol",
            summary.episodes_incomplete
        );
    }
    Ok(())
}

/// Applies `unbolt ingest`'s flags to the config.
pub fn apply_ingest_args(config: &mut Config, args: &IngestArgs) {
    if args.skip_bad_episodes {
        config.ingest.skip_bad_episodes = true;
    }
    if let Some(px) = args.crop_px {
        config.ingest.image.crop_px = Some(px);
    }
    if let Some(px) = args.resize_px {
        config.ingest.image.resize_px = Some(px);
    }
}

/// `unbolt ingest`.
pub fn ingest(
    global: &GlobalArgs,
    config: &Config,
    inputs: &[std::path::PathBuf],
) -> anyhow::Result<()> {
    let run = RunDir::new(&global.run_dir);
    let bar = progress::bar(global.quiet, "ingest");
    let (outcome, summary) = unbolt_dataset::run_ingest(
        &run,
        inputs,
        &config.ingest,
        &config.topics,
        global.force,
        UNBOLT_VERSION,
        &bar,
    )
    .with_context(|| {
        format!(
            "ingesting into {}",
            run.path(unbolt_dataset::DATASET_DIR).display()
        )
    })?;
    let verb = verb(&outcome, "wrote", "ingest");
    tracing::info!(
        "ingest: {verb} {} episodes, {} steps, {} images from {} file(s) ({:.1} MB) into {}",
        summary.episodes,
        summary.steps,
        summary.images,
        summary.files.len(),
        summary.bytes_read as f64 / 1e6,
        run.path(unbolt_dataset::DATASET_DIR).display()
    );
    for skip in &summary.skipped {
        tracing::warn!(
            "ingest: skipped episode {} of {}: {}",
            skip.episode,
            skip.file,
            skip.reason
        );
    }
    for (topic, n) in &summary.ignored_topics {
        tracing::warn!("ingest: ignored {n} messages on {topic}, a topic ingest does not read");
    }
    Ok(())
}

/// Applies `unbolt relate`'s flags to the config.
pub fn apply_relate_args(config: &mut Config, args: &RelateArgs) {
    if let Some(cap) = args.pairs_cap {
        config.relate.pairs_cap = cap;
    }
}

/// `unbolt relate`.
pub fn relate(global: &GlobalArgs, config: &Config) -> anyhow::Result<()> {
    let run = RunDir::new(&global.run_dir);
    let (outcome, s) =
        unbolt_dataset::run_relate(&run, &config.relate, global.force, UNBOLT_VERSION)
            .with_context(|| {
                format!(
                    "relating into {}",
                    run.path(unbolt_dataset::RELATIONS_DIR).display()
                )
            })?;
    let verb = verb(&outcome, "wrote", "relate");
    let counts: Vec<String> = s
        .pairs_total
        .iter()
        .map(|(r, n)| format!("{r} {n}"))
        .collect();
    tracing::info!(
        "relate: {verb} {} images in {} classes and {} groups; image pairs: {}; pairs table: {} ({})",
        s.images,
        s.classes,
        s.groups,
        counts.join(", "),
        s.pairs_written.values().sum::<u64>(),
        if s.pairs_sampled {
            "a stratified sample"
        } else {
            "every pair"
        }
    );
    Ok(())
}

/// `unbolt audit`: prints the report and says where it was written.
pub fn audit(global: &GlobalArgs, print: bool) -> anyhow::Result<()> {
    let run = RunDir::new(&global.run_dir);
    let (_, report, markdown) = unbolt_dataset::run_audit(&run, global.force, UNBOLT_VERSION)
        .with_context(|| format!("auditing the dataset in {}", run.root().display()))?;
    if print && !global.quiet {
        println!("{markdown}");
    }
    tracing::info!(
        "audit: {} episodes, {} images, {} classes; report in {}",
        report.episodes,
        report.images,
        report.images_per_class.len(),
        run.path(unbolt_dataset::AUDIT_DIR)
            .join("report.md")
            .display()
    );
    Ok(())
}

/// Applies `unbolt train`'s flags to the config.
pub fn apply_train_args(config: &mut Config, args: &TrainArgs) {
    if let Some(n) = args.epochs {
        config.train.epochs = n;
    }
    if let Some(d) = args.device {
        config.train.device = device_choice(d);
    }
    if let Some(p) = args.preset {
        // An explicit preset replaces any [train.arch] values of the config file.
        config.train.arch = None;
        config.train.preset = match p {
            PresetArg::Small => unbolt_learn::Preset::Small,
            PresetArg::Paper => unbolt_learn::Preset::Paper,
        };
    }
    if let Some(a) = args.alpha {
        config.train.loss.alpha = a;
    }
}

/// `unbolt train`.
pub fn train(global: &GlobalArgs, config: &Config, resume: bool) -> anyhow::Result<()> {
    let run = RunDir::new(&global.run_dir);
    let bar = progress::bar(global.quiet, "train");
    let (outcome, s) = unbolt_learn::run_train(
        &run,
        &config.train,
        resume,
        global.force,
        UNBOLT_VERSION,
        &bar,
    )
    .with_context(|| {
        format!(
            "training into {}",
            run.path(unbolt_learn::MODEL_DIR).display()
        )
    })?;
    let verb = verb(&outcome, "trained", "train");
    tracing::info!(
        "train: {verb} {} epochs on {} ({} training, {} validation images, {:.0} images/s); mean L1 of μ inclusive {:.2} → {:.2}, exclusive {:.2} → {:.2}, independent {:.2} → {:.2}",
        s.epochs,
        s.device,
        s.train_images,
        s.val_images,
        s.images_per_sec,
        s.l1_before[0],
        s.l1_after[0],
        s.l1_before[1],
        s.l1_after[1],
        s.l1_before[2],
        s.l1_after[2]
    );
    Ok(())
}

fn device_choice(d: DeviceArg) -> unbolt_learn::DeviceChoice {
    match d {
        DeviceArg::Auto => unbolt_learn::DeviceChoice::Auto,
        DeviceArg::Cpu => unbolt_learn::DeviceChoice::Cpu,
        DeviceArg::Cuda => unbolt_learn::DeviceChoice::Cuda,
    }
}

/// Applies `unbolt embed`'s flags to the config.
pub fn apply_embed_args(config: &mut Config, args: &EmbedArgs) {
    if let Some(d) = args.device {
        config.embed.device = device_choice(d);
    }
}

/// `unbolt embed`.
pub fn embed(global: &GlobalArgs, config: &Config) -> anyhow::Result<()> {
    let run = RunDir::new(&global.run_dir);
    let bar = progress::bar(global.quiet, "embed");
    let (outcome, s) =
        unbolt_learn::run_embed(&run, &config.embed, global.force, UNBOLT_VERSION, &bar)
            .with_context(|| {
                format!(
                    "embedding into {}",
                    run.path(unbolt_learn::LATENTS_FILE).display()
                )
            })?;
    let verb = verb(&outcome, "wrote", "embed");
    tracing::info!(
        "embed: {verb} {} latents of {} dimensions on {} into {} (model {})",
        s.images,
        s.latent_dim,
        s.device,
        run.path(unbolt_learn::LATENTS_FILE).display(),
        &s.model_hash.get(..12).unwrap_or("")
    );
    Ok(())
}

/// Applies `unbolt cluster`'s flags to the config.
pub fn apply_cluster_args(config: &mut Config, args: &ClusterArgs) {
    if let Some(k) = args.k {
        config.cluster.k = Some(k);
    }
    if let Some(rule) = args.rule {
        config.cluster.rule = match rule {
            RuleArg::IncorrectSequences => unbolt_symbols::KRule::IncorrectSequences,
            RuleArg::TransitionEntropy => unbolt_symbols::KRule::TransitionEntropy,
        };
    }
    if let Some(k) = args.k_min {
        config.cluster.k_min = k;
    }
    if let Some(k) = args.k_max {
        config.cluster.k_max = k;
    }
    if let Some(t) = args.threshold {
        config.cluster.incorrect_threshold = t;
    }
}

/// `unbolt cluster`: the sweep as a table, the k chosen and how.
pub fn cluster(global: &GlobalArgs, config: &Config) -> anyhow::Result<()> {
    let run = RunDir::new(&global.run_dir);
    let bar = progress::bar(global.quiet, "cluster");
    let (outcome, s) =
        unbolt_symbols::run_cluster(&run, &config.cluster, global.force, UNBOLT_VERSION, &bar)
            .with_context(|| {
                format!(
                    "clustering into {}",
                    run.path(unbolt_symbols::CLUSTERS_DIR).display()
                )
            })?;
    let verb = verb(&outcome, "clustered", "cluster");
    let mut table = String::from("   k   incorrect   rate   entropy (bits)   inertia");
    for r in &s.sweep {
        table.push_str(&format!(
            "\n  {:>2} {:>10} {:>6.1}% {:>12.3} {:>12.3}{}",
            r.k,
            r.incorrect,
            100.0 * r.incorrect_rate,
            r.transition_entropy,
            r.inertia,
            if r.k == s.k { "   ← chosen" } else { "" }
        ));
    }
    tracing::info!(
        "cluster: {verb} {} latents of {} demonstrations; k = {} ({}; incorrect-sequence rule: {}, entropy rule: {}); GMM cluster sizes {:?}, mean top PSG {:.3}; sweep plot {}\n{table}",
        s.latents,
        s.demonstrations,
        s.k,
        s.chosen_by,
        s.k_by_incorrect
            .map_or("none under the threshold".into(), |k| k.to_string()),
        s.k_by_entropy
            .map_or("none under the threshold".into(), |k| k.to_string()),
        s.cluster_sizes,
        s.mean_max_psg,
        run.path(unbolt_symbols::CLUSTERS_DIR)
            .join("sweep.png")
            .display()
    );
    if s.chosen_by == "lowest-incorrect-rate" {
        tracing::warn!(
            "cluster: no k in {}..={} has an incorrect-sequence rate under {:.0} %; took the k with the lowest rate. The latent space does not separate the demonstrations' states well: train longer or tune [train.loss]",
            config.cluster.k_min,
            config.cluster.k_max,
            100.0 * config.cluster.incorrect_threshold
        );
    }
    Ok(())
}

/// `unbolt operators`.
pub fn operators(global: &GlobalArgs, config: &Config) -> anyhow::Result<()> {
    let run = RunDir::new(&global.run_dir);
    let encoder = std::path::Path::new(unbolt_learn::MODEL_DIR).join(unbolt_learn::WEIGHTS_FILE);
    let recorded = serde_json::json!({
        "train": config.train,
        "embed": config.embed,
        "cluster": config.cluster,
    });
    let (outcome, s) =
        unbolt_symbols::run_operators(&run, &encoder, &recorded, global.force, UNBOLT_VERSION)
            .with_context(|| {
                format!(
                    "learning operators into {}",
                    run.path(unbolt_symbols::OPERATORS_DIR).display()
                )
            })?;
    let verb = verb(&outcome, "wrote", "learn operators");
    let transitions: Vec<String> = s
        .transitions
        .iter()
        .map(|(a, n)| format!("{a} {n}"))
        .collect();
    tracing::info!(
        "operators: {verb} {} states ({} clusters + s0, s1, s2, ⊥) over {} groups from {} demonstrations; group transitions: {}; {} and P^a heatmaps beside it",
        s.states,
        s.k,
        s.groups,
        s.demonstrations,
        transitions.join(", "),
        run.path(unbolt_symbols::OPERATORS_DIR)
            .join(unbolt_symbols::OPERATORS_FILE)
            .display()
    );
    Ok(())
}

/// How a stage's report line starts: what it did, or that it was up to date.
fn verb(outcome: &Outcome, ran: &str, again: &str) -> String {
    match outcome {
        Outcome::Ran(_) => ran.to_owned(),
        Outcome::Skipped(_) => format!("up to date (use --force to {again} again):"),
    }
}
