//! `unbolt`, the front binary: starts without libtorch, runs the commands that never
//! touch the network and hands the others over to `unbolt-torch` (see lib.rs).

use std::os::unix::process::CommandExt;
use std::process::ExitCode;

use anyhow::Context;

fn main() -> ExitCode {
    let invocation = unbolt::parse();
    let cli = &invocation.cli;
    if cli.command.runs_network() {
        return unbolt::finish(hand_over(cli.command.name()));
    }
    let result = invocation
        .configure()
        .and_then(|config| unbolt::run(cli, &config, &unbolt::registry::NoNetwork));
    unbolt::finish(result)
}

/// Replaces this process with `unbolt-torch` from the same directory, with the same
/// arguments (and the same process id, which the run directory's lock records); returns
/// only when that fails.
fn hand_over(command: &str) -> anyhow::Result<()> {
    let exe = std::env::current_exe().context("locating the unbolt binary")?;
    let torch = exe.with_file_name(unbolt::TORCH_BIN);
    anyhow::ensure!(
        torch.is_file(),
        "`unbolt {command}` runs the network, in {}, which is missing: build it with \
         `cargo build --release` (it is built beside unbolt)",
        torch.display()
    );
    let mut args = std::env::args_os();
    let arg0 = args.next().unwrap_or_else(|| "unbolt".into());
    let error = std::process::Command::new(&torch)
        .arg0(arg0)
        .args(args)
        .env(unbolt::FRONT_BUILD_ENV, unbolt::stages::BUILD)
        .exec();
    Err(error).with_context(|| format!("starting {}", torch.display()))
}
