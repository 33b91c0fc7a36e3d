//! The augmented VAE network (paper §4.2, Appendix A, Table 3): a conv header, residual
//! attention modules (two conv blocks + CBAM, a one-conv skip, stride-2 downsampling),
//! an average pool, an FC residual module, μ and log σ² heads; the decoder mirrors it
//! with residual modules without attention and transposed-conv upsampling.

use tch::nn;
use tch::{Kind, Tensor};

use crate::LearnError;
use unbolt_params::{ArchParams, Shapes};

/// Conv 3×3 (stride 1, padding 1) → batch norm → ReLU.
#[derive(Debug)]
struct ConvBlock {
    conv: nn::Conv2D,
    bn: nn::BatchNorm,
}

impl ConvBlock {
    fn new(p: nn::Path<'_>, c_in: i64, c_out: i64, kernel: i64, stride: i64) -> Self {
        let cfg = nn::ConvConfig {
            stride,
            padding: kernel / 2,
            bias: false,
            ..Default::default()
        };
        Self {
            conv: nn::conv2d(&p / "conv", c_in, c_out, kernel, cfg),
            bn: nn::batch_norm2d(&p / "bn", c_out, Default::default()),
        }
    }

    fn forward_t(&self, x: &Tensor, train: bool) -> Tensor {
        x.apply(&self.conv).apply_t(&self.bn, train).relu()
    }
}

/// CBAM (Woo et al. 2018): channel attention from average- and max-pooled features
/// through a shared MLP, then spatial attention from a 7×7 conv over channel mean and max.
#[derive(Debug)]
struct Cbam {
    fc1: nn::Linear,
    fc2: nn::Linear,
    spatial: nn::Conv2D,
}

impl Cbam {
    fn new(p: nn::Path<'_>, channels: i64, reduction: i64) -> Self {
        let hidden = (channels / reduction).max(1);
        Self {
            fc1: nn::linear(&p / "fc1", channels, hidden, Default::default()),
            fc2: nn::linear(&p / "fc2", hidden, channels, Default::default()),
            spatial: nn::conv2d(
                &p / "spatial",
                2,
                1,
                7,
                nn::ConvConfig {
                    padding: 3,
                    ..Default::default()
                },
            ),
        }
    }

    fn forward(&self, x: &Tensor) -> Tensor {
        let (n, c) = (x.size()[0], x.size()[1]);
        let mlp = |v: Tensor| v.apply(&self.fc1).relu().apply(&self.fc2);
        let avg = x.mean_dim(&[2i64, 3][..], false, Kind::Float);
        let max = x.amax(&[2i64, 3][..], false);
        let channel = (mlp(avg) + mlp(max)).sigmoid().view([n, c, 1, 1]);
        let x = x * channel;
        let mean = x.mean_dim(&[1i64][..], true, Kind::Float);
        let max = x.amax(&[1i64][..], true);
        let spatial = Tensor::cat(&[mean, max], 1).apply(&self.spatial).sigmoid();
        x * spatial
    }
}

/// How a residual module changes the spatial size.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Resample {
    Keep,
    Down,
    Up,
}

/// A residual module: two conv blocks (+ CBAM in the encoder) beside a one-conv skip,
/// summed, then a stride-2 conv (encoder) or a transposed conv (decoder).
#[derive(Debug)]
struct ResidualModule {
    a: ConvBlock,
    b: ConvBlock,
    skip: ConvBlock,
    cbam: Option<Cbam>,
    down: Option<ConvBlock>,
    up: Option<(nn::ConvTranspose2D, nn::BatchNorm)>,
}

