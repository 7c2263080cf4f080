//! Data sets: shapes, metadata, determinism, splits, rejection rules, and the
//! safetensors round trip with its validation.
#![allow(clippy::approx_constant)] // the reference samples angles in +-3.14
mod common;

use lagvae::data::{self, generate::candidate_state, DataSet, GenerateOptions};
use lagvae::sim::{FrameRenderer, Simulator};
use lagvae::system::SystemKind;
use lagvae::Error;
use std::path::Path;

fn small(kind: SystemKind, workers: usize) -> GenerateOptions {
    GenerateOptions {
        trajectories: 6,
        frames: 5,
        seed: 7,
        workers,
        ..GenerateOptions::paper(kind)
    }
}

fn gen(opts: &GenerateOptions) -> (DataSet, DataSet) {
    let g = data::generate(opts, &|_| {}).unwrap();
    assert!(g.candidates >= opts.trajectories as u64);
    (g.train, g.test)
}

#[test]
fn shapes_metadata_and_layout() {
    for kind in SystemKind::ALL {
        let spec = kind.spec();
        let (train, test) = gen(&small(kind, 2));
        let u = spec.control_set.len();
        let img = spec.image;
        assert_eq!(
            train.images_shape(),
            [u, 3, 5, img.channels, img.height, img.width]
        );
        assert_eq!(test.states_shape(), [u, 3, 5, spec.state_dim()]);
        assert_eq!(train.time, vec![0.0, 0.05, 0.1, 0.15, 0.2]);
        assert_eq!(train.meta.split, "train");
        assert_eq!(test.meta.split, "test");
        assert_eq!(train.meta.mjcf_sha256, spec.mjcf_sha256());
        assert_eq!(train.meta.seed, 7);
        for (i, c) in spec.control_set.iter().enumerate() {
            let want: Vec<f32> = c.iter().map(|&x| x as f32).collect();
            assert_eq!(train.control(i), &want[..]);
        }
        // The same initial conditions under every control.
        for ds in [&train, &test] {
            for n in 0..ds.n_traj {
                for ui in 1..u {
                    assert_eq!(ds.state(ui, n, 0), ds.state(0, n, 0), "{kind}");
                }
            }
        }
    }
}

#[test]
fn stored_states_are_the_simulated_and_rendered_ones() {
    for kind in SystemKind::ALL {
        let spec = kind.spec();
        let (train, _) = gen(&small(kind, 1));
        let mut sim = Simulator::new(spec).unwrap();
        let mut r = FrameRenderer::new(&sim).unwrap();
        for ui in [0, spec.control_set.len() - 1] {
            let u: Vec<f64> = train.control(ui).iter().map(|&x| x as f64).collect();
            // The generator's own f64 initial state: the candidate stored here.
            let s0 = (0..1000)
                .map(|k| candidate_state(spec, 7, k))
                .find(|c| {
                    c.iter()
                        .map(|&x| x as f32)
                        .eq(train.state(ui, 1, 0).iter().copied())
                })
                .expect("stored initial state is one of the seed's candidates");
            let traj = sim.rollout(&s0, &u, 5).unwrap();
            for (t, s) in traj.iter().enumerate() {
                let stored = train.state(ui, 1, t);
                assert!(
                    s.iter().map(|&x| x as f32).eq(stored.iter().copied()),
                    "{kind} u{ui} t{t}: {s:?} vs {stored:?}"
                );
                let frame = r.render_state(&mut sim, s).unwrap();
                assert_eq!(
                    frame,
                    train.image(ui, 1, t),
                    "{kind} u{ui} t{t}: frame differs"
                );
            }
        }
    }
}

#[test]
fn output_is_identical_whatever_the_worker_count() {
    let dir = tempfile::tempdir().unwrap();
    for kind in [SystemKind::Cartpole, SystemKind::Acrobot] {
        let mut files = Vec::new();
        for workers in [1, 3] {
            let (train, test) = gen(&small(kind, workers));
            let p = dir.path().join(format!("{kind}-{workers}"));
            std::fs::create_dir_all(&p).unwrap();
            let (a, b) = (p.join("train.safetensors"), p.join("test.safetensors"));
            data::save_datasets(&[(&a, &train), (&b, &test)]).unwrap();
            files.push((std::fs::read(a).unwrap(), std::fs::read(b).unwrap()));
        }
        assert!(
            files[0] == files[1],
            "{kind}: files differ between 1 and 3 workers"
        );
    }
}

