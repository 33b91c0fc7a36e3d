//! The `simulate` stage: expert demonstrations recorded into the run directory's
//! `raw/` as ROS 2 MCAP files.

use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::PathBuf;
use unbolt_schemas::{Valid, params};

use indicatif::ProgressBar;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use unbolt_run::{
    ArtifactError, Check, Checked, Input, ParamError, Params, ShardRun, Sharding, Stage,
    StageContext, layout,
};
use unbolt_schemas::Topics;

use crate::SimError;
use crate::episode::{EpisodeLog, demonstrate};
use crate::params::SimParams;
use crate::record::McapRecorder;

/// The stage's name.
pub const STAGE: &str = layout::stage::SIMULATE;
/// Bumped when the recorded content changes for the same parameters (3: file k holds
/// the kept episodes of generated episodes k·P..(k+1)·P, so shards make whole files).
pub const STAGE_VERSION: u32 = 3;
/// Where the stage writes, relative to the run directory.
pub const RAW_DIR: &str = layout::RAW.path;

params! {
    /// The `[simulate]` config table.
    #[derive(Debug, Clone, PartialEq)]
    pub struct SimulateParams in "simulate" {
        /// Demonstrations to generate.
        pub episodes: u64 = 600; valid: Valid::AtLeast(1.0),
        /// The global seed; episode i comes from (seed, i) alone.
        pub seed: u64 = 0,
        /// Share of the blocked static demonstrations whose block lies over the bolt itself, as the
        /// obstacle scenario's blocks do at small σ, instead of reaching into the clearance zone
        /// from outside the washer: without them the learned states have never seen a covered bolt.
        /// Evaluation episodes never have it (the static experiment stays the paper's Table 2).
        pub covering_block_share: f64 = 0.3; valid: Valid::Probability,
    }
}

/// What the stage made, as recorded in its manifest.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct SimulateSummary {
    /// Episodes generated.
    pub episodes_generated: u64,
    /// Episodes written.
    pub episodes_written: u64,
    /// Episodes left out because they retried a primitive and `keep_repeated` is off.
    pub episodes_dropped_repeated: u64,
    /// Episodes that ran out of actions before the bolt came out (kept, and counted).
    pub episodes_incomplete: u64,
    /// Camera images written.
    pub images: u64,
    /// MCAP files written.
    pub files: Vec<String>,
    /// Episodes written per sequence type.
    pub sequence_types: BTreeMap<String, u64>,
}

/// Episodes generated together before being written in order.
const BATCH: u64 = 64;

/// What decides the recorded demonstrations, as recorded in the manifest.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SimulateConfig {
    /// `[simulate]`.
    pub simulate: SimulateParams,
    /// The simulator.
    pub sim: SimParams,
    /// The topics the recorder writes.
    pub topics: Topics,
}

impl Params for SimulateConfig {
    fn check(&self) -> Result<(), ParamError> {
        unbolt_run::Check::check(&self.sim).map_err(|e| match e {
            SimError::Param { name, reason } => ParamError::new(name, reason),
            other => ParamError::new("sim", other.to_string()),
        })?;
        Ok(self.simulate.check_declared()?)
    }
}

impl SimulateConfig {
    /// What the demonstrations are drawn from: `sim`, checked, with the covering blocks
    /// of `simulate.covering_block_share`.
    pub fn demonstrations(&self) -> Result<Demonstrations, SimError> {
        Ok(Demonstrations {
            sim: self.sim.clone().checked()?,
            covering_block_share: self.simulate.covering_block_share,
        })
    }
}

/// The simulator the demonstrations come from and what only they draw.
#[derive(Debug, Clone)]
pub struct Demonstrations {
    /// The simulator's parameters, checked.
    pub sim: Checked<SimParams>,
    /// Share of blocked static episodes whose block lies over the bolt.
    pub covering_block_share: f64,
}

impl Demonstrations {
    /// The expert's demonstration of episode `index` under `seed`.
    pub fn demonstrate(&self, seed: u64, index: u64) -> Result<EpisodeLog, SimError> {
        demonstrate(&self.sim, self.covering_block_share, seed, index)
    }
}

/// The `simulate` stage. Sharded, shard I of N records whole files (file k holds
/// generated episodes k·P..(k+1)·P, P = `recorder.episodes_per_file`): a contiguous
/// part of the files; the gather links every shard's files into `raw/`, the same files
/// as one run writes.
pub struct Simulate<'a> {
    params: SimulateConfig,
    progress: &'a ProgressBar,
    sharding: Option<Sharding>,
}

