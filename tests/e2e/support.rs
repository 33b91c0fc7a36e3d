//! Helpers shared by the end-to-end tests.

use std::path::{Path, PathBuf};

use assert_cmd::Command;

/// The built binary, with a clean log environment.
/// A network and clustering small enough for a test on two cores: one epoch of a few pairs,
/// a three-module encoder with four latent dimensions, k from 2 to 4.
pub const TINY_LEARNING: &str = "[train]\nepochs = 1\nbatch_size = 4\npairs_per_epoch = 8\nvalidation_fraction = 0.3\n[train.arch]\ninput_px = 64\nheader_channels = 4\nencoder_modules = 3\nencoder_downsamplings = 3\npool_kernel_px = 2\nlatent_dim = 4\ncbam_reduction = 4\n[cluster]\nk_min = 2\nk_max = 4\n[cluster.gmm]\nreg_covariance = 0.01\n";

pub fn unbolt() -> Command {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_unbolt"));
    cmd.env_remove("RUST_LOG");
    cmd
}

/// `unbolt --run-dir DIR …`.
pub fn unbolt_in(run_dir: &Path) -> Command {
    let mut cmd = unbolt();
    cmd.arg("--run-dir").arg(run_dir);
    cmd
}

/// The repository's root.
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// A Python interpreter that has the independent MCAP readers (`mcap`,
/// `mcap-ros2-support`): `$UNBOLT_PYTHON` when set (CI sets it, and then the check is
/// required), else `python3` if it has them, else none.
pub fn interop_python() -> Option<String> {
    if let Ok(python) = std::env::var("UNBOLT_PYTHON") {
        return Some(python);
    }
    let ok = std::process::Command::new("python3")
        .args(["-c", "import mcap, mcap_ros2"])
        .output()
        .is_ok_and(|o| o.status.success());
    ok.then(|| "python3".to_owned())
}

/// The `rerun` binary (from the PyPI rerun-sdk 0.36.3 wheel) for checking Rerun's MCAP
/// import: `$UNBOLT_RERUN` when set (CI), else `rerun` on PATH, else none.
pub fn rerun_binary() -> Option<String> {
    if let Ok(rerun) = std::env::var("UNBOLT_RERUN") {
        return Some(rerun);
    }
    let ok = std::process::Command::new("rerun")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    ok.then(|| "rerun".to_owned())
}

/// What an .rrd holds, read back with rerun's dataframe API: the recording's entity
/// paths, its timelines, and per entity the number of distinct `step` values it has
/// data at.
pub struct RrdSummary {
    /// Entity paths.
    pub entities: std::collections::BTreeSet<String>,
    /// Timeline names.
    pub timelines: std::collections::BTreeSet<String>,
    /// Entity path → distinct values of the counted timeline with data.
    pub steps: std::collections::BTreeMap<String, u64>,
}

/// Reads an .rrd's recording store, counting rows on the `step` timeline.
pub fn read_rrd(path: &Path) -> RrdSummary {
    read_rrd_on(path, "step")
}

/// Reads an .rrd's recording store, counting rows on `timeline`.
pub fn read_rrd_on(path: &Path, timeline: &'static str) -> RrdSummary {
    use rerun::dataframe::{ChunkStoreConfig, EntityPathFilter, QueryEngine, QueryExpression};
    let engines = QueryEngine::from_rrd_filepath(&ChunkStoreConfig::DEFAULT, path).unwrap();
    let (_, engine) = engines
        .into_iter()
        .find(|(id, _)| id.is_recording())
        .expect("a recording store");
    let filter = EntityPathFilter::parse_forgiving("+ /**");
    let entities: Vec<rerun::EntityPath> = engine.iter_entity_paths_sorted(&filter).collect();
    let timelines = engine
        .schema()
        .indices
        .iter()
        .map(|i| i.timeline_name().as_str().to_owned())
        .collect();
    let steps = entities
        .iter()
        .map(|e| {
            let q = QueryExpression {
                view_contents: Some([(e.clone(), None)].into_iter().collect()),
                filtered_index: Some(timeline.into()),
                ..Default::default()
            };
            (e.to_string(), engine.query(q).num_rows())
        })
        .collect();
    RrdSummary {
        entities: entities.iter().map(|e| e.to_string()).collect(),
        timelines,
        steps,
    }
}
