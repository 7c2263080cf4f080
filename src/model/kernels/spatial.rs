//! The CPU fast path of the spatial transformer: grid generation and
//! bilinear sampling fused into one kernel, with its own hand-written
//! backward, registered as a custom autodiff operation of burn's flex
//! backend. Built from generic tensor ops the same sampler costs ~40 ops and
//! 4-9x the time (docs/performance.md); [`crate::model::spatial::sample_shared`] picks
//! this path on flex devices and keeps the generic one elsewhere.
use super::flex_data::{on_floats, tensor, Real};
use burn::backend::autodiff::{
    checkpoint::{base::Checkpointer, strategy::CheckpointStrategy},
    grads::Gradients,
    ops::{Backward, Ops, OpsKind},
    NodeId,
};
use burn::backend::{
    backend_extension, flex::FlexTensor, tensor::FloatTensor, Autodiff, Dispatch, Flex,
};
use burn::tensor::Tensor;
use rayon::prelude::*;

#[inline(always)]
fn r<T: Real>(x: f64) -> T {
    T::from(x).expect("finite constant")
}

/// The content with a one-pixel zero border, so the four corners of any
/// sample point with x0 in [-1, w-1] and y0 in [-1, h-1] need no checks.
pub(super) fn padded<T: Real>(content: &[T], h: usize, w: usize) -> Vec<T> {
    let wp = w + 2;
    let mut p = vec![T::zero(); (h + 2) * wp];
    for i in 0..h {
        p[(i + 1) * wp + 1..(i + 1) * wp + 1 + w].copy_from_slice(&content[i * w..(i + 1) * w]);
    }
    p
}

/// Normalised coordinates of the pixel centres of a size-n axis
/// (align_corners = false).
fn grid<T: Real>(n: usize) -> Vec<T> {
    (0..n)
        .map(|k| r::<T>((2 * k + 1) as f64 / n as f64 - 1.0))
        .collect()
}

/// Sum of a slice in 8 interleaved lanes, so the compiler can keep them in
/// one vector register (a single running sum cannot be reordered).
#[inline(always)]
fn sum_lanes<T: Real>(a: &[T]) -> T {
    let mut lanes = [T::zero(); 8];
    let chunks = a.chunks_exact(8);
    let rest = chunks.remainder();
    for c in chunks {
        for (l, &v) in lanes.iter_mut().zip(c) {
            *l = *l + v;
        }
    }
    let mut s = T::zero();
    for &v in lanes.iter().chain(rest) {
        s = s + v;
    }
    s
}

/// Sum of a * b in 8 interleaved lanes.
#[inline(always)]
pub fn dot_lanes<T: Real>(a: &[T], b: &[T]) -> T {
    let mut lanes = [T::zero(); 8];
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let whole = n / 8 * 8;
    for (ca, cb) in a[..whole].chunks_exact(8).zip(b[..whole].chunks_exact(8)) {
        for ((l, &x), &y) in lanes.iter_mut().zip(ca).zip(cb) {
            *l = *l + x * y;
        }
    }
    let mut s = T::zero();
    for &v in &lanes {
        s = s + v;
    }
    for j in whole..n {
        s = s + a[j] * b[j];
    }
    s
}

/// One output row's sample points and their four corner values, computed in
/// branch-free passes the compiler vectorises (the gathers and scatters stay
/// scalar). A point off the image (or NaN, or inf) gets corner index 0 and
/// mask 0, so its value and gradients are multiplied away.
struct Row<T> {
    /// Padded index of the top-left corner.
    k: Vec<i32>,
    /// Fractional offsets.
    fx: Vec<T>,
    fy: Vec<T>,
    /// 1 on the image, 0 off it.
    m: Vec<T>,
    /// Corner values 00, 01, 10, 11.
    v: [Vec<T>; 4],
    /// Per-pixel scratch: output value, then the loss gradient.
    go: Vec<T>,
    /// Per-pixel corner weights times the gradient, and the x / y gradients.
    wt: [Vec<T>; 4],
    gx: Vec<T>,
    gy: Vec<T>,
}

/// The geometry shared by all kernels: image size, grid, content padding.
struct Geometry<T> {
    h: usize,
    w: usize,
    xg: Vec<T>,
    yg: Vec<T>,
    /// d(pixel x) / d(normalised x), and for y.
    sx: T,
    sy: T,
}

