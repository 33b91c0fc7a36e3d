//! Each stage's command: turn flags into params over the config, run the stage, report.

use std::path::{Path, PathBuf};

use anyhow::Context;
use unbolt_run::{Classify, Done, Failure, RunDir, RunOptions, Sharding, Stage, layout};
use unbolt_sim::{Simulate, SimulateConfig};

use crate::args::GlobalArgs;
use crate::config::Config;
use crate::exit::classified;
use crate::progress;

/// The version recorded in manifests.
pub const UNBOLT_VERSION: &str = env!("CARGO_PKG_VERSION");
/// The identity of this build's code (a hash of the workspace's sources, from build.rs).
pub const BUILD: &str = env!("UNBOLT_BUILD");

/// How stages run under these global flags.
pub fn options(global: &GlobalArgs) -> RunOptions {
    RunOptions::new(UNBOLT_VERSION, BUILD).forced(global.force)
}

/// Runs one stage in the run directory of `global`; a failure carries its class (the
/// exit code) and says which stage failed where.
pub fn run<S: Stage>(global: &GlobalArgs, stage: &S) -> anyhow::Result<Done<S::Summary>>
where
    S::Error: Classify,
{
    let run = RunDir::new(&global.run_dir);
    unbolt_run::run(&run, stage, &options(global)).map_err(|e| {
        classified(
            e,
            format!(
                "running {} in {}",
                stage.manifest_name(),
                run.root().display()
            ),
        )
    })
}

/// Where `stage`'s output `rel` is after it ran: in the shard's own run directory for a
/// shard, else in the run directory (the runner's rule, `RunDir::for_sharding`).
pub fn written_to<S: Stage>(global: &GlobalArgs, stage: &S, rel: impl AsRef<Path>) -> PathBuf {
    RunDir::new(&global.run_dir)
        .for_sharding(&stage.manifest_name(), stage.sharding())
        .path(rel)
}

