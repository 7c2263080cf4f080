//! Coordinate-aware encoders: an MLP per object reads that object's channel
//! and gives the parameters of its coordinate's distribution.
use crate::model::nets::{Act, Init, Mlp};
use burn::module::Module;
use burn::tensor::activation::softplus;
use burn::tensor::{Device, Tensor};

/// Encoder of one angle: (alpha, beta) and kappa = softplus(.) + 1 of a von
/// Mises distribution, from an image channel flattened to [B, H*W].
#[derive(Module, Debug)]
pub struct AngleEncoder {
    net: Mlp,
}

/// What an angle encoder says about a batch of images.
#[derive(Debug, Clone)]
pub struct AngleCode {
    /// Unnormalised (alpha, beta), [B, 2] (its norm is regularised toward 1).
    pub raw: Tensor<2>,
    /// Mean direction (cos, sin), [B, 2], unit length.
    pub mean: Tensor<2>,
    /// Concentration, [B, 1], >= 1.
    pub kappa: Tensor<2>,
}

impl AngleEncoder {
    /// The reference's encoder: `pixels -> hidden -> hidden -> 3`, ELU.
    pub fn new(pixels: usize, hidden: usize, device: &Device) -> Self {
        Self {
            net: Mlp::new(
                &[pixels, hidden, hidden, 3],
                Act::Elu,
                false,
                Init::Default,
                device,
            ),
        }
    }

    /// Encodes images [B, H*W].
    pub fn forward(&self, x: Tensor<2>) -> AngleCode {
        let out = self.net.forward(x);
        let raw = out.clone().narrow(1, 0, 2);
        let norm = raw.clone().powi_scalar(2).sum_dim(1).sqrt();
        let mean = raw.clone().div(norm.clamp_min(1e-6));
        let kappa = softplus(out.narrow(1, 2, 1), 1.0).add_scalar(1.0);
        AngleCode { raw, mean, kappa }
    }
}

impl AngleCode {
    /// Rows `start..start + len` of every field.
    pub fn rows(&self, start: usize, len: usize) -> Self {
        Self {
            raw: self.raw.clone().narrow(0, start, len),
            mean: self.mean.clone().narrow(0, start, len),
            kappa: self.kappa.clone().narrow(0, start, len),
        }
    }
}

/// Angular velocity from the mean directions of two successive frames
/// (paper-facts section 3): (-(cos1 - cos0) sin0 + (sin1 - sin0) cos0) / dt.
pub fn angular_velocity(m0: Tensor<2>, m1: Tensor<2>, dt: f64) -> Tensor<2> {
    let (c0, s0) = (m0.clone().narrow(1, 0, 1), m0.narrow(1, 1, 1));
    let (c1, s1) = (m1.clone().narrow(1, 0, 1), m1.narrow(1, 1, 1));
    c1.sub(c0.clone())
        .neg()
        .mul(s0.clone())
        .add(s1.sub(s0).mul(c0))
        .div_scalar(dt)
}
