//! The `simulate` stage: expert demonstrations recorded into the run directory's
//! `raw/` as ROS 2 MCAP files.

use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::PathBuf;

use indicatif::ProgressBar;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use unbolt_run::{Outcome, RunDir, RunError, StageSpec, run_stage};
use unbolt_schemas::Topics;

use crate::SimError;
use crate::episode::{EpisodeLog, demonstrate};
use crate::params::SimParams;
use crate::record::McapRecorder;

/// The stage's name.
pub const STAGE: &str = "simulate";
/// Bumped when the recorded content changes for the same parameters.
pub const STAGE_VERSION: u32 = 2;
/// Where the stage writes, relative to the run directory.
pub const RAW_DIR: &str = "raw";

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

/// Runs the stage: validates the parameters, then generates and records.
pub fn run_simulate(
    run: &RunDir,
    sim: &SimParams,
    params: &SimulateParams,
    topics: &Topics,
    force: bool,
    unbolt_version: &str,
    progress: &ProgressBar,
) -> Result<(Outcome, SimulateSummary), RunError> {
    let stage_err = |e: SimError| RunError::Stage {
        stage: STAGE.into(),
        source: Box::new(e),
    };
    sim.check().map_err(stage_err)?;
    if params.episodes == 0 {
        return Err(stage_err(SimError::Param {
            name: "simulate.episodes",
            reason: "must be at least 1".into(),
        }));
    }
    let spec = StageSpec {
        name: STAGE.into(),
        version: STAGE_VERSION,
        unbolt_version: unbolt_version.into(),
        inputs: vec![],
        outputs: vec![PathBuf::from(RAW_DIR)],
        config: serde_json::json!({ "simulate": params, "sim": sim, "topics": topics }),
        force,
    };
    let mut summary = SimulateSummary::default();
    let outcome = run_stage(run, &spec, |ctx| -> Result<(), SimError> {
        progress.set_length(params.episodes);
        let mut recorder = None;
        let mut written_in_file = 0u32;
        let mut start = 0;
        while start < params.episodes {
            let end = (start + BATCH).min(params.episodes);
            let logs: Vec<EpisodeLog> = (start..end)
                .into_par_iter()
                .map(|i| demonstrate(sim, params.seed, i))
                .collect::<Result<_, _>>()?;
            for log in logs {
                summary.episodes_generated += 1;
                progress.inc(1);
                let ty = log.sequence_type();
                if ty.has_repeats() && !sim.recorder.keep_repeated {
                    summary.episodes_dropped_repeated += 1;
                    continue;
                }
                if recorder.is_none() {
                    let name = format!("demos-{:04}.mcap", summary.files.len());
                    let path = ctx.output(PathBuf::from(RAW_DIR).join(&name))?;
                    let file = std::fs::File::options()
                        .read(true)
                        .write(true)
                        .create_new(true)
                        .open(&path)
                        .map_err(|e| SimError::Io {
                            path: path.clone(),
                            source: e,
                        })?;
                    recorder = Some(McapRecorder::new(
                        BufWriter::new(file),
                        topics,
                        sim.camera.encoding,
                        sim.recorder.chunk_size_bytes,
                    )?);
                    summary.files.push(format!("{RAW_DIR}/{name}"));
                }
                if let Some(rec) = recorder.as_mut() {
                    let start_nanos = sim.recorder.start_time_nanos
                        + log.info.index * sim.recorder.episode_spacing_secs * 1_000_000_000;
                    rec.write_episode(&log, start_nanos)?;
                }
                summary.episodes_written += 1;
                summary.images += log
                    .steps
                    .iter()
                    .filter(|s| matches!(s.observation, crate::episode::Observation::Image(_)))
                    .count() as u64;
                if !log.completed() {
                    summary.episodes_incomplete += 1;
                }
                *summary.sequence_types.entry(ty.to_string()).or_default() += 1;
                written_in_file += 1;
                if written_in_file == sim.recorder.episodes_per_file {
                    if let Some(rec) = recorder.take() {
                        finish_file(rec)?;
                    }
                    written_in_file = 0;
                }
            }
            start = end;
        }
        if let Some(rec) = recorder.take() {
            finish_file(rec)?;
        }
        if summary.episodes_written == 0 {
            return Err(SimError::NothingWritten {
                generated: summary.episodes_generated,
            });
        }
        ctx.set_summary(serde_json::to_value(&summary).unwrap_or_default());
        Ok(())
    })?;
    progress.finish_and_clear();
    let summary = outcome.summary_or(summary);
    Ok((outcome, summary))
}

fn finish_file(recorder: McapRecorder<BufWriter<std::fs::File>>) -> Result<(), SimError> {
    let io = |source| SimError::Io {
        path: PathBuf::from("<mcap output>"),
        source,
    };
    let out = recorder.finish()?;
    let mut file = out.into_inner().map_err(|e| io(e.into_error()))?;
    crate::summary_order::canonicalise_summary(&mut file)?;
    file.sync_all().map_err(io)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn simulate_into(dir: &std::path::Path, sim: &SimParams, episodes: u64) -> SimulateSummary {
        let run = RunDir::new(dir);
        let params = SimulateParams { episodes, seed: 5 };
        run_simulate(
            &run,
            sim,
            &params,
            &Topics::default(),
            false,
            "test",
            &ProgressBar::hidden(),
        )
        .unwrap()
        .1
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
        let err = run_simulate(
            &run,
            &sim,
            &SimulateParams::default(),
            &Topics::default(),
            false,
            "t",
            &ProgressBar::hidden(),
        )
        .unwrap_err();
        let text = format!(
            "{err}: {}",
            std::error::Error::source(&err)
                .map(|s| s.to_string())
                .unwrap_or_default()
        );
        assert!(text.contains("camera.difficulty"), "{text}");
        assert!(!dir.path().join(RAW_DIR).exists());
    }
}
