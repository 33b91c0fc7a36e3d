//! Running one stage in a run directory: input checks, the up-to-date check, staging of
//! outputs, and the manifest.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Instant, SystemTime, UNIX_EPOCH};

use crate::commit::{CommitError, CommitPaths, Faults, Journal, commit, remove_if_exists};
use crate::protocol::{Input, RunOptions, StageError};
use crate::shard::{SHARDING_KEY, Shard, Sharding, shard_command};
use crate::{Manifest, RunError, RunLock, hash_path};

/// How many times a shard tries the parent's shared lock, 20 ms apart, while another
/// shard settles the parent.
const SHARED_LOCK_TRIES: u32 = 50;

/// A run directory: the root under which every stage reads and writes.
#[derive(Debug, Clone)]
pub struct RunDir {
    root: PathBuf,
    /// For a shard's run directory: the run directory it reads its inputs from.
    parent: Option<PathBuf>,
}

impl RunDir {
    /// The run directory at `root` (made on first write).
    pub fn new(root: impl Into<PathBuf>) -> Self {
        Self {
            root: root.into(),
            parent: None,
        }
    }

    /// The run directory of `shard` of the stage whose manifest is `stage`
    /// (`<root>/shards/<stage>/<I>-of-<N>/`), which reads its inputs from this one.
    pub fn shard(&self, stage: &str, shard: Shard) -> Self {
        Self {
            root: self.root.join(shard.rel_dir(stage)),
            parent: Some(self.root.clone()),
        }
    }

    /// Where a run of the stage whose manifest is `stage` writes with `sharding`: the
    /// shard's run directory for a part, this one otherwise (a whole run, a gather).
    pub fn for_sharding(&self, stage: &str, sharding: Option<Sharding>) -> Self {
        match sharding {
            Some(Sharding::Part(shard)) => self.shard(stage, shard),
            _ => self.clone(),
        }
    }

    /// The root directory.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// Where inputs are read from: the parent run directory for a shard's, else the root.
    pub fn inputs_root(&self) -> &Path {
        self.parent.as_deref().unwrap_or(&self.root)
    }

    /// A path inside the run directory.
    pub fn path(&self, rel: impl AsRef<Path>) -> PathBuf {
        self.root.join(rel)
    }

    /// Where a stage's manifest lives.
    pub fn manifest_path(&self, stage: &str) -> PathBuf {
        self.root.join("manifests").join(format!("{stage}.json"))
    }

    /// A stage's manifest, if the stage has run here.
    pub fn manifest(&self, stage: &str) -> Result<Option<Manifest>, RunError> {
        Manifest::load(&self.manifest_path(stage))
    }

    pub(crate) fn staging_root(&self) -> PathBuf {
        self.root.join(".staging")
    }

    /// Takes the run directory's lock for `what` (a stage), then finishes or rolls back
    /// whatever an interrupted run left (see the `commit` module), saying so once. Fails
    /// at once with [`RunError::Busy`] when another process holds the lock.
    pub fn lock(&self, what: &str) -> Result<RunLock, RunError> {
        self.lock_forcing(what, false)
    }

    /// [`RunDir::lock`], and with `force` an invalid commit journal is given up (removed
    /// with its staging area) instead of stopping the command.
    fn lock_forcing(&self, what: &str, force: bool) -> Result<RunLock, RunError> {
        let lock = crate::lock::acquire(&self.root, what)?;
        self.report_recovery(force)?;
        Ok(lock)
    }

    /// For a shard's run directory: a shared lock on the parent it reads from, so that
    /// shards run side by side but never while a stage writes the parent. `None` for
    /// a run directory of its own.
    fn lock_parent(&self, what: &str) -> Result<Option<RunLock>, RunError> {
        match &self.parent {
            Some(parent) => {
                let parent_dir = Self::new(parent);
                // Finish or roll back what a crashed writer left in the parent first,
                // unless other shards already read it (they did so before starting).
                // Only then is the exclusive lock tried, so shards starting together do
                // not meet each other's settling but after a crash.
                if parent_dir.staging_root().exists() {
                    parent_dir.settle()?;
                }
                // Another shard's settling holds the lock alone for a moment: try again
                // for up to a second before calling the directory busy.
                let mut tries = 0;
                loop {
                    match crate::lock::acquire_shared(parent, what) {
                        Err(RunError::Busy { .. }) if tries < SHARED_LOCK_TRIES => {
                            tries += 1;
                            std::thread::sleep(std::time::Duration::from_millis(20));
                        }
                        other => return other.map(Some),
                    }
                }
            }
            None => Ok(None),
        }
    }

