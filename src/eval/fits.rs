//! How interpretable the learned coordinates are: each fitted to the true
//! one (offset and sign per angle, offset and scale per position).
use super::report::{CoordFit, ErrorBin};
use crate::data::DataSet;
use crate::model::CaVae;
use crate::system::{Anchor, CoordKind, SystemSpec, DT};
use burn::tensor::{Device, Tensor, TensorData};
use std::f64::consts::PI;

/// Bins of the true range for [`CoordFit::by_range`].
const ERROR_BINS: usize = 8;

/// The errors `e` grouped into [`ERROR_BINS`] equal ranges of `truth`.
pub fn error_profile(truth: &[f64], e: &[f64]) -> Vec<ErrorBin> {
    let lo = truth.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = truth.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if !(lo.is_finite() && hi.is_finite()) {
        return Vec::new();
    }
    let width = ((hi - lo) / ERROR_BINS as f64).max(f64::MIN_POSITIVE);
    let mut groups = vec![Vec::new(); ERROR_BINS];
    for (t, e) in truth.iter().zip(e) {
        let i = (((t - lo) / width) as usize).min(ERROR_BINS - 1);
        groups[i].push(*e);
    }
    groups
        .into_iter()
        .enumerate()
        .map(|(i, g)| ErrorBin {
            from: lo + i as f64 * width,
            to: lo + (i + 1) as f64 * width,
            frames: g.len(),
            median_error: if g.is_empty() {
                0.0
            } else {
                percentile(g, 0.5)
            },
        })
        .collect()
}

fn wrap(a: f64) -> f64 {
    (a + PI).rem_euclid(2.0 * PI) - PI
}

fn percentile(mut v: Vec<f64>, p: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    let i = ((v.len() - 1) as f64 * p).round() as usize;
    v[i]
}

/// Least-squares (scale, offset) with truth ~ scale * learned + offset
/// (scale 0 for a constant `learned`).
pub fn affine_fit(learned: &[f64], truth: &[f64]) -> (f64, f64) {
    let n = learned.len() as f64;
    let (ml, mt) = (
        learned.iter().sum::<f64>() / n,
        truth.iter().sum::<f64>() / n,
    );
    let cov: f64 = learned
        .iter()
        .zip(truth)
        .map(|(l, t)| (l - ml) * (t - mt))
        .sum();
    let var: f64 = learned.iter().map(|l| (l - ml).powi(2)).sum();
    let scale = if var > 0.0 { cov / var } else { 0.0 };
    (scale, mt - scale * ml)
}

/// The encoder means of every frame of `ds`, [coordinate][frame]: the
/// system's coordinates, or for a Cartesian latent (PAIG) (x, y) per object.
fn encoded_means(model: &CaVae, ds: &DataSet, device: &Device) -> Vec<Vec<f64>> {
    let px = ds.spec().image.len();
    let frames = ds.n_controls * ds.n_traj * ds.n_frames;
    let mut learned: Vec<Vec<f64>> = Vec::new();
    for start in (0..frames).step_by(1024) {
        let end = (start + 1024).min(frames);
        let x: Vec<f32> = ds.images[start * px..end * px]
            .iter()
            .map(|&v| v as f32 / 255.0)
            .collect();
        let x = Tensor::<2>::from_data(TensorData::new(x, [end - start, px]), device);
        let q = model.coordinates(x);
        let n = q.dims()[1];
        let q: Vec<f32> = q.try_into_vec_as::<f32>().expect("float tensor");
        learned.resize_with(n, || Vec::with_capacity(frames));
        for row in q.chunks(n) {
            for (j, &v) in row.iter().enumerate() {
                learned[j].push(v as f64);
            }
        }
    }
    learned
}

/// Learned coordinates (encoder means) and the true ones of every frame of
/// `ds`: ([coordinate][frame], [coordinate][frame]). The truth of an object
/// hanging from a link end is its absolute angle (the sum up the chain).
pub fn learned_and_true(
    model: &CaVae,
    ds: &DataSet,
    device: &Device,
) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
    let spec = ds.spec();
    let (s, n) = (spec.state_dim(), spec.nq());
    let frames = ds.n_controls * ds.n_traj * ds.n_frames;
    let learned = encoded_means(model, ds, device);
    let truth = (0..n)
        .map(|j| {
            (0..frames)
                .map(|i| object_truth(spec, j, &ds.states[i * s..i * s + n]))
                .collect()
        })
        .collect();
    (learned, truth)
}

