//! Gradients against finite differences, in f64: the spatial transformer
//! (content and pose, fused and generic), the JVPs of the Lagrangian nets,
//! backward through the JVP dynamics, and the von Mises KL.
mod common;

use burn::module::Module;
use burn::tensor::{Device, FloatDType, Tensor, TensorData};
use lagvae::model::distributions::kl_vm_uniform;
use lagvae::model::lagrangian::{
    derivative, Embedding, InputMatrix, LagrangianParts, LearnedParts, PartsHidden,
};
use lagvae::model::spatial::{
    sample_each, sample_each_generic, sample_shared, sample_shared_generic, Pose,
};
use lagvae::system::CoordKind;
use rand::Rng;
use std::sync::OnceLock;

/// The f64 flex device (configured once for this test binary).
fn device() -> Device {
    static DEV: OnceLock<()> = OnceLock::new();
    DEV.get_or_init(|| {
        let mut d = Device::flex();
        d.configure(FloatDType::F64).expect("f64 flex device");
    });
    Device::flex()
}

fn tensor2(v: &[f64], shape: [usize; 2], dev: &Device) -> Tensor<2> {
    Tensor::<2>::from_data(TensorData::new(v.to_vec(), shape), dev)
}

fn host<const D: usize>(t: Tensor<D>) -> Vec<f64> {
    t.try_into_vec_as::<f64>().unwrap()
}

/// Central differences of a scalar function.
fn fd(f: &dyn Fn(&[f64]) -> f64, x: &[f64], h: f64) -> Vec<f64> {
    (0..x.len())
        .map(|i| {
            let mut a = x.to_vec();
            let mut b = x.to_vec();
            a[i] += h;
            b[i] -= h;
            (f(&a) - f(&b)) / (2.0 * h)
        })
        .collect()
}

fn assert_close(what: &str, got: &[f64], want: &[f64], tol: f64) {
    assert_eq!(got.len(), want.len());
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert!(
            (g - w).abs() <= tol * (1.0 + w.abs()),
            "{what}[{i}]: {g} vs {w}"
        );
    }
}

/// A random content image and `n` poses: rotations scaled by a factor in
/// `scale` (not unit, to exercise every pose entry) plus small translations.
fn random_sampler_inputs(
    rng: &mut impl Rng,
    pixels: usize,
    n: usize,
    scale: (f64, f64),
) -> (Vec<f64>, Vec<f64>) {
    let content = (0..pixels).map(|_| rng.random_range(0.0..1.0)).collect();
    let poses = (0..n)
        .flat_map(|_| {
            let a: f64 = rng.random_range(-3.0..3.0);
            let s: f64 = rng.random_range(scale.0..scale.1);
            [
                s * a.cos(),
                s * a.sin(),
                rng.random_range(-0.3..0.3),
                rng.random_range(-0.3..0.3),
            ]
        })
        .collect();
    (content, poses)
}

#[test]
fn spatial_transformer_gradients_match_finite_differences() {
    let plain = device();
    let ad = plain.clone().autodiff();
    let (h, w, n) = (8, 8, 3);
    let mut rng = common::rng(30);
    let (shared, poses) = random_sampler_inputs(&mut rng, h * w, n, (0.7, 1.3));
    let own: Vec<f64> = (0..n * h * w).map(|_| rng.random_range(0.0..1.0)).collect();
    let weights: Vec<f64> = (0..n * h * w)
        .map(|_| rng.random_range(-1.0..1.0))
        .collect();
    // One content image for all poses, or one per pose (attention windows).
    for (fused, each) in [(true, false), (false, false), (true, true), (false, true)] {
        let content = if each { own.clone() } else { shared.clone() };
        // sum(out * weights) of the sampler, from tensors on any device.
        let loss = |content: Tensor<1>, pt: Tensor<2>| -> Tensor<1> {
            let dev = content.device();
            let pose = Pose::from_packed(pt.clone());
            let out = match (fused, each) {
                (true, false) => sample_shared(content, &pose, h, w),
                (false, false) => sample_shared_generic(content, &pose, h, w),
                (true, true) => sample_each(content.reshape([n, h * w]), &pose, h, w),
                (false, true) => sample_each_generic(content.reshape([n, h * w]), &pose, h, w),
            };
            out.mul(tensor2(&weights, [n, h * w], &dev)).sum()
        };
        let on = |c: &[f64], p: &[f64], dev: &Device| {
            (
                Tensor::<1>::from_data(TensorData::new(c.to_vec(), [c.len()]), dev),
                tensor2(p, [n, 4], dev),
            )
        };
        let (c, p) = on(&content, &poses, &ad);
        let (c, p) = (c.require_grad(), p.require_grad());
        let grads = loss(c.clone(), p.clone()).backward();
        let gc = host(c.grad(&grads).unwrap());
        let gp = host(p.grad(&grads).unwrap());
        let f_c = |x: &[f64]| {
            let (c, p) = on(x, &poses, &plain);
            host(loss(c, p))[0]
        };
        let f_p = |x: &[f64]| {
            let (c, p) = on(&content, x, &plain);
            host(loss(c, p))[0]
        };
        let name = format!(
            "{} {}",
            if fused { "fused" } else { "generic" },
            if each { "per-sample" } else { "shared" }
        );
        assert_close(
            &format!("{name} d/dcontent"),
            &gc,
            &fd(&f_c, &content, 1e-6),
            1e-6,
        );
        assert_close(
            &format!("{name} d/dpose"),
            &gp,
            &fd(&f_p, &poses, 1e-7),
            1e-5,
        );
    }
}

