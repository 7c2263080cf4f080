//! The CPU fast path of the spatial transformer: grid generation and
//! bilinear sampling fused into one kernel, with its own hand-written
//! backward, registered as a custom autodiff operation of burn's flex
//! backend. Built from generic tensor ops the same sampler costs ~40 ops and
//! 4-9x the time (notes/burn.md); [`super::spatial::sample_shared`] picks
//! this path on flex devices and keeps the generic one elsewhere.
use burn::backend::autodiff::{
    checkpoint::{base::Checkpointer, strategy::CheckpointStrategy},
    grads::Gradients,
    ops::{Backward, Ops, OpsKind},
    NodeId,
};
use burn::backend::{
    backend_extension, flex::FlexTensor, tensor::FloatTensor, Autodiff, Dispatch, Flex,
};
use burn::tensor::{DType, Tensor, TensorData};
use rayon::prelude::*;

/// Float types the kernels run in (f32 for training, f64 for gradient checks).
pub trait Real:
    num_traits::Float + num_traits::AsPrimitive<usize> + Send + Sync + Copy + 'static
{
}
impl Real for f32 {}
impl Real for f64 {}

#[inline(always)]
fn r<T: Real>(x: f64) -> T {
    T::from(x).expect("finite constant")
}

/// The content with a one-pixel zero border, so the four corners of any
/// sample point with x0 in [-1, w-1] and y0 in [-1, h-1] need no checks.
fn padded<T: Real>(content: &[T], h: usize, w: usize) -> Vec<T> {
    let wp = w + 2;
    let mut p = vec![T::zero(); (h + 2) * wp];
    for i in 0..h {
        p[(i + 1) * wp + 1..(i + 1) * wp + 1 + w].copy_from_slice(&content[i * w..(i + 1) * w]);
    }
    p
}

/// Where a sample point (xs, ys) falls: the padded index of its top-left
/// corner and the fractional offsets; None when all four corners are outside
/// (the sample is zero, and so is its gradient). Rejects NaN too.
#[inline(always)]
fn locate<T: Real>(xs: T, ys: T, h: usize, w: usize) -> Option<(usize, T, T)> {
    let half = r::<T>(0.5);
    let ix = (xs + T::one()) * r::<T>(w as f64) * half - half;
    let iy = (ys + T::one()) * r::<T>(h as f64) * half - half;
    let m1 = -T::one();
    if !(ix > m1 && ix < r::<T>(w as f64) && iy > m1 && iy < r::<T>(h as f64)) {
        return None;
    }
    // ix > -1, so truncating ix + 1 floors it (plus one: the padded index).
    let xp: usize = (ix + T::one()).as_();
    let yp: usize = (iy + T::one()).as_();
    let fx = ix + T::one() - r::<T>(xp as f64);
    let fy = iy + T::one() - r::<T>(yp as f64);
    Some((yp * (w + 2) + xp, fx, fy))
}

/// Normalised coordinates of the pixel centres of a size-n axis
/// (align_corners = false).
fn grid<T: Real>(n: usize) -> Vec<T> {
    (0..n)
        .map(|k| r::<T>((2 * k + 1) as f64 / n as f64 - 1.0))
        .collect()
}

/// out[n, p] = bilinear sample of `content` (h x w, zero outside) at pose
/// n's grid point p; poses are rows (cos, sin, tx, ty).
pub fn forward_kernel<T: Real>(content: &[T], poses: &[T], h: usize, w: usize) -> Vec<T> {
    let hw = h * w;
    let wp = w + 2;
    let pc = padded(content, h, w);
    let (xg, yg) = (grid::<T>(w), grid::<T>(h));
    let mut out = vec![T::zero(); poses.len() / 4 * hw];
    out.par_chunks_mut(hw)
        .zip(poses.par_chunks(4))
        .for_each(|(row, p)| {
            let (c, s, tx, ty) = (p[0], p[1], p[2], p[3]);
            for (i, &y) in yg.iter().enumerate() {
                let (bx, by) = (tx - s * y, ty + c * y);
                for (j, &x) in xg.iter().enumerate() {
                    if let Some((k, fx, fy)) = locate(bx + c * x, by + s * x, h, w) {
                        row[i * w + j] = sample_at(&pc, k, wp, fx, fy).1;
                    }
                }
            }
        });
    out
}

/// The four corner values (00, 01, 10, 11) at padded index `k` and their
/// bilinear blend at fractions (fx, fy).
#[inline(always)]
fn sample_at<T: Real>(pc: &[T], k: usize, wp: usize, fx: T, fy: T) -> ([T; 4], T) {
    let v = [pc[k], pc[k + 1], pc[k + wp], pc[k + wp + 1]];
    let top = v[0] + fx * (v[1] - v[0]);
    let bot = v[2] + fx * (v[3] - v[2]);
    (v, top + fy * (bot - top))
}

