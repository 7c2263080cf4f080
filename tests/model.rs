//! The model's parts on known physics and known distributions.
mod common;

use burn::tensor::{Device, Tensor, TensorData};
use lagvae::model::distributions::{log_i0_and_ratio_f64, VonMises};
use lagvae::model::integrate::{rollout, shifted_velocity, Integrator};
use lagvae::model::lagrangian::{derivative, Embedding, LagrangianParts};
use lagvae::model::spatial::{
    sample_each, sample_each_generic, sample_shared, sample_shared_generic, Pose,
};
use lagvae::physics::ClosedForm;
use lagvae::system::{CoordKind, SystemKind};
use rand::{Rng, SeedableRng};

/// The true pendulum (docs/paper.md) as Lagrangian parts:
/// M = 1/3, V = 5 cos phi, g = 1.
struct TruePendulum;

impl LagrangianParts for TruePendulum {
    fn mass_jvp(&self, e: Tensor<2>, t: Tensor<3>) -> (Tensor<3>, Tensor<4>) {
        let [k, b, _] = t.dims();
        let device = e.device();
        (
            Tensor::<3>::ones([b, 1, 1], &device).div_scalar(3.0),
            Tensor::<4>::zeros([k, b, 1, 1], &device),
        )
    }
    fn potential_jvp(&self, e: Tensor<2>, t: Tensor<3>) -> (Tensor<2>, Tensor<3>) {
        let [k, b, _] = t.dims();
        (
            e.narrow(1, 0, 1).mul_scalar(5.0),
            t.narrow(2, 0, 1).mul_scalar(5.0).reshape([k, b, 1]),
        )
    }
    fn input_matrix(&self, e: Tensor<2>) -> Tensor<3> {
        let [b, _] = e.dims();
        Tensor::<3>::ones([b, 1, 1], &e.device())
    }
}

fn device() -> Device {
    Device::flex()
}

fn t2(v: Vec<f32>, shape: [usize; 2]) -> Tensor<2> {
    Tensor::<2>::from_data(TensorData::new(v, shape), &device())
}

fn host(t: Tensor<2>) -> Vec<f32> {
    t.try_into_vec_as::<f32>().unwrap()
}

/// Latent states [cos, sin, phidot] from true states.
fn latent(states: &[(f64, f64)]) -> Tensor<2> {
    let v: Vec<f32> = states
        .iter()
        .flat_map(|&(p, pd)| [p.cos() as f32, p.sin() as f32, pd as f32])
        .collect();
    t2(v, [states.len(), 3])
}

#[test]
fn the_lagrangian_layer_with_true_parts_gives_the_true_acceleration() {
    let emb = Embedding::new(&[CoordKind::Angle]);
    let truth = ClosedForm::new(SystemKind::Pendulum).unwrap();
    let mut rng = common::rng(20);
    let states: Vec<(f64, f64)> = (0..64)
        .map(|_| (rng.random_range(-3.1..3.1), rng.random_range(-4.0..4.0)))
        .collect();
    let us: Vec<f32> = (0..64).map(|_| rng.random_range(-3.0..3.0)).collect();
    let dz = host(derivative(
        &TruePendulum,
        &emb,
        latent(&states),
        t2(us.clone(), [64, 1]),
    ));
    for (i, &(p, pd)) in states.iter().enumerate() {
        let want = truth.acceleration(&[p, pd], &[us[i] as f64])[0];
        let got = dz[3 * i + 2] as f64;
        assert!(
            (got - want).abs() < 1e-4 * (1.0 + want.abs()),
            "phi {p} phidot {pd}: {got} vs {want}"
        );
        // The embedding moves on the circle: d(cos) = -sin phidot, d(sin) = cos phidot.
        assert!((dz[3 * i] as f64 + p.sin() * pd).abs() < 1e-5);
        assert!((dz[3 * i + 1] as f64 - p.cos() * pd).abs() < 1e-5);
    }
}