#[test]
fn seeds_change_the_data_and_splits_are_disjoint() {
    let (train, test) = gen(&small(SystemKind::Pendulum, 2));
    for a in 0..train.n_traj {
        for b in 0..test.n_traj {
            assert_ne!(train.state(0, a, 0), test.state(0, b, 0));
        }
    }
    let other = data::generate(
        &GenerateOptions {
            seed: 8,
            ..small(SystemKind::Pendulum, 2)
        },
        &|_| {},
    )
    .unwrap();
    assert_ne!(train.states, other.train.states);
}

#[test]
fn initial_states_follow_the_reference_distributions_and_rules() {
    let opts = GenerateOptions {
        trajectories: 40,
        frames: 20,
        seed: 3,
        ..GenerateOptions::paper(SystemKind::Cartpole)
    };
    let (train, test) = gen(&opts);
    for ds in [&train, &test] {
        for u in 0..ds.n_controls {
            for n in 0..ds.n_traj {
                let s0 = ds.state(u, n, 0);
                assert!(
                    s0[0].abs() <= 2.2
                        && s0[1].abs() <= 3.14
                        && s0[2].abs() <= 0.1
                        && s0[3].abs() <= 0.2
                );
                for t in 0..ds.n_frames {
                    assert!(ds.state(u, n, t)[0].abs() < 2.4, "cart left the view");
                }
            }
        }
    }
    let opts = GenerateOptions {
        trajectories: 40,
        frames: 20,
        seed: 3,
        ..GenerateOptions::paper(SystemKind::Acrobot)
    };
    let (train, _) = gen(&opts);
    for u in 0..train.n_controls {
        for n in 0..train.n_traj {
            for t in 0..train.n_frames {
                let s = train.state(u, n, t);
                assert!((s[2] as f64).abs() < 4.0 * std::f64::consts::PI);
                assert!((s[3] as f64).abs() < 9.0 * std::f64::consts::PI);
            }
        }
    }
    // Candidates that break a rule are dropped: the cart rule must bite for
    // some candidate near the edge under a 2 N push.
    let spec = SystemKind::Cartpole.spec();
    let mut sim = Simulator::new(spec).unwrap();
    let rejected = (0..200u64)
        .map(|k| candidate_state(spec, 3, k))
        .filter(|s| {
            spec.control_set
                .iter()
                .any(|u| !spec.accepts(&sim.rollout(s, u, 20).unwrap()))
        })
        .count();
    assert!(rejected > 0, "no candidate was ever rejected");
}

#[test]
fn round_trip_through_the_loader() {
    let dir = tempfile::tempdir().unwrap();
    for kind in SystemKind::ALL {
        let (train, test) = gen(&small(kind, 2));
        let (a, b) = (
            dir.path().join(format!("{kind}-train.safetensors")),
            dir.path().join(format!("{kind}-test.safetensors")),
        );
        data::save_datasets(&[(&a, &train), (&b, &test)]).unwrap();
        assert_eq!(data::load_dataset(&a).unwrap(), train);
        assert_eq!(data::load_dataset(&b).unwrap(), test);
    }
    // Ordinary files (not the 0600 of a temp file).
    use std::os::unix::fs::PermissionsExt;
    let mode = std::fs::metadata(dir.path().join("pendulum-train.safetensors"))
        .unwrap()
        .permissions()
        .mode();
    assert_eq!(mode & 0o777, 0o644);
    // Nothing but the two files: no temp files left behind.
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names.len(), 6, "{names:?}");
}

