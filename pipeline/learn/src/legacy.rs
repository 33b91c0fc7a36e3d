//! The old entry points' shape (`(Outcome, Summary)` or a [`RunError`]) over the stage
//! protocol, for the command line until it runs the stages itself.

use indicatif::ProgressBar;
use unbolt_run::{Outcome, RunDir, RunError, RunOptions, Stage, StageError};

/// Runs `stage` with `options`, then clears its bar.
pub(crate) fn run<S: Stage>(
    run: &RunDir,
    stage: &S,
    options: &RunOptions,
    progress: &ProgressBar,
) -> Result<(Outcome, S::Summary), RunError> {
    let done = unbolt_run::run(run, stage, options).map_err(|e| match e {
        StageError::Run(e) => e,
        StageError::Params { stage, source } => RunError::Stage {
            stage,
            source: Box::new(source),
        },
        StageError::Failed { stage, source } => RunError::Stage {
            stage,
            source: Box::new(source),
        },
        e @ StageError::Summary { .. } => RunError::Stage {
            stage: S::NAME.into(),
            source: Box::new(e),
        },
    })?;
    progress.finish_and_clear();
    let outcome = if done.ran {
        Outcome::Ran(done.manifest)
    } else {
        Outcome::Skipped(done.manifest)
    };
    Ok((outcome, done.summary))
}