#[test]
fn rk4_with_true_parts_conserves_energy_and_euler_agrees_for_small_steps() {
    let emb = Embedding::new(&[CoordKind::Angle]);
    let truth = ClosedForm::new(SystemKind::Pendulum).unwrap();
    let starts = vec![(2.0, 0.0), (0.3, 1.0), (-2.8, -0.5)];
    let u = t2(vec![0.0; 3], [3, 1]);
    let f = |z: Tensor<2>| derivative(&TruePendulum, &emb, z, u.clone());
    let energy = |z: &[f32], i: usize| {
        let phi = (z[3 * i + 1] as f64).atan2(z[3 * i] as f64);
        truth.energy(&[phi, z[3 * i + 2] as f64])
    };
    let z0 = latent(&starts);
    let e0: Vec<f64> = (0..3).map(|i| energy(&host(z0.clone()), i)).collect();
    let traj = rollout(&f, z0.clone(), 0.05, 60, Integrator::Rk4);
    for z in &traj {
        let z = host(z.clone());
        for (i, e) in e0.iter().enumerate() {
            let now = energy(&z, i);
            assert!(
                (now - e).abs() < 2e-3 * (1.0 + e.abs()),
                "RK4 energy drifted: {now} vs {e}"
            );
        }
    }
    // Euler with 1/100 of the step lands where RK4 does.
    let rk = host(
        rollout(&f, z0.clone(), 0.01, 10, Integrator::Rk4)
            .pop()
            .unwrap(),
    );
    let eu = host(
        rollout(&f, z0, 0.0001, 1000, Integrator::Euler)
            .pop()
            .unwrap(),
    );
    for (a, b) in rk.iter().zip(&eu) {
        assert!((a - b).abs() < 2e-3, "Euler {b} vs RK4 {a}");
    }
}

