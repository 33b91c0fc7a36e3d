//! The stage protocol: what a stage declares (name, version, checked parameters, inputs
//! as other stages' outputs, outputs, a typed summary, its own error type) and the one
//! generic runner every stage goes through.

use std::borrow::Cow;
use std::path::PathBuf;

use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::layout::Artifact;
use crate::shard::{SHARDED_INPUTS_KEY, SHARDING_KEY, Shard, Sharding, shard_command};
use crate::{Manifest, RunDir, RunError, StageContext};

/// What kind of failure an error is, for the command line's exit code.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Failure {
    /// An input file or artifact is missing, corrupt or inconsistent (exit 3).
    BadInput,
    /// A parameter, the config file or the command line makes no sense (exit 2).
    BadConfig,
    /// Another process is writing to the run directory (exit 4): try again later.
    Busy,
    /// Anything else: the file system, a bug (exit 1).
    Internal,
}

/// Errors that know which [`Failure`] they are. Every stage's error type implements it.
pub trait Classify {
    /// The kind of failure.
    fn failure(&self) -> Failure;
}

impl Classify for RunError {
    fn failure(&self) -> Failure {
        match self {
            Self::MissingInput { .. }
            | Self::Manifest { .. }
            | Self::ShardMismatch { .. }
            | Self::BadJournal { .. }
            | Self::NotRecoverable { .. } => Failure::BadInput,
            Self::Busy { .. } => Failure::Busy,
            Self::Io { .. } | Self::ReadOnly { .. } | Self::OutputNotWritten { .. } => {
                Failure::Internal
            }
        }
    }
}

/// The one rule for a table that cannot be read, which every stage's error delegates
/// to: a table that is missing or cannot be decoded is bad input; failing to read the
/// bytes of one that is there is the file system's (internal).
impl Classify for unbolt_schemas::TableIoError {
    fn failure(&self) -> Failure {
        match self {
            Self::Io { source, .. } if source.kind() != std::io::ErrorKind::NotFound => {
                Failure::Internal
            }
            Self::Io { .. } | Self::Parquet { .. } | Self::Arrow { .. } | Self::Table { .. } => {
                Failure::BadInput
            }
        }
    }
}

impl Classify for std::io::Error {
    fn failure(&self) -> Failure {
        Failure::Internal
    }
}

/// Parameters that can be validated before anything runs (linfa's params → check).
pub trait Params: Serialize {
    /// Fails naming the first key whose value makes no sense.
    fn check(&self) -> Result<(), ParamError>;
}

/// A parameter value that makes no sense, named by its config key.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{key}: {reason}")]
pub struct ParamError {
    /// The config key, e.g. `simulate.episodes`.
    pub key: String,
    /// What is wrong with its value.
    pub reason: String,
}

impl ParamError {
    /// The error for `key`.
    pub fn new(key: impl Into<String>, reason: impl Into<String>) -> Self {
        Self {
            key: key.into(),
            reason: reason.into(),
        }
    }
}

impl From<unbolt_schemas::OutOfRange> for ParamError {
    fn from(e: unbolt_schemas::OutOfRange) -> Self {
        Self::new(e.key, e.reason)
    }
}

/// Fails with a [`ParamError`] for `key` unless `ok`.
pub fn ensure(ok: bool, key: &str, reason: impl FnOnce() -> String) -> Result<(), ParamError> {
    if ok {
        Ok(())
    } else {
        Err(ParamError::new(key, reason()))
    }
}

/// One input of a stage.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Input {
    /// An output of another stage (a path in the run directory).
    Artifact(Artifact),
    /// A user's file or directory from outside the pipeline.
    External(PathBuf),
    /// An output of one shard of a stage (a path in the run directory), for its gather.
    Shard {
        /// Relative to the run directory.
        path: PathBuf,
        /// The command that makes it, e.g. `simulate --shard 2/4`.
        made_by: String,
    },
}

impl From<Artifact> for Input {
    fn from(a: Artifact) -> Self {
        Self::Artifact(a)
    }
}

impl Input {
    /// An input from outside the pipeline (a user's file or directory).
    pub fn external(path: impl Into<PathBuf>) -> Self {
        Self::External(path.into())
    }