impl<T: Real> Geometry<T> {
    fn new(h: usize, w: usize) -> Self {
        Self {
            h,
            w,
            xg: grid(w),
            yg: grid(h),
            sx: r(w as f64 / 2.0),
            sy: r(h as f64 / 2.0),
        }
    }

    fn wp(&self) -> usize {
        self.w + 2
    }

    fn row(&self) -> Row<T> {
        let z = || vec![T::zero(); self.w];
        Row {
            k: vec![0; self.w],
            fx: z(),
            fy: z(),
            m: z(),
            v: [z(), z(), z(), z()],
            go: z(),
            wt: [z(), z(), z(), z()],
            gx: z(),
            gy: z(),
        }
    }
}

impl<T: Real> Row<T> {
    /// Locates row `i` of pose (c, s, tx, ty) on the padded content `pc`
    /// and gathers the corners; leaves each pixel's bilinear value in `go`.
    #[inline(always)]
    fn sample(&mut self, g: &Geometry<T>, pc: &[T], pose: &[T], i: usize) {
        let (c, s, tx, ty) = (pose[0], pose[1], pose[2], pose[3]);
        let y = g.yg[i];
        let (bx, by) = (tx - s * y, ty + c * y);
        let (w, wp) = (g.w, g.wp() as i32);
        let (wf, hf) = (r::<T>(w as f64), r::<T>(g.h as f64));
        let (half, one, m1) = (r::<T>(0.5), T::one(), -T::one());
        let xg = &g.xg[..w];
        let (k, fx, fy, m) = (
            &mut self.k[..w],
            &mut self.fx[..w],
            &mut self.fy[..w],
            &mut self.m[..w],
        );
        for j in 0..w {
            let ix = (bx + c * xg[j] + one) * g.sx - half;
            let iy = (by + s * xg[j] + one) * g.sy - half;
            let ok = ix > m1 && ix < wf && iy > m1 && iy < hf;
            // ix > -1, so floor(ix + 1) >= 0 is the padded column.
            let ix1 = if ok { ix + one } else { one };
            let iy1 = if ok { iy + one } else { one };
            let (x0, y0) = (ix1.floor(), iy1.floor());
            fx[j] = ix1 - x0;
            fy[j] = iy1 - y0;
            let (xi, yi): (i32, i32) = (x0.as_(), y0.as_());
            k[j] = yi * wp + xi;
            m[j] = if ok { one } else { T::zero() };
        }
        let wpu = g.wp();
        let [v0, v1, v2, v3] = &mut self.v;
        for j in 0..w {
            // One range check for the four corners.
            let kk = self.k[j] as usize;
            let q = &pc[kk..kk + wpu + 2];
            v0[j] = q[0];
            v1[j] = q[1];
            v2[j] = q[wpu];
            v3[j] = q[wpu + 1];
        }
        let (v0, v1, v2, v3) = (&v0[..w], &v1[..w], &v2[..w], &v3[..w]);
        let (fx, fy, m, out) = (
            &self.fx[..w],
            &self.fy[..w],
            &self.m[..w],
            &mut self.go[..w],
        );
        for j in 0..w {
            let top = v0[j] + fx[j] * (v1[j] - v0[j]);
            let bot = v2[j] + fx[j] * (v3[j] - v2[j]);
            out[j] = m[j] * (top + fy[j] * (bot - top));
        }
    }

