//! The `[embed]` config table.

use serde::{Deserialize, Serialize};
use unbolt_run::{ParamError, ensure};

use crate::device::DeviceChoice;

/// The `[embed]` config table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EmbedParams {
    /// Images per forward pass. Default 256.
    pub batch_size: usize,
    /// auto, cpu or cuda. Default auto.
    pub device: DeviceChoice,
}

impl Default for EmbedParams {
    fn default() -> Self {
        Self {
            batch_size: 256,
            device: DeviceChoice::Auto,
        }
    }
}

impl EmbedParams {
    /// Validates the values; the error names the config key.
    pub fn check(&self) -> Result<(), ParamError> {
        ensure(self.batch_size > 0, "embed.batch_size", || {
            "must be at least 1".into()
        })
    }
}
