//! The CPU fast path of the PAIG U-Net's convolutions: stride 1, odd square
//! kernels, "same" zero padding, with the bias and an optional ReLU fused in.
//! burn-flex runs these as im2col + gemm with a single-threaded layout copy,
//! and its backward (burn's default) takes the weight gradient as a
//! convolution with batch and channels swapped, which for a few-channel
//! U-Net ran at 6-47 GFLOP/s of a 120 GFLOP/s machine.
//!
//! Here every pass is one large product per image, in NCHW with no layout
//! change: forward W [C_out, C_in*k*k] x cols [C_in*k*k, H*W]; the input
//! gradient the same forward with the flipped, transposed kernel (exact for
//! stride 1 and symmetric padding); the weight gradient dY [C_out, H*W] x
//! cols^T (or its transpose, [`transposed_product`]), summed over fixed
//! groups of images in group order, so the result does not depend on the
//! thread count. Registered as a custom autodiff
//! operation of burn's flex backend; other backends keep burn's convolution.
use super::flex_data::{on_floats, register_tracked, tensor, Real};
use super::gemm::{matmul, matmul_into, View, ViewMut};
use burn::backend::autodiff::{
    checkpoint::{base::Checkpointer, strategy::CheckpointStrategy},
    grads::Gradients,
    ops::{Backward, Ops, OpsKind},
};
use burn::backend::{
    backend_extension, flex::FlexTensor, tensor::FloatTensor, Autodiff, Dispatch, Flex,
};
use burn::nn::conv::Conv2d;
use burn::nn::PaddingConfig2d;
use burn::tensor::Tensor;
use rayon::prelude::*;

/// Images per partial sum of the weight gradient (fixed, for determinism).
const GROUP: usize = 4;

/// The shape of one convolution: n images [c_in, h, w] to [c_out, h, w],
/// a k x k kernel (k odd), padding k / 2.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ConvDims {
    /// Images.
    pub n: usize,
    /// Input channels.
    pub c_in: usize,
    /// Output channels.
    pub c_out: usize,
    /// Height.
    pub h: usize,
    /// Width.
    pub w: usize,
    /// Kernel size.
    pub k: usize,
}

impl ConvDims {
    fn hw(&self) -> usize {
        self.h * self.w
    }

    /// Rows of the im2col matrix: c_in * k * k.
    fn kd(&self) -> usize {
        self.c_in * self.k * self.k
    }

    /// Multiply-adds of the forward pass.
    pub fn macs(&self) -> u64 {
        (self.n * self.hw() * self.c_out * self.kd()) as u64
    }
}

/// Whether the fused kernel computes exactly what `layer.forward` does.
pub fn handles(layer: &Conv2d) -> bool {
    let [kh, kw] = layer.kernel_size;
    let p = kh / 2;
    let padding = match layer.padding {
        PaddingConfig2d::Same => true,
        PaddingConfig2d::Explicit(t, l, b, r) => [t, l, b, r] == [p; 4],
        PaddingConfig2d::Valid => kh == 1,
    };
    kh == kw
        && kh % 2 == 1
        && padding
        && layer.stride == [1, 1]
        && layer.dilation == [1, 1]
        && layer.groups == 1
        && layer.bias.is_some()
}

/// Bytes of im2col columns a product reads at once: small enough to stay
/// in a core's L2 cache between im2col writing them and gemm reading them.
const TILE_BYTES: usize = 192 * 1024;

/// Image rows per tile of `d`'s products (at least one).
fn tile_rows<T>(d: &ConvDims) -> usize {
    let per_row = d.kd() * d.w * std::mem::size_of::<T>();
    (TILE_BYTES / per_row.max(1)).clamp(1, d.h)
}