impl<'a> Simulate<'a> {
    /// The stage with these parameters, reporting progress on `progress`.
    pub fn new(params: SimulateConfig, progress: &'a ProgressBar) -> Self {
        Self {
            params,
            progress,
            sharding: None,
        }
    }

    /// The same stage as one shard, or as the gather of the shards.
    pub fn sharded(mut self, sharding: Option<Sharding>) -> Self {
        self.sharding = sharding;
        self
    }

    /// The generated episodes this run records: all, or a shard's whole files.
    fn episodes(&self) -> Result<std::ops::Range<u64>, SimError> {
        let episodes = self.params.simulate.episodes;
        let Some(Sharding::Part(shard)) = self.sharding else {
            return Ok(0..episodes);
        };
        let per_file = u64::from(self.params.sim.recorder.episodes_per_file);
        let files = episodes.div_ceil(per_file);
        if u64::from(shard.count) > files {
            return Err(SimError::TooManyShards {
                shards: shard.count,
                episodes,
                per_file,
                files,
            });
        }
        let part = shard.range(files);
        Ok(part.start * per_file..(part.end * per_file).min(episodes))
    }

    /// The gather: every shard's files linked into `raw/`, their summaries added up.
    fn gather(&self, ctx: &StageContext) -> Result<SimulateSummary, SimError> {
        let raw = ctx.output(RAW_DIR)?;
        std::fs::create_dir_all(&raw).map_err(ArtifactError::write(raw))?;
        let mut summary = SimulateSummary::default();
        for shard in ctx.shards() {
            let mut part: SimulateSummary =
                shard.summary().map_err(|source| SimError::ShardSummary {
                    path: shard.root.clone(),
                    source,
                })?;
            // The files are those the shard's raw/ holds (its hash was checked), not
            // those its summary lists.
            part.files = shard_files(shard)?;
            for file in &part.files {
                let to = ctx.output(file)?;
                shard.link(file, &to).map_err(ArtifactError::write(to))?;
            }
            summary.add(part);
        }
        if summary.episodes_written == 0 {
            return Err(SimError::NothingWritten {
                generated: summary.episodes_generated,
            });
        }
        Ok(summary)
    }
}

/// The files of a shard's `raw/`, as `raw/<name>`, in name order.
fn shard_files(shard: &ShardRun) -> Result<Vec<String>, SimError> {
    let dir = shard.root.join(RAW_DIR);
    let io = |source| {
        SimError::from(ArtifactError::Read {
            path: dir.clone(),
            source,
        })
    };
    let mut names = Vec::new();
    for entry in std::fs::read_dir(&dir).map_err(io)? {
        let name = entry.map_err(io)?.file_name();
        names.push(format!("{RAW_DIR}/{}", name.to_string_lossy()));
    }
    names.sort();
    Ok(names)
}

impl Stage for Simulate<'_> {
    type Params = SimulateConfig;
    type Summary = SimulateSummary;
    type Error = SimError;
    const NAME: &'static str = STAGE;
    const VERSION: u32 = STAGE_VERSION;

    fn sharding(&self) -> Option<Sharding> {
        self.sharding
    }

    fn params(&self) -> &SimulateConfig {
        &self.params
    }

    fn inputs(&self) -> Vec<Input> {
        vec![]
    }

    fn outputs(&self) -> Vec<layout::Artifact> {
        vec![layout::RAW]
    }

    fn run(&self, ctx: &mut StageContext) -> Result<SimulateSummary, SimError> {
        if let Some(Sharding::Gather { .. }) = self.sharding {
            return self.gather(ctx);
        }
        let (demonstrations, params) = (&self.params.demonstrations()?, &self.params.simulate);
        let sim = &demonstrations.sim;
        let episodes = self.episodes()?;
        self.progress.set_length(episodes.end - episodes.start);
        let raw = ctx.output(RAW_DIR)?;
        std::fs::create_dir_all(&raw).map_err(ArtifactError::write(raw))?;
        let mut files = Files::new(ctx, &self.params);
        let mut summary = SimulateSummary::default();
        let mut start = episodes.start;
        while start < episodes.end {
            let end = (start + BATCH).min(episodes.end);
            let logs: Vec<EpisodeLog> = (start..end)
                .into_par_iter()
                .map(|i| demonstrations.demonstrate(params.seed, i))
                .collect::<Result<_, _>>()?;
            for log in logs {
                summary.episodes_generated += 1;
                self.progress.inc(1);
                let ty = log.sequence_type();
                if ty.has_repeats() && !sim.recorder.keep_repeated {
                    summary.episodes_dropped_repeated += 1;
                    continue;
                }
                files.write(&log, &mut summary.files)?;
                summary.count(&log);
            }
            start = end;
        }
        files.finish()?;
        self.progress.finish_and_clear();
        // A shard may keep nothing; the gather says so if no shard kept anything.
        let part = matches!(self.sharding, Some(Sharding::Part(_)));
        if summary.episodes_written == 0 && !part {
            return Err(SimError::NothingWritten {
                generated: summary.episodes_generated,
            });
        }
        Ok(summary)
    }
}

