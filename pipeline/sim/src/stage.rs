//! The `simulate` stage: expert demonstrations recorded into the run directory's
//! `raw/` as ROS 2 MCAP files.

use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::PathBuf;

use indicatif::ProgressBar;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use unbolt_run::{Input, ParamError, Params, Stage, StageContext, layout};
use unbolt_schemas::Topics;

use crate::SimError;
use crate::episode::{EpisodeLog, demonstrate};
use crate::params::SimParams;
use crate::record::McapRecorder;

/// The stage's name.
pub const STAGE: &str = layout::stage::SIMULATE;
/// Bumped when the recorded content changes for the same parameters.
pub const STAGE_VERSION: u32 = 2;
/// Where the stage writes, relative to the run directory.
pub const RAW_DIR: &str = layout::RAW.path;

/// The `[simulate]` config table.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimulateParams {
    /// Demonstrations to generate. Default 600.
    pub episodes: u64,
    /// The global seed; episode i comes from (seed, i) alone. Default 0.
    pub seed: u64,
}

impl Default for SimulateParams {
    fn default() -> Self {
        Self {
            episodes: 600,
            seed: 0,
        }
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
        self.sim.check().map_err(|e| match e {
            SimError::Param { name, reason } => ParamError::new(format!("sim.{name}"), reason),
            other => ParamError::new("sim", other.to_string()),
        })?;
        unbolt_run::ensure(self.simulate.episodes > 0, "simulate.episodes", || {
            "must be at least 1".into()
        })
    }
}

/// The `simulate` stage.
pub struct Simulate<'a> {
    params: SimulateConfig,
    progress: &'a ProgressBar,
}

impl<'a> Simulate<'a> {
    /// The stage with these parameters, reporting progress on `progress`.
    pub fn new(params: SimulateConfig, progress: &'a ProgressBar) -> Self {
        Self { params, progress }
    }
}

impl Stage for Simulate<'_> {
    type Params = SimulateConfig;
    type Summary = SimulateSummary;
    type Error = SimError;
    const NAME: &'static str = STAGE;
    const VERSION: u32 = STAGE_VERSION;

    fn params(&self) -> &SimulateConfig {
        &self.params
    }

    fn inputs(&self) -> Vec<Input> {
        vec![]
    }

    fn outputs(&self) -> Vec<PathBuf> {
        vec![PathBuf::from(RAW_DIR)]
    }

    fn run(&self, ctx: &mut StageContext) -> Result<SimulateSummary, SimError> {
        let (sim, params) = (&self.params.sim, &self.params.simulate);
        self.progress.set_length(params.episodes);
        let mut files = Files::new(ctx, &self.params);
        let mut summary = SimulateSummary::default();
        let mut start = 0;
        while start < params.episodes {
            let end = (start + BATCH).min(params.episodes);
            let logs: Vec<EpisodeLog> = (start..end)
                .into_par_iter()
                .map(|i| demonstrate(sim, params.seed, i))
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
        if summary.episodes_written == 0 {
            return Err(SimError::NothingWritten {
                generated: summary.episodes_generated,
            });
        }
        Ok(summary)
    }
}

impl SimulateSummary {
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

/// The MCAP files of one run: a new one every `episodes_per_file` episodes.
struct Files<'c> {
    ctx: &'c StageContext,
    config: &'c SimulateConfig,
    recorder: Option<McapRecorder<BufWriter<std::fs::File>>>,
    /// The file the recorder writes, named in its errors.
    path: PathBuf,
    written_in_file: u32,
}

impl<'c> Files<'c> {
    fn new(ctx: &'c StageContext, config: &'c SimulateConfig) -> Self {
        Self {
            ctx,
            config,
            recorder: None,
            path: PathBuf::new(),
            written_in_file: 0,
        }
    }

    /// Writes one episode, opening a new file (its name pushed to `files`) when needed.
    fn write(&mut self, log: &EpisodeLog, files: &mut Vec<String>) -> Result<(), SimError> {
        let sim = &self.config.sim;
        let rec = match self.recorder.take() {
            Some(rec) => rec,
            None => {
                let name = format!("demos-{:04}.mcap", files.len());
                let path = self.ctx.output(PathBuf::from(RAW_DIR).join(&name))?;
                let file = std::fs::File::options()
                    .read(true)
                    .write(true)
                    .create_new(true)
                    .open(&path)
                    .map_err(|e| SimError::Io {
                        path: path.clone(),
                        source: e,
                    })?;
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
        self.written_in_file += 1;
        if self.written_in_file == sim.recorder.episodes_per_file {
            self.finish()?;
        }
        Ok(())
    }

    fn finish(&mut self) -> Result<(), SimError> {
        self.written_in_file = 0;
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

    fn simulate_into(dir: &std::path::Path, sim: &SimParams, episodes: u64) -> SimulateSummary {
        let config = SimulateConfig {
            simulate: SimulateParams { episodes, seed: 5 },
            sim: sim.clone(),
            topics: Topics::default(),
        };
        let bar = ProgressBar::hidden();
        unbolt_run::run(
            &RunDir::new(dir),
            &Simulate::new(config, &bar),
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