impl ResidualModule {
    fn new(
        p: nn::Path<'_>,
        c_in: i64,
        c_out: i64,
        attention: Option<i64>,
        resample: Resample,
    ) -> Self {
        Self {
            a: ConvBlock::new(&p / "a", c_in, c_out, 3, 1),
            b: ConvBlock::new(&p / "b", c_out, c_out, 3, 1),
            skip: ConvBlock::new(&p / "skip", c_in, c_out, 1, 1),
            cbam: attention.map(|r| Cbam::new(&p / "cbam", c_out, r)),
            down: (resample == Resample::Down)
                .then(|| ConvBlock::new(&p / "down", c_out, c_out, 3, 2)),
            up: (resample == Resample::Up).then(|| {
                let cfg = nn::ConvTransposeConfig {
                    stride: 2,
                    padding: 1,
                    bias: false,
                    ..Default::default()
                };
                (
                    nn::conv_transpose2d(&p / "up", c_out, c_out, 4, cfg),
                    nn::batch_norm2d(&p / "up_bn", c_out, Default::default()),
                )
            }),
        }
    }

    fn forward_t(&self, x: &Tensor, train: bool) -> Tensor {
        let mut r = self.b.forward_t(&self.a.forward_t(x, train), train);
        if let Some(cbam) = &self.cbam {
            r = cbam.forward(&r);
        }
        let y = r + self.skip.forward_t(x, train);
        match (&self.down, &self.up) {
            (Some(down), _) => down.forward_t(&y, train),
            (None, Some((up, bn))) => y.apply(up).apply_t(bn, train).relu(),
            (None, None) => y,
        }
    }
}

/// The FC residual module: two FC blocks beside a one-FC skip, summed; width unchanged.
#[derive(Debug)]
struct FcResidual {
    a: nn::Linear,
    b: nn::Linear,
    skip: nn::Linear,
    bn_a: nn::BatchNorm,
    bn_b: nn::BatchNorm,
}

impl FcResidual {
    fn new(p: nn::Path<'_>, dim: i64) -> Self {
        Self {
            a: nn::linear(&p / "a", dim, dim, Default::default()),
            b: nn::linear(&p / "b", dim, dim, Default::default()),
            skip: nn::linear(&p / "skip", dim, dim, Default::default()),
            bn_a: nn::batch_norm1d(&p / "bn_a", dim, Default::default()),
            bn_b: nn::batch_norm1d(&p / "bn_b", dim, Default::default()),
        }
    }

    fn forward_t(&self, x: &Tensor, train: bool) -> Tensor {
        let r = x
            .apply(&self.a)
            .apply_t(&self.bn_a, train)
            .relu()
            .apply(&self.b)
            .apply_t(&self.bn_b, train)
            .relu();
        (r + x.apply(&self.skip)).relu()
    }
}

/// What one forward pass gives.
#[derive(Debug)]
pub struct VaeOutput {
    /// Reconstruction in [0, 1], the input's shape.
    pub recon: Tensor,
    /// Posterior mean.
    pub mu: Tensor,
    /// Posterior log-variance.
    pub logvar: Tensor,
    /// The latent sample (μ outside training).
    pub z: Tensor,
}

impl VaeOutput {
    /// Every tensor as fp32 (a no-op for fp32 outputs; after a bf16 autocast pass, the
    /// cast that lets the loss run in fp32).
    pub fn to_float(self) -> Self {
        let f = |t: Tensor| {
            if t.kind() == Kind::Float {
                t
            } else {
                t.to_kind(Kind::Float)
            }
        };
        Self {
            recon: f(self.recon),
            mu: f(self.mu),
            logvar: f(self.logvar),
            z: f(self.z),
        }
    }
}

/// The encoder's trunk: the conv header, the residual attention modules, the average
/// pool and the FC residual module, up to the flat features the μ and log σ² heads read
/// (the behaviour-cloning policy reads them too).
#[derive(Debug)]
pub(crate) struct Encoder {
    header: nn::Conv2D,
    encoder: Vec<ResidualModule>,
    pool_kernel_px: i64,
    frm: FcResidual,
}

