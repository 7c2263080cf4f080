//! Evaluation of a trained run: the paper's per-pixel MSE on train and test
//! windows (RK4 rollouts), and how interpretable the learned coordinates are
//! (errors after an offset/sign fit per angle and an offset/scale fit per
//! position, learned V against the true V), and how far it predicts (VPT).
pub mod fits;
pub mod horizon;
pub mod mse;
pub mod physics;
pub mod report;

pub use fits::*;
pub use horizon::*;
pub use mse::*;
pub use physics::*;
pub use report::*;

use crate::error::{Error, Result};
use crate::model::integrate::Integrator;
use crate::run::{eval_device, load_model_at, load_split_or_generate, RunDir};
use crate::sim::truth::TrueModel;
use std::path::{Path, PathBuf};

/// What an evaluation may change from the run's config; None keeps it.
#[derive(Debug, Clone, Default)]
pub struct EvalOptions {
    /// The data folder (default: the config's `data`).
    pub data: Option<PathBuf>,
    /// The rollouts' integrator (default: `eval.integrator`).
    pub integrator: Option<Integrator>,
    /// Which checkpoint of RUN/checkpoints (default: `best`, else `latest`).
    pub checkpoint: Option<String>,
    /// Steps of the long rollouts (default: `eval.horizon.steps`; 0: none).
    pub horizon_steps: Option<usize>,
    /// Frames of the MSE windows (default: `train.t_pred` + 1; the paper's
    /// 5 makes a run trained on longer windows comparable).
    pub window: Option<usize>,
    /// Also roll out from the true coordinates of the first two frames
    /// (`horizon_true_start`): how far the learned dynamics predict
    /// without the encoder's error in the start.
    pub true_start: bool,
}

/// Evaluates a run (on the data folder of its config, or `data`).
pub fn evaluate(run: &RunDir, data: Option<&Path>) -> Result<EvalReport> {
    let opts = EvalOptions {
        data: data.map(Path::to_path_buf),
        ..EvalOptions::default()
    };
    evaluate_with(run, &opts, &eval_device())
}

/// [`evaluate`] on `device`, with what `opts` changes.
pub fn evaluate_with(
    run: &RunDir,
    opts: &EvalOptions,
    device: &burn::tensor::Device,
) -> Result<EvalReport> {
    let device = device.clone();
    let (mut cfg, model, ckpt) = load_model_at(run, opts.checkpoint.as_deref(), &device)?;
    if let Some(d) = &opts.data {
        cfg.data = d.clone();
    }
    if let Some(m) = opts.integrator {
        cfg.eval.integrator = m;
    }
    if let Some(s) = opts.horizon_steps {
        cfg.eval.horizon.steps = s;
    }
    let len = match opts.window {
        Some(w) if w < 2 => {
            return Err(Error::invalid(
                "--window",
                format!("needs at least 2 frames (one rolled out), got {w}"),
            ))
        }
        Some(w) => w,
        None => cfg.train.t_pred + 1,
    };
    // Refused before any data is read or any rollout run.
    if opts.true_start && (model.cartesian() || model.abstract_latent()) {
        return Err(Error::invalid(
            "--true-start",
            "needs a latent of the system's own coordinates (not PAIG's or HGN's)",
        ));
    }
    if opts.true_start && cfg.eval.horizon.steps == 0 {
        return Err(Error::invalid(
            "--true-start",
            "needs the long rollouts (eval.horizon.steps or --horizon-steps above 0)",
        ));
    }
    let train = load_split_or_generate(&cfg, "train")?;
    let test = load_split_or_generate(&cfg, "test")?;
    let method = cfg.eval.integrator;
    let on_train = mse_breakdown(&model, &train, len, method, &device);
    let on_test = mse_breakdown(&model, &test, len, method, &device);
    let spec = train.spec();
    // eval.horizon.steps = 0 turns the long rollouts off.
    let long = (cfg.eval.horizon.steps > 0).then(|| {
        // The mean training frame against every training frame (windows of one).
        let epsilon = reference_mse(&train, &train, 1).mean_frame.0;
        (cfg.eval.horizon, epsilon)
    });
    let horizon = match long {
        Some(h) => Some(horizon(&model, (method, Start::Frames), &test, h, &device)?),
        None => None,
    };
    let truth = TrueModel::new(spec.kind)?;
    // Cartesian object positions (PAIG) are no fit of the system's
    // coordinates one by one: they are fitted to where each object is
    // drawn, and get no V comparison.
    let (coordinates, potential) = if model.cartesian() {
        (fit_cartesian(&model, &train, &test, &device), None)
    } else if model.abstract_latent() {
        // HGN's (q, p) is no coordinate of the system: nothing to fit.
        (Vec::new(), None)
    } else {
        let fit = learned_and_true(&model, &train, &device);
        let held = learned_and_true(&model, &test, &device);
        let coordinates = fit_coordinates(spec, &fit, &held);
        let potential = potential_fit(&model, &truth, &coordinates, &test, &device);
        (coordinates, potential)
    };
    let horizon_true_start = match long {
        Some(h) if opts.true_start => {
            let map = |s0: &[f64], s1: &[f64]| true_start_state(spec, &coordinates, s0, s1);
            let start = Start::TrueCoordinates(&map);
            Some(self::horizon::horizon(
                &model,
                (method, start),
                &test,
                h,
                &device,
            )?)
        }
        _ => None,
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
                &truth,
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
        system: cfg.system.to_string(),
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
        horizon,
        horizon_true_start,
    })
}

#[cfg(test)]
mod tests {
    use super::fits::drawn_centroids;
    use super::*;
    use crate::data::DataSet;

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
