//! The CPU fast path of the PAIG decoder's sampler: it only translates its
//! templates, so every pixel of a sample has the same bilinear weights and
//! the sample is four shifted rows of the content blended, instead of the
//! general spatial transformer's per-pixel grid, floor and gather
//! ([`super::spatial`]; 13 % of an acrobot PAIG step). The same values
//! as `sample_shared(content, Pose::placing(1, 0, x, y))` up to rounding,
//! with a hand-written backward to the content and the shifts, registered
//! as a custom autodiff operation of burn's flex backend.
use super::flex_data::{on_floats, register_tracked, tensor, Real};
use super::spatial::{merge_parts, padded};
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

/// Samples per partial content gradient (fixed, for determinism).
const GROUP: usize = 32;

/// Where one sample reads the content padded by a zero border of one
/// pixel ((h + 2) x (w + 2)): output (i, j) blends padded rows y + i and
/// y + i + 1, columns x + j and x + j + 1, with weights fx, fy; only rows
/// i0..i1 and columns j0..j1 land on the image (the rest are zero).
struct Shift<T> {
    x: isize,
    y: isize,
    fx: T,
    fy: T,
    rows: (usize, usize),
    cols: (usize, usize),
}

/// The pixels p of an axis of n with -1 < o + p < n (the sample point on
/// the image or its border), and floor(o + 1), frac(o + 1).
fn axis<T: Real>(o: T, n: usize) -> ((usize, usize), isize, T) {
    let one = T::one();
    if !o.is_finite() {
        return ((0, 0), 0, T::zero());
    }
    let f = (o + one).floor();
    let inside = |p: usize| {
        let v = o + T::from(p).expect("small integer");
        v > -one && v < T::from(n).expect("small integer")
    };
    let fi: isize = f.as_() as isize;
    // Corners f + p and f + p + 1 must lie in the padded 0..=n + 1 whatever
    // the rounding of o + p.
    let first = (-fi).clamp(0, n as isize) as usize;
    let last = (n as isize - fi + 1).clamp(0, n as isize) as usize;
    let lo = (first..last).find(|&p| inside(p)).unwrap_or(last);
    let hi = (lo..last).find(|&p| !inside(p)).unwrap_or(last);
    ((lo, hi), fi, o + one - f)
}

impl<T: Real> Shift<T> {
    /// The shift that draws the content's centre at (x, y) (normalised
    /// units): the sample points move by (-x, -y), as `Pose::placing`.
    fn placing(x: T, y: T, h: usize, w: usize) -> Self {
        Self::new(-x, -y, h, w)
    }

    /// The shift of the sample points by (tx, ty) on an h x w image.
    fn new(tx: T, ty: T, h: usize, w: usize) -> Self {
        let half = |n: usize| T::from(n as f64 / 2.0).expect("finite");
        let (mut cols, x, fx) = axis(tx * half(w), w);
        let (mut rows, y, fy) = axis(ty * half(h), h);
        // Shifted wholly out of view along one axis: nothing is drawn, and
        // the other axis's rows must not be visited (their corner index
        // would fall before the padded image).
        if cols.0 == cols.1 || rows.0 == rows.1 {
            cols = (0, 0);
            rows = (0, 0);
        }
        Self {
            x,
            y,
            fx,
            fy,
            rows,
            cols,
        }
    }

    /// Padded index of the top-left corner of pixel (i, j0).
    fn at(&self, i: usize, wp: usize) -> usize {
        ((self.y + i as isize) * wp as isize + self.x + self.cols.0 as isize) as usize
    }
}

/// out [N, h*w]: content [h*w] shifted by each of `shifts` [N, 2].
pub fn forward_kernel<T: Real>(content: &[T], shifts: &[T], h: usize, w: usize) -> Vec<T> {
    let (hw, wp) = (h * w, w + 2);
    let pc = padded(content, h, w);
    let mut out = vec![T::zero(); shifts.len() / 2 * hw];
    out.par_chunks_mut(hw)
        .zip(shifts.par_chunks(2))
        .for_each(|(o, s)| {
            let sh = Shift::placing(s[0], s[1], h, w);
            let one = T::one();
            let (gx, gy) = (one - sh.fx, one - sh.fy);
            let (j0, j1) = sh.cols;
            for i in sh.rows.0..sh.rows.1 {
                let a = sh.at(i, wp);
                let (top, bot) = (&pc[a..a + j1 - j0 + 1], &pc[a + wp..a + wp + j1 - j0 + 1]);
                let row = &mut o[i * w + j0..i * w + j1];
                for (k, v) in row.iter_mut().enumerate() {
                    let t = gx * top[k] + sh.fx * top[k + 1];
                    let b = gx * bot[k] + sh.fx * bot[k + 1];
                    *v = gy * t + sh.fy * b;
                }
            }
        });
    out
}