fn nets() -> (LearnedParts, Embedding) {
    let emb = Embedding::new(&[CoordKind::Position, CoordKind::Angle]);
    let hidden = PartsHidden {
        mass: 16,
        potential: 16,
        input: 16,
    };
    (
        LearnedParts::new(
            &emb,
            2,
            hidden,
            (InputMatrix::Learned, &[]),
            &mut lagvae::model::init::InitRng::seeded(0),
            &device(),
        ),
        emb,
    )
}

#[test]
fn jvps_of_v_and_m_match_autodiff_and_finite_differences() {
    let dev = device();
    let (parts, emb) = nets();
    let q = [0.4, -1.1];
    let e_of = |q: &[f64]| emb.embed(tensor2(q, [1, 2], &dev));
    let e = e_of(&q);
    let t = emb.tangents(e.clone());
    let (_, dv) = parts.potential_jvp(e.clone(), t.clone());
    let (_, dm) = parts.mass_jvp(e.clone(), t);
    // Finite differences in q.
    let v = |x: &[f64]| host(parts.potential(e_of(x)))[0];
    assert_close("dV/dq", &host(dv), &fd(&v, &q, 1e-6), 1e-6);
    for r in 0..2 {
        for c in 0..2 {
            let m = |x: &[f64]| {
                let probe = emb.tangents(e_of(x));
                host(parts.mass_jvp(e_of(x), probe).0)[2 * r + c]
            };
            let want = fd(&m, &q, 1e-6);
            let got = host(dm.clone());
            // dm is [K=2, B=1, 2, 2]: entry (k, r, c) at 4k + 2r + c.
            assert_close(
                &format!("dM[{r}{c}]/dq"),
                &[got[2 * r + c], got[4 + 2 * r + c]],
                &want,
                1e-6,
            );
        }
    }
    // First-order autodiff of V with respect to e, projected on the tangents.
    let ad = dev.clone().autodiff();
    let parts_ad = parts.clone().fork(&ad);
    let e_ad = emb.embed(tensor2(&q, [1, 2], &ad)).detach().require_grad();
    let grads = parts_ad.potential(e_ad.clone()).sum().backward();
    let dv_de = host(e_ad.grad(&grads).unwrap());
    let tangents = host(emb.tangents(emb.embed(tensor2(&q, [1, 2], &device()))));
    let (_, dv_jvp) = parts.potential_jvp(e_of(&q), emb.tangents(e_of(&q)));
    let proj: Vec<f64> = (0..2)
        .map(|k| (0..3).map(|i| dv_de[i] * tangents[3 * k + i]).sum())
        .collect();
    assert_close("JVP vs autodiff", &host(dv_jvp), &proj, 1e-9);
}

#[test]
fn backward_through_the_jvp_dynamics_matches_finite_differences() {
    let dev = device();
    let ad = dev.clone().autodiff();
    let (parts, emb) = nets();
    let parts_ad = parts.clone().fork(&ad);
    // z = [r, cos, sin, rdot, phidot], u = [u0, u1].
    let phi: f64 = 0.7;
    let z0 = [0.3, phi.cos(), phi.sin(), -0.4, 1.2];
    let u = [0.5, -1.0];
    let wts = [0.3, -0.2, 0.5, 1.0, -0.7];
    let f = |z: &[f64]| -> f64 {
        let dz = host(derivative(
            &parts,
            &emb,
            tensor2(z, [1, 5], &dev),
            tensor2(&u, [1, 2], &dev),
        ));
        dz.iter().zip(&wts).map(|(a, b)| a * b).sum()
    };
    let z = tensor2(&z0, [1, 5], &ad).require_grad();
    let dz = derivative(&parts_ad, &emb, z.clone(), tensor2(&u, [1, 2], &ad));
    let grads = dz.mul(tensor2(&wts, [1, 5], &ad)).sum().backward();
    assert_close(
        "d(dz)/dz",
        &host(z.grad(&grads).unwrap()),
        &fd(&f, &z0, 1e-6),
        1e-5,
    );
}

