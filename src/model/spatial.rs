//! The spatial transformer: an affine grid and bilinear sampling with zero
//! padding (PyTorch's `affine_grid` + `grid_sample` semantics with
//! align_corners = false), differentiable in the content image and the pose.
//!
//! A pose is (cos, sin, tx, ty) per sample: output pixel p shows the content
//! at [[cos, -sin], [sin, cos]] p + (tx, ty), the reference's inverse
//! transform. Non-finite poses sample nothing (zeros), never NaN.
use burn::tensor::{Device, Int, Tensor};

/// Output pixel centres of an H x W image in normalised coordinates:
/// (x_j, y_i) = ((2j + 1)/W - 1, (2i + 1)/H - 1), flattened row-major, [1, H*W].
pub fn base_grid(h: usize, w: usize, device: &Device) -> (Tensor<2>, Tensor<2>) {
    let mut xs = Vec::with_capacity(h * w);
    let mut ys = Vec::with_capacity(h * w);
    for i in 0..h {
        for j in 0..w {
            xs.push((2 * j + 1) as f32 / w as f32 - 1.0);
            ys.push((2 * i + 1) as f32 / h as f32 - 1.0);
        }
    }
    let t = |v: Vec<f32>| Tensor::<1>::from_floats(v.as_slice(), device).reshape([1, h * w]);
    (t(xs), t(ys))
}

/// A pose per sample, each [N, 1]: the affine map [[c, -s, tx], [s, c, ty]]
/// from output to content coordinates.
#[derive(Debug, Clone)]
pub struct Pose {
    /// cos of the rotation.
    pub cos: Tensor<2>,
    /// sin of the rotation.
    pub sin: Tensor<2>,
    /// x translation (normalised units).
    pub tx: Tensor<2>,
    /// y translation (normalised units).
    pub ty: Tensor<2>,
}

impl Pose {
    /// The reference's `theta_inv`: the content rotated by the latent angle
    /// with unit-circle coordinates (c, s) and moved by (x, y) (normalised
    /// units): [[c, -s, -x c + y s], [s, c, -x s - y c]].
    pub fn placing(c: Tensor<2>, s: Tensor<2>, x: Tensor<2>, y: Tensor<2>) -> Self {
        let tx = x.clone().mul(c.clone()).neg().add(y.clone().mul(s.clone()));
        let ty = x.mul(s.clone()).neg().sub(y.mul(c.clone()));
        Self {
            cos: c,
            sin: s,
            tx,
            ty,
        }
    }

    /// A pose from rows (cos, sin, tx, ty) [N, 4] (the inverse of [`Self::packed`]).
    pub fn from_packed(p: Tensor<2>) -> Self {
        let col = |j: usize| p.clone().narrow(1, j, 1);
        Self {
            cos: col(0),
            sin: col(1),
            tx: col(2),
            ty: col(3),
        }
    }

    /// The pose as rows (cos, sin, tx, ty): [N, 4].
    pub fn packed(&self) -> Tensor<2> {
        Tensor::cat(
            vec![
                self.cos.clone(),
                self.sin.clone(),
                self.tx.clone(),
                self.ty.clone(),
            ],
            1,
        )
    }

    /// An attention window: output pixel p shows the image at p + (x, y),
    /// so the point (x, y) lands in the centre.
    pub fn window(x: Tensor<2>, y: Tensor<2>) -> Self {
        Self {
            cos: x.ones_like(),
            sin: x.zeros_like(),
            tx: x,
            ty: y,
        }
    }

    /// A pure rotation (the pendulum's decoder).
    pub fn rotation(c: Tensor<2>, s: Tensor<2>) -> Self {
        let zero = c.zeros_like();
        Self {
            cos: c,
            sin: s,
            tx: zero.clone(),
            ty: zero,
        }
    }
}

/// Samples `content` [H*W] (one image shared by the whole batch) at each
/// sample's pose: [N, H*W]. On burn's flex CPU backend this is the fused
/// kernel of [`super::kernels::spatial`]; elsewhere the generic version.
pub fn sample_shared(content: Tensor<1>, pose: &Pose, h: usize, w: usize) -> Tensor<2> {
    if super::is_flex(&content.device()) {
        let poses = pose.packed();
        return super::kernels::spatial::sample(content, poses, h, w);
    }
    sample_shared_generic(content, pose, h, w)
}

/// Per-sample squared error sum_p (sample_shared(..)[n, p] - target[n, p])^2,
/// [N]: in training only the error is needed, and on flex the fused kernel
/// computes it without materialising the frames.
pub fn sq_error_shared(
    content: Tensor<1>,
    pose: &Pose,
    target: Tensor<2>,
    h: usize,
    w: usize,
) -> Tensor<1> {
    if super::is_flex(&content.device()) {
        let poses = pose.packed();
        return super::kernels::spatial::sq_error(content, poses, target, h, w);
    }
    let [n, _] = target.dims();
    sample_shared_generic(content, pose, h, w)
        .sub(target)
        .powi_scalar(2)
        .sum_dim(1)
        .reshape([n])
}

