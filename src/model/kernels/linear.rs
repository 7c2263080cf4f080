//! The CPU fast path of an encoder's first layer, y = x W + b, where x is a
//! batch of data frames (no gradient flows to it) and mostly zeros: a rod
//! lights 1-3 % of the pixels. Forward and the weight gradient touch only the
//! non-zero pixels (row j of W for pixel j), which is exact and skips ~97 %
//! of the dense matmul's work; registered as a custom autodiff operation of
//! burn's flex backend with parents W and b.
//!
//! The same layer behind an attention window ([`window_linear_of_data`]):
//! the input is a crop of a data frame at a learned anchor, so the anchor
//! needs a gradient, but only the pixels on the object's edges depend on it;
//! their input gradients are dot products with W's rows, not a dense matmul.
use super::flex_data::{on_floats, register_tracked, tensor, Real};
use super::spatial::{dot_lanes, forward_each_kernel, pose_grad_each};
use burn::backend::autodiff::{
    checkpoint::{base::Checkpointer, strategy::CheckpointStrategy},
    grads::Gradients,
    ops::{Backward, Ops, OpsKind},
};
use burn::backend::{
    backend_extension, flex::FlexTensor, tensor::FloatTensor, Autodiff, Dispatch, Flex,
};
use burn::tensor::Tensor;
use rayon::prelude::*;

/// The non-zeros of x [n, d] by column (pixel): column j holds rows
/// `rows[start[j]..start[j + 1]]` with values `vals[..]`, rows ascending.
#[derive(Debug, Clone)]
pub struct Columns<T> {
    start: Vec<usize>,
    rows: Vec<u32>,
    vals: Vec<T>,
}

impl<T: Real> Columns<T> {
    /// The column lists of x [n, d].
    pub fn of(x: &[T], n: usize, d: usize) -> Self {
        Self::of_scaled(x, n, d, |_, _| T::one())
    }

    /// The column lists of the matrix with entries x_ij * scale(i, j), for
    /// x [n, d] (scale is called only where x is non-zero; products that
    /// come out zero are left out as zeros of x are).
    pub fn of_scaled(x: &[T], n: usize, d: usize, scale: impl Fn(usize, usize) -> T) -> Self {
        let value = |i: usize, j: usize, v: T| if v != T::zero() { v * scale(i, j) } else { v };
        let mut count = vec![0usize; d + 1];
        for (i, row) in x.chunks(d).take(n).enumerate() {
            for (j, &v) in row.iter().enumerate() {
                if value(i, j, v) != T::zero() {
                    count[j + 1] += 1;
                }
            }
        }
        for j in 0..d {
            count[j + 1] += count[j];
        }
        let nnz = count[d];
        let mut fill = count.clone();
        let mut rows = vec![0u32; nnz];
        let mut vals = vec![T::zero(); nnz];
        for (i, row) in x.chunks(d).take(n).enumerate() {
            for (j, &v) in row.iter().enumerate() {
                let v = value(i, j, v);
                if v != T::zero() {
                    rows[fill[j]] = i as u32;
                    vals[fill[j]] = v;
                    fill[j] += 1;
                }
            }
        }
        Self {
            start: count,
            rows,
            vals,
        }
    }
}

/// out += a * v, vectorised.
#[multiversion::multiversion(targets = "simd")]
fn axpy<T: Real>(a: T, v: &[T], out: &mut [T]) {
    for (o, &x) in out.iter_mut().zip(v) {
        *o = *o + a * x;
    }
}

/// Rows per parallel task of the forward.
const ROWS: usize = 16;

/// y [n, h] = x [n, d] W [d, h] + b [h], skipping the zeros of x.
pub fn forward_kernel<T: Real>(x: &[T], w: &[T], b: &[T], n: usize, d: usize, h: usize) -> Vec<T> {
    let mut y = vec![T::zero(); n * h];
    y.par_chunks_mut(ROWS * h)
        .zip(x.par_chunks(ROWS * d))
        .for_each(|(ys, xs)| {
            for (yi, xi) in ys.chunks_mut(h).zip(xs.chunks(d)) {
                yi.copy_from_slice(b);
                for (j, &v) in xi.iter().enumerate() {
                    if v != T::zero() {
                        axpy(v, &w[j * h..(j + 1) * h], yi);
                    }
                }
            }
        });
    y
}

