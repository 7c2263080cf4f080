//! The paper's figures for trained runs, as data and as PNG charts: per-pixel
//! MSE against the prediction horizon, prediction and reconstruction strips,
//! the learned V against the true potential, learned against true
//! coordinates, energy along a rollout, and a controlled episode.
use crate::control::Episode;
use crate::data::DataSet;
use crate::error::{Error, Result};
use crate::eval::{affine_fit, learned_and_true, learned_coordinates, CoordFit};
use crate::model::integrate::Integrator;
use crate::model::CaVae;
use crate::predict::{rollout_against_truth, Rollout};
use crate::sim::truth::TrueModel;
use crate::sim::{FrameRenderer, Simulator};
use crate::system::{CoordKind, SystemKind, SystemSpec};
use crate::viz::frames::{save_grid_png, to_u8};
use crate::viz::plots::{save_chart, Chart, Series};
use burn::tensor::{Device, Tensor, TensorData};
use std::path::{Path, PathBuf};

/// RK4 predictions of `steps` frames from the first two frames of each of
/// the first `trajectories` test trajectories (zero control), next to
/// MuJoCo's truth; the strips, the horizon curve and the energy chart all
/// read from these.
pub fn rollouts(
    model: &CaVae,
    test: &DataSet,
    steps: usize,
    trajectories: usize,
    device: &Device,
) -> Result<Vec<Rollout>> {
    let mut sim = Simulator::new(test.spec())?;
    let mut renderer = FrameRenderer::new(&sim)?;
    (0..trajectories.min(test.n_traj).max(1))
        .map(|traj| {
            rollout_against_truth(
                model,
                Integrator::Rk4,
                test,
                (traj, 0),
                steps,
                (&mut sim, &mut renderer),
                device,
            )
        })
        .collect()
}

/// Mean per-pixel MSE at each horizon over `rollouts`.
pub fn horizon_mse(rollouts: &[Rollout]) -> Vec<f64> {
    let k = rollouts.len() as f64;
    let steps = rollouts
        .iter()
        .map(|r| r.mse_per_step.len())
        .min()
        .unwrap_or(0);
    (0..steps)
        .map(|t| rollouts.iter().map(|r| r.mse_per_step[t]).sum::<f64>() / k)
        .collect()
}

/// One chart of per-pixel MSE (log scale) against the horizon, one line per
/// named curve.
pub fn horizon_chart(path: &Path, system: &str, curves: &[(String, Vec<f64>)]) -> Result<()> {
    let series = curves
        .iter()
        .map(|(name, v)| {
            Series::line(
                name.clone(),
                v.iter()
                    .enumerate()
                    .skip(1)
                    .map(|(t, &m)| (t as f64, m))
                    .collect(),
            )
        })
        .collect();
    save_chart(
        path,
        &Chart {
            title: format!("{system}: prediction error against horizon (RK4, zero control)"),
            x_label: "predicted steps (0.05 s each)".into(),
            y_label: "per-pixel MSE".into(),
            series,
            log_y: true,
        },
    )
}

/// True row over predicted row of a rollout, every 4th frame (the paper's
/// Figures 3, 5 and 7).
pub fn prediction_strip(path: &Path, spec: &SystemSpec, r: &Rollout) -> Result<()> {
    let pick = |v: &[Vec<u8>]| v.iter().step_by(4).cloned().collect::<Vec<_>>();
    save_grid_png(path, &[pick(&r.truth), pick(&r.predicted)], spec.image, 2)
}

/// (caption, PNG path) pairs, in the order a report shows them.
pub type Figures = Vec<(String, PathBuf)>;

