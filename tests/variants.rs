//! Every config under configs/ loads, and every variant of every system
//! builds its model and trains on a tiny data set; `extends` chains merge
//! and their errors name the file.
mod common;

use lagvae::run::config::Config;
use lagvae::system::SystemKind;
use lagvae::{run::RunDir, train::train};
use std::path::{Path, PathBuf};

fn system_configs() -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = SystemKind::ALL
        .iter()
        .flat_map(|kind| common::yaml_files(&Path::new("configs").join(kind.name())))
        .collect();
    files.sort();
    files
}

#[test]
fn every_config_loads_and_validates() {
    let files = system_configs();
    assert!(
        files.len() >= 21,
        "expected 7 configs per system, found {files:?}"
    );
    for f in &files {
        let cfg = Config::load(f, &[]).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        let system = f.parent().unwrap().file_name().unwrap().to_str().unwrap();
        assert_eq!(cfg.system, system, "{}", f.display());
    }
}

#[test]
fn every_variant_of_every_system_trains_a_step() {
    let dir = tempfile::tempdir().unwrap();
    for kind in SystemKind::ALL {
        let data_dir = common::tiny_dataset(&dir.path().join(kind.name()), kind, 4, 6, 8);
        for f in system_configs()
            .into_iter()
            .filter(|f| f.parent().unwrap().ends_with(kind.name()))
        {
            let mut sets = common::tiny_model_sets(&data_dir);
            sets.push("model.unet=[2, 2, 2]".into());
            let cfg = Config::load(&f, &sets).unwrap();
            let name = f.file_stem().unwrap().to_string_lossy().into_owned();
            let run = RunDir::new(dir.path().join(format!("{kind}-{name}")));
            let mut losses = Vec::new();
            train(&cfg, &run, false, &mut |s| losses.push(s.loss))
                .unwrap_or_else(|e| panic!("{}: {e}", f.display()));
            assert!(
                !losses.is_empty() && losses.iter().all(|l| l.is_finite()),
                "{}: losses {losses:?}",
                f.display()
            );
            // Evaluation works for every variant (no V for the MLP dynamics
            // or for PAIG's Cartesian latent, whose fits are (x, y) per
            // object against where the object is drawn).
            let report = lagvae::eval::evaluate(&run, None).unwrap();
            assert!(report.test_mse.is_finite(), "{}", f.display());
            assert_eq!(
                report.potential_corr.is_none(),
                cfg.model.dynamics == lagvae::model::DynamicsKind::Mlp || cfg.model.cartesian(),
                "{}",
                f.display()
            );
            let names: Vec<String> = report.coordinates.iter().map(|c| c.name.clone()).collect();
            if cfg.model.cartesian() {
                let want: Vec<String> = kind
                    .spec()
                    .objects
                    .iter()
                    .flat_map(|o| [format!("x_{}", o.name), format!("y_{}", o.name)])
                    .collect();
                assert_eq!(names, want, "{}", f.display());
            } else {
                assert_eq!(names.len(), kind.spec().nq(), "{}", f.display());
            }
            assert!(
                report
                    .coordinates
                    .iter()
                    .all(|c| c.median_error.is_finite()),
                "{}",
                f.display()
            );
        }
    }
}

#[test]
fn extends_merges_sections_and_names_bad_files() {
    let dir = tempfile::tempdir().unwrap();
    let base = std::fs::read_to_string("configs/pendulum/cavae.yaml").unwrap();
    std::fs::write(dir.path().join("base.yaml"), base).unwrap();
    let child = dir.path().join("child.yaml");
    std::fs::write(
        &child,
        "extends: base.yaml\ntrain:\n  lr: 5.0e-4\nmodel:\n  decoder: mlp\n",
    )
    .unwrap();
    let cfg = Config::load(&child, &[]).unwrap();
    assert_eq!(cfg.train.lr, 5e-4);
    assert_eq!(
        cfg.train.batch, 512,
        "keys not overridden come from the base"
    );
    assert_eq!(cfg.model.decoder, lagvae::model::DecoderKind::Mlp);
    // Defaulted keys can be set too.
    let cfg = Config::load(&child, &["model.dynamics=mlp".into()]).unwrap();
    assert_eq!(cfg.model.dynamics, lagvae::model::DynamicsKind::Mlp);
    // A missing base, a cycle, an unknown key in the child.
    let missing = dir.path().join("missing.yaml");
    std::fs::write(&missing, "extends: nowhere.yaml\n").unwrap();
    let e = Config::load(&missing, &[]).unwrap_err().to_string();
    assert!(e.contains("nowhere.yaml"), "{e}");
    let cyc = dir.path().join("cycle.yaml");
    std::fs::write(&cyc, "extends: cycle.yaml\n").unwrap();
    let e = Config::load(&cyc, &[]).unwrap_err().to_string();
    assert!(e.contains("cycle"), "{e}");
    let typo = dir.path().join("typo.yaml");
    std::fs::write(&typo, "extends: base.yaml\ntrain:\n  learning_rate: 1.0\n").unwrap();
    let e = Config::load(&typo, &[]).unwrap_err().to_string();
    assert!(
        e.contains("typo.yaml") && e.contains("learning_rate"),
        "{e}"
    );
}