/// im2col of rows r0..r1 of one image x [c_in, h, w] into cols
/// [c_in*k*k, (r1 - r0)*w]: row (ci, kh, kw) holds x shifted by
/// (kh - p, kw - p), zeros off the edge. Each such row is one contiguous
/// copy of the shifted plane (its image rows run on into each other), then
/// the columns that wrapped round an edge are zeroed: one memcpy per row of
/// cols instead of one per image row, which had been a tenth of a PAIG step.
fn im2col<T: Real>(x: &[T], d: &ConvDims, (r0, r1): (usize, usize), cols: &mut Vec<T>) {
    let (h, w, k) = (d.h as isize, d.w, d.k);
    let hw = d.hw() as isize;
    let tile = (r1 - r0) * w;
    let p = (k / 2) as isize;
    cols.resize(d.kd() * tile, T::zero());
    for ci in 0..d.c_in {
        let plane = &x[ci * d.hw()..(ci + 1) * d.hw()];
        for kh in 0..k {
            let dy = kh as isize - p;
            // Output rows whose source row lies inside the image.
            let rr0 = (r0 as isize).max(-dy).min(r1 as isize);
            let rr1 = (r1 as isize).min(h - dy).max(rr0);
            let (v0, v1) = (
                (rr0 - r0 as isize) as usize * w,
                (rr1 - r0 as isize) as usize * w,
            );
            for kw in 0..k {
                let dx = kw as isize - p;
                let row = &mut cols[((ci * k + kh) * k + kw) * tile..][..tile];
                row[..v0].fill(T::zero());
                row[v1..].fill(T::zero());
                if v0 == v1 {
                    continue;
                }
                // Output v0.. reads the plane from a (one past the edge at
                // most |dx| elements, zeroed below with the wrapped columns).
                let a = (rr0 + dy) * w as isize + dx;
                let (lo, hi) = (a.max(0), (a + (v1 - v0) as isize).min(hw));
                let skip = (lo - a) as usize;
                let len = (hi - lo).max(0) as usize;
                let out = &mut row[v0..v1];
                out[..skip].fill(T::zero());
                out[skip..skip + len].copy_from_slice(&plane[lo as usize..hi as usize]);
                out[skip + len..].fill(T::zero());
                // Columns c with c + dx outside [0, w) wrapped round.
                if dx != 0 {
                    let (c0, c1) = if dx < 0 {
                        (0, (-dx) as usize)
                    } else {
                        (w - dx as usize, w)
                    };
                    for r in out.chunks_mut(w) {
                        r[c0.min(w)..c1.min(w)].fill(T::zero());
                    }
                }
            }
        }
    }
}

/// The matrix a product reads for rows r0..r1 of one image: those rows of
/// the image itself for 1x1 kernels, else their im2col (built into `cols`).
fn columns<'a, T: Real>(
    x: &'a [T],
    d: &ConvDims,
    rows: (usize, usize),
    cols: &'a mut Vec<T>,
) -> View<'a, T> {
    let tile = (rows.1 - rows.0) * d.w;
    if d.k == 1 {
        View {
            data: &x[rows.0 * d.w..],
            rows: d.c_in,
            cols: tile,
            row_stride: d.hw(),
            col_stride: 1,
        }
    } else {
        im2col(x, d, rows, cols);
        View::rows(cols, d.kd(), tile)
    }
}

/// The row ranges of `d`'s tiles.
fn tiles<T>(d: &ConvDims) -> impl Iterator<Item = (usize, usize)> {
    let (h, step) = (d.h, tile_rows::<T>(d));
    (0..h).step_by(step).map(move |r| (r, (r + step).min(h)))
}

/// Whether the weight gradient is taken as dW^T = cols g^T (then
/// transposed) rather than dW = g cols^T: the same sums, but gemm then
/// blocks the output channels by its 16-row micro-kernel and the im2col
/// rows by its 6 columns, which for 8-32 output channels ran the weight
/// gradient of the acrobot's U-Net 1.46x faster (396 -> 271 ms at batch
/// 128); for fewer channels (the 1x1 head) the plain form is faster.
fn transposed_product(d: &ConvDims) -> bool {
    d.c_out >= 8
}

/// Whether to run images in parallel (each product on one thread) rather
/// than one image at a time with gemm's own threads.
fn per_image_parallel(n: usize) -> bool {
    n >= 2 * rayon::current_num_threads()
}

/// y [n, c_out, h, w] = conv(x [n, c_in, h, w], W [c_out, c_in, k, k]) + b,
/// then max(0, .) when `relu`.
pub fn forward_kernel<T: Real>(
    x: &[T],
    wt: &[T],
    bias: Option<&[T]>,
    d: &ConvDims,
    relu: bool,
) -> Vec<T> {
    let hw = d.hw();
    // The output starts as the bias (one write, not zeros then the bias).
    let mut y = match bias {
        Some(b) => {
            let mut y = Vec::with_capacity(d.n * d.c_out * hw);
            for _ in 0..d.n {
                for &bc in b {
                    y.extend(std::iter::repeat_n(bc, hw));
                }
            }
            y
        }
        None => vec![T::zero(); d.n * d.c_out * hw],
    };
    let weights = View::rows(wt, d.c_out, d.kd());
    let one = |xn: &[T], yn: &mut [T], cols: &mut Vec<T>, parallel: bool| {
        for rows in tiles::<T>(d) {
            let at = rows.0 * d.w;
            let c = columns(xn, d, rows, cols);
            let mut out = ViewMut {
                data: &mut yn[at..],
                row_stride: hw,
            };
            matmul_into(&mut out, weights, c, bias.is_some(), parallel);
        }
        if relu {
            for v in yn.iter_mut() {
                *v = v.max(T::zero());
            }
        }
    };
    let (xs, ys) = (d.c_in * hw, d.c_out * hw);
    if per_image_parallel(d.n) {
        y.par_chunks_mut(ys)
            .zip(x.par_chunks(xs))
            .for_each_init(Vec::new, |cols, (yn, xn)| one(xn, yn, cols, false));
    } else {
        let mut cols = Vec::new();
        for (yn, xn) in y.chunks_mut(ys).zip(x.chunks(xs)) {
            one(xn, yn, &mut cols, true);
        }
    }
    y
}