/// Where each object is drawn in every frame of `ds`: the intensity centroid
/// of its channel, in metres from the view's centre (x right, y down, as the
/// image), [object][frame] of (x, y); None for a frame where the channel is
/// empty (the object out of view).
pub(crate) fn drawn_centroids(ds: &DataSet) -> Vec<Vec<Option<(f64, f64)>>> {
    let spec = ds.spec();
    let img = spec.image;
    let (h, w) = (img.height, img.width);
    let metres = spec.image.view_m / 2.0;
    let frames = ds.n_controls * ds.n_traj * ds.n_frames;
    let px = img.len();
    spec.objects
        .iter()
        .map(|o| {
            (0..frames)
                .map(|f| {
                    let ch =
                        &ds.images[f * px + o.channel * h * w..f * px + (o.channel + 1) * h * w];
                    let (mut m, mut sx, mut sy) = (0.0f64, 0.0f64, 0.0f64);
                    for (p, &v) in ch.iter().enumerate() {
                        let v = f64::from(v);
                        let (i, j) = (p / w, p % w);
                        m += v;
                        sx += v * ((2 * j + 1) as f64 / w as f64 - 1.0);
                        sy += v * ((2 * i + 1) as f64 / h as f64 - 1.0);
                    }
                    (m > 0.0).then(|| (sx / m * metres, sy / m * metres))
                })
                .collect()
        })
        .collect()
}

/// For a Cartesian latent (PAIG): each object's encoded x and y fitted
/// (affine, on `train`) to where the object is drawn, its channel's
/// centroid, and measured on `test`: `x_<object>`, `y_<object>`, in metres.
/// Frames where the object is out of view are left out.
pub fn fit_cartesian(
    model: &CaVae,
    train: &DataSet,
    test: &DataSet,
    device: &Device,
) -> Vec<CoordFit> {
    let pairs = |ds: &DataSet| {
        let learned = encoded_means(model, ds, device);
        let drawn = drawn_centroids(ds);
        // Per object and axis: (learned, drawn) over the frames in view.
        let mut out = Vec::new();
        for (k, frames) in drawn.iter().enumerate() {
            for axis in 0..2 {
                let (l, t): (Vec<f64>, Vec<f64>) = frames
                    .iter()
                    .enumerate()
                    .filter_map(|(f, c)| {
                        c.map(|(x, y)| (learned[2 * k + axis][f], if axis == 0 { x } else { y }))
                    })
                    .unzip();
                out.push((l, t));
            }
        }
        out
    };
    let (fit, held) = (pairs(train), pairs(test));
    let spec = train.spec();
    fit.iter()
        .zip(&held)
        .enumerate()
        .map(|(i, (f, t))| {
            let mut c = fit_positions((&f.0, &f.1), (&t.0, &t.1));
            let axis = if i % 2 == 0 { "x" } else { "y" };
            c.name = format!("{axis}_{}", spec.objects[i / 2].name);
            c
        })
        .collect()
}

/// The true value of coordinate j as its object shows it: the joint angle,
/// or for an object hanging from a link end the absolute angle.
pub fn object_truth<T: Copy + Into<f64>>(
    spec: &crate::system::SystemSpec,
    j: usize,
    q: &[T],
) -> f64 {
    let obj = spec
        .objects
        .iter()
        .find(|o| o.coordinate == j)
        .expect("every coordinate has an object");
    match obj.anchor {
        Anchor::LinkEnd(k) => object_truth(spec, k, q) + q[j].into(),
        _ => q[j].into(),
    }
}

/// Fits true = sign * learned + offset on `fit` and measures it on `test`
/// (circular errors): the angle fit.
pub fn fit_angles(fit: (&[f64], &[f64]), test: (&[f64], &[f64])) -> CoordFit {
    let mut best: Option<(f64, CoordFit)> = None;
    for sign in [1.0, -1.0] {
        // The circular mean of the differences is the least-squares offset on S^1.
        let (sx, cx) = fit.0.iter().zip(fit.1).fold((0.0, 0.0), |(s, c), (l, t)| {
            let d = t - sign * l;
            (s + d.sin(), c + d.cos())
        });
        let offset = sx.atan2(cx);
        let err = |(l, t): (&[f64], &[f64])| -> Vec<f64> {
            l.iter()
                .zip(t)
                .map(|(l, t)| wrap(t - sign * l - offset).abs())
                .collect()
        };
        let train_med = percentile(err(fit), 0.5);
        let e = err(test);
        let candidate = CoordFit {
            name: String::new(),
            kind: CoordKind::Angle,
            scale: sign,
            offset,
            median_error: percentile(e.clone(), 0.5),
            p90_error: percentile(e.clone(), 0.9),
            // By the angle on the circle: (-pi, pi], not the unwrapped truth.
            by_range: error_profile(&test.1.iter().map(|&t| wrap(t)).collect::<Vec<_>>(), &e),
        };
        if best.as_ref().is_none_or(|(m, _)| train_med < *m) {
            best = Some((train_med, candidate));
        }
    }
    best.expect("two candidates").1
}

