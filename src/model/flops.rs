//! Counting the floating-point work of a training step: every matrix product
//! of the model (dense layers, their forward-mode tangents, convolutions,
//! and the sparse first layers by their inputs' actual non-zeros) adds its
//! multiply-adds here as it runs, forward and (what its backward will do)
//! backward. A product's backward is its weight gradient plus, when its
//! input carries a gradient, its input gradient: twice the forward for a
//! hidden layer, once for a layer reading data frames or constants.
//!
//! Not counted: element-wise work (activations, the spatial transformer's
//! sampling, pooling, softmax), the n x n algebra of the dynamics (n <= 2)
//! and the optimiser. So a step's GFLOP/s from these counts is the rate of
//! its products, the part that a matmul peak bounds.
//!
//! The counter is per thread and off unless [`Counting::start`] turned it
//! on, so training pays one thread-local read per layer.
use std::cell::Cell;

thread_local! {
    static COUNT: Cell<Option<Flops>> = const { Cell::new(None) };
}

/// Floating-point operations (2 per multiply-add), forward and backward.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct Flops {
    /// Of the forward pass.
    pub forward: u64,
    /// Of the backward pass.
    pub backward: u64,
}

impl Flops {
    /// Forward plus backward.
    pub fn total(&self) -> u64 {
        self.forward + self.backward
    }
}

/// Whether a count is running on this thread (to skip work done only for it).
pub fn active() -> bool {
    COUNT.with(|c| c.get().is_some())
}

/// Adds `forward_macs` and `backward_macs` multiply-adds to this thread's
/// count, if one is running.
pub fn add(forward_macs: u64, backward_macs: u64) {
    COUNT.with(|c| {
        if let Some(f) = c.get() {
            c.set(Some(Flops {
                forward: f.forward + 2 * forward_macs,
                backward: f.backward + 2 * backward_macs,
            }));
        }
    });
}

/// A dense product [rows, d_in] x [d_in, d_out]; `input_tracked` when the
/// input needs a gradient (then the backward is twice the forward).
pub fn dense(rows: usize, d_in: usize, d_out: usize, input_tracked: bool) {
    let macs = (rows * d_in * d_out) as u64;
    add(macs, if input_tracked { 2 * macs } else { macs });
}

/// The non-zeros of `x`, counted only while a count runs (0 otherwise).
pub fn nonzeros<T: num_traits::Zero + Copy + PartialEq>(x: &[T]) -> usize {
    if active() {
        x.iter().filter(|&&v| v != T::zero()).count()
    } else {
        0
    }
}

/// A first layer that reads only the `nonzeros` inputs of its data rows
/// into `d_out` outputs; `extra_backward_passes` more such passes backward
/// than the weight gradient (1 for a mask's gradient).
pub fn sparse(nonzeros: usize, d_out: usize, extra_backward_passes: usize) {
    let macs = (nonzeros * d_out) as u64;
    add(macs, macs * (1 + extra_backward_passes as u64));
}

/// A running count on this thread; [`Counting::finish`] ends it.
#[derive(Debug)]
#[must_use = "finish() returns the count"]
pub struct Counting(());

impl Counting {
    /// Starts counting on this thread from zero.
    pub fn start() -> Self {
        COUNT.with(|c| c.set(Some(Flops::default())));
        Counting(())
    }

    /// Stops counting and returns what was counted since [`Counting::start`].
    pub fn finish(self) -> Flops {
        COUNT.with(|c| c.take()).unwrap_or_default()
    }
}

impl Drop for Counting {
    fn drop(&mut self) {
        COUNT.with(|c| c.set(None));
    }
}