#[test]
fn the_file_is_plain_safetensors() {
    // Readable by the safetensors crate itself (and so by numpy / PyTorch).
    let dir = tempfile::tempdir().unwrap();
    let (train, _) = gen(&small(SystemKind::Acrobot, 2));
    let p = dir.path().join("train.safetensors");
    data::save_dataset(&p, &train).unwrap();
    let bytes = std::fs::read(&p).unwrap();
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    let images = st.tensor("images").unwrap();
    assert_eq!(images.dtype(), safetensors::Dtype::U8);
    assert_eq!(images.shape(), &[9, 3, 5, 3, 64, 64]);
    assert_eq!(images.data(), &train.images[..]);
    let (_, meta) = safetensors::SafeTensors::read_metadata(&bytes).unwrap();
    let m = meta.metadata().as_ref().unwrap();
    assert_eq!(m["system"], "acrobot");
    assert_eq!(m["dt"], "0.05");
    assert_eq!(m["state_layout"], "phi1,phi2,phi1dot,phi2dot");
}

fn load_err(path: &Path) -> String {
    match data::load_dataset(path) {
        Err(e @ (Error::BadDataSet { .. } | Error::Io { .. })) => e.to_string(),
        Err(e) => panic!("unexpected error kind: {e}"),
        Ok(_) => panic!("{} loaded", path.display()),
    }
}

#[test]
fn truncated_foreign_and_mismatched_files_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let (train, _) = gen(&small(SystemKind::Pendulum, 2));
    let good = dir.path().join("good.safetensors");
    data::save_dataset(&good, &train).unwrap();
    let bytes = std::fs::read(&good).unwrap();

    let truncated = dir.path().join("truncated.safetensors");
    std::fs::write(&truncated, &bytes[..bytes.len() - 100]).unwrap();
    assert!(load_err(&truncated).contains("not a safetensors file"));

    let garbage = dir.path().join("garbage.safetensors");
    std::fs::write(&garbage, b"hello world, not a tensor file").unwrap();
    assert!(load_err(&garbage).contains("not a safetensors file"));

    // A valid safetensors file from someone else: no lagvae metadata.
    let foreign = dir.path().join("foreign.safetensors");
    let data = [0u8; 16];
    let view =
        safetensors::tensor::TensorView::new(safetensors::Dtype::U8, vec![16], &data).unwrap();
    safetensors::serialize_to_file([("x", view)], None, &foreign).unwrap();
    assert!(load_err(&foreign).contains("no __metadata__"));

    // Right format, wrong shape for the system.
    let mut wrong = train.clone();
    wrong.system = SystemKind::Cartpole;
    wrong.meta.mjcf_sha256 = SystemKind::Cartpole.spec().mjcf_sha256();
    wrong.controls = vec![0.0; 2 * wrong.n_controls];
    wrong.states = vec![0.0; wrong.n_controls * wrong.n_traj * wrong.n_frames * 4];
    wrong.images = vec![0; wrong.n_controls * wrong.n_traj * wrong.n_frames * 3 * 64 * 64];
    let p = dir.path().join("cart.safetensors");
    data::save_dataset(&p, &wrong).unwrap();
    let mut raw = std::fs::read(&p).unwrap();
    // Re-label it as a pendulum file: the image shape no longer fits.
    let hdr_len = u64::from_le_bytes(raw[..8].try_into().unwrap()) as usize;
    let hdr = String::from_utf8(raw[8..8 + hdr_len].to_vec()).unwrap();
    let fixed = hdr
        .replace("\"system\":\"cartpole\"", "\"system\":\"pendulum\"")
        .replace("\"supersample\":\"1\"", "\"supersample\":\"4\"")
        .replace(
            &SystemKind::Cartpole.spec().mjcf_sha256(),
            &SystemKind::Pendulum.spec().mjcf_sha256(),
        );
    assert_eq!(fixed.len(), hdr.len());
    raw.splice(8..8 + hdr_len, fixed.bytes());
    std::fs::write(&p, raw).unwrap();
    assert!(load_err(&p).contains("has shape"), "{}", load_err(&p));

    // An old model's data: the MJCF hash differs.
    let mut old = train.clone();
    old.meta.mjcf_sha256 = "0".repeat(64);
    let p = dir.path().join("old.safetensors");
    data::save_dataset(&p, &old).unwrap();
    assert!(load_err(&p).contains("different pendulum model"));

    // Frames drawn with another anti-aliasing factor than this build's.
    let p = dir.path().join("hard.safetensors");
    data::save_dataset(&p, &train).unwrap();
    let raw = std::fs::read(&p).unwrap();
    let hdr_len = u64::from_le_bytes(raw[..8].try_into().unwrap()) as usize;
    let hdr = String::from_utf8(raw[8..8 + hdr_len].to_vec()).unwrap();
    let relabelled = hdr.replace("\"supersample\":\"4\"", "\"supersample\":\"1\"");
    assert_ne!(relabelled, hdr);
    let mut raw = raw;
    raw.splice(8..8 + hdr_len, relabelled.bytes());
    std::fs::write(&p, raw).unwrap();
    assert!(
        load_err(&p).contains("anti-aliased with supersample 1"),
        "{}",
        load_err(&p)
    );

    assert!(load_err(&dir.path().join("missing.safetensors")).contains("No such file"));
}

