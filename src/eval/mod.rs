//! Evaluation of a trained run: the paper's per-pixel MSE on train and test
//! windows (RK4 rollouts), and how interpretable the learned coordinates are
//! (errors after an offset/sign fit per angle and an offset/scale fit per
//! position, learned V against the true V).
use crate::data::windows::{all_windows, batch_tensors};
use crate::data::DataSet;
use crate::error::Result;
use crate::model::lagrangian::{Embedding, LagrangianParts};
use crate::model::{integrate::Integrator, CaVae};
use crate::physics::TrueModel;
use crate::system::{Anchor, CoordKind, SystemKind};
use crate::run::{eval_device, load_model, load_split_or_generate, RunDir};
use burn::tensor::{Device, Tensor, TensorData};
use nalgebra::{DMatrix, DVector};
use std::f64::consts::PI;
use std::path::Path;

/// What `lagvae eval` writes to RUN/eval.json.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct EvalReport {
    /// System.
    pub system: String,
    /// Checkpoint evaluated.
    pub checkpoint: String,
    /// Integrator of the rollouts.
    pub integrator: Integrator,
    /// Frames per window (T_pred + 1).
    pub window: usize,
    /// Per-pixel MSE over the training windows whose rollout did not
    /// diverge (all of them unless `diverged` says otherwise; NaN if none).
    #[serde(deserialize_with = "nan_if_null")]
    pub train_mse: f64,
    /// Per-pixel MSE over the test windows whose rollout did not diverge.
    #[serde(deserialize_with = "nan_if_null")]
    pub test_mse: f64,
    /// Windows evaluated (train, test).
    pub windows: (usize, usize),
    /// Of those, the windows whose rollout diverged (train, test): a
    /// non-finite error, or more than 1 a pixel in some frame and channel
    /// ([`add_windows_unless_diverged`]). The MSEs leave them out. An
    /// eval.json from before this field counted every window in.
    #[serde(default)]
    pub diverged: (usize, usize),
    /// Where the test error is: by frame of the window and by colour channel.
    #[serde(default)]
    pub test_breakdown: Option<MseBreakdown>,
    /// Learned-vs-true coordinates after the fit, one per coordinate; for a
    /// Cartesian latent (PAIG) x and y of each object against where it is
    /// drawn ([`fit_cartesian`]).
    pub coordinates: Vec<CoordFit>,
    /// Pearson correlation of the learned V with the true potential at the
    /// test frames' true configurations (mapped through the fits); None for
    /// MLP dynamics, which have no V, and for a Cartesian latent.
    pub potential_corr: Option<f64>,
    /// The least-squares scale of the learned V against the true one (V
    /// learned ~ scale * V true + offset): M, V and g are learned up to one
    /// common factor, and this is it; the controller's gains act divided by
    /// it. None where `potential_corr` is.
    #[serde(default)]
    pub potential_scale: Option<f64>,
    /// The learned link length in metres, for systems with one.
    pub link_length_m: Option<f64>,
    /// The learned forced response M^-1 g against the true one at the
    /// control goal (None where `potential_corr` is).
    #[serde(default)]
    pub input_response: Option<InputResponse>,
    /// What two models that learned nothing score on the same windows (None
    /// in an eval.json from before this field).
    #[serde(default)]
    pub reference: Option<ReferenceMse>,
}

/// Per-pixel MSE, over the same windows and with the same normalisation as
/// the learned model's, of two predictions that learned nothing: the scale
/// a failed variant is measured against.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ReferenceMse {
    /// Every frame black (draws nothing): (train, test).
    pub black: (f64, f64),
    /// Every frame the pixel-wise mean of all training frames: (train, test).
    pub mean_frame: (f64, f64),
}