/// dW [d, h] = x^T g and db [h] = sum_i g_i from the output gradient g [n, h].
/// Each row of dW is summed in row order, so the result does not depend on
/// the thread count.
pub fn backward_kernel<T: Real>(
    cols: &Columns<T>,
    g: &[T],
    n: usize,
    h: usize,
) -> (Vec<T>, Vec<T>) {
    let d = cols.start.len() - 1;
    let mut dw = vec![T::zero(); d * h];
    dw.par_chunks_mut(h).enumerate().for_each(|(j, row)| {
        for k in cols.start[j]..cols.start[j + 1] {
            let i = cols.rows[k] as usize;
            axpy(cols.vals[k], &g[i * h..(i + 1) * h], row);
        }
    });
    let mut db = vec![T::zero(); h];
    for gi in g.chunks(h).take(n) {
        axpy(T::one(), gi, &mut db);
    }
    (dw, db)
}

/// The operation as a backend extension.
#[backend_extension(Flex, Autodiff)]
pub trait SparseInputBackend: burn::backend::Backend {
    /// x [n, d] (data, mostly zeros) times W [d, h] plus b [h]: [n, h].
    fn sparse_input_linear(
        x: FloatTensor<Self>,
        w: FloatTensor<Self>,
        b: FloatTensor<Self>,
    ) -> FloatTensor<Self>;
    /// The attention window of data frames [n, h*w] at poses [n, 4], times
    /// W [h*w, H] plus b [H]: [n, H].
    fn window_linear(
        images: FloatTensor<Self>,
        poses: FloatTensor<Self>,
        w: FloatTensor<Self>,
        b: FloatTensor<Self>,
        size: (usize, usize),
    ) -> FloatTensor<Self>;
}

fn dims(x: &FlexTensor, w: &FlexTensor) -> (usize, usize, usize) {
    let (xs, ws) = (x.layout().shape(), w.layout().shape());
    assert_eq!(
        xs[1], ws[0],
        "sparse-input linear: x is {xs:?}, W is {ws:?}"
    );
    (xs[0], xs[1], ws[1])
}

fn run_forward(x: &FlexTensor, w: &FlexTensor, b: &FlexTensor) -> FlexTensor {
    let (n, d, h) = dims(x, w);
    on_floats!(&[x], |s| crate::model::flops::sparse(
        crate::model::flops::nonzeros(s[0]),
        h,
        0
    ));
    on_floats!(&[x, w, b], |s| tensor(
        forward_kernel(s[0], s[1], s[2], n, d, h),
        vec![n, h]
    ))
}

/// The crop of `images` at `poses` (data: no gradient), as a tensor.
fn crop(images: &FlexTensor, poses: &FlexTensor, (h, w): (usize, usize)) -> FlexTensor {
    let n = poses.layout().shape()[0];
    on_floats!(&[images, poses], |s| tensor(
        forward_each_kernel(s[0], s[1], h, w),
        vec![n, h * w]
    ))
}

impl SparseInputBackend for Flex {
    fn sparse_input_linear(x: FlexTensor, w: FlexTensor, b: FlexTensor) -> FlexTensor {
        run_forward(&x, &w, &b)
    }
    fn window_linear(
        images: FlexTensor,
        poses: FlexTensor,
        w: FlexTensor,
        b: FlexTensor,
        size: (usize, usize),
    ) -> FlexTensor {
        run_forward(&crop(&images, &poses, size), &w, &b)
    }
}

#[derive(Debug)]
struct SparseLinearBackward;

impl Backward<Flex, 2> for SparseLinearBackward {
    /// x (the layer's data input).
    type State = FlexTensor;

    fn backward(
        self,
        ops: Ops<Self::State, 2>,
        grads: &mut Gradients,
        _checkpointer: &mut Checkpointer,
    ) {
        let [node_w, node_b] = ops.parents;
        let g = grads.consume::<Flex>(&ops.node);
        let x = ops.state;
        let (n, d, h) = (
            x.layout().shape()[0],
            x.layout().shape()[1],
            g.layout().shape()[1],
        );
        let (dw, db) = on_floats!(&[&x, &g], |s| {
            let (dw, db) = backward_kernel(&Columns::of(s[0], n, d), s[1], n, h);
            (tensor(dw, vec![d, h]), tensor(db, vec![h]))
        });
        for (node, grad) in [node_w, node_b].into_iter().zip([dw, db]) {
            if let Some(node) = node {
                grads.register::<Flex>(node.id, grad);
            }
        }
    }
}

