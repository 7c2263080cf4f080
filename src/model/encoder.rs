//! Coordinate-aware encoders: an MLP per object reads that object's channel
//! and gives the parameters of its coordinate's distribution, a von Mises
//! for an angle, a Gaussian for a position.
use crate::model::distributions::{Gaussian, VonMises};
use crate::model::init::InitRng;
use crate::model::nets::{Act, Init, Mlp};
use crate::model::spatial::Pose;
use crate::model::PositionMean;
use crate::system::CoordKind;
use burn::module::Module;
use burn::tensor::activation::softplus;
use burn::tensor::{Device, Tensor};
use rand::Rng;

/// Encoder of one coordinate from one image channel flattened to [B, H*W]:
/// `pixels -> hidden -> hidden -> 3` (alpha, beta, kappa) for an angle or
/// `-> 2` (mean, variance) for a position, ELU (the reference's encoder).
#[derive(Module, Debug)]
pub struct CoordEncoder {
    net: Mlp,
    #[module(skip)]
    kind: CoordKind,
    #[module(skip)]
    position_mean: PositionMean,
}

/// What an encoder says about one coordinate over a batch.
// One tensor handle more in one variant; codes are few and short-lived.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
pub enum Code {
    /// A von Mises on S^1.
    Angle {
        /// Unnormalised (alpha, beta), [B, 2] (its norm is regularised toward 1).
        raw: Tensor<2>,
        /// Mean direction (cos, sin), [B, 2], unit length.
        mean: Tensor<2>,
        /// Concentration, [B, 1], >= 1.
        kappa: Tensor<2>,
    },
    /// A Gaussian on the line.
    Position {
        /// Mean (normalised image units: tanh(.) in (-1, 1), or the output
        /// itself with [`PositionMean::Linear`]), [B, 1].
        mean: Tensor<2>,
        /// Variance exp(.) + 1e-4, [B, 1].
        var: Tensor<2>,
    },
}

impl CoordEncoder {
    /// An encoder of a `kind` coordinate from `pixels` inputs.
    pub fn new(
        kind: CoordKind,
        position_mean: PositionMean,
        pixels: usize,
        hidden: usize,
        rng: &mut InitRng,
        device: &Device,
    ) -> Self {
        Self {
            net: Mlp::new(
                &[pixels, hidden, hidden, code_width(kind)],
                Act::Elu,
                false,
                Init::Default,
                rng,
                device,
            ),
            kind,
            position_mean,
        }
    }

    /// Encodes data frames [B, H*W] (no gradient flows to them, so the first
    /// layer may skip their zeros).
    pub fn forward(&self, x: Tensor<2>) -> Code {
        self.code(self.net.forward_data(x))
    }

    /// Encodes the attention windows of data frames [B, h*w] at `pose`.
    pub fn forward_window(&self, images: Tensor<2>, pose: &Pose, size: (usize, usize)) -> Code {
        self.code(self.net.forward_window(images, pose, size))
    }

    /// The code from the network's output.
    fn code(&self, out: Tensor<2>) -> Code {
        code_of(self.kind, self.position_mean, out)
    }
}

/// Outputs per coordinate of an encoder: (alpha, beta, kappa) or (mean, var).
pub fn code_width(kind: CoordKind) -> usize {
    match kind {
        CoordKind::Angle => 3,
        CoordKind::Position => 2,
    }
}

/// The code of a `kind` coordinate from the [B, code_width] outputs of a net.
pub fn code_of(kind: CoordKind, position_mean: PositionMean, out: Tensor<2>) -> Code {
    match kind {
        CoordKind::Angle => {
            let raw = out.clone().narrow(1, 0, 2);
            let norm = raw.clone().powi_scalar(2).sum_dim(1).sqrt();
            let mean = raw.clone().div(norm.clamp_min(1e-6));
            let kappa = softplus(out.narrow(1, 2, 1), 1.0).add_scalar(1.0);
            Code::Angle { raw, mean, kappa }
        }
        CoordKind::Position => {
            let mean = out.clone().narrow(1, 0, 1);
            Code::Position {
                mean: match position_mean {
                    PositionMean::Tanh => mean.tanh(),
                    PositionMean::Linear => mean,
                },
                var: out.narrow(1, 1, 1).exp().add_scalar(1e-4),
            }
        }
    }
}

