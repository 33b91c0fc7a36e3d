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
//! clap sees it), `registry` (every subcommand declared once, and the seam to the
//! network), `config` (the configuration file), `flags` (config shortcuts and
//! `--set`), `stages` (the commands of the stages without the network), `view` (Rerun
//! recordings without the network), `exit` (exit codes), `logging`, `progress`.

pub mod args;
pub mod config;
pub mod exit;
pub mod flags;
pub mod logging;
pub mod progress;
pub mod reference;
pub mod registry;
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
fn settle_for_readers(cli: &Cli) -> anyhow::Result<()> {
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

/// Runs the command of `cli` with `network` for what needs libtorch: the front binary
/// passes [`registry::NoNetwork`] (and hands network commands over before), unbolt-torch
/// its own.
pub fn run(cli: &Cli, config: &Config, network: &dyn registry::Network) -> anyhow::Result<()> {
    settle_for_readers(cli)?;
    let cx = registry::Context {
        global: &cli.global,
        config,
        network,
        chained: false,
    };
    cli.command.run(&cx)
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
