//! The two-degree-of-freedom systems: the Lagrangian layer on the true
//! cartpole and acrobot, the attention windows on rendered frames, the
//! model's layout checks, and short trainings.
mod common;

use burn::tensor::{Device, Tensor, TensorData};
use lagvae::model::cavae::attention_window;
use lagvae::model::lagrangian::derivative;
use lagvae::model::true_parts::TrueParts;
use lagvae::physics::ClosedForm;
use lagvae::sim::truth::TrueModel;
use lagvae::sim::{FrameRenderer, Simulator};
use lagvae::system::{Anchor, CoordKind, ObjectSpec, SystemKind, SystemSpec};
use rand::Rng;

fn device() -> Device {
    Device::flex()
}

fn host<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.try_into_vec_as::<f32>().unwrap()
}

/// Latent [e(q), qdot] rows of true states.
fn latent(spec: &SystemSpec, states: &[Vec<f64>]) -> Tensor<2> {
    let n = spec.nq();
    let mut v = Vec::new();
    for s in states {
        for (j, c) in spec.coordinates.iter().enumerate() {
            match c.kind {
                CoordKind::Angle => v.extend([s[j].cos() as f32, s[j].sin() as f32]),
                CoordKind::Position => v.push(s[j] as f32),
            }
        }
        v.extend(s[n..].iter().map(|&x| x as f32));
    }
    let width = v.len() / states.len();
    Tensor::<2>::from_data(TensorData::new(v, [states.len(), width]), &device())
}

#[test]
fn the_lagrangian_layer_on_the_true_parts_gives_the_simulators_accelerations() {
    let mut rng = common::rng(40);
    for kind in [SystemKind::Cartpole, SystemKind::Acrobot] {
        let spec = kind.spec();
        let parts = TrueParts::new(kind).unwrap();
        let truth = ClosedForm::new(kind).unwrap();
        let mut sim = Simulator::new(spec).unwrap();
        let b = 64;
        let states: Vec<Vec<f64>> = (0..b)
            .map(|_| common::uniform(&mut rng, spec.state_dim(), 3.0))
            .collect();
        let us: Vec<Vec<f64>> = (0..b)
            .map(|_| common::uniform(&mut rng, spec.control_dim(), 5.0))
            .collect();
        let u = Tensor::<2>::from_data(
            TensorData::new(
                us.iter().flatten().map(|&x| x as f32).collect::<Vec<_>>(),
                [b, spec.control_dim()],
            ),
            &device(),
        );
        let dz = host(derivative(
            &parts,
            parts.embedding(),
            latent(spec, &states),
            u,
        ));
        let width = dz.len() / b;
        let n = spec.nq();
        for (i, (s, u)) in states.iter().zip(&us).enumerate() {
            sim.set(s, u).unwrap();
            let mujoco = sim.acceleration();
            let closed = truth.acceleration(s, u);
            for j in 0..n {
                let got = dz[i * width + width - n + j] as f64;
                let tol = 1e-3 * (1.0 + mujoco[j].abs());
                assert!(
                    (got - mujoco[j]).abs() < tol && (got - closed[j]).abs() < tol,
                    "{kind} state {s:?} u {u:?}: qdd[{j}] layer {got}, MuJoCo {}, closed form {}",
                    mujoco[j],
                    closed[j]
                );
            }
        }
    }
}

/// One channel of a rendered frame at state q (zero velocities), as [1, H*W].
fn channel(kind: SystemKind, q: &[f64], ch: usize) -> Vec<f32> {
    let spec = kind.spec();
    let mut sim = Simulator::new(spec).unwrap();
    let mut r = FrameRenderer::new(&sim).unwrap();
    let mut s = q.to_vec();
    s.resize(spec.state_dim(), 0.0);
    let f = r.render_state(&mut sim, &s).unwrap();
    let hw = spec.image.height * spec.image.width;
    f[ch * hw..(ch + 1) * hw]
        .iter()
        .map(|&v| v as f32 / 255.0)
        .collect()
}

