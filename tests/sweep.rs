//! Sweeps through the binary: a small sweep completes and writes its table,
//! a rerun does not redo a finished trial, bad sweep files are one line and
//! exit code 2.
mod common;

use lagvae::system::SystemKind;
use std::path::Path;
use std::process::Command;

fn lagvae(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_lagvae"))
        .args(args)
        .output()
        .expect("lagvae runs")
}

fn configs_dir() -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("configs")
        .display()
        .to_string()
}

/// A sweep of the caAE over a tiny pendulum data set in `dir`, one epoch of
/// small networks a trial, `grid` the YAML of its grid (or empty). Returns
/// the sweep file and its out folder.
fn one_epoch_caae_sweep(dir: &Path, grid: &str) -> (std::path::PathBuf, std::path::PathBuf) {
    let data_dir = common::tiny_dataset(&dir.join("data"), SystemKind::Pendulum, 4, 6, 2);
    let (file, out) = (dir.join("sweep.yaml"), dir.join("out"));
    std::fs::write(
        &file,
        format!(
            "systems: [pendulum]\nvariants: [caae]\nconfigs: {}\nout: {}\n{grid}set:\n  - data={}\n  - train.epochs=1\n  - train.batch=16\n  - model.encoder_hidden=8\n  - model.content_hidden=8\n",
            configs_dir(),
            out.display(),
            data_dir.display()
        ),
    )
    .unwrap();
    (file, out)
}