#[test]
fn the_corrected_start_velocity_is_an_order_closer_to_the_true_one_than_the_difference() {
    // From true states (phi0, phidot0), the true phi one frame on; the
    // two-frame difference lags phidot0 by about dt/2 * phiddot.
    let emb = Embedding::new(&[CoordKind::Angle]);
    let mut rng = common::rng(22);
    let starts: Vec<(f64, f64)> = (0..64)
        .map(|_| (rng.random_range(-3.1..3.1), rng.random_range(-4.0..4.0)))
        .collect();
    let u = t2(vec![0.0; 64], [64, 1]);
    let f = |z: Tensor<2>| derivative(&TruePendulum, &emb, z, u.clone());
    let dt = 0.05;
    let z1 = host(
        rollout(&f, latent(&starts), dt / 100.0, 100, Integrator::Rk4)
            .pop()
            .unwrap(),
    );
    let diff: Vec<(f64, f64)> = starts
        .iter()
        .enumerate()
        .map(|(i, &(p0, _))| {
            let p1 = (z1[3 * i + 1] as f64).atan2(z1[3 * i] as f64);
            let d = (p1 - p0 + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                - std::f64::consts::PI;
            (p0, d / dt)
        })
        .collect();
    let corrected = host(shifted_velocity(&f, latent(&diff), 1, -dt / 2.0));
    let rms =
        |err: &dyn Fn(usize) -> f64| ((0..64).map(|i| err(i).powi(2)).sum::<f64>() / 64.0).sqrt();
    let off_diff = rms(&|i| diff[i].1 - starts[i].1);
    let off_corrected = rms(&|i| corrected[3 * i + 2] as f64 - starts[i].1);
    // dt/2 * 15 sin(phi) at its RMS: about 0.27 rad/s.
    assert!(off_diff > 0.2, "the difference's error {off_diff}");
    assert!(
        off_corrected < 0.15 * off_diff,
        "corrected {off_corrected} against the difference's {off_diff}"
    );
    // The embedding is left as it was.
    let z = host(latent(&diff));
    for i in 0..64 {
        assert_eq!(&corrected[3 * i..3 * i + 2], &z[3 * i..3 * i + 2]);
    }
    // The same difference, read as the velocity at frame 1 (the
    // controller's latest frame), moves the other way.
    let back: Vec<(f64, f64)> = (0..64)
        .map(|i| ((z1[3 * i + 1] as f64).atan2(z1[3 * i] as f64), diff[i].1))
        .collect();
    let ended = host(shifted_velocity(&f, latent(&back), 1, dt / 2.0));
    let truth_end = |i: usize| z1[3 * i + 2] as f64;
    let off_back = rms(&|i| back[i].1 - truth_end(i));
    let off_ended = rms(&|i| ended[3 * i + 2] as f64 - truth_end(i));
    assert!(off_back > 0.2, "the backward difference's error {off_back}");
    assert!(
        off_ended < 0.15 * off_back,
        "corrected {off_ended} against the backward difference's {off_back}"
    );
}

#[test]
fn von_mises_samples_have_the_right_mean_resultant_length_and_never_nan() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(21);
    let n = 20_000;
    for kappa in [1.0f32, 2.0, 5.0, 20.0, 100.0] {
        // Mean direction at 60 degrees: the samples' mean must point there too.
        let a = std::f32::consts::FRAC_PI_3;
        let mean = t2([a.cos(), a.sin()].repeat(n), [n, 2]);
        let vm = VonMises {
            mean,
            kappa: t2(vec![kappa; n], [n, 1]),
        };
        let s = host(vm.rsample(&mut rng));
        assert!(s.iter().all(|x| x.is_finite()));
        let (c, sn) = s
            .chunks(2)
            .fold((0.0, 0.0), |(c, sn), v| (c + v[0] as f64, sn + v[1] as f64));
        let (c, sn) = (c / n as f64, sn / n as f64);
        let r = (c * c + sn * sn).sqrt();
        let want = log_i0_and_ratio_f64(kappa as f64).1;
        assert!(
            (r - want).abs() < 0.01,
            "kappa {kappa}: mean resultant length {r} vs I1/I0 {want}"
        );
        assert!(
            (sn.atan2(c) - a as f64).abs() < 0.05,
            "kappa {kappa}: mean direction {}",
            sn.atan2(c)
        );
        for v in s.chunks(2) {
            assert!(
                ((v[0] * v[0] + v[1] * v[1]) - 1.0).abs() < 1e-4,
                "sample off the circle"
            );
        }
    }
    // Extreme concentrations stay finite.
    let vm = VonMises {
        mean: t2(vec![1.0, 0.0, 0.0, 1.0], [2, 2]),
        kappa: t2(vec![1e6, 1e-4], [2, 1]),
    };
    assert!(host(vm.rsample(&mut rng)).iter().all(|x| x.is_finite()));
    assert!(host(vm.kl_to_uniform()).iter().all(|x| x.is_finite()));
}

#[test]
fn von_mises_kl_matches_a_numerical_integral() {
    for kappa in [1.0f64, 1.5, 3.0, 3.75, 4.0, 10.0, 50.0] {
        // KL(vM || U) = E[log q] + log 2 pi, by quadrature.
        let n = 20_000;
        let (mut i0, mut e) = (0.0, 0.0);
        for k in 0..n {
            let th =
                -std::f64::consts::PI + 2.0 * std::f64::consts::PI * (k as f64 + 0.5) / n as f64;
            i0 += (kappa * th.cos()).exp() / n as f64;
        }
        for k in 0..n {
            let th =
                -std::f64::consts::PI + 2.0 * std::f64::consts::PI * (k as f64 + 0.5) / n as f64;
            let q = (kappa * th.cos()).exp() / (2.0 * std::f64::consts::PI * i0);
            e += q * (q * 2.0 * std::f64::consts::PI).ln() * 2.0 * std::f64::consts::PI / n as f64;
        }
        let vm = VonMises {
            mean: t2(vec![1.0, 0.0], [1, 2]),
            kappa: t2(vec![kappa as f32], [1, 1]),
        };
        let kl = host(vm.kl_to_uniform())[0] as f64;
        assert!(
            (kl - e).abs() < 1e-4 * (1.0 + e),
            "kappa {kappa}: KL {kl} vs quadrature {e}"
        );
    }
}