/// [`ReferenceMse`] of a data set's splits, for windows of `len` frames.
pub fn reference_mse(train: &DataSet, test: &DataSet, len: usize) -> ReferenceMse {
    let px = train.spec().image.len();
    let mut mean = vec![0.0f64; px];
    for frame in train.images.chunks(px) {
        for (m, &v) in mean.iter_mut().zip(frame) {
            *m += f64::from(v) / 255.0;
        }
    }
    let frames = (train.images.len() / px).max(1) as f64;
    mean.iter_mut().for_each(|m| *m /= frames);
    let split = |ds: &DataSet| {
        let img = ds.spec().image;
        // Squared error of each frame against black and against the mean,
        // summed over pixels and channels; then summed over the frames of
        // every window (a frame counts once for each window it is in).
        let per_frame: Vec<(f64, f64)> = ds
            .images
            .chunks(px)
            .map(|frame| {
                frame
                    .iter()
                    .zip(&mean)
                    .fold((0.0, 0.0), |(b, m), (&v, &mu)| {
                        let x = f64::from(v) / 255.0;
                        (b + x * x, m + (x - mu) * (x - mu))
                    })
            })
            .collect();
        let windows = all_windows(ds, len);
        let sums = windows.iter().fold((0.0f64, 0.0f64), |acc, w| {
            let first = (w.u * ds.n_traj + w.n) * ds.n_frames + w.t0;
            per_frame[first..first + len]
                .iter()
                .fold(acc, |(b, m), (fb, fm)| (b + fb, m + fm))
        });
        let per_pixel = (windows.len() * img.height * img.width * len).max(1) as f64;
        (sums.0 / per_pixel, sums.1 / per_pixel)
    };
    let (a, b) = (split(train), split(test));
    ReferenceMse {
        black: (a.0, b.0),
        mean_frame: (a.1, b.1),
    }
}

impl EvalReport {
    /// A line saying how many windows' rollouts diverged, if any did.
    pub fn diverged_note(&self) -> Option<String> {
        let ((dt, ds), (nt, ns)) = (self.diverged, self.windows);
        (dt + ds > 0).then(|| {
            format!(
                "the {} rollout diverged (a non-finite error, or over 1 a pixel) on {dt} of {nt} train and {ds} of {ns} test windows, left out of the MSE",
                format!("{:?}", self.integrator).to_uppercase()
            )
        })
    }
}

/// How the configuration accelerates per unit of each input, M(q)^-1 g(q)
/// [n x m], learned and true, at one true configuration. M and g are learned
/// up to one common factor, which cancels here, so the two compare directly
/// once the learned rows are mapped to true coordinates through the fits.
/// The energy-based controller inverts the learned g at the goal: where the
/// learned response turns the plane the other way (determinants of opposite
/// sign), its controls push the wrong way and no gains help.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct InputResponse {
    /// The true configuration q (the control goal).
    pub at: Vec<f64>,
    /// Learned M^-1 g, rows in true coordinates (joint angles, metres).
    pub learned: Vec<Vec<f64>>,
    /// True M^-1 g.
    pub truth: Vec<Vec<f64>>,
    /// det of the learned response (square systems).
    pub det_learned: Option<f64>,
    /// det of the true response (square systems).
    pub det_true: Option<f64>,
}

impl InputResponse {
    /// Whether the learned response turns the plane the other way round from
    /// the true one (determinants of opposite sign, or a singular learned
    /// one); None where the response is not square.
    pub fn turned_round(&self) -> Option<bool> {
        Some(self.det_learned? * self.det_true? <= 0.0)
    }
}

/// One per-pixel MSE split two ways, so a reader sees whether the error is in
/// the reconstructed frame 0 or the rolled-out ones, and in which object's
/// channel.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MseBreakdown {
    /// Per-pixel MSE of each frame of the window (their mean is the total).
    #[serde(deserialize_with = "nans_if_null")]
    pub by_frame: Vec<f64>,
    /// Each channel's share of the total per-pixel MSE (their sum is the
    /// total); with one object per channel, the error of each object.
    #[serde(deserialize_with = "nans_if_null")]
    pub by_channel: Vec<f64>,
}