/// `unbolt simulate`.
pub fn simulate(
    global: &GlobalArgs,
    config: &Config,
    sharding: Option<Sharding>,
) -> anyhow::Result<()> {
    let bar = progress::bar(global.quiet, layout::stage::SIMULATE);
    let stage = Simulate::new(
        SimulateConfig {
            simulate: config.simulate.clone(),
            sim: config.sim.clone(),
            topics: config.topics.clone(),
        },
        &bar,
    )
    .sharded(sharding);
    let done = self::run(global, &stage)?;
    let summary = done.summary;
    let verb = done_verb(done.ran, "recorded", "record");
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
        written_to(global, &stage, layout::RAW.path).display(),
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

/// The `[ingest]` and `[topics]` config, with the labels table's path made absolute:
/// like the inputs, it is relative to the working directory.
fn ingest_config(config: &Config) -> anyhow::Result<unbolt_dataset::IngestConfig> {
    let mut ingest = config.ingest.clone();
    if !ingest.source.labels.is_empty() {
        ingest.source.labels = std::path::absolute(&ingest.source.labels)
            .with_context(|| format!("resolving {}", ingest.source.labels))?
            .display()
            .to_string();
    }
    Ok(unbolt_dataset::IngestConfig {
        ingest,
        topics: config.topics.clone(),
    })
}

/// `unbolt ingest`.
pub fn ingest(
    global: &GlobalArgs,
    config: &Config,
    inputs: &[std::path::PathBuf],
    sharding: Option<Sharding>,
) -> anyhow::Result<()> {
    let bar = progress::bar(global.quiet, layout::stage::INGEST);
    let params = ingest_config(config)?;
    // Paths on the command line are relative to the working directory, not to the run
    // directory the stage resolves its own inputs against.
    let inputs = inputs
        .iter()
        .map(|p| std::path::absolute(p).with_context(|| format!("resolving {}", p.display())))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let stage = unbolt_dataset::Ingest::new(params, inputs, &bar).sharded(sharding);
    let done = run(global, &stage)?;
    bar.finish_and_clear();
    let (summary, verb) = (
        &done.summary,
        done_verb(done.ran, "wrote", layout::stage::INGEST),
    );
    tracing::info!(
        "ingest: {verb} {} episodes, {} steps, {} images from {} file(s) ({:.1} MB) into {}",
        summary.episodes,
        summary.steps,
        summary.images,
        summary.files.len(),
        summary.bytes_read as f64 / 1e6,
        written_to(global, &stage, layout::DATASET.path).display()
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

/// `unbolt relate`.
pub fn relate(global: &GlobalArgs, config: &Config) -> anyhow::Result<()> {
    let stage = unbolt_dataset::Relate::new(unbolt_dataset::RelateConfig {
        relate: config.relate,
    });
    let done = run(global, &stage)?;
    let (s, verb) = (
        &done.summary,
        done_verb(done.ran, "wrote", layout::stage::RELATE),
    );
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

/// `unbolt audit`: prints the report (when `print`) and says where it was written.
pub fn audit(global: &GlobalArgs, print: bool) -> anyhow::Result<()> {
    run(global, &unbolt_dataset::Audit::new())?;
    let run_dir = RunDir::new(&global.run_dir);
    let (report, markdown) = unbolt_dataset::read_report(&run_dir)
        .map_err(|e| classified(e, "reading the audit report"))?;
    if print && !global.quiet {
        println!("{markdown}");
    }
    tracing::info!(
        "audit: {} episodes, {} images, {} classes; report in {}",
        report.episodes,
        report.images,
        report.images_per_class.len(),
        run_dir.path(layout::AUDIT.join("report.md")).display()
    );
    Ok(())
}

/// `unbolt cluster`: the sweep as a table, the k chosen and how.
pub fn cluster(global: &GlobalArgs, config: &Config) -> anyhow::Result<()> {
    let bar = progress::bar(global.quiet, layout::stage::CLUSTER);
    let done = run(
        global,
        &unbolt_symbols::ClusterStage::new(config.cluster.clone(), &bar),
    )?;
    bar.finish_and_clear();
    let (s, verb) = (
        &done.summary,
        done_verb(done.ran, "clustered", layout::stage::CLUSTER),
    );
    let mut table = String::from("   k   incorrect   rate   entropy (bits)   inertia");
    for r in &s.sweep {
        table.push_str(&format!(
            "\n  {:>2} {:>10} {:>6.1}% {:>12.3} {:>12.3}{}",
            r.k,
            r.incorrect,
            100.0 * r.incorrect_rate,
            r.transition_entropy,
            r.inertia,
            if r.k == s.k && s.chosen_by != "distinguishable-classes" {
                "   ← chosen"
            } else {
                ""
            }
        ));
    }
    if let Some(d) = &s.discovery {
        table.push_str(&format!(
            "\n  state discovery: {} states {} (closest pair told apart {:.1} % of the time on held-out demonstrations; {} merges), PSG temperature {:.2} ({})",
            d.states.len(),
            d.states
                .iter()
                .map(|g| g.join("+"))
                .collect::<Vec<_>>()
                .join(" | "),
            100.0 * d.min_separation,
            d.merges.len(),
            d.temperature,
            d.heldout.map_or(
                "too few demonstrations to measure it held out".into(),
                |h| format!("held-out NLL {:.3} → {:.3} nats", h.nll[0], h.nll[1])
            ),
        ));
    }
    let empty = s.cluster_sizes.iter().filter(|&&n| n == 0).count();
    if empty > 0 {
        tracing::warn!(
            "cluster: {empty} of the {} clusters are empty ({} latents): the latents do not separate into that many states; train longer, record more demonstrations, or choose a smaller k (cluster.k)",
            s.k,
            s.latents
        );
    }
    let none = || "none under the threshold".to_owned();
    tracing::info!(
        "cluster: {verb} {} latents of {} demonstrations; k = {} ({}; incorrect-sequence rule: {}, entropy rule: {}, distinguishable classes: {}); cluster sizes {:?}, mean top PSG {:.3}; sweep plot {}\n{table}",
        s.latents,
        s.demonstrations,
        s.k,
        s.chosen_by,
        s.k_by_incorrect.map_or_else(none, |k| k.to_string()),
        s.k_by_entropy.map_or_else(none, |k| k.to_string()),
        s.k_by_discovery
            .map_or_else(|| "could not run".to_owned(), |k| k.to_string()),
        s.cluster_sizes,
        s.mean_max_psg,
        global
            .run_dir
            .join(layout::CLUSTERS.join("sweep.png"))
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
pub fn operators(global: &GlobalArgs) -> anyhow::Result<()> {
    let done = run(global, &unbolt_symbols::OperatorsStage::new())?;
    let (s, verb) = (
        &done.summary,
        done_verb(done.ran, "wrote", "learn operators"),
    );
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
        global.run_dir.join(layout::OPERATORS_FILE.path).display()
    );
    Ok(())
}

/// How a stage's report line starts: what it did, or that it was up to date.
pub fn done_verb(ran: bool, did: &str, again: &str) -> String {
    if ran {
        did.to_owned()
    } else {
        format!("up to date (use --force to {again} again):")
    }
}

/// `unbolt inspect`: a report per bag, as text or JSON, with the verdict of ingest run
/// on the bags without writing (reads only the bags and the labels table). Exit 0 when
/// ingest would read them; when it would not, the report is still printed, and the
/// command fails with ingest's own error and exit code.
pub fn inspect(
    global: &GlobalArgs,
    config: &Config,
    args: &crate::args::InspectArgs,
) -> anyhow::Result<()> {
    let bags = unbolt_dataset::bags(&args.bags).map_err(|e| classified(e, "finding the bags"))?;
    let params = ingest_config(config)?;
    unbolt_run::Params::check(&params)
        .map_err(|e| crate::exit::failed_as(Failure::BadConfig, e.into(), "inspect"))?;
    let bar = progress::bar(global.quiet, "inspect");
    let inspection = unbolt_dataset::inspect_bags(&bags, &params, &bar);
    if args.json {
        println!("{}", serde_json::to_string_pretty(&inspection)?);
    } else {
        print!("{}", inspection.render());
    }
    inspection
        .result
        .map(|_| ())
        .map_err(|e| classified(e, "inspect: ingest would fail on these bags"))
}

/// `unbolt report`: a record of the run's evaluations, or the results tables. Anything
/// unreadable, and a `--check` that finds a file out of date, is bad input (exit 3).
pub fn report(global: &GlobalArgs, what: &crate::args::ReportWhat) -> anyhow::Result<()> {
    use crate::args::ReportWhat;
    use crate::report::{ResultRecord, outputs};
    let bad_input =
        |e: anyhow::Error, doing: String| crate::exit::failed_as(Failure::BadInput, e, doing);
    match what {
        ReportWhat::Record { label, out } => {
            check_output_file(out, "--out")?;
            let run = RunDir::new(&global.run_dir);
            let record = ResultRecord::of_run(&run, label).map_err(|e| {
                bad_input(
                    e,
                    format!("recording the evaluations of {}", run.root().display()),
                )
            })?;
            let json = serde_json::to_vec_pretty(&record).context("rendering the record")?;
            unbolt_run::write_atomic(out, &json)
                .with_context(|| format!("writing {}", out.display()))?;
            tracing::info!(
                "report: wrote {} ({label}, {}, evaluation seed {} ({}), {} experiments)",
                out.display(),
                unbolt_schemas::Vocabulary::name(record.planner),
                record.evaluate_seed,
                unbolt_schemas::Vocabulary::name(record.seed_role),
                record.experiments.len()
            );
        }
        ReportWhat::Tables {
            sources,
            out,
            readme,
            check,
        } => {
            let records = sources
                .iter()
                .map(|s| ResultRecord::load(s))
                .collect::<anyhow::Result<Vec<_>>>()
                .map_err(|e| bad_input(e, "reading the records".into()))?;
            let command = tables_command(sources, out.as_deref(), readme.as_deref());
            if out.is_none() && readme.is_none() {
                print!(
                    "{}",
                    crate::report::results_page(
                        &records,
                        &command,
                        &crate::report::design_link(None),
                    )?
                );
                return Ok(());
            }
            let files = outputs(&records, &command, out.as_deref(), readme.as_deref())
                .map_err(|e| bad_input(e, "making the tables".into()))?;
            for (path, text) in files {
                if *check {
                    let now = std::fs::read(&path).unwrap_or_default();
                    if now != text {
                        return Err(bad_input(
                            anyhow::anyhow!(
                                "{} is not what `{command}` makes from the records: run it without --check",
                                path.display()
                            ),
                            format!("checking {}", path.display()),
                        ));
                    }
                    tracing::info!("report: {} is up to date", path.display());
                } else {
                    unbolt_run::write_atomic(&path, &text)
                        .with_context(|| format!("writing {}", path.display()))?;
                    tracing::info!("report: wrote {}", path.display());
                }
            }
        }
    }
    Ok(())
}

/// The command line that makes these tables, as the results page names it.
fn tables_command(sources: &[PathBuf], out: Option<&Path>, readme: Option<&Path>) -> String {
    let mut parts = vec!["unbolt report tables".to_owned()];
    match every_record_of_one_folder(sources) {
        Some(folder) => parts.push(folder.join("*.json").display().to_string()),
        None => parts.extend(sources.iter().map(|s| s.display().to_string())),
    }
    if let Some(o) = out {
        parts.push(format!("--out {}", o.display()));
    }
    if let Some(r) = readme {
        parts.push(format!("--readme {}", r.display()));
    }
    parts.join(" ")
}

/// The folder whose `*.json` files `sources` are, all of them in name order; None when
/// they are anything else.
fn every_record_of_one_folder(sources: &[PathBuf]) -> Option<PathBuf> {
    let folder = sources.first()?.parent()?;
    if folder.as_os_str().is_empty() {
        return None;
    }
    let mut listed: Vec<PathBuf> = std::fs::read_dir(folder)
        .ok()?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    listed.sort();
    (listed == sources).then(|| folder.to_path_buf())
}

/// Refuses an output file the user named (`--json FILE`, `-o FILE`) whose directory does
/// not exist, before any work: a typo in a path must not create directories, nor cost
/// a run's work first. Bad usage (exit 2).
pub fn check_output_file(path: &Path, flag: &str) -> anyhow::Result<()> {
    let parent = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    if parent.is_dir() {
        return Ok(());
    }
    Err(crate::exit::failed_as(
        Failure::BadConfig,
        anyhow::anyhow!(
            "{flag} {}: the directory {} does not exist",
            path.display(),
            parent.display()
        ),
        format!("checking {flag}"),
    ))
}

/// `unbolt export lerobot OUT`: the run's dataset as a LeRobot dataset.
pub fn export_lerobot(global: &GlobalArgs, out: &Path) -> anyhow::Result<()> {
    let run = RunDir::new(&global.run_dir);
    let dataset = run.path(unbolt_dataset::DATASET_DIR);
    if !dataset.join("episodes.parquet").exists() {
        return Err(crate::exit::failed_as(
            Failure::BadInput,
            anyhow::anyhow!(
                "{} has no dataset: run `unbolt ingest` first",
                run.root().display()
            ),
            "exporting a LeRobot dataset",
        ));
    }
    let summary = unbolt_dataset::export_lerobot(&dataset, out).map_err(|e| {
        classified(
            e,
            format!("exporting {} as a LeRobot dataset", dataset.display()),
        )
    })?;
    eprintln!(
        "wrote {}: {} episodes, {} frames ({} without a next primitive){}",
        out.display(),
        summary.episodes,
        summary.frames,
        summary.frames_without_action,
        if summary.ground_truth {
            ", with the ground truth"
        } else {
            ""
        }
    );
    Ok(())
}