    /// The path, relative to the run directory (or absolute for an external input).
    pub fn path(&self) -> PathBuf {
        match self {
            Self::Artifact(a) => PathBuf::from(a.path),
            Self::External(p) | Self::Shard { path: p, .. } => p.clone(),
        }
    }

    /// The stage that makes it, named in the error when it is missing.
    pub fn made_by(&self) -> Option<&str> {
        match self {
            Self::Artifact(a) => Some(a.made_by),
            Self::Shard { made_by, .. } => Some(made_by),
            Self::External(_) => None,
        }
    }
}

/// A pipeline stage. The runner checks its parameters, its inputs and whether it is up
/// to date, gives [`Stage::run`] a staging area, and commits the outputs and the manifest
/// only when it succeeded.
pub trait Stage {
    /// What decides the outputs: checked before the run, recorded in the manifest and
    /// compared by the up-to-date check.
    type Params: Params;
    /// What the stage reports of its own work; kept in the manifest, so a skipped stage
    /// reports the same.
    type Summary: Serialize + DeserializeOwned;
    /// The stage's own failure.
    type Error: std::error::Error + Classify + Send + Sync + 'static;

    /// The stage's name (its subcommand).
    const NAME: &'static str;
    /// Bumped when the stage's logic or output format changes for the same inputs.
    const VERSION: u32;

    /// The name of its manifest: the stage's name unless one stage has several
    /// instances (evaluate's experiments).
    fn manifest_name(&self) -> Cow<'static, str> {
        Cow::Borrowed(Self::NAME)
    }

    /// The command that runs it, as a user types it after `unbolt` (named in errors):
    /// the stage's name unless it has several instances.
    fn command(&self) -> Cow<'static, str> {
        Cow::Borrowed(Self::NAME)
    }

    /// Whether this run is one shard of the stage's work or the gather of its shards
    /// (the `shard` module); `None`, the default, runs it whole. A stage that can be
    /// sharded splits its work by its shard and puts the shards' outputs together
    /// from [`StageContext::shards`].
    fn sharding(&self) -> Option<Sharding> {
        None
    }

    /// The parameters.
    fn params(&self) -> &Self::Params;

    /// What it reads.
    fn inputs(&self) -> Vec<Input>;

    /// What it writes: artifacts of the run directory (files or directories) that this
    /// stage makes (`made_by` is [`Stage::NAME`]; the runner refuses any other).
    fn outputs(&self) -> Vec<Artifact>;

    /// Does the work, writing every output through `ctx.output(…)`.
    fn run(&self, ctx: &mut StageContext) -> Result<Self::Summary, Self::Error>;
}

/// The paths of a stage's outputs. An output another stage makes is a bug in the
/// declaration (two stages would commit the same path), so it stops the program.
fn declared_outputs<S: Stage>(stage: &S) -> Vec<PathBuf> {
    stage
        .outputs()
        .into_iter()
        .map(|artifact| {
            assert_eq!(
                artifact.made_by,
                S::NAME,
                "stage `{}` declares {} as its output, which `{}` makes",
                S::NAME,
                artifact.path,
                artifact.made_by
            );
            artifact.rel().to_path_buf()
        })
        .collect()
}

/// How the runner treats up-to-date stages, and which build runs them.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunOptions {
    /// Run even when up to date.
    pub force: bool,
    /// The version of unbolt running the stage, recorded in the manifest.
    pub unbolt_version: String,
    /// An identity of the code (a hash of the build's sources): a stage made by other
    /// code is never up to date.
    pub build: String,
}

impl RunOptions {
    /// Options for `build` of `unbolt_version`, not forced.
    pub fn new(unbolt_version: impl Into<String>, build: impl Into<String>) -> Self {
        Self {
            force: false,
            unbolt_version: unbolt_version.into(),
            build: build.into(),
        }
    }

    /// The same, forced (or not).
    pub fn forced(mut self, force: bool) -> Self {
        self.force = force;
        self
    }
}

/// A stage that ran or was up to date, with its summary either way.
#[derive(Debug, Clone)]
pub struct Done<T> {
    /// Whether it ran (false: it was up to date and skipped).
    pub ran: bool,
    /// Its manifest (the new one, or the earlier one when skipped).
    pub manifest: Manifest,
    /// Its summary.
    pub summary: T,
}

