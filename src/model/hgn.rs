//! The Hamiltonian Generative Network's parts (Toth et al., ICLR 2020), as
//! the paper's other baseline: an encoder of a frame pair to an abstract
//! phase-space state (q, p) with a Gaussian posterior, a Hamiltonian net
//! H(q, p, u) whose gradients give the flow dq/dt = dH/dp, dp/dt = -dH/dq,
//! leapfrog integration ([`super::integrate::Integrator::Leapfrog`]), and a
//! decoder of q alone (the model's plain MLP decoder). Where and why this
//! departs from HGN: docs/method.md.
use super::nets::Mlp;
use burn::tensor::Tensor;

/// The phase-space flow [dH/dp, -dH/dq] of `net` at z = [q, p] ([B, 2d])
/// under controls u [B, m]: the net sees [q, p, u] and its input gradient
/// is written as tensor ops, so training differentiates through it.
pub fn hamiltonian_flow(net: &Mlp, z: Tensor<2>, u: Tensor<2>) -> Tensor<2> {
    let d = z.dims()[1] / 2;
    let (_, grad) = net.forward_input_grad(Tensor::cat(vec![z, u], 1));
    let dh_dq = grad.clone().narrow(1, 0, d);
    let dh_dp = grad.narrow(1, d, d);
    Tensor::cat(vec![dh_dp, dh_dq.neg()], 1)
}