/// The per-variant figures of one system (the paper's Figures 3, 5, 6 and
/// 7), into `dir`: for each `(tag, caption name, model)` a 60-step strip
/// `predict_<tag>.png` and, for the acrobot, `reconstruct_<tag>.png`; then
/// every model's horizon curve in `mse_horizon.png` and `mse_horizon.csv`.
/// Returns the (caption, path) pairs, the chart first, and each model's
/// first rollout.
pub fn variant_figures(
    dir: &Path,
    models: &[(String, String, &CaVae)],
    test: &DataSet,
    (steps, trajectories): (usize, usize),
    device: &Device,
) -> Result<(Figures, Vec<Rollout>)> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let spec = test.spec();
    let (mut figs, mut curves, mut firsts) = (Vec::new(), Vec::new(), Vec::new());
    for (tag, name, model) in models {
        let mut rs = rollouts(model, test, steps, trajectories, device)?;
        curves.push((name.clone(), horizon_mse(&rs)));
        let p = dir.join(format!("predict_{tag}.png"));
        prediction_strip(&p, spec, &rs[0])?;
        figs.push((
            format!(
                "{steps}-step prediction, {name} (top: truth, bottom: prediction, every 4th frame)"
            ),
            p,
        ));
        if spec.kind == SystemKind::Acrobot {
            let p = dir.join(format!("reconstruct_{tag}.png"));
            reconstruction_strip(&p, model, test, 0, device)?;
            figs.push((
                format!(
                    "reconstruction, {name} (top: truth, bottom: each frame encoded and decoded)"
                ),
                p,
            ));
        }
        firsts.push(rs.swap_remove(0));
    }
    let p = dir.join("mse_horizon.png");
    horizon_chart(&p, spec.name, &curves)?;
    figs.insert(
        0,
        (
            "per-pixel MSE against prediction horizon, every variant".into(),
            p,
        ),
    );
    let mut csv = String::from("variant,step,per_pixel_mse\n");
    for (name, v) in &curves {
        for (t, m) in v.iter().enumerate() {
            csv.push_str(&format!("{name},{t},{m}\n"));
        }
    }
    let p = dir.join("mse_horizon.csv");
    crate::files::write_atomically(&p, |f| f.write_all(csv.as_bytes()))?;
    Ok((figs, firsts))
}

/// True row over reconstructed row (each frame encoded and decoded alone)
/// for the first frames of test trajectory `traj` (the paper's Figure 6).
pub fn reconstruction_strip(
    path: &Path,
    model: &CaVae,
    test: &DataSet,
    traj: usize,
    device: &Device,
) -> Result<()> {
    let spec = test.spec();
    let px = spec.image.len();
    let frames: Vec<Vec<u8>> = (0..test.n_frames)
        .map(|f| test.image(0, traj, f).to_vec())
        .collect();
    let x: Vec<f32> = frames
        .iter()
        .flat_map(|f| f.iter().map(|&v| v as f32 / 255.0))
        .collect();
    let x = Tensor::<2>::from_data(TensorData::new(x, [frames.len(), px]), device);
    let codes = model.encode(x);
    let e = Tensor::cat(codes.iter().map(|c| c.mean_embedding()).collect(), 1);
    let n = model.embedding().n();
    let z = Tensor::cat(vec![e.clone(), Tensor::zeros([frames.len(), n], device)], 1);
    let rec: Vec<f32> = model
        .decode(z)
        .try_into_vec_as::<f32>()
        .expect("float tensor");
    let rec: Vec<Vec<u8>> = rec.chunks(px).map(to_u8).collect();
    let pick = |v: &[Vec<u8>]| v.iter().step_by(2).cloned().collect::<Vec<_>>();
    save_grid_png(path, &[pick(&frames), pick(&rec)], spec.image, 2)
}