    /// For commands that only read: when no other process writes here, finishes or rolls
    /// back an interrupted run's commit first, so the reader sees complete outputs. Does
    /// nothing when the directory does not exist, has nothing to recover (it is then not
    /// written to at all, so a finished run on read-only media can be read), or another
    /// process holds the lock; fails with [`RunError::NotRecoverable`] when it has
    /// something to recover and cannot be written.
    pub fn settle(&self) -> Result<(), RunError> {
        if !self.root.is_dir() {
            return Ok(());
        }
        // A reader of a finished run needs no write access: the lock is taken only when
        // there is something to recover.
        let Some(what) = crate::commit::pending(self)? else {
            return Ok(());
        };
        match crate::lock::try_acquire(&self.root, "settle") {
            Ok(Some(_lock)) => self.report_recovery(false),
            Ok(None) => Ok(()),
            Err(RunError::Io { source, .. }) if unwritable(&source) => {
                Err(RunError::NotRecoverable {
                    root: self.root.clone(),
                    what,
                    source,
                })
            }
            Err(e) => Err(e),
        }
    }

    fn report_recovery(&self, give_up_invalid: bool) -> Result<(), RunError> {
        for line in crate::commit::recover(self, give_up_invalid)? {
            tracing::warn!("run directory {}: {line}", self.root.display());
        }
        Ok(())
    }
}

/// Whether `e` says the file system will not let this process write there.
fn unwritable(e: &std::io::Error) -> bool {
    e.kind() == std::io::ErrorKind::PermissionDenied
        || e.kind() == std::io::ErrorKind::ReadOnlyFilesystem
}

/// Everything the runner needs to know about one run of a stage.
pub(crate) struct Plan {
    pub(crate) name: String,
    pub(crate) version: u32,
    pub(crate) inputs: Vec<Input>,
    pub(crate) outputs: Vec<PathBuf>,
    pub(crate) config: serde_json::Value,
    pub(crate) options: RunOptions,
    /// For a gather: how many shards, and the command that makes one (named in errors).
    pub(crate) gather: Option<(u32, String)>,
}

/// One shard a gather puts together: where its outputs are, and its manifest.
#[derive(Debug, Clone)]
pub struct ShardRun {
    /// Which shard.
    pub shard: Shard,
    /// Its run directory (its outputs are at the same relative paths as the gather's).
    pub root: PathBuf,
    /// Its manifest (its summary is the shard's part of the work).
    pub manifest: Manifest,
}

impl ShardRun {
    /// The shard's summary, as the stage's summary type.
    pub fn summary<T: serde::de::DeserializeOwned>(&self) -> Result<T, serde_json::Error> {
        serde_json::from_value(self.manifest.summary.clone())
    }

    /// Puts the shard's file `rel` at `to` (in the gather's staging area): a hard link
    /// (both lie in the run directory), or a copy where the file system has none.
    pub fn link(&self, rel: impl AsRef<Path>, to: &Path) -> std::io::Result<()> {
        let from = self.root.join(rel);
        std::fs::hard_link(&from, to).or_else(|_| std::fs::copy(&from, to).map(|_| ()))
    }
}

/// What the stage's body sees: where to write each output, and where its inputs are.
pub struct StageContext {
    run_root: PathBuf,
    staging: PathBuf,
    input_hashes: BTreeMap<String, String>,
    shards: Vec<ShardRun>,
}

impl StageContext {
    /// A context whose run directory and staging area are both `root`.
    #[cfg(test)]
    pub(crate) fn for_tests(root: &Path) -> Self {
        Self {
            run_root: root.to_path_buf(),
            staging: root.to_path_buf(),
            input_hashes: BTreeMap::new(),
            shards: Vec::new(),
        }
    }

    /// Where to write the output `rel` (a declared output, or a file inside one). The
    /// path lies in a staging area; its parent directory exists.
    pub fn output(&self, rel: impl AsRef<Path>) -> Result<PathBuf, RunError> {
        let path = self.staging.join(rel);
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent)
                .map_err(|e| RunError::io("creating directory", parent, e))?;
        }
        Ok(path)
    }

    /// The content hash of each declared input (its path as declared → hash), as the
    /// manifest records them: what a stage keeps to say what it was made from.
    pub fn input_hashes(&self) -> &BTreeMap<String, String> {
        &self.input_hashes
    }

    /// The path of an input: relative inputs are resolved against the run directory.
    pub fn input(&self, path: impl AsRef<Path>) -> PathBuf {
        self.run_root.join(path)
    }

    /// For a gather: the shards it puts together, in shard order, each checked to have
    /// been made by this build with this config from these inputs. Empty otherwise.
    pub fn shards(&self) -> &[ShardRun] {
        &self.shards
    }
}