#[test]
fn von_mises_kl_gradient_matches_finite_differences() {
    let dev = device();
    let ad = dev.clone().autodiff();
    let ks = [1.0, 2.5, 3.7, 3.8, 12.0, 200.0];
    let k = tensor2(&ks, [6, 1], &ad).require_grad();
    let grads = kl_vm_uniform(k.clone()).sum().backward();
    let got = host(k.grad(&grads).unwrap());
    for (i, &kv) in ks.iter().enumerate() {
        let f = |x: &[f64]| host(kl_vm_uniform(tensor2(x, [1, 1], &dev)))[0];
        let want = fd(&f, &[kv], 1e-5)[0];
        assert!(
            (got[i] - want).abs() < 1e-5 * (1.0 + want.abs()),
            "kappa {kv}: {} vs {want}",
            got[i]
        );
        // Analytically dKL/dk = k A'(k), A' = 1 - A/k - A^2 (a consistency check
        // of the polynomial approximation, to its accuracy).
        let a = lagvae::model::distributions::log_i0_and_ratio_f64(kv).1;
        let exact = kv * (1.0 - a / kv - a * a);
        assert!(
            (got[i] - exact).abs() < 1e-3 * (1.0 + exact.abs()),
            "kappa {kv}: {} vs k A' {exact}",
            got[i]
        );
    }
}

#[test]
fn fused_squared_error_matches_the_plain_sampler_and_finite_differences() {
    use lagvae::model::spatial::sq_error_shared;
    let plain = device();
    let ad = plain.clone().autodiff();
    let (h, w, n) = (8, 8, 3);
    let mut rng = common::rng(31);
    let (content, poses) = random_sampler_inputs(&mut rng, h * w, n, (1.0, 1.0 + 1e-9));
    let target: Vec<f64> = (0..n * h * w).map(|_| rng.random_range(0.0..1.0)).collect();
    // Unequal weights (an exact recomputation in the backward) and equal
    // ones (a mean over the batch: the saved gradient sum).
    for wts in [[0.5, -1.0, 2.0], [0.25; 3]] {
        // sum_n wts[n] * ||sample_n - target_n||^2, fused or through the plain sampler.
        let loss = |c: Tensor<1>, pt: Tensor<2>, fused: bool| -> Tensor<1> {
            let dev = c.device();
            let pose = Pose::from_packed(pt.clone());
            let t = tensor2(&target, [n, h * w], &dev);
            let per = if fused {
                sq_error_shared(c, &pose, t, h, w)
            } else {
                sample_shared_generic(c, &pose, h, w)
                    .sub(t)
                    .powi_scalar(2)
                    .sum_dim(1)
                    .reshape([n])
            };
            per.mul(Tensor::<1>::from_data(
                TensorData::new(wts.to_vec(), [n]),
                &dev,
            ))
            .sum()
        };
        let on = |c: &[f64], p: &[f64], dev: &Device| {
            (
                Tensor::<1>::from_data(TensorData::new(c.to_vec(), [h * w]), dev),
                tensor2(p, [n, 4], dev),
            )
        };
        let (c, p) = on(&content, &poses, &plain);
        let fused_value = host(loss(c.clone(), p.clone(), true))[0];
        let plain_value = host(loss(c, p, false))[0];
        assert!((fused_value - plain_value).abs() < 1e-10 * (1.0 + plain_value.abs()));
        let (c, p) = on(&content, &poses, &ad);
        let (c, p) = (c.require_grad(), p.require_grad());
        let grads = loss(c.clone(), p.clone(), true).backward();
        let f_c = |x: &[f64]| {
            let (c, p) = on(x, &poses, &plain);
            host(loss(c, p, true))[0]
        };
        let f_p = |x: &[f64]| {
            let (c, p) = on(&content, x, &plain);
            host(loss(c, p, true))[0]
        };
        assert_close(
            &format!("sq-error d/dcontent, weights {wts:?}"),
            &host(c.grad(&grads).unwrap()),
            &fd(&f_c, &content, 1e-6),
            1e-6,
        );
        assert_close(
            &format!("sq-error d/dpose, weights {wts:?}"),
            &host(p.grad(&grads).unwrap()),
            &fd(&f_p, &poses, 1e-7),
            1e-5,
        );
    }
}

