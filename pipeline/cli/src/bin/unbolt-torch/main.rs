//! `unbolt-torch`: the command line linked with libtorch. It runs every command; the
//! front binary `unbolt` hands it those that run the network (see the library's lib.rs).

mod acting;
mod network;
mod pipeline;
mod traces;

use std::process::ExitCode;

use unbolt::args::{Cli, Command, ExperimentArg, ViewWhat};
use unbolt::config::Config;
use unbolt::{exit, view};
use unbolt_agent::Experiment;

fn main() -> ExitCode {
    let invocation = unbolt::parse();
    let result = unbolt::check_front_build()
        .and_then(|()| invocation.configure())
        .and_then(|config| run(&invocation.cli, config));
    unbolt::finish(result)
}

fn run(cli: &Cli, mut config: Config) -> anyhow::Result<()> {
    let global = &cli.global;
    unbolt::settle_for_readers(cli)?;
    match &cli.command {
        Command::Demo => {
            // One writer for the whole chain: no other process slips in between stages.
            let run_dir = unbolt_run::RunDir::new(&global.run_dir);
            let _lock = run_dir.lock("demo").map_err(|e| {
                exit::classified(e, format!("locking {}", global.run_dir.display()))
            })?;
            pipeline::run_steps(pipeline::DEMO, global, &config)?;
            let names: Vec<&str> = pipeline::DEMO.iter().map(|s| s.name()).collect();
            tracing::info!("demo: ran {}", names.join(", "));
        }
        Command::Train(args) => network::train(global, &config, args.resume)?,
        Command::Embed => network::embed(global, &config)?,
        Command::Plan(args) => acting::plan(global, &config, args)?,
        Command::Execute(args) => acting::execute(global, &config, args)?,
        Command::Evaluate(args) => {
            let experiment = match args.experiment {
                ExperimentArg::Static | ExperimentArg::Ablation => Experiment::Static,
                ExperimentArg::KSweep => Experiment::KSweep,
                ExperimentArg::Dynamic => Experiment::Dynamic,
            };
            if let Some(n) = args.episodes {
                config
                    .set(acting::episodes_key(experiment), &n.to_string())
                    .map_err(exit::bad_config)?;
            }
            let sharding = args.shards.sharding();
            if sharding.is_some()
                && (args.experiment == ExperimentArg::Ablation || args.compare.is_some())
            {
                return Err(exit::bad_config(anyhow::anyhow!(
                    "--shard and --gather split static, k-sweep and dynamic; the ablation and --compare run whole"
                )));
            }
            if args.shards.gather.is_some() && args.trace.is_some() {
                return Err(exit::bad_config(anyhow::anyhow!(
                    "--gather runs no episode, so it has no trace to save: give --trace to the shards (each saves its own first episodes) or to a whole run"
                )));
            }
            if args.experiment == ExperimentArg::Ablation {
                acting::ablation(global, &config)?;
            } else {
                let trace = args.trace.as_deref().map(|dir| (dir, args.trace_episodes));
                acting::evaluate(global, &config, experiment, trace, sharding)?;
                if let Some(other) = &args.compare {
                    acting::compare(global, experiment, other)?;
                }
            }
        }
        Command::View(args) => match &args.what {
            ViewWhat::Training { out } => traces::training(global, &config, view::sink_of(out))?,
            _ => unbolt::run_light(cli, &config)?,
        },
        // The commands without the network: the library's, as the front runs them.
        _ => unbolt::run_light(cli, &config)?,
    }
    Ok(())
}
