//! Model directories and per-epoch checkpoints: weights as safetensors with the config
//! and the training log beside them, each checkpoint written whole into a temporary
//! directory and renamed into place, the last few kept, and `latest.json` naming the one
//! to resume from.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use tch::nn;
use unbolt_run::{ArtifactError, write_atomic};
use unbolt_schemas::{ImagePrep, TrainLogRow, read_rows};

use crate::LearnError;
use crate::train::TrainParams;

/// The weights file inside a model or checkpoint directory.
pub const WEIGHTS_FILE: &str = "vae.safetensors";
/// The config file beside the weights.
pub const CONFIG_FILE: &str = "config.json";
/// The training log beside the weights.
pub const LOG_FILE: &str = "training_log.parquet";
/// The record of the latest checkpoint, in the checkpoint directory.
const LATEST_FILE: &str = "latest.json";

/// Checkpoints kept on disk: the latest, and one more in case it is damaged.
pub const KEPT_CHECKPOINTS: u32 = 2;

/// What a model directory holds: the weights, the config that made them, and the log of
/// the epochs so far.
pub(crate) struct ModelFiles<'a> {
    /// The weights.
    pub(crate) vs: &'a nn::VarStore,
    /// The config.
    pub(crate) params: &'a TrainParams,
    /// One row before training and one per epoch.
    pub(crate) log: &'a [TrainLogRow],
    /// What the weights were trained on.
    pub(crate) data: &'a DataRecord,
}

/// What a model was trained on, recorded in its `config.json` as `data`: the content
/// hashes of the stage's inputs (images, classes, class relations) and the image
/// preparation ingest applied to those images, which grounding must apply to camera
/// images (`ingest.image` of the ingest stage's record, null when it has none).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DataRecord {
    /// Input path → content hash.
    pub inputs: BTreeMap<String, String>,
    /// `ingest.image` as the dataset was made with (none when the run directory had no
    /// ingest record, as in tests that write the tables directly).
    pub image: Option<ImagePrep>,
}

impl ModelFiles<'_> {
    /// Writes weights, config and log into the existing directory `dir`.
    pub(crate) fn write(&self, dir: &Path) -> Result<(), LearnError> {
        let weights = dir.join(WEIGHTS_FILE);
        let variables = crate::memory_format::contiguous_variables(self.vs);
        tch::Tensor::write_safetensors(&variables, &weights).map_err(|source| {
            LearnError::SaveWeights {
                path: weights.clone(),
                source,
            }
        })?;
        let path = dir.join(CONFIG_FILE);
        let config = serde_json::json!({
            "train": self.params,
            "arch": self.params.arch(),
            "data": self.data,
        });
        unbolt_run::write_json(&path, &config)?;
        Ok(unbolt_run::write_table(&dir.join(LOG_FILE), self.log, ())?)
    }
}

/// The checkpoint record `latest.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct Latest {
    epoch: u32,
    dir: String,
    resume_key: serde_json::Value,
    /// The inputs' hashes the checkpoint was trained on (absent in older records).
    #[serde(default)]
    data: Option<BTreeMap<String, String>>,
}

/// Where training resumes: after `epoch`, with the log so far.
#[derive(Debug)]
pub(crate) struct Resumed {
    /// The last epoch the checkpoint holds.
    pub(crate) epoch: u32,
    /// Its training log.
    pub(crate) log: Vec<TrainLogRow>,
}

/// Writes a checkpoint after each epoch and finds the one to resume from.
pub(crate) struct Checkpointer {
    root: PathBuf,
    keep: u32,
    resume_key: serde_json::Value,
    data: BTreeMap<String, String>,
}

/// Removes a file or directory tree; one that is not there is fine.
fn remove_if_exists(path: &Path) -> std::io::Result<()> {
    let result = if path.is_dir() {
        std::fs::remove_dir_all(path)
    } else {
        std::fs::remove_file(path)
    };
    match result {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(e),
        _ => Ok(()),
    }
}

/// The environment variable that aborts the process at point N (1: the new checkpoint
/// written, 2: in place, 3: `latest.json` written) of its first checkpoint save, as a
/// kill there would (the fault-injection tests).
pub const FAULT_CHECKPOINT_STEP: &str = "UNBOLT_FAULT_CHECKPOINT_STEP";

fn fault_point(n: u32) {
    if std::env::var(FAULT_CHECKPOINT_STEP).is_ok_and(|v| v == n.to_string()) {
        eprintln!("{FAULT_CHECKPOINT_STEP}: aborting at checkpoint step {n}");
        std::process::abort();
    }
}

