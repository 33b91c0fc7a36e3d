//! The unbolt command line: one subcommand per pipeline stage, and demo.

mod acting;
mod args;
mod config;
mod exit;
mod flags;
mod logging;
mod pipeline;
mod progress;
mod stages;
mod view;

use std::process::ExitCode;

use clap::{CommandFactory, FromArgMatches};

use unbolt_agent::Experiment;

use crate::args::{Cli, Command, ExperimentArg};
use crate::config::Config;

fn main() -> ExitCode {
    // Usage errors exit with clap's code 2, --help and --version with 0.
    let matches = flags::command(Cli::command()).get_matches();
    let cli = match Cli::from_arg_matches(&matches) {
        Ok(cli) => cli,
        Err(e) => e.exit(),
    };
    logging::init(cli.global.quiet, cli.global.verbose);
    let config = Config::load(cli.global.config.as_deref())
        .and_then(|mut config| {
            flags::apply(&mut config, &cli.global.set, &matches)?;
            Ok(config)
        })
        .map_err(exit::bad_config);
    match config.and_then(|config| run(cli, config)) {
        Ok(code) => code,
        Err(err) => {
            eprintln!("error: {err:#}");
            exit::code(&err)
        }
    }
}

fn run(cli: Cli, mut config: Config) -> anyhow::Result<ExitCode> {
    let global = &cli.global;
    let run_dir = unbolt_run::RunDir::new(&global.run_dir);
    if matches!(
        cli.command,
        Command::Plan(_) | Command::Execute(_) | Command::View(_)
    ) {
        // Readers take no lock, but finish an interrupted commit when nobody writes.
        run_dir
            .settle()
            .map_err(|e| exit::classified(e, format!("reading {}", global.run_dir.display())))?;
    }
    match cli.command {
        Command::Config => print!("{}", config.to_toml()?),
        Command::Demo => {
            // One writer for the whole chain: no other process slips in between stages.
            let _lock = run_dir.lock("demo").map_err(|e| {
                exit::classified(e, format!("locking {}", global.run_dir.display()))
            })?;
            pipeline::run_steps(pipeline::DEMO, global, &config)?;
            let names: Vec<&str> = pipeline::DEMO.iter().map(|s| s.name()).collect();
            tracing::info!("demo: ran {}", names.join(", "));
        }
        Command::Simulate => stages::simulate(global, &config)?,
        Command::Ingest(args) => stages::ingest(global, &config, &args.inputs)?,
        Command::Inspect(args) => stages::inspect(&config, &args)?,
        Command::Relate => stages::relate(global, &config)?,
        Command::Audit => stages::audit(global, true)?,
        Command::Train(args) => stages::train(global, &config, args.resume)?,
        Command::Embed => stages::embed(global, &config)?,
        Command::Cluster => stages::cluster(global, &config)?,
        Command::Operators => stages::operators(global)?,
        Command::Plan(args) => acting::plan(global, &config, &args)?,
        Command::Execute(args) => acting::execute(global, &config, &args)?,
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
            if args.experiment == ExperimentArg::Ablation {
                acting::ablation(global, &config)?;
            } else {
                let trace = args.trace.as_deref().map(|dir| (dir, args.trace_episodes));
                acting::evaluate(global, &config, experiment, trace)?;
                if let Some(other) = &args.compare {
                    acting::compare(global, experiment, other)?;
                }
            }
        }
        Command::View(args) => match &args.what {
            args::ViewWhat::Episode { id, out } => view::episode(global, id, view::sink_of(out))?,
            args::ViewWhat::Latents { out } => view::latents(global, view::sink_of(out))?,
            args::ViewWhat::Training { out } => {
                view::training(global, &config, view::sink_of(out))?
            }
        },
    }
    Ok(ExitCode::SUCCESS)
}