/// Squared errors of a batch of windows, [frame][window][channel] flattened
/// (each summed over the `pixels` of a channel), added into `sums`
/// [frame][channel], except for the windows whose rollout diverged: a
/// non-finite error, or one above `pixels` in some frame and channel, more
/// than any drawing with values in [0, 1] can miss a [0, 1] image by (an
/// MLP decoder of a state that ran off to 1e10 draws such values). Returns
/// how many windows were left out.
pub fn add_windows_unless_diverged(
    sq: &[f32],
    frames: usize,
    channels: usize,
    pixels: usize,
    sums: &mut [f64],
) -> usize {
    let windows = sq.len() / (frames * channels);
    let at = |t: usize, w: usize, k: usize| sq[(t * windows + w) * channels + k];
    let bound = pixels as f32;
    let mut diverged = 0;
    for w in 0..windows {
        let held = (0..frames).all(|t| {
            (0..channels).all(|k| {
                let e = at(t, w, k);
                e.is_finite() && e <= bound
            })
        });
        if !held {
            diverged += 1;
            continue;
        }
        for t in 0..frames {
            for k in 0..channels {
                sums[t * channels + k] += at(t, w, k) as f64;
            }
        }
    }
    diverged
}

impl MseBreakdown {
    /// The total per-pixel MSE it splits.
    pub fn total(&self) -> f64 {
        self.by_channel.iter().sum()
    }
}

/// JSON has no NaN (serde_json writes null): read null back as NaN.
fn nan_if_null<'de, D: serde::Deserializer<'de>>(d: D) -> std::result::Result<f64, D::Error> {
    Ok(<Option<f64> as serde::Deserialize>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// The same for a list of numbers.
fn nans_if_null<'de, D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Vec<f64>, D::Error> {
    let v = <Vec<Option<f64>> as serde::Deserialize>::deserialize(d)?;
    Ok(v.into_iter().map(|x| x.unwrap_or(f64::NAN)).collect())
}

/// The fit of one true coordinate from its learned one (on train) and its
/// errors (on test): true = sign * learned + offset for an angle (circular
/// errors), true = scale * learned + offset for a position.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct CoordFit {
    /// Coordinate name; `abs` marks an absolute angle (a link hanging from
    /// another, compared with the sum of the true angles up the chain).
    pub name: String,
    /// Angle or position.
    pub kind: CoordKind,
    /// +-1 for an angle, the least-squares scale for a position.
    pub scale: f64,
    /// Radians or metres.
    pub offset: f64,
    /// Median error on test frames (radians, or metres).
    pub median_error: f64,
    /// 90th percentile of the error on test frames.
    pub p90_error: f64,
    /// The test errors by range of the true value: a model that encodes
    /// part of the range wrongly (a saturated encoder, a flipped half) shows
    /// here even when the overall median looks fine.
    #[serde(default)]
    pub by_range: Vec<ErrorBin>,
}

/// Test errors of the frames whose true coordinate lies in `[from, to)`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ErrorBin {
    /// Lower edge (radians, or metres).
    pub from: f64,
    /// Upper edge.
    pub to: f64,
    /// Test frames in the range.
    pub frames: usize,
    /// Median error of those frames (NaN-free: 0 frames give 0).
    pub median_error: f64,
}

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

impl CoordFit {
    /// The true coordinate predicted from a learned one.
    pub fn apply(&self, learned: f64) -> f64 {
        self.scale * learned + self.offset
    }

    /// The learned coordinate that maps to `truth`.
    pub fn invert(&self, truth: f64) -> f64 {
        (truth - self.offset) / self.scale
    }
}

/// The per-pixel MSE of a data set's windows, split by frame and channel.
#[derive(Debug, Clone)]
pub struct WindowMse {
    /// The MSE over the windows whose rollout did not diverge, split.
    pub breakdown: MseBreakdown,
    /// Windows in the data set.
    pub windows: usize,
    /// Windows whose rollout diverged ([`add_windows_unless_diverged`]),
    /// left out of `breakdown`.
    pub diverged: usize,
}

