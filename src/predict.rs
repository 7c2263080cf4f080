//! Long-horizon prediction: from the first two frames of a test trajectory,
//! an RK4 rollout of the learned dynamics, decoded frame by frame, against
//! the simulator's own continuation of the same true state.
use crate::data::{true_frames, DataSet};
use crate::error::{Error, Result};
use crate::model::integrate::Integrator;
use crate::model::CaVae;
use crate::run::load_model_at;
use crate::run::{load_split_or_generate, RunDir};
use crate::sim::{FrameRenderer, Simulator};
use crate::viz::frames::{save_gif, save_grid_png, to_u8};
use burn::tensor::{Device, Tensor, TensorData};
use std::path::PathBuf;

/// Where `lagvae predict` wrote its files, and how far the prediction drifted.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Prediction {
    /// PNG strip: true row over predicted row, every `every`-th frame.
    pub strip: PathBuf,
    /// GIF: truth | prediction.
    pub gif: PathBuf,
    /// Per-pixel MSE of each predicted frame (0..=steps).
    pub mse_per_step: Vec<f64>,
    /// The true frames (C x H x W bytes each), for viewers.
    #[serde(skip)]
    pub truth: Vec<Vec<u8>>,
    /// The predicted frames.
    #[serde(skip)]
    pub predicted: Vec<Vec<u8>>,
}

/// Predicts `steps` frames of test trajectory `traj` under control index
/// `control` from the run's checkpoint `checkpoint` (None: its best, else its
/// latest), writing RUN/predict/*.png and *.gif (RUN/predict-NAME/ for a
/// named checkpoint, so that two checkpoints' strips sit side by side).
pub fn predict(
    run: &RunDir,
    checkpoint: Option<&str>,
    steps: usize,
    traj: usize,
    control: usize,
    every: usize,
    device: &burn::tensor::Device,
) -> Result<Prediction> {
    let device = device.clone();
    let (cfg, model, _) = load_model_at(run, checkpoint, &device)?;
    let test = load_split_or_generate(&cfg, "test")?;
    if traj >= test.n_traj {
        return Err(Error::invalid(
            "--trajectory",
            format!(
                "{traj} is out of range (the test split has {})",
                test.n_traj
            ),
        ));
    }
    if control >= test.n_controls {
        return Err(Error::invalid(
            "--control-index",
            format!("{control} is out of range ({} controls)", test.n_controls),
        ));
    }
    if steps == 0 || every == 0 {
        return Err(Error::invalid(
            "--steps",
            "steps and --every must be at least 1",
        ));
    }
    let spec = test.spec();
    let mut sim = Simulator::new(spec)?;
    let mut renderer = FrameRenderer::new(&sim)?;
    let r = rollout_against_truth(
        &model,
        cfg.eval.integrator,
        &test,
        (traj, control),
        steps,
        (&mut sim, &mut renderer),
        &device,
    )?;
    let (truth, pred, mse_per_step) = (r.truth, r.predicted, r.mse_per_step);
    let dir = run.output("predict", checkpoint);
    std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
    let name = format!("traj{traj}-u{control}-{steps}steps");
    let pick = |v: &[Vec<u8>]| v.iter().step_by(every).cloned().collect::<Vec<_>>();
    let strip = dir.join(format!("{name}.png"));
    save_grid_png(&strip, &[pick(&truth), pick(&pred)], spec.image, 2)?;
    let gif = dir.join(format!("{name}.gif"));
    save_gif(&gif, &[truth.clone(), pred.clone()], spec.image, 4, 50)?;
    Ok(Prediction {
        strip,
        gif,
        mse_per_step,
        truth,
        predicted: pred,
    })
}

/// A prediction next to the simulator's truth.
pub struct Rollout {
    /// True states, steps + 1.
    pub states: Vec<Vec<f64>>,
    /// True frames.
    pub truth: Vec<Vec<u8>>,
    /// Predicted frames.
    pub predicted: Vec<Vec<u8>>,
    /// Latent states of the prediction [steps + 1, dim + n].
    pub latent: Tensor<2>,
    /// Per-pixel MSE of each predicted frame.
    pub mse_per_step: Vec<f64>,
}

/// Predicts `steps` frames of trajectory `which = (traj, control)` of `ds`
/// from its first two frames, against the simulator continuing the stored
/// initial state (the data keeps only 20 frames).
pub fn rollout_against_truth(
    model: &CaVae,
    method: Integrator,
    ds: &DataSet,
    which: (usize, usize),
    steps: usize,
    (sim, renderer): (&mut Simulator, &mut FrameRenderer),
    device: &Device,
) -> Result<Rollout> {
    let control = which.1;
    let spec = ds.spec();
    let (states, truth) = true_frames(ds, which, steps, (sim, renderer))?;
    // The model sees only the first two frames.
    let px = spec.image.len();
    let frame = |f: &[u8]| {
        let v: Vec<f32> = f.iter().map(|&x| x as f32 / 255.0).collect();
        Tensor::<2>::from_data(TensorData::new(v, [1, px]), device)
    };
    let uu: Vec<f32> = ds.control(control).to_vec();
    let ut = Tensor::<2>::from_data(TensorData::new(uu, [1, spec.control_dim()]), device);
    let (z0, _) = model.initial_state::<rand_chacha::ChaCha8Rng>(
        frame(&truth[0]),
        frame(&truth[1]),
        &ut,
        None,
    );
    let latent = Tensor::cat(model.rollout(z0, ut, steps, method), 0);
    let pred: Vec<f32> = model
        .decode(latent.clone())
        .try_into_vec_as::<f32>()
        .expect("float tensor");
    let predicted: Vec<Vec<u8>> = pred.chunks(px).map(to_u8).collect();
    let mse_per_step = truth
        .iter()
        .zip(&predicted)
        .map(|(t, p)| {
            let sq: f64 = t
                .iter()
                .zip(p)
                .map(|(&a, &b)| ((a as f64 - b as f64) / 255.0).powi(2))
                .sum();
            sq / (spec.image.height * spec.image.width) as f64
        })
        .collect();
    Ok(Rollout {
        states,
        truth,
        predicted,
        latent,
        mse_per_step,
    })
}