/// Why a stage did not finish, typed so that callers (and tests) can match on it.
#[derive(Debug, thiserror::Error)]
pub enum StageError<E: std::error::Error + 'static> {
    /// A parameter makes no sense; nothing ran.
    #[error("stage `{stage}`: invalid parameter")]
    Params {
        /// The stage.
        stage: String,
        /// Which key and why.
        #[source]
        source: ParamError,
    },
    /// The run directory: a missing input, a file-system failure, a bad manifest.
    #[error(transparent)]
    Run(#[from] RunError),
    /// The stage's own work failed; nothing it wrote was kept.
    #[error("stage `{stage}` failed")]
    Failed {
        /// The stage.
        stage: String,
        /// Why.
        #[source]
        source: E,
    },
    /// The stage's summary could not be written to or read from its manifest.
    #[error("stage `{stage}`: its summary does not match the manifest format")]
    Summary {
        /// The stage.
        stage: String,
        /// Why.
        #[source]
        source: serde_json::Error,
    },
}

impl<E: std::error::Error + Classify + 'static> Classify for StageError<E> {
    fn failure(&self) -> Failure {
        match self {
            Self::Params { .. } => Failure::BadConfig,
            Self::Run(e) => e.failure(),
            Self::Failed { source, .. } => source.failure(),
            Self::Summary { .. } => Failure::BadInput,
        }
    }
}

/// Runs `stage` in `run`: checks its parameters and inputs, skips it when up to date
/// (same stage version, build, parameters, input hashes and output hashes), else runs it
/// in a staging area and commits its outputs and manifest.
pub fn run<S: Stage>(
    run: &RunDir,
    stage: &S,
    options: &RunOptions,
) -> Result<Done<S::Summary>, StageError<S::Error>> {
    let name = stage.manifest_name().into_owned();
    stage
        .params()
        .check()
        .map_err(|source| StageError::Params {
            stage: name.clone(),
            source,
        })?;
    let summary_error = |source| StageError::Summary {
        stage: name.clone(),
        source,
    };
    let mut config = serde_json::to_value(stage.params()).map_err(summary_error)?;
    let sharding = stage.sharding();
    let outputs = declared_outputs(stage);
    let mut inputs = stage.inputs();
    if let (Some(sharding), Some(map)) = (sharding, config.as_object_mut()) {
        map.insert(
            SHARDING_KEY.into(),
            serde_json::to_value(sharding).map_err(summary_error)?,
        );
        let declared: Vec<String> = inputs
            .iter()
            .map(|i| i.path().to_string_lossy().into_owned())
            .collect();
        map.insert(SHARDED_INPUTS_KEY.into(), declared.into());
    }
    let command = stage.command().into_owned();
    let gather = match sharding {
        Some(Sharding::Gather { shards }) => {
            for shard in Shard::all(shards) {
                inputs.extend(outputs.iter().map(|output| Input::Shard {
                    path: shard.rel_dir(&name).join(output),
                    made_by: shard_command(&command, shard),
                }));
            }
            Some((shards, command))
        }
        _ => None,
    };
    let dir = run.for_sharding(&name, sharding);
    let plan = crate::stage::Plan {
        name: name.clone(),
        version: S::VERSION,
        inputs,
        outputs,
        config,
        options: options.clone(),
        gather,
    };
    let mut summary = None;
    let (ran, manifest) = crate::stage::execute(&dir, &plan, |ctx| {
        let s = stage.run(ctx).map_err(|source| StageError::Failed {
            stage: name.clone(),
            source,
        })?;
        let value = serde_json::to_value(&s).map_err(|source| StageError::Summary {
            stage: name.clone(),
            source,
        })?;
        summary = Some(s);
        Ok(value)
    })?;
    let summary = match summary {
        Some(s) => s,
        None => serde_json::from_value(manifest.summary.clone()).map_err(|source| {
            StageError::Summary {
                stage: name.clone(),
                source,
            }
        })?,
    };
    Ok(Done {
        ran,
        manifest,
        summary,
    })
}
