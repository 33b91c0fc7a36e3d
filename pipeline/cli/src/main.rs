//! The unbolt command line: one subcommand per pipeline stage, and demo.

mod acting;
mod args;
mod config;
mod exit;
mod flags;
mod logging;
mod progress;
mod stages;
mod view;

use std::process::ExitCode;

use clap::{CommandFactory, FromArgMatches};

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
    match cli.command {
        Command::Config => {
            print!("{}", config.to_toml()?);
            Ok(ExitCode::SUCCESS)
        }
        Command::Demo => {
            stages::simulate(&cli.global, &config)?;
            stages::ingest(&cli.global, &config, &[])?;
            stages::relate(&cli.global, &config)?;
            stages::audit(&cli.global, false)?;
            stages::train(&cli.global, &config, false)?;
            stages::embed(&cli.global, &config)?;
            stages::cluster(&cli.global, &config)?;
            stages::operators(&cli.global, &config)?;
            acting::evaluate_traced(
                &cli.global,
                &mut config,
                unbolt_agent::Experiment::Static,
                None,
                None,
            )?;
            tracing::info!(
                "demo: ran simulate, ingest, relate, audit, train, embed, cluster, operators and evaluate static"
            );
            Ok(ExitCode::SUCCESS)
        }
        Command::Simulate => {
            stages::simulate(&cli.global, &config)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Ingest(args) => {
            stages::ingest(&cli.global, &config, &args.inputs)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Relate => {
            stages::relate(&cli.global, &config)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Audit => {
            stages::audit(&cli.global, true)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Train(args) => {
            stages::train(&cli.global, &config, args.resume)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Embed => {
            stages::embed(&cli.global, &config)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Cluster => {
            stages::cluster(&cli.global, &config)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Operators => {
            stages::operators(&cli.global, &config)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Plan(args) => {
            acting::plan(&cli.global, &config, &args)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Execute(args) => {
            acting::execute(&cli.global, &config, &args)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Evaluate(args) => {
            let experiment = match args.experiment {
                ExperimentArg::Static => unbolt_agent::Experiment::Static,
                ExperimentArg::KSweep => unbolt_agent::Experiment::KSweep,
                ExperimentArg::Dynamic => unbolt_agent::Experiment::Dynamic,
                ExperimentArg::Ablation => {
                    acting::ablation(&cli.global, &config, args.episodes)?;
                    return Ok(ExitCode::SUCCESS);
                }
            };
            let trace = args.trace.as_deref().map(|dir| (dir, args.trace_episodes));
            acting::evaluate_traced(&cli.global, &mut config, experiment, args.episodes, trace)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::View(args) => {
            match &args.what {
                args::ViewWhat::Episode { id, out } => {
                    view::episode(&cli.global, id, view::sink_of(out))?
                }
                args::ViewWhat::Latents { out } => view::latents(&cli.global, view::sink_of(out))?,
                args::ViewWhat::Training { out } => {
                    view::training(&cli.global, &config, view::sink_of(out))?
                }
            }
            Ok(ExitCode::SUCCESS)
        }
    }
}