/// What the windowed layer's backward keeps.
#[derive(Debug, Clone)]
struct WindowState {
    /// The crop (the layer's input, for dW).
    crop: FlexTensor,
    images: FlexTensor,
    poses: FlexTensor,
    w: FlexTensor,
    size: (usize, usize),
}

#[derive(Debug)]
struct WindowLinearBackward;

/// d loss / d poses [n*4] of the windowed layer from its output gradient g
/// [n, H] and weights W [h*w, H].
fn window_pose_grad<T: Real>(
    images: &[T],
    poses: &[T],
    wt: &[T],
    g: &[T],
    (h, w): (usize, usize),
) -> Vec<T> {
    let hidden = wt.len() / (h * w);
    let dot = |n: usize, p: usize| {
        dot_lanes(
            &g[n * hidden..(n + 1) * hidden],
            &wt[p * hidden..(p + 1) * hidden],
        )
    };
    pose_grad_each(images, poses, h, w, &dot)
}

/// The three gradients of the windowed layer in one float type, from the
/// crop, images, poses, weights and output gradient.
fn window_grads<T: Real + burn::tensor::Element>(
    [crop, im, po, wt, g]: [&[T]; 5],
    n: usize,
    hidden: usize,
    size: (usize, usize),
) -> [FlexTensor; 3] {
    let hw = size.0 * size.1;
    let dp = window_pose_grad(im, po, wt, g, size);
    let (dw, db) = backward_kernel(&Columns::of(crop, n, hw), g, n, hidden);
    [
        tensor(dp, vec![n, 4]),
        tensor(dw, vec![hw, hidden]),
        tensor(db, vec![hidden]),
    ]
}

impl Backward<Flex, 3> for WindowLinearBackward {
    type State = WindowState;

    fn backward(
        self,
        ops: Ops<Self::State, 3>,
        grads: &mut Gradients,
        _checkpointer: &mut Checkpointer,
    ) {
        let [node_p, node_w, node_b] = ops.parents;
        let g = grads.consume::<Flex>(&ops.node);
        let st = ops.state;
        let (n, hidden) = (g.layout().shape()[0], g.layout().shape()[1]);
        let out = on_floats!(&[&st.crop, &st.images, &st.poses, &st.w, &g], |s| {
            window_grads([s[0], s[1], s[2], s[3], s[4]], n, hidden, st.size)
        });
        for (node, grad) in [node_p, node_w, node_b].into_iter().zip(out) {
            if let Some(node) = node {
                grads.register::<Flex>(node.id, grad);
            }
        }
    }
}

impl<C: CheckpointStrategy> SparseInputBackend for Autodiff<Flex, C> {
    fn sparse_input_linear(
        x: FloatTensor<Self>,
        w: FloatTensor<Self>,
        b: FloatTensor<Self>,
    ) -> FloatTensor<Self> {
        // x is data: only W and b are parents.
        let xp = x.into_primitive();
        match SparseLinearBackward
            .prepare::<C>([w.node(), b.node()])
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(prep) => {
                let y = run_forward(&xp, w.primitive(), b.primitive());
                prep.finish(xp, y)
            }
            OpsKind::UnTracked(prep) => prep.finish(run_forward(&xp, w.primitive(), b.primitive())),
        }
    }

    fn window_linear(
        images: FloatTensor<Self>,
        poses: FloatTensor<Self>,
        w: FloatTensor<Self>,
        b: FloatTensor<Self>,
        size: (usize, usize),
    ) -> FloatTensor<Self> {
        let im = images.into_primitive();
        match WindowLinearBackward
            .prepare::<C>([poses.node(), w.node(), b.node()])
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(prep) => {
                let c = crop(&im, poses.primitive(), size);
                let y = run_forward(&c, w.primitive(), b.primitive());
                let state = WindowState {
                    crop: c,
                    images: im,
                    poses: poses.primitive().clone(),
                    w: w.primitive().clone(),
                    size,
                };
                prep.finish(state, y)
            }
            OpsKind::UnTracked(prep) => {
                let c = crop(&im, poses.primitive(), size);
                prep.finish(run_forward(&c, w.primitive(), b.primitive()))
            }
        }
    }
}