#[test]
fn a_failed_write_leaves_no_file_behind() {
    let dir = tempfile::tempdir().unwrap();
    let (train, test) = gen(&small(SystemKind::Pendulum, 2));
    let a = dir.path().join("train.safetensors");
    let b = dir.path().join("no-such-folder").join("test.safetensors");
    assert!(data::save_datasets(&[(&a, &train), (&b, &test)]).is_err());
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        0,
        "a file was left behind"
    );
}

#[test]
fn bad_options_are_refused() {
    let base = small(SystemKind::Pendulum, 1);
    for opts in [
        GenerateOptions {
            trajectories: 0,
            ..base.clone()
        },
        GenerateOptions {
            frames: 1,
            ..base.clone()
        },
        GenerateOptions {
            workers: 0,
            ..base.clone()
        },
        GenerateOptions {
            test_fraction: 1.0,
            ..base.clone()
        },
        GenerateOptions {
            test_fraction: f64::NAN,
            ..base.clone()
        },
        GenerateOptions {
            trajectories: 1,
            ..base.clone()
        },
        GenerateOptions {
            controls: Some(vec![vec![0.0, 1.0]]),
            ..base.clone()
        },
        GenerateOptions {
            controls: Some(vec![vec![100.0]]),
            ..base.clone()
        },
    ] {
        assert!(
            matches!(data::generate(&opts, &|_| {}), Err(Error::Invalid { .. })),
            "{opts:?}"
        );
    }
}

#[test]
fn the_batch_count_without_data_is_that_of_an_epoch() {
    use lagvae::data::windows::{batches_per_epoch, epoch_batches};
    // The pendulum's controls include zero, the others' too; a subset
    // without it and one with only it cover the other branches.
    let (train, _) = gen(&small(SystemKind::Pendulum, 1));
    let zero = (0..train.n_controls).any(|u| train.control(u).iter().all(|&x| x == 0.0));
    assert!(zero);
    for (len, batch, homogeneous) in [(5, 7, true), (5, 7, false), (2, 64, true), (9, 1, true)] {
        let want = epoch_batches(&train, len, batch, homogeneous, 0, 0).len();
        let got = batches_per_epoch(
            (train.n_traj, train.n_frames, train.n_controls),
            zero,
            len,
            batch,
            homogeneous,
        );
        assert_eq!(
            got, want,
            "len {len}, batch {batch}, homogeneous {homogeneous}"
        );
    }
    for controls in [vec![vec![1.0], vec![-1.0]], vec![vec![0.0]]] {
        let mut opts = small(SystemKind::Pendulum, 1);
        opts.controls = Some(controls.clone());
        let (train, _) = gen(&opts);
        let zero = controls.iter().any(|u| u.iter().all(|&x| x == 0.0));
        let want = epoch_batches(&train, 5, 3, true, 0, 0).len();
        let got = batches_per_epoch(
            (train.n_traj, train.n_frames, train.n_controls),
            zero,
            5,
            3,
            true,
        );
        assert_eq!(got, want, "controls {controls:?}");
    }
}
