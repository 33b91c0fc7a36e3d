//! Running one stage in a run directory: input checks, the up-to-date check, staging of
//! outputs, and the manifest.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Instant, SystemTime, UNIX_EPOCH};

use crate::{Manifest, RunError, hash_path};

/// A run directory: the root under which every stage reads and writes.
#[derive(Debug, Clone)]
pub struct RunDir {
    root: PathBuf,
}

impl RunDir {
    /// The run directory at `root` (made on first write).
    pub fn new(root: impl Into<PathBuf>) -> Self {
        Self { root: root.into() }
    }

    /// The root directory.
    pub fn root(&self) -> &Path {
        &self.root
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

    fn staging_root(&self) -> PathBuf {
        self.root.join(".staging")
    }
}

/// One input of a stage.
#[derive(Debug, Clone)]
pub struct Input {
    /// Relative to the run directory, or absolute for files from outside it.
    pub path: PathBuf,
    /// The stage that makes it, named in the error when it is missing.
    pub made_by: Option<String>,
}

impl Input {
    /// An input that another stage writes into the run directory.
    pub fn from_stage(rel: impl Into<PathBuf>, stage: &str) -> Self {
        Self {
            path: rel.into(),
            made_by: Some(stage.to_owned()),
        }
    }

    /// An input from outside the pipeline (a user's file or directory).
    pub fn external(path: impl Into<PathBuf>) -> Self {
        Self {
            path: path.into(),
            made_by: None,
        }
    }
}

/// What a stage is: its name and version, what it reads, what it writes, and the
/// resolved config that decides its outputs.
#[derive(Debug, Clone)]
pub struct StageSpec {
    /// The stage's name (the subcommand).
    pub name: String,
    /// Bumped when the stage's logic or output format changes.
    pub version: u32,
    /// The version of unbolt running it.
    pub unbolt_version: String,
    /// Its inputs.
    pub inputs: Vec<Input>,
    /// Its outputs, relative to the run directory (files or directories).
    pub outputs: Vec<PathBuf>,
    /// Its resolved config, as recorded in the manifest.
    pub config: serde_json::Value,
    /// Run even when up to date.
    pub force: bool,
}

/// What the stage's body sees: where to write each output, and where its inputs are.
pub struct StageContext {
    run_root: PathBuf,
    staging: PathBuf,
    summary: serde_json::Value,
}

impl StageContext {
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

    /// The path of an input: relative inputs are resolved against the run directory.
    pub fn input(&self, path: impl AsRef<Path>) -> PathBuf {
        self.run_root.join(path)
    }

    /// Records the stage's own report (counts, rates) in its manifest.
    pub fn set_summary(&mut self, summary: serde_json::Value) {
        self.summary = summary;
    }
}

/// How a stage ended.
#[derive(Debug, Clone)]
pub enum Outcome {
    /// It ran and wrote this manifest.
    Ran(Manifest),
    /// It was up to date; this is its earlier manifest.
    Skipped(Manifest),
}

impl Outcome {
    /// The stage's own summary: `ran` when it ran, the one its manifest recorded when it
    /// was skipped.
    pub fn summary_or<T: serde::de::DeserializeOwned + Default>(&self, ran: T) -> T {
        match self {
            Self::Ran(_) => ran,
            Self::Skipped(m) => serde_json::from_value(m.summary.clone()).unwrap_or_default(),
        }
    }