/// Adds one output pixel's contribution to the gradients: `go` is d loss /
/// d out at a sample point with padded corner index `k`, fractions (fx, fy),
/// corner values `v` (00, 01, 10, 11) and grid coordinates (x, y); the content
/// gradient goes into the padded buffer `gpad`, the pose gradient into `dp`
/// (d cos, d sin, d tx, d ty).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn accumulate<T: Real>(
    gpad: &mut [T],
    dp: &mut [T; 4],
    k: usize,
    wp: usize,
    f: (T, T),
    v: [T; 4],
    go: T,
    scale: (T, T),
    xy: (T, T),
) {
    let ((fx, fy), (sx, sy), (x, y)) = (f, scale, xy);
    let (gx0, gx1) = (T::one() - fx, fx);
    let (gy0, gy1) = (T::one() - fy, fy);
    gpad[k] = gpad[k] + go * gx0 * gy0;
    gpad[k + 1] = gpad[k + 1] + go * gx1 * gy0;
    gpad[k + wp] = gpad[k + wp] + go * gx0 * gy1;
    gpad[k + wp + 1] = gpad[k + wp + 1] + go * gx1 * gy1;
    let [v00, v01, v10, v11] = v;
    let gxs = go * sx * (gy0 * (v01 - v00) + gy1 * (v11 - v10));
    let gys = go * sy * (gx0 * (v10 - v00) + gx1 * (v11 - v01));
    dp[0] = dp[0] + gxs * x + gys * y;
    dp[1] = dp[1] + gys * x - gxs * y;
    dp[2] = dp[2] + gxs;
    dp[3] = dp[3] + gys;
}

/// The padded gradient buffer without its border (which only collected
/// gradient of zeros outside the image), appended to `out`.
fn unpad_into<T: Real>(gpad: &[T], h: usize, w: usize, out: &mut [T]) {
    let wp = w + 2;
    for i in 0..h {
        out[i * w..(i + 1) * w].copy_from_slice(&gpad[(i + 1) * wp + 1..(i + 1) * wp + 1 + w]);
    }
}

/// Per-sample squared error of [`forward_kernel`]'s output against `target`
/// (N*h*w): [N], without materialising the output.
pub fn sq_error_kernel<T: Real>(
    content: &[T],
    poses: &[T],
    target: &[T],
    h: usize,
    w: usize,
) -> Vec<T> {
    let hw = h * w;
    let wp = w + 2;
    let pc = padded(content, h, w);
    let (xg, yg) = (grid::<T>(w), grid::<T>(h));
    poses
        .par_chunks(4)
        .zip(target.par_chunks(hw))
        .map(|(p, t)| {
            let (c, s, tx, ty) = (p[0], p[1], p[2], p[3]);
            let mut acc = T::zero();
            for (i, &y) in yg.iter().enumerate() {
                let (bx, by) = (tx - s * y, ty + c * y);
                for (j, &x) in xg.iter().enumerate() {
                    let out = match locate(bx + c * x, by + s * x, h, w) {
                        Some((k, fx, fy)) => sample_at(&pc, k, wp, fx, fy).1,
                        None => T::zero(),
                    };
                    let d = out - t[i * w + j];
                    acc = acc + d * d;
                }
            }
            acc
        })
        .collect()
}