/// dx [n, c_in, h, w] from the pre-activation gradient g [n, c_out, h, w]:
/// the forward with W flipped in space and its channels swapped.
pub fn input_grad_kernel<T: Real>(g: &[T], wt: &[T], d: &ConvDims) -> Vec<T> {
    let k = d.k;
    let mut flipped = vec![T::zero(); wt.len()];
    for co in 0..d.c_out {
        for ci in 0..d.c_in {
            for kh in 0..k {
                for kw in 0..k {
                    flipped[((ci * d.c_out + co) * k + (k - 1 - kh)) * k + (k - 1 - kw)] =
                        wt[((co * d.c_in + ci) * k + kh) * k + kw];
                }
            }
        }
    }
    let swapped = ConvDims {
        c_in: d.c_out,
        c_out: d.c_in,
        ..*d
    };
    forward_kernel(g, &flipped, None, &swapped, false)
}

/// dW [c_out, c_in, k, k] and db [c_out] from the input x and the
/// pre-activation gradient g: per image dW += g_n cols_n^T (or dW^T +=
/// cols_n g_n^T), over groups of [`GROUP`] images summed in order.
pub fn weight_grad_kernel<T: Real>(x: &[T], g: &[T], d: &ConvDims) -> (Vec<T>, Vec<T>) {
    let hw = d.hw();
    let (xs, gs) = (d.c_in * hw, d.c_out * hw);
    let transposed = transposed_product(d);
    let partials: Vec<(Vec<T>, Vec<T>)> = x
        .par_chunks(GROUP * xs)
        .zip(g.par_chunks(GROUP * gs))
        .map_init(Vec::new, |cols, (xg, gg)| {
            let mut dw = vec![T::zero(); d.c_out * d.kd()];
            let mut db = vec![T::zero(); d.c_out];
            for (xn, gn) in xg.chunks(xs).zip(gg.chunks(gs)) {
                for rows in tiles::<T>(d) {
                    let at = rows.0 * d.w;
                    let tile = (rows.1 - rows.0) * d.w;
                    let gt = View {
                        data: &gn[at..],
                        rows: d.c_out,
                        cols: tile,
                        row_stride: hw,
                        col_stride: 1,
                    };
                    let c = columns(xn, d, rows, cols);
                    if transposed {
                        matmul(&mut dw, c, gt.t(), true, false);
                    } else {
                        matmul(&mut dw, gt, c.t(), true, false);
                    }
                }
                for (s, plane) in db.iter_mut().zip(gn.chunks(hw)) {
                    *s = plane.iter().fold(*s, |a, &v| a + v);
                }
            }
            (dw, db)
        })
        .collect();
    // The groups' sums in their own layout, then one transpose if needed.
    let mut sum = vec![T::zero(); d.c_out * d.kd()];
    let mut db = vec![T::zero(); d.c_out];
    for (pw, pb) in partials {
        for (a, b) in sum.iter_mut().zip(pw) {
            *a = *a + b;
        }
        for (a, b) in db.iter_mut().zip(pb) {
            *a = *a + b;
        }
    }
    if !transposed {
        return (sum, db);
    }
    let mut dw = vec![T::zero(); d.c_out * d.kd()];
    for (j, row) in sum.chunks(d.c_out).enumerate() {
        for (co, &v) in row.iter().enumerate() {
            dw[co * d.kd() + j] = v;
        }
    }
    (dw, db)
}

/// g masked by the ReLU's output y (the gradient of the pre-activation).
fn relu_masked<T: Real>(g: &[T], y: &[T]) -> Vec<T> {
    g.par_iter()
        .zip(y.par_iter())
        .map(|(&g, &y)| if y > T::zero() { g } else { T::zero() })
        .collect()
}

/// The operation as a backend extension.
#[backend_extension(Flex, Autodiff)]
pub trait ConvBackend: burn::backend::Backend {
    /// Same-padded stride-1 convolution of x [n, c_in, h, w] by W
    /// [c_out, c_in, k, k] plus b [c_out], ReLU'd when `relu`.
    fn conv_same(
        x: FloatTensor<Self>,
        w: FloatTensor<Self>,
        b: FloatTensor<Self>,
        relu: bool,
    ) -> FloatTensor<Self>;
}