fn crop(kind: SystemKind, img: &[f32], x: f64, y: f64) -> Vec<f32> {
    let spec = kind.spec();
    let (h, w) = (spec.image.height, spec.image.width);
    let t = |v: f64| Tensor::<2>::from_data(TensorData::new(vec![v as f32], [1, 1]), &device());
    let c = Tensor::<2>::from_data(TensorData::new(img.to_vec(), [1, h * w]), &device());
    host(attention_window(c, t(x), t(y), h, w))
}

/// Intensity-weighted centroid in pixels (column, row).
fn centroid(img: &[f32], w: usize) -> (f64, f64) {
    let (mut sx, mut sy, mut n) = (0.0, 0.0, 0.0);
    for (i, &v) in img.iter().enumerate() {
        let v = v as f64;
        sx += v * (i % w) as f64;
        sy += v * (i / w) as f64;
        n += v;
    }
    assert!(n > 0.0, "empty image");
    (sx / n, sy / n)
}

#[test]
fn attention_windows_centre_the_pole_on_its_cart_and_link_2_on_the_elbow() {
    // Cartpole: 64 px over 4.8 m. Moving the window by a whole number of
    // pixels is exact: the crop equals the pole drawn with the cart at 0.
    let (kind, w) = (SystemKind::Cartpole, 64);
    let px_m = 4.8 / 64.0;
    for (px, phi) in [(12.0, 0.4), (-17.0, -2.5), (5.0, 3.0)] {
        let r = px * px_m;
        let got = crop(kind, &channel(kind, &[r, phi], 1), r / 2.4, 0.0);
        let want = channel(kind, &[0.0, phi], 1);
        let diff = got
            .iter()
            .zip(&want)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f32::max);
        assert!(
            diff < 1e-4,
            "cart at {r} m, phi {phi}: crop differs from the centred pole by {diff}"
        );
    }
    // Any offset: the window moves the pole's centroid by exactly the anchor
    // (bilinear shifts keep centroids), and what it centres is the cart:
    // the pole's centre sits 0.7 m from the window centre along phi.
    // Carts within 1 m of the centre, so the 1.4 m pole stays in view.
    let mut rng = common::rng(41);
    for _ in 0..10 {
        let (r, phi) = (rng.random_range(-0.95..0.95), rng.random_range(-3.1..3.1));
        let img = channel(kind, &[r, phi], 1);
        let before = centroid(&img, w);
        let got = centroid(&crop(kind, &img, r / 2.4, 0.0), w);
        let shift = r / 2.4 * 32.0;
        assert!(
            (got.0 - (before.0 - shift)).abs() < 0.02 && (got.1 - before.1).abs() < 0.02,
            "cart at {r:.3}: the window moved the centroid from {before:?} to {got:?}, not by {shift:.3} px"
        );
        let centre = (31.5 + 0.7 * phi.sin() / px_m, 31.5 - 0.7 * phi.cos() / px_m);
        let err = ((got.0 - centre.0).powi(2) + (got.1 - centre.1).powi(2)).sqrt();
        assert!(
            err < 1.0,
            "cart at {r:.3}, phi {phi:.3}: pole centre {got:?}, expected {centre:?}"
        );
    }
    // Acrobot: link 2's window at the true elbow l1 (sin phi1, cos phi1)
    // (1 m of a 2.2 m half-view) puts the elbow in the centre: link 2's
    // centre is 0.5 m from it along the absolute angle phi1 + phi2.
    let kind = SystemKind::Acrobot;
    let px_m = 4.4 / 64.0;
    for _ in 0..10 {
        let (p1, p2) = (rng.random_range(-3.1..3.1), rng.random_range(-3.1..3.1));
        let l = 1.0 / 2.2;
        let (ax, ay) = (l * f64::sin(p1), l * f64::cos(p1));
        let img = channel(kind, &[p1, p2], 1);
        let before = centroid(&img, w);
        let got = centroid(&crop(kind, &img, ax, ay), w);
        assert!(
            (got.0 - (before.0 - ax * 32.0)).abs() < 0.02
                && (got.1 - (before.1 - ay * 32.0)).abs() < 0.02,
            "acrobot at ({p1:.3}, {p2:.3}): the window moved link 2 from {before:?} to {got:?}"
        );
        let psi = p1 + p2;
        let centre = (31.5 + 0.5 * psi.sin() / px_m, 31.5 + 0.5 * psi.cos() / px_m);
        let err = ((got.0 - centre.0).powi(2) + (got.1 - centre.1).powi(2)).sqrt();
        assert!(err < 1.0, "acrobot at ({p1:.3}, {p2:.3}): link-2 centre {got:?}, expected {centre:?} ({err:.2} px)");
    }
}

