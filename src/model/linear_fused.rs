//! The CPU fast path of an encoder's first layer, y = x W + b, where x is a
//! batch of data frames (no gradient flows to it) and mostly zeros: a rod
//! lights 1-3 % of the pixels. Forward and the weight gradient touch only the
//! non-zero pixels (row j of W for pixel j), which is exact and skips ~97 %
//! of the dense matmul's work; registered as a custom autodiff operation of
//! burn's flex backend with parents W and b.
use super::spatial_fused::Real;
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

impl SparseInputBackend for Flex {
    fn sparse_input_linear(x: FlexTensor, w: FlexTensor, b: FlexTensor) -> FlexTensor {
        run_forward(&x, &w, &b)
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
                let (n, d, h) = dims(&xp, w.primitive());
                let xc = xp.to_contiguous();
                let saved = match xc.dtype() {
                    DType::F32 => Saved::F32(Arc::new(Columns::of(
                        xc.as_slice::<f32>().expect("f32"),
                        n,
                        d,
                    ))),
                    _ => Saved::F64(Arc::new(Columns::of(
                        xc.as_slice::<f64>().expect("f64"),
                        n,
                        d,
                    ))),
                };
                let y = run_forward(&xc, w.primitive(), b.primitive());
                prep.finish((saved, n, h), y)
            }
            OpsKind::UnTracked(prep) => prep.finish(run_forward(&xp, w.primitive(), b.primitive())),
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