/// [`sq_error_kernel`] with the per-sample local gradients, in one pass:
/// returns (loss [N], d loss_n / d pose_n [N*4], d loss_n / d content [N*h*w]).
/// The backward then only weighs them by the incoming per-sample gradients,
/// which is exact because loss_n depends on the content and on pose n only.
pub fn sq_error_with_grads_kernel<T: Real>(
    content: &[T],
    poses: &[T],
    target: &[T],
    h: usize,
    w: usize,
) -> (Vec<T>, Vec<T>, Vec<T>) {
    let hw = h * w;
    let wp = w + 2;
    let n = poses.len() / 4;
    let pc = padded(content, h, w);
    let (xg, yg) = (grid::<T>(w), grid::<T>(h));
    let (sx, sy) = (r::<T>(w as f64 / 2.0), r::<T>(h as f64 / 2.0));
    let two = r::<T>(2.0);
    let mut loss = vec![T::zero(); n];
    let mut gpose = vec![T::zero(); 4 * n];
    let mut gcontent = vec![T::zero(); n * hw];
    loss.par_iter_mut()
        .zip(gpose.par_chunks_mut(4))
        .zip(gcontent.par_chunks_mut(hw))
        .zip(poses.par_chunks(4).zip(target.par_chunks(hw)))
        .for_each(|(((l, gp), gc), (p, t))| {
            let (c, s, tx, ty) = (p[0], p[1], p[2], p[3]);
            // The padded layout's border absorbs out-of-image corners; the
            // row is compacted to h*w at the end.
            let mut gpad = vec![T::zero(); (h + 2) * wp];
            let mut acc = T::zero();
            let mut dp = [T::zero(); 4];
            for (i, &y) in yg.iter().enumerate() {
                let (bx, by) = (tx - s * y, ty + c * y);
                for (j, &x) in xg.iter().enumerate() {
                    let tv = t[i * w + j];
                    let Some((k, fx, fy)) = locate(bx + c * x, by + s * x, h, w) else {
                        acc = acc + tv * tv;
                        continue;
                    };
                    let (v, out) = sample_at(&pc, k, wp, fx, fy);
                    let d = out - tv;
                    acc = acc + d * d;
                    accumulate(
                        &mut gpad,
                        &mut dp,
                        k,
                        wp,
                        (fx, fy),
                        v,
                        two * d,
                        (sx, sy),
                        (x, y),
                    );
                }
            }
            *l = acc;
            gp.copy_from_slice(&dp);
            unpad_into(&gpad, h, w, gc);
        });
    (loss, gpose, gcontent)
}

/// The backward of [`sq_error_with_grads_kernel`]: weighs the saved local
/// gradients by the per-sample gradients `g` (N).
pub fn weigh_local_grads<T: Real>(
    g: &[T],
    gpose: &[T],
    gcontent: &[T],
    hw: usize,
) -> (Vec<T>, Vec<T>) {
    let gp = gpose
        .chunks(4)
        .zip(g)
        .flat_map(|(p, &gn)| p.iter().map(move |&v| v * gn))
        .collect();
    let threads = rayon::current_num_threads().max(1);
    let chunk = g.len().div_ceil(threads).max(1);
    let gc = g
        .par_chunks(chunk)
        .zip(gcontent.par_chunks(chunk * hw))
        .map(|(gs, rows)| {
            let mut acc = vec![T::zero(); hw];
            for (&gn, row) in gs.iter().zip(rows.chunks(hw)) {
                for (a, &v) in acc.iter_mut().zip(row) {
                    *a = *a + gn * v;
                }
            }
            acc
        })
        .reduce(
            || vec![T::zero(); hw],
            |mut a, b| {
                a.iter_mut().zip(b).for_each(|(x, y)| *x = *x + y);
                a
            },
        );
    (gc, gp)
}

/// Vector-Jacobian product of the sampler: gradients of the content (h*w)
/// and the poses (N*4), where `grad_out(n, p, out)` is the gradient of the
/// loss with respect to output pixel p of sample n, whose value is `out`.
fn vjp_kernel<T: Real>(
    content: &[T],
    poses: &[T],
    h: usize,
    w: usize,
    grad_out: &(impl Fn(usize, usize, T) -> T + Sync),
) -> (Vec<T>, Vec<T>) {
    let hw = h * w;
    let wp = w + 2;
    let n = poses.len() / 4;
    let pc = padded(content, h, w);
    let (xg, yg) = (grid::<T>(w), grid::<T>(h));
    let (sx, sy) = (r::<T>(w as f64 / 2.0), r::<T>(h as f64 / 2.0));
    // Each chunk of samples accumulates its own (padded) content gradient.
    let chunk = n.div_ceil(rayon::current_num_threads().max(1)).max(1);
    let parts: Vec<(Vec<T>, Vec<T>)> = poses
        .par_chunks(4 * chunk)
        .enumerate()
        .map(|(ci, ps)| {
            let mut gc = vec![T::zero(); (h + 2) * wp];
            let mut gp = vec![T::zero(); ps.len()];
            for (q, p) in ps.chunks(4).enumerate() {
                let sample = ci * chunk + q;
                let (c, s, tx, ty) = (p[0], p[1], p[2], p[3]);
                let mut dp = [T::zero(); 4];
                for (i, &y) in yg.iter().enumerate() {
                    let (bx, by) = (tx - s * y, ty + c * y);
                    for (j, &x) in xg.iter().enumerate() {
                        let Some((k, fx, fy)) = locate(bx + c * x, by + s * x, h, w) else {
                            continue;
                        };
                        let (v, out) = sample_at(&pc, k, wp, fx, fy);
                        let go = grad_out(sample, i * w + j, out);
                        if go != T::zero() {
                            accumulate(&mut gc, &mut dp, k, wp, (fx, fy), v, go, (sx, sy), (x, y));
                        }
                    }
                }
                gp[4 * q..4 * q + 4].copy_from_slice(&dp);
            }
            (gc, gp)
        })
        .collect();
    let mut gc_pad = vec![T::zero(); (h + 2) * wp];
    let mut gp = Vec::with_capacity(4 * n);
    for (c, p) in parts {
        for (a, b) in gc_pad.iter_mut().zip(c) {
            *a = *a + b;
        }
        gp.extend(p);
    }
    let mut gc = vec![T::zero(); hw];
    unpad_into(&gc_pad, h, w, &mut gc);
    (gc, gp)
}

