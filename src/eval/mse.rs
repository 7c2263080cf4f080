//! The paper's per-pixel MSE over windows, and the references it is read against.
use super::report::{MseBreakdown, ReferenceMse};
use crate::data::windows::{all_windows, batch_tensors};
use crate::data::DataSet;
use crate::model::{integrate::Integrator, CaVae};
use burn::tensor::Device;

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