impl SimulateSummary {
    /// Adds a shard's summary (its files after those already here).
    fn add(&mut self, part: SimulateSummary) {
        self.episodes_generated += part.episodes_generated;
        self.episodes_written += part.episodes_written;
        self.episodes_dropped_repeated += part.episodes_dropped_repeated;
        self.episodes_incomplete += part.episodes_incomplete;
        self.images += part.images;
        self.files.extend(part.files);
        for (ty, n) in part.sequence_types {
            *self.sequence_types.entry(ty).or_default() += n;
        }
    }

    fn count(&mut self, log: &EpisodeLog) {
        self.episodes_written += 1;
        self.images += log
            .steps
            .iter()
            .filter(|s| matches!(s.observation, crate::episode::Observation::Image(_)))
            .count() as u64;
        if !log.completed() {
            self.episodes_incomplete += 1;
        }
        *self
            .sequence_types
            .entry(log.sequence_type().to_string())
            .or_default() += 1;
    }
}

/// The MCAP files of one run: file k holds the kept episodes of generated episodes
/// k·P..(k+1)·P, P = `episodes_per_file` (a file whose episodes were all dropped is not
/// written).
struct Files<'c> {
    ctx: &'c StageContext,
    config: &'c SimulateConfig,
    recorder: Option<McapRecorder<BufWriter<std::fs::File>>>,
    /// The file the recorder writes, named in its errors.
    path: PathBuf,
    /// k of the file the recorder writes.
    file_index: u64,
}

impl<'c> Files<'c> {
    fn new(ctx: &'c StageContext, config: &'c SimulateConfig) -> Self {
        Self {
            ctx,
            config,
            recorder: None,
            path: PathBuf::new(),
            file_index: 0,
        }
    }

    /// Writes one episode, opening a new file (its name pushed to `files`) when needed.
    fn write(&mut self, log: &EpisodeLog, files: &mut Vec<String>) -> Result<(), SimError> {
        let sim = &self.config.sim;
        let file_index = log.info.index / u64::from(sim.recorder.episodes_per_file);
        if self.recorder.is_some() && file_index != self.file_index {
            self.finish()?;
        }
        let rec = match self.recorder.take() {
            Some(rec) => rec,
            None => {
                self.file_index = file_index;
                let name = format!("demos-{file_index:04}.mcap");
                let path = self.ctx.output(PathBuf::from(RAW_DIR).join(&name))?;
                let file = std::fs::File::options()
                    .read(true)
                    .write(true)
                    .create_new(true)
                    .open(&path)
                    .map_err(ArtifactError::write(&path))?;
                files.push(format!("{RAW_DIR}/{name}"));
                self.path = path;
                McapRecorder::new(
                    BufWriter::new(file),
                    &self.config.topics,
                    sim.camera.encoding,
                    sim.recorder.chunk_size_bytes,
                )
                .map_err(|e| self.in_file(e))?
            }
        };
        let rec = self.recorder.insert(rec);
        let start_nanos = sim.recorder.start_time_nanos
            + log.info.index * sim.recorder.episode_spacing_secs * 1_000_000_000;
        if let Err(e) = rec.write_episode(log, start_nanos) {
            return Err(self.in_file(e));
        }
        Ok(())
    }

    fn finish(&mut self) -> Result<(), SimError> {
        match self.recorder.take() {
            Some(rec) => finish_file(rec).map_err(|e| self.in_file(e)),
            None => Ok(()),
        }
    }

    /// `error` as a failure to write the current file.
    fn in_file(&self, error: SimError) -> SimError {
        SimError::File {
            path: self.path.clone(),
            source: Box::new(error),
        }
    }
}

fn finish_file(recorder: McapRecorder<BufWriter<std::fs::File>>) -> Result<(), SimError> {
    let out = recorder.finish()?;
    let mut file = out
        .into_inner()
        .map_err(|e| SimError::Mcap(mcap::McapError::Io(e.into_error())))?;
    crate::summary_order::canonicalise_summary(&mut file)?;
    file.sync_all()
        .map_err(|e| SimError::Mcap(mcap::McapError::Io(e)))
}

#[cfg(test)]
mod tests {
    use unbolt_run::{RunDir, RunOptions, StageError};