fn epoch_dir(epoch: u32) -> String {
    format!("epoch-{epoch:04}")
}

impl Checkpointer {
    /// Checkpoints of a run with `params` on the inputs with hashes `data`, under `root`,
    /// keeping [`KEPT_CHECKPOINTS`].
    pub(crate) fn new(
        root: PathBuf,
        params: &TrainParams,
        data: &BTreeMap<String, String>,
    ) -> Result<Self, LearnError> {
        let resume_key = params
            .resume_key()
            .map_err(|source| ArtifactError::Serialise {
                path: root.join(LATEST_FILE),
                source,
            })?;
        Ok(Self {
            root,
            keep: KEPT_CHECKPOINTS,
            resume_key,
            data: data.clone(),
        })
    }

    /// Writes the checkpoint of `epoch` (whole, or not at all), points `latest.json` at
    /// it, and removes the one that falls out of the last [`KEPT_CHECKPOINTS`].
    pub(crate) fn save(&self, files: &ModelFiles<'_>, epoch: u32) -> Result<(), LearnError> {
        let name = epoch_dir(epoch);
        let tmp = self
            .root
            .join(format!(".{name}.tmp-{}", std::process::id()));
        let dir = self.root.join(&name);
        remove_if_exists(&tmp).map_err(LearnError::io("removing", &tmp))?;
        std::fs::create_dir_all(&tmp).map_err(LearnError::io("creating", &tmp))?;
        if let Err(e) = files.write(&tmp) {
            // A checkpoint half written (a full disk) is no checkpoint: leave none.
            let _ = remove_if_exists(&tmp);
            return Err(e);
        }
        // The files are on disk before the checkpoint takes the place of any other.
        unbolt_run::sync_tree(&tmp)?;
        fault_point(1);
        // A checkpoint of the same epoch from an earlier run (a forced re-train) stays
        // complete until the new one has taken its place.
        unbolt_run::replace_dir(&tmp, &dir)?;
        fault_point(2);
        let latest = Latest {
            epoch,
            dir: name,
            resume_key: self.resume_key.clone(),
            data: Some(self.data.clone()),
        };
        let path = self.root.join(LATEST_FILE);
        let bytes =
            serde_json::to_vec_pretty(&latest).map_err(|source| ArtifactError::Serialise {
                path: path.clone(),
                source,
            })?;
        write_atomic(&path, &bytes)?;
        fault_point(3);
        if let Some(old) = epoch.checked_sub(self.keep) {
            let old = self.root.join(epoch_dir(old));
            // A checkpoint that cannot be removed costs disk space, not correctness.
            if let Err(e) = remove_if_exists(&old) {
                tracing::warn!(
                    "train: could not remove the old checkpoint {}: {e}",
                    old.display()
                );
            }
        }
        Ok(())
    }

    /// Loads the latest checkpoint into `vs` when there is one; it must have been made
    /// with the same config (all but the epochs) on the same data.
    pub(crate) fn resume(&self, vs: &mut nn::VarStore) -> Result<Option<Resumed>, LearnError> {
        let path = self.root.join(LATEST_FILE);
        let bytes = match std::fs::read(&path) {
            Ok(bytes) => bytes,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(source) => return Err(LearnError::Unreadable { path, source }),
        };
        let latest: Latest =
            serde_json::from_slice(&bytes).map_err(|source| LearnError::BadRecord {
                path: path.clone(),
                what: "not a checkpoint record",
                source,
            })?;
        if latest.resume_key != self.resume_key {
            return Err(LearnError::OtherConfig { path });
        }
        let changed = match &latest.data {
            None => "the checkpoint does not record its data".to_owned(),
            Some(data) => self
                .data
                .iter()
                .filter(|(input, hash)| data.get(*input) != Some(hash))
                .map(|(input, _)| input.clone())
                .collect::<Vec<_>>()
                .join(", "),
        };
        if !changed.is_empty() {
            return Err(LearnError::OtherData { path, changed });
        }
        let dir = self.root.join(&latest.dir);
        let weights = dir.join(WEIGHTS_FILE);
        if !weights.is_file() {
            return Err(LearnError::MissingCheckpoint {
                path,
                missing: weights,
            });
        }
        vs.load(&weights).map_err(|source| LearnError::BadWeights {
            path: weights.clone(),
            network: "this network",
            source,
        })?;
        let log = read_rows::<TrainLogRow>(&dir.join(LOG_FILE))?;
        Ok(Some(Resumed {
            epoch: latest.epoch,
            log,
        }))
    }
}
