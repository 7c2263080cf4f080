//! Coordinate-aware decoder: one learned content image per object, placed in
//! the frame by the spatial transformer at the latent coordinates.
use crate::model::nets::{Act, Init, Mlp};
use crate::model::spatial::{sample_shared, Pose};
use burn::module::Module;
use burn::tensor::{Device, Tensor};

/// The learned content image of one object: an MLP of a constant input.
#[derive(Module, Debug)]
pub struct ContentNet {
    net: Mlp,
}

impl ContentNet {
    /// `1 -> hidden -> hidden -> pixels`, ELU (the reference's content net).
    pub fn new(pixels: usize, hidden: usize, device: &Device) -> Self {
        Self {
            net: Mlp::new(
                &[1, hidden, hidden, pixels],
                Act::Elu,
                false,
                Init::Default,
                device,
            ),
        }
    }

    /// The content image, flattened [H*W]; computed once per batch.
    pub fn content(&self, device: &Device) -> Tensor<1> {
        let one = Tensor::<2>::ones([1, 1], device);
        let out = self.net.forward(one);
        let pixels = out.dims()[1];
        out.reshape([pixels])
    }
}

/// Draws a rotating object (the pendulum rod): the content rotated by each
/// latent angle (cos, sin) [N, 2]; returns [N, H*W].
pub fn draw_rotated(content: Tensor<1>, angle: Tensor<2>, h: usize, w: usize) -> Tensor<2> {
    let c = angle.clone().narrow(1, 0, 1);
    let s = angle.narrow(1, 1, 1);
    sample_shared(content, &Pose::rotation(c, s), h, w)
}
