//! Helpers shared by the integration tests.
#![allow(dead_code)]
use lagvae::system::ImageSpec;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The `.yaml` files under `dir`, its subfolders included, sorted.
pub fn yaml_files(dir: &std::path::Path) -> Vec<std::path::PathBuf> {
    fn walk(dir: &std::path::Path, out: &mut Vec<std::path::PathBuf>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(&p, out);
            } else if p.extension().is_some_and(|x| x == "yaml") {
                out.push(p);
            }
        }
    }
    let mut out = Vec::new();
    walk(dir, &mut out);
    out.sort();
    out
}

/// A seeded RNG, so failures reproduce.
pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// Uniform vector in [-a, a]^n.
pub fn uniform(rng: &mut ChaCha8Rng, n: usize, a: f64) -> Vec<f64> {
    (0..n).map(|_| rng.random_range(-a..a)).collect()
}

/// Centroid (world x, world z) and covered area in pixels (the sum of the
/// intensities over 255, rounded) of one channel of a frame, for a camera
/// centred on the origin. Intensity-weighted, so anti-aliased edges count by
/// their coverage.
pub fn centroid(frame: &[u8], img: ImageSpec, channel: usize) -> Option<(f64, f64, usize)> {
    let plane = img.height * img.width;
    let px = img.view_m / img.width as f64;
    let (mut sx, mut sz, mut n) = (0.0, 0.0, 0.0);
    for r in 0..img.height {
        for c in 0..img.width {
            let w = frame[channel * plane + r * img.width + c] as f64 / 255.0;
            sx += w * (c as f64 + 0.5 - img.width as f64 / 2.0) * px;
            sz += w * (img.height as f64 / 2.0 - r as f64 - 0.5) * px;
            n += w;
        }
    }
    (n > 0.0).then(|| (sx / n, sz / n, n.round() as usize))
}

/// Direction (radians, modulo pi, measured from world +x toward +z) of the
/// principal axis of one channel's lit pixels: the long axis of a rod.
pub fn axis_angle(frame: &[u8], img: ImageSpec, channel: usize) -> f64 {
    let (mx, mz, _) = centroid(frame, img, channel).expect("channel is empty");
    let plane = img.height * img.width;
    let px = img.view_m / img.width as f64;
    let (mut sxx, mut szz, mut sxz) = (0.0, 0.0, 0.0);
    for r in 0..img.height {
        for c in 0..img.width {
            let w = frame[channel * plane + r * img.width + c] as f64 / 255.0;
            let x = (c as f64 + 0.5 - img.width as f64 / 2.0) * px - mx;
            let z = (img.height as f64 / 2.0 - r as f64 - 0.5) * px - mz;
            sxx += w * x * x;
            szz += w * z * z;
            sxz += w * x * z;
        }
    }
    0.5 * (2.0 * sxz).atan2(sxx - szz)
}

/// Distance between two directions modulo pi.
pub fn axis_error(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(std::f64::consts::PI);
    d.min(std::f64::consts::PI - d)
}

/// Value of one pixel at world (x, z).
pub fn pixel_at(frame: &[u8], img: ImageSpec, channel: usize, x: f64, z: f64) -> u8 {
    let px = img.view_m / img.width as f64;
    let c = ((x / px) + img.width as f64 / 2.0).floor() as usize;
    let r = (img.height as f64 / 2.0 - z / px).floor() as usize;
    frame[channel * img.height * img.width + r * img.width + c]
}

/// A small data set of `kind` (train and test splits) written to `dir`:
/// `trajectories` initial conditions of `frames` frames under every control.
pub fn tiny_dataset(
    dir: &std::path::Path,
    kind: lagvae::system::SystemKind,
    trajectories: usize,
    frames: usize,
    seed: u64,
) -> std::path::PathBuf {
    use lagvae::data::{self, GenerateOptions};
    std::fs::create_dir_all(dir).unwrap();
    let opts = GenerateOptions {
        trajectories,
        frames,
        seed,
        ..GenerateOptions::paper(kind)
    };
    let g = data::generate(&opts, &|_| {}).unwrap();
    data::save_datasets(&[
        (&dir.join("train.safetensors"), &g.train),
        (&dir.join("test.safetensors"), &g.test),
    ])
    .unwrap();
    dir.to_path_buf()
}

/// `--set` overrides for a one-epoch training of a tiny model (hidden
/// widths 8, batch 8) on the data folder `data`.
pub fn tiny_model_sets(data: &std::path::Path) -> Vec<String> {
    vec![
        format!("data={}", data.display()),
        "train.epochs=1".into(),
        "train.batch=8".into(),
        "model.encoder_hidden=8".into(),
        "model.content_hidden=8".into(),
        "model.dynamics_hidden.mass=8".into(),
        "model.dynamics_hidden.potential=8".into(),
        "model.dynamics_hidden.input=8".into(),
    ]
}

