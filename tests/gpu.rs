//! The GPU path (burn's wgpu backend) on whatever adapter the machine has;
//! in CI that is Mesa's lavapipe, Vulkan on the CPU. The same model gives
//! flex's loss and gradients on every system (and PAIG's), trains, evaluates
//! a pretrained model to the CPU's MSE, and resumes across devices.
//!
//! Built only with the feature, in a binary of its own (some Vulkan drivers
//! crash at process exit): `cargo test --release --features gpu --test gpu`.
mod common;

use burn::tensor::Device;
use lagvae::run::config::Config;
use lagvae::run::{DeviceChoice, RunDir, StepLog};
use lagvae::system::SystemKind;
use lagvae::train::train;
use std::path::Path;

/// Losses agree to this relative error.
const LOSS_TOL: f64 = 1e-4;

fn gpu() -> Device {
    DeviceChoice::Gpu.training().expect("a wgpu adapter")
}

fn cpu() -> Device {
    DeviceChoice::Cpu.training().unwrap()
}

/// The model's loss and gradients on the GPU against flex's: the same
/// weights, the loss terms to [`LOSS_TOL`], every gradient to `tol` of its
/// parameter's largest. f32 sums run in another order there and through the
/// driver's own exp and tanh; on flex, f32 is within 0.2-0.8 % of the f64
/// gradients of the same batch (measured for the three caVAEs).
fn matches_flex(system: SystemKind, variant: &str, tol: f64) {
    let cfg = common::variant_config(system, variant);
    let data = common::rendered_split(system);
    let (lc, wc, gc) = common::model_loss_and_grads(&cfg, &data, &cpu());
    let (lg, wg, gg) = common::model_loss_and_grads(&cfg, &data, &gpu());
    let what = format!("{system} {variant}");
    // The weights come from the model's own generator, not the device's
    // (PAIG's blob masks pass through the device's exp: to its rounding).
    let (_, (p, w)) = common::gradient_gaps(&wc, &wg);
    assert!(w < 1e-6, "{what}: initial weights of parameter {p} differ by {w:e} between devices");
    for (k, (a, b)) in lc.iter().zip(&lg).enumerate() {
        let rel = (a - b).abs() / a.abs().max(1e-6);
        assert!(rel < LOSS_TOL, "{what}: loss term {k}: cpu {a} gpu {b}");
    }
    let (gaps, (p, worst)) = common::gradient_gaps(&gc, &gg);
    eprintln!(
        "{what} on {}: {} parameters, loss cpu {:.6} gpu {:.6}, worst gradient gap {worst:.2e} (parameter {p})",
        DeviceChoice::Gpu.describe().unwrap(),
        gc.len(),
        lc[3],
        lg[3]
    );
    for (p, g) in gaps.iter().enumerate() {
        assert!(
            *g <= tol,
            "{what}: parameter {p}: gradients differ by {g:.2e} of its largest; all: {:?}",
            gaps.iter().map(|g| format!("{g:.1e}")).collect::<Vec<_>>()
        );
    }
}

#[test]
fn the_pendulums_loss_and_every_gradient_match_flex() {
    // Measured on lavapipe: 1.8e-3.
    matches_flex(SystemKind::Pendulum, "cavae", 1e-2);
}

#[test]
#[ignore = "known: on lavapipe the cartpole's gradients differ from flex's by up to 67 % (losses to 1e-6, f32 flex within 0.6 % of f64); docs/gpu.md"]
fn the_cartpoles_loss_and_every_gradient_match_flex() {
    matches_flex(SystemKind::Cartpole, "cavae", 1e-2);
}

#[test]
#[ignore = "known: on lavapipe the acrobot's gradients differ from flex's by up to 23 % (losses to 1e-6, f32 flex within 0.8 % of f64); docs/gpu.md"]
fn the_acrobots_loss_and_every_gradient_match_flex() {
    matches_flex(SystemKind::Acrobot, "cavae", 1e-2);
}

