//! The CPU fast path of the hidden-layer nonlinearities (tanh, ELU): one
//! vectorised pass forward and one backward, registered as custom autodiff
//! operations of burn's flex backend. burn builds ELU from four tensor ops
//! (compare, exp, affine, select) and both call libm per element (glibc's
//! tanhf goes through expm1f); together they were ~25% of a pendulum
//! training step. [`crate::model::nets`] picks this path on flex devices.
//!
//! f32 runs a branch-free rational tanh and a polynomial exp (compiled for
//! the best SIMD level the CPU has, chosen at run time); f64 (the gradient
//! checks) uses the standard library's functions.
use super::flex_data::{tensor, with_data};
use burn::backend::autodiff::{
    checkpoint::{base::Checkpointer, strategy::CheckpointStrategy},
    grads::Gradients,
    ops::{Backward, Ops, OpsKind},
};
use burn::backend::{
    backend_extension, flex::FlexTensor, tensor::FloatTensor, Autodiff, Dispatch, Flex,
};
use burn::tensor::Tensor;
use multiversion::multiversion;
use rayon::prelude::*;

/// Which nonlinearity.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// tanh.
    Tanh,
    /// ELU with alpha = 1.
    Elu,
}

/// Elements per parallel chunk: large enough that rayon's overhead is small.
const CHUNK: usize = 16 * 1024;

/// tanh on f32 to within a few ulp: Eigen's 13/6 rational approximation on
/// [-7.9, 7.9] (beyond it tanh rounds to +-1).
#[inline(always)]
pub fn tanh_f32(x: f32) -> f32 {
    const A: [f32; 7] = [
        4.893_524_6e-3,
        6.372_619_3e-4,
        1.485_722_4e-5,
        5.122_297e-8,
        -8.604_672e-11,
        2.000_188e-13,
        -2.760_768_5e-16,
    ];
    const B: [f32; 4] = [4.893_525e-3, 2.268_434_7e-3, 1.185_347e-4, 1.198_258_4e-6];
    let x = x.clamp(-7.905_311, 7.905_311);
    let x2 = x * x;
    let mut p = A[6];
    for &a in A[..6].iter().rev() {
        p = p * x2 + a;
    }
    let mut q = B[3];
    for &b in B[..3].iter().rev() {
        q = q * x2 + b;
    }
    x * p / q
}

/// e^x - 1 on f32 for x <= 0 (ELU's negative branch), accurate to ~1e-7
/// absolute and relative: a Taylor polynomial near 0 (no cancellation) and
/// Cephes' exp elsewhere, 2^n built from the exponent bits.
#[inline(always)]
pub fn expm1_neg_f32(x: f32) -> f32 {
    let x = x.clamp(-87.0, 0.0);
    // Near 0: x + x^2/2 + ... + x^7/5040, error < 2e-9 for |x| <= 0.25.
    let mut t = 1.0 / 5040.0;
    for c in [1.0 / 720.0, 1.0 / 120.0, 1.0 / 24.0, 1.0 / 6.0, 0.5, 1.0] {
        t = t * x + c;
    }
    let small = t * x;
    // Round x / ln 2 to the nearest integer n with the 1.5 * 2^23 trick,
    // which also leaves n in the low mantissa bits.
    const SHIFT: f32 = 12_582_912.0;
    let shifted = x * std::f32::consts::LOG2_E + SHIFT;
    let n = shifted - SHIFT;
    let r = x - n * 0.693_359_4 - n * -2.121_944_4e-4;
    let mut p = 1.987_569_1e-4;
    for c in [1.398_2e-3, 8.333_452e-3, 4.166_579_6e-2, 0.166_666_65, 0.5] {
        p = p * r + c;
    }
    let er = p * r * r + r + 1.0;
    let ni = shifted.to_bits() as i32 - SHIFT.to_bits() as i32;
    let scale = f32::from_bits(((ni + 127) << 23) as u32);
    let big = er * scale - 1.0;
    if x > -0.25 {
        small
    } else {
        big
    }
}

#[multiversion(targets = "simd")]
fn forward_f32(kind: Kind, x: &[f32], y: &mut [f32]) {
    match kind {
        Kind::Tanh => y.iter_mut().zip(x).for_each(|(o, &v)| *o = tanh_f32(v)),
        Kind::Elu => y.iter_mut().zip(x).for_each(|(o, &v)| {
            let e = expm1_neg_f32(v);
            *o = if v > 0.0 { v } else { e };
        }),
    }
}

#[multiversion(targets = "simd")]
fn backward_f32(kind: Kind, y: &[f32], g: &[f32], gx: &mut [f32]) {
    match kind {
        Kind::Tanh => gx
            .iter_mut()
            .zip(y.iter().zip(g))
            .for_each(|(o, (&y, &g))| *o = g * (1.0 - y * y)),
        // elu'(x) = 1 for x > 0 (y > 0) and e^x = y + 1 <= 1 otherwise.
        Kind::Elu => gx
            .iter_mut()
            .zip(y.iter().zip(g))
            .for_each(|(o, (&y, &g))| *o = g * (y + 1.0).min(1.0)),
    }
}

