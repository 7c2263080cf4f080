//! `lagvae bench train-step`: the full training step (forward, backward,
//! Adam) of the configured model on batches of the real shape, timed, with
//! its counted FLOPs ([`crate::model::flops`]) against the machine's f32
//! matmul peak measured in the same run on the same threads.
use crate::error::{Error, Result};
use crate::model::flops::{Counting, Flops};
use crate::model::kernels::gemm::{matmul, View};
use crate::run::config::Config;
use crate::run::new_model;
use crate::system::SystemKind;
use crate::train::step_rng;
use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::{Device, Tensor, TensorData};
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
    /// The device: `cpu (burn flex)` or the GPU adapter.
    pub device: String,
    /// Median milliseconds per step.
    pub median_ms: f64,
    /// Fastest step.
    pub min_ms: f64,
    /// Slowest step.
    pub max_ms: f64,
    /// The `--set` overrides the config was loaded with.
    pub sets: Vec<String>,
    /// FLOPs of one step's products, forward + backward.
    pub flops: u64,
    /// Of which forward.
    pub forward_flops: u64,
    /// `flops` over the median step time, in GFLOP/s.
    pub gflops: f64,
    /// The f32 matmul peak of these threads, GFLOP/s, measured in this run.
    pub peak_gflops: f64,
    /// `gflops / peak_gflops`.
    pub fraction_of_peak: f64,
}

/// Side of the square product that measures the peak.
const PEAK_SIZE: usize = 1024;

/// The f32 matmul rate (GFLOP/s) of a square `PEAK_SIZE` product through
/// `gemm` on rayon's current threads: the best of `reps` after one warm-up.
fn matmul_peak_gflops(reps: usize) -> f64 {
    let n = PEAK_SIZE;
    let a: Vec<f32> = (0..n * n).map(|i| (i % 7) as f32 * 0.25 - 0.5).collect();
    let b: Vec<f32> = (0..n * n).map(|i| (i % 5) as f32 * 0.25 - 0.5).collect();
    let mut c = vec![0f32; n * n];
    let mut best = f64::INFINITY;
    for i in 0..reps + 1 {
        let t0 = Instant::now();
        matmul(
            &mut c,
            View::rows(&a, n, n),
            View::rows(&b, n, n),
            false,
            true,
        );
        let dt = t0.elapsed().as_secs_f64();
        if i > 0 {
            best = best.min(dt);
        }
    }
    std::hint::black_box(&c);
    2.0 * (n * n * n) as f64 / best / 1e9
}

/// `work`'s result and the matmul peak of these threads: the better of one
/// measured before and one after it, since on these shared machines one
/// burst of 20 products read 105-187 GFLOP/s within a session.
pub fn with_peak<R>(work: impl FnOnce() -> Result<R>) -> Result<(R, f64)> {
    let before = matmul_peak_gflops(20);
    let r = work()?;
    Ok((r, before.max(matmul_peak_gflops(20))))
}

/// Times the training step of `variant` on `system` (its configs under
/// `configs/`, see [`Config::variant_layers`], with the `sets` overrides), counts its FLOPs and measures the matmul peak.
pub fn train_step(
    system: SystemKind,
    variant: &str,
    sets: &[String],
    batch: usize,
    steps: usize,
    warmup: usize,
    threads: usize,
) -> Result<StepTiming> {
    let layers = Config::variant_layers(Path::new("configs"), system.name(), variant)?;
    let mut cfg = Config::load_layers(&layers, sets)?;
    cfg.train.batch = batch;
    if steps == 0 || batch == 0 {
        return Err(Error::invalid(
            "--steps",
            "steps and batch must be at least 1",
        ));
    }
    let spec = system.spec();
    let device = cfg.train.device.training()?;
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
    let weights = cfg.train.frame_weights();
    let mut times = Vec::with_capacity(steps);
    let mut flops = Flops::default();
    let ((), peak_gflops) = with_peak(|| {
        for i in 0..warmup + steps {
            let t0 = Instant::now();
            let mut r = step_rng(0, i as u64);
            // Every step does the same work; the first one is counted (outside
            // the timing of the warm-up, if there is one).
            let counting = (i == 0).then(Counting::start);
            let out = model.forward_weighted(
                x.clone(),
                u.clone(),
                cfg.train.integrator,
                &mut r,
                weights.as_deref(),
            );
            if let Some(c) = counting {
                flops = c.finish();
            }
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
        Ok(())
    })?;
    times.sort_by(f64::total_cmp);
    let median_ms = times[times.len() / 2];
    let gflops = flops.total() as f64 / (median_ms * 1e-3) / 1e9;
    Ok(StepTiming {
        sets: sets.to_vec(),
        flops: flops.total(),
        forward_flops: flops.forward,
        gflops,
        peak_gflops,
        fraction_of_peak: gflops / peak_gflops,
        system: system.name().to_string(),
        variant: variant.to_string(),
        device: cfg.train.device.describe()?,
        batch,
        threads,
        steps,
        median_ms,
        min_ms: times[0],
        max_ms: times[times.len() - 1],
    })
}

/// Which passes of a convolution [`conv`] times.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Pass {
    Forward,
    InputGrad,
    WeightGrad,
}