/// x W + b with the fused flex kernel; x is treated as data (detached).
pub fn linear_of_data(x: Tensor<2>, w: Tensor<2>, b: Tensor<1>) -> Tensor<2> {
    Tensor::<2>::from_dispatch(<Dispatch as SparseInputBackend>::sparse_input_linear(
        x.detach().into_dispatch(),
        w.into_dispatch(),
        b.into_dispatch(),
    ))
}

/// The attention window of data frames `images` [n, h*w] (detached) at
/// `poses` [n, 4], times `w` plus `b`, with the fused flex kernels.
pub fn window_linear_of_data(
    images: Tensor<2>,
    poses: Tensor<2>,
    w: Tensor<2>,
    b: Tensor<1>,
    size: (usize, usize),
) -> Tensor<2> {
    Tensor::<2>::from_dispatch(<Dispatch as SparseInputBackend>::window_linear(
        images.detach().into_dispatch(),
        poses.into_dispatch(),
        w.into_dispatch(),
        b.into_dispatch(),
        size,
    ))
}

/// y [n, H] = (x ⊙ m) W + b for a data frame x [n, c*hw] (mostly zeros, no
/// gradient) and a soft mask m [n, hw] shared by the c channels: PAIG's
/// masked-image heads. Only x's non-zero pixels enter the product.
pub fn masked_forward_kernel<T: Real>(
    x: &[T],
    m: &[T],
    w: &[T],
    b: &[T],
    hw: usize,
    hidden: usize,
) -> Vec<T> {
    let d = w.len() / hidden;
    let n = x.len() / d;
    let mut y = vec![T::zero(); n * hidden];
    y.par_chunks_mut(ROWS * hidden)
        .zip(x.par_chunks(ROWS * d))
        .zip(m.par_chunks(ROWS * hw))
        .for_each(|((ys, xs), ms)| {
            for ((yi, xi), mi) in ys.chunks_mut(hidden).zip(xs.chunks(d)).zip(ms.chunks(hw)) {
                yi.copy_from_slice(b);
                for (j, &v) in xi.iter().enumerate() {
                    if v != T::zero() {
                        axpy(v * mi[j % hw], &w[j * hidden..(j + 1) * hidden], yi);
                    }
                }
            }
        });
    y
}

/// d loss / d m [n, hw] of the masked layer: for each non-zero pixel j of
/// row i, x_ij times g_i . W_j, summed over the channels.
pub fn masked_mask_grad_kernel<T: Real>(
    x: &[T],
    w: &[T],
    g: &[T],
    hw: usize,
    hidden: usize,
) -> Vec<T> {
    let d = w.len() / hidden;
    let n = x.len() / d;
    let mut dm = vec![T::zero(); n * hw];
    dm.par_chunks_mut(hw)
        .zip(x.par_chunks(d))
        .zip(g.par_chunks(hidden))
        .for_each(|((dmi, xi), gi)| {
            for (j, &v) in xi.iter().enumerate() {
                if v != T::zero() {
                    let p = j % hw;
                    dmi[p] = dmi[p] + v * dot_lanes(gi, &w[j * hidden..(j + 1) * hidden]);
                }
            }
        });
    dm
}

/// The masked-head layer as a backend extension.
#[backend_extension(Flex, Autodiff)]
pub trait MaskedLinearBackend: burn::backend::Backend {
    /// (x ⊙ m) W + b: x [n, c*hw] data, m [n, hw], W [c*hw, H], b [H].
    fn masked_linear(
        x: FloatTensor<Self>,
        m: FloatTensor<Self>,
        w: FloatTensor<Self>,
        b: FloatTensor<Self>,
    ) -> FloatTensor<Self>;
}