/// Runs `lagvae ARGS` with its stdout closed before it writes (as `lagvae
/// ... | head -c 0`) and checks that it still exits 0 without a panic.
pub fn runs_with_its_reader_gone(args: &[&str]) {
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_lagvae"))
        .args(args)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{args:?}: {err}");
    assert!(!err.contains("panicked"), "{args:?}: {err}");
}

/// A small rendered training split of `system` (4 trajectories of 12 frames
/// under every control), for batches of real frames.
pub fn rendered_split(system: lagvae::system::SystemKind) -> lagvae::data::DataSet {
    use lagvae::data::{self, GenerateOptions};
    let opts = GenerateOptions {
        trajectories: 4,
        frames: 12,
        seed: 11,
        ..GenerateOptions::paper(system)
    };
    data::generate(&opts, &|_| {}).unwrap().train
}

/// One model's training loss terms [recon, kl, norm penalty, total] on the
/// first batch (4 windows) of `data`, and its float parameters' values and
/// gradients (in visiting order), on `device` (with autodiff). The weights
/// come from the model's own generator, so two devices or kernel paths see
/// the same model.
pub fn model_loss_and_grads(
    cfg: &lagvae::run::config::Config,
    data: &lagvae::data::DataSet,
    device: &burn::tensor::Device,
) -> (Vec<f64>, Vec<Vec<f64>>, Vec<Vec<f64>>) {
    use burn::tensor::Tensor;
    use lagvae::data::windows::{batch_tensors, epoch_batches};

    let model = lagvae::run::new_model(cfg, device).unwrap();
    let len = cfg.train.t_pred + 1;
    let batch = &epoch_batches(data, len, 4, false, 0, 0)[0];
    let (x, u) = batch_tensors(data, batch, len, device);
    let out = model.forward(
        x,
        u,
        cfg.train.integrator,
        &mut lagvae::train::step_rng(7, 0),
    );
    let loss = out.recon.clone() + out.kl.clone() + out.norm_penalty.clone().mul_scalar(0.5);
    let v = |t: &Tensor<1>| t.clone().into_scalar::<f64>();
    let terms = vec![v(&out.recon), v(&out.kl), v(&out.norm_penalty), v(&loss)];
    let grads = loss.backward();
    (
        terms,
        parameters(&model, None),
        parameters(&model, Some(&grads)),
    )
}

/// Every float parameter of `module`, in visiting order: its values
/// (`grads: None`) or its gradients (empty where it has none).
pub fn parameters<M: burn::module::Module>(
    module: &M,
    grads: Option<&burn::tensor::Gradients>,
) -> Vec<Vec<f64>> {
    use burn::module::{ModuleVisitor, Param};
    use burn::tensor::{Gradients, Tensor};
    struct Collect<'a> {
        grads: Option<&'a Gradients>,
        out: Vec<Vec<f64>>,
    }
    impl ModuleVisitor for Collect<'_> {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            let t = match self.grads {
                None => Some(param.val().into_data()),
                Some(g) => param.grad(g).map(|t| t.into_data()),
            };
            let v = t.map_or(vec![], |t| t.convert::<f64>().try_to_vec::<f64>().unwrap());
            self.out.push(v);
        }
    }
    let mut c = Collect { grads, out: vec![] };
    module.visit(&mut c);
    c.out
}

/// The config of `variant` of `system` (configs/<system>/<variant>.yaml or
/// configs/variants/<variant>.yaml composed onto the system's caVAE).
pub fn variant_config(
    system: lagvae::system::SystemKind,
    variant: &str,
) -> lagvae::run::config::Config {
    use lagvae::run::config::Config;
    let layers =
        Config::variant_layers(std::path::Path::new("configs"), system.name(), variant).unwrap();
    Config::load_layers(&layers, &[]).unwrap()
}

/// The largest difference between two models' gradients, per parameter, as
/// a fraction of that parameter's largest gradient (0 where it has none),
/// and the worst of them with its parameter index.
pub fn gradient_gaps(a: &[Vec<f64>], b: &[Vec<f64>]) -> (Vec<f64>, (usize, f64)) {
    assert_eq!(a.len(), b.len(), "parameter count");
    let gaps: Vec<f64> = a
        .iter()
        .zip(b)
        .enumerate()
        .map(|(p, (x, y))| {
            assert_eq!(x.len(), y.len(), "parameter {p}: gradient size");
            let scale = x.iter().fold(0f64, |m, v| m.max(v.abs()));
            let diff = x.iter().zip(y).fold(0f64, |m, (u, v)| m.max((u - v).abs()));
            if scale > 0.0 {
                diff / scale
            } else {
                diff
            }
        })
        .collect();
    let worst = gaps
        .iter()
        .copied()
        .enumerate()
        .fold((0, 0.0), |w, (i, g)| if g > w.1 { (i, g) } else { w });
    (gaps, worst)
}

/// Evaluation options that only change the data folder.
pub fn eval_on(data: &std::path::Path) -> lagvae::eval::EvalOptions {
    lagvae::eval::EvalOptions {
        data: Some(data.to_path_buf()),
        ..Default::default()
    }
}
