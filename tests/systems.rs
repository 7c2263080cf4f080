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
    let report =
        lagvae::eval::evaluate_with(&run, Some(&data), None, &DeviceChoice::Cpu.plain().unwrap())
            .unwrap();
    assert!(
        report.test_mse.is_finite() && report.test_mse > 0.0,
        "{}",
        report.test_mse
    );
    assert_eq!(report.system, "my_pendulum");
    // No closed-form equations for it: no V comparison, and it says so by
    // leaving the fields empty rather than comparing against another system.
    assert!(report.potential_corr.is_none());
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
    let steps: [&[&str]; 5] = [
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
}
