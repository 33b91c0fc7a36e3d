//! The unbolt command line, shared by its two binaries:
//!
//! - `unbolt` (`main.rs`), the front: it starts without libtorch, parses every command,
//!   runs the ones that never touch the network (simulate, ingest, inspect, relate,
//!   audit, cluster, operators, config, view episode | latents, --help, --version) and
//!   hands the others over to `unbolt-torch` by `exec`, with the same arguments;
//! - `unbolt-torch` (`bin/unbolt-torch/`), linked with libtorch: it runs every command,
//!   and holds the ones that run the network (train, embed, plan, execute, evaluate, demo,
//!   view training).
//!
//! This library is what both need and never links libtorch: `args` (the command line as
//! clap sees it), `config` (the configuration file), `flags` (config shortcuts and
//! `--set`), `stages` (the commands of the stages without the network), `view` (Rerun
//! recordings without the network), `exit` (exit codes), `logging`, `progress`.

pub mod args;
pub mod config;
pub mod exit;
pub mod flags;
pub mod logging;
pub mod progress;
pub mod report;
pub mod stages;
pub mod view;

use std::process::ExitCode;

use clap::{ArgMatches, CommandFactory, FromArgMatches};

use crate::args::{Cli, Command};
use crate::config::Config;

/// The name of the binary that runs the network commands, next to `unbolt`.
pub const TORCH_BIN: &str = "unbolt-torch";

/// The variable through which the front tells unbolt-torch which build it is, so that
/// an unbolt-torch left from other code is refused instead of run.
pub const FRONT_BUILD_ENV: &str = "UNBOLT_FRONT_BUILD";

/// Fails when this process was handed over by a front binary of another build (after a
/// `cargo run`, which rebuilds only `unbolt`); a direct call has nothing to compare.
pub fn check_front_build() -> anyhow::Result<()> {
    let Some(front) = std::env::var_os(FRONT_BUILD_ENV) else {
        return Ok(());
    };
    anyhow::ensure!(
        front == stages::BUILD,
        "{TORCH_BIN} is from other code than unbolt (build {} against {}): build both with `cargo build --release`",
        stages::BUILD,
        front.to_string_lossy()
    );
    Ok(())
}

/// A parsed command line.
pub struct Invocation {
    /// The flags and the subcommand.
    pub cli: Cli,
    /// clap's matches, for the flags that are config shortcuts.
    pub matches: ArgMatches,
}

/// Parses the process's arguments; usage errors exit with clap's code 2, --help and
/// --version print and exit with 0.
pub fn parse() -> Invocation {
    let matches = flags::command(Cli::command()).get_matches();
    let cli = match Cli::from_arg_matches(&matches) {
        Ok(cli) => cli,
        Err(e) => e.exit(),
    };
    Invocation { cli, matches }
}

impl Invocation {
    /// Starts logging at the level the flags ask for and resolves the configuration:
    /// the file of --config, then --set, then the subcommand's shortcut flags.
    pub fn configure(&self) -> anyhow::Result<Config> {
        let global = &self.cli.global;
        logging::init(global.quiet, global.verbose);
        Config::load(global.config.as_deref())
            .and_then(|mut config| {
                flags::apply(&mut config, &global.set, &self.matches)?;
                Ok(config)
            })
            .map_err(exit::bad_config)
    }
}

/// Readers take no lock, but finish an interrupted commit when nobody writes.
pub fn settle_for_readers(cli: &Cli) -> anyhow::Result<()> {
    if matches!(
        cli.command,
        Command::Plan(_) | Command::Execute(_) | Command::View(_)
    ) {
        let dir = &cli.global.run_dir;
        unbolt_run::RunDir::new(dir)
            .settle()
            .map_err(|e| exit::classified(e, format!("reading {}", dir.display())))?;
    }
    Ok(())
}

/// Runs a command that never touches the network; a network command is a bug here
/// (the front hands those over to unbolt-torch before).
pub fn run_light(cli: &Cli, config: &Config) -> anyhow::Result<()> {
    let global = &cli.global;
    match &cli.command {
        Command::Config => print!("{}", config.to_toml()?),
        Command::Simulate(args) => stages::simulate(global, config, args.shards.sharding())?,
        Command::Ingest(args) => {
            stages::ingest(global, config, &args.inputs, args.shards.sharding())?
        }
        Command::Inspect(args) => stages::inspect(global, config, args)?,
        Command::Relate => stages::relate(global, config)?,
        Command::Audit => stages::audit(global, true)?,
        Command::Cluster => stages::cluster(global, config)?,
        Command::Operators => stages::operators(global)?,
        Command::Report(args) => stages::report(global, &args.what)?,
        Command::View(args) => match &args.what {
            args::ViewWhat::Episode { id, out } => view::episode(global, id, view::sink_of(out))?,
            args::ViewWhat::Latents { out } => view::latents(global, view::sink_of(out))?,
            args::ViewWhat::Training { .. } => network_command(&cli.command)?,
        },
        Command::Demo
        | Command::Train(_)
        | Command::Embed
        | Command::Plan(_)
        | Command::Execute(_)
        | Command::Evaluate(_) => network_command(&cli.command)?,
    }
    Ok(())
}

fn network_command(command: &Command) -> anyhow::Result<()> {
    anyhow::bail!(
        "{} runs the network: it is {TORCH_BIN}'s to run (a bug: it should have been handed over)",
        command.name()
    )
}

/// The exit code of a command's result, after printing its error.
pub fn finish(result: anyhow::Result<()>) -> ExitCode {
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {}", exit::render(&err));
            exit::code(&err)
        }
    }
}