#[test]
fn the_sparse_input_first_layer_equals_the_dense_one_in_value_and_gradient() {
    use lagvae::model::kernels::linear::linear_of_data;
    let ad = device().autodiff();
    let mut rng = common::rng(33);
    let (n, d, h) = (37, 50, 19);
    // Frames: mostly zeros, some full and some partial intensities.
    let x: Vec<f64> = (0..n * d)
        .map(|_| match rng.random_range(0..10) {
            0 => 1.0,
            1 => rng.random_range(0.0..1.0),
            _ => 0.0,
        })
        .collect();
    let w: Vec<f64> = (0..d * h).map(|_| rng.random_range(-1.0..1.0)).collect();
    let b: Vec<f64> = (0..h).map(|_| rng.random_range(-1.0..1.0)).collect();
    let weights: Vec<f64> = (0..n * h).map(|_| rng.random_range(-1.0..1.0)).collect();
    let run = |sparse: bool| {
        let xt = tensor2(&x, [n, d], &ad);
        let wt = tensor2(&w, [d, h], &ad).require_grad();
        let bt = Tensor::<1>::from_data(TensorData::new(b.clone(), [h]), &ad).require_grad();
        let y = if sparse {
            linear_of_data(xt, wt.clone(), bt.clone())
        } else {
            xt.matmul(wt.clone()).add(bt.clone().unsqueeze::<2>())
        };
        let loss = y.clone().mul(tensor2(&weights, [n, h], &ad)).sum();
        let grads = loss.backward();
        (
            host(y),
            host(wt.grad(&grads).unwrap()),
            host(bt.grad(&grads).unwrap()),
        )
    };
    let (ys, ws, bs) = run(true);
    let (yd, wd, bd) = run(false);
    assert_close("y", &ys, &yd, 1e-12);
    assert_close("dW", &ws, &wd, 1e-12);
    assert_close("db", &bs, &bd, 1e-12);
}

#[test]
fn attention_window_pose_gradients_need_no_content_gradient() {
    // Frames under a window are data: the backward then skips the content
    // gradient, and the pose gradient must not change.
    let ad = device().autodiff();
    let (h, w, n) = (8, 8, 4);
    let mut rng = common::rng(34);
    let (_, poses) = random_sampler_inputs(&mut rng, h * w, n, (0.8, 1.2));
    let images: Vec<f64> = (0..n * h * w).map(|_| rng.random_range(0.0..1.0)).collect();
    let weights: Vec<f64> = (0..n * h * w)
        .map(|_| rng.random_range(-1.0..1.0))
        .collect();
    let pose_grad = |track_content: bool| {
        let mut c = tensor2(&images, [n, h * w], &ad);
        if track_content {
            c = c.require_grad();
        }
        let p = tensor2(&poses, [n, 4], &ad).require_grad();
        let pose = Pose::from_packed(p.clone());
        let loss = sample_each(c, &pose, h, w)
            .mul(tensor2(&weights, [n, h * w], &ad))
            .sum();
        host(p.grad(&loss.backward()).unwrap())
    };
    assert_close("pose gradient", &pose_grad(false), &pose_grad(true), 1e-12);
}

#[test]
fn the_windowed_first_layer_equals_window_then_dense_layer() {
    use lagvae::model::kernels::linear::window_linear_of_data;
    let ad = device().autodiff();
    let (h, w, n, hidden) = (8, 8, 5, 7);
    let mut rng = common::rng(35);
    let (_, poses) = random_sampler_inputs(&mut rng, h * w, n, (1.0, 1.0 + 1e-12));
    // Sparse frames with flat patches, as rendered rods.
    let images: Vec<f64> = (0..n * h * w)
        .map(|i| {
            if (i / 3) % 4 == 0 {
                1.0
            } else if i % 7 == 0 {
                0.5
            } else {
                0.0
            }
        })
        .collect();
    let wt: Vec<f64> = (0..h * w * hidden)
        .map(|_| rng.random_range(-1.0..1.0))
        .collect();
    let b: Vec<f64> = (0..hidden).map(|_| rng.random_range(-1.0..1.0)).collect();
    let weights: Vec<f64> = (0..n * hidden)
        .map(|_| rng.random_range(-1.0..1.0))
        .collect();
    let run = |fused: bool| {
        let im = tensor2(&images, [n, h * w], &ad);
        let p = tensor2(&poses, [n, 4], &ad).require_grad();
        let wv = tensor2(&wt, [h * w, hidden], &ad).require_grad();
        let bv = Tensor::<1>::from_data(TensorData::new(b.clone(), [hidden]), &ad).require_grad();
        let pose = Pose::from_packed(p.clone());
        let y = if fused {
            window_linear_of_data(im, p.clone(), wv.clone(), bv.clone(), (h, w))
        } else {
            sample_each_generic(im, &pose, h, w)
                .matmul(wv.clone())
                .add(bv.clone().unsqueeze::<2>())
        };
        let grads = y
            .clone()
            .mul(tensor2(&weights, [n, hidden], &ad))
            .sum()
            .backward();
        (
            host(y),
            host(p.grad(&grads).unwrap()),
            host(wv.grad(&grads).unwrap()),
            host(bv.grad(&grads).unwrap()),
        )
    };
    let (a, b_) = (run(true), run(false));
    assert_close("y", &a.0, &b_.0, 1e-10);
    assert_close("d pose", &a.1, &b_.1, 1e-9);
    assert_close("dW", &a.2, &b_.2, 1e-10);
    assert_close("db", &a.3, &b_.3, 1e-10);
}

