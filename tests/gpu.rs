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
    matches_flex_but(system, variant, tol, 0..0, tol)
}

/// [`matches_flex`] with the parameters of `looser` held to `loose` instead.
fn matches_flex_but(
    system: SystemKind,
    variant: &str,
    tol: f64,
    looser: std::ops::Range<usize>,
    loose: f64,
) {
    let cfg = common::variant_config(system, variant);
    let data = common::rendered_split(system);
    let (lc, wc, gc) = common::model_loss_and_grads(&cfg, &data, &cpu());
    let (lg, wg, gg) = common::model_loss_and_grads(&cfg, &data, &gpu());
    let what = format!("{system} {variant}");
    // The weights come from the model's own generator, not the device's
    // (PAIG's blob masks pass through the device's exp: to its rounding).
    let (_, (p, w)) = common::gradient_gaps(&wc, &wg);
    assert!(
        w < 1e-6,
        "{what}: initial weights of parameter {p} differ by {w:e} between devices"
    );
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
        let tol = if looser.contains(&p) { loose } else { tol };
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
fn the_cartpoles_loss_and_every_gradient_match_flex() {
    // Measured on lavapipe: the cart's encoder (its six parameters come
    // first) up to 7.2e-2, the mass net's first layer (which reads the cart
    // position) 1.2e-2, the rest 5.1e-3. On flex, the fused and generic
    // paths differ by up to 7.5e-3 on the cart's encoder, four times the
    // other parameters: an ill-conditioned gradient, which the GPU's
    // looser exp and tanh may explain; not shown yet (docs/gpu.md).
    matches_flex_but(SystemKind::Cartpole, "cavae", 2e-2, 0..6, 1e-1);
}

#[test]
fn the_acrobots_loss_and_every_gradient_match_flex() {
    // Measured on lavapipe: 8.0e-3 on a 2-core AMD EPYC, 1.5e-2 on CI's
    // machine (both links' encoders; every other parameter under 3.3e-3).
    // These gradients are ill-conditioned in f32 on the CPU as well: flex's
    // fused and generic paths, both f32, differ on them by up to 8.8e-3.
    matches_flex(SystemKind::Acrobot, "cavae", 3e-2);
}

#[test]
fn paigs_loss_and_every_gradient_match_flex() {
    // Measured on lavapipe: 6.3e-6 (its Cartesian latent has two degrees of
    // freedom per object, so it takes the mass net's matrix path).
    matches_flex(SystemKind::Pendulum, "paig", 1e-3);
}

#[test]
fn the_two_dof_paigs_loss_and_every_gradient_match_flex() {
    // Measured on lavapipe: 7.7e-6.
    matches_flex(SystemKind::Cartpole, "paig", 1e-3);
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
    train(
        &pendulum(&data, 2, DeviceChoice::Gpu),
        &run,
        false,
        &mut |_| {},
    )
    .unwrap();
    let log = read_log(&run);
    let per_epoch = log.len() / 2;
    let (first, second) = (mean_loss(&log[..per_epoch]), mean_loss(&log[per_epoch..]));
    assert!(
        second < first,
        "gpu: epoch losses {first:.3} -> {second:.3}"
    );
    let state = train(
        &pendulum(&data, 3, DeviceChoice::Cpu),
        &run,
        true,
        &mut |_| {},
    )
    .unwrap();
    assert_eq!(state.epoch, 3);
    let log = read_log(&run);
    assert_eq!(
        log.len(),
        3 * per_epoch,
        "the resumed run appends one epoch"
    );
    let third = mean_loss(&log[2 * per_epoch..]);
    assert!(
        third < first,
        "cpu after gpu: epoch losses {first:.3} -> {third:.3}"
    );

    // One epoch on the CPU, the second on the GPU, against two on the CPU:
    // the first step after the checkpoint starts from the same weights and
    // Adam moments, so it has the CPU's loss up to the devices' rounding
    // (1.5e-3 relative on lavapipe, which then grows step by step, as any
    // two float orders do over training); the epoch still lowers the loss.
    let both = RunDir::new(dir.path().join("cpu"));
    train(
        &pendulum(&data, 2, DeviceChoice::Cpu),
        &both,
        false,
        &mut |_| {},
    )
    .unwrap();
    let split = RunDir::new(dir.path().join("cpu-then-gpu"));
    train(
        &pendulum(&data, 1, DeviceChoice::Cpu),
        &split,
        false,
        &mut |_| {},
    )
    .unwrap();
    train(
        &pendulum(&data, 2, DeviceChoice::Gpu),
        &split,
        true,
        &mut |_| {},
    )
    .unwrap();
    let (a, b) = (read_log(&both), read_log(&split));
    assert_eq!(a.len(), b.len());
    let losses = |l: &[StepLog]| l.iter().map(|s| s.loss).collect::<Vec<_>>();
    assert_eq!(
        losses(&a[..per_epoch]),
        losses(&b[..per_epoch]),
        "the CPU epochs"
    );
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
    assert!(
        resumed < first,
        "gpu after cpu: epoch losses {first:.3} -> {resumed:.3}"
    );
}

#[test]
fn eval_on_the_gpu_gives_the_cpus_mse_for_the_pretrained_pendulum() {
    let dir = tempfile::tempdir().unwrap();
    let data = common::tiny_dataset(&dir.path().join("data"), SystemKind::Pendulum, 6, 20, 9);
    let run = RunDir::new("pretrained/pendulum");
    let on = |d: DeviceChoice| {
        lagvae::eval::evaluate_with(&run, &common::eval_on(&data), &d.plain().unwrap()).unwrap()
    };
    let (c, g) = (on(DeviceChoice::Cpu), on(DeviceChoice::Gpu));
    for (what, a, b) in [
        ("train", c.train_mse, g.train_mse),
        ("test", c.test_mse, g.test_mse),
    ] {
        let rel = (a - b).abs() / a;
        assert!(
            rel < 1e-5,
            "{what} MSE: cpu {a:e} gpu {b:e} ({rel:e} relative)"
        );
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
    eprintln!(
        "pendulum step at batch 64 on {}: {:.0} ms",
        t.device, t.median_ms
    );
}

/// The generic spatial samplers' values and gradients (content and pose) on
/// the GPU against flex's generic ones, on random images and poses.
fn sampler_gaps(each: bool, (h, w, n): (usize, usize, usize)) -> (f64, f64, f64) {
    use burn::tensor::{Tensor, TensorData};
    use lagvae::model::spatial::{sample_each_generic, sample_shared_generic, Pose};
    use rand::Rng;
    let mut r = common::rng(21);
    let img: Vec<f32> = (0..if each { n } else { 1 } * h * w)
        .map(|_| {
            if r.random::<f32>() < 0.2 {
                r.random()
            } else {
                0.0
            }
        })
        .collect();
    let pose: Vec<f32> = (0..n * 4).map(|_| r.random_range(-0.9..0.9)).collect();
    let weights: Vec<f32> = (0..n * h * w).map(|_| r.random_range(-1.0..1.0)).collect();
    let run = |dev: &Device| {
        let c =
            Tensor::<1>::from_data(TensorData::new(img.clone(), [img.len()]), dev).require_grad();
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
        (
            host(y),
            host1(c.grad(&g).unwrap()),
            host(p.grad(&g).unwrap()),
        )
    };
    lagvae::model::use_fused_kernels(false);
    let (a, b) = (run(&cpu()), run(&gpu()));
    lagvae::model::use_fused_kernels(true);
    let gap = |x: &[f64], y: &[f64]| common::gradient_gaps(&[x.to_vec()], &[y.to_vec()]).1 .1;
    (gap(&a.0, &b.0), gap(&a.1, &b.1), gap(&a.2, &b.2))
}

#[test]
fn the_generic_samplers_match_flex() {
    for (each, size) in [
        (false, (32, 32, 16)),
        (true, (32, 32, 16)),
        (false, (64, 64, 16)),
        (false, (64, 64, 64)),
        (false, (64, 64, 256)),
        (true, (64, 64, 64)),
    ] {
        let (y, dc, dp) = sampler_gaps(each, size);
        eprintln!("sampler {size:?} (one image per pose: {each}): values {y:.1e}, content gradient {dc:.1e}, pose gradient {dp:.1e}");
        assert!(
            y < 1e-5 && dc < 1e-4 && dp < 1e-3,
            "each {each}: {y:e} {dc:e} {dp:e}"
        );
    }
}

/// [`op_gaps`]' result within f32 rounding: values and every input's
/// gradient to 1e-5 of flex's largest.
fn matches_to_f32(what: &str, (y, g): (f64, Vec<f64>)) {
    eprintln!("{what}: value {y:.1e}, gradients {g:.1?}");
    assert!(
        y < 1e-5 && g.iter().all(|g| *g < 1e-5),
        "{what}: value {y:e}, gradients {g:?}"
    );
}

/// L [B, n, n] (flat in `x`) broadcast over k tangents: [k B, n, n], as the
/// mass net's JVP has it.
fn broadcast_over_tangents(
    x: &burn::tensor::Tensor<1>,
    k: usize,
    b: usize,
    n: usize,
) -> burn::tensor::Tensor<3> {
    x.clone()
        .reshape([b, n, n])
        .unsqueeze::<4>()
        .expand([k as i64, b as i64, n as i64, n as i64])
        .reshape([k * b, n, n])
}

/// `f` of random inputs (flat, of the given sizes) on both devices: the gap
/// of the outputs and of each input's gradient of a random weighting of the
/// output, as fractions of flex's largest (see [`common::gradient_gaps`]).
fn op_gaps(
    sizes: &[usize],
    f: impl Fn(Vec<burn::tensor::Tensor<1>>) -> burn::tensor::Tensor<1>,
) -> (f64, Vec<f64>) {
    use burn::tensor::{Tensor, TensorData};
    use rand::Rng;
    let mut r = common::rng(5);
    let inputs: Vec<Vec<f32>> = sizes
        .iter()
        .map(|&n| (0..n).map(|_| r.random_range(-1.0..1.0)).collect())
        .collect();
    let run = |dev: &Device| {
        let xs: Vec<Tensor<1>> = inputs
            .iter()
            .map(|v| {
                Tensor::<1>::from_data(TensorData::new(v.clone(), [v.len()]), dev).require_grad()
            })
            .collect();
        let y = f(xs.clone());
        let n = y.dims()[0];
        let mut r = common::rng(6);
        let w: Vec<f32> = (0..n).map(|_| r.random_range(-1.0..1.0)).collect();
        let g = y
            .clone()
            .mul(Tensor::<1>::from_data(TensorData::new(w, [n]), dev))
            .sum()
            .backward();
        let host = |t: Tensor<1>| t.into_data().convert::<f64>().try_to_vec::<f64>().unwrap();
        let grads: Vec<Vec<f64>> = xs
            .iter()
            .map(|x| x.grad(&g).map_or(vec![0.0; x.dims()[0]], host))
            .collect();
        (host(y), grads)
    };
    let (a, b) = (run(&cpu()), run(&gpu()));
    let y = common::gradient_gaps(&[a.0], &[b.0]).1 .1;
    (y, common::gradient_gaps(&a.1, &b.1).0)
}

#[test]
fn the_ops_of_the_two_dof_lagrangian_match_flex() {
    use burn::tensor::Tensor;
    use lagvae::model::init::InitRng;
    use lagvae::model::lagrangian::{derivative, solve, Embedding};
    use lagvae::model::nets::MassNet;
    let (k, b, n) = (2usize, 8usize, 2usize);
    // f32 in another order: measured at most 6e-7 on lavapipe.
    let report = matches_to_f32;
    report(
        "batched matmul with a transposed operand",
        op_gaps(&[b * n * n, b * n * n], |x| {
            let a = x[0].clone().reshape([b, n, n]);
            let c = x[1].clone().reshape([b, n, n]);
            a.matmul(c.swap_dims(1, 2)).reshape([b * n * n])
        }),
    );
    report(
        "expand then reshape",
        op_gaps(&[b * n * n, k * b * n * n], |x| {
            let a = x[0].clone().reshape([b, n, n]);
            let c = x[1].clone().reshape([k * b, n, n]);
            a.unsqueeze::<4>()
                .expand([k as i64, b as i64, n as i64, n as i64])
                .reshape([k * b, n, n])
                .mul(c)
                .reshape([k * b * n * n])
        }),
    );
    report(
        "expand then matmul (4-d)",
        op_gaps(&[k * b * n * n, b * n], |x| {
            let dm = x[0].clone().reshape([k, b, n, n]);
            let q = x[1]
                .clone()
                .reshape([b, n, 1])
                .unsqueeze::<4>()
                .expand([k as i64, b as i64, n as i64, 1]);
            dm.matmul(q.clone()).mul(q).sum_dim(2).reshape([k * b])
        }),
    );
    report(
        "swap_dims then reshape",
        op_gaps(&[b * n], |x| {
            let q = x[0].clone().reshape([b, n]);
            q.clone()
                .swap_dims(0, 1)
                .reshape([n, b, 1, 1])
                .mul(q.swap_dims(0, 1).reshape([n, b, 1, 1]))
                .reshape([n * b])
        }),
    );
    report(
        "solve n=2",
        op_gaps(&[b * n * n, b * n], |x| {
            let m = x[0].clone().reshape([b, n, n]);
            let m = m
                .clone()
                .matmul(m.swap_dims(1, 2))
                .add(Tensor::<2>::eye(n, &x[1].device()).unsqueeze::<3>());
            solve(m, x[1].clone().reshape([b, n])).reshape([b * n])
        }),
    );
    let lk = |x: &Tensor<1>| broadcast_over_tangents(x, k, b, n);
    report(
        "expand, reshape, matmul (right)",
        op_gaps(&[b * n * n, k * b * n * n], |x| {
            lk(&x[0])
                .matmul(x[1].clone().reshape([k * b, n, n]).swap_dims(1, 2))
                .reshape([k * b * n * n])
        }),
    );
    report(
        "expand, reshape, matmul (left, not transposed)",
        op_gaps(&[b * n * n, k * b * n * n], |x| {
            x[1].clone()
                .reshape([k * b, n, n])
                .matmul(lk(&x[0]))
                .reshape([k * b * n * n])
        }),
    );
    report(
        "a 4-layer tanh mlp jvp",
        op_gaps(&[b * 4, k * b * 4], |x| {
            use lagvae::model::nets::{Act, Init, Mlp};
            let net = Mlp::new(
                &[4, 16, 16, 16, 3],
                Act::Tanh,
                false,
                Init::Orthogonal,
                &mut InitRng::seeded(3),
                &x[0].device(),
            );
            let (h, dh) = net.forward_jvp(
                x[0].clone().reshape([b, 4]),
                x[1].clone().reshape([k, b, 4]),
            );
            Tensor::cat(vec![h.reshape([b * 3]), dh.reshape([k * b * 3])], 0)
        }),
    );
    for (name, kinds) in TWO_DOF {
        let emb = Embedding::new(&kinds);
        let d = emb.dim();
        report(
            &format!("{name} mass jvp"),
            op_gaps(&[b * d, k * b * d], |x| {
                let net = MassNet::new(d, 16, n, &mut InitRng::seeded(3), &x[0].device());
                let (m, dm) = net.forward_jvp(
                    x[0].clone().reshape([b, d]),
                    x[1].clone().reshape([k, b, d]),
                );
                Tensor::cat(vec![m.reshape([b * n * n]), dm.reshape([k * b * n * n])], 0)
            }),
        );
        report(
            &format!("{name} derivative"),
            op_gaps(&[b * n, b * n, b * n], |x| {
                let dev = x[0].device();
                let parts = small_parts(&emb, &dev);
                let q = x[0].clone().reshape([b, n]);
                let z = Tensor::cat(vec![emb.embed(q), x[1].clone().reshape([b, n])], 1);
                derivative(&parts, &emb, z, x[2].clone().reshape([b, n])).reshape([b * (d + n)])
            }),
        );
    }
}

#[test]
fn the_encoders_codes_samples_and_kl_match_flex() {
    use burn::tensor::Tensor;
    use lagvae::model::encoder::code_of;
    use lagvae::model::PositionMean;
    use lagvae::system::CoordKind;
    let b = 64usize;
    for (kind, width) in [(CoordKind::Position, 2usize), (CoordKind::Angle, 3)] {
        let (y, g) = op_gaps(&[b * width], |x| {
            let code = code_of(kind, PositionMean::Linear, x[0].clone().reshape([b, width]));
            let z = code.sample(&mut lagvae::train::step_rng(7, 0));
            let kl: Tensor<2> = code.kl();
            let d = z.dims()[1];
            Tensor::cat(vec![z.reshape([b * d]), kl.reshape([b])], 0)
        });
        eprintln!("{kind:?} code: value {y:.1e}, gradient {g:.1?}");
        assert!(
            y < 1e-5 && g[0] < 1e-4,
            "{kind:?}: value {y:e}, gradient {g:?}"
        );
    }
}

#[test]
fn the_cartpoles_encoder_path_matches_flex() {
    use burn::tensor::{Tensor, TensorData};
    use lagvae::model::cavae::attention_window;
    use lagvae::model::init::InitRng;
    use lagvae::model::nets::{Act, Init, Mlp};
    let (b, h, w) = (64usize, 64usize, 64usize);
    // Hard-edged frames like the cartpole's: a bar of ones, elsewhere zeros.
    let frames: Vec<f32> = (0..b * h * w)
        .map(|i| {
            let (row, col) = ((i / w) % h, i % w);
            let c = (i / (h * w)) % 40 + 12;
            f32::from(row > 28 && row < 36 && col > c && col < c + 9)
        })
        .collect();
    let frames = std::sync::Arc::new(frames);
    let f2 = frames.clone();
    let (y, g) = op_gaps(&[b], move |x| {
        let dev = x[0].device();
        let imgs = Tensor::<2>::from_data(TensorData::new(f2.to_vec(), [b, h * w]), &dev);
        let tx = x[0].clone().reshape([b, 1]);
        let ty = tx.zeros_like();
        attention_window(imgs, tx, ty, h, w).reshape([b * h * w])
    });
    // Measured on lavapipe: exact.
    let f3 = frames.clone();
    let (y2, g2) = op_gaps(&[b], move |x| {
        let dev = x[0].device();
        let imgs = Tensor::<2>::from_data(TensorData::new(f3.to_vec(), [b, h * w]), &dev);
        let net = Mlp::new(
            &[h * w, 32, 32, 2],
            Act::Elu,
            false,
            Init::Default,
            &mut InitRng::seeded(2),
            &dev,
        );
        // The input as data plus a tracked offset, so the first layer's input gradient is checked too.
        net.forward(imgs.add(x[0].clone().reshape([b, 1]).mul_scalar(0.01)))
            .reshape([b * 2])
    });
    // Measured on lavapipe: 3.8e-7 and 6.6e-7.
    assert!(y < 1e-5 && g[0] < 1e-4, "window: {y:e} {g:?}");
    assert!(y2 < 1e-5 && g2[0] < 1e-4, "encoder net: {y2:e} {g2:?}");
}

/// burn 0.22.1's wgpu backend: the gradient of a broadcast (`expand`) tensor
/// is wrong when the gradient reaching it is transposed (`swap_dims`), as in
/// `a.matmul(b.expand(..).swap_dims(..))` (measured on lavapipe: 87-130 % of
/// the largest entry). lagvae's code avoids the pattern (MassNet's JVP);
/// this probe says when burn has fixed it.
#[test]
#[ignore = "known bug of burn's wgpu backend, avoided in lagvae; docs/gpu.md"]
fn burns_expand_backward_with_a_transposed_gradient() {
    let (k, b, n) = (2usize, 8usize, 2usize);
    let lk = |x: &burn::tensor::Tensor<1>| broadcast_over_tangents(x, k, b, n);
    let report = matches_to_f32;
    report(
        "expand, reshape, transpose, matmul (left)",
        op_gaps(&[b * n * n, k * b * n * n], |x| {
            x[1].clone()
                .reshape([k * b, n, n])
                .matmul(lk(&x[0]).swap_dims(1, 2))
                .reshape([k * b * n * n])
        }),
    );
    report(
        "expand (4-d), transpose, matmul",
        op_gaps(&[b * n * n, k * b * n * n], |x| {
            let e = x[0]
                .clone()
                .reshape([1, b, n, n])
                .expand([k as i64, b as i64, n as i64, n as i64]);
            x[1].clone()
                .reshape([k, b, n, n])
                .matmul(e.swap_dims(2, 3))
                .reshape([k * b * n * n])
        }),
    );
    report(
        "expand, reshape, transpose, mul",
        op_gaps(&[b * n * n, k * b * n * n], |x| {
            x[1].clone()
                .reshape([k * b, n, n])
                .mul(lk(&x[0]).swap_dims(1, 2))
                .reshape([k * b * n * n])
        }),
    );
}

#[test]
fn the_two_dof_dynamics_parameters_gradients_match_flex() {
    use burn::tensor::{Tensor, TensorData};
    use lagvae::model::integrate::{rollout, Integrator};
    use lagvae::model::lagrangian::{derivative, Embedding};
    use rand::Rng;
    let (b, n) = (8usize, 2usize);
    for (name, kinds) in TWO_DOF {
        let emb = Embedding::new(&kinds);
        let mut r = common::rng(9);
        let q: Vec<f32> = (0..b * n).map(|_| r.random_range(-1.0..1.0)).collect();
        let qd: Vec<f32> = (0..b * n).map(|_| r.random_range(-1.0..1.0)).collect();
        let u: Vec<f32> = (0..b * n).map(|_| r.random_range(-1.0..1.0)).collect();
        for steps in [0usize, 1, 4] {
            let run = |dev: &Device| {
                let parts = small_parts(&emb, dev);
                let t =
                    |v: &Vec<f32>| Tensor::<2>::from_data(TensorData::new(v.clone(), [b, n]), dev);
                let z = Tensor::cat(vec![emb.embed(t(&q)), t(&qd)], 1);
                let uu = t(&u);
                let f = |z: Tensor<2>| derivative(&parts, &emb, z, uu.clone());
                let out = if steps == 0 {
                    f(z)
                } else {
                    rollout(&f, z, 0.05, steps, Integrator::Euler)
                        .pop()
                        .unwrap()
                };
                let g = out.clone().mul(out).sum().backward();
                common::parameters(&parts, Some(&g))
            };
            let (a, c) = (run(&cpu()), run(&gpu()));
            let gaps = common::gradient_gaps(&a, &c).0;
            // Measured on lavapipe: at most 2e-6.
            assert!(
                gaps.iter().all(|g| *g < 1e-5),
                "{name} dynamics, {steps} Euler steps: parameter gradient gaps {gaps:?}"
            );
        }
    }
}

/// The coordinate kinds of the two two-DOF systems.
const TWO_DOF: [(&str, [lagvae::system::CoordKind; 2]); 2] = {
    use lagvae::system::CoordKind::{Angle, Position};
    [("cartpole", [Position, Angle]), ("acrobot", [Angle, Angle])]
};

/// Small learned M, V and g nets of a fully actuated system of embedding `emb`.
fn small_parts(
    emb: &lagvae::model::lagrangian::Embedding,
    device: &Device,
) -> lagvae::model::lagrangian::LearnedParts {
    use lagvae::model::init::InitRng;
    use lagvae::model::lagrangian::{InputMatrix, LearnedParts, PartsHidden};
    let hidden = PartsHidden {
        mass: 16,
        potential: 16,
        input: 16,
    };
    LearnedParts::new(
        emb,
        emb.n(),
        hidden,
        (InputMatrix::Learned, &[]),
        &mut InitRng::seeded(3),
        device,
    )
}