fn forward_f64(kind: Kind, x: &[f64], y: &mut [f64]) {
    for (o, &v) in y.iter_mut().zip(x) {
        *o = match kind {
            Kind::Tanh => v.tanh(),
            Kind::Elu if v > 0.0 => v,
            Kind::Elu => v.exp_m1(),
        };
    }
}

fn backward_f64(kind: Kind, y: &[f64], g: &[f64], gx: &mut [f64]) {
    for (o, (&y, &g)) in gx.iter_mut().zip(y.iter().zip(g)) {
        *o = match kind {
            Kind::Tanh => g * (1.0 - y * y),
            Kind::Elu => g * (y + 1.0).min(1.0),
        };
    }
}

/// `f` over matching chunks of `ins` and `out`, in parallel.
fn chunked<T: Send + Sync + Copy + Default>(
    ins: &[&[T]],
    f: impl Fn(&[&[T]], &mut [T]) + Sync,
) -> Vec<T> {
    let mut out = vec![T::default(); ins[0].len()];
    out.par_chunks_mut(CHUNK).enumerate().for_each(|(i, o)| {
        let lo = i * CHUNK;
        let parts: Vec<&[T]> = ins.iter().map(|s| &s[lo..lo + o.len()]).collect();
        f(&parts, o);
    });
    out
}

/// Runs the f32 or f64 body on the tensors' data and wraps the result in a
/// tensor of the first one's shape.
fn elementwise(
    ts: &[&FlexTensor],
    f32_op: impl Fn(&[&[f32]], &mut [f32]) + Sync,
    f64_op: impl Fn(&[&[f64]], &mut [f64]) + Sync,
) -> FlexTensor {
    let shape = ts[0].layout().shape().to_vec();
    with_data(
        ts,
        |d| tensor(chunked(d, f32_op), shape.clone()),
        |d| tensor(chunked(d, f64_op), shape.clone()),
    )
}

fn forward_flex(kind: Kind, x: &FlexTensor) -> FlexTensor {
    elementwise(
        &[x],
        |d, o| forward_f32(kind, d[0], o),
        |d, o| forward_f64(kind, d[0], o),
    )
}

/// The activations as backend operations.
#[backend_extension(Flex, Autodiff)]
pub trait ActivationBackend: burn::backend::Backend {
    /// tanh, element-wise.
    fn act_tanh(x: FloatTensor<Self>) -> FloatTensor<Self>;
    /// ELU (alpha = 1), element-wise.
    fn act_elu(x: FloatTensor<Self>) -> FloatTensor<Self>;
}

impl ActivationBackend for Flex {
    fn act_tanh(x: FlexTensor) -> FlexTensor {
        forward_flex(Kind::Tanh, &x)
    }
    fn act_elu(x: FlexTensor) -> FlexTensor {
        forward_flex(Kind::Elu, &x)
    }
}

/// Backward of an activation from its saved output.
#[derive(Debug)]
struct ActBackward(Kind);

impl Backward<Flex, 1> for ActBackward {
    /// The forward's output y (both derivatives are functions of y).
    type State = FlexTensor;

    fn backward(
        self,
        ops: Ops<Self::State, 1>,
        grads: &mut Gradients,
        _checkpointer: &mut Checkpointer,
    ) {
        let [parent] = ops.parents;
        let grad = grads.consume::<Flex>(&ops.node);
        if let Some(parent) = parent {
            let kind = self.0;
            let gx = elementwise(
                &[&ops.state, &grad],
                |d, o| backward_f32(kind, d[0], d[1], o),
                |d, o| backward_f64(kind, d[0], d[1], o),
            );
            grads.register::<Flex>(parent.id, gx);
        }
    }
}

fn autodiff_act<C: CheckpointStrategy>(
    kind: Kind,
    x: FloatTensor<Autodiff<Flex, C>>,
) -> FloatTensor<Autodiff<Flex, C>> {
    match ActBackward(kind)
        .prepare::<C>([x.node()])
        .compute_bound()
        .stateful()
    {
        OpsKind::Tracked(prep) => {
            let y = forward_flex(kind, x.primitive());
            prep.finish(y.clone(), y)
        }
        OpsKind::UnTracked(prep) => prep.finish(forward_flex(kind, x.primitive())),
    }
}

impl<C: CheckpointStrategy> ActivationBackend for Autodiff<Flex, C> {
    fn act_tanh(x: FloatTensor<Self>) -> FloatTensor<Self> {
        autodiff_act::<C>(Kind::Tanh, x)
    }
    fn act_elu(x: FloatTensor<Self>) -> FloatTensor<Self> {
        autodiff_act::<C>(Kind::Elu, x)
    }
}

/// `kind` applied to `x` with the fused flex kernels.
pub fn apply<const D: usize>(kind: Kind, x: Tensor<D>) -> Tensor<D> {
    let x = x.into_dispatch();
    Tensor::<D>::from_dispatch(match kind {
        Kind::Tanh => <Dispatch as ActivationBackend>::act_tanh(x),
        Kind::Elu => <Dispatch as ActivationBackend>::act_elu(x),
    })
}
