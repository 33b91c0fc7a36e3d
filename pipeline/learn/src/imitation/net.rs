//! The behaviour-cloning network: the VAE's encoder trunk (the same family: header,
//! residual attention modules, pooling, the FC residual module), then a head that reads
//! its features beside the primitive just run (one-hot) and scores every primitive as
//! the next one.

use tch::{Tensor, nn};
use unbolt_params::ArchParams;
use unbolt_schemas::Primitive;

use crate::LearnError;
use crate::model::Encoder;

/// The primitives the network scores, in this order (its output's columns).
pub const CLASSES: [Primitive; 5] = Primitive::ALL;

/// A class's index.
pub fn class_of(p: Primitive) -> i64 {
    CLASSES.iter().position(|c| *c == p).unwrap_or(0) as i64
}

/// Image and primitive just run → scores of the next primitive.
#[derive(Debug)]
pub struct ImitationNet {
    encoder: Encoder,
    features: nn::Linear,
    hidden: nn::Linear,
    out: nn::Linear,
    previous_primitive: bool,
}

impl ImitationNet {
    /// Builds it under `p`; `hidden` units in the head; `previous_primitive` feeds the
    /// primitive just run to the head (else zeros).
    pub fn new(
        p: &nn::Path<'_>,
        arch: &ArchParams,
        hidden: i64,
        previous_primitive: bool,
    ) -> Result<Self, LearnError> {
        let shapes = arch.check()?;
        let encoder = Encoder::new(p, arch, shapes);
        let features = nn::linear(
            p / "head" / "features",
            shapes.flat_dim,
            hidden,
            Default::default(),
        );
        let classes = CLASSES.len() as i64;
        let hidden_layer = nn::linear(
            p / "head" / "hidden",
            hidden + classes,
            hidden,
            Default::default(),
        );
        let out = nn::linear(p / "head" / "out", hidden, classes, Default::default());
        Ok(Self {
            encoder,
            features,
            hidden: hidden_layer,
            out,
            previous_primitive,
        })
    }

    /// Images (N×3×H×W in [0, 1]) and the primitive just run (N×5 one-hot) → logits
    /// (N×5).
    pub fn forward_t(&self, x: &Tensor, previous: &Tensor, train: bool) -> Tensor {
        let h = self
            .encoder
            .forward_t(x, train)
            .apply(&self.features)
            .relu();
        let previous = if self.previous_primitive {
            previous.shallow_clone()
        } else {
            previous.zeros_like()
        };
        Tensor::cat(&[h, previous], 1)
            .apply(&self.hidden)
            .relu()
            .apply(&self.out)
    }
}

/// The one-hot rows of `previous` (a zero row for none) on `device`.
pub fn one_hot(previous: &[Option<Primitive>], device: tch::Device) -> Tensor {
    let classes = CLASSES.len();
    let mut v = vec![0f32; previous.len() * classes];
    for (row, p) in previous.iter().enumerate() {
        if let Some(p) = p {
            v[row * classes + class_of(*p) as usize] = 1.0;
        }
    }
    Tensor::from_slice(&v)
        .view([previous.len() as i64, classes as i64])
        .to_device(device)
}
