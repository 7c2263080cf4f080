//! The system folders (`systems/<name>/`): the paper's three make the same
//! data sets, byte for byte, as the tables they replaced, and a bad
//! description is refused naming the file and the key.
mod common;

use lagvae::data::{self, GenerateOptions};
use lagvae::run::config::Config;
use lagvae::run::{DeviceChoice, RunDir};
use lagvae::system::{file, SystemKind};
use lagvae::train::train;
use sha2::{Digest, Sha256};
use std::path::Path;

/// SHA-256 of a small data set's frames, states and controls (train split
/// then test split), hex.
fn data_hash(kind: SystemKind) -> String {
    let opts = GenerateOptions {
        trajectories: 4,
        frames: 6,
        seed: 11,
        ..GenerateOptions::paper(kind)
    };
    let g = data::generate(&opts, &|_| {}).unwrap();
    let mut h = Sha256::new();
    for ds in [&g.train, &g.test] {
        h.update(&ds.images);
        for x in ds.states.iter().chain(&ds.controls).chain(&ds.time) {
            h.update(x.to_le_bytes());
        }
    }
    h.finalize().iter().map(|b| format!("{b:02x}")).collect()
}

#[test]
fn the_paper_systems_make_the_data_sets_they_made_before_their_folders() {
    // Measured with the compiled-in tables the folders replaced (commit
    // cb846bc), the MJCF files unchanged.
    let before = [
        (
            SystemKind::Pendulum,
            "50166c48f2f44ae0161360e89862f19bcb3a47d27f2345277f41a1ea8ebd97d4",
        ),
        (
            SystemKind::Cartpole,
            "dfcf10e48c3d582c088a3fb11d660c78e7de69b27bffe389b743cba0a9de2f24",
        ),
        (
            SystemKind::Acrobot,
            "b4df00735b7f0855e903f4f196624ba91c909c11731a1c8d3aa4ce2e1116701b",
        ),
    ];
    for (kind, hash) in before {
        assert_eq!(data_hash(kind), hash, "{kind}");
    }
}

#[test]
fn each_folder_on_disk_is_the_built_in_system() {
    for kind in SystemKind::ALL {
        let dir = Path::new("systems").join(kind.name());
        let spec = file::load_dir(&dir, kind.name(), kind).unwrap();
        let a = kind.spec();
        assert_eq!(format!("{:?}", spec), format!("{a:?}"), "{kind}");
        assert_eq!(spec.mjcf_sha256(), a.mjcf_sha256(), "{kind}");
    }
}

/// The error of the cartpole's description with `from` replaced by `to`.
fn error_with(from: &str, to: &str) -> String {
    let yaml = std::fs::read_to_string("systems/cartpole/system.yaml").unwrap();
    assert!(yaml.contains(from), "{from}");
    let yaml = yaml.replacen(from, to, 1);
    let path = Path::new("my/system.yaml");
    file::parse(path, &yaml, "mine", SystemKind::Cartpole, "")
        .unwrap_err()
        .to_string()
}

#[test]
fn a_bad_description_is_refused_naming_the_file_and_the_key() {
    let cases = [
        (
            "  - [-0.2, 0.2]\n",
            "",
            "my/system.yaml: initial_state: needs 4 ranges",
        ),
        (
            "channels: 3,",
            "style: shaded, channels: 2,",
            "image.channels: 2: shaded frames are RGB, so 3 channels",
        ),
        (
            "channels: 3,",
            "style: glossy, channels: 3,",
            "unknown variant `glossy`",
        ),
        (
            "reject_beyond: [2.399, null, null, null]",
            "reject_beyond: [2.399, null, null]",
            "reject_beyond: needs 4 entries",
        ),
        (
            "reject_beyond: [2.399,",
            "reject_beyond: [-1,",
            "reject_beyond[0]: a bound must be positive",
        ),
        (
            "  limit: 30.0",
            "  limit: 0",
            "controls.limit: 0 is not a positive number",
        ),
        (
            "    - [2.0, 0.0]",
            "    - [40.0, 0.0]",
            "controls.data_set[7]: [40.0, 0.0] is not 2 finite values within +-30",
        ),
        (
            "kp: [5.0, 29.0]",
            "kp: [5.0]",
            "task.kp: needs 2 values, got 1",
        ),
        (
            "kd: [1.0, 9.0]",
            "kd: [1.0, .nan]",
            "task.kd: entry 1 is NaN (values must be finite)",
        ),
        (
            "{name: phi, kind: angle}",
            "{name: r, kind: angle}",
            "coordinates[1].name: 'r' is empty or given twice",
        ),
        (
            "view_m: 4.8",
            "view_m: -1",
            "image.view_m: -1 is not a positive size",
        ),
        (
            "anchor: {track: 0}",
            "anchor: {link_end: 0}",
            "objects: object pole hangs from coordinate 0",
        ),
        (
            "channel: 1,",
            "channel: 7,",
            "objects: object pole draws into channel 7",
        ),
        ("kind: angle}", "kind: angel}", "my/system.yaml: line"),
        (
            "reject_beyond:",
            "reject_byond:",
            "unknown field `reject_byond`",
        ),
    ];
    for (from, to, want) in cases {
        let e = error_with(from, to);
        assert!(e.contains(want), "{from} -> {to}: {e}");
    }
}