#[test]
fn a_small_sweep_completes_writes_its_table_and_skips_finished_trials() {
    let dir = tempfile::tempdir().unwrap();
    let data_dir = common::tiny_dataset(&dir.path().join("data"), SystemKind::Pendulum, 6, 8, 9);
    let out = dir.path().join("out");
    let file = dir.path().join("small.yaml");
    std::fs::write(
        &file,
        format!(
            "systems: [pendulum]\nvariants: [cavae, caae]\nconfigs: {}\nout: {}\ngrid:\n  train.seed: [0, 1]\nset:\n  - data={}\n  - train.epochs=2\n  - train.batch=16\n  - model.encoder_hidden=16\n  - model.content_hidden=16\n",
            configs_dir(),
            out.display(),
            data_dir.display()
        ),
    )
    .unwrap();
    let f = file.to_str().unwrap();
    let listed = lagvae(&["sweep", f, "--dry-run"]);
    assert!(listed.status.success());
    let listing = String::from_utf8_lossy(&listed.stdout).to_string();
    assert_eq!(listing.lines().count(), 4, "{listing}");
    assert!(listing.contains("pendulum-caae_seed1"), "{listing}");

    // As if a first run stopped after its first trial.
    let first = lagvae(&["sweep", f, "--trial", "0"]);
    assert!(
        first.status.success(),
        "{}",
        String::from_utf8_lossy(&first.stderr)
    );
    // --status: the finished trial's epochs, nothing for the others yet.
    let status = lagvae(&["sweep", f, "--status"]);
    let status = String::from_utf8_lossy(&status.stdout).to_string();
    let rows: Vec<Vec<&str>> = status.lines().map(|l| l.split('\t').collect()).collect();
    assert_eq!(rows.len(), 4, "{status}");
    assert_eq!(
        (rows[0][1], rows[0][4], rows[1][1], rows[1][4]),
        ("done", "epochs 2/2", "pending", ""),
        "{status}"
    );
    let metrics = out.join("pendulum-cavae_seed0").join("metrics.jsonl");
    let before = (
        std::fs::read(&metrics).unwrap(),
        std::fs::metadata(&metrics).unwrap().modified().unwrap(),
    );

    let all = lagvae(&["sweep", f, "--jobs", "2"]);
    let err = String::from_utf8_lossy(&all.stderr).to_string();
    assert!(all.status.success(), "{err}");
    assert!(err.contains("1 finished, running 3"), "{err}");
    let after = (
        std::fs::read(&metrics).unwrap(),
        std::fs::metadata(&metrics).unwrap().modified().unwrap(),
    );
    assert_eq!(before, after, "the finished trial was run again");

    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    let csv = std::fs::read_to_string(out.join("report.csv")).unwrap();
    assert!(
        md.contains("| Lagrangian + caVAE (`cavae`) |")
            && md.contains("| Lagrangian + caAE (`caae`) |")
            && md.contains("(n=2)"),
        "{md}"
    );
    // Next to ours, the paper's numbers for the same rows.
    assert!(
        md.contains("| Lagrangian + caVAE (`cavae`) | 1.834 / 1.867 |")
            && md.contains("| Lagrangian + caAE (`caae`) | 1.860 / 1.896 |"),
        "{md}"
    );
    assert_eq!(csv.lines().count(), 3, "{csv}");
    // The learned-nothing rows, from the trials' eval.json. On the
    // training windows the mean training frame is the best constant
    // frame, so it scores below black frames there.
    let nothing_rows = |md: &str| -> Vec<String> {
        md.lines()
            .filter(|l| l.starts_with("| *black frames") || l.starts_with("| *the mean training"))
            .map(String::from)
            .collect()
    };
    let rows = nothing_rows(&md);
    assert_eq!(rows.len(), 2, "{md}");
    let trial0 = out.join("pendulum-cavae_seed0").join("eval.json");
    let mut r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&trial0).unwrap()).unwrap();
    let black = r["reference"]["black"][1].as_f64().unwrap();
    let (black_train, mean_train) = (
        r["reference"]["black"][0].as_f64().unwrap(),
        r["reference"]["mean_frame"][0].as_f64().unwrap(),
    );
    assert!(black_train > mean_train && mean_train > 0.0, "{r}");
    assert!(
        rows[0].ends_with(&format!(" / {:.3} |", black * 1e3)),
        "{rows:?} {black}"
    );
    // An eval.json from before the reference: the report computes it from the
    // trial's data, to the same numbers.
    for seed in ["cavae_seed0", "cavae_seed1", "caae_seed0", "caae_seed1"] {
        let p = out.join(format!("pendulum-{seed}")).join("eval.json");
        let mut v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
        v.as_object_mut().unwrap().remove("reference");
        std::fs::write(&p, v.to_string()).unwrap();
    }
    r.as_object_mut().unwrap().remove("reference");
    assert!(lagvae(&["sweep", f, "--report"]).status.success());
    let md_again = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert_eq!(nothing_rows(&md_again), rows);
    // The learned angle's error after the fit, per row, in both files.
    let coords = &md[md
        .find("Learned coordinates")
        .expect("the coordinate table")..];
    assert_eq!(
        coords.lines().filter(|l| l.contains(" rad |")).count(),
        2,
        "{coords}"
    );
    for line in csv.lines().skip(1) {
        let cols: Vec<&str> = line.split(',').collect();
        let err: f64 = cols[7].strip_prefix("phi=").expect(line).parse().unwrap();
        assert!(err.is_finite() && err >= 0.0, "{line}");
        assert_eq!(cols[2], "2", "{line}");
        let test_mean: f64 = cols[5].parse().unwrap();
        assert!(test_mean.is_finite() && test_mean > 0.0, "{line}");
    }
    // Everything finished: a rerun runs nothing.
    let again = lagvae(&["sweep", f]);
    assert!(String::from_utf8_lossy(&again.stderr).contains("4 finished, running 0"));

    // Figures: one strip per variant, from its seed-0 trial, and one
    // horizon curve each; every linked file exists.
    let figs = lagvae(&[
        "sweep",
        f,
        "--report",
        "--figures",
        "--figure-trajectories",
        "2",
    ]);
    assert!(
        figs.status.success(),
        "{}",
        String::from_utf8_lossy(&figs.stderr)
    );
    let md = std::fs::read_to_string(out.join("figures.md")).unwrap();
    let links: Vec<&str> = md
        .split("](")
        .skip(1)
        .map(|s| &s[..s.find(')').unwrap()])
        .collect();
    assert_eq!(links.len(), 3, "{md}");
    for l in &links {
        assert!(out.join(l).is_file(), "{l} is linked but missing");
    }
    for name in ["pendulum-cavae_seed0", "pendulum-caae_seed0"] {
        assert!(
            links.contains(&format!("figures/pendulum/predict_{name}.png").as_str()),
            "{md}"
        );
    }
    let csv = std::fs::read_to_string(out.join("figures/pendulum/mse_horizon.csv")).unwrap();
    let mut curves: Vec<&str> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap())
        .collect();
    curves.dedup();
    assert_eq!(curves.len(), 2, "{csv}");
    assert!(csv.lines().skip(1).all(|l| l
        .rsplit(',')
        .next()
        .unwrap()
        .parse::<f64>()
        .unwrap()
        .is_finite()));

    // A trial whose RK4 rollouts diverged on some test windows (as a
    // plain-decoder model's can): the cell says so, the CSV counts them.
    let path = out.join("pendulum-caae_seed1").join("eval.json");
    let mut r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    let test_windows = r["windows"][1].as_u64().unwrap();
    r["diverged"] = serde_json::json!([0, 3]);
    std::fs::write(&path, r.to_string()).unwrap();
    assert!(lagvae(&["sweep", f, "--report"]).status.success());
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    let want = format!(
        "(n=2; RK4 diverged on 3 of {} test windows, left out)",
        2 * test_windows
    );
    let row = md
        .lines()
        .find(|l| l.starts_with("| Lagrangian + caAE (`caae`) |") && l.contains("+-"))
        .expect(&md);
    assert!(row.contains(&want), "{row}");
    let csv = std::fs::read_to_string(out.join("report.csv")).unwrap();
    let column = csv
        .lines()
        .next()
        .unwrap()
        .split(',')
        .position(|c| c == "test_windows_diverged")
        .expect(&csv);
    let last = |variant: &str| {
        let line = csv.lines().find(|l| l.starts_with(variant)).expect(&csv);
        line.split(',').nth(column).unwrap().to_string()
    };
    assert_eq!(
        (last("caae,"), last("cavae,")),
        ("3".into(), "0".into()),
        "{csv}"
    );
}