impl Code {
    /// The mean in the embedding: (cos, sin) [B, 2] or r [B, 1].
    pub fn mean_embedding(&self) -> Tensor<2> {
        match self {
            Code::Angle { mean, .. } | Code::Position { mean, .. } => mean.clone(),
        }
    }

    /// The mean as a coordinate: the angle (atan2) or the position, [B, 1].
    pub fn mean_coordinate(&self) -> Tensor<2> {
        match self {
            Code::Angle { mean, .. } => mean
                .clone()
                .narrow(1, 1, 1)
                .atan2(mean.clone().narrow(1, 0, 1)),
            Code::Position { mean, .. } => mean.clone(),
        }
    }

    /// A reparameterised sample in the embedding.
    pub fn sample(&self, rng: &mut impl Rng) -> Tensor<2> {
        match self {
            Code::Angle { mean, kappa, .. } => VonMises {
                mean: mean.clone(),
                kappa: kappa.clone(),
            }
            .rsample(rng),
            Code::Position { mean, var } => Gaussian {
                mean: mean.clone(),
                var: var.clone(),
            }
            .rsample(rng),
        }
    }

    /// KL to the prior (uniform on S^1, N(0, 1) on the line), [B, 1].
    pub fn kl(&self) -> Tensor<2> {
        match self {
            Code::Angle { mean, kappa, .. } => VonMises {
                mean: mean.clone(),
                kappa: kappa.clone(),
            }
            .kl_to_uniform(),
            Code::Position { mean, var } => Gaussian {
                mean: mean.clone(),
                var: var.clone(),
            }
            .kl_to_standard(),
        }
    }

    /// (mean ||(alpha, beta)|| - 1)^2 of an angle; None for a position.
    pub fn norm_penalty(&self) -> Option<Tensor<1>> {
        match self {
            Code::Angle { raw, .. } => Some(
                raw.clone()
                    .powi_scalar(2)
                    .sum_dim(1)
                    .sqrt()
                    .mean()
                    .sub_scalar(1.0)
                    .powi_scalar(2),
            ),
            Code::Position { .. } => None,
        }
    }

    /// Rows `start..start + len` of every field.
    pub fn rows(&self, start: usize, len: usize) -> Self {
        let r = |t: &Tensor<2>| t.clone().narrow(0, start, len);
        match self {
            Code::Angle { raw, mean, kappa } => Code::Angle {
                raw: r(raw),
                mean: r(mean),
                kappa: r(kappa),
            },
            Code::Position { mean, var } => Code::Position {
                mean: r(mean),
                var: r(var),
            },
        }
    }
}

/// Velocity of a coordinate from the means of two successive frames: for an
/// angle (-(cos1 - cos0) sin0 + (sin1 - sin0) cos0) / dt (docs/paper.md
/// section 3), for a position (r1 - r0) / dt. [B, 1].
pub fn velocity(c0: &Code, c1: &Code, dt: f64) -> Tensor<2> {
    let (m0, m1) = (c0.mean_embedding(), c1.mean_embedding());
    match c0 {
        Code::Angle { .. } => angular_velocity(m0, m1, dt),
        Code::Position { .. } => m1.sub(m0).div_scalar(dt),
    }
}

/// Angular velocity from the mean directions (cos, sin) of two successive
/// frames.
pub fn angular_velocity(m0: Tensor<2>, m1: Tensor<2>, dt: f64) -> Tensor<2> {
    let (c0, s0) = (m0.clone().narrow(1, 0, 1), m0.narrow(1, 1, 1));
    let (c1, s1) = (m1.clone().narrow(1, 0, 1), m1.narrow(1, 1, 1));
    c1.sub(c0.clone())
        .neg()
        .mul(s0.clone())
        .add(s1.sub(s0).mul(c0))
        .div_scalar(dt)
}