/// burn's own conv2d (stride 1, padding k / 2) on the same inputs.
fn burn_conv(x: Tensor<4>, w: Tensor<4>, b: Tensor<1>, relu: bool) -> Tensor<4> {
    use burn::tensor::module::conv2d;
    use burn::tensor::ops::ConvOptions;
    let k = w.dims()[2];
    let p = k / 2;
    let y = conv2d(x, w, Some(b), ConvOptions::new([1, 1], [p, p], [1, 1], 1));
    if relu {
        burn::tensor::activation::relu(y)
    } else {
        y
    }
}

fn tensor4(v: &[f64], shape: [usize; 4], dev: &Device) -> Tensor<4> {
    Tensor::<4>::from_data(TensorData::new(v.to_vec(), shape), dev)
}

#[test]
fn fused_convolutions_equal_burns_and_finite_differences() {
    use lagvae::model::kernels::conv::conv_same;
    let ad = device().autodiff();
    let mut rng = common::rng(41);
    // Odd sizes, batch 1 (one image, gemm's own threads) and batch 9 (images
    // in parallel), 3x3, 5x5 (wider than some images) and 1x1 kernels, with and without the ReLU, and a
    // data input (no input gradient) as the U-Net's first layer has.
    let cases = [
        (1, 3, 5, 7, 5, 3, true, true),
        (9, 4, 2, 5, 6, 3, false, true),
        (2, 3, 4, 3, 1, 3, true, false),
        (9, 6, 3, 4, 4, 1, false, true),
        (1, 2, 3, 1, 1, 3, true, true),
        (2, 2, 3, 6, 7, 5, true, true),
        (3, 1, 2, 2, 3, 5, false, true),
        // 8 and more output channels take the transposed weight gradient.
        (3, 2, 8, 4, 5, 3, true, true),
        (9, 3, 16, 3, 3, 3, true, false),
    ];
    for (n, ci, co, h, w, k, relu, track_x) in cases {
        let x: Vec<f64> = (0..n * ci * h * w)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        let wt: Vec<f64> = (0..co * ci * k * k)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        let b: Vec<f64> = (0..co).map(|_| rng.random_range(-0.5..0.5)).collect();
        let weights: Vec<f64> = (0..n * co * h * w)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        let loss_of = |x: Tensor<4>, wv: Tensor<4>, bv: Tensor<1>, fused: bool, dev: &Device| {
            let y = if fused {
                conv_same(x, wv, bv, relu)
            } else {
                burn_conv(x, wv, bv, relu)
            };
            (
                y.clone(),
                y.mul(tensor4(&weights, [n, co, h, w], dev)).sum(),
            )
        };
        let run = |fused: bool| {
            let mut xv = tensor4(&x, [n, ci, h, w], &ad);
            if track_x {
                xv = xv.require_grad();
            }
            let wv = tensor4(&wt, [co, ci, k, k], &ad).require_grad();
            let bv = Tensor::<1>::from_data(TensorData::new(b.clone(), [co]), &ad).require_grad();
            let (y, loss) = loss_of(xv.clone(), wv.clone(), bv.clone(), fused, &ad);
            let grads = loss.backward();
            (
                host(y),
                xv.grad(&grads).map(host),
                host(wv.grad(&grads).unwrap()),
                host(bv.grad(&grads).unwrap()),
            )
        };
        let what = format!("n {n} c {ci}->{co} {h}x{w} k {k} relu {relu}");
        let (f, r) = (run(true), run(false));
        assert_close(&format!("{what}: y"), &f.0, &r.0, 1e-12);
        assert_eq!(f.1.is_some(), track_x, "{what}: dx only when x is tracked");
        if let (Some(a), Some(b_)) = (&f.1, &r.1) {
            assert_close(&format!("{what}: dx"), a, b_, 1e-12);
        }
        assert_close(&format!("{what}: dW"), &f.2, &r.2, 1e-12);
        assert_close(&format!("{what}: db"), &f.3, &r.3, 1e-12);
        // Finite differences of the fused op itself (plain f64 device).
        let dev = device();
        let loss_at = |xs: &[f64], ws: &[f64], bs: &[f64]| {
            let (_, l) = loss_of(
                tensor4(xs, [n, ci, h, w], &dev),
                tensor4(ws, [co, ci, k, k], &dev),
                Tensor::<1>::from_data(TensorData::new(bs.to_vec(), [co]), &dev),
                true,
                &dev,
            );
            host(l)[0]
        };
        let step = 1e-6;
        assert_close(
            &format!("{what}: dW vs fd"),
            &f.2,
            &fd(&|v| loss_at(&x, v, &b), &wt, step),
            1e-6,
        );
        assert_close(
            &format!("{what}: db vs fd"),
            &f.3,
            &fd(&|v| loss_at(&x, &wt, v), &b, step),
            1e-6,
        );
        if let Some(dx) = &f.1 {
            assert_close(
                &format!("{what}: dx vs fd"),
                dx,
                &fd(&|v| loss_at(v, &wt, &b), &x, step),
                1e-6,
            );
        }
    }
}