    /// Adds the gradients of row `i` given d loss / d value in `go` (already
    /// masked): the content's into the padded buffer `gpad` (skipped when
    /// None: data images need none), the pose's (d cos, d sin, d tx, d ty)
    /// into `dp`.
    #[inline(always)]
    fn accumulate(&mut self, g: &Geometry<T>, gpad: Option<&mut [T]>, dp: &mut [T; 4], i: usize) {
        let w = g.w;
        let one = T::one();
        let (fx, fy, go) = (&self.fx[..w], &self.fy[..w], &self.go[..w]);
        let [v0, v1, v2, v3] = &self.v;
        let (v0, v1, v2, v3) = (&v0[..w], &v1[..w], &v2[..w], &v3[..w]);
        let [w0, w1, w2, w3] = &mut self.wt;
        let (w0, w1, w2, w3) = (&mut w0[..w], &mut w1[..w], &mut w2[..w], &mut w3[..w]);
        let (gx, gy) = (&mut self.gx[..w], &mut self.gy[..w]);
        for j in 0..w {
            let (gx0, gy0) = (one - fx[j], one - fy[j]);
            w0[j] = go[j] * gx0 * gy0;
            w1[j] = go[j] * fx[j] * gy0;
            w2[j] = go[j] * gx0 * fy[j];
            w3[j] = go[j] * fx[j] * fy[j];
            gx[j] = go[j] * g.sx * (gy0 * (v1[j] - v0[j]) + fy[j] * (v3[j] - v2[j]));
            gy[j] = go[j] * g.sy * (gx0 * (v2[j] - v0[j]) + fx[j] * (v3[j] - v1[j]));
        }
        let y = g.yg[i];
        let (sgx, sgy) = (sum_lanes(gx), sum_lanes(gy));
        dp[0] = dp[0] + dot_lanes(gx, &g.xg) + y * sgy;
        dp[1] = dp[1] + dot_lanes(gy, &g.xg) - y * sgx;
        dp[2] = dp[2] + sgx;
        dp[3] = dp[3] + sgy;
        let Some(gpad) = gpad else {
            return;
        };
        let wp = g.wp();
        for j in 0..w {
            let kk = self.k[j] as usize;
            let q = &mut gpad[kk..kk + wp + 2];
            q[0] = q[0] + w0[j];
            q[1] = q[1] + w1[j];
            q[wp] = q[wp] + w2[j];
            q[wp + 1] = q[wp + 1] + w3[j];
        }
    }

    /// Turns the values in `go` into the squared error's gradient against
    /// target row `t`, 2 (value - t) masked; returns the row's squared error.
    #[inline(always)]
    fn sq_error_grad(&mut self, t: &[T]) -> T {
        let w = t.len();
        let (go, m) = (&mut self.go[..w], &self.m[..w]);
        let two = r::<T>(2.0);
        // Reuse gx as scratch for the squared differences.
        let d2 = &mut self.gx[..w];
        for j in 0..w {
            let d = go[j] - t[j];
            d2[j] = d * d;
            go[j] = two * d * m[j];
        }
        sum_lanes(d2)
    }
}

/// The padded gradient buffer without its border (which only collected
/// gradient of zeros outside the image), appended to `out`.
fn unpad_into<T: Real>(gpad: &[T], h: usize, w: usize, out: &mut [T]) {
    let wp = w + 2;
    for i in 0..h {
        out[i * w..(i + 1) * w].copy_from_slice(&gpad[(i + 1) * wp + 1..(i + 1) * wp + 1 + w]);
    }
}

/// One sample of [`sq_error_with_grads_kernel`]: its squared error, and the
/// gradients of `weight` times it into `gpad` (padded content, added) and
/// `dp` (pose).
#[multiversion::multiversion(targets = "simd")]
#[allow(clippy::too_many_arguments)]
fn sq_error_grads_one<T: Real>(
    g: &Geometry<T>,
    pc: &[T],
    pose: &[T],
    t: &[T],
    weight: T,
    row: &mut Row<T>,
    gpad: &mut [T],
    dp: &mut [T; 4],
) -> T {
    let mut acc = T::zero();
    for i in 0..g.h {
        row.sample(g, pc, pose, i);
        acc = acc + row.sq_error_grad(&t[i * g.w..(i + 1) * g.w]);
        if weight != T::one() {
            row.go[..g.w].iter_mut().for_each(|v| *v = *v * weight);
        }
        row.accumulate(g, Some(&mut *gpad), dp, i);
    }
    acc
}

/// One sample of [`forward_kernel`] into `out` (h*w), or with a target its
/// squared error only.
#[multiversion::multiversion(targets = "simd")]
fn sample_one<T: Real>(
    g: &Geometry<T>,
    pc: &[T],
    pose: &[T],
    row: &mut Row<T>,
    out: &mut [T],
    target: Option<&[T]>,
) -> T {
    let mut acc = T::zero();
    for i in 0..g.h {
        row.sample(g, pc, pose, i);
        match target {
            Some(t) => acc = acc + row.sq_error_grad(&t[i * g.w..(i + 1) * g.w]),
            None => out[i * g.w..(i + 1) * g.w].copy_from_slice(&row.go[..g.w]),
        }
    }
    acc
}