#[test]
fn a_folder_that_is_not_there_is_named() {
    let e = file::load_dir(
        Path::new("systems/nothing"),
        "nothing",
        SystemKind::Pendulum,
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("systems/nothing/system.yaml") && e.contains("cannot read"),
        "{e}"
    );
}

/// A copy of the pendulum's folder under another name, in a temporary folder.
fn my_pendulum(root: &Path, name: &str) -> std::path::PathBuf {
    let dir = root.join(name);
    std::fs::create_dir_all(&dir).unwrap();
    for f in ["system.yaml", "model.xml"] {
        std::fs::copy(Path::new("systems/pendulum").join(f), dir.join(f)).unwrap();
    }
    dir
}

#[test]
fn a_users_folder_generates_trains_and_evaluates_like_a_built_in_system() {
    let root = tempfile::tempdir().unwrap();
    let dir = my_pendulum(root.path(), "my_pendulum");
    let path = dir.display().to_string();
    let kind: SystemKind = path.parse().unwrap();
    assert!(!kind.is_paper());
    assert_eq!(kind.name(), "my_pendulum");
    assert_eq!(
        kind.source(),
        path,
        "files name it by the path it came from"
    );
    assert_eq!(path.parse::<SystemKind>().unwrap(), kind, "loaded once");
    assert_eq!(SystemKind::load(&dir).unwrap(), kind);
    // The same description makes the pendulum's data, byte for byte.
    assert_eq!(data_hash(kind), data_hash(SystemKind::Pendulum));

    // Trains and evaluates through the same code, from a config naming it.
    let data = common::tiny_dataset(&root.path().join("data"), kind, 8, 10, 3);
    let mut sets = common::tiny_model_sets(&data);
    sets.push(format!("system={path}"));
    let cfg = Config::load(Path::new("configs/pendulum/cavae.yaml"), &sets).unwrap();
    assert_eq!(cfg.system, kind);
    let run = RunDir::new(root.path().join("run"));
    train(&cfg, &run, false, &mut |_| {}).unwrap();
    let report = lagvae::eval::evaluate_with(
        &run,
        &common::eval_on(&data),
        &DeviceChoice::Cpu.plain().unwrap(),
    )
    .unwrap();
    assert!(
        report.test_mse.is_finite() && report.test_mse > 0.0,
        "{}",
        report.test_mse
    );
    assert_eq!(report.system, "my_pendulum");
    // Its true V and M^-1 g come from MuJoCo, as for any system.
    assert!(report.potential_corr.is_some_and(f64::is_finite));
    assert!(report.input_response.is_some());
}

#[test]
fn a_folder_with_a_built_in_name_or_no_description_is_refused() {
    let root = tempfile::tempdir().unwrap();
    let dir = my_pendulum(root.path(), "pendulum");
    let e = SystemKind::load(&dir).unwrap_err().to_string();
    assert!(
        e.contains("a system named 'pendulum' is already loaded (built in)"),
        "{e}"
    );
    let e = "no_such_system"
        .parse::<SystemKind>()
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("unknown system 'no_such_system'") && e.contains("folder"),
        "{e}"
    );
}

