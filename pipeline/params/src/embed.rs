//! The `[embed]` config table.

use unbolt_run::{ParamError, ensure};
use unbolt_schemas::params;

use crate::device::DeviceChoice;

params! {
    /// The `[embed]` config table.
    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    pub struct EmbedParams {
        /// Images per forward pass.
        pub batch_size: usize = 256,
        /// auto, cpu or cuda.
        pub device: DeviceChoice = DeviceChoice::Auto,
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
