//! The augmented VAE: network, training and embedding (the only crate that links libtorch).

mod device;

pub use device::{DeviceChoice, LearnError, select_device};
