//! `lagvae bench train-step`: the full training step (forward, backward,
//! Adam) of the configured model on batches of the real shape, timed.
use crate::config::Config;
use crate::error::{Error, Result};
use crate::system::SystemKind;
use crate::train::{new_model, step_rng, training_device};
use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::{Tensor, TensorData};
use rand::{Rng, SeedableRng};
use std::path::Path;
use std::time::Instant;

/// Timings of `steps` training steps after `warmup` untimed ones.
#[derive(Debug, Clone, serde::Serialize)]
pub struct StepTiming {
    /// System.
    pub system: String,
    /// Variant (the config's file stem).
    pub variant: String,
    /// Windows per batch.
    pub batch: usize,
    /// Compute threads.
    pub threads: usize,
    /// Timed steps.
    pub steps: usize,
    /// Median milliseconds per step.
    pub median_ms: f64,
    /// Fastest step.
    pub min_ms: f64,
    /// Slowest step.
    pub max_ms: f64,
}

/// Times the training step of `configs/<system>/<variant>.yaml`.
pub fn train_step(
    system: SystemKind,
    variant: &str,
    batch: usize,
    steps: usize,
    warmup: usize,
    threads: usize,
) -> Result<StepTiming> {
    let path = Path::new("configs")
        .join(system.name())
        .join(format!("{variant}.yaml"));
    let mut cfg = Config::load(&path, &[])?;
    cfg.train.batch = batch;
    if steps == 0 || batch == 0 {
        return Err(Error::invalid(
            "--steps",
            "steps and batch must be at least 1",
        ));
    }
    let spec = system.spec();
    let device = training_device();
    device.seed(0);
    let mut model = new_model(&cfg, &device)?;
    let mut optim = AdamConfig::new()
        .with_epsilon(cfg.train.adam_epsilon as f32)
        .init();
    let len = cfg.train.t_pred + 1;
    let px = spec.image.len();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    // Frames of the real shape: sparse bright pixels like the rendered rods.
    let x: Vec<f32> = (0..len * batch * px)
        .map(|_| if rng.random::<f32>() < 0.05 { 1.0 } else { 0.0 })
        .collect();
    let x = Tensor::<3>::from_data(TensorData::new(x, [len, batch, px]), &device);
    let u = Tensor::<2>::from_data(
        TensorData::new(
            vec![1.0f32; batch * spec.control_dim()],
            [batch, spec.control_dim()],
        ),
        &device,
    );
    let mut times = Vec::with_capacity(steps);
    for i in 0..warmup + steps {
        let t0 = Instant::now();
        let mut r = step_rng(0, i as u64);
        let out = model.forward(x.clone(), u.clone(), cfg.train.integrator, &mut r);
        let loss = out.recon + out.kl + out.norm_penalty.mul_scalar(cfg.train.lambda);
        let grads = GradientsParams::from_grads(loss.backward(), &model);
        model = optim.step(cfg.train.lr, model, grads);
        device
            .sync()
            .map_err(|e| Error::invalid("bench", format!("{e:?}")))?;
        if i >= warmup {
            times.push(t0.elapsed().as_secs_f64() * 1e3);
        }
    }
    times.sort_by(f64::total_cmp);
    Ok(StepTiming {
        system: system.name().to_string(),
        variant: variant.to_string(),
        batch,
        threads,
        steps,
        median_ms: times[times.len() / 2],
        min_ms: times[0],
        max_ms: times[times.len() - 1],
    })
}