/// Per-pixel MSE of the windows of `ds`: squared error summed over frames,
/// channels and pixels, averaged over windows, divided by H * W * frames;
/// over the windows whose rollout did not diverge, the others counted apart.
pub fn mse_breakdown(
    model: &CaVae,
    ds: &DataSet,
    len: usize,
    method: Integrator,
    device: &Device,
) -> WindowMse {
    let windows = all_windows(ds, len);
    let img = ds.spec().image;
    let (c, hw) = (img.channels, img.height * img.width);
    // Squared error summed over windows and pixels, per (frame, channel).
    let mut sums = vec![0.0f64; len * c];
    let mut diverged = 0;
    for chunk in windows.chunks(512) {
        let (x, u) = batch_tensors(ds, chunk, len, device);
        let [t1, b, px] = x.dims();
        let frame = |i: usize| x.clone().narrow(0, i, 1).reshape([b, px]);
        let pred = model
            .predict(frame(0), frame(1), u, t1 - 1, method)
            .reshape([t1, b, px]);
        let sq: Vec<f32> = pred
            .sub(x)
            .powi_scalar(2)
            .reshape([t1, b, c, hw])
            .sum_dim(3)
            .try_into_vec_as::<f32>()
            .expect("float tensor");
        diverged += add_windows_unless_diverged(&sq, t1, c, hw, &mut sums);
    }
    let n = windows.len();
    let per_pixel = ((n - diverged) * hw) as f64;
    let by_frame = (0..len)
        .map(|t| sums[t * c..(t + 1) * c].iter().sum::<f64>() / per_pixel)
        .collect();
    let by_channel = (0..c)
        .map(|k| (0..len).map(|t| sums[t * c + k]).sum::<f64>() / (per_pixel * len as f64))
        .collect();
    WindowMse {
        breakdown: MseBreakdown {
            by_frame,
            by_channel,
        },
        windows: n,
        diverged,
    }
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
fn drawn_centroids(ds: &DataSet) -> Vec<Vec<Option<(f64, f64)>>> {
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

/// Pearson correlation and least-squares scale of the learned V against the
/// true V at the true configurations of up to 2048 frames of `ds`, each
/// mapped to learned coordinates through the inverse fits (None without a
/// learned V: the MLP dynamics).
pub fn potential_fit(
    model: &CaVae,
    fits: &[CoordFit],
    ds: &DataSet,
    device: &Device,
) -> Option<(f64, f64)> {
    let parts = model.parts()?;
    let spec = ds.spec();
    let truth = TrueModel::new(spec.kind);
    let (s, n) = (spec.state_dim(), spec.nq());
    let frames = ds.n_controls * ds.n_traj * ds.n_frames;
    let step = frames.div_ceil(2048).max(1);
    let picked: Vec<usize> = (0..frames).step_by(step).collect();
    let mut learned = Vec::with_capacity(picked.len() * n);
    let mut true_v = Vec::with_capacity(picked.len());
    for &i in &picked {
        let q = &ds.states[i * s..i * s + n];
        for (j, f) in fits.iter().enumerate() {
            learned.push(f.invert(object_truth(spec, j, q)) as f32);
        }
        let qf: Vec<f64> = q.iter().map(|&v| v as f64).collect();
        true_v.push(truth.potential(&qf));
    }
    let q = Tensor::<2>::from_data(TensorData::new(learned, [picked.len(), n]), device);
    let e = model.embedding().embed(q);
    let v: Vec<f64> = parts
        .potential(e)
        .try_into_vec_as::<f32>()
        .expect("float tensor")
        .into_iter()
        .map(|x| x as f64)
        .collect();
    Some((pearson(&v, &true_v), affine_fit(&true_v, &v).0))
}

/// [`InputResponse`] of `parts` (on embedding `emb`, coordinates related to
/// the truth by `fits`) at the true configuration `q`.
pub fn input_response(
    parts: &dyn LagrangianParts,
    emb: &Embedding,
    fits: &[CoordFit],
    kind: SystemKind,
    q: &[f64],
    device: &Device,
) -> InputResponse {
    let spec = kind.spec();
    let n = fits.len();
    let learned_q: Vec<f32> = (0..n)
        .map(|j| fits[j].invert(object_truth(spec, j, q)) as f32)
        .collect();
    let e = emb.embed(Tensor::<2>::from_data(
        TensorData::new(learned_q, [1, n]),
        device,
    ));
    let (m, _) = parts.mass_jvp(e.clone(), emb.tangents(e.clone()));
    let g = parts.input_matrix(e);
    let inputs = g.dims()[2];
    let host = |t: Tensor<3>, rows: usize, cols: usize| {
        let v: Vec<f32> = t.try_into_vec_as::<f32>().expect("float tensor");
        DMatrix::from_row_iterator(rows, cols, v.into_iter().map(f64::from))
    };
    let (m, g) = (host(m, n, n), host(g, n, inputs));
    let solve = |m: DMatrix<f64>, g: &DMatrix<f64>| {
        m.lu()
            .solve(g)
            .unwrap_or_else(|| DMatrix::from_element(g.nrows(), g.ncols(), f64::NAN))
    };
    // Learned coordinate j = (object_truth_j(q) - offset_j) / scale_j, and
    // object_truth is linear in q (a sum of joint angles up the chain): so
    // learned accelerations are D T qddot with D = diag(1 / scale) and T
    // that sum; their true-coordinate rows are T^-1 D^-1 times the learned.
    let mut t = DMatrix::<f64>::zeros(n, n);
    for k in 0..n {
        let mut unit = vec![0.0; n];
        unit[k] = 1.0;
        for j in 0..n {
            t[(j, k)] = object_truth(spec, j, &unit);
        }
    }
    let d_inv = DMatrix::from_diagonal(&DVector::from_iterator(n, fits.iter().map(|f| f.scale)));
    let to_true = t
        .try_inverse()
        .expect("a chain of joint angles is invertible")
        * d_inv;
    let learned = to_true * solve(m, &g);
    let truth_model = TrueModel::new(kind);
    let truth = solve(truth_model.mass(q), &truth_model.input_matrix(q));
    let rows = |a: &DMatrix<f64>| {
        (0..a.nrows())
            .map(|i| (0..a.ncols()).map(|j| a[(i, j)]).collect())
            .collect()
    };
    let det = |a: &DMatrix<f64>| a.is_square().then(|| a.determinant());
    InputResponse {
        at: q.to_vec(),
        det_learned: det(&learned),
        det_true: det(&truth),
        learned: rows(&learned),
        truth: rows(&truth),
    }
}

/// A warning for a controller aimed at `goal`, when the run's saved
/// `eval.json` found the learned forced response there turned the other way
/// round from the true one; None when it did not, or says nothing of that
/// goal (no report, an older one, another goal).
pub fn orientation_warning(run: &Path, goal: &[f64]) -> Option<String> {
    let path = run.join("eval.json");
    let report: EvalReport = serde_json::from_slice(&std::fs::read(&path).ok()?).ok()?;
    let ir = report.input_response?;
    let same_goal =
        ir.at.len() == goal.len() && ir.at.iter().zip(goal).all(|(a, b)| (a - b).abs() < 1e-9);
    let (learned, truth) = (ir.det_learned?, ir.det_true?);
    (same_goal && ir.turned_round()?).then(|| {
        format!(
            "{}: the learned forced response M^-1 g at this goal has the opposite orientation to the true one (det {learned:+.3} against {truth:+.3}); the controller inverts the learned g there, so expect it to fail whatever the gains",
            path.display()
        )
    })
}

/// Pearson correlation coefficient.
pub fn pearson(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let cov: f64 = a.iter().zip(b).map(|(x, y)| (x - ma) * (y - mb)).sum();
    let va: f64 = a.iter().map(|x| (x - ma).powi(2)).sum();
    let vb: f64 = b.iter().map(|y| (y - mb).powi(2)).sum();
    cov / (va * vb).sqrt()
}

/// Evaluates a run (on the data folder of its config, or `data`).
pub fn evaluate(run: &RunDir, data: Option<&Path>) -> Result<EvalReport> {
    evaluate_with(run, data, None)
}

/// [`evaluate`] with the rollouts' integrator chosen (default: the config's
/// `eval.integrator`).
pub fn evaluate_with(
    run: &RunDir,
    data: Option<&Path>,
    integrator: Option<Integrator>,
) -> Result<EvalReport> {
    let device = eval_device();
    let (mut cfg, model, ckpt) = load_model(run, &device)?;
    if let Some(d) = data {
        cfg.data = d.to_path_buf();
    }
    if let Some(m) = integrator {
        cfg.eval.integrator = m;
    }
    let train = load_split_or_generate(&cfg, "train")?;
    let test = load_split_or_generate(&cfg, "test")?;
    let len = cfg.train.t_pred + 1;
    let method = cfg.eval.integrator;
    let on_train = mse_breakdown(&model, &train, len, method, &device);
    let on_test = mse_breakdown(&model, &test, len, method, &device);
    let spec = train.spec();
    // Cartesian object positions (PAIG) are no fit of the system's
    // coordinates one by one: they are fitted to where each object is
    // drawn, and get no V comparison.
    let (coordinates, potential) = if model.cartesian() {
        (fit_cartesian(&model, &train, &test, &device), None)
    } else {
        let fit = learned_and_true(&model, &train, &device);
        let held = learned_and_true(&model, &test, &device);
        let coordinates = fit_coordinates(spec, &fit, &held);
        let potential = potential_fit(&model, &coordinates, &test, &device);
        (coordinates, potential)
    };
    let input_response = match (model.parts(), potential) {
        (Some(parts), Some(_)) => {
            let goal = cfg
                .control
                .clone()
                .unwrap_or_else(|| crate::run::config::ControlConfig::paper(spec.kind))
                .goal;
            Some(input_response(
                parts,
                model.embedding(),
                &coordinates,
                spec.kind,
                &goal,
                &device,
            ))
        }
        _ => None,
    };
    // Normalised image units are half the view per unit.
    let link_length_m = model.link_length().map(|l| {
        l.try_into_vec_as::<f32>().expect("float tensor")[0] as f64 * spec.image.view_m / 2.0
    });
    Ok(EvalReport {
        system: cfg.system.clone(),
        checkpoint: ckpt,
        integrator: method,
        window: len,
        train_mse: on_train.breakdown.total(),
        test_mse: on_test.breakdown.total(),
        windows: (on_train.windows, on_test.windows),
        diverged: (on_train.diverged, on_test.diverged),
        test_breakdown: Some(on_test.breakdown),
        coordinates,
        potential_corr: potential.map(|p| p.0),
        potential_scale: potential.map(|p| p.1),
        link_length_m,
        input_response,
        reference: Some(reference_mse(&train, &test, len)),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_window_whose_rollout_diverged_is_left_out_and_counted() {
        // 2 frames x 3 windows x 1 channel of 100 pixels; window 1 turns NaN
        // in frame 1.
        let sq = [1.0, 2.0, 3.0, 10.0, f32::NAN, 30.0];
        let mut sums = vec![0.0; 2];
        assert_eq!(add_windows_unless_diverged(&sq, 2, 1, 100, &mut sums), 1);
        assert_eq!(sums, vec![4.0, 40.0]);
        // Infinities count too; channels are kept apart.
        let sq = [1.0, 2.0, f32::INFINITY, 4.0];
        let mut sums = vec![0.0; 2];
        assert_eq!(add_windows_unless_diverged(&sq, 1, 2, 100, &mut sums), 1);
        assert_eq!(sums, vec![1.0, 2.0]);
        // So does a finite error no [0, 1] drawing can make (over 1 a
        // pixel); exactly 1 a pixel (white on black) is kept.
        let sq = [100.0, 100.5, 3.0];
        let mut sums = vec![0.0; 1];
        assert_eq!(add_windows_unless_diverged(&sq, 1, 1, 100, &mut sums), 1);
        assert_eq!(sums, vec![103.0]);
    }

    /// A one-control data set of these frames, its states, controls and
    /// times zero: for what depends on the images alone.
    fn frames_only(
        system: crate::system::SystemKind,
        n_traj: usize,
        n_frames: usize,
        images: Vec<u8>,
    ) -> DataSet {
        let spec = system.spec();
        DataSet {
            system,
            n_controls: 1,
            n_traj,
            n_frames,
            controls: vec![0.0; spec.control_dim()],
            images,
            states: vec![0.0; n_traj * n_frames * spec.state_dim()],
            time: vec![0.0; n_frames],
            meta: crate::data::DataMeta {
                seed: 0,
                dt: 0.05,
                generator: "test".into(),
                mjcf_sha256: String::new(),
                split: "train".into(),
            },
        }
    }

    #[test]
    fn the_reference_mses_are_those_of_black_and_mean_frames() {
        // Two trajectories of 3 one-pixel frames: 255 0 255 and 0 0 255
        // (values 1 0 1, 0 0 1); mean frame 0.5; windows of 2 frames.
        let spec = crate::system::SystemKind::Pendulum.spec();
        let px = spec.image.len();
        let frame = |on: bool| vec![if on { 255u8 } else { 0 }; px];
        let images: Vec<u8> = [true, false, true, false, false, true]
            .iter()
            .flat_map(|&on| frame(on))
            .collect();
        let ds = frames_only(crate::system::SystemKind::Pendulum, 2, 3, images);
        let r = reference_mse(&ds, &ds, 2);
        // Windows (frames 0-1, 1-2) of each trajectory: lit frames counted
        // 1 + 1 (first) and 1 (second) of 8 frame slots.
        assert!((r.black.0 - 3.0 / 8.0).abs() < 1e-12, "{r:?}");
        // Against 0.5 every pixel of every frame is off by 0.5.
        assert!((r.mean_frame.1 - 0.25).abs() < 1e-12, "{r:?}");
    }

    #[test]
    fn an_object_is_drawn_at_its_channels_centroid_in_metres() {
        let spec = crate::system::SystemKind::Cartpole.spec();
        let img = spec.image;
        let (h, w) = (img.height, img.width);
        let mut images = vec![0u8; img.len()];
        // The cart's channel: two equal pixels in row 0, columns 0 and 2;
        // the pole's channel empty (out of view).
        let cart = spec.objects[0].channel;
        images[cart * h * w] = 200;
        images[cart * h * w + 2] = 200;
        let ds = frames_only(crate::system::SystemKind::Cartpole, 1, 1, images);
        let c = drawn_centroids(&ds);
        // Pixel centres at column 1's (x = 3 / w - 1) and row 0's
        // (y = 1 / h - 1), half the view's metres a normalised unit.
        let (x, y) = c[0][0].expect("the cart is in view");
        let m = spec.image.view_m / 2.0;
        assert!((x - (3.0 / w as f64 - 1.0) * m).abs() < 1e-12, "{x}");
        assert!((y - (1.0 / h as f64 - 1.0) * m).abs() < 1e-12, "{y}");
        assert_eq!(c[1][0], None);
    }

    #[test]
    fn an_eval_json_with_null_mses_reads_back_as_nan() {
        let json = r#"{"system":"acrobot","checkpoint":"c","integrator":"rk4","window":5,
            "train_mse":null,"test_mse":0.5,"windows":[4,4],
            "test_breakdown":{"by_frame":[0.1,null],"by_channel":[null]},
            "coordinates":[],"potential_corr":null,"link_length_m":null}"#;
        let r: EvalReport = serde_json::from_str(json).unwrap();
        assert!(r.train_mse.is_nan());
        assert_eq!(r.test_mse, 0.5);
        assert_eq!(r.diverged, (0, 0));
        let b = r.test_breakdown.unwrap();
        assert_eq!(b.by_frame[0], 0.1);
        assert!(b.by_frame[1].is_nan() && b.by_channel[0].is_nan());
    }
}