/// out[n, p] = bilinear sample of `content` (h x w, zero outside) at pose
/// n's grid point p; poses are rows (cos, sin, tx, ty).
pub fn forward_kernel<T: Real>(content: &[T], poses: &[T], h: usize, w: usize) -> Vec<T> {
    let hw = h * w;
    let g = Geometry::new(h, w);
    let pc = padded(content, h, w);
    let mut out = vec![T::zero(); poses.len() / 4 * hw];
    out.par_chunks_mut(hw)
        .zip(poses.par_chunks(4))
        .for_each_init(
            || g.row(),
            |row, (o, p)| {
                sample_one(&g, &pc, p, row, o, None);
            },
        );
    out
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
    let g = Geometry::new(h, w);
    let pc = padded(content, h, w);
    poses
        .par_chunks(4)
        .zip(target.par_chunks(h * w))
        .map_init(
            || g.row(),
            |row, (p, t)| sample_one(&g, &pc, p, row, &mut [], Some(t)),
        )
        .collect()
}

/// Samples per parallel task of the gradient kernels: fixed, so that the
/// content-gradient sums do not depend on the thread count.
const SAMPLES: usize = 32;

/// [`sq_error_kernel`] with gradients, in one pass: returns (loss_n [N],
/// d loss_n / d pose_n [N*4], sum_n weight_n d loss_n / d content [h*w]),
/// weights 1 when `weights` is None. The backward of a sum or mean of the
/// losses (equal weights) needs only the unweighted sum; any other weighting
/// is recomputed exactly with `weights` (the pose gradients of sample n only
/// scale, as loss_n depends on pose n alone).
pub fn sq_error_with_grads_kernel<T: Real>(
    content: &[T],
    poses: &[T],
    target: &[T],
    h: usize,
    w: usize,
    weights: Option<&[T]>,
) -> (Vec<T>, Vec<T>, Vec<T>) {
    let hw = h * w;
    let n = poses.len() / 4;
    let g = Geometry::new(h, w);
    let pc = padded(content, h, w);
    let mut loss = vec![T::zero(); n];
    let mut gpose = vec![T::zero(); 4 * n];
    let parts: Vec<Vec<T>> = loss
        .par_chunks_mut(SAMPLES)
        .zip(gpose.par_chunks_mut(4 * SAMPLES))
        .zip(
            poses
                .par_chunks(4 * SAMPLES)
                .zip(target.par_chunks(hw * SAMPLES)),
        )
        .enumerate()
        .map(|(ci, ((ls, gps), (ps, ts)))| {
            let mut row = g.row();
            let mut gpad = vec![T::zero(); (h + 2) * g.wp()];
            let samples = ls
                .iter_mut()
                .zip(gps.chunks_mut(4))
                .zip(ps.chunks(4).zip(ts.chunks(hw)));
            for (k, ((l, gp), (p, t))) in samples.enumerate() {
                let weight = weights.map_or(T::one(), |wt| wt[ci * SAMPLES + k]);
                let mut dp = [T::zero(); 4];
                *l = sq_error_grads_one(&g, &pc, p, t, weight, &mut row, &mut gpad, &mut dp);
                gp.copy_from_slice(&dp);
            }
            gpad
        })
        .collect();
    let mut total = vec![T::zero(); (h + 2) * g.wp()];
    for part in parts {
        total.iter_mut().zip(part).for_each(|(a, b)| *a = *a + b);
    }
    let mut gsum = vec![T::zero(); hw];
    unpad_into(&total, h, w, &mut gsum);
    (loss, gpose, gsum)
}