fn run_masked(x: &FlexTensor, m: &FlexTensor, w: &FlexTensor, b: &FlexTensor) -> FlexTensor {
    let (n, hw) = (m.layout().shape()[0], m.layout().shape()[1]);
    let (xs, ws) = (x.layout().shape(), w.layout().shape());
    assert!(
        xs[0] == n && xs[1] == ws[0] && xs[1] % hw == 0,
        "masked linear: x is {xs:?}, m is [{n}, {hw}], W is {ws:?}"
    );
    let hidden = ws[1];
    // Backward: the weight gradient and the mask's, each one pass.
    on_floats!(&[x], |s| crate::model::flops::sparse(
        crate::model::flops::nonzeros(s[0]),
        hidden,
        1
    ));
    on_floats!(&[x, m, w, b], |s| tensor(
        masked_forward_kernel(s[0], s[1], s[2], s[3], hw, hidden),
        vec![n, hidden]
    ))
}

impl MaskedLinearBackend for Flex {
    fn masked_linear(x: FlexTensor, m: FlexTensor, w: FlexTensor, b: FlexTensor) -> FlexTensor {
        run_masked(&x, &m, &w, &b)
    }
}

/// What the masked layer's backward keeps.
#[derive(Debug, Clone)]
struct MaskedState {
    x: FlexTensor,
    m: FlexTensor,
    w: FlexTensor,
}

#[derive(Debug)]
struct MaskedLinearBackward;

/// [dm, dW, db] of the masked layer in one float type.
fn masked_grads<T: Real + burn::tensor::Element>(
    [x, m, w, g]: [&[T]; 4],
    hw: usize,
    hidden: usize,
    need: [bool; 3],
) -> [Option<FlexTensor>; 3] {
    let d = w.len() / hidden;
    let n = x.len() / d;
    let dm = need[0].then(|| tensor(masked_mask_grad_kernel(x, w, g, hw, hidden), vec![n, hw]));
    let (dw, db) = if need[1] || need[2] {
        // The masked frame's columns, without a dense copy of it.
        let cols = Columns::of_scaled(x, n, d, |i, j| m[i * hw + j % hw]);
        let (dw, db) = backward_kernel(&cols, g, n, hidden);
        (
            Some(tensor(dw, vec![d, hidden])),
            Some(tensor(db, vec![hidden])),
        )
    } else {
        (None, None)
    };
    [dm, dw, db]
}

impl Backward<Flex, 3> for MaskedLinearBackward {
    type State = MaskedState;

    fn backward(
        self,
        ops: Ops<Self::State, 3>,
        grads: &mut Gradients,
        _checkpointer: &mut Checkpointer,
    ) {
        let g = grads.consume::<Flex>(&ops.node);
        let st = ops.state;
        let hw = st.m.layout().shape()[1];
        let hidden = g.layout().shape()[1];
        let parents = ops.parents.map(|p| p.map(|node| node.id));
        let need = parents.map(|p| p.is_some());
        let out = on_floats!(&[&st.x, &st.m, &st.w, &g], |s| masked_grads(
            [s[0], s[1], s[2], s[3]],
            hw,
            hidden,
            need
        ));
        register_tracked(grads, parents, out);
    }
}

impl<C: CheckpointStrategy> MaskedLinearBackend for Autodiff<Flex, C> {
    fn masked_linear(
        x: FloatTensor<Self>,
        m: FloatTensor<Self>,
        w: FloatTensor<Self>,
        b: FloatTensor<Self>,
    ) -> FloatTensor<Self> {
        // x is data: the mask, W and b are the parents.
        let xp = x.into_primitive();
        match MaskedLinearBackward
            .prepare::<C>([m.node(), w.node(), b.node()])
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(prep) => {
                let y = run_masked(&xp, m.primitive(), w.primitive(), b.primitive());
                let state = MaskedState {
                    x: xp,
                    m: m.primitive().clone(),
                    w: w.primitive().clone(),
                };
                prep.finish(state, y)
            }
            OpsKind::UnTracked(prep) => {
                prep.finish(run_masked(&xp, m.primitive(), w.primitive(), b.primitive()))
            }
        }
    }
}

/// (x ⊙ m) W + b with the fused flex kernels: x [n, c*hw] a data frame
/// (detached), m [n, hw] a mask shared by the channels.
pub fn masked_linear(x: Tensor<2>, m: Tensor<2>, w: Tensor<2>, b: Tensor<1>) -> Tensor<2> {
    Tensor::<2>::from_dispatch(<Dispatch as MaskedLinearBackend>::masked_linear(
        x.detach().into_dispatch(),
        m.into_dispatch(),
        w.into_dispatch(),
        b.into_dispatch(),
    ))
}