/// Least-squares true = scale * learned + offset on `fit`, measured on
/// `test` (absolute errors): the position fit.
pub fn fit_positions(fit: (&[f64], &[f64]), test: (&[f64], &[f64])) -> CoordFit {
    let (scale, offset) = affine_fit(fit.0, fit.1);
    let e: Vec<f64> = test
        .0
        .iter()
        .zip(test.1)
        .map(|(l, t)| (t - scale * l - offset).abs())
        .collect();
    CoordFit {
        name: String::new(),
        kind: CoordKind::Position,
        scale,
        offset,
        median_error: percentile(e.clone(), 0.5),
        p90_error: percentile(e.clone(), 0.9),
        by_range: error_profile(test.1, &e),
    }
}

/// The fits of every coordinate (learned and true from [`learned_and_true`]).
pub fn fit_coordinates(
    spec: &crate::system::SystemSpec,
    fit: &(Vec<Vec<f64>>, Vec<Vec<f64>>),
    test: &(Vec<Vec<f64>>, Vec<Vec<f64>>),
) -> Vec<CoordFit> {
    spec.coordinates
        .iter()
        .enumerate()
        .map(|(j, c)| {
            let pair = |d: &(Vec<Vec<f64>>, Vec<Vec<f64>>)| (d.0[j].clone(), d.1[j].clone());
            let (fl, ft) = pair(fit);
            let (tl, tt) = pair(test);
            let mut f = match c.kind {
                CoordKind::Angle => fit_angles((&fl, &ft), (&tl, &tt)),
                CoordKind::Position => fit_positions((&fl, &ft), (&tl, &tt)),
            };
            let absolute = spec
                .objects
                .iter()
                .any(|o| o.coordinate == j && matches!(o.anchor, Anchor::LinkEnd(_)));
            f.name = if absolute {
                format!("{} (abs)", c.name)
            } else {
                c.name.to_string()
            };
            f
        })
        .collect()
}

/// The learned coordinates that the fits map to the true configuration
/// `q` (each object's true coordinate through [`CoordFit::invert`]).
pub fn learned_coordinates<T: Copy + Into<f64>>(
    spec: &SystemSpec,
    fits: &[CoordFit],
    q: &[T],
) -> Vec<f64> {
    fits.iter()
        .enumerate()
        .map(|(j, f)| f.invert(object_truth(spec, j, q)))
        .collect()
}

/// The latent state [e(q0), qdot0] the encoder would give for true states
/// `s0` and `s1` (frames 0 and 1) if it were exact: each coordinate mapped
/// through its fit, the velocity by the encoder's two-frame difference
/// (sin of the angle step over dt for an angle, the step over dt for a
/// position).
pub fn true_start_state(spec: &SystemSpec, fits: &[CoordFit], s0: &[f64], s1: &[f64]) -> Vec<f32> {
    let learned = |s: &[f64]| learned_coordinates(spec, fits, &s[..spec.nq()]);
    let (q0, q1) = (learned(s0), learned(s1));
    let mut e = Vec::new();
    let mut qdot = Vec::with_capacity(fits.len());
    for ((f, &a), &b) in fits.iter().zip(&q0).zip(&q1) {
        match f.kind {
            CoordKind::Angle => {
                e.extend([a.cos(), a.sin()]);
                qdot.push((b - a).sin() / DT);
            }
            CoordKind::Position => {
                e.push(a);
                qdot.push((b - a) / DT);
            }
        }
    }
    e.extend(qdot);
    e.into_iter().map(|x| x as f32).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_true_start_is_the_exact_encoders_state_in_learned_coordinates() {
        // The cartpole: learned r = (r - 0.1) / 2, learned phi = -(phi - 0.5).
        let spec = crate::system::SystemKind::Cartpole.spec();
        let fits = [
            CoordFit::exact("r", CoordKind::Position, 2.0, 0.1),
            CoordFit::exact("phi", CoordKind::Angle, -1.0, 0.5),
        ];
        // States (r, phi, rdot, phidot); the velocities are not read.
        let s0 = [0.3, 0.2, 9.0, 9.0];
        let s1 = [0.4, 0.1, 9.0, 9.0];
        let z = true_start_state(spec, &fits, &s0, &s1);
        let (r0, r1) = (0.1, 0.15);
        let (p0, p1) = (0.3f64, 0.4f64);
        let want = [r0, p0.cos(), p0.sin(), (r1 - r0) / DT, (p1 - p0).sin() / DT];
        assert_eq!(z.len(), want.len());
        for (g, w) in z.iter().zip(want) {
            assert!((*g as f64 - w).abs() < 1e-6, "{z:?} vs {want:?}");
        }
    }
}