/// Learned against true coordinates on the test frames, through `fits`
/// (the evaluation's, made on the train split), one series per coordinate.
pub fn coordinates_chart(
    path: &Path,
    model: &CaVae,
    fits: &[CoordFit],
    test: &DataSet,
    device: &Device,
) -> Result<()> {
    let spec = test.spec();
    let held = learned_and_true(model, test, device);
    let every = (held.0[0].len() / 1500).max(1);
    let mut series = Vec::new();
    for (j, f) in fits.iter().enumerate() {
        let pts = held.0[j]
            .iter()
            .zip(&held.1[j])
            .step_by(every)
            .map(|(&l, &t)| {
                let p = f.apply(l);
                match f.kind {
                    // The fitted angle on the branch nearest the truth.
                    CoordKind::Angle => {
                        let tau = std::f64::consts::TAU;
                        let w = (t + std::f64::consts::PI).rem_euclid(tau) - std::f64::consts::PI;
                        let d =
                            (p - w + std::f64::consts::PI).rem_euclid(tau) - std::f64::consts::PI;
                        (w, w + d)
                    }
                    CoordKind::Position => (t, p),
                }
            })
            .collect();
        series.push(Series::points(
            format!("{} (median error {:.3})", f.name, f.median_error),
            pts,
        ));
    }
    let lo_hi = |kind: CoordKind| match kind {
        CoordKind::Angle => (-std::f64::consts::PI, std::f64::consts::PI),
        CoordKind::Position => (-2.4, 2.4),
    };
    let (lo, hi) = fits
        .iter()
        .map(|f| lo_hi(f.kind))
        .fold((f64::INFINITY, f64::NEG_INFINITY), |a, b| {
            (a.0.min(b.0), a.1.max(b.1))
        });
    series.push(Series::reference("identity", vec![(lo, lo), (hi, hi)]));
    save_chart(
        path,
        &Chart {
            title: format!(
                "{}: learned coordinates (fitted) against the truth, test frames",
                spec.name
            ),
            x_label: "true coordinate (rad, or m)".into(),
            y_label: "learned coordinate after the fit".into(),
            series,
            log_y: false,
        },
    )
}

/// The learned V against the true potential: over the first coordinate's
/// range (others at 0, true coordinates mapped through the fits), the
/// learned V scaled and offset onto the true one by least squares (V is
/// learned up to both).
pub fn potential_chart(
    path: &Path,
    model: &CaVae,
    fits: &[CoordFit],
    spec: &SystemSpec,
    device: &Device,
) -> Result<bool> {
    let Some(parts) = model.parts() else {
        return Ok(false);
    };
    let truth = TrueModel::new(spec.kind)?;
    let n = spec.nq();
    let g = 181;
    // Sweep the first angle (the one that carries the potential).
    let sweep = spec
        .coordinates
        .iter()
        .position(|c| c.kind == CoordKind::Angle)
        .unwrap_or(0);
    let (lo, hi) = match spec.coordinates[sweep].kind {
        CoordKind::Angle => (-std::f64::consts::PI, std::f64::consts::PI),
        CoordKind::Position => (-2.2, 2.2),
    };
    let qs: Vec<Vec<f64>> = (0..g)
        .map(|i| {
            let mut q = vec![0.0; n];
            q[sweep] = lo + (hi - lo) * i as f64 / (g - 1) as f64;
            q
        })
        .collect();
    // Each true configuration as the objects show it, through the fits.
    let learned_q: Vec<f32> = qs
        .iter()
        .flat_map(|q| {
            learned_coordinates(spec, fits, q)
                .into_iter()
                .map(|x| x as f32)
        })
        .collect();
    let qt = Tensor::<2>::from_data(TensorData::new(learned_q, [g, n]), device);
    let v: Vec<f64> = parts
        .potential(model.embedding().embed(qt))
        .try_into_vec_as::<f32>()
        .expect("float tensor")
        .into_iter()
        .map(f64::from)
        .collect();
    let tv: Vec<f64> = qs.iter().map(|q| truth.potential(q)).collect();
    let (a, b) = affine_fit(&v, &tv);
    let x = |i: usize| qs[i][sweep];
    let name = spec.coordinates[sweep].name;
    save_chart(
        path,
        &Chart {
            title: format!(
                "{}: learned V against the true potential (other coordinates 0)",
                spec.name
            ),
            x_label: format!("{name} (rad)"),
            y_label: "potential energy (J)".into(),
            series: vec![
                Series::line(
                    format!("learned V, scaled by {a:.3} and offset"),
                    (0..g).map(|i| (x(i), a * v[i] + b)).collect(),
                ),
                Series::reference("true V", (0..g).map(|i| (x(i), tv[i])).collect()),
            ],
            log_y: false,
        },
    )?;
    Ok(true)
}