#[test]
fn the_spatial_transformer_is_finite_for_any_pose_and_both_paths_agree() {
    let (h, w) = (16, 16);
    let mut rng = common::rng(22);
    let content: Vec<f32> = (0..h * w).map(|_| rng.random_range(0.0..1.0)).collect();
    let content = Tensor::<1>::from_floats(content.as_slice(), &device());
    let vals = [
        0.3f32,
        f32::NAN,
        f32::INFINITY,
        f32::NEG_INFINITY,
        1e30,
        -0.7,
    ];
    let n = vals.len();
    let col = |v: Vec<f32>| t2(v, [n, 1]);
    let pose = Pose {
        cos: col(vals.to_vec()),
        sin: col(vec![0.5, 0.1, f32::NAN, 0.2, 0.3, 0.7]),
        tx: col(vec![0.1, 0.0, 0.0, 0.0, 0.0, f32::INFINITY]),
        ty: col(vec![-0.2, 0.0, 0.0, 0.0, 0.0, 0.0]),
    };
    let fused = host(sample_shared(content.clone(), &pose, h, w));
    let generic = host(sample_shared_generic(content.clone(), &pose, h, w));
    assert!(
        fused.iter().all(|x| x.is_finite()),
        "fused output has NaN/inf"
    );
    assert!(
        generic.iter().all(|x| x.is_finite()),
        "generic output has NaN/inf"
    );
    // Random finite poses: both implementations give the same image.
    let m = 32;
    let mut r = |a: f32| {
        (0..m)
            .map(|_| rng.random_range(-a..a))
            .collect::<Vec<f32>>()
    };
    let pose = Pose {
        cos: t2(r(1.5), [m, 1]),
        sin: t2(r(1.5), [m, 1]),
        tx: t2(r(0.8), [m, 1]),
        ty: t2(r(0.8), [m, 1]),
    };
    let a = host(sample_shared(content.clone(), &pose, h, w));
    let b = host(sample_shared_generic(content.clone(), &pose, h, w));
    for (x, y) in a.iter().zip(&b) {
        assert!((x - y).abs() < 1e-5, "fused {x} vs generic {y}");
    }
    // One image per pose (attention windows): image n sampled at pose n,
    // equal to the shared sampler of that image alone.
    let own: Vec<f32> = (0..m * h * w).map(|_| rng.random_range(0.0..1.0)).collect();
    let images = t2(own.clone(), [m, h * w]);
    let a = host(sample_each(images.clone(), &pose, h, w));
    let b = host(sample_each_generic(images, &pose, h, w));
    for k in [0, 7, m - 1] {
        let one = Tensor::<1>::from_floats(&own[k * h * w..(k + 1) * h * w], &device());
        let single = Pose {
            cos: pose.cos.clone().narrow(0, k, 1),
            sin: pose.sin.clone().narrow(0, k, 1),
            tx: pose.tx.clone().narrow(0, k, 1),
            ty: pose.ty.clone().narrow(0, k, 1),
        };
        let want = host(sample_shared(one, &single, h, w));
        for (i, w_) in want.iter().enumerate() {
            let (x, y) = (a[k * h * w + i], b[k * h * w + i]);
            assert!(
                (x - w_).abs() < 1e-5 && (y - w_).abs() < 1e-5,
                "sample {k} px {i}: fused {x}, generic {y}, alone {w_}"
            );
        }
    }
}

#[test]
fn the_identity_pose_reproduces_the_content() {
    let (h, w) = (8, 8);
    let v: Vec<f32> = (0..h * w).map(|i| i as f32 / 64.0).collect();
    let content = Tensor::<1>::from_floats(v.as_slice(), &device());
    let pose = Pose::rotation(t2(vec![1.0], [1, 1]), t2(vec![0.0], [1, 1]));
    let out = host(sample_shared(content, &pose, h, w));
    for (a, b) in out.iter().zip(&v) {
        assert!((a - b).abs() < 1e-6);
    }
}