#[test]
fn every_command_runs_on_a_users_folder() {
    let root = tempfile::tempdir().unwrap();
    let sys = my_pendulum(root.path(), "cli_pendulum")
        .display()
        .to_string();
    let (data, run) = (root.path().join("data"), root.path().join("run"));
    let (data, run) = (data.display().to_string(), run.display().to_string());
    let steps: [&[&str]; 6] = [
        &[
            "generate",
            "--system",
            &sys,
            "--out",
            &data,
            "--trajectories",
            "8",
            "--steps",
            "10",
        ],
        &[
            "train",
            "configs/pendulum/cavae.yaml",
            "--out",
            &run,
            "--set",
            &format!("system={sys}"),
            "--set",
            &format!("data={data}"),
            "--set",
            "train.epochs=1",
            "--set",
            "train.batch=8",
        ],
        &["eval", &run],
        &["predict", &run, "--steps", "5", "--rerun", "off"],
        &[
            "predict",
            &run,
            "--steps",
            "5",
            "--checkpoint",
            "latest",
            "--rerun",
            "off",
        ],
        &["control", &run, "--steps", "5", "--rerun", "off"],
    ];
    for args in steps {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_lagvae"))
            .args(args)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "lagvae {args:?}: {err}");
    }
    let summary = std::fs::read_to_string(root.path().join("run/control/summary.json")).unwrap();
    assert!(summary.contains("cli_pendulum"), "{summary}");
    // A named checkpoint's strip goes beside the default one, not over it.
    for dir in ["predict", "predict-latest"] {
        let strip = root
            .path()
            .join("run")
            .join(dir)
            .join("traj0-u0-5steps.png");
        assert!(strip.is_file(), "{}", strip.display());
    }
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_lagvae"))
        .args(["predict", &run, "--checkpoint", "epoch-7", "--rerun", "off"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("--checkpoint") && err.contains("epoch-7"),
        "{err}"
    );
}

/// Trains `kind` (an example folder under systems/) two epochs of a small
/// model from `config` on a tiny data set in `root`, and evaluates it.
fn train_and_evaluate_example(
    root: &Path,
    kind: SystemKind,
    config: &str,
) -> (RunDir, lagvae::eval::EvalReport, Vec<f64>) {
    let data = common::tiny_dataset(&root.join("data"), kind, 8, 10, 4);
    let mut sets = common::tiny_model_sets(&data);
    sets.push("train.epochs=2".into());
    let cfg = Config::load(Path::new(config), &sets).unwrap();
    assert_eq!(cfg.system, kind, "{config} names its system");
    let run = RunDir::new(root.join("run"));
    train(&cfg, &run, false, &mut |_| {}).unwrap();
    // Each epoch's mean loss, from the run's log.
    let mut sums = [(0.0, 0); 2];
    for line in std::fs::read_to_string(run.metrics()).unwrap().lines() {
        let step: lagvae::run::StepLog = serde_json::from_str(line).unwrap();
        let s = &mut sums[step.epoch as usize];
        *s = (s.0 + step.loss, s.1 + 1);
    }
    let losses = sums.iter().map(|(sum, n)| sum / *n as f64).collect();
    let report = lagvae::eval::evaluate_with(
        &run,
        &common::eval_on(&data),
        &DeviceChoice::Cpu.plain().unwrap(),
    )
    .unwrap();
    (run, report, losses)
}

#[test]
fn the_example_systems_train_evaluate_and_control_through_the_same_code() {
    // systems/double_pendulum (fully actuated) and
    // systems/underactuated_cartpole (a force on the cart only), loaded from
    // their folders by name as a user's system would be.
    for (name, controls) in [("double_pendulum", 2), ("underactuated_cartpole", 1)] {
        let kind: SystemKind = name.parse().unwrap();
        assert!(!kind.is_paper());
        let spec = kind.spec();
        assert_eq!((spec.nq(), spec.control_dim()), (2, controls), "{name}");
        let root = tempfile::tempdir().unwrap();
        let config = format!("configs/{name}/cavae.yaml");
        let (run, report, losses) = train_and_evaluate_example(root.path(), kind, &config);
        assert!(
            losses.len() == 2 && losses[1] < losses[0],
            "{name}: losses {losses:?}"
        );
        assert!(
            report.test_mse.is_finite() && report.test_mse > 0.0,
            "{name}"
        );
        // The truth read off MuJoCo stands behind the V comparison and the
        // forced response, a 2 x m matrix.
        assert!(report.potential_corr.is_some_and(f64::is_finite), "{name}");
        let ir = report.input_response.expect("a learned g");
        assert_eq!(ir.truth.len(), 2);
        assert!(ir.truth.iter().all(|row| row.len() == controls), "{ir:?}");
        assert_eq!(ir.det_true.is_some(), controls == 2, "{name}");
        let req = lagvae::control::ControlRequest {
            steps: Some(3),
            ..Default::default()
        };
        let result = lagvae::control::control_run(&run, &req);
        if controls == 2 {
            let (summary, episodes) = result.unwrap();
            assert_eq!(summary.system, name);
            assert_eq!(episodes[0].states.len(), 4, "start and 3 steps");
        } else {
            let e = result.unwrap_err().to_string();
            assert!(
                e.contains("1 control(s) for 2 coordinates") && e.contains("fully actuated"),
                "{e}"
            );
        }
    }
}