#[test]
fn every_system_has_a_buildable_layout_and_bad_layouts_are_named() {
    for kind in SystemKind::ALL {
        kind.spec()
            .check_objects()
            .unwrap_or_else(|e| panic!("{kind}: {e}"));
    }
    let base = SystemKind::Acrobot.spec();
    let with = |objects: Vec<ObjectSpec>| SystemSpec {
        objects: Box::leak(objects.into_boxed_slice()),
        ..*base
    };
    let (o1, o2) = (base.objects[0], base.objects[1]);
    // Link 2 before the link it hangs from.
    let e = with(vec![o2, o1]).check_objects().unwrap_err();
    assert!(e.contains("link2") && e.contains("earlier object"), "{e}");
    // Two objects for one coordinate.
    let e = with(vec![
        o1,
        ObjectSpec {
            coordinate: 0,
            anchor: Anchor::Centre,
            ..o2
        },
    ])
    .check_objects()
    .unwrap_err();
    assert!(e.contains("coordinate 0"), "{e}");
    // A channel the image does not have.
    let e = with(vec![o1, ObjectSpec { channel: 5, ..o2 }])
        .check_objects()
        .unwrap_err();
    assert!(e.contains("channel 5"), "{e}");
    // A pole hanging from an angle, as if it were a cart.
    let e = with(vec![
        o1,
        ObjectSpec {
            anchor: Anchor::Track(0),
            ..o2
        },
    ])
    .check_objects()
    .unwrap_err();
    assert!(e.contains("Position"), "{e}");
}

#[test]
fn short_trainings_lower_the_loss_of_both_systems() {
    use lagvae::run::config::Config;
    use lagvae::{run::RunDir, train::train};
    let dir = tempfile::tempdir().unwrap();
    for kind in [SystemKind::Cartpole, SystemKind::Acrobot] {
        let data_dir = common::tiny_dataset(&dir.path().join(kind.name()), kind, 8, 20, 6);
        let epochs = 8;
        let sets = [
            format!("data={}", data_dir.display()),
            format!("train.epochs={epochs}"),
            "train.batch=64".into(),
            "model.encoder_hidden=32".into(),
            "model.content_hidden=32".into(),
            "model.dynamics_hidden.mass=16".into(),
            "model.dynamics_hidden.potential=16".into(),
            "model.dynamics_hidden.input=16".into(),
        ];
        let path = format!("configs/{}/cavae.yaml", kind.name());
        let cfg = Config::load(std::path::Path::new(&path), &sets).unwrap();
        let run = RunDir::new(dir.path().join(format!("run-{kind}")));
        let mut losses = Vec::new();
        let state = train(&cfg, &run, false, &mut |s| losses.push((s.epoch, s.loss))).unwrap();
        assert_eq!(state.epoch, epochs as u64);
        let mean = |e: u64| {
            let v: Vec<f64> = losses
                .iter()
                .filter(|(x, _)| *x == e)
                .map(|(_, l)| *l)
                .collect();
            v.iter().sum::<f64>() / v.len() as f64
        };
        let (first, last) = (mean(0), mean(epochs as u64 - 1));
        eprintln!("{kind}: loss {first:.2} -> {last:.2}");
        assert!(
            last.is_finite() && last < 0.7 * first,
            "{kind}: loss {first:.2} -> {last:.2}"
        );
        // The trained run evaluates end to end: finite MSE, a fit per coordinate.
        let report = lagvae::eval::evaluate(&run, None).unwrap();
        assert!(report.test_mse.is_finite() && report.test_mse > 0.0);
        // The breakdown splits exactly that error: its frames average to it,
        // its channels sum to it, and the channel no object is drawn in
        // (blue) has none.
        let b = report.test_breakdown.as_ref().expect("a breakdown");
        assert_eq!((b.by_frame.len(), b.by_channel.len()), (5, 3));
        let frames = b.by_frame.iter().sum::<f64>() / 5.0;
        assert!((frames - report.test_mse).abs() < 1e-9 * report.test_mse.max(1.0));
        assert!((b.total() - report.test_mse).abs() < 1e-12);
        assert!(b.by_channel[0] > 0.0 && b.by_channel[1] > 0.0);
        assert_eq!(b.by_channel[2], 0.0, "{kind}: nothing is drawn in blue");
        // `lagvae eval --integrator euler --out F` rolls out with Euler and
        // leaves RUN/eval.json alone; frame 1 is then the encoding of frame 1
        // itself, so only the later frames differ from RK4's.
        let before = std::fs::read(run.root.join("eval.json")).ok();
        let out = dir.path().join(format!("eval-euler-{kind}.json"));
        let status = std::process::Command::new(env!("CARGO_BIN_EXE_lagvae"))
            .arg("eval")
            .arg(&run.root)
            .args(["--integrator", "euler", "--out"])
            .arg(&out)
            .output()
            .unwrap();
        assert!(
            status.status.success(),
            "{}",
            String::from_utf8_lossy(&status.stderr)
        );
        let euler: lagvae::eval::EvalReport =
            serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
        assert_eq!(
            euler.integrator,
            lagvae::model::integrate::Integrator::Euler
        );
        assert_eq!(std::fs::read(run.root.join("eval.json")).ok(), before);
        let e = euler.test_breakdown.unwrap();
        assert!((e.by_frame[0] - b.by_frame[0]).abs() < 1e-6 * b.by_frame[0]);
        assert!(
            e.by_frame[4] != b.by_frame[4],
            "{kind}: Euler rolled out like RK4"
        );
        // The learned-nothing reference depends on the data only.
        let nothing = report.reference.expect("a reference");
        let e_nothing = euler.reference.expect("a reference");
        // (to a JSON round trip's last digit)
        let near =
            |a: (f64, f64), b: (f64, f64)| (a.0 - b.0).abs() < 1e-12 && (a.1 - b.1).abs() < 1e-12;
        assert!(
            near(e_nothing.black, nothing.black) && near(e_nothing.mean_frame, nothing.mean_frame)
        );
        assert!(nothing.black.0 > nothing.mean_frame.0 && nothing.mean_frame.0 > 0.0);
        assert_eq!(report.coordinates.len(), 2);
        assert_eq!(report.link_length_m.is_some(), kind == SystemKind::Acrobot);
    }
}