    /// The manifest, whichever way it ended.
    pub fn manifest(&self) -> &Manifest {
        match self {
            Self::Ran(m) | Self::Skipped(m) => m,
        }
    }
}

/// Runs a stage: checks its inputs, skips it when up to date, gives `body` a staging
/// area, and moves the outputs into place and writes the manifest only when `body`
/// succeeded and wrote every declared output. On failure nothing new is left behind.
pub fn run_stage<E>(
    run: &RunDir,
    spec: &StageSpec,
    body: impl FnOnce(&mut StageContext) -> Result<(), E>,
) -> Result<Outcome, RunError>
where
    E: Into<Box<dyn std::error::Error + Send + Sync>>,
{
    let inputs = hash_inputs(run, spec)?;
    if !spec.force
        && let Some(previous) = run.manifest(&spec.name)?
        && is_up_to_date(run, spec, &inputs, &previous)?
    {
        tracing::info!(stage = %spec.name, "up to date, skipped (use --force to run it again)");
        return Ok(Outcome::Skipped(previous));
    }

    let started = Instant::now();
    let started_unix_secs = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let staging = run
        .staging_root()
        .join(format!("{}-{}", spec.name, std::process::id()));
    remove_if_exists(&staging)?;
    std::fs::create_dir_all(&staging)
        .map_err(|e| RunError::io("creating directory", &staging, e))?;
    let mut ctx = StageContext {
        run_root: run.root().to_path_buf(),
        staging: staging.clone(),
        summary: serde_json::Value::Null,
    };

    let result = body(&mut ctx).map_err(|e| RunError::Stage {
        stage: spec.name.clone(),
        source: e.into(),
    });
    let committed = result.and_then(|()| commit_outputs(run, spec, &staging));
    let cleanup = remove_if_exists(&staging);
    let _ = std::fs::remove_dir(run.staging_root());
    let outputs = committed?;
    cleanup?;

    let manifest = Manifest {
        stage: spec.name.clone(),
        stage_version: spec.version,
        unbolt_version: spec.unbolt_version.clone(),
        config: spec.config.clone(),
        inputs,
        outputs,
        started_unix_secs,
        duration_secs: started.elapsed().as_secs_f64(),
        summary: ctx.summary,
    };
    manifest.save(&run.manifest_path(&spec.name))?;
    Ok(Outcome::Ran(manifest))
}

fn hash_inputs(run: &RunDir, spec: &StageSpec) -> Result<BTreeMap<String, String>, RunError> {
    let mut inputs = BTreeMap::new();
    for input in &spec.inputs {
        let path = run.path(&input.path);
        if !path.exists() {
            return Err(RunError::MissingInput {
                stage: spec.name.clone(),
                path,
                made_by: input.made_by.clone(),
            });
        }
        inputs.insert(input.path.to_string_lossy().into_owned(), hash_path(&path)?);
    }
    Ok(inputs)
}

fn is_up_to_date(
    run: &RunDir,
    spec: &StageSpec,
    inputs: &BTreeMap<String, String>,
    previous: &Manifest,
) -> Result<bool, RunError> {
    if previous.stage_version != spec.version
        || previous.config != spec.config
        || &previous.inputs != inputs
    {
        return Ok(false);
    }
    if previous.outputs.len() != spec.outputs.len() {
        return Ok(false);
    }
    for rel in &spec.outputs {
        let key = rel.to_string_lossy();
        let path = run.path(rel);
        match previous.outputs.get(key.as_ref()) {
            Some(hash) if path.exists() && &hash_path(&path)? == hash => {}
            _ => return Ok(false),
        }
    }
    Ok(true)
}

/// Moves each staged output over its destination; returns the outputs' hashes.
fn commit_outputs(
    run: &RunDir,
    spec: &StageSpec,
    staging: &Path,
) -> Result<BTreeMap<String, String>, RunError> {
    for rel in &spec.outputs {
        if !staging.join(rel).exists() {
            return Err(RunError::OutputNotWritten {
                stage: spec.name.clone(),
                path: rel.clone(),
            });
        }
    }
    let old = staging.with_extension("old");
    remove_if_exists(&old)?;
    let mut hashes = BTreeMap::new();
    for rel in &spec.outputs {
        let staged = staging.join(rel);
        let dest = run.path(rel);
        if let Some(parent) = dest.parent() {
            std::fs::create_dir_all(parent)
                .map_err(|e| RunError::io("creating directory", parent, e))?;
        }
        if dest.exists() {
            // A directory cannot be renamed over a non-empty one: move the old one aside.
            let aside = old.join(rel);
            if let Some(parent) = aside.parent() {
                std::fs::create_dir_all(parent)
                    .map_err(|e| RunError::io("creating directory", parent, e))?;
            }
            std::fs::rename(&dest, &aside).map_err(|e| RunError::io("moving aside", &dest, e))?;
        }
        std::fs::rename(&staged, &dest).map_err(|e| RunError::io("moving into place", &dest, e))?;
        hashes.insert(rel.to_string_lossy().into_owned(), hash_path(&dest)?);
    }
    remove_if_exists(&old)?;
    Ok(hashes)
}

fn remove_if_exists(path: &Path) -> Result<(), RunError> {
    let result = if path.is_dir() {
        std::fs::remove_dir_all(path)
    } else {
        std::fs::remove_file(path)
    };
    match result {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(RunError::io("removing", path, e)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(inputs: Vec<Input>, outputs: &[&str], config: serde_json::Value) -> StageSpec {
        StageSpec {
            name: "make".into(),
            version: 1,
            unbolt_version: "test".into(),
            inputs,
            outputs: outputs.iter().map(PathBuf::from).collect(),
            config,
            force: false,
        }
    }

    fn write_out(ctx: &mut StageContext, content: &str) -> Result<(), std::io::Error> {
        std::fs::write(
            ctx.output("out/a.txt").map_err(std::io::Error::other)?,
            content,
        )
    }

    #[test]
    fn missing_input_names_the_stage_that_makes_it() {
        let dir = tempfile::tempdir().unwrap();
        let run = RunDir::new(dir.path());
        let s = spec(
            vec![Input::from_stage("raw", "simulate")],
            &["out"],
            serde_json::json!({}),
        );
        let err = run_stage(&run, &s, |ctx| write_out(ctx, "x")).unwrap_err();
        let text = err.to_string();
        assert!(
            text.contains("raw") && text.contains("unbolt simulate"),
            "{text}"
        );
    }

    #[test]
    fn skips_when_unchanged_and_reruns_on_change() {
        let dir = tempfile::tempdir().unwrap();
        let run = RunDir::new(dir.path());
        std::fs::write(dir.path().join("in.txt"), "1").unwrap();
        let inputs = vec![Input::external("in.txt")];
        let s = spec(inputs.clone(), &["out"], serde_json::json!({"k": 1}));
        assert!(matches!(
            run_stage(&run, &s, |ctx| write_out(ctx, "a")).unwrap(),
            Outcome::Ran(_)
        ));
        assert!(matches!(
            run_stage(&run, &s, |ctx| write_out(ctx, "a")).unwrap(),
            Outcome::Skipped(_)
        ));

        let changed_config = spec(inputs.clone(), &["out"], serde_json::json!({"k": 2}));
        assert!(matches!(
            run_stage(&run, &changed_config, |ctx| write_out(ctx, "b")).unwrap(),
            Outcome::Ran(_)
        ));
        assert_eq!(
            std::fs::read_to_string(dir.path().join("out/a.txt")).unwrap(),
            "b"
        );

        std::fs::write(dir.path().join("in.txt"), "2").unwrap();
        assert!(matches!(
            run_stage(&run, &changed_config, |ctx| write_out(ctx, "c")).unwrap(),
            Outcome::Ran(_)
        ));

        std::fs::write(dir.path().join("out/a.txt"), "tampered").unwrap();
        assert!(matches!(
            run_stage(&run, &changed_config, |ctx| write_out(ctx, "d")).unwrap(),
            Outcome::Ran(_)
        ));

        let mut forced = changed_config.clone();
        forced.force = true;
        assert!(matches!(
            run_stage(&run, &forced, |ctx| write_out(ctx, "e")).unwrap(),
            Outcome::Ran(_)
        ));
        let manifest = run.manifest("make").unwrap().unwrap();
        assert_eq!(manifest.config, serde_json::json!({"k": 2}));
        assert_eq!(manifest.outputs.len(), 1);
    }

    #[test]
    fn failure_keeps_the_previous_outputs_and_leaves_no_staging() {
        let dir = tempfile::tempdir().unwrap();
        let run = RunDir::new(dir.path());
        let s = spec(vec![], &["out"], serde_json::json!({}));
        run_stage(&run, &s, |ctx| write_out(ctx, "good")).unwrap();
        let mut again = s.clone();
        again.force = true;
        let err = run_stage(&run, &again, |ctx| {
            write_out(ctx, "half")?;
            Err(std::io::Error::other("boom"))
        })
        .unwrap_err();
        assert!(matches!(err, RunError::Stage { .. }));
        assert_eq!(
            std::fs::read_to_string(dir.path().join("out/a.txt")).unwrap(),
            "good"
        );
        assert!(!dir.path().join(".staging").exists());
    }

    #[test]
    fn an_output_not_written_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        let run = RunDir::new(dir.path());
        let s = spec(vec![], &["out", "other"], serde_json::json!({}));
        let err = run_stage(&run, &s, |ctx| write_out(ctx, "x")).unwrap_err();
        assert!(matches!(err, RunError::OutputNotWritten { .. }), "{err}");
        assert!(!dir.path().join("out").exists());
        assert!(run.manifest("make").unwrap().is_none());
    }
}