#[test]
fn fast_f32_tanh_and_expm1_match_f64_to_float_precision() {
    use lagvae::model::kernels::activation::{expm1_neg_f32, tanh_f32};
    let (mut worst_tanh, mut worst_expm1) = (0.0f64, 0.0f64);
    for i in 0..=200_000 {
        let x = -12.0 + 24.0 * i as f64 / 200_000.0;
        let t = (tanh_f32(x as f32) as f64 - x.tanh()).abs();
        worst_tanh = worst_tanh.max(t);
        if x <= 0.0 {
            let e = x.exp_m1();
            // Relative near 0 (no cancellation allowed), absolute far out.
            let err = (expm1_neg_f32(x as f32) as f64 - e).abs() / e.abs().clamp(1e-30, 1.0);
            worst_expm1 = worst_expm1.max(err);
        }
    }
    assert!(worst_tanh < 5e-7, "tanh: max abs error {worst_tanh:e}");
    assert!(worst_expm1 < 5e-7, "expm1: max rel error {worst_expm1:e}");
    assert_eq!(tanh_f32(0.0), 0.0);
    assert_eq!(tanh_f32(f32::INFINITY), 1.0);
    assert_eq!(expm1_neg_f32(f32::NEG_INFINITY), -1.0);
    assert_eq!(expm1_neg_f32(0.0), 0.0);
}

#[test]
fn solve_matches_nalgebra_for_every_size() {
    let device = lagvae::run::eval_device();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    for n in 1..=4 {
        let b = 3;
        let (mut ms, mut rs) = (Vec::new(), Vec::new());
        let mut expect = Vec::new();
        for _ in 0..b {
            let a = nalgebra::DMatrix::<f64>::from_fn(n, n, |_, _| rng.random_range(-1.0..1.0));
            let m = &a * a.transpose() + nalgebra::DMatrix::<f64>::identity(n, n) * 0.1;
            let r = nalgebra::DVector::<f64>::from_fn(n, |_, _| rng.random_range(-1.0..1.0));
            let x = m.clone().cholesky().unwrap().solve(&r);
            ms.extend(m.transpose().iter().map(|&v| v as f32));
            rs.extend(r.iter().map(|&v| v as f32));
            expect.extend(x.iter().copied());
        }
        let m = Tensor::<3>::from_data(TensorData::new(ms, [b, n, n]), &device);
        let r = Tensor::<2>::from_data(TensorData::new(rs, [b, n]), &device);
        let got = lagvae::model::lagrangian::solve(m, r)
            .try_into_vec_as::<f32>()
            .unwrap();
        for (g, e) in got.iter().zip(&expect) {
            assert!(
                (*g as f64 - e).abs() < 1e-3 * (1.0 + e.abs()),
                "n = {n}: {got:?} vs {expect:?}"
            );
        }
    }
}

#[test]
fn a_position_mean_is_tanh_bounded_or_linear_and_both_keep_the_variance() {
    use lagvae::model::encoder::{code_of, Code};
    use lagvae::model::PositionMean;
    let out = || t2(vec![-3.0, 0.5, 0.2, -1.0, 4.0, 0.0], [3, 2]);
    let parts = |pm| match code_of(CoordKind::Position, pm, out()) {
        Code::Position { mean, var } => (host(mean), host(var)),
        Code::Angle { .. } => panic!("a position code"),
    };
    let (tanh_mean, tanh_var) = parts(PositionMean::Tanh);
    let (linear_mean, linear_var) = parts(PositionMean::Linear);
    assert_eq!(linear_mean, vec![-3.0, 0.2, 4.0]);
    for (t, l) in tanh_mean.iter().zip(&linear_mean) {
        assert!(
            (t - l.tanh()).abs() < 1e-6 && t.abs() < 1.0,
            "{t} vs tanh({l})"
        );
    }
    assert_eq!(tanh_var, linear_var);
    for (v, raw) in linear_var.iter().zip([0.5f32, -1.0, 0.0]) {
        assert!((v - (raw.exp() + 1e-4)).abs() < 1e-6);
    }
}