/// One convolution of the PAIG U-Net timed both ways.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ConvTiming {
    /// Layer name in the U-Net.
    pub layer: String,
    /// [n, c_in, c_out, h, w, k].
    pub shape: [usize; 6],
    /// Multiply-adds of one pass (each of the three passes does as many).
    pub macs: u64,
    /// Median ms of ours: forward, input gradient, weight gradient.
    pub ours_ms: [f64; 3],
    /// The same for burn-flex's conv2d under burn's autodiff.
    pub burn_ms: [f64; 3],
    /// GFLOP/s of ours, per pass.
    pub ours_gflops: [f64; 3],
    /// GFLOP/s of burn's, per pass.
    pub burn_gflops: [f64; 3],
}

/// The U-Net's convolutions on `frames` images of `system`'s frame size,
/// read off a PAIG encoder built from its config: (layer, dims).
pub fn unet_convs(
    system: SystemKind,
    frames: usize,
) -> Result<Vec<(String, crate::model::kernels::conv::ConvDims)>> {
    use crate::model::kernels::conv::ConvDims;
    use crate::model::paig::MaskEncoder;
    let layers = Config::variant_layers(Path::new("configs"), system.name(), "paig")?;
    let m = Config::load_layers(&layers, &[])?.model;
    let spec = system.spec();
    let (c, h, w) = (spec.image.channels, spec.image.height, spec.image.width);
    let enc = MaskEncoder::new(
        [c, h, w],
        spec.objects.len(),
        m.unet,
        m.encoder_hidden,
        (m.conv, m.paig_head),
        &mut crate::model::init::InitRng::seeded(0),
        &Device::flex(),
    );
    Ok(enc
        .conv_layers()
        .into_iter()
        .map(|(name, [c_out, c_in, k, _], scale)| {
            let d = ConvDims {
                n: frames,
                c_in,
                c_out,
                h: h / scale,
                w: w / scale,
                k,
            };
            (name.to_string(), d)
        })
        .collect())
}

/// Median milliseconds of one pass of one implementation over `reps` runs
/// (after one untimed run).
fn time_pass(
    d: &crate::model::kernels::conv::ConvDims,
    pass: Pass,
    fused: bool,
    reps: usize,
) -> f64 {
    use crate::model::kernels::conv::conv_same;
    use burn::tensor::module::conv2d;
    use burn::tensor::ops::ConvOptions;
    let device = Device::flex().autodiff();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
    let mut random = |len: usize, shape: [usize; 4]| {
        let v: Vec<f32> = (0..len).map(|_| rng.random_range(-1.0..1.0)).collect();
        Tensor::<4>::from_data(TensorData::new(v, shape), &device)
    };
    let x = random(d.n * d.c_in * d.h * d.w, [d.n, d.c_in, d.h, d.w]);
    let w = random(d.c_out * d.c_in * d.k * d.k, [d.c_out, d.c_in, d.k, d.k]);
    let b = Tensor::<1>::zeros([d.c_out], &device);
    let (x, w, b) = match pass {
        Pass::Forward => (x, w, b),
        Pass::InputGrad => (x.require_grad(), w, b),
        Pass::WeightGrad => (x, w.require_grad(), b.require_grad()),
    };
    let p = d.k / 2;
    let mut times = Vec::with_capacity(reps);
    for i in 0..reps + 1 {
        let t0 = Instant::now();
        let y = if fused {
            conv_same(x.clone(), w.clone(), b.clone(), false)
        } else {
            conv2d(
                x.clone(),
                w.clone(),
                Some(b.clone()),
                ConvOptions::new([1, 1], [p, p], [1, 1], 1),
            )
        };
        let loss = y.sum();
        let mut dt = t0.elapsed().as_secs_f64();
        if pass != Pass::Forward {
            let t1 = Instant::now();
            std::hint::black_box(loss.backward());
            dt = t1.elapsed().as_secs_f64();
        } else {
            std::hint::black_box(loss.into_scalar::<f32>());
        }
        if i > 0 {
            times.push(dt * 1e3);
        }
    }
    times.sort_by(f64::total_cmp);
    times[times.len() / 2]
}

/// Times every convolution of `system`'s PAIG U-Net on the two frames of
/// `batch` windows: forward, input and weight gradient, ours and burn's.
pub fn conv(system: SystemKind, batch: usize, reps: usize) -> Result<Vec<ConvTiming>> {
    if batch == 0 || reps == 0 {
        return Err(Error::invalid(
            "--batch",
            "batch and reps must be at least 1",
        ));
    }
    let passes = [Pass::Forward, Pass::InputGrad, Pass::WeightGrad];
    let mut rows = Vec::new();
    for (layer, d) in unet_convs(system, 2 * batch)? {
        let ours_ms = passes.map(|p| time_pass(&d, p, true, reps));
        let burn_ms = passes.map(|p| time_pass(&d, p, false, reps));
        let macs = d.macs();
        let rate = |ms: f64| 2.0 * macs as f64 / (ms * 1e-3) / 1e9;
        rows.push(ConvTiming {
            layer,
            shape: [d.n, d.c_in, d.c_out, d.h, d.w, d.k],
            macs,
            ours_ms,
            burn_ms,
            ours_gflops: ours_ms.map(rate),
            burn_gflops: burn_ms.map(rate),
        });
    }
    Ok(rows)
}
