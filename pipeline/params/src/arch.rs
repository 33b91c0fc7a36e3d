//! The augmented VAE's architecture values (paper Table 3) as config, with presets and a
//! check that works out every layer's shape before a network is built, so a size that
//! does not fit is a clear error rather than a libtorch shape panic.

use serde::{Deserialize, Serialize};
use unbolt_run::ParamError;

/// Named architecture presets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Preset {
    /// The CPU default: 64×64 input, same structure as `paper`.
    #[default]
    Small,
    /// The paper's Table 3: 256×256 input, 6 encoder and 7 decoder modules.
    Paper,
}

unbolt_schemas::vocabulary!(Preset {
    Small => "small": "64×64 input, for the CPU",
    Paper => "paper": "the paper's 256×256 network",
});

/// Architecture values (the `[train.arch]` config table).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ArchParams {
    /// Square input size in pixels. Small 64, paper 256.
    pub input_px: i64,
    /// Channels of the conv header (C8 in the paper). Both presets: 8.
    pub header_channels: i64,
    /// Residual attention modules in the encoder. Small 5, paper 6.
    pub encoder_modules: usize,
    /// How many of them downsample by 2 (the last ones; each doubles the channels).
    /// Small 4, paper 5 (256 → 8 px, 8 → 256 channels).
    pub encoder_downsamplings: usize,
    /// Kernel (and stride) of the average pool after the encoder. Small 2, paper 3
    /// (8 → 2 px).
    pub pool_kernel_px: i64,
    /// Latent dimension (μ and log σ²). Both presets: 64.
    pub latent_dim: i64,
    /// Channel reduction of CBAM's channel-attention MLP. Both presets: 8.
    pub cbam_reduction: i64,
}

impl Default for ArchParams {
    fn default() -> Self {
        Self::preset(Preset::Small)
    }
}

/// Every shape the network has, worked out by [`ArchParams::check`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shapes {
    /// Channels after the encoder modules.
    pub encoder_channels: i64,
    /// Spatial size after the encoder modules.
    pub encoder_px: i64,
    /// Spatial size after the average pool.
    pub pooled_px: i64,
    /// Length of the flattened encoder output (the FC residual module's width).
    pub flat_dim: i64,
    /// Upsampling modules in the decoder (from 2×2 to the input size).
    pub decoder_modules: usize,
    /// Channels after the decoder's unflatten (halved by each decoder module).
    pub decoder_channels: i64,
    /// Spatial size after the decoder's unflatten.
    pub decoder_start_px: i64,
}

/// The decoder starts from a 2×2 map, as in the paper.
const DECODER_START_PX: i64 = 2;

impl ArchParams {
    /// The values of a preset.
    pub fn preset(preset: Preset) -> Self {
        match preset {
            Preset::Small => Self {
                input_px: 64,
                header_channels: 8,
                encoder_modules: 5,
                encoder_downsamplings: 4,
                pool_kernel_px: 2,
                latent_dim: 64,
                cbam_reduction: 8,
            },
            Preset::Paper => Self {
                input_px: 256,
                header_channels: 8,
                encoder_modules: 6,
                encoder_downsamplings: 5,
                pool_kernel_px: 3,
                latent_dim: 64,
                cbam_reduction: 8,
            },
        }
    }

    /// Validates the values and works out every shape; the error names the key inside
    /// `[train.arch]` (`arch.input_px`).
    pub fn check(&self) -> Result<Shapes, ParamError> {
        let bad = |name: &'static str, reason: String| Err(ParamError::new(name, reason));
        if self.header_channels < 1
            || self.latent_dim < 1
            || self.cbam_reduction < 1
            || self.pool_kernel_px < 1
        {
            return bad(
                "arch",
                "header_channels, latent_dim, cbam_reduction and pool_kernel_px must be at least 1"
                    .into(),
            );
        }
        if self.encoder_modules == 0 || self.encoder_downsamplings > self.encoder_modules {
            return bad(
                "arch.encoder_downsamplings",
                format!(
                    "must be at most encoder_modules ({}), which must be at least 1",
                    self.encoder_modules
                ),
            );
        }
        let scale = 1i64
            .checked_shl(self.encoder_downsamplings as u32)
            .unwrap_or(i64::MAX);
        if self.input_px < 8 || self.input_px % scale != 0 {
            return bad(
                "arch.input_px",
                format!(
                    "{} px cannot be halved {} times",
                    self.input_px, self.encoder_downsamplings
                ),
            );
        }
        let encoder_px = self.input_px / scale;
        if encoder_px < self.pool_kernel_px {
            return bad(
                "arch.pool_kernel_px",
                format!(
                    "the encoder's {encoder_px}×{encoder_px} output is smaller than the {0}×{0} pool",
                    self.pool_kernel_px
                ),
            );
        }
        let pooled_px = (encoder_px - self.pool_kernel_px) / self.pool_kernel_px + 1;
        let encoder_channels = self.header_channels * scale;
        let ratio = self.input_px / DECODER_START_PX;
        if self.input_px % DECODER_START_PX != 0 || ratio & (ratio - 1) != 0 {
            return bad(
                "arch.input_px",
                format!(
                    "{} px is not 2×2 doubled a whole number of times (use a power of two)",
                    self.input_px
                ),
            );
        }
        let decoder_modules = ratio.trailing_zeros() as usize;
        let decoder_channels = self.header_channels << decoder_modules;
        if decoder_channels > 8192 || encoder_channels > 8192 {
            return bad(
                "arch",
                format!(
                    "channel counts grow to {}; keep them at most 8192",
                    decoder_channels.max(encoder_channels)
                ),
            );
        }
        Ok(Shapes {
            encoder_channels,
            encoder_px,
            pooled_px,
            flat_dim: encoder_channels * pooled_px * pooled_px,
            decoder_modules,
            decoder_channels,
            decoder_start_px: DECODER_START_PX,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_paper_preset_has_table_3_shapes() {
        let s = ArchParams::preset(Preset::Paper).check().unwrap();
        assert_eq!((s.encoder_channels, s.encoder_px), (256, 8));
        assert_eq!(s.pooled_px, 2);
        assert_eq!(s.flat_dim, 1024);
        assert_eq!(s.decoder_modules, 7);
        assert_eq!(
            s.decoder_channels * s.decoder_start_px * s.decoder_start_px,
            4096
        );
    }

    #[test]
    fn sizes_that_do_not_fit_are_named() {
        let key = |f: fn(&mut ArchParams)| {
            let mut a = ArchParams::preset(Preset::Small);
            f(&mut a);
            a.check().unwrap_err().key
        };
        assert_eq!(key(|a| a.input_px = 48), "arch.input_px");
        assert_eq!(key(|a| a.input_px = 96), "arch.input_px");
        assert_eq!(key(|a| a.pool_kernel_px = 5), "arch.pool_kernel_px");
        assert_eq!(
            key(|a| a.encoder_downsamplings = 9),
            "arch.encoder_downsamplings"
        );
        assert_eq!(key(|a| a.latent_dim = 0), "arch");
    }
}