fn dims_of(x: &FlexTensor, w: &FlexTensor) -> ConvDims {
    let (xs, ws) = (x.layout().shape(), w.layout().shape());
    assert!(
        xs.num_dims() == 4 && ws.num_dims() == 4 && xs[1] == ws[1] && ws[2] == ws[3],
        "fused conv: x is {xs:?}, W is {ws:?}"
    );
    ConvDims {
        n: xs[0],
        c_in: xs[1],
        c_out: ws[0],
        h: xs[2],
        w: xs[3],
        k: ws[2],
    }
}

fn run_forward(x: &FlexTensor, w: &FlexTensor, b: &FlexTensor, relu: bool) -> FlexTensor {
    let d = dims_of(x, w);
    on_floats!(&[x, w, b], |s| tensor(
        forward_kernel(s[0], s[1], Some(s[2]), &d, relu),
        vec![d.n, d.c_out, d.h, d.w]
    ))
}

impl ConvBackend for Flex {
    fn conv_same(x: FlexTensor, w: FlexTensor, b: FlexTensor, relu: bool) -> FlexTensor {
        run_forward(&x, &w, &b, relu)
    }
}

/// What the backward keeps: the input, the weights and, after a ReLU, the
/// output (its sign masks the gradient).
#[derive(Debug, Clone)]
struct ConvState {
    x: FlexTensor,
    w: FlexTensor,
    y: Option<FlexTensor>,
}

#[derive(Debug)]
struct ConvBackward;

/// The gradients [dx, dW, db] a backward needs, in one float type.
fn conv_grads<T: Real + burn::tensor::Element>(
    [x, wt, g]: [&[T]; 3],
    y: Option<&[T]>,
    d: &ConvDims,
    need: [bool; 3],
) -> [Option<FlexTensor>; 3] {
    let masked;
    let g = match y {
        Some(y) => {
            masked = relu_masked(g, y);
            &masked[..]
        }
        None => g,
    };
    let dx = need[0].then(|| tensor(input_grad_kernel(g, wt, d), vec![d.n, d.c_in, d.h, d.w]));
    let (dw, db) = if need[1] || need[2] {
        let (dw, db) = weight_grad_kernel(x, g, d);
        (
            Some(tensor(dw, vec![d.c_out, d.c_in, d.k, d.k])),
            Some(tensor(db, vec![d.c_out])),
        )
    } else {
        (None, None)
    };
    [dx, dw, db]
}

impl Backward<Flex, 3> for ConvBackward {
    type State = ConvState;

    fn backward(
        self,
        ops: Ops<Self::State, 3>,
        grads: &mut Gradients,
        _checkpointer: &mut Checkpointer,
    ) {
        let g = grads.consume::<Flex>(&ops.node);
        let st = ops.state;
        let d = dims_of(&st.x, &st.w);
        let parents = ops.parents.map(|p| p.map(|node| node.id));
        let need = parents.map(|p| p.is_some());
        let out = match &st.y {
            Some(y) => on_floats!(&[&st.x, &st.w, &g, y], |s| conv_grads(
                [s[0], s[1], s[2]],
                Some(s[3]),
                &d,
                need
            )),
            None => on_floats!(&[&st.x, &st.w, &g], |s| conv_grads(
                [s[0], s[1], s[2]],
                None,
                &d,
                need
            )),
        };
        register_tracked(grads, parents, out);
    }
}

impl<C: CheckpointStrategy> ConvBackend for Autodiff<Flex, C> {
    fn conv_same(
        x: FloatTensor<Self>,
        w: FloatTensor<Self>,
        b: FloatTensor<Self>,
        relu: bool,
    ) -> FloatTensor<Self> {
        match ConvBackward
            .prepare::<C>([x.node(), w.node(), b.node()])
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(prep) => {
                let y = run_forward(x.primitive(), w.primitive(), b.primitive(), relu);
                let state = ConvState {
                    x: x.primitive().clone(),
                    w: w.primitive().clone(),
                    y: relu.then(|| y.clone()),
                };
                prep.finish(state, y)
            }
            OpsKind::UnTracked(prep) => prep.finish(run_forward(
                x.primitive(),
                w.primitive(),
                b.primitive(),
                relu,
            )),
        }
    }
}

/// conv(x, W) + b (ReLU'd when `relu`) with the fused flex kernels; x
/// [n, c_in, h, w], W [c_out, c_in, k, k] with k odd, "same" padding.
pub fn conv_same(x: Tensor<4>, w: Tensor<4>, b: Tensor<1>, relu: bool) -> Tensor<4> {
    Tensor::<4>::from_dispatch(<Dispatch as ConvBackend>::conv_same(
        x.into_dispatch(),
        w.into_dispatch(),
        b.into_dispatch(),
        relu,
    ))
}