#[test]
fn bad_sweep_files_are_one_line_and_exit_code_2() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        ("unknown variant", "systems: [pendulum]\nvariants: [cavae, nosuch]\nconfigs: {C}\ngrid:\n  train.seed: [0]\n", "unknown variant 'nosuch'"),
        ("empty grid", "systems: [pendulum]\nvariants: [cavae]\nconfigs: {C}\ngrid:\n  train.seed: []\n", "grid.train.seed is empty"),
        ("duplicate trials", "systems: [pendulum]\nvariants: [cavae, cavae]\nconfigs: {C}\ngrid:\n  train.seed: [0]\n", "would share the run folder"),
        ("unknown key", "systems: [pendulum]\nvariants: [cavae]\nconfigs: {C}\ngrid:\n  train.sed: [0]\n", "unknown key 'train.sed'"),
        ("unknown system", "systems: [pendulm]\nvariants: [cavae]\nconfigs: {C}\n", "pendulm"),
    ];
    for (what, text, want) in cases {
        let file = dir.path().join("bad.yaml");
        std::fs::write(&file, text.replace("{C}", &configs_dir())).unwrap();
        let out = lagvae(&["sweep", file.to_str().unwrap(), "--dry-run"]);
        let err = String::from_utf8_lossy(&out.stderr).to_string();
        assert_eq!(out.status.code(), Some(2), "{what}: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{what}: {err}");
        assert!(err.contains(want), "{what}: {err}");
    }
}

#[test]
fn a_failing_trial_is_reported_and_the_others_finish() {
    let dir = tempfile::tempdir().unwrap();
    let data_dir = common::tiny_dataset(&dir.path().join("data"), SystemKind::Pendulum, 4, 6, 10);
    let out = dir.path().join("out");
    let file = dir.path().join("lr.yaml");
    // lr 1e12 diverges: that trial stops with a NaN loss.
    std::fs::write(
        &file,
        format!(
            "systems: [pendulum]\nvariants: [caae]\nconfigs: {}\nout: {}\ngrid:\n  train.lr: [1.0e-3, 1.0e12]\nset:\n  - data={}\n  - train.epochs=3\n  - train.batch=8\n  - model.encoder_hidden=16\n  - model.content_hidden=16\n",
            configs_dir(),
            out.display(),
            data_dir.display()
        ),
    )
    .unwrap();
    let run = lagvae(&["sweep", file.to_str().unwrap(), "--jobs", "2"]);
    let err = String::from_utf8_lossy(&run.stderr).to_string();
    assert_eq!(run.status.code(), Some(2), "{err}");
    assert!(
        err.contains("FAILED") && err.contains("1 of 2 trials failed"),
        "{err}"
    );
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains("(n=1)") && md.contains("failed"), "{md}");
    let failed: Vec<_> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.join("error.txt").is_file())
        .collect();
    assert_eq!(failed.len(), 1, "{failed:?}");
    let why = std::fs::read_to_string(failed[0].join("error.txt")).unwrap();
    assert!(why.contains("loss term"), "{why}");
}

