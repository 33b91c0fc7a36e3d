//! End-to-end tests: each runs the built `unbolt` binary the way a user would.

mod cli;
