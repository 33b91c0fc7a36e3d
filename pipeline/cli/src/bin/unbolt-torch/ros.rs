//! `unbolt cell` and `unbolt agent`: the two ROS 2 nodes (unbolt-ros), with the
//! configuration checked first, Ctrl-C (and SIGTERM) stopping them cleanly, and the
//! agent's summary printed and written.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::Context as _;
use unbolt::args::{AgentArgs, CellArgs};
use unbolt::config::Config;
use unbolt::registry::Context;
use unbolt_agent::{EpisodeTrace, Policy};
use unbolt_run::{Check, RunDir};
use unbolt_viewer::Sink;

/// What Ctrl-C or SIGTERM sets.
fn on_stop(what: &'static str, act: impl Fn() + Send + 'static) -> anyhow::Result<()> {
    ctrlc::set_handler(move || {
        eprintln!("stopping {what}");
        act();
    })
    .context("installing the Ctrl-C handler")
}

fn checked_ros(config: &Config) -> anyhow::Result<unbolt_run::Checked<unbolt_params::RosParams>> {
    config
        .ros
        .clone()
        .checked()
        .map_err(|e| unbolt::exit::bad_config(e.into()))
}

/// `unbolt cell`.
pub fn cell(cx: &Context<'_>, _args: &CellArgs) -> anyhow::Result<()> {
    let config = cx.config;
    let bad_config = |e: anyhow::Error| unbolt::exit::bad_config(e);
    let sim = config
        .sim
        .clone()
        .checked()
        .map_err(|e| bad_config(e.into()))?;
    let fault =
        unbolt_ros::InjectedFault::from_env().map_err(|e| bad_config(anyhow::anyhow!(e)))?;
    let options = unbolt_ros::CellOptions {
        sim,
        seed: config.evaluate.seed,
        ros: checked_ros(config)?,
        topics: config.topics.clone(),
        fault,
    };
    let (stop, stopped) = smol::channel::bounded(1);
    on_stop("the cell", move || {
        let _ = stop.try_send(());
    })?;
    eprintln!(
        "cell: {} episodes under seed {} on ROS domain {} ({}); Ctrl-C to stop",
        options.sim.scenario.kind.name(),
        options.seed,
        options.ros.domain_id,
        network_words(&options.ros),
    );
    let summary = unbolt_ros::serve_cell(&options, stopped)
        .map_err(|e| unbolt::exit::classified(e, "running the cell"))?;
    eprintln!(
        "cell: {} episodes started, {} goals, {} refused",
        summary.episodes, summary.goals, summary.refused
    );
    Ok(())
}