/// The protocol itself: checks the inputs, skips when up to date, gives `body` a staging
/// area, and moves the outputs into place and writes the manifest only when `body`
/// succeeded and wrote every declared output. On failure nothing new is left behind.
/// Returns whether it ran, and the manifest.
pub(crate) fn execute<E: std::error::Error + 'static>(
    run: &RunDir,
    plan: &Plan,
    body: impl FnOnce(&mut StageContext) -> Result<serde_json::Value, StageError<E>>,
) -> Result<(bool, Manifest), StageError<E>> {
    let _parent_lock = run.lock_parent(&format!("{} (a shard)", plan.name))?;
    let _lock = match run.lock_forcing(&plan.name, plan.options.force) {
        Ok(lock) => lock,
        Err(RunError::Io { source, .. }) if unwritable(&source) => {
            return skip_read_only(run, plan, source);
        }
        Err(e) => return Err(e.into()),
    };
    let inputs = hash_inputs(run, plan)?;
    let shards = match &plan.gather {
        Some((count, command)) => check_shards(run, plan, *count, command, &inputs)?,
        None => Vec::new(),
    };
    if let Some(previous) = skippable(run, plan, &inputs)? {
        tracing::info!(stage = %plan.name, "up to date, skipped (use --force to run it again)");
        return Ok((false, previous));
    }

    let started = Instant::now();
    let started_unix_secs = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let paths = CommitPaths::of(run.staging_root().join(format!(
        "{}-{}",
        plan.name,
        std::process::id()
    )));
    remove_if_exists(&paths.staging)?;
    std::fs::create_dir_all(&paths.staging)
        .map_err(|e| RunError::io("creating directory", &paths.staging, e))?;
    let mut ctx = StageContext {
        run_root: run.inputs_root().to_path_buf(),
        staging: paths.staging.clone(),
        input_hashes: inputs.clone(),
        shards,
    };

    let staged = body(&mut ctx).and_then(|summary| {
        let outputs = hash_staged(plan, &paths.staging)?;
        Ok(Manifest {
            stage: plan.name.clone(),
            stage_version: plan.version,
            unbolt_version: plan.options.unbolt_version.clone(),
            build: plan.options.build.clone(),
            config: plan.config.clone(),
            inputs,
            outputs,
            started_unix_secs,
            duration_secs: started.elapsed().as_secs_f64(),
            summary,
        })
    });
    let manifest = match staged {
        Ok(manifest) => manifest,
        Err(e) => {
            remove_if_exists(&paths.staging)?;
            let _ = std::fs::remove_dir(run.staging_root());
            return Err(e);
        }
    };
    let journal = Journal {
        stage: plan.name.clone(),
        pid: std::process::id(),
        outputs: plan.outputs.clone(),
        manifest,
    };
    match commit(run, &paths, &journal, &mut Faults::from_env()) {
        Ok(()) => {}
        Err(CommitError::Run(e)) => return Err(e.into()),
        Err(CommitError::Injected) => unreachable!("faults from the environment abort"),
    }
    Ok((true, journal.manifest))
}

/// A run directory that cannot be written (read-only media, another user's files): a
/// stage that is up to date there is skipped as anywhere else, since skipping writes
/// nothing; one that would have to run, or a directory with an unfinished commit, is
/// refused saying so.
fn skip_read_only<E: std::error::Error + 'static>(
    run: &RunDir,
    plan: &Plan,
    source: std::io::Error,
) -> Result<(bool, Manifest), StageError<E>> {
    let refuse = |what: String, source: std::io::Error| RunError::NotRecoverable {
        root: run.root().to_path_buf(),
        what,
        source,
    };
    if let Some(what) = crate::commit::pending(run)? {
        return Err(refuse(what, source).into());
    }
    let inputs = hash_inputs(run, plan)?;
    if plan.gather.is_none()
        && let Some(previous) = skippable(run, plan, &inputs)?
    {
        tracing::info!(stage = %plan.name, "up to date, skipped (the run directory is read-only)");
        return Ok((false, previous));
    }
    Err(RunError::ReadOnly {
        root: run.root().to_path_buf(),
        what: format!("`{}`, which is not up to date, must write", plan.name),
        source,
    }
    .into())
}

