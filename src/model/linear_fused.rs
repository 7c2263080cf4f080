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
use super::spatial_fused::{dot, forward_each_kernel, pose_grad_each, Real};
use burn::backend::autodiff::{
    checkpoint::{base::Checkpointer, strategy::CheckpointStrategy},
    grads::Gradients,
    ops::{Backward, Ops, OpsKind},
};
use burn::backend::{
    backend_extension, flex::FlexTensor, tensor::FloatTensor, Autodiff, Dispatch, Flex,
};
use burn::tensor::{DType, Tensor, TensorData};
use rayon::prelude::*;
use std::sync::Arc;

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
        let mut count = vec![0usize; d + 1];
        for row in x.chunks(d).take(n) {
            for (j, &v) in row.iter().enumerate() {
                if v != T::zero() {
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
    let (x, w, b) = (x.to_contiguous(), w.to_contiguous(), b.to_contiguous());
    match x.dtype() {
        DType::F32 => {
            fn s(t: &FlexTensor) -> &[f32] {
                t.as_slice::<f32>().expect("f32")
            }
            let y = forward_kernel(s(&x), s(&w), s(&b), n, d, h);
            FlexTensor::from_data(TensorData::new(y, vec![n, h]))
        }
        DType::F64 => {
            fn s(t: &FlexTensor) -> &[f64] {
                t.as_slice::<f64>().expect("f64")
            }
            let y = forward_kernel(s(&x), s(&w), s(&b), n, d, h);
            FlexTensor::from_data(TensorData::new(y, vec![n, h]))
        }
        other => panic!("sparse-input linear: unsupported float type {other:?}"),
    }
}

/// The crop of `images` at `poses` (data: no gradient), as a tensor.
fn crop(images: &FlexTensor, poses: &FlexTensor, (h, w): (usize, usize)) -> FlexTensor {
    let (im, po) = (images.to_contiguous(), poses.to_contiguous());
    let n = po.layout().shape()[0];
    match im.dtype() {
        DType::F32 => {
            let c = forward_each_kernel(
                im.as_slice::<f32>().expect("f32"),
                po.as_slice::<f32>().expect("f32"),
                h,
                w,
            );
            FlexTensor::from_data(TensorData::new(c, vec![n, h * w]))
        }
        _ => {
            let c = forward_each_kernel(
                im.as_slice::<f64>().expect("f64"),
                po.as_slice::<f64>().expect("f64"),
                h,
                w,
            );
            FlexTensor::from_data(TensorData::new(c, vec![n, h * w]))
        }
    }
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

/// The saved non-zeros of x, in its float type.
#[derive(Debug, Clone)]
enum Saved {
    F32(Arc<Columns<f32>>),
    F64(Arc<Columns<f64>>),
}

#[derive(Debug)]
struct SparseLinearBackward;

impl Backward<Flex, 2> for SparseLinearBackward {
    /// The column lists of x, and (n, h).
    type State = (Saved, usize, usize);

    fn backward(
        self,
        ops: Ops<Self::State, 2>,
        grads: &mut Gradients,
        _checkpointer: &mut Checkpointer,
    ) {
        let [node_w, node_b] = ops.parents;
        let g = grads.consume::<Flex>(&ops.node).to_contiguous();
        let (saved, n, h) = ops.state;
        let (dw, db) = match saved {
            Saved::F32(cols) => {
                let (dw, db) = backward_kernel(&cols, g.as_slice::<f32>().expect("f32"), n, h);
                let d = cols.start.len() - 1;
                (
                    FlexTensor::from_data(TensorData::new(dw, vec![d, h])),
                    FlexTensor::from_data(TensorData::new(db, vec![h])),
                )
            }
            Saved::F64(cols) => {
                let (dw, db) = backward_kernel(&cols, g.as_slice::<f64>().expect("f64"), n, h);
                let d = cols.start.len() - 1;
                (
                    FlexTensor::from_data(TensorData::new(dw, vec![d, h])),
                    FlexTensor::from_data(TensorData::new(db, vec![h])),
                )
            }
        };
        if let Some(node) = node_w {
            grads.register::<Flex>(node.id, dw);
        }
        if let Some(node) = node_b {
            grads.register::<Flex>(node.id, db);
        }
    }
}

/// What the windowed layer's backward keeps.
#[derive(Debug, Clone)]
struct WindowState {
    /// Non-zeros of the crop (for dW).
    cols: Saved,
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
        dot(
            &g[n * hidden..(n + 1) * hidden],
            &wt[p * hidden..(p + 1) * hidden],
        )
    };
    pose_grad_each(images, poses, h, w, &dot)
}

/// The three gradients of the windowed layer in one float type.
fn window_grads<T: Real + burn::tensor::Element>(
    cols: &Columns<T>,
    (im, po, wt, g): (&[T], &[T], &[T], &[T]),
    n: usize,
    hidden: usize,
    size: (usize, usize),
) -> [FlexTensor; 3] {
    let hw = size.0 * size.1;
    let dp = window_pose_grad(im, po, wt, g, size);
    let (dw, db) = backward_kernel(cols, g, n, hidden);
    [
        FlexTensor::from_data(TensorData::new(dp, vec![n, 4])),
        FlexTensor::from_data(TensorData::new(dw, vec![hw, hidden])),
        FlexTensor::from_data(TensorData::new(db, vec![hidden])),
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
        let g = grads.consume::<Flex>(&ops.node).to_contiguous();
        let st = ops.state;
        let (n, hidden) = (g.layout().shape()[0], g.layout().shape()[1]);
        let (im, po, wt) = (
            st.images.to_contiguous(),
            st.poses.to_contiguous(),
            st.w.to_contiguous(),
        );
        let out = match &st.cols {
            Saved::F32(cols) => {
                fn f(t: &FlexTensor) -> &[f32] {
                    t.as_slice::<f32>().expect("f32")
                }
                window_grads(cols, (f(&im), f(&po), f(&wt), f(&g)), n, hidden, st.size)
            }
            Saved::F64(cols) => {
                fn f(t: &FlexTensor) -> &[f64] {
                    t.as_slice::<f64>().expect("f64")
                }
                window_grads(cols, (f(&im), f(&po), f(&wt), f(&g)), n, hidden, st.size)
            }
        };
        for (node, grad) in [node_p, node_w, node_b].into_iter().zip(out) {
            if let Some(node) = node {
                grads.register::<Flex>(node.id, grad);
            }
        }
    }
}

/// Column lists of a contiguous float tensor [n, d].
fn columns(x: &FlexTensor) -> Saved {
    let (n, d) = (x.layout().shape()[0], x.layout().shape()[1]);
    match x.dtype() {
        DType::F32 => Saved::F32(Arc::new(Columns::of(
            x.as_slice::<f32>().expect("f32"),
            n,
            d,
        ))),
        _ => Saved::F64(Arc::new(Columns::of(
            x.as_slice::<f64>().expect("f64"),
            n,
            d,
        ))),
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
                let (n, _, h) = dims(&xp, w.primitive());
                let xc = xp.to_contiguous();
                let y = run_forward(&xc, w.primitive(), b.primitive());
                prep.finish((columns(&xc), n, h), y)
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
                    cols: columns(&c),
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