#[test]
fn the_committed_sweeps_load() {
    use lagvae::sweep::Sweep;
    let ablations = Sweep::load(Path::new("configs/sweeps/ablations.yaml")).unwrap();
    assert_eq!(ablations.trials.len(), 3 * 8 * 3);
    let smoke = Sweep::load(Path::new("configs/sweeps/smoke.yaml")).unwrap();
    assert_eq!(smoke.trials.len(), 3 * 8);
    assert!(smoke
        .trials
        .iter()
        .all(|t| t.sets[0] == format!("data=data/smoke-{}", t.system)));
}

#[test]
fn every_committed_sweep_resolves_every_trial_config() {
    use lagvae::sweep::Sweep;
    let files = common::yaml_files(std::path::Path::new("configs/sweeps"));
    // The two named above, the two budget tables, PAIG's two-DOF trials.
    for name in [
        "ablations",
        "smoke",
        "pendulum_ablations",
        "two_dof_ablations",
        "two_dof_paig",
    ] {
        assert!(
            files.iter().any(|f| f.file_stem().unwrap() == name),
            "configs/sweeps/{name}.yaml missing from {files:?}"
        );
    }
    for f in &files {
        let sw = Sweep::load(f).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        assert!(!sw.trials.is_empty(), "{}", f.display());
        for t in &sw.trials {
            let cfg = t
                .load_config()
                .unwrap_or_else(|e| panic!("{} trial {}: {e}", f.display(), t.name));
            assert_eq!(cfg.system, t.system, "{} trial {}", f.display(), t.name);
        }
    }
    let paig = Sweep::load(Path::new("configs/sweeps/two_dof_paig.yaml")).unwrap();
    assert_eq!(paig.trials.len(), 2 * 3);
    assert!(paig.trials.iter().all(|t| t.variant == "paig"));
}

#[test]
fn a_trial_held_by_a_live_process_is_not_started_twice() {
    use lagvae::sweep::{self, Status, Sweep};
    use lagvae::viewer::RerunMode;
    let dir = tempfile::tempdir().unwrap();
    let (file, _) = one_epoch_caae_sweep(dir.path(), "");
    let sw = Sweep::load(&file).unwrap();
    let trial = &sw.trials[0].dir;
    std::fs::create_dir_all(trial).unwrap();
    // Another process's lock (taken here, as the OS sees one holder per
    // open file description).
    let holder = std::fs::File::create(trial.join(".lock")).unwrap();
    holder.lock().unwrap();
    assert_eq!(sw.status(0), Status::Running);
    let e = sweep::run_trial(&sw, 0, &RerunMode::Off, None)
        .unwrap_err()
        .to_string();
    assert!(e.contains("live process"), "{e}");
    assert!(
        !trial.join("error.txt").exists(),
        "a refused start writes nothing"
    );
    // The local executor leaves it to its owner.
    let failed = sweep::run_local(
        &sw,
        Path::new(env!("CARGO_BIN_EXE_lagvae")),
        (1, 1),
        &RerunMode::Off,
        &mut |i, _| panic!("trial {i} was started"),
    )
    .unwrap();
    assert!(failed.is_empty());
    // Released (as when its process dies), the trial runs.
    drop(holder);
    let first = sweep::run_trial(&sw, 0, &RerunMode::Off, None).unwrap();
    assert!(!first.already_done);
    assert_eq!(sw.status(0), Status::Done);
    // Asked again (a resubmitted job array), a finished trial is neither
    // trained nor evaluated: the stored report comes back as it is.
    let path = trial.join("eval.json");
    let mut stored: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    stored["test_mse"] = serde_json::json!(123.0);
    std::fs::write(&path, stored.to_string()).unwrap();
    let again = sweep::run_trial(&sw, 0, &RerunMode::Off, None).unwrap();
    assert!(again.already_done);
    assert_eq!(again.report.test_mse, 123.0);
    assert_eq!(std::fs::read_to_string(&path).unwrap(), stored.to_string());
}