/// Vector-Jacobian product of [`forward_kernel`]: gradients of the content
/// (h*w) and the poses (N*4) from the output gradient (N*h*w).
pub fn backward_kernel<T: Real>(
    content: &[T],
    poses: &[T],
    grad: &[T],
    h: usize,
    w: usize,
) -> (Vec<T>, Vec<T>) {
    let hw = h * w;
    vjp_kernel(content, poses, h, w, &|n, p, _| grad[n * hw + p])
}

/// Runs `f` on the tensors' data as f32 or f64, whichever they hold.
fn with_data<R>(
    ts: &[&FlexTensor],
    f32_op: impl FnOnce(&[&[f32]]) -> R,
    f64_op: impl FnOnce(&[&[f64]]) -> R,
) -> R {
    let ts: Vec<FlexTensor> = ts.iter().map(|t| t.to_contiguous()).collect();
    match ts[0].dtype() {
        DType::F32 => f32_op(
            &ts.iter()
                .map(|t| t.as_slice::<f32>().expect("f32 tensor"))
                .collect::<Vec<_>>(),
        ),
        DType::F64 => f64_op(
            &ts.iter()
                .map(|t| t.as_slice::<f64>().expect("f64 tensor"))
                .collect::<Vec<_>>(),
        ),
        other => panic!("spatial transformer: unsupported float type {other:?}"),
    }
}

/// [`with_data`] with one body for both float types (the body is generic
/// code instantiated twice).
macro_rules! on_floats {
    ($ts:expr, |$d:ident| $body:expr) => {
        with_data($ts, |$d| $body, |$d| $body)
    };
}

fn tensor<T: Real + burn::tensor::Element>(v: Vec<T>, shape: Vec<usize>) -> FlexTensor {
    FlexTensor::from_data(TensorData::new(v, shape))
}

/// The fused sampler as a backend operation.
#[backend_extension(Flex, Autodiff)]
pub trait SpatialBackend: burn::backend::Backend {
    /// content [h*w] sampled at poses [N, 4] (cos, sin, tx, ty): [N, h*w].
    fn spatial_sample(
        content: FloatTensor<Self>,
        poses: FloatTensor<Self>,
        h: usize,
        w: usize,
    ) -> FloatTensor<Self>;
    /// Per-sample squared error of `spatial_sample` against `target` [N, h*w]: [N].
    fn spatial_sq_error(
        content: FloatTensor<Self>,
        poses: FloatTensor<Self>,
        target: FloatTensor<Self>,
        h: usize,
        w: usize,
    ) -> FloatTensor<Self>;
}

impl SpatialBackend for Flex {
    fn spatial_sample(content: FlexTensor, poses: FlexTensor, h: usize, w: usize) -> FlexTensor {
        let shape = vec![poses.layout().shape()[0], h * w];
        on_floats!(&[&content, &poses], |d| tensor(
            forward_kernel(d[0], d[1], h, w),
            shape.clone()
        ))
    }

    fn spatial_sq_error(
        content: FlexTensor,
        poses: FlexTensor,
        target: FlexTensor,
        h: usize,
        w: usize,
    ) -> FlexTensor {
        let shape = vec![poses.layout().shape()[0]];
        on_floats!(&[&content, &poses, &target], |d| tensor(
            sq_error_kernel(d[0], d[1], d[2], h, w),
            shape.clone()
        ))
    }
}

/// Hands the content and pose gradients to whichever parents are tracked.
fn register(grads: &mut Gradients, parents: [Option<NodeId>; 2], values: [FlexTensor; 2]) {
    for (id, g) in parents.into_iter().zip(values) {
        if let Some(id) = id {
            grads.register::<Flex>(id, g);
        }
    }
}

#[derive(Debug)]
struct SqErrorBackward;

impl Backward<Flex, 2> for SqErrorBackward {
    /// The local gradients d loss_n / d pose_n [N, 4] and d loss_n / d content [N, h*w].
    type State = (FlexTensor, FlexTensor, usize);