/// One sample of [`backward_kernel`]: its pose gradient into `dp`, its
/// content gradient added to `gpad` (when given), from the output gradient
/// `go` (h*w).
#[multiversion::multiversion(targets = "simd")]
fn vjp_one<T: Real>(
    g: &Geometry<T>,
    pc: &[T],
    pose: &[T],
    grad: &[T],
    row: &mut Row<T>,
    mut gpad: Option<&mut [T]>,
    dp: &mut [T; 4],
) {
    for i in 0..g.h {
        row.sample(g, pc, pose, i);
        let w = g.w;
        let gr = &grad[i * w..(i + 1) * w];
        for ((o, &gv), &m) in row.go[..w].iter_mut().zip(gr).zip(&row.m[..w]) {
            *o = gv * m;
        }
        row.accumulate(g, gpad.as_deref_mut(), dp, i);
    }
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
    let n = poses.len() / 4;
    let g = Geometry::new(h, w);
    let pc = padded(content, h, w);
    // Each chunk of samples accumulates its own (padded) content gradient.
    let chunk = n.div_ceil(rayon::current_num_threads().max(1)).max(1);
    let parts: Vec<(Vec<T>, Vec<T>)> = poses
        .par_chunks(4 * chunk)
        .zip(grad.par_chunks(hw * chunk))
        .map(|(ps, gs)| {
            let mut row = g.row();
            let mut gc = vec![T::zero(); (h + 2) * g.wp()];
            let mut gp = vec![T::zero(); ps.len()];
            for ((p, go), dpo) in ps.chunks(4).zip(gs.chunks(hw)).zip(gp.chunks_mut(4)) {
                let mut dp = [T::zero(); 4];
                vjp_one(&g, &pc, p, go, &mut row, Some(&mut gc), &mut dp);
                dpo.copy_from_slice(&dp);
            }
            (gc, gp)
        })
        .collect();
    merge_parts(parts, h, w)
}

/// The gradients of a shared content and its per-sample parameters from
/// chunks of samples, each (padded content gradient, the chunk's
/// per-sample gradients): the content parts summed in chunk order and
/// unpadded, the per-sample ones concatenated.
pub(super) fn merge_parts<T: Real>(
    parts: Vec<(Vec<T>, Vec<T>)>,
    h: usize,
    w: usize,
) -> (Vec<T>, Vec<T>) {
    let mut gc_pad = vec![T::zero(); (h + 2) * (w + 2)];
    let mut per_sample = Vec::new();
    for (c, p) in parts {
        for (a, b) in gc_pad.iter_mut().zip(c) {
            *a = *a + b;
        }
        per_sample.extend(p);
    }
    let mut gc = vec![T::zero(); h * w];
    unpad_into(&gc_pad, h, w, &mut gc);
    (gc, per_sample)
}

/// out[n] = bilinear sample of image n of `content` (N*h*w) at pose n.
pub fn forward_each_kernel<T: Real>(content: &[T], poses: &[T], h: usize, w: usize) -> Vec<T> {
    let hw = h * w;
    let g = Geometry::new(h, w);
    let mut out = vec![T::zero(); poses.len() / 4 * hw];
    out.par_chunks_mut(hw)
        .zip(poses.par_chunks(4).zip(content.par_chunks(hw)))
        .for_each_init(
            || g.row(),
            |row, (o, (p, c))| {
                sample_one(&g, &padded(c, h, w), p, row, o, None);
            },
        );
    out
}

/// Vector-Jacobian product of [`forward_each_kernel`]: gradients of the
/// content (N*h*w) and the poses (N*4) from the output gradient (N*h*w).
pub fn backward_each_kernel<T: Real>(
    content: &[T],
    poses: &[T],
    grad: &[T],
    h: usize,
    w: usize,
    want_content: bool,
) -> (Vec<T>, Vec<T>) {
    let hw = h * w;
    let n = poses.len() / 4;
    let g = Geometry::new(h, w);
    // Frames under an attention window are data: no content gradient.
    let mut gc = vec![T::zero(); if want_content { n * hw } else { 0 }];
    let mut gp = vec![T::zero(); 4 * n];
    if !want_content {
        gp.par_chunks_mut(4)
            .zip(
                content
                    .par_chunks(hw)
                    .zip(poses.par_chunks(4))
                    .zip(grad.par_chunks(hw)),
            )
            .for_each_init(
                || g.row(),
                |row, (gpn, ((c, p), go))| {
                    let mut dp = [T::zero(); 4];
                    vjp_one(&g, &padded(c, h, w), p, go, row, None, &mut dp);
                    gpn.copy_from_slice(&dp);
                },
            );
        return (gc, gp);
    }
    gc.par_chunks_mut(hw)
        .zip(gp.par_chunks_mut(4))
        .zip(
            content
                .par_chunks(hw)
                .zip(poses.par_chunks(4))
                .zip(grad.par_chunks(hw)),
        )
        .for_each_init(
            || (g.row(), vec![T::zero(); (h + 2) * g.wp()]),
            |(row, gpad), ((gcn, gpn), ((c, p), go))| {
                gpad.fill(T::zero());
                let mut dp = [T::zero(); 4];
                vjp_one(
                    &g,
                    &padded(c, h, w),
                    p,
                    go,
                    row,
                    Some(&mut gpad[..]),
                    &mut dp,
                );
                gpn.copy_from_slice(&dp);
                unpad_into(gpad, h, w, gcn);
            },
        );
    (gc, gp)
}