#[test]
fn fused_convolution_falls_back_to_burns_for_shapes_it_does_not_handle() {
    use burn::nn::conv::Conv2dConfig;
    use burn::nn::PaddingConfig2d;
    use lagvae::model::kernels::conv::handles;
    let dev = device();
    let same = |k: usize| {
        Conv2dConfig::new([2, 3], [k, k])
            .with_padding(PaddingConfig2d::Same)
            .init(&dev)
    };
    assert!(handles(&same(3)));
    assert!(handles(&same(1)));
    assert!(handles(&same(5)));
    assert!(!handles(&same(2)), "even kernels pad asymmetrically");
    assert!(!handles(
        &Conv2dConfig::new([2, 3], [3, 3])
            .with_padding(PaddingConfig2d::Same)
            .with_stride([2, 2])
            .init(&dev)
    ));
    assert!(!handles(&Conv2dConfig::new([2, 3], [3, 3]).init(&dev)));
    assert!(!handles(
        &Conv2dConfig::new([2, 3], [3, 3])
            .with_padding(PaddingConfig2d::Same)
            .with_bias(false)
            .init(&dev)
    ));
    assert!(!handles(
        &Conv2dConfig::new([2, 4], [3, 3])
            .with_padding(PaddingConfig2d::Same)
            .with_groups(2)
            .init(&dev)
    ));
}

#[test]
fn the_masked_head_layer_equals_mask_times_frame_then_dense_layer() {
    use lagvae::model::kernels::linear::masked_linear;
    let ad = device().autodiff();
    let mut rng = common::rng(42);
    let (n, c, hw, hidden) = (11, 3, 13, 6);
    let x: Vec<f64> = (0..n * c * hw)
        .map(|_| match rng.random_range(0..8) {
            0 => 1.0,
            1 => rng.random_range(0.0..1.0),
            _ => 0.0,
        })
        .collect();
    let m: Vec<f64> = (0..n * hw).map(|_| rng.random_range(0.0..1.0)).collect();
    let w: Vec<f64> = (0..c * hw * hidden)
        .map(|_| rng.random_range(-1.0..1.0))
        .collect();
    let b: Vec<f64> = (0..hidden).map(|_| rng.random_range(-1.0..1.0)).collect();
    let weights: Vec<f64> = (0..n * hidden)
        .map(|_| rng.random_range(-1.0..1.0))
        .collect();
    let run = |fused: bool, dev: &Device, ms: &[f64]| {
        let track = |t: Tensor<2>| {
            if dev.is_autodiff() {
                t.require_grad()
            } else {
                t
            }
        };
        let xt = tensor2(&x, [n, c * hw], dev);
        let mt = track(tensor2(ms, [n, hw], dev));
        let wt = track(tensor2(&w, [c * hw, hidden], dev));
        let bt = Tensor::<1>::from_data(TensorData::new(b.clone(), [hidden]), dev);
        let bt = if dev.is_autodiff() {
            bt.require_grad()
        } else {
            bt
        };
        let y = if fused {
            masked_linear(xt, mt.clone(), wt.clone(), bt.clone())
        } else {
            xt.reshape([n, c, hw])
                .mul(mt.clone().reshape([n, 1, hw]))
                .reshape([n, c * hw])
                .matmul(wt.clone())
                .add(bt.clone().unsqueeze::<2>())
        };
        let loss = y.clone().mul(tensor2(&weights, [n, hidden], dev)).sum();
        (y, loss, mt, wt, bt)
    };
    let grads_of = |fused: bool| {
        let (y, loss, mt, wt, bt) = run(fused, &ad, &m);
        let g = loss.backward();
        (
            host(y),
            host(mt.grad(&g).unwrap()),
            host(wt.grad(&g).unwrap()),
            host(bt.grad(&g).unwrap()),
        )
    };
    let (f, d) = (grads_of(true), grads_of(false));
    assert_close("y", &f.0, &d.0, 1e-12);
    assert_close("dm", &f.1, &d.1, 1e-12);
    assert_close("dW", &f.2, &d.2, 1e-12);
    assert_close("db", &f.3, &d.3, 1e-12);
    let plain = device();
    let loss_at = |ms: &[f64]| host(run(true, &plain, ms).1)[0];
    assert_close("dm vs fd", &f.1, &fd(&loss_at, &m, 1e-6), 1e-6);
}

