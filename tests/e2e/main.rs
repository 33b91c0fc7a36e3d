//! End-to-end tests: each runs the built `unbolt` binary the way a user would.

// An end-to-end test reads as one scenario on one run directory, step after step;
// split into functions it would only hide the order the steps depend on.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::too_many_lines,
    missing_docs
)]

mod binaries;
mod cli;
mod dataset;
mod faults;
mod imitation;
mod learning_curve;
mod learning_without_truth;
mod lerobot;
mod operators;
mod own_logs;
mod read_only;
mod regressions;
mod report;
mod ros;
mod shards;
mod simulate;
mod support;
mod train;