fn hash_inputs(run: &RunDir, plan: &Plan) -> Result<BTreeMap<String, String>, RunError> {
    let mut inputs = BTreeMap::new();
    for input in &plan.inputs {
        let rel = input.path();
        let path = run.inputs_root().join(&rel);
        if !path.exists() {
            return Err(RunError::MissingInput {
                stage: plan.name.clone(),
                path,
                made_by: input.made_by().map(str::to_owned),
            });
        }
        inputs.insert(rel.to_string_lossy().into_owned(), hash_path(&path)?);
    }
    Ok(inputs)
}

/// The previous manifest when the stage may be skipped: not forced, and up to date.
fn skippable(
    run: &RunDir,
    plan: &Plan,
    inputs: &BTreeMap<String, String>,
) -> Result<Option<Manifest>, RunError> {
    if plan.options.force {
        return Ok(None);
    }
    match run.manifest(&plan.name)? {
        Some(previous) if is_up_to_date(run, plan, inputs, &previous)? => Ok(Some(previous)),
        _ => Ok(None),
    }
}

fn is_up_to_date(
    run: &RunDir,
    plan: &Plan,
    inputs: &BTreeMap<String, String>,
    previous: &Manifest,
) -> Result<bool, RunError> {
    if previous.stage_version != plan.version
        || previous.build != plan.options.build
        || previous.config != plan.config
        || &previous.inputs != inputs
    {
        return Ok(false);
    }
    if previous.outputs.len() != plan.outputs.len() {
        return Ok(false);
    }
    for rel in &plan.outputs {
        let key = rel.to_string_lossy();
        let path = run.path(rel);
        match previous.outputs.get(key.as_ref()) {
            Some(hash) if path.exists() && &hash_path(&path)? == hash => {}
            _ => return Ok(false),
        }
    }
    Ok(true)
}

/// Each shard's manifest, checked against the gather's plan: made by the same build and
/// stage version, with the gather's config but for its place (`"sharding"`), from the
/// inputs the gather sees now, and its outputs unchanged since.
fn check_shards(
    run: &RunDir,
    plan: &Plan,
    count: u32,
    command: &str,
    inputs: &BTreeMap<String, String>,
) -> Result<Vec<ShardRun>, RunError> {
    let mut shards = Vec::with_capacity(count as usize);
    for shard in Shard::all(count) {
        let dir = run.shard(&plan.name, shard);
        let mismatch = |problem: String| RunError::ShardMismatch {
            stage: plan.name.clone(),
            shard,
            command: shard_command(command, shard),
            problem,
        };
        let manifest_path = dir.manifest_path(&plan.name);
        let Some(manifest) = Manifest::load(&manifest_path)? else {
            return Err(RunError::MissingInput {
                stage: plan.name.clone(),
                path: manifest_path,
                made_by: Some(shard_command(command, shard)),
            });
        };
        let mut expected = plan.config.clone();
        if let Some(map) = expected.as_object_mut() {
            let part = serde_json::to_value(Sharding::Part(shard)).map_err(|source| {
                RunError::Manifest {
                    path: manifest_path.clone(),
                    source,
                }
            })?;
            map.insert(SHARDING_KEY.into(), part);
        }
        if manifest.build != plan.options.build || manifest.stage_version != plan.version {
            return Err(mismatch("by another build of unbolt".into()));
        }
        if manifest.config != expected {
            return Err(mismatch("with another config".into()));
        }
        // The config holds the declared inputs in order; their content must be what the
        // gather reads now.
        for (input, hash) in &manifest.inputs {
            if inputs.get(input) != Some(hash) {
                return Err(mismatch(format!("from another {input} than there is now")));
            }
        }
        for output in &plan.outputs {
            let key = output.to_string_lossy();
            let as_input = shard.rel_dir(&plan.name).join(output);
            let now = inputs.get(as_input.to_string_lossy().as_ref());
            if now.is_none() || manifest.outputs.get(key.as_ref()) != now {
                return Err(mismatch(format!("and its {key} changed since")));
            }
        }
        shards.push(ShardRun {
            shard,
            root: dir.root().to_path_buf(),
            manifest,
        });
    }
    Ok(shards)
}

/// Checks that every declared output was staged; returns the outputs' hashes (the same
/// as they will have in place: a tree's hash depends only on relative paths).
fn hash_staged(plan: &Plan, staging: &Path) -> Result<BTreeMap<String, String>, RunError> {
    let mut hashes = BTreeMap::new();
    for rel in &plan.outputs {
        let staged = staging.join(rel);
        if !staged.exists() {
            return Err(RunError::OutputNotWritten {
                stage: plan.name.clone(),
                path: rel.clone(),
            });
        }
        hashes.insert(rel.to_string_lossy().into_owned(), hash_path(&staged)?);
    }
    Ok(hashes)
}

#[cfg(test)]
#[path = "stage_tests.rs"]
mod tests;