/// Pose gradients of the per-sample sampler [N*4] when the loss gradient of
/// output pixel p of sample n is `go(n, p)`, asked only where the output
/// depends on the pose (some corner differs from the others); elsewhere the
/// derivative is zero and `go` is never called. For attention windows whose
/// output feeds a layer: the gradient of a pixel costs a dot product, and few
/// pixels sit on an object's edge.
pub fn pose_grad_each<T: Real>(
    images: &[T],
    poses: &[T],
    h: usize,
    w: usize,
    go: &(impl Fn(usize, usize) -> T + Sync),
) -> Vec<T> {
    let hw = h * w;
    let g = Geometry::new(h, w);
    let mut gp = vec![T::zero(); poses.len()];
    gp.par_chunks_mut(4)
        .enumerate()
        .zip(images.par_chunks(hw).zip(poses.par_chunks(4)))
        .for_each_init(
            || g.row(),
            |row, ((n, gpn), (img, p))| {
                let mut dp = [T::zero(); 4];
                pose_grad_one(&g, &padded(img, h, w), p, n, go, row, &mut dp);
                gpn.copy_from_slice(&dp);
            },
        );
    gp
}

/// One sample of [`pose_grad_each`].
#[multiversion::multiversion(targets = "simd")]
fn pose_grad_one<T: Real, F: Fn(usize, usize) -> T>(
    g: &Geometry<T>,
    pc: &[T],
    pose: &[T],
    n: usize,
    go: &F,
    row: &mut Row<T>,
    dp: &mut [T; 4],
) {
    let w = g.w;
    for i in 0..g.h {
        row.sample(g, pc, pose, i);
        for j in 0..w {
            let [v0, v1, v2, v3] = [row.v[0][j], row.v[1][j], row.v[2][j], row.v[3][j]];
            let flat = v0 == v1 && v0 == v2 && v0 == v3;
            row.go[j] = if row.m[j] == T::zero() || flat {
                T::zero()
            } else {
                go(n, i * w + j)
            };
        }
        row.accumulate(g, None, dp, i);
    }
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
    /// Image n of content [N, h*w] sampled at pose n of poses [N, 4]: [N, h*w].
    fn spatial_sample_each(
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

    fn spatial_sample_each(
        content: FlexTensor,
        poses: FlexTensor,
        h: usize,
        w: usize,
    ) -> FlexTensor {
        let shape = vec![poses.layout().shape()[0], h * w];
        on_floats!(&[&content, &poses], |d| tensor(
            forward_each_kernel(d[0], d[1], h, w),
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

/// What the squared-error backward keeps: the per-sample pose gradients
/// [N, 4], the unweighted content-gradient sum [h*w], and the inputs for an
/// exact recomputation under unequal weights.
#[derive(Debug, Clone)]
struct SqErrorState {
    gpose: FlexTensor,
    gsum: FlexTensor,
    content: FlexTensor,
    poses: FlexTensor,
    target: FlexTensor,
    h: usize,
    w: usize,
}

impl Backward<Flex, 2> for SqErrorBackward {
    type State = SqErrorState;

    fn backward(
        self,
        ops: Ops<Self::State, 2>,
        grads: &mut Gradients,
        _checkpointer: &mut Checkpointer,
    ) {
        let [node_content, node_poses] = ops.parents;
        let grad = grads.consume::<Flex>(&ops.node);
        let st = ops.state;
        let (n, hw) = (st.gpose.layout().shape()[0], st.h * st.w);
        let (h, w) = (st.h, st.w);
        let (gc, gp) = on_floats!(
            &[
                &grad,
                &st.gpose,
                &st.gsum,
                &st.content,
                &st.poses,
                &st.target
            ],
            |d| {
                let (g, gpose, gsum) = (d[0], d[1], d[2]);
                let gp: Vec<_> = gpose
                    .chunks(4)
                    .zip(g)
                    .flat_map(|(p, &gn)| p.iter().map(move |&v| v * gn))
                    .collect();
                let gc = if g.iter().all(|&x| x == g[0]) {
                    gsum.iter().map(|&v| v * g[0]).collect()
                } else {
                    sq_error_with_grads_kernel(d[3], d[4], d[5], h, w, Some(g)).2
                };
                (tensor(gc, vec![hw]), tensor(gp, vec![n, 4]))
            }
        );
        register(
            grads,
            [node_content.map(|n| n.id), node_poses.map(|n| n.id)],
            [gc, gp],
        );
    }
}

/// Backward of the samplers; `each`: one content image per pose.
#[derive(Debug)]
struct SampleBackward {
    each: bool,
}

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
        let each = self.each;
        let want_content = node_content.is_some();
        let (gc, gp) = on_floats!(&[&content, &poses, &grad], |d| {
            if each {
                let (gc, gp) = backward_each_kernel(d[0], d[1], d[2], h, w, want_content);
                let rows = if want_content { n } else { 0 };
                (tensor(gc, vec![rows, h * w]), tensor(gp, vec![n, 4]))
            } else {
                let (gc, gp) = backward_kernel(d[0], d[1], d[2], h, w);
                (tensor(gc, vec![h * w]), tensor(gp, vec![n, 4]))
            }
        });
        register(
            grads,
            [node_content.map(|n| n.id), node_poses.map(|n| n.id)],
            [gc, gp],
        );
    }
}

/// The autodiff wrapper of both samplers.
fn autodiff_sample<C: CheckpointStrategy>(
    each: bool,
    content: FloatTensor<Autodiff<Flex, C>>,
    poses: FloatTensor<Autodiff<Flex, C>>,
    h: usize,
    w: usize,
) -> FloatTensor<Autodiff<Flex, C>> {
    let run = |c: FlexTensor, p: FlexTensor| {
        if each {
            Flex::spatial_sample_each(c, p, h, w)
        } else {
            Flex::spatial_sample(c, p, h, w)
        }
    };
    match (SampleBackward { each })
        .prepare::<C>([content.node(), poses.node()])
        .compute_bound()
        .stateful()
    {
        OpsKind::Tracked(prep) => {
            let c = content.primitive().clone();
            let p = poses.primitive().clone();
            let out = run(c.clone(), p.clone());
            prep.finish((c, p, h, w), out)
        }
        OpsKind::UnTracked(prep) => {
            prep.finish(run(content.into_primitive(), poses.into_primitive()))
        }
    }
}

impl<C: CheckpointStrategy> SpatialBackend for Autodiff<Flex, C> {
    fn spatial_sample(
        content: FloatTensor<Self>,
        poses: FloatTensor<Self>,
        h: usize,
        w: usize,
    ) -> FloatTensor<Self> {
        autodiff_sample::<C>(false, content, poses, h, w)
    }
    fn spatial_sample_each(
        content: FloatTensor<Self>,
        poses: FloatTensor<Self>,
        h: usize,
        w: usize,
    ) -> FloatTensor<Self> {
        autodiff_sample::<C>(true, content, poses, h, w)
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
                let (c, p) = (content.primitive().clone(), poses.primitive().clone());
                let (loss, gpose, gsum) = on_floats!(&[&c, &p, &t], |d| {
                    let (l, gp, gs) = sq_error_with_grads_kernel(d[0], d[1], d[2], h, w, None);
                    (
                        tensor(l, vec![n]),
                        tensor(gp, vec![n, 4]),
                        tensor(gs, vec![h * w]),
                    )
                });
                let state = SqErrorState {
                    gpose,
                    gsum,
                    content: c,
                    poses: p,
                    target: t,
                    h,
                    w,
                };
                prep.finish(state, loss)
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

/// Samples image n of `content` [N, h*w] at pose n of `poses` [N, 4] with
/// the fused flex kernel.
pub fn sample_each(content: Tensor<2>, poses: Tensor<2>, h: usize, w: usize) -> Tensor<2> {
    Tensor::<2>::from_dispatch(<Dispatch as SpatialBackend>::spatial_sample_each(
        content.into_dispatch(),
        poses.into_dispatch(),
        h,
        w,
    ))
}
