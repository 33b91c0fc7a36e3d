//! The record each stage leaves beside its outputs: what ran, on what, with which
//! config, producing what, and how long it took.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::RunError;

/// One stage's manifest, stored as `manifests/<stage>.json` in the run directory.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// The stage's name, e.g. "simulate".
    pub stage: String,
    /// The version of the stage's output format and logic; a change forces a re-run.
    pub stage_version: u32,
    /// The version of unbolt that ran it.
    pub unbolt_version: String,
    /// The identity of the code that ran it (a hash of the build's sources); a stage is
    /// up to date only for the same build. Empty in manifests of older versions.
    #[serde(default)]
    pub build: String,
    /// The stage's resolved configuration (defaults filled in).
    pub config: serde_json::Value,
    /// Input path → content hash.
    pub inputs: BTreeMap<String, String>,
    /// Output path (relative to the run directory) → content hash.
    pub outputs: BTreeMap<String, String>,
    /// When the stage started, seconds since the Unix epoch.
    pub started_unix_secs: u64,
    /// How long the stage ran, in seconds.
    pub duration_secs: f64,
    /// What the stage reports of its own work (counts, rates).
    pub summary: serde_json::Value,
}

impl Manifest {
    /// Reads a manifest; `Ok(None)` when there is none.
    pub fn load(path: &Path) -> Result<Option<Self>, RunError> {
        let bytes = match std::fs::read(path) {
            Ok(b) => b,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(RunError::io("reading", path, e)),
        };
        serde_json::from_slice(&bytes)
            .map(Some)
            .map_err(|source| RunError::Manifest {
                path: path.to_path_buf(),
                source,
            })
    }

    /// Writes the manifest atomically, as pretty JSON.
    pub fn save(&self, path: &Path) -> Result<(), RunError> {
        let mut json = serde_json::to_vec_pretty(self).map_err(|source| RunError::Manifest {
            path: path.to_path_buf(),
            source,
        })?;
        json.push(b'\n');
        crate::write_atomic(path, &json)?;
        Ok(())
    }
}
