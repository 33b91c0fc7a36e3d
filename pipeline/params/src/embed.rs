//! The `[embed]` config table.

use unbolt_run::ParamError;
use unbolt_schemas::{Valid, params};

use crate::device::DeviceChoice;

params! {
    /// The `[embed]` config table.
    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    pub struct EmbedParams in "embed" {
        /// Images per forward pass.
        pub batch_size: usize = 256; valid: Valid::AtLeast(1.0),
        /// auto, cpu or cuda.
        pub device: DeviceChoice = DeviceChoice::Auto,
    }
}

impl EmbedParams {
    /// Validates the values; the error names the config key.
    pub fn check(&self) -> Result<(), ParamError> {
        Ok(self.check_declared()?)
    }
}