#[test]
fn the_error_profile_shows_a_range_the_fit_gets_wrong() {
    use lagvae::eval::fit_positions;
    // Learned = truth / 2 on the right half; stuck at -1 on the left half.
    let truth: Vec<f64> = (0..400).map(|i| -2.0 + 4.0 * i as f64 / 399.0).collect();
    let learned: Vec<f64> = truth
        .iter()
        .map(|&t| if t < 0.0 { -1.0 } else { t / 2.0 })
        .collect();
    let fit = fit_positions((&learned, &truth), (&learned, &truth));
    assert_eq!(fit.by_range.len(), 8);
    assert_eq!(fit.by_range.iter().map(|b| b.frames).sum::<usize>(), 400);
    assert!((fit.by_range[0].from + 2.0).abs() < 1e-12 && (fit.by_range[7].to - 2.0).abs() < 1e-9);
    let left: f64 = fit.by_range[..4]
        .iter()
        .map(|b| b.median_error)
        .sum::<f64>()
        / 4.0;
    let right: f64 = fit.by_range[4..]
        .iter()
        .map(|b| b.median_error)
        .sum::<f64>()
        / 4.0;
    assert!(left > 3.0 * right, "left {left}, right {right}");
    // A perfect encoding has no error in any range.
    let exact = fit_positions((&truth, &truth), (&truth, &truth));
    assert!(exact.by_range.iter().all(|b| b.median_error < 1e-9));
}

#[test]
fn flop_counts_of_a_small_network_match_a_hand_count() {
    use lagvae::model::flops::Counting;
    use lagvae::model::nets::{Act, Init, Mlp};
    let dev = device().autodiff();
    // 4 -> 3 -> 2 on 5 rows: 5*4*3 + 5*3*2 = 90 multiply-adds forward.
    let net = Mlp::new(
        &[4, 3, 2],
        Act::Tanh,
        false,
        Init::Default,
        &mut lagvae::model::init::InitRng::seeded(0),
        &dev,
    );
    let x = Tensor::<2>::ones([5, 4], &dev);
    let c = Counting::start();
    let _ = net.forward(x.clone());
    let f = c.finish();
    assert_eq!(
        (f.forward, f.backward),
        (180, 360),
        "hidden input: dX and dW"
    );
    let c = Counting::start();
    let _ = net.forward_const(x.clone());
    let f = c.finish();
    // The first layer's input gradient (60 multiply-adds) is not taken.
    assert_eq!((f.forward, f.backward), (180, 240));
    // Tangents: 2 directions add 2 * 5 rows to every product.
    let c = Counting::start();
    let _ = net.forward_jvp(x.clone(), Tensor::<3>::ones([2, 5, 4], &dev));
    let f = c.finish();
    assert_eq!((f.forward, f.backward), (180 * 3, 360 * 3));
    // A data frame with 7 non-zeros through the sparse first layer: 7*3
    // multiply-adds forward and for dW, then the dense 3 -> 2 layer.
    let mut v = vec![0f32; 20];
    for i in [0, 3, 4, 9, 12, 17, 19] {
        v[i] = 0.5;
    }
    let frames = Tensor::<2>::from_data(TensorData::new(v, [5, 4]), &dev);
    let c = Counting::start();
    let _ = net.forward_data(frames);
    let f = c.finish();
    assert_eq!((f.forward, f.backward), (2 * (21 + 30), 2 * (21 + 60)));
    // Nothing is counted outside a count.
    let _ = net.forward(x);
    assert_eq!(Counting::start().finish().total(), 0);
}