#[test]
fn the_translation_kernel_equals_the_spatial_transformer_and_finite_differences() {
    use lagvae::model::kernels::translate::translate;
    let ad = device().autodiff();
    let mut rng = common::rng(43);
    let (h, w) = (6, 7);
    let content: Vec<f64> = (0..h * w).map(|_| rng.random_range(0.0..1.0)).collect();
    // Shifts inside, across the edges, exactly on pixel steps, and far off.
    let mut shifts: Vec<f64> = (0..12).map(|_| rng.random_range(-1.4..1.4)).collect();
    // Off in one axis only (a diverged rollout's): nothing drawn.
    shifts.extend([0.0, 0.0, 2.0 / 7.0, -1.0 / 3.0, 3.0, -3.0, -1.1, 0.9]);
    shifts.extend([-12.0, 0.1, 0.2, 15.0, 40.0, -0.3, -0.4, -25.0]);
    let n = shifts.len() / 2;
    let weights: Vec<f64> = (0..n * h * w)
        .map(|_| rng.random_range(-1.0..1.0))
        .collect();
    let run = |fused: bool, dev: &Device, c: &[f64], s: &[f64]| {
        let mut ct = Tensor::<1>::from_data(TensorData::new(c.to_vec(), [h * w]), dev);
        let mut st = tensor2(s, [n, 2], dev);
        if dev.is_autodiff() {
            ct = ct.require_grad();
            st = st.require_grad();
        }
        let y = if fused {
            translate(ct.clone(), st.clone(), h, w)
        } else {
            let x = st.clone().narrow(1, 0, 1);
            let yv = st.clone().narrow(1, 1, 1);
            let pose = Pose::placing(x.ones_like(), x.zeros_like(), x, yv);
            // The general fused sampler (its grid in the tensors' float
            // type; the generic one builds it in f32).
            sample_shared(ct.clone(), &pose, h, w)
        };
        let loss = y.clone().mul(tensor2(&weights, [n, h * w], dev)).sum();
        (y, loss, ct, st)
    };
    let grads = |fused: bool| {
        let (y, loss, ct, st) = run(fused, &ad, &content, &shifts);
        let g = loss.backward();
        (
            host(y),
            host(ct.grad(&g).unwrap()),
            host(st.grad(&g).unwrap()),
        )
    };
    let (f, r) = (grads(true), grads(false));
    assert_close("y", &f.0, &r.0, 1e-12);
    assert_close("d content", &f.1, &r.1, 1e-11);
    // At shifts of whole pixels the bilinear sample has a kink, where the
    // two kernels may take the derivative from either side.
    let off_steps = |v: &[f64]| [&v[..12], &v[16..]].concat();
    assert_close("d shifts", &off_steps(&f.2), &off_steps(&r.2), 1e-10);
    let plain = device();
    let at_c = |c: &[f64]| host(run(true, &plain, c, &shifts).1)[0];
    let at_s = |s: &[f64]| host(run(true, &plain, &content, s).1)[0];
    assert_close("d content vs fd", &f.1, &fd(&at_c, &content, 1e-6), 1e-6);
    // Away from the pixel steps.
    let smooth: Vec<usize> = (0..12).chain(16..20).collect();
    let num = fd(&at_s, &shifts, 1e-7);
    for &i in &smooth {
        assert!(
            (f.2[i] - num[i]).abs() <= 1e-5 * (1.0 + num[i].abs()),
            "d shift[{i}]: {} vs {}",
            f.2[i],
            num[i]
        );
    }
}

#[test]
fn fused_convolutions_give_the_same_bits_on_any_thread_count() {
    use lagvae::model::kernels::conv::{
        forward_kernel, input_grad_kernel, weight_grad_kernel, ConvDims,
    };
    let mut rng = common::rng(44);
    for n in [1, 3, 9] {
        let d = ConvDims {
            n,
            c_in: 5,
            c_out: 8,
            h: 9,
            w: 11,
            k: 3,
        };
        let x: Vec<f32> = (0..n * 5 * 99)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        let wt: Vec<f32> = (0..8 * 5 * 9)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        let b: Vec<f32> = (0..8).map(|_| rng.random_range(-1.0..1.0)).collect();
        let g: Vec<f32> = (0..n * 8 * 99)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        let on = |threads: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| {
                    (
                        forward_kernel(&x, &wt, Some(&b), &d, true),
                        input_grad_kernel(&g, &wt, &d),
                        weight_grad_kernel(&x, &g, &d),
                    )
                })
        };
        assert_eq!(on(1), on(3), "n = {n}");
    }
}