    fn backward(
        self,
        ops: Ops<Self::State, 2>,
        grads: &mut Gradients,
        _checkpointer: &mut Checkpointer,
    ) {
        let [node_content, node_poses] = ops.parents;
        let grad = grads.consume::<Flex>(&ops.node);
        let (gpose, gcontent, hw) = ops.state;
        let n = gpose.layout().shape()[0];
        let (gc, gp) = on_floats!(&[&grad, &gpose, &gcontent], |d| {
            let (gc, gp) = weigh_local_grads(d[0], d[1], d[2], hw);
            (tensor(gc, vec![hw]), tensor(gp, vec![n, 4]))
        });
        register(
            grads,
            [node_content.map(|n| n.id), node_poses.map(|n| n.id)],
            [gc, gp],
        );
    }
}

#[derive(Debug)]
struct SampleBackward;

impl Backward<Flex, 2> for SampleBackward {
    type State = (FlexTensor, FlexTensor, usize, usize);

    fn backward(
        self,
        ops: Ops<Self::State, 2>,
        grads: &mut Gradients,
        _checkpointer: &mut Checkpointer,
    ) {
        let [node_content, node_poses] = ops.parents;
        let grad = grads.consume::<Flex>(&ops.node);
        let (content, poses, h, w) = ops.state;
        let n = poses.layout().shape()[0];
        let (gc, gp) = on_floats!(&[&content, &poses, &grad], |d| {
            let (gc, gp) = backward_kernel(d[0], d[1], d[2], h, w);
            (tensor(gc, vec![h * w]), tensor(gp, vec![n, 4]))
        });
        register(
            grads,
            [node_content.map(|n| n.id), node_poses.map(|n| n.id)],
            [gc, gp],
        );
    }
}

impl<C: CheckpointStrategy> SpatialBackend for Autodiff<Flex, C> {
    fn spatial_sample(
        content: FloatTensor<Self>,
        poses: FloatTensor<Self>,
        h: usize,
        w: usize,
    ) -> FloatTensor<Self> {
        match SampleBackward
            .prepare::<C>([content.node(), poses.node()])
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(prep) => {
                let c = content.primitive().clone();
                let p = poses.primitive().clone();
                let out = Flex::spatial_sample(c.clone(), p.clone(), h, w);
                prep.finish((c, p, h, w), out)
            }
            OpsKind::UnTracked(prep) => prep.finish(Flex::spatial_sample(
                content.into_primitive(),
                poses.into_primitive(),
                h,
                w,
            )),
        }
    }
    fn spatial_sq_error(
        content: FloatTensor<Self>,
        poses: FloatTensor<Self>,
        target: FloatTensor<Self>,
        h: usize,
        w: usize,
    ) -> FloatTensor<Self> {
        let t = target.into_primitive();
        match SqErrorBackward
            .prepare::<C>([content.node(), poses.node()])
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(prep) => {
                let n = poses.primitive().layout().shape()[0];
                let (loss, gpose, gcontent) =
                    on_floats!(&[content.primitive(), poses.primitive(), &t], |d| {
                        let (l, gp, gc) = sq_error_with_grads_kernel(d[0], d[1], d[2], h, w);
                        (
                            tensor(l, vec![n]),
                            tensor(gp, vec![n, 4]),
                            tensor(gc, vec![n, h * w]),
                        )
                    });
                prep.finish((gpose, gcontent, h * w), loss)
            }
            OpsKind::UnTracked(prep) => prep.finish(Flex::spatial_sq_error(
                content.into_primitive(),
                poses.into_primitive(),
                t,
                h,
                w,
            )),
        }
    }
}

/// Per-sample squared error of the fused sampler against `target` [N, h*w]
/// (the target is data: no gradient flows to it).
pub fn sq_error(
    content: Tensor<1>,
    poses: Tensor<2>,
    target: Tensor<2>,
    h: usize,
    w: usize,
) -> Tensor<1> {
    Tensor::<1>::from_dispatch(<Dispatch as SpatialBackend>::spatial_sq_error(
        content.into_dispatch(),
        poses.into_dispatch(),
        target.detach().into_dispatch(),
        h,
        w,
    ))
}

/// Samples `content` [h*w] at `poses` [N, 4] with the fused flex kernel.
pub fn sample(content: Tensor<1>, poses: Tensor<2>, h: usize, w: usize) -> Tensor<2> {
    Tensor::<2>::from_dispatch(<Dispatch as SpatialBackend>::spatial_sample(
        content.into_dispatch(),
        poses.into_dispatch(),
        h,
        w,
    ))
}