#[test]
fn the_content_end_elbow_is_twice_the_centroid_of_what_link_1_draws() {
    use burn::tensor::{Tensor, TensorData};
    let dev = lagvae::run::eval_device();
    let cfg =
        lagvae::run::config::Config::load(std::path::Path::new("configs/acrobot/cavae.yaml"), &[])
            .unwrap();
    assert_eq!(cfg.model.elbow, lagvae::model::Elbow::ContentEnd);
    let model = lagvae::run::new_model(&cfg, &dev).unwrap();
    // Link 1 at the identity pose draws its content image in channel 0.
    let z = Tensor::<2>::from_data(
        TensorData::new(vec![1.0f32, 0.0, 1.0, 0.0, 0.0, 0.0], [1, 6]),
        &dev,
    );
    let img: Vec<f32> = model.decode(z).try_into_vec_as::<f32>().unwrap();
    let (mut m, mut sx, mut sy) = (0.0f64, 0.0f64, 0.0f64);
    for i in 0..64 {
        for j in 0..64 {
            let v = img[i * 64 + j].max(0.0) as f64;
            let (x, y) = (
                (2 * j + 1) as f64 / 64.0 - 1.0,
                (2 * i + 1) as f64 / 64.0 - 1.0,
            );
            m += v;
            sx += v * x;
            sy += v * y;
        }
    }
    let a: Vec<f32> = model
        .link_point()
        .unwrap()
        .try_into_vec_as::<f32>()
        .unwrap();
    let expect = [2.0 * sx / m, 2.0 * sy / m];
    for k in 0..2 {
        assert!(
            (a[k] as f64 - expect[k]).abs() < 1e-3,
            "{a:?} vs {expect:?}"
        );
    }
    // Without content images (tradDecoder) the elbow must be a learned point.
    let e = lagvae::run::config::Config::load(
        std::path::Path::new("configs/acrobot/cavae.yaml"),
        &["model.decoder=mlp".into()],
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("model.elbow"), "{e}");
}