    use super::*;

    fn config(sim: &SimParams, episodes: u64) -> SimulateConfig {
        SimulateConfig {
            simulate: SimulateParams {
                episodes,
                seed: 5,
                ..SimulateParams::default()
            },
            sim: sim.clone(),
            topics: Topics::default(),
        }
    }

    fn simulate_into(dir: &std::path::Path, sim: &SimParams, episodes: u64) -> SimulateSummary {
        let bar = ProgressBar::hidden();
        unbolt_run::run(
            &RunDir::new(dir),
            &Simulate::new(config(sim, episodes), &bar),
            &RunOptions::new("test", ""),
        )
        .unwrap()
        .summary
    }

    #[test]
    fn the_same_seed_and_config_give_byte_identical_files() {
        let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
        let mut sim = SimParams::default();
        sim.recorder.episodes_per_file = 7;
        let summary = simulate_into(a.path(), &sim, 20);
        simulate_into(b.path(), &sim, 20);
        assert_eq!(summary.files.len(), 3, "20 episodes at 7 per file");
        for file in &summary.files {
            let (fa, fb) = (
                std::fs::read(a.path().join(file)).unwrap(),
                std::fs::read(b.path().join(file)).unwrap(),
            );
            assert!(fa == fb, "{file} differs between two runs");
        }
    }

    #[test]
    fn shards_gathered_are_the_files_of_one_run() {
        let (one, sharded) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
        let mut sim = SimParams::default();
        sim.recorder.episodes_per_file = 7;
        let whole = simulate_into(one.path(), &sim, 20);
        let config = config(&sim, 20);
        let (bar, run) = (ProgressBar::hidden(), RunDir::new(sharded.path()));
        let opts = RunOptions::new("test", "");
        let stage = |s| Simulate::new(config.clone(), &bar).sharded(Some(s));
        for index in [1, 0] {
            let shard = unbolt_run::Shard::new(index, 2).unwrap();
            unbolt_run::run(&run, &stage(Sharding::Part(shard)), &opts).unwrap();
        }
        let gathered = unbolt_run::run(&run, &stage(Sharding::Gather { shards: 2 }), &opts)
            .unwrap()
            .summary;
        assert_eq!(gathered, whole, "the same summary, files in order");
        for file in &whole.files {
            let (a, b) = (
                std::fs::read(one.path().join(file)).unwrap(),
                std::fs::read(sharded.path().join(file)).unwrap(),
            );
            assert!(a == b, "{file} differs");
        }
        let three = Simulate::new(config.clone(), &bar)
            .sharded(Some(Sharding::Part(unbolt_run::Shard::new(0, 4).unwrap())));
        let err = unbolt_run::run(&run, &three, &opts).unwrap_err();
        assert!(
            matches!(
                &err,
                StageError::Failed {
                    source: SimError::TooManyShards { files: 3, .. },
                    ..
                }
            ),
            "{err}"
        );
    }

    #[test]
    fn dropping_repeated_episodes_is_counted() {
        let dir = tempfile::tempdir().unwrap();
        let mut sim = SimParams::default();
        sim.recorder.keep_repeated = false;
        sim.primitives.mate_failure_rate = 0.5;
        let summary = simulate_into(dir.path(), &sim, 40);
        assert!(summary.episodes_dropped_repeated > 0);
        assert_eq!(
            summary.episodes_written + summary.episodes_dropped_repeated,
            40
        );
        // The sequence types counted are those of the episodes written, every one.
        assert_eq!(
            summary.sequence_types.values().sum::<u64>(),
            summary.episodes_written,
            "{summary:?}"
        );
        assert!(summary.sequence_types.keys().all(|t| {
            !t.parse::<unbolt_schemas::SequenceType>()
                .unwrap()
                .has_repeats()
        }));
    }

    #[test]
    fn bad_parameters_fail_before_anything_is_written() {
        let dir = tempfile::tempdir().unwrap();
        let mut sim = SimParams::default();
        sim.camera.difficulty = 2.0;
        let run = RunDir::new(dir.path());
        let config = SimulateConfig {
            simulate: SimulateParams::default(),
            sim,
            topics: Topics::default(),
        };
        let bar = ProgressBar::hidden();
        let err = unbolt_run::run(
            &run,
            &Simulate::new(config, &bar),
            &RunOptions::new("t", "b"),
        )
        .unwrap_err();
        assert!(
            matches!(&err, StageError::Params { source, .. } if source.key == "sim.camera.difficulty"),
            "{err:?}"
        );
        assert!(!dir.path().join(RAW_DIR).exists());
    }
}