#[test]
fn a_local_sweep_runs_its_trials_with_its_own_binary_even_if_the_file_is_replaced() {
    use std::os::unix::fs::PermissionsExt;
    let dir = tempfile::tempdir().unwrap();
    let (file, _) = one_epoch_caae_sweep(dir.path(), "grid:\n  train.seed: [0, 1]\n");
    let exe = dir.path().join("lagvae");
    std::fs::copy(env!("CARGO_BIN_EXE_lagvae"), &exe).unwrap();
    let sweep = Command::new(&exe)
        .args([
            "sweep",
            file.to_str().unwrap(),
            "--jobs",
            "1",
            "--rerun",
            "off",
        ])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // As `cargo build` does: a new file where the running binary was, here
    // one that fails. The trials must still run the binary the sweep runs.
    std::fs::remove_file(&exe).unwrap();
    std::fs::write(&exe, "#!/bin/sh\nexit 7\n").unwrap();
    std::fs::set_permissions(&exe, std::fs::Permissions::from_mode(0o755)).unwrap();
    let out = sweep.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    let sw = lagvae::sweep::Sweep::load(&file).unwrap();
    for i in 0..2 {
        assert_eq!(sw.status(i), lagvae::sweep::Status::Done, "{err}");
    }
}

#[test]
fn a_listing_read_only_in_part_is_no_error() {
    // As `lagvae sweep F --dry-run | head -1`: the reader is gone before the
    // listing is written. That is a normal exit, not a panic.
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/sweeps/smoke.yaml");
    for flag in ["--dry-run", "--status"] {
        common::runs_with_its_reader_gone(&["sweep", file.to_str().unwrap(), flag]);
    }
}

#[test]
fn report_rows_keep_the_sweep_files_order_of_grid_values() {
    let dir = tempfile::tempdir().unwrap();
    // As text "0.0001" sorts before "0.001"; the file lists 0.001 first.
    let (file, out) = one_epoch_caae_sweep(dir.path(), "grid:\n  train.lr: [1.0e-3, 1.0e-4]\n");
    let run = lagvae(&["sweep", file.to_str().unwrap(), "--rerun", "off"]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    let at = |v: &str| md.find(&format!("(train.lr={v}) |")).expect(&md);
    assert!(at("0.001") < at("0.0001"), "{md}");
}

#[test]
fn trials_finished_elsewhere_count_through_their_records() {
    let dir = tempfile::tempdir().unwrap();
    let (file, out) = one_epoch_caae_sweep(dir.path(), "grid:\n  train.seed: [0, 1]\n");
    let (f, records) = (file.to_str().unwrap(), dir.path().join("records"));
    let r = records.to_str().unwrap();
    // Machine A runs trial 0 and keeps its record.
    let first = lagvae(&["sweep", f, "--trial", "0", "--records", r]);
    assert!(
        first.status.success(),
        "{}",
        String::from_utf8_lossy(&first.stderr)
    );
    let record_file = records.join("pendulum-caae_seed0.json");
    let record: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&record_file).unwrap()).unwrap();
    let eval: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("pendulum-caae_seed0").join("eval.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(record["eval"]["test_mse"], eval["test_mse"]);
    assert_eq!(record["epochs"], 1);
    let built = record["lagvae"].as_str().unwrap();
    assert!(
        built.starts_with(env!("CARGO_PKG_VERSION")) && built.contains(" (git "),
        "{built}"
    );
    assert!(record["config"].as_str().unwrap().contains("seed: 0"));
    assert_eq!(
        record["machines"],
        serde_json::json!([lagvae::platform::host::describe()])
    );
    // A later report leaves an existing record as it was written.
    let stamp = std::fs::metadata(&record_file).unwrap().modified().unwrap();
    assert!(lagvae(&["sweep", f, "--report", "--records", r])
        .status
        .success());
    assert_eq!(
        std::fs::metadata(&record_file).unwrap().modified().unwrap(),
        stamp
    );
    // Machine B has the records but none of A's run folders.
    std::fs::remove_dir_all(&out).unwrap();
    let listed = lagvae(&["sweep", f, "--dry-run", "--records", r]);
    let listing = String::from_utf8_lossy(&listed.stdout).to_string();
    let states: Vec<&str> = listing
        .lines()
        .map(|l| l.split('\t').nth(1).unwrap())
        .collect();
    assert_eq!(states, ["Recorded", "Pending"], "{listing}");
    let all = lagvae(&["sweep", f, "--records", r]);
    let err = String::from_utf8_lossy(&all.stderr).to_string();
    assert!(all.status.success(), "{err}");
    assert!(err.contains("1 finished, running 1"), "{err}");
    assert!(
        !out.join("pendulum-caae_seed0").exists(),
        "the recorded trial ran again"
    );
    // Asked for by number, a recorded trial is not trained again either.
    let one = lagvae(&["sweep", f, "--trial", "0", "--records", r]);
    let said =
        String::from_utf8_lossy(&one.stdout).to_string() + &String::from_utf8_lossy(&one.stderr);
    assert!(
        one.status.success() && said.contains("already finished, not rerun"),
        "{said}"
    );
    assert!(!out.join("pendulum-caae_seed0").exists(), "{said}");
    assert!(records.join("pendulum-caae_seed1.json").is_file());
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        md.contains("(n=2)")
            && md.contains("1 of the trials in the table")
            && md.contains(&format!(
                "Trained on: {}.",
                lagvae::platform::host::describe()
            )),
        "{md}"
    );
    // A record from before machines were kept: the table says it mixes.
    let mut old: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&record_file).unwrap()).unwrap();
    old.as_object_mut().unwrap().remove("machines");
    std::fs::write(&record_file, serde_json::to_string_pretty(&old).unwrap()).unwrap();
    assert!(lagvae(&["sweep", f, "--report", "--records", r])
        .status
        .success());
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        md.contains("(n=2)")
            && md.contains(&format!(
                "Trained on (a trial repeats bit for bit where the L1 data cache and SIMD level are the same, not elsewhere): {}: 1 trial; not recorded",
                lagvae::platform::host::describe()
            ))
            && md.contains("not recorded (trained before machines were kept): 1 trial"),
        "{md}"
    );
    // Without the records only this machine's trial counts.
    let alone = lagvae(&["sweep", f, "--report"]);
    assert!(alone.status.success());
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains("(n=1)") && md.contains("1 pending"), "{md}");
    // A record of other settings stands for no trial of this sweep: left
    // out, and said.
    let text = std::fs::read_to_string(&record_file).unwrap();
    std::fs::write(
        &record_file,
        text.replace("train.epochs=1", "train.epochs=9"),
    )
    .unwrap();
    let mixed = lagvae(&["sweep", f, "--report", "--records", r]);
    assert!(mixed.status.success());
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        md.contains("(n=1)")
            && md.contains("A record left out:")
            && md.contains("pendulum-caae_seed0.json")
            && md.contains(
                "--set train.epochs=9, where the sweep now asks for --set train.epochs=1;"
            ),
        "{md}"
    );
}