/// The whole model's loss and gradients with the fused flex kernels against
/// the generic tensor ops (what a GPU runs), in f64: equal to `tol` of each
/// parameter's largest gradient.
fn fused_matches_generic(system: lagvae::system::SystemKind, variant: &str, tol: f64) {
    let cfg = common::variant_config(system, variant);
    let data = common::rendered_split(system);
    let ad = device().autodiff();
    let (lf, _, gf) = common::model_loss_and_grads(&cfg, &data, &ad);
    lagvae::model::use_fused_kernels(false);
    let (lg, _, gg) = common::model_loss_and_grads(&cfg, &data, &ad);
    lagvae::model::use_fused_kernels(true);
    for (k, (a, b)) in lf.iter().zip(&lg).enumerate() {
        assert!(
            (a - b).abs() <= 1e-9 * a.abs().max(1.0),
            "{system} {variant}: loss term {k}: fused {a} generic {b}"
        );
    }
    let (gaps, (p, worst)) = common::gradient_gaps(&gf, &gg);
    eprintln!("{system} {variant}: worst gradient gap {worst:.2e} (parameter {p})");
    for (p, g) in gaps.iter().enumerate() {
        assert!(
            *g <= tol,
            "{system} {variant}: parameter {p}: gradients differ by {g:.2e} of its largest; all: {:?}",
            gaps.iter().map(|g| format!("{g:.1e}")).collect::<Vec<_>>()
        );
    }
}

#[test]
fn the_fused_kernels_give_the_generic_gradients_of_the_whole_model() {
    use lagvae::system::SystemKind;
    for (system, variant) in [
        (SystemKind::Pendulum, "cavae"),
        (SystemKind::Cartpole, "cavae"),
        (SystemKind::Acrobot, "cavae"),
        (SystemKind::Cartpole, "paig"),
    ] {
        // Measured: 1e-10 at most.
        fused_matches_generic(system, variant, 1e-8);
    }
}

/// A small Hamiltonian net on [q (2), p (2), u (1)], as HGN's.
fn hamiltonian_net(dev: &Device) -> lagvae::model::nets::Mlp {
    use lagvae::model::nets::{Act, Init, Mlp};
    Mlp::new(
        &[5, 16, 16, 1],
        Act::Tanh,
        false,
        Init::Orthogonal,
        &mut lagvae::model::init::InitRng::seeded(3),
        dev,
    )
}

#[test]
fn the_input_gradient_of_a_scalar_net_is_autodiffs_and_trains_through() {
    // HGN's flow needs dH/d(q, p) inside the graph: the net's backward
    // written as tensor ops (burn has no double backward).
    use lagvae::model::hgn::hamiltonian_flow;
    let dev = device();
    let ad = dev.clone().autodiff();
    let net = hamiltonian_net(&dev);
    let x0 = [0.4, -1.1, 0.3, 0.8, -0.5];
    let (_, grad) = net.forward_input_grad(tensor2(&x0, [1, 5], &dev));
    let net_ad = net.clone().fork(&ad);
    let x = tensor2(&x0, [1, 5], &ad).require_grad();
    let grads = net_ad.forward(x.clone()).sum().backward();
    assert_close(
        "dH/dx vs autodiff",
        &host(grad),
        &host(x.grad(&grads).unwrap()),
        1e-9,
    );
    // Second order: a loss of the flow differentiated through it, against
    // finite differences of the flow.
    let (z0, u) = ([0.4, -1.1, 0.3, 0.8], [-0.5]);
    let wts = [0.3, -0.2, 0.5, 1.0];
    let f = |z: &[f64]| -> f64 {
        let dz = host(hamiltonian_flow(
            &net,
            tensor2(z, [1, 4], &dev),
            tensor2(&u, [1, 1], &dev),
        ));
        dz.iter().zip(&wts).map(|(a, b)| a * b).sum()
    };
    let z = tensor2(&z0, [1, 4], &ad).require_grad();
    let dz = hamiltonian_flow(&net_ad, z.clone(), tensor2(&u, [1, 1], &ad));
    let grads = dz.mul(tensor2(&wts, [1, 4], &ad)).sum().backward();
    assert_close(
        "d(flow)/dz",
        &host(z.grad(&grads).unwrap()),
        &fd(&f, &z0, 1e-6),
        1e-6,
    );
}