#[test]
fn a_sweep_over_the_example_systems_runs_unchanged() {
    let root = tempfile::tempdir().unwrap();
    let names = ["double_pendulum", "underactuated_cartpole"];
    for name in names {
        common::tiny_dataset(
            &root.path().join(format!("data-{name}")),
            name.parse().unwrap(),
            4,
            6,
            1,
        );
    }
    let (file, out) = (root.path().join("sweep.yaml"), root.path().join("out"));
    std::fs::write(
        &file,
        format!(
            "systems: [{}]\nvariants: [cavae, caae]\nconfigs: {}\nout: {}\nset:\n  - data={}/data-{{system}}\n  - train.epochs=1\n  - train.batch=16\n  - model.encoder_hidden=8\n  - model.content_hidden=8\n",
            names.join(", "),
            Path::new(env!("CARGO_MANIFEST_DIR")).join("configs").display(),
            out.display(),
            root.path().display()
        ),
    )
    .unwrap();
    let output = std::process::Command::new(env!("CARGO_BIN_EXE_lagvae"))
        .args(["sweep", file.to_str().unwrap(), "--jobs", "2"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "{err}");
    let table = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        table.contains("| model | double_pendulum | underactuated_cartpole |"),
        "{table}"
    );
    for row in [
        "| Lagrangian + caVAE (`cavae`) |",
        "| Lagrangian + caAE (`caae`) |",
    ] {
        let line = table.lines().find(|l| l.starts_with(row)).unwrap();
        assert_eq!(line.matches("(n=1)").count(), 2, "{line}");
    }
    // Neither system is the paper's, so no column of the paper's numbers.
    assert!(!table.contains("The paper's numbers"), "{table}");
}

#[test]
fn the_antialiased_cartpole_sees_the_cart_move_within_a_pixel() {
    use lagvae::sim::{truth::TrueModel, FrameRenderer, Simulator};
    let hard = SystemKind::Cartpole;
    let soft: SystemKind = "cartpole_antialiased".parse().unwrap();
    let render = |kind: SystemKind, s: &[f64]| {
        let mut sim = Simulator::new(kind.spec()).unwrap();
        let mut renderer = FrameRenderer::new(&sim).unwrap();
        renderer.render_state(&mut sim, s).unwrap()
    };
    // The pole upright and the cart at two places 0.03 m apart, within one
    // pixel of track (0.075 m): the hard-edged frames are the same, the
    // anti-aliased ones are not.
    let (a, b) = ([-0.02, 0.0, 0.0, 0.0], [-0.05, 0.0, 0.0, 0.0]);
    assert!(render(hard, &a) == render(hard, &b), "hard frames moved");
    let (fa, fb) = (render(soft, &a), render(soft, &b));
    assert!(fa != fb, "anti-aliased frames did not move");
    assert!(fa.iter().any(|&v| v > 0 && v < 255), "no grey level");
    // The same drawing: per channel, the covered area differs from the
    // hard frame's only on its boundary pixels, each by less than one.
    let (w, plane) = (64usize, 64 * 64);
    let fh = render(hard, &a);
    for c in 0..2 {
        let on = |p: usize| fh[c * plane + p] > 127;
        let boundary = (0..plane)
            .filter(|&p| {
                let (r, col) = (p / w, p % w);
                [(0, 1), (2, 1), (1, 0), (1, 2)].iter().any(|&(dr, dc)| {
                    let (rr, cc) = (r + dr, col + dc);
                    (1..=w).contains(&rr)
                        && (1..=w).contains(&cc)
                        && on((rr - 1) * w + cc - 1) != on(p)
                })
            })
            .count();
        let area = |f: &[u8]| {
            f[c * plane..(c + 1) * plane]
                .iter()
                .map(|&v| v as f64 / 255.0)
                .sum::<f64>()
        };
        let (hard_area, soft_area) = (area(&fh), area(&fa));
        assert!(hard_area > 3.0, "channel {c} draws nothing");
        assert!(
            (hard_area - soft_area).abs() <= boundary as f64,
            "channel {c}: {hard_area} against {soft_area}, {boundary} boundary pixels"
        );
    }
    // Scenery only: the physics are the cartpole's.
    let (th, ts) = (TrueModel::new(hard).unwrap(), TrueModel::new(soft).unwrap());
    for q in [[0.3, -0.7], [-1.0, 2.5]] {
        assert_eq!(th.mass(&q), ts.mass(&q));
        let s = [q[0], q[1], 0.4, -0.2];
        assert_eq!(
            th.acceleration(&s, &[1.0, 0.5]),
            ts.acceleration(&s, &[1.0, 0.5])
        );
    }
}

