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
