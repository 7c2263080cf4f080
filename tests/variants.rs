//! Every system x variant composes from configs/ (each system's base once,
//! each ablation once), builds its model and trains on a tiny data set;
//! `extends` lists merge in order, their errors name the file, and configs
//! written before `model.latent` still load.
mod common;

use lagvae::run::config::Config;
use lagvae::system::SystemKind;
use lagvae::{run::RunDir, train::train};
use std::path::{Path, PathBuf};

/// Every (system, variant, its config files) of the paper's table.
fn system_configs() -> Vec<(SystemKind, String, Vec<PathBuf>)> {
    let mut out = Vec::new();
    for kind in SystemKind::ALL {
        for (variant, _) in lagvae::paper::VARIANTS {
            let layers = Config::variant_layers(Path::new("configs"), kind.name(), variant)
                .unwrap_or_else(|e| panic!("{kind} {variant}: {e}"));
            out.push((kind, variant.to_string(), layers));
        }
    }
    out
}

#[test]
fn every_config_loads_and_validates() {
    let combos = system_configs();
    assert_eq!(combos.len(), 24, "8 variants on 3 systems");
    for (kind, variant, layers) in &combos {
        let cfg = Config::load_layers(layers, &[])
            .unwrap_or_else(|e| panic!("{kind} {variant} ({layers:?}): {e}"));
        assert_eq!(cfg.system, *kind, "{layers:?}");
    }
    // Each ablation is written once: every shared variant file is in the
    // table, and a system's own file exists only as a real exception.
    for f in common::yaml_files(Path::new("configs/variants")) {
        let name = f.file_stem().unwrap().to_str().unwrap().to_string();
        assert!(
            lagvae::paper::VARIANTS.iter().any(|v| v.0 == name),
            "{} is no variant of the table",
            f.display()
        );
    }
    for kind in SystemKind::ALL {
        for f in common::yaml_files(&Path::new("configs").join(kind.name())) {
            let name = f.file_stem().unwrap().to_str().unwrap();
            if name == "cavae" {
                continue;
            }
            let shared = Path::new("configs/variants").join(format!("{name}.yaml"));
            // A real exception: the shared file alone is invalid on this
            // system, or the system's file changes something.
            let composed = Config::load_layers(
                &[
                    Path::new("configs").join(kind.name()).join("cavae.yaml"),
                    shared,
                ],
                &[],
            );
            let own = Config::load(&f, &[]).unwrap();
            if let Ok(c) = composed {
                assert_ne!(own, c, "{} adds nothing to the shared variant", f.display());
            }
        }
    }
    // The ablations differ from the base where their names say.
    let pend = |v: &str| {
        Config::load_layers(
            &Config::variant_layers(Path::new("configs"), "pendulum", v).unwrap(),
            &[],
        )
        .unwrap()
    };
    assert_eq!(
        pend("cavae").model.latent,
        lagvae::model::Latent::Stochastic
    );
    assert_eq!(
        pend("caae").model.latent,
        lagvae::model::Latent::Deterministic
    );
    assert_eq!(
        pend("paig").model.latent,
        lagvae::model::Latent::Deterministic
    );
    let e = Config::variant_layers(Path::new("configs"), "pendulum", "nonesuch")
        .unwrap_err()
        .to_string();
    assert!(e.contains("nonesuch") && e.contains("variants"), "{e}");
}

