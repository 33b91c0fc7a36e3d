//! Exit codes: what kind of failure ended the command, for scripts and schedulers.
//!
//! | code | meaning |
//! | --- | --- |
//! | 0 | success |
//! | 1 | internal failure (file system, libtorch, a bug) |
//! | 2 | bad usage or configuration (an unknown flag, a bad config file or value) |
//! | 3 | bad input (a missing, corrupt or inconsistent input file or artifact) |
//! | 4 | the run directory is in use by another process (try again when it is done) |

use std::fmt;
use std::process::ExitCode;

use unbolt_run::{Classify, Failure};

/// A context on an error that says what kind of failure it is; the message is the
/// context's own ("running ingest in data/runs/default").
#[derive(Debug)]
pub struct Classified {
    /// The kind of failure.
    pub failure: Failure,
    /// What was being done.
    pub doing: String,
}

impl fmt::Display for Classified {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.doing)
    }
}

/// `error` with its failure class and what was being done.
pub fn classified<E>(error: E, doing: impl Into<String>) -> anyhow::Error
where
    E: Classify + std::error::Error + Send + Sync + 'static,
{
    let failure = error.failure();
    anyhow::Error::new(error).context(Classified {
        failure,
        doing: doing.into(),
    })
}

/// Marks an error as a `failure` of kind, saying what was being done.
pub fn failed_as(
    failure: Failure,
    error: anyhow::Error,
    doing: impl Into<String>,
) -> anyhow::Error {
    error.context(Classified {
        failure,
        doing: doing.into(),
    })
}

/// Marks an error as bad usage or configuration.
pub fn bad_config(error: anyhow::Error) -> anyhow::Error {
    failed_as(Failure::BadConfig, error, "reading the configuration")
}

/// The error and its causes on one line, joined by ": ", leaving out a cause whose text
/// the line already ends with (an error that writes its source into its own message).
pub fn render(error: &anyhow::Error) -> String {
    let mut line = String::new();
    for cause in error.chain() {
        let text = cause.to_string();
        // An error that ends its own message with its source's text.
        if line.ends_with(&text) {
            continue;
        }
        if !line.is_empty() {
            line.push_str(": ");
        }
        line.push_str(&text);
    }
    line
}

/// The exit code of a failed command: the class of its innermost classified context,
/// internal failure when none says.
pub fn code(error: &anyhow::Error) -> ExitCode {
    let failure = error
        .downcast_ref::<Classified>()
        .map_or(Failure::Internal, |c| c.failure);
    ExitCode::from(match failure {
        Failure::Internal => 1,
        Failure::BadConfig => 2,
        Failure::BadInput => 3,
        Failure::Busy => 4,
    })
}

#[cfg(test)]
mod render_tests {
    /// An error that writes its source into its own message, and also gives it as its
    /// source.
    #[derive(Debug)]
    struct Repeats {
        source: std::io::Error,
    }

    impl std::fmt::Display for Repeats {
        fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            write!(f, "x.mcap: not a readable MCAP file: {}", self.source)
        }
    }

    impl std::error::Error for Repeats {
        fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
            Some(&self.source)
        }
    }

    #[test]
    fn a_cause_already_in_the_message_is_not_repeated() {
        let repeats = Repeats {
            source: std::io::Error::other("ended in the middle of a record"),
        };
        let err = anyhow::Error::new(repeats).context("running ingest");
        assert_eq!(
            super::render(&err),
            "running ingest: x.mcap: not a readable MCAP file: ended in the middle of a record"
        );
        let plain = anyhow::anyhow!("disk full").context("writing y");
        assert_eq!(super::render(&plain), "writing y: disk full");
    }
}