/// d loss / d content [h*w] and d loss / d shifts [N, 2] from the output
/// gradient `grad` [N, h*w].
pub fn backward_kernel<T: Real>(
    content: &[T],
    shifts: &[T],
    grad: &[T],
    h: usize,
    w: usize,
) -> (Vec<T>, Vec<T>) {
    let (hw, wp) = (h * w, w + 2);
    let pc = padded(content, h, w);
    let (sx, sy) = (
        T::from(w as f64 / 2.0).expect("finite"),
        T::from(h as f64 / 2.0).expect("finite"),
    );
    let parts: Vec<(Vec<T>, Vec<T>)> = shifts
        .par_chunks(2 * GROUP)
        .zip(grad.par_chunks(hw * GROUP))
        .map(|(ss, gs)| {
            let mut gc = vec![T::zero(); (h + 2) * wp];
            let mut ds = vec![T::zero(); ss.len()];
            for ((s, go), d) in ss.chunks(2).zip(gs.chunks(hw)).zip(ds.chunks_mut(2)) {
                let sh = Shift::placing(s[0], s[1], h, w);
                let one = T::one();
                let (gx, gy) = (one - sh.fx, one - sh.fy);
                let (w00, w01, w10, w11) = (gx * gy, sh.fx * gy, gx * sh.fy, sh.fx * sh.fy);
                let (j0, j1) = sh.cols;
                let n = j1 - j0;
                let (mut dx, mut dy) = (T::zero(), T::zero());
                for i in sh.rows.0..sh.rows.1 {
                    let a = sh.at(i, wp);
                    let g = &go[i * w + j0..i * w + j1];
                    {
                        let (top, bot) = (&pc[a..a + n + 1], &pc[a + wp..a + wp + n + 1]);
                        for (k, &gv) in g.iter().enumerate() {
                            let (v00, v01, v10, v11) = (top[k], top[k + 1], bot[k], bot[k + 1]);
                            dx = dx + gv * (gy * (v01 - v00) + sh.fy * (v11 - v10));
                            dy = dy + gv * (gx * (v10 - v00) + sh.fx * (v11 - v01));
                        }
                    }
                    let (top, bot) = gc[a..a + wp + n + 1].split_at_mut(wp);
                    for (k, &gv) in g.iter().enumerate() {
                        top[k] = top[k] + gv * w00;
                        top[k + 1] = top[k + 1] + gv * w01;
                        bot[k] = bot[k] + gv * w10;
                        bot[k + 1] = bot[k + 1] + gv * w11;
                    }
                }
                // d tx / d x = -1, and likewise for y.
                d[0] = -dx * sx;
                d[1] = -dy * sy;
            }
            (gc, ds)
        })
        .collect();
    merge_parts(parts, h, w)
}

/// The operation as a backend extension.
#[backend_extension(Flex, Autodiff)]
pub trait TranslateBackend: burn::backend::Backend {
    /// content [h*w] translated by each of shifts [N, 2]: [N, h*w].
    fn translate(
        content: FloatTensor<Self>,
        shifts: FloatTensor<Self>,
        size: (usize, usize),
    ) -> FloatTensor<Self>;
}

fn run_forward(content: &FlexTensor, shifts: &FlexTensor, (h, w): (usize, usize)) -> FlexTensor {
    let n = shifts.layout().shape()[0];
    on_floats!(&[content, shifts], |s| tensor(
        forward_kernel(s[0], s[1], h, w),
        vec![n, h * w]
    ))
}

impl TranslateBackend for Flex {
    fn translate(content: FlexTensor, shifts: FlexTensor, size: (usize, usize)) -> FlexTensor {
        run_forward(&content, &shifts, size)
    }
}

#[derive(Debug, Clone)]
struct TranslateState {
    content: FlexTensor,
    shifts: FlexTensor,
    size: (usize, usize),
}

#[derive(Debug)]
struct TranslateBackward;

impl Backward<Flex, 2> for TranslateBackward {
    type State = TranslateState;

    fn backward(
        self,
        ops: Ops<Self::State, 2>,
        grads: &mut Gradients,
        _checkpointer: &mut Checkpointer,
    ) {
        let g = grads.consume::<Flex>(&ops.node);
        let st = ops.state;
        let (h, w) = st.size;
        let n = st.shifts.layout().shape()[0];
        let parents = ops.parents.map(|p| p.map(|node| node.id));
        let (gc, gs) = on_floats!(&[&st.content, &st.shifts, &g], |s| {
            let (gc, gs) = backward_kernel(s[0], s[1], s[2], h, w);
            (tensor(gc, vec![h * w]), tensor(gs, vec![n, 2]))
        });
        register_tracked(grads, parents, [Some(gc), Some(gs)]);
    }
}

impl<C: CheckpointStrategy> TranslateBackend for Autodiff<Flex, C> {
    fn translate(
        content: FloatTensor<Self>,
        shifts: FloatTensor<Self>,
        size: (usize, usize),
    ) -> FloatTensor<Self> {
        match TranslateBackward
            .prepare::<C>([content.node(), shifts.node()])
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(prep) => {
                let y = run_forward(content.primitive(), shifts.primitive(), size);
                let state = TranslateState {
                    content: content.primitive().clone(),
                    shifts: shifts.primitive().clone(),
                    size,
                };
                prep.finish(state, y)
            }
            OpsKind::UnTracked(prep) => {
                prep.finish(run_forward(content.primitive(), shifts.primitive(), size))
            }
        }
    }
}

/// `content` [h*w] translated by each of `shifts` [N, 2] (normalised x, y)
/// with the fused flex kernels: [N, h*w].
pub fn translate(content: Tensor<1>, shifts: Tensor<2>, h: usize, w: usize) -> Tensor<2> {
    Tensor::<2>::from_dispatch(<Dispatch as TranslateBackend>::translate(
        content.into_dispatch(),
        shifts.into_dispatch(),
        (h, w),
    ))
}