#[test]
fn every_variant_of_every_system_trains_a_step() {
    let dir = tempfile::tempdir().unwrap();
    for kind in SystemKind::ALL {
        let data_dir = common::tiny_dataset(&dir.path().join(kind.name()), kind, 4, 6, 8);
        for (_, name, layers) in system_configs().into_iter().filter(|c| c.0 == kind) {
            let f = format!("{kind} {name}");
            let mut sets = common::tiny_model_sets(&data_dir);
            sets.push("model.unet=[2, 2, 2]".into());
            let cfg = Config::load_layers(&layers, &sets).unwrap();
            let run = RunDir::new(dir.path().join(format!("{kind}-{name}")));
            let mut losses = Vec::new();
            train(&cfg, &run, false, &mut |s| losses.push(s.loss))
                .unwrap_or_else(|e| panic!("{f}: {e}"));
            assert!(
                !losses.is_empty() && losses.iter().all(|l| l.is_finite()),
                "{}: losses {losses:?}",
                f
            );
            // Evaluation works for every variant (no V for the MLP dynamics,
            // for PAIG's Cartesian latent, whose fits are (x, y) per object
            // against where the object is drawn, or for HGN's abstract
            // phase space, which has no fits either).
            let report = lagvae::eval::evaluate(&run, None).unwrap();
            assert!(report.test_mse.is_finite(), "{}", f);
            assert_eq!(
                report.potential_corr.is_none(),
                cfg.model.dynamics != lagvae::model::DynamicsKind::Lagrangian
                    || cfg.model.cartesian(),
                "{}",
                f
            );
            let names: Vec<String> = report.coordinates.iter().map(|c| c.name.clone()).collect();
            if cfg.model.abstract_latent() {
                assert!(names.is_empty(), "{f}: {names:?}");
            } else if cfg.model.cartesian() {
                let want: Vec<String> = kind
                    .spec()
                    .objects
                    .iter()
                    .flat_map(|o| [format!("x_{}", o.name), format!("y_{}", o.name)])
                    .collect();
                assert_eq!(names, want, "{}", f);
            } else {
                assert_eq!(names.len(), kind.spec().nq(), "{}", f);
            }
            assert!(
                report
                    .coordinates
                    .iter()
                    .all(|c| c.median_error.is_finite()),
                "{}",
                f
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
    // A cycle through two files is named, not followed (the file names
    // do not say "cycle", the error does).
    std::fs::write(dir.path().join("one.yaml"), "extends: two.yaml\n").unwrap();
    std::fs::write(
        dir.path().join("two.yaml"),
        "extends: [base.yaml, one.yaml]\n",
    )
    .unwrap();
    let e = Config::load(&dir.path().join("one.yaml"), &[])
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("'extends' cycle") && e.contains("one.yaml -> ") && e.contains("two.yaml"),
        "{e}"
    );
    // A list merges in order: the later file wins.
    std::fs::write(dir.path().join("fast.yaml"), "train:\n  lr: 2.0e-3\n").unwrap();
    std::fs::write(dir.path().join("slow.yaml"), "train:\n  lr: 1.0e-4\n").unwrap();
    let both = dir.path().join("both.yaml");
    std::fs::write(&both, "extends: [base.yaml, fast.yaml, slow.yaml]\n").unwrap();
    assert_eq!(Config::load(&both, &[]).unwrap().train.lr, 1e-4);
    let layered = Config::load_layers(
        &[
            dir.path().join("base.yaml"),
            dir.path().join("slow.yaml"),
            dir.path().join("fast.yaml"),
        ],
        &[],
    )
    .unwrap();
    assert_eq!(layered.train.lr, 2e-3);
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
        let mut rng = lagvae::model::init::InitRng::seeded(7);
        let enc = MaskEncoder::new([3, 8, 8], 2, [2, 3, 4], 5, imp, &mut rng, &device);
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
        let dec = TranslationDecoder::new(
            [1, 16, 16],
            1,
            start,
            &mut lagvae::model::init::InitRng::seeded(0),
            &device,
        );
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
fn configs_saying_model_variant_still_load() {
    // Run folders written before the key was renamed keep `model.variant`.
    let dir = tempfile::tempdir().unwrap();
    let base = std::fs::read_to_string("configs/pendulum/cavae.yaml").unwrap();
    for (old, latent) in [
        ("cavae", lagvae::model::Latent::Stochastic),
        ("caae", lagvae::model::Latent::Deterministic),
    ] {
        let f = dir.path().join(format!("{old}.yaml"));
        let text = base.replace("latent: stochastic", &format!("variant: {old}"));
        assert!(text.contains("variant:"));
        std::fs::write(&f, text).unwrap();
        let cfg = Config::load(&f, &[]).unwrap();
        assert_eq!(cfg.model.latent, latent);
        // Saved again, it says the new key.
        assert!(cfg.to_yaml().contains("latent:") && !cfg.to_yaml().contains("variant:"));
    }
    let both = dir.path().join("both.yaml");
    std::fs::write(
        &both,
        base.replace("latent: stochastic", "latent: stochastic\n  variant: caae"),
    )
    .unwrap();
    let e = Config::load(&both, &[]).unwrap_err().to_string();
    assert!(e.contains("both.yaml") && e.contains("model.latent"), "{e}");
    let bad = dir.path().join("bad.yaml");
    std::fs::write(&bad, base.replace("latent: stochastic", "variant: vae")).unwrap();
    let e = Config::load(&bad, &[]).unwrap_err().to_string();
    assert!(e.contains("bad.yaml") && e.contains("model.variant"), "{e}");
    // The pretrained runs load, whether they say the old key
    // (pendulum, acrobot-euler) or the new one.
    for run in [
        "pretrained/pendulum",
        "pretrained/cartpole",
        "pretrained/acrobot",
        "pretrained/acrobot-euler",
    ] {
        RunDir::new(run)
            .load_config()
            .unwrap_or_else(|e| panic!("{run}: {e}"));
    }
}

fn paig_on_cartpole(sets: &[String]) -> lagvae::Result<Config> {
    Config::load_layers(
        &Config::variant_layers(Path::new("configs"), "cartpole", "paig")?,
        sets,
    )
}

#[test]
fn paig_parts_compose_only_with_cartesian_decoders() {
    let e = paig_on_cartpole(&["model.decoder=coordinate_aware".into()])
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
    let cfg = paig_on_cartpole(&["model.decoder=mlp".into()]).unwrap();
    assert!(cfg.model.cartesian());
}