#[test]
fn flop_counts_of_the_paig_unet_match_a_hand_count() {
    use lagvae::model::flops::Counting;
    use lagvae::model::paig::MaskEncoder;
    use lagvae::model::{ConvImpl, HeadImpl};
    let dev = device().autodiff();
    let (c, h, w, objects) = (1, 8, 8, 2);
    for imp in [ConvImpl::Fused, ConvImpl::Burn] {
        let enc = MaskEncoder::new(
            [c, h, w],
            objects,
            [2, 3, 4],
            5,
            (imp, HeadImpl::Dense),
            &mut lagvae::model::init::InitRng::seeded(0),
            &dev,
        );
        let n = 3;
        let x = Tensor::<2>::ones([n, c * h * w], &dev);
        let cnt = Counting::start();
        let _ = enc.masks(x);
        let f = cnt.finish();
        // (pixels, c_in, c_out, k) of every convolution, by hand.
        let convs: [(usize, usize, usize, usize); 11] = [
            (64, 1, 2, 3),
            (64, 2, 2, 3),
            (16, 2, 3, 3),
            (16, 3, 3, 3),
            (4, 3, 4, 3),
            (4, 4, 4, 3),
            (16, 4 + 3, 3, 3),
            (16, 3, 3, 3),
            (64, 3 + 2, 2, 3),
            (64, 2, 2, 3),
            (64, 2, objects + 1, 1),
        ];
        let macs = |&(p, i, o, k): &(usize, usize, usize, usize)| (n * p * i * o * k * k) as u64;
        let forward: u64 = convs.iter().map(macs).sum();
        // The first layer reads data: no input gradient.
        let backward = 2 * forward - macs(&convs[0]);
        assert_eq!(
            (f.forward, f.backward),
            (2 * forward, 2 * backward),
            "{imp:?}"
        );
    }
}

#[test]
fn a_new_model_depends_on_its_seed_alone() {
    use lagvae::run::config::Config;
    let dev = device();
    let cfg = |seed: u64| {
        let mut sets = common::tiny_model_sets(std::path::Path::new("data/none"));
        sets.push(format!("train.seed={seed}"));
        Config::load(std::path::Path::new("configs/pendulum/cavae.yaml"), &sets).unwrap()
    };
    let z = Tensor::<2>::from_data(TensorData::new(vec![0.6f32, 0.8, 0.3], [1, 3]), &dev);
    let drawn = |seed: u64| -> Vec<f32> {
        let m = lagvae::run::new_model(&cfg(seed), &dev).unwrap();
        m.decode(z.clone()).try_into_vec_as::<f32>().unwrap()
    };
    let first = drawn(3);
    // Whatever else the process draws meanwhile, from burn's generator or
    // by building other models, the same seed gives the same weights.
    dev.seed(99);
    let _ = Tensor::<1>::random([1000], burn::tensor::Distribution::Default, &dev);
    let other = drawn(4);
    assert_eq!(first, drawn(3));
    assert_ne!(first, other);
    // Orthogonal initial weights are orthogonal, both ways round.
    let mut rng = lagvae::model::init::InitRng::seeded(0);
    for shape in [[6, 4], [4, 6], [5, 5]] {
        let q = rng.orthogonal(shape, &dev);
        let [r, c] = shape;
        let gram = if r >= c {
            q.clone().transpose().matmul(q)
        } else {
            q.clone().matmul(q.transpose())
        };
        let g: Vec<f32> = gram.try_into_vec_as::<f32>().unwrap();
        let k = r.min(c);
        for i in 0..k {
            for j in 0..k {
                let want = if i == j { 1.0 } else { 0.0 };
                assert!((g[i * k + j] - want).abs() < 1e-5, "{shape:?}: {g:?}");
            }
        }
    }
}

