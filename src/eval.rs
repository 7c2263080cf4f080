//! Evaluation of a trained run: the paper's per-pixel MSE on train and test
//! windows (RK4 rollouts), and how interpretable the learned coordinate is
//! (angle error after an offset/sign fit, learned V against the true V).
use crate::checkpoint;
use crate::config::Config;
use crate::data::windows::{all_windows, batch_tensors};
use crate::data::DataSet;
use crate::error::{Error, Result};
use crate::model::{integrate::Integrator, PendulumVae};
use crate::physics::TrueModel;
use crate::train::{load_split_or_generate, new_model, RunDir};
use burn::tensor::{Device, Tensor, TensorData};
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
    /// Per-pixel MSE over the training windows.
    pub train_mse: f64,
    /// Per-pixel MSE over the test windows.
    pub test_mse: f64,
    /// Windows evaluated (train, test).
    pub windows: (usize, usize),
    /// Learned-vs-true angle after the fit.
    pub angle: AngleFit,
    /// Pearson correlation of the learned V with the true potential over a
    /// grid of true angles (after the same fit).
    pub potential_corr: f64,
}

/// The fit true = sign * learned + offset (on train) and its errors (on test).
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct AngleFit {
    /// +1 or -1.
    pub sign: f64,
    /// Radians.
    pub offset: f64,
    /// Median circular error on test frames, radians.
    pub median_error: f64,
    /// 90th percentile of the circular error on test frames, radians.
    pub p90_error: f64,
}

/// The evaluation device (no autodiff).
pub fn eval_device() -> Device {
    Device::flex()
}

/// Loads the run's best checkpoint (or its latest) on `device`.
pub fn load_model(run: &RunDir, device: &Device) -> Result<(Config, PendulumVae, String)> {
    let cfg = run.load_config()?;
    let dir = if checkpoint::exists(&run.best()) {
        run.best()
    } else {
        run.latest()
    };
    if !checkpoint::exists(&dir) {
        return Err(Error::invalid(
            run.root.display().to_string(),
            "no checkpoint in this run folder (train it first)",
        ));
    }
    let model = new_model(&cfg, device)?;
    let (model, _, _) = checkpoint::load(&dir, model, None)?;
    Ok((cfg, model, dir.display().to_string()))
}

/// Per-pixel MSE of the windows of `ds`: squared error summed over frames,
/// channels and pixels, averaged over windows, divided by H * W * frames.
pub fn per_pixel_mse(
    model: &PendulumVae,
    ds: &DataSet,
    len: usize,
    method: Integrator,
    device: &Device,
) -> (f64, usize) {
    let windows = all_windows(ds, len);
    let img = ds.spec().image;
    let mut total = 0.0;
    for chunk in windows.chunks(512) {
        let (x, u) = batch_tensors(ds, chunk, len, device);
        let [t1, b, px] = x.dims();
        let frame = |i: usize| x.clone().narrow(0, i, 1).reshape([b, px]);
        let pred = model
            .predict(frame(0), frame(1), u, t1 - 1, method)
            .reshape([t1, b, px]);
        let sq: f64 = pred.sub(x).powi_scalar(2).sum().into_scalar::<f32>() as f64;
        total += sq;
    }
    let n = windows.len();
    (total / n as f64 / (img.height * img.width * len) as f64, n)
}

fn wrap(a: f64) -> f64 {
    (a + PI).rem_euclid(2.0 * PI) - PI
}

fn percentile(mut v: Vec<f64>, p: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    let i = ((v.len() - 1) as f64 * p).round() as usize;
    v[i]
}

/// Learned angles (encoder means) and true angles of every frame of `ds`.
pub fn learned_and_true_angles(
    model: &PendulumVae,
    ds: &DataSet,
    device: &Device,
) -> (Vec<f64>, Vec<f64>) {
    let px = ds.spec().image.len();
    let s = ds.spec().state_dim();
    let frames = ds.n_controls * ds.n_traj * ds.n_frames;
    let mut learned = Vec::with_capacity(frames);
    for start in (0..frames).step_by(1024) {
        let end = (start + 1024).min(frames);
        let x: Vec<f32> = ds.images[start * px..end * px]
            .iter()
            .map(|&v| v as f32 / 255.0)
            .collect();
        let x = Tensor::<2>::from_data(TensorData::new(x, [end - start, px]), device);
        let code = model.encode(x);
        let m: Vec<f32> = code.mean.try_into_vec_as::<f32>().expect("float tensor");
        learned.extend(m.chunks(2).map(|cs| (cs[1] as f64).atan2(cs[0] as f64)));
    }
    let truth = (0..frames).map(|i| ds.states[i * s] as f64).collect();
    (learned, truth)
}

/// Fits true = sign * learned + offset on `fit` and measures it on `test`.
pub fn fit_angles(fit: (&[f64], &[f64]), test: (&[f64], &[f64])) -> AngleFit {
    let mut best: Option<(f64, AngleFit)> = None;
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
        let candidate = AngleFit {
            sign,
            offset,
            median_error: percentile(e.clone(), 0.5),
            p90_error: percentile(e, 0.9),
        };
        if best.as_ref().is_none_or(|(m, _)| train_med < *m) {
            best = Some((train_med, candidate));
        }
    }
    best.expect("two candidates").1
}

/// Pearson correlation of the learned V with the true V over true angles,
/// mapping each true angle to the learned one through the fit.
pub fn potential_correlation(
    model: &PendulumVae,
    fit: &AngleFit,
    cfg: &Config,
    device: &Device,
) -> Result<f64> {
    let kind = cfg.system_kind()?;
    let truth = TrueModel::new(kind);
    let n = 256;
    let phis: Vec<f64> = (0..n)
        .map(|i| -PI + 2.0 * PI * i as f64 / n as f64)
        .collect();
    let learned: Vec<f32> = phis
        .iter()
        .map(|&p| (fit.sign * (p - fit.offset)) as f32)
        .collect();
    let q = Tensor::<2>::from_data(TensorData::new(learned, [n, 1]), device);
    let e = model.embedding().embed(q);
    let v: Vec<f64> = model
        .parts()
        .potential(e)
        .try_into_vec_as::<f32>()
        .expect("float tensor")
        .into_iter()
        .map(|x| x as f64)
        .collect();
    let t: Vec<f64> = phis.iter().map(|&p| truth.potential(&[p])).collect();
    Ok(pearson(&v, &t))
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
    let device = eval_device();
    let (mut cfg, model, ckpt) = load_model(run, &device)?;
    if let Some(d) = data {
        cfg.data = d.to_path_buf();
    }
    let train = load_split_or_generate(&cfg, "train")?;
    let test = load_split_or_generate(&cfg, "test")?;
    let len = cfg.train.t_pred + 1;
    let method = cfg.eval.integrator;
    let (train_mse, n_train) = per_pixel_mse(&model, &train, len, method, &device);
    let (test_mse, n_test) = per_pixel_mse(&model, &test, len, method, &device);
    let (lt, tt) = learned_and_true_angles(&model, &train, &device);
    let (ls, ts) = learned_and_true_angles(&model, &test, &device);
    let angle = fit_angles((&lt, &tt), (&ls, &ts));
    let potential_corr = potential_correlation(&model, &angle, &cfg, &device)?;
    Ok(EvalReport {
        system: cfg.system.clone(),
        checkpoint: ckpt,
        integrator: method,
        window: len,
        train_mse,
        test_mse,
        windows: (n_train, n_test),
        angle,
        potential_corr,
    })
}
