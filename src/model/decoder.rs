//! Coordinate-aware decoder: one learned content image per object, placed in
//! the frame by the spatial transformer at the latent coordinates.
use crate::model::init::InitRng;
use crate::model::nets::{Act, Init, Mlp};
use burn::module::Module;
use burn::tensor::{Device, Tensor};

/// The learned content image of one object: an MLP of a constant input.
#[derive(Module, Debug)]
pub struct ContentNet {
    net: Mlp,
}

impl ContentNet {
    /// `1 -> hidden -> hidden -> pixels`, ELU (the reference's content net).
    pub fn new(pixels: usize, hidden: usize, rng: &mut InitRng, device: &Device) -> Self {
        Self {
            net: Mlp::new(
                &[1, hidden, hidden, pixels],
                Act::Elu,
                false,
                Init::Default,
                rng,
                device,
            ),
        }
    }

    /// The content image, flattened [H*W]; computed once per batch.
    pub fn content(&self, device: &Device) -> Tensor<1> {
        let one = Tensor::<2>::ones([1, 1], device);
        let out = self.net.forward_const(one);
        let pixels = out.dims()[1];
        out.reshape([pixels])
    }
}