#[test]
fn leapfrog_keeps_a_known_hamiltonians_energy_where_euler_drifts() {
    // H = p^2 / 2 + (1 - cos q), a pendulum in phase space: the flow
    // (p, -sin q) on z = [q, p], 4000 steps of 0.05 s from a large swing.
    let f = |z: Tensor<2>| {
        let q = z.clone().narrow(1, 0, 1);
        let p = z.narrow(1, 1, 1);
        Tensor::cat(vec![p, q.sin().neg()], 1)
    };
    let energy = |z: &Tensor<2>| {
        let v = host(z.clone());
        v[1] as f64 * v[1] as f64 / 2.0 + 1.0 - (v[0] as f64).cos()
    };
    let z0 = t2(vec![2.5, 0.0], [1, 2]);
    let e0 = energy(&z0);
    let worst = |method: Integrator, from: usize, to: usize| {
        let zs = rollout(&f, z0.clone(), 0.05, 4000, method);
        zs[from..to]
            .iter()
            .map(|z| (energy(z) - e0).abs() / e0)
            .fold(0.0, f64::max)
    };
    // Symplectic: the error oscillates, small, and does not grow.
    let (early, late) = (
        worst(Integrator::Leapfrog, 0, 2000),
        worst(Integrator::Leapfrog, 2000, 4001),
    );
    assert!(early < 2e-3 && late < 2e-3, "leapfrog: {early} then {late}");
    assert!(
        late < 2.0 * early + 1e-4,
        "leapfrog drifts: {early} then {late}"
    );
    // Explicit Euler's grows without bound.
    assert!(worst(Integrator::Euler, 2000, 4001) > 0.5);
}

#[test]
fn late_frame_weights_scale_each_frames_error_and_nothing_else() {
    use lagvae::data::windows::{batch_tensors, epoch_batches};
    use lagvae::run::config::{Config, LateFrames};
    let dev = device();
    let data = common::rendered_split(SystemKind::Cartpole);
    let mut sets = common::tiny_model_sets(std::path::Path::new("data/none"));
    sets.push("train.t_pred=5".into());
    let mut cfg = Config::load(std::path::Path::new("configs/cartpole/cavae.yaml"), &sets).unwrap();
    let model = lagvae::run::new_model(&cfg, &dev).unwrap();
    let batch = &epoch_batches(&data, 6, 4, false, 0, 0)[0];
    let (x, u) = batch_tensors(&data, batch, 6, &dev);
    // The same latent sample every call: the error of the first k frames
    // (k >= 2, the two the encoder reads).
    let recon = |frames: usize, w: Option<&[f32]>| -> f64 {
        let out = model.forward_weighted(
            x.clone().narrow(0, 0, frames),
            u.clone(),
            cfg.train.integrator,
            &mut lagvae::train::step_rng(3, 0),
            w,
        );
        out.recon.into_scalar::<f64>()
    };
    let cumulative: Vec<f64> = (2..=6).map(|k| recon(k, None)).collect();
    // Frames 0 and 1 together, then each later frame alone.
    let per_frame: Vec<f64> = (0..5)
        .map(|i| cumulative[i] - if i == 0 { 0.0 } else { cumulative[i - 1] })
        .collect();
    assert!(per_frame.iter().all(|&e| e > 0.0), "{per_frame:?}");
    cfg.train.late_frames = Some(LateFrames {
        after: 2,
        weight: 0.25,
    });
    let w = cfg.train.frame_weights().unwrap();
    assert_eq!(w, [1.0, 1.0, 1.0, 0.25, 0.25, 0.25]);
    let want: f64 = per_frame
        .iter()
        .zip(&w[1..])
        .map(|(e, &w)| e * w as f64)
        .sum();
    let got = recon(6, Some(&w));
    assert!((got - want).abs() <= 1e-4 * want, "{got} against {want}");
    assert!(got < 0.9 * cumulative[4], "the late frames weigh less");
    // All ones is the unweighted loss, to the last bit.
    assert_eq!(recon(6, Some(&[1.0; 6])), cumulative[4]);
    cfg.train.late_frames = None;
    assert_eq!(cfg.train.frame_weights(), None);
}