/// Energy along a prediction `r` of test trajectory `traj`: the true energy
/// of the simulated states and the learned energy of the latent rollout,
/// both as a change from step 0 divided by the potential's range (the
/// learned energy has its own scale).
pub fn energy_chart(
    path: &Path,
    model: &CaVae,
    spec: &SystemSpec,
    r: &Rollout,
    traj: usize,
) -> Result<bool> {
    let (Some(parts), Some(e)) = (model.parts(), model.energy(r.latent.clone())) else {
        return Ok(false);
    };
    let truth = TrueModel::new(spec.kind)?;
    let to_vec = |t: Tensor<2>| -> Vec<f64> {
        t.try_into_vec_as::<f32>()
            .expect("float tensor")
            .into_iter()
            .map(f64::from)
            .collect()
    };
    let learned = to_vec(e);
    let de = model.embedding().dim();
    let learned_v = to_vec(parts.potential(r.latent.clone().narrow(1, 0, de)));
    let te: Vec<f64> = r.states.iter().map(|s| truth.energy(s)).collect();
    let tv: Vec<f64> = r
        .states
        .iter()
        .map(|s| truth.potential(&s[..spec.nq()]))
        .collect();
    // Each energy against the range of its own potential over the rollout,
    // which puts the learned energy (of arbitrary scale) on the true one's.
    let span = |v: &[f64]| {
        let (lo, hi) = v
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
                (a.min(x), b.max(x))
            });
        (hi - lo).max(1e-9)
    };
    let rel = |v: &[f64], scale: f64| -> Vec<(f64, f64)> {
        v.iter()
            .enumerate()
            .map(|(t, x)| (t as f64, (x - v[0]) / scale))
            .collect()
    };
    let (learned_scale, true_scale) = (span(&learned_v), span(&tv));
    save_chart(
        path,
        &Chart {
            title: format!(
                "{}: energy along a {}-step prediction (test trajectory {traj})",
                spec.name,
                r.states.len() - 1
            ),
            x_label: "step (0.05 s)".into(),
            y_label: "(E - E0) / range of V over the rollout".into(),
            series: vec![
                Series::line(
                    "learned energy of the latent rollout",
                    rel(&learned, learned_scale),
                ),
                Series::reference("true energy (MuJoCo)", rel(&te, true_scale)),
            ],
            log_y: false,
        },
    )?;
    Ok(true)
}

/// A controlled episode: each true coordinate against time with its goal.
pub fn control_chart(path: &Path, spec: &SystemSpec, ep: &Episode, goal: &[f64]) -> Result<()> {
    let mut series = Vec::new();
    for (j, c) in spec.coordinates.iter().enumerate() {
        series.push(Series::line(
            format!("{} (true)", c.name),
            ep.states
                .iter()
                .enumerate()
                .map(|(t, s)| (t as f64 * crate::system::DT, s[j]))
                .collect(),
        ));
        let end = ep.states.len() as f64 * crate::system::DT;
        series.push(Series::reference(
            format!("{} goal", c.name),
            vec![(0.0, goal[j]), (end, goal[j])],
        ));
    }
    save_chart(
        path,
        &Chart {
            title: format!(
                "{}: energy-based control from images ({})",
                spec.name,
                if ep.success { "success" } else { "failure" }
            ),
            x_label: "time (s)".into(),
            y_label: "coordinate (rad, or m)".into(),
            series,
            log_y: false,
        },
    )
}