#[test]
fn paig_parts_mask_and_translate() {
    use burn::tensor::{Tensor, TensorData};
    use lagvae::model::paig::{MaskEncoder, TranslationDecoder};
    use lagvae::model::{ConvImpl, HeadImpl, PaigMask};
    let device = lagvae::run::eval_device();
    // Sparse frames, as rendered ones are (the sparse heads skip the zeros).
    let x = Tensor::<2>::random(
        [3, 3 * 64],
        burn::tensor::Distribution::Uniform(-1.0, 1.0),
        &device,
    )
    .clamp_min(0.0);
    // Our kernels and burn's own ops give the same encoder (same seed).
    let mut codes = Vec::new();
    for imp in [
        (ConvImpl::Fused, HeadImpl::Sparse),
        (ConvImpl::Burn, HeadImpl::Dense),
    ] {
        device.seed(7);
        let enc = MaskEncoder::new([3, 8, 8], 2, [2, 3, 4], 5, imp, &device);
        // The masks are a partition of every pixel over objects and background.
        let masks = enc.masks(x.clone());
        assert_eq!(masks.dims(), [3, 3, 8, 8]);
        let sums: Vec<f32> = masks.sum_dim(1).try_into_vec_as::<f32>().unwrap();
        assert!(sums.iter().all(|s| (s - 1.0).abs() < 1e-5), "{sums:?}");
        let c = enc.encode(x.clone());
        assert_eq!(c.len(), 4, "(x, y) for each of 2 objects");
        let means: Vec<f32> = c
            .iter()
            .flat_map(|c| c.mean_embedding().try_into_vec_as::<f32>().unwrap())
            .collect();
        codes.push(means);
    }
    for (a, b) in codes[0].iter().zip(&codes[1]) {
        assert!((a - b).abs() < 1e-5, "fused {a} vs burn's {b}");
    }
    // The decoder only translates: moving an object by (dx, dy) normalised
    // units moves its drawing by (dx, dy) * W / 2 pixels, and the drawing
    // is the same at every position (no rotation, no scaling).
    for start in [PaigMask::Blob, PaigMask::Uniform] {
        let dec = TranslationDecoder::new([1, 16, 16], 1, start, &device);
        let at = |x: f32, y: f32| {
            let p = Tensor::<2>::from_data(TensorData::new(vec![x, y], [1, 2]), &device);
            dec.decode(p).try_into_vec_as::<f32>().unwrap()
        };
        let (a, b) = (at(0.0, 0.0), at(0.25, -0.5));
        // 0.25 -> 2 px right, -0.5 -> 4 px up; compare inside the overlap.
        let bg = a[0].min(b[0]);
        for row in 4..12 {
            for col in 2..12 {
                let pa = a[row * 16 + col];
                let pb = b[(row - 4) * 16 + col + 2];
                assert!(
                    (pa - pb).abs() < 1e-5,
                    "{start:?} ({row}, {col}): {pa} vs {pb} (bg {bg})"
                );
            }
        }
        // The starting mask: a blob draws the (grey) content only near the
        // object's position, over the dark background elsewhere; a uniform
        // mask draws it half-opaque everywhere.
        let centre = (a[7 * 16 + 7] + a[8 * 16 + 8]) / 2.0;
        let corner = a[0];
        match start {
            PaigMask::Blob => assert!(centre > 0.4 && corner < 0.05, "{centre} {corner}"),
            PaigMask::Uniform => assert!(corner > 0.15, "{corner}"),
        }
    }
}

#[test]
fn paig_parts_compose_only_with_cartesian_decoders() {
    let e = Config::load(
        Path::new("configs/cartpole/paig.yaml"),
        &["model.decoder=coordinate_aware".into()],
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("model.decoder") && e.contains("paig"), "{e}");
    let e = Config::load(
        Path::new("configs/cartpole/cavae.yaml"),
        &["model.decoder=paig".into()],
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("model.decoder"), "{e}");
    // An MLP decoder from the Cartesian positions composes.
    let cfg = Config::load(
        Path::new("configs/cartpole/paig.yaml"),
        &["model.decoder=mlp".into()],
    )
    .unwrap();
    assert!(cfg.model.cartesian());
}