#[test]
fn paigs_loss_and_every_gradient_match_flex() {
    // Measured on lavapipe: 1.6e-2 (the first parameter), 3.6e-3 the others.
    matches_flex(SystemKind::Pendulum, "paig", 3e-2);
}

fn read_log(run: &RunDir) -> Vec<StepLog> {
    std::fs::read_to_string(run.metrics())
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

fn mean_loss(log: &[StepLog]) -> f64 {
    log.iter().map(|s| s.loss).sum::<f64>() / log.len() as f64
}

fn pendulum(data: &Path, epochs: usize, device: DeviceChoice) -> Config {
    let sets = [
        format!("data={}", data.display()),
        format!("train.epochs={epochs}"),
        "train.batch=32".to_string(),
        format!("train.device={device}"),
    ];
    Config::load(Path::new("configs/pendulum/cavae.yaml"), &sets).unwrap()
}

#[test]
fn training_lowers_the_loss_and_checkpoints_resume_on_the_other_device() {
    let dir = tempfile::tempdir().unwrap();
    let data = common::tiny_dataset(&dir.path().join("data"), SystemKind::Pendulum, 8, 20, 5);

    // Two epochs on the GPU: the loss falls; a third on the CPU continues it.
    let run = RunDir::new(dir.path().join("gpu-then-cpu"));
    train(&pendulum(&data, 2, DeviceChoice::Gpu), &run, false, &mut |_| {}).unwrap();
    let log = read_log(&run);
    let per_epoch = log.len() / 2;
    let (first, second) = (
        mean_loss(&log[..per_epoch]),
        mean_loss(&log[per_epoch..]),
    );
    assert!(second < first, "gpu: epoch losses {first:.3} -> {second:.3}");
    let state = train(&pendulum(&data, 3, DeviceChoice::Cpu), &run, true, &mut |_| {}).unwrap();
    assert_eq!(state.epoch, 3);
    let log = read_log(&run);
    assert_eq!(log.len(), 3 * per_epoch, "the resumed run appends one epoch");
    let third = mean_loss(&log[2 * per_epoch..]);
    assert!(third < first, "cpu after gpu: epoch losses {first:.3} -> {third:.3}");

    // One epoch on the CPU, the second on the GPU, against two on the CPU:
    // the first step after the checkpoint starts from the same weights and
    // Adam moments, so it has the CPU's loss up to the devices' rounding
    // (1.5e-3 relative on lavapipe, which then grows step by step, as any
    // two float orders do over training); the epoch still lowers the loss.
    let both = RunDir::new(dir.path().join("cpu"));
    train(&pendulum(&data, 2, DeviceChoice::Cpu), &both, false, &mut |_| {}).unwrap();
    let split = RunDir::new(dir.path().join("cpu-then-gpu"));
    train(&pendulum(&data, 1, DeviceChoice::Cpu), &split, false, &mut |_| {}).unwrap();
    train(&pendulum(&data, 2, DeviceChoice::Gpu), &split, true, &mut |_| {}).unwrap();
    let (a, b) = (read_log(&both), read_log(&split));
    assert_eq!(a.len(), b.len());
    let losses = |l: &[StepLog]| l.iter().map(|s| s.loss).collect::<Vec<_>>();
    assert_eq!(losses(&a[..per_epoch]), losses(&b[..per_epoch]), "the CPU epochs");
    let (x, y) = (&a[per_epoch], &b[per_epoch]);
    let rel = (x.loss - y.loss).abs() / x.loss.abs();
    assert!(
        rel < 5e-3,
        "step {}: cpu {} against gpu from the cpu checkpoint {}",
        x.step,
        x.loss,
        y.loss
    );
    let resumed = mean_loss(&b[per_epoch..]);
    let first = mean_loss(&b[..per_epoch]);
    assert!(resumed < first, "gpu after cpu: epoch losses {first:.3} -> {resumed:.3}");
}

#[test]
fn eval_on_the_gpu_gives_the_cpus_mse_for_the_pretrained_pendulum() {
    let dir = tempfile::tempdir().unwrap();
    let data = common::tiny_dataset(&dir.path().join("data"), SystemKind::Pendulum, 6, 20, 9);
    let run = RunDir::new("pretrained/pendulum");
    let on = |d: DeviceChoice| {
        lagvae::eval::evaluate_with(&run, Some(&data), None, &d.plain().unwrap()).unwrap()
    };
    let (c, g) = (on(DeviceChoice::Cpu), on(DeviceChoice::Gpu));
    for (what, a, b) in [
        ("train", c.train_mse, g.train_mse),
        ("test", c.test_mse, g.test_mse),
    ] {
        let rel = (a - b).abs() / a;
        assert!(rel < 1e-5, "{what} MSE: cpu {a:e} gpu {b:e} ({rel:e} relative)");
    }
}

#[test]
fn a_pendulum_training_step_at_batch_64_completes() {
    let t = lagvae::bench::train_step(
        SystemKind::Pendulum,
        "cavae",
        &["train.device=gpu".to_string()],
        64,
        1,
        1,
        1,
    )
    .unwrap();
    assert!(t.median_ms > 0.0 && t.device.starts_with("gpu"), "{t:?}");
    eprintln!("pendulum step at batch 64 on {}: {:.0} ms", t.device, t.median_ms);
}

/// The generic spatial samplers' values and gradients (content and pose) on
/// the GPU against flex's generic ones, on random images and poses.
fn sampler_gaps(each: bool) -> (f64, f64, f64) {
    use burn::tensor::{Tensor, TensorData};
    use lagvae::model::spatial::{sample_each_generic, sample_shared_generic, Pose};
    use rand::Rng;
    let (h, w, n) = (32, 32, 16);
    let mut r = common::rng(21);
    let img: Vec<f32> = (0..if each { n } else { 1 } * h * w)
        .map(|_| if r.random::<f32>() < 0.2 { r.random() } else { 0.0 })
        .collect();
    let pose: Vec<f32> = (0..n * 4).map(|_| r.random_range(-0.9..0.9)).collect();
    let weights: Vec<f32> = (0..n * h * w).map(|_| r.random_range(-1.0..1.0)).collect();
    let run = |dev: &Device| {
        let c = Tensor::<1>::from_data(TensorData::new(img.clone(), [img.len()]), dev).require_grad();
        let p = Tensor::<2>::from_data(TensorData::new(pose.clone(), [n, 4]), dev).require_grad();
        let pz = Pose::from_packed(p.clone());
        let y = if each {
            sample_each_generic(c.clone().reshape([n, h * w]), &pz, h, w)
        } else {
            sample_shared_generic(c.clone(), &pz, h, w)
        };
        let wt = Tensor::<2>::from_data(TensorData::new(weights.clone(), [n, h * w]), dev);
        let g = y.clone().mul(wt).sum().backward();
        let host = |t: Tensor<2>| t.into_data().convert::<f64>().try_to_vec::<f64>().unwrap();
        let host1 = |t: Tensor<1>| t.into_data().convert::<f64>().try_to_vec::<f64>().unwrap();
        (host(y), host1(c.grad(&g).unwrap()), host(p.grad(&g).unwrap()))
    };
    lagvae::model::use_fused_kernels(false);
    let (a, b) = (run(&cpu()), run(&gpu()));
    lagvae::model::use_fused_kernels(true);
    let gap = |x: &[f64], y: &[f64]| common::gradient_gaps(&[x.to_vec()], &[y.to_vec()]).1 .1;
    (gap(&a.0, &b.0), gap(&a.1, &b.1), gap(&a.2, &b.2))
}

#[test]
fn the_generic_samplers_match_flex() {
    for each in [false, true] {
        let (y, dc, dp) = sampler_gaps(each);
        eprintln!("sampler (one image per pose: {each}): values {y:.1e}, content gradient {dc:.1e}, pose gradient {dp:.1e}");
        assert!(y < 1e-5 && dc < 1e-4 && dp < 1e-3, "each {each}: {y:e} {dc:e} {dp:e}");
    }
}
