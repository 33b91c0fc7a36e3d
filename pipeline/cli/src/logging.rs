//! Log output through tracing, to stderr, at the level --quiet / -v ask for. RUST_LOG
//! overrides it. RustDDS (under `unbolt cell` and `unbolt agent`) logs every discovery
//! hiccup, and on Linux an error for each multicast group it cannot leave at exit: its
//! log is off unless -v (warnings) or -vv (everything at the chosen level).

use tracing_subscriber::EnvFilter;

/// Installs the global subscriber.
pub fn init(quiet: bool, verbose: u8) {
    let level = match (quiet, verbose) {
        (true, _) => "warn",
        (false, 0) => "info",
        (false, 1) => "debug",
        (false, _) => "trace",
    };
    let dds = match verbose {
        0 => "off",
        1 => "warn",
        _ => level,
    };
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| {
        EnvFilter::new(format!("{level},wgpu=warn,rustdds={dds},ros2_client={dds}"))
    });
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .without_time()
        .init();
}