#[test]
fn shaded_frames_are_one_lit_rgb_render_over_a_backdrop() {
    use lagvae::sim::{truth::TrueModel, FrameRenderer, Simulator};
    let kind: SystemKind = "double_pendulum_shaded".parse().unwrap();
    let spec = kind.spec();
    assert_eq!(spec.image.style, lagvae::system::Style::Shaded);
    let mut sim = Simulator::new(spec).unwrap();
    let mut renderer = FrameRenderer::new(&sim).unwrap();
    let (a, b) = ([0.5, 1.2, 0.0, 0.0], [2.0, -1.0, 0.0, 0.0]);
    let fa = renderer.render_state(&mut sim, &a).unwrap();
    let plane = 64 * 64;
    let px = |f: &[u8], p: usize| [f[p], f[plane + p], f[2 * plane + p]];
    // The backdrop: no black pixel in a corner far from the rods, and a
    // checker pattern, so not one flat value.
    let corner: Vec<[u8; 3]> = (0..16)
        .flat_map(|r| (0..16).map(move |c| r * 64 + c))
        .map(|p| px(&fa, p))
        .collect();
    assert!(
        corner.iter().all(|p| p.iter().any(|&v| v > 20)),
        "{corner:?}"
    );
    assert!(corner.iter().any(|p| p != &corner[0]), "a flat backdrop");
    // The lower rod (teal: blue > green > red) hangs straight below the
    // upper one's end at q = (0, 0): its colour spans all three channels.
    let down = renderer.render_state(&mut sim, &[0.0; 4]).unwrap();
    let (r, c) = (32 + 23, 32); // 1.45 m below the pivot, 16 px a metre
    let teal = px(&down, r * 64 + c);
    assert!(
        teal[2] > teal[1] && teal[1] > teal[0] && teal[0] > 0,
        "{teal:?}"
    );
    // Deterministic, and it follows the state.
    assert_eq!(renderer.render_state(&mut sim, &a).unwrap(), fa);
    assert_ne!(renderer.render_state(&mut sim, &b).unwrap(), fa);
    // The backdrop and the lights are scenery: the dynamics are the
    // double pendulum's.
    let plain = TrueModel::new("double_pendulum".parse().unwrap()).unwrap();
    let shaded = TrueModel::new(kind).unwrap();
    for q in [[0.3, -0.7], [2.0, 1.0]] {
        assert_eq!(plain.mass(&q), shaded.mass(&q));
        let s = [q[0], q[1], 0.4, -0.2];
        assert_eq!(
            plain.acceleration(&s, &[1.0, 0.5]),
            shaded.acceleration(&s, &[1.0, 0.5])
        );
    }
}