fn network_words(ros: &unbolt_params::RosParams) -> String {
    match ros.network {
        unbolt_params::RosNetwork::Loopback => "loopback only".into(),
        unbolt_params::RosNetwork::Interfaces => format!(
            "interfaces {}",
            ros.interfaces
                .iter()
                .map(ToString::to_string)
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

/// `unbolt agent`.
pub fn agent(cx: &Context<'_>, args: &AgentArgs) -> anyhow::Result<()> {
    let config = cx.config;
    let bad_config = |e: anyhow::Error| unbolt::exit::bad_config(e);
    let exec = config.execute.checked().map_err(|e| bad_config(e.into()))?;
    let planner = config.plan.checked().map_err(|e| bad_config(e.into()))?;
    for (path, flag) in [(&args.bag, "--bag"), (&args.json, "--json")] {
        if let Some(path) = path {
            unbolt::stages::check_output_file(path, flag)?;
        }
    }
    let run = RunDir::new(&cx.global.run_dir);
    let grounder = crate::acting::load_grounder(&run, config)?;
    let options = unbolt_ros::AgentOptions {
        ros: checked_ros(config)?,
        topics: config.topics.clone(),
        episodes: args.first..args.first + args.episodes,
        policy: if args.baseline {
            Policy::Baseline
        } else {
            Policy::Ours
        },
        exec,
        planner,
        bag: args.bag.clone(),
    };
    let stop = Arc::new(AtomicBool::new(false));
    let flag = Arc::clone(&stop);
    on_stop("the agent", move || flag.store(true, Ordering::Relaxed))?;
    if args.dry_run {
        return dry_run(&options, &grounder, args, &stop);
    }
    let sink = unbolt::view::sink(&args.sink, 9876, 9090);
    let space = sink
        .as_ref()
        .and_then(|_| crate::traces::latent_space(&run, &grounder));
    let several = args.episodes > 1;
    let mut on_episode = |trace: &EpisodeTrace| -> Result<(), unbolt_ros::RosError> {
        if let Some(sink) = &sink {
            let sink = per_episode(sink, &trace.episode_id, several);
            crate::traces::trace(trace, Some(&grounder), space.as_ref(), &sink).map_err(|e| {
                unbolt_ros::RosError::from(unbolt_agent::AgentError::Trace {
                    episode: trace.episode_id.clone(),
                    problem: format!("{e:#}"),
                })
            })?;
        }
        Ok(())
    };
    let summary = unbolt_ros::run_agent(&options, &grounder, &stop, &mut on_episode)
        .map_err(|e| unbolt::exit::classified(e, "running the agent"))?;
    print_summary(&summary);
    if let Some(path) = &args.json {
        let json = serde_json::to_vec_pretty(&summary)?;
        unbolt_run::write_atomic(path, &json)
            .with_context(|| format!("writing the summary to {}", path.display()))?;
    }
    if summary.interrupted {
        // Everything is written; the shell's convention for a run ended by Ctrl-C.
        std::process::exit(INTERRUPTED_EXIT_CODE);
    }
    Ok(())
}

/// The exit code of an agent stopped by Ctrl-C or SIGTERM (128 + SIGINT).
const INTERRUPTED_EXIT_CODE: i32 = 130;

/// `unbolt agent --dry-run`.
fn dry_run(
    options: &unbolt_ros::AgentOptions,
    grounder: &unbolt_agent::Grounder,
    args: &AgentArgs,
    stop: &AtomicBool,
) -> anyhow::Result<()> {
    let summary = unbolt_ros::run_dry(options, grounder, args.images, stop)
        .map_err(|e| unbolt::exit::classified(e, "the agent's dry run"))?;
    for d in &summary.decisions {
        println!(
            "image {}: {} → {}",
            d.stamp_ns,
            d.state,
            d.next_primitive.as_deref().unwrap_or("nothing to run")
        );
    }
    if let Some(path) = &args.json {
        let json = serde_json::to_vec_pretty(&summary)?;
        unbolt_run::write_atomic(path, &json)
            .with_context(|| format!("writing the summary to {}", path.display()))?;
    }
    Ok(())
}

/// The sink of one episode's recording: with several episodes, `--save FILE.rrd` becomes
/// one file per episode beside it (`FILE-<episode>.rrd`).
fn per_episode(sink: &Sink, episode_id: &str, several: bool) -> Sink {
    match sink {
        Sink::Save(path) if several => Sink::Save(with_episode(path, episode_id)),
        other => other.clone(),
    }
}

fn with_episode(path: &Path, episode_id: &str) -> PathBuf {
    let stem = path
        .file_stem()
        .map_or_else(String::new, |s| s.to_string_lossy().into_owned());
    path.with_file_name(format!("{stem}-{episode_id}.rrd"))
}

fn print_summary(s: &unbolt_ros::AgentSummary) {
    for o in &s.outcomes {
        let fault = o
            .fault
            .as_ref()
            .map(|f| format!("  ended by {f}: {}", o.reason.as_deref().unwrap_or("")))
            .unwrap_or_default();
        println!(
            "{}  {:<8} {}{fault}",
            o.episode_id,
            o.sequence,
            if o.success { "success" } else { "failure" }
        );
    }
    let mut table = unbolt_schemas::MarkdownTable::new([
        "condition",
        "episodes",
        "first %",
        "rectified %",
        "overall %",
    ]);
    for c in &s.conditions {
        let [first, rectified, overall] = c.wilson_95;
        table.row([
            c.condition.clone(),
            c.episodes.to_string(),
            unbolt_schemas::with_interval(c.first, first),
            unbolt_schemas::with_interval(c.rectified, rectified),
            unbolt_schemas::with_interval(c.overall, overall),
        ]);
    }
    println!("\n{table}");
    println!(
        "{} episodes, {} successes, {} ended by a fault{}",
        s.episodes,
        s.successes,
        s.faults,
        if s.interrupted { " (interrupted)" } else { "" }
    );
    println!(
        "image received → goal sent: p50 {:.2} ms, p99 {:.2} ms over {} steps; goal sent → observation received: p50 {:.2} ms, p99 {:.2} ms",
        s.decide.p50_ms, s.decide.p99_ms, s.decide.steps, s.round_trip.p50_ms, s.round_trip.p99_ms
    );
    if let Some(bag) = &s.bag {
        println!("bag: {}", bag.display());
    }
}