/// [`sample_shared`] built from generic tensor ops: runs on any device.
pub fn sample_shared_generic(content: Tensor<1>, pose: &Pose, h: usize, w: usize) -> Tensor<2> {
    let hw = h * w;
    sample_generic(content.reshape([1, hw]), pose, h, w)
}

/// Samples image n of `content` [N, H*W] at pose n: [N, H*W]. The attention
/// windows of the encoders (each frame moved by its own encoded offset). On
/// flex a fused kernel, elsewhere generic tensor ops.
pub fn sample_each(content: Tensor<2>, pose: &Pose, h: usize, w: usize) -> Tensor<2> {
    if super::is_flex(&content.device()) {
        return super::kernels::spatial::sample_each(content, pose.packed(), h, w);
    }
    sample_generic(content, pose, h, w)
}

/// [`sample_each`] built from generic tensor ops: runs on any device.
pub fn sample_each_generic(content: Tensor<2>, pose: &Pose, h: usize, w: usize) -> Tensor<2> {
    sample_generic(content, pose, h, w)
}

/// The generic sampler: `content` is [1, H*W] (shared by all poses) or
/// [N, H*W] (one image per pose).
fn sample_generic(content: Tensor<2>, pose: &Pose, h: usize, w: usize) -> Tensor<2> {
    let device = content.device();
    let (xg, yg) = base_grid(h, w, &device);
    let [n, _] = pose.cos.dims();
    let hw = h * w;
    let [images, _] = content.dims();
    assert!(
        images == 1 || images == n,
        "spatial transformer: {images} content images for {n} poses"
    );
    // One row of content per pose, a broadcast view when shared. Gathered
    // along the rows: the backward is a scatter-add with one GPU thread per
    // row. (A `select` on the flattened content would do the same on the
    // CPU, but burn's GPU backward of it runs one thread over all indices,
    // and on lavapipe it loses most of the gradient from 64 x 64 x 64
    // samples on: tests/gpu.rs.)
    let content = if images == 1 {
        content.expand([n as i64, hw as i64])
    } else {
        content
    };
    let xs = pose
        .cos
        .clone()
        .mul(xg.clone())
        .sub(pose.sin.clone().mul(yg.clone()))
        .add(pose.tx.clone());
    let ys = pose
        .sin
        .clone()
        .mul(xg)
        .add(pose.cos.clone().mul(yg))
        .add(pose.ty.clone());
    // Pixel coordinates in the content image; non-finite poses are moved far
    // outside so they sample zeros.
    let to_px = |v: Tensor<2>, size: usize| {
        let p = v
            .add_scalar(1.0)
            .mul_scalar(size as f64 / 2.0)
            .sub_scalar(0.5);
        let bad = p.clone().is_nan();
        p.mask_fill(bad, -10.0).clamp(-10.0, size as f64 + 10.0)
    };
    let ix = to_px(xs, w);
    let iy = to_px(ys, h);
    let x0 = ix.clone().detach().floor();
    let y0 = iy.clone().detach().floor();
    let wx1 = ix.sub(x0.clone());
    let wy1 = iy.sub(y0.clone());
    let wx0 = wx1.clone().neg().add_scalar(1.0);
    let wy0 = wy1.clone().neg().add_scalar(1.0);
    let corner = |xc: Tensor<2>, yc: Tensor<2>| -> Tensor<2> {
        let inside = xc
            .clone()
            .greater_equal_elem(0.0)
            .bool_and(xc.clone().lower_elem(w as f64))
            .bool_and(yc.clone().greater_equal_elem(0.0))
            .bool_and(yc.clone().lower_elem(h as f64));
        let xi = xc.clamp(0.0, (w - 1) as f64);
        let yi = yc.clamp(0.0, (h - 1) as f64);
        let idx: Tensor<2, Int> = yi.mul_scalar(w as f64).add(xi).int();
        let v = content.clone().gather(1, idx);
        v.mask_fill(inside.bool_not(), 0.0)
    };
    let x1 = x0.clone().add_scalar(1.0);
    let y1 = y0.clone().add_scalar(1.0);
    corner(x0.clone(), y0.clone())
        .mul(wx0.clone().mul(wy0.clone()))
        .add(corner(x1.clone(), y0).mul(wx1.clone().mul(wy0)))
        .add(corner(x0, y1.clone()).mul(wx0.mul(wy1.clone())))
        .add(corner(x1, y1).mul(wx1.mul(wy1)))
}
