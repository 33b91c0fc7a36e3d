//! End-to-end tests: each runs the built `unbolt` binary the way a user would.

#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

mod binaries;
mod cli;
mod dataset;
mod faults;
mod learning_without_truth;
mod operators;
mod own_logs;
mod read_only;
mod regressions;
mod report;
mod shards;
mod simulate;
mod support;
mod train;
