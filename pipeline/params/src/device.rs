//! Which libtorch device a stage asks for (resolved by unbolt-learn's `select_device`).

use serde::{Deserialize, Serialize};

/// Which device to run on.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DeviceChoice {
    /// CUDA when a device is there, else the CPU.
    #[default]
    Auto,
    /// The CPU.
    Cpu,
    /// The first CUDA device; an error when there is none.
    Cuda,
}

unbolt_schemas::vocabulary!(DeviceChoice {
    Auto => "auto": "CUDA when available, else the CPU",
    Cpu => "cpu": "the CPU",
    Cuda => "cuda": "the first CUDA device (an error when there is none)",
});