#[test]
fn a_run_folder_without_its_config_gets_no_guessed_record() {
    let dir = tempfile::tempdir().unwrap();
    let (file, out) = one_epoch_caae_sweep(dir.path(), "grid:\n  train.seed: [0]\n");
    let (f, records) = (file.to_str().unwrap(), dir.path().join("records"));
    let first = lagvae(&["sweep", f]);
    assert!(
        first.status.success(),
        "{}",
        String::from_utf8_lossy(&first.stderr)
    );
    let run = out.join("pendulum-caae_seed0");
    std::fs::remove_file(run.join("config.yaml")).unwrap();
    // The report names the missing file and still counts the trial from
    // its run folder; no record stands in with a config it did not run.
    let later = lagvae(&[
        "sweep",
        f,
        "--report",
        "--records",
        records.to_str().unwrap(),
    ]);
    assert!(
        later.status.success(),
        "{}",
        String::from_utf8_lossy(&later.stderr)
    );
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        md.contains("(n=1)")
            && md.contains("No record written for trial 'pendulum-caae_seed0'")
            && md.contains(&run.join("config.yaml").display().to_string()),
        "{md}"
    );
    assert!(!records.join("pendulum-caae_seed0.json").exists());
}

#[test]
fn out_on_the_command_line_moves_the_trials_and_reaches_them() {
    let dir = tempfile::tempdir().unwrap();
    let (file, in_file) = one_epoch_caae_sweep(dir.path(), "");
    let elsewhere = dir.path().join("elsewhere");
    let (f, o) = (file.to_str().unwrap(), elsewhere.to_str().unwrap());
    let run = lagvae(&["sweep", f, "--out", o]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    // The trial (run by a child process) and the report went to --out, not
    // to the file's out:.
    assert!(elsewhere.join("pendulum-caae").join("eval.json").is_file());
    assert!(elsewhere.join("report.md").is_file());
    assert!(!in_file.exists(), "nothing in the sweep file's out folder");
    // --status with the same --out sees the finished trial; without it, not.
    let status = |extra: &[&str]| {
        let mut args = vec!["sweep", f, "--status"];
        args.extend_from_slice(extra);
        String::from_utf8_lossy(&lagvae(&args).stdout).to_string()
    };
    assert!(
        status(&["--out", o]).contains("\tdone\t"),
        "{}",
        status(&["--out", o])
    );
    assert!(status(&[]).contains("\tpending\t"), "{}", status(&[]));
}
