//! The `[imitate]` config table: the behaviour-cloning baseline, a network trained on the
//! same demonstrations to map the current image (and the primitive just run) straight to
//! the expert's next primitive, with no symbols, operators or planner.

use unbolt_run::ParamError;
use unbolt_schemas::{Valid, params};

use crate::arch::{ArchParams, Preset};
use crate::device::DeviceChoice;
use crate::train::JitterParams;

params! {
    /// The `[imitate]` config table.
    #[derive(Debug, Clone, PartialEq)]
    pub struct ImitateParams in "imitate" {
        /// The encoder's architecture preset (the VAE's encoder family: header, residual modules
        /// with CBAM, pooling, the fully connected residual module).
        pub preset: Preset = Preset::Small,
        /// Epochs. Against 10, 20 kept the same success within the spread of three
        /// demonstration sets and took fewer unnecessary primitives on each
        /// (docs/experiments/2026-12-25-behaviour-cloning.md).
        pub epochs: u32 = 20; valid: Valid::AtLeast(1.0),
        /// Examples (image, primitive just run → next primitive) per batch; batch norm needs
        /// more than one.
        pub batch_size: usize = 24; valid: Valid::AtLeast(2.0),
        /// Adam's learning rate.
        pub learning_rate: f64 = 1e-3; valid: Valid::Positive,
        /// Units of the head's hidden layer (after the encoder's features and the primitive
        /// just run).
        pub hidden: usize = 64; valid: Valid::AtLeast(1.0),
        /// Feed the primitive just run to the head beside the image (false: the image alone).
        pub previous_primitive: bool = true,
        /// Share of episodes held out for validation (their accuracy is reported per epoch).
        pub validation_fraction: f64 = 0.1; valid: Valid::From(0.0, 1.0),
        /// What is varied in each training image, as for the VAE: colour jitter (torchvision's
        /// ColorJitter) and mirroring.
        pub jitter: JitterParams = JitterParams::default(),
        /// Seed of initialisation, sampling and jitter.
        pub seed: u64 = 0,
        /// auto, cpu or cuda.
        pub device: DeviceChoice = DeviceChoice::Auto,
    }
}

impl ImitateParams {
    /// The encoder's architecture.
    pub fn arch(&self) -> ArchParams {
        ArchParams::preset(self.preset)
    }

    /// Validates everything before any work; the error names the config key.
    pub fn check(&self) -> Result<(), ParamError> {
        self.check_declared()?;
        self.jitter
            .check_declared()
            .map_err(|e| ParamError::new(e.key.replacen("train.", "imitate.", 1), e.reason))?;
        self.arch()
            .check()
            .map(|_| ())
            .map_err(|e| ParamError::new(format!("imitate.{}", e.key), e.reason))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_defaults_pass_and_a_bad_value_is_named() {
        ImitateParams::default().check().unwrap();
        let p = ImitateParams {
            epochs: 0,
            ..ImitateParams::default()
        };
        assert_eq!(p.check().unwrap_err().key, "imitate.epochs");
        let mut p = ImitateParams::default();
        p.jitter.contrast = 2.0;
        assert_eq!(p.check().unwrap_err().key, "imitate.jitter.contrast");
    }
}