#[test]
fn shaded_frames_train_whole_image_models_and_refuse_the_flat_frame_parts() {
    let root = tempfile::tempdir().unwrap();
    let kind: SystemKind = "double_pendulum_shaded".parse().unwrap();
    let base = "configs/double_pendulum_shaded/cavae.yaml";
    let data = common::tiny_dataset(&root.path().join("data"), kind, 6, 8, 2);
    let sets = common::tiny_model_sets(&data);
    let refused = [
        ("cavae", "model.encoder: coordinate_aware reads each object from its own channel, which needs flat frames; double_pendulum_shaded draws shaded RGB frames"),
        ("trad_encoder", "model.decoder: coordinate_aware draws each object into its own channel over black"),
        ("paig", "model.encoder: paig is evaluated by fitting"),
    ];
    for (variant, why) in refused {
        let layers = Config::variant_of(Path::new(base), variant).unwrap();
        let cfg = Config::load_layers(&layers, &sets).unwrap();
        let run = RunDir::new(root.path().join(variant));
        let e = train(&cfg, &run, false, &mut |_| {})
            .unwrap_err()
            .to_string();
        assert!(e.contains(why), "{variant}: {e}");
    }
    let layers = Config::variant_of(Path::new(base), "plain_vae").unwrap();
    let mut sets = sets;
    sets.push("train.epochs=2".into());
    let cfg = Config::load_layers(&layers, &sets).unwrap();
    let run = RunDir::new(root.path().join("plain_vae"));
    train(&cfg, &run, false, &mut |_| {}).unwrap();
    let report = lagvae::eval::evaluate_with(
        &run,
        &common::eval_on(&data),
        &DeviceChoice::Cpu.plain().unwrap(),
    )
    .unwrap();
    assert!(report.test_mse.is_finite() && report.test_mse > 0.0);
    assert!(report.potential_corr.is_some_and(f64::is_finite));
    // And it controls from shaded images.
    let req = lagvae::control::ControlRequest {
        steps: Some(3),
        ..Default::default()
    };
    let (summary, _) = lagvae::control::control_run(&run, &req).unwrap();
    assert_eq!(summary.results.len(), 1);
}

#[test]
fn reproduce_refuses_the_examples_its_pipeline_cannot_run() {
    // The paper's pipeline starts from the caVAE (flat frames) and ends in
    // the energy-based controller (full actuation).
    let root = tempfile::tempdir().unwrap();
    for (name, why) in [
        ("underactuated_cartpole", "1 control(s) for 2 coordinates"),
        ("double_pendulum_shaded", "its frames are shaded"),
    ] {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_lagvae"))
            .args(["reproduce", "--system", name, "--plan", "--out"])
            .arg(root.path().join(name))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{name}: {err}");
        assert!(
            err.contains("--system") && err.contains(why) && err.lines().count() == 1,
            "{name}: {err}"
        );
    }
}

#[test]
fn an_mjcf_that_disagrees_with_its_description_is_named_by_element() {
    // What would otherwise render as an empty channel: no such geom, the
    // wrong group, or (flat frames) a colour without the channel's.
    let cases = [
        (
            "model.xml",
            "<geom name=\"rod\"",
            "<geom name=\"stick\"",
            "objects[0].geom: the MJCF has no <geom name=\"rod\">",
        ),
        (
            "system.yaml",
            "group: 1",
            "group: 3",
            "objects[0].group: 3, but <geom name=\"rod\"> is in group 1",
        ),
        (
            "model.xml",
            "rgba=\"1 1 1 1\"",
            "rgba=\"0 1 1 1\"",
            "objects[0].channel: 0, but <geom name=\"rod\"> has rgba",
        ),
        (
            "model.xml",
            "timestep=\"0.005\"",
            "timestep=\"0.003\"",
            "the MJCF's <option timestep=\"0.003\"> does not divide",
        ),
    ];
    for (i, (file, from, to, want)) in cases.into_iter().enumerate() {
        let root = tempfile::tempdir().unwrap();
        let dir = my_pendulum(root.path(), &format!("bad_pendulum_{i}"));
        let text = std::fs::read_to_string(dir.join(file)).unwrap();
        assert!(text.contains(from), "{from}");
        std::fs::write(dir.join(file), text.replacen(from, to, 1)).unwrap();
        let kind = SystemKind::load(&dir).unwrap();
        let e = match lagvae::sim::Simulator::new(kind.spec()) {
            Ok(_) => panic!("{to}: accepted"),
            Err(e) => e.to_string(),
        };
        assert!(e.contains(&format!("bad_pendulum_{i}: {want}")), "{e}");
    }
}