impl Encoder {
    /// Builds it under `p` (`header`, `encoder/<i>`, `fc/frm`) for a checked `arch`.
    pub(crate) fn new(p: &nn::Path<'_>, arch: &ArchParams, shapes: Shapes) -> Self {
        let conv = nn::ConvConfig {
            padding: 1,
            ..Default::default()
        };
        let header = nn::conv2d(p / "header", 3, arch.header_channels, 3, conv);
        let plain = arch.encoder_modules - arch.encoder_downsamplings;
        let mut channels = arch.header_channels;
        let mut encoder = Vec::with_capacity(arch.encoder_modules);
        for i in 0..arch.encoder_modules {
            let (c_out, resample) = if i < plain {
                (channels, Resample::Keep)
            } else {
                (channels * 2, Resample::Down)
            };
            encoder.push(ResidualModule::new(
                p / "encoder" / i,
                channels,
                c_out,
                Some(arch.cbam_reduction),
                resample,
            ));
            channels = c_out;
        }
        let frm = FcResidual::new(p / "fc" / "frm", shapes.flat_dim);
        Self {
            header,
            encoder,
            pool_kernel_px: arch.pool_kernel_px,
            frm,
        }
    }

    /// Images (N×3×H×W, values in [0, 1]) → features (N×flat_dim).
    pub(crate) fn forward_t(&self, x: &Tensor, train: bool) -> Tensor {
        let mut h = x.apply(&self.header);
        for m in &self.encoder {
            h = m.forward_t(&h, train);
        }
        let k = self.pool_kernel_px;
        let h = h
            .avg_pool2d([k, k], [k, k], [0, 0], false, true, None)
            .flatten(1, -1);
        self.frm.forward_t(&h, train)
    }
}

/// The augmented VAE.
#[derive(Debug)]
pub struct Vae {
    encoder: Encoder,
    mu: nn::Linear,
    logvar: nn::Linear,
    dec_fc: nn::Linear,
    decoder: Vec<ResidualModule>,
    out: nn::Conv2D,
    shapes: Shapes,
    input_px: i64,
}

impl Vae {
    /// Builds the network under `p` (validated first).
    pub fn new(p: &nn::Path<'_>, arch: &ArchParams) -> Result<Self, LearnError> {
        let shapes = arch.check()?;
        let conv = nn::ConvConfig {
            padding: 1,
            ..Default::default()
        };
        let encoder = Encoder::new(p, arch, shapes);
        let enc_p = p / "fc";
        let mu = nn::linear(
            &enc_p / "mu",
            shapes.flat_dim,
            arch.latent_dim,
            Default::default(),
        );
        let logvar = nn::linear(
            &enc_p / "logvar",
            shapes.flat_dim,
            arch.latent_dim,
            Default::default(),
        );
        let dec_flat = shapes.decoder_channels * shapes.decoder_start_px * shapes.decoder_start_px;
        let dec_fc = nn::linear(
            p / "decoder_fc",
            arch.latent_dim,
            dec_flat,
            Default::default(),
        );
        let mut channels = shapes.decoder_channels;
        let mut decoder = Vec::with_capacity(shapes.decoder_modules);
        for i in 0..shapes.decoder_modules {
            decoder.push(ResidualModule::new(
                p / "decoder" / i,
                channels,
                channels / 2,
                None,
                Resample::Up,
            ));
            channels /= 2;
        }
        let out = nn::conv2d(p / "out", channels, 3, 3, conv);
        Ok(Self {
            encoder,
            mu,
            logvar,
            dec_fc,
            decoder,
            out,
            shapes,
            input_px: arch.input_px,
        })
    }

    /// The worked-out shapes.
    pub fn shapes(&self) -> Shapes {
        self.shapes
    }

    /// The square input size it expects.
    pub fn input_px(&self) -> i64 {
        self.input_px
    }

    /// Images (N×3×H×W, values in [0, 1]) → (μ, log σ²).
    pub fn encode(&self, x: &Tensor, train: bool) -> (Tensor, Tensor) {
        let h = self.encoder.forward_t(x, train);
        (h.apply(&self.mu), h.apply(&self.logvar))
    }

    /// Latents (N×D) → reconstructions (N×3×H×W in [0, 1]).
    pub fn decode(&self, z: &Tensor, train: bool) -> Tensor {
        let s = self.shapes;
        let mut h = z.apply(&self.dec_fc).relu().view([
            -1,
            s.decoder_channels,
            s.decoder_start_px,
            s.decoder_start_px,
        ]);
        for m in &self.decoder {
            h = m.forward_t(&h, train);
        }
        h.apply(&self.out).sigmoid()
    }

