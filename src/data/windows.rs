//! Training windows: every run of T_pred + 1 consecutive frames of every
//! trajectory, grouped into batches (one control value per batch when asked,
//! zero-control batches alternating with the others, as the reference did).
use crate::data::DataSet;
use burn::tensor::{Device, Tensor, TensorData};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// One window: trajectory `n` under control `u`, frames t0 .. t0 + len.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Window {
    /// Control index.
    pub u: usize,
    /// Trajectory index.
    pub n: usize,
    /// First frame.
    pub t0: usize,
}

/// All windows of `len` frames of a data set, control by control.
pub fn all_windows(ds: &DataSet, len: usize) -> Vec<Window> {
    let per_traj = (ds.n_frames + 1).saturating_sub(len);
    (0..ds.n_controls)
        .flat_map(|u| {
            (0..ds.n_traj).flat_map(move |n| (0..per_traj).map(move |t0| Window { u, n, t0 }))
        })
        .collect()
}

/// How many batches [`epoch_batches`] makes of `n_traj` trajectories of
/// `n_frames` frames under `n_controls` controls, one of them zero when
/// `zero_control` (known without the data: for estimates).
pub fn batches_per_epoch(
    (n_traj, n_frames, n_controls): (usize, usize, usize),
    zero_control: bool,
    len: usize,
    batch: usize,
    homogeneous: bool,
) -> usize {
    let per_control = n_traj * (n_frames + 1).saturating_sub(len);
    if !homogeneous {
        return (per_control * n_controls).div_ceil(batch);
    }
    let each = per_control.div_ceil(batch);
    let others = n_controls - usize::from(zero_control);
    match (zero_control, others) {
        (_, 0) => each * n_controls,
        (false, _) => each * others,
        (true, _) => 2 * each * others,
    }
}

/// The batches of one epoch, a pure function of (seed, epoch): resuming
/// mid-epoch replays the same order.
pub fn epoch_batches(
    ds: &DataSet,
    len: usize,
    batch: usize,
    homogeneous: bool,
    seed: u64,
    epoch: u64,
) -> Vec<Vec<Window>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(epoch);
    let mut windows = all_windows(ds, len);
    if !homogeneous {
        windows.shuffle(&mut rng);
        return windows.chunks(batch).map(|c| c.to_vec()).collect();
    }
    let zero = (0..ds.n_controls).find(|&u| ds.control(u).iter().all(|&x| x == 0.0));
    let mut zero_batches = Vec::new();
    let mut other_batches = Vec::new();
    for u in 0..ds.n_controls {
        let mut mine: Vec<Window> = windows.iter().copied().filter(|w| w.u == u).collect();
        mine.shuffle(&mut rng);
        let batches = mine.chunks(batch).map(|c| c.to_vec());
        if Some(u) == zero {
            zero_batches.extend(batches);
        } else {
            other_batches.extend(batches);
        }
    }
    other_batches.shuffle(&mut rng);
    windows.clear();
    if other_batches.is_empty() {
        return zero_batches;
    }
    if zero_batches.is_empty() {
        return other_batches;
    }
    // Zero-control batches alternate with the others, cycling as needed: the
    // unforced dynamics is seen as often as all the forced ones together.
    let mut out = Vec::with_capacity(2 * other_batches.len());
    for (i, b) in other_batches.into_iter().enumerate() {
        out.push(zero_batches[i % zero_batches.len()].clone());
        out.push(b);
    }
    out
}

/// The frames of a batch as [len, B, C*H*W] in [0, 1], and its controls [B, m].
pub fn batch_tensors(
    ds: &DataSet,
    windows: &[Window],
    len: usize,
    device: &Device,
) -> (Tensor<3>, Tensor<2>) {
    let px = ds.spec().image.len();
    let b = windows.len();
    let mut x = vec![0f32; len * b * px];
    for (i, w) in windows.iter().enumerate() {
        for t in 0..len {
            let src = ds.image(w.u, w.n, w.t0 + t);
            let dst = &mut x[(t * b + i) * px..(t * b + i + 1) * px];
            for (d, &s) in dst.iter_mut().zip(src) {
                *d = s as f32 / 255.0;
            }
        }
    }
    let m = ds.spec().control_dim();
    let u: Vec<f32> = windows
        .iter()
        .flat_map(|w| ds.control(w.u).to_vec())
        .collect();
    (
        Tensor::<3>::from_data(TensorData::new(x, [len, b, px]), device),
        Tensor::<2>::from_data(TensorData::new(u, [b, m]), device),
    )
}