/// The true cartpole seen through a learned-looking frame: r halved, phi
/// mirrored and shifted (q = J q_l + c, J = diag(2, -1), c = (0, 0.5)), so
/// its M and g are those of the learned coordinates (J^T M J, J^T g).
struct MirroredCartpole(TrueParts);

const J: [f32; 2] = [2.0, -1.0];
const SHIFT: f32 = 0.5;

impl lagvae::model::lagrangian::LagrangianParts for MirroredCartpole {
    fn mass_jvp(&self, e: Tensor<2>, t: Tensor<3>) -> (Tensor<3>, Tensor<4>) {
        let (m, dm) = self.0.mass_jvp(true_embedding(e), t);
        let jj = TensorData::new(
            vec![J[0] * J[0], J[0] * J[1], J[1] * J[0], J[1] * J[1]],
            [1, 2, 2],
        );
        (m.mul(Tensor::<3>::from_data(jj, &device())), dm)
    }
    fn potential_jvp(&self, e: Tensor<2>, t: Tensor<3>) -> (Tensor<2>, Tensor<3>) {
        self.0.potential_jvp(true_embedding(e), t)
    }
    fn input_matrix(&self, e: Tensor<2>) -> Tensor<3> {
        let rows = TensorData::new(vec![J[0], J[0], J[1], J[1]], [1, 2, 2]);
        self.0
            .input_matrix(true_embedding(e))
            .mul(Tensor::<3>::from_data(rows, &device()))
    }
}

/// (r_l, cos phi_l, sin phi_l) -> (2 r_l, cos(SHIFT - phi_l), sin(SHIFT - phi_l)).
fn true_embedding(e: Tensor<2>) -> Tensor<2> {
    let v = host(e);
    let phi = SHIFT - v[2].atan2(v[1]);
    Tensor::<2>::from_data(
        TensorData::new(vec![J[0] * v[0], phi.cos(), phi.sin()], [1, 3]),
        &device(),
    )
}

#[test]
fn the_forced_response_check_maps_learned_rows_to_true_coordinates() {
    use lagvae::eval::{input_response, CoordFit};
    let kind = SystemKind::Cartpole;
    let kinds = [CoordKind::Position, CoordKind::Angle];
    let emb = lagvae::model::lagrangian::Embedding::new(&kinds);
    let truth = TrueModel::new(kind).unwrap();
    let fit = CoordFit::exact;
    let close = |a: &[Vec<f64>], b: &[Vec<f64>]| {
        a.iter()
            .flatten()
            .zip(b.iter().flatten())
            .all(|(x, y)| (x - y).abs() < 1e-4 * (1.0 + y.abs()))
    };
    for q in [[0.0, 0.0], [0.7, 2.0], [-1.2, -0.4]] {
        // The true parts in the true frame give the true response.
        let same = [
            fit("r", CoordKind::Position, 1.0, 0.0),
            fit("phi", CoordKind::Angle, 1.0, 0.0),
        ];
        let r = input_response(
            &TrueParts::new(kind).unwrap(),
            &emb,
            &same,
            &truth,
            &q,
            &device(),
        );
        assert!(close(&r.learned, &r.truth), "{q:?}: {r:?}");
        assert!(r.det_true.unwrap() > 0.0);
        // In a halved, mirrored, shifted frame, and told so by the fits, too.
        let mirrored = [
            fit("r", CoordKind::Position, 2.0, 0.0),
            fit("phi", CoordKind::Angle, -1.0, SHIFT as f64),
        ];
        let parts = MirroredCartpole(TrueParts::new(kind).unwrap());
        let r = input_response(&parts, &emb, &mirrored, &truth, &q, &device());
        assert!(close(&r.learned, &r.truth), "{q:?}: {r:?}");
        // Told the wrong sign, the rows of phi come out negated: the check
        // sees the frame, not only the matrix.
        let wrong = [
            mirrored[0].clone(),
            fit("phi", CoordKind::Angle, 1.0, -(SHIFT as f64)),
        ];
        let r = input_response(&parts, &emb, &wrong, &truth, &q, &device());
        assert!(!close(&r.learned, &r.truth), "{q:?}: {r:?}");
    }
}