    /// Encode, sample (the reparameterisation trick, in training only), decode.
    pub fn forward_t(&self, x: &Tensor, train: bool) -> VaeOutput {
        let (mu, logvar) = self.encode(x, train);
        let z = if train {
            &mu + Tensor::randn_like(&mu) * (&logvar * 0.5).exp()
        } else {
            mu.shallow_clone()
        };
        let recon = self.decode(&z, train);
        VaeOutput {
            recon,
            mu,
            logvar,
            z,
        }
    }
}

/// Both images of a batch of pairs through the network at `precision`, and their pair
/// loss, computed in fp32 from the outputs.
pub fn pair_pass(
    vae: &Vae,
    x1: &Tensor,
    x2: &Tensor,
    relation: &Tensor,
    loss: &crate::loss::LossParams,
    train: bool,
    precision: unbolt_params::Precision,
) -> Result<(crate::loss::LossTerms, VaeOutput, VaeOutput), LearnError> {
    use crate::loss::{Side, pair_loss};
    let (o1, o2) = crate::autocast::at_precision(precision, x1.device(), || {
        (vae.forward_t(x1, train), vae.forward_t(x2, train))
    })?;
    let (o1, o2) = (o1.to_float(), o2.to_float());
    let terms = pair_loss(
        &Side {
            x: x1,
            recon: &o1.recon,
            mu: &o1.mu,
            logvar: &o1.logvar,
        },
        &Side {
            x: x2,
            recon: &o2.recon,
            mu: &o2.mu,
            logvar: &o2.logvar,
        },
        relation,
        loss,
    );
    Ok((terms, o1, o2))
}

#[cfg(test)]
mod tests {
    use super::*;
    use unbolt_params::Preset;

    fn output_shapes(preset: Preset, batch: i64) {
        let _rng = crate::tch_rng_lock();
        tch::manual_seed(0);
        let vs = nn::VarStore::new(tch::Device::Cpu);
        let arch = ArchParams::preset(preset);
        let vae = Vae::new(&vs.root(), &arch).unwrap();
        let px = arch.input_px;
        let x = Tensor::rand([batch, 3, px, px], (Kind::Float, tch::Device::Cpu));
        let out = tch::no_grad(|| vae.forward_t(&x, false));
        assert_eq!(out.recon.size(), [batch, 3, px, px]);
        assert_eq!(out.mu.size(), [batch, arch.latent_dim]);
        assert_eq!(out.logvar.size(), [batch, arch.latent_dim]);
        assert_eq!(out.z.size(), [batch, arch.latent_dim]);
        // Outside training the latent is μ itself, not a sample around it.
        assert!(out.z.equal(&out.mu), "z is not μ outside training");
        // (The reconstruction is a sigmoid's output, in [0, 1] by construction: what can
        // go wrong is a NaN or an infinity on the way there.)
        assert_eq!(out.recon.isfinite().all().int64_value(&[]), 1);
        assert_eq!(out.mu.isfinite().all().int64_value(&[]), 1);
    }

    #[test]
    fn small_preset_shapes() {
        output_shapes(Preset::Small, 3);
    }

    #[test]
    fn paper_preset_shapes() {
        output_shapes(Preset::Paper, 2);
    }

    #[test]
    fn same_seed_same_network_and_output_on_cpu() {
        let _rng = crate::tch_rng_lock();
        let run = || {
            tch::manual_seed(11);
            let vs = nn::VarStore::new(tch::Device::Cpu);
            let vae = Vae::new(&vs.root(), &ArchParams::preset(Preset::Small)).unwrap();
            let x = Tensor::rand([2, 3, 64, 64], (Kind::Float, tch::Device::Cpu));
            let out = vae.forward_t(&x, true);
            (out.mu, out.recon)
        };
        let (a, b) = (run(), run());
        assert!(a.0.equal(&b.0) && a.1.equal(&b.1));
    }
}
