//! The `lagvae` binary: happy paths write what they promise; bad input gives
//! one clear line on stderr and exit code 2, never a panic or a stray file.
#![allow(clippy::approx_constant)] // the reference samples angles in +-3.14
use std::path::Path;
use std::process::{Command, Output};

mod common;

fn lagvae(args: &[&str]) -> Output {
    lagvae_with(args, &[])
}

/// `lagvae` with extra environment variables.
fn lagvae_with(args: &[&str], env: &[(&str, &str)]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_lagvae"))
        .args(args)
        .envs(env.iter().copied())
        .output()
        .expect("run lagvae")
}

/// Asserts a clean failure: exit 2, one line starting with `error:` that
/// contains `needle`, no panic.
fn fails_with(args: &[&str], needle: &str) {
    fails_with_env(args, &[], needle);
}

/// [`fails_with`] with extra environment variables.
fn fails_with_env(args: &[&str], env: &[(&str, &str)], needle: &str) {
    let out = lagvae_with(args, env);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?}: stderr {err}");
    assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
    let lines: Vec<_> = err.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "{args:?}: expected one line, got {err}");
    assert!(lines[0].starts_with("error: "), "{args:?}: {err}");
    assert!(
        lines[0].contains(needle),
        "{args:?}: '{needle}' not in {err}"
    );
}

fn files_in(dir: &Path) -> Vec<String> {
    let mut v: Vec<_> = std::fs::read_dir(dir)
        .map(|r| {
            r.map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

#[test]
fn generate_writes_both_splits_and_inspect_reads_them() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("pend");
    let o = lagvae(&[
        "generate",
        "--system",
        "pendulum",
        "--out",
        out.to_str().unwrap(),
        "--trajectories",
        "4",
        "--steps",
        "6",
        "--seed",
        "3",
        "--workers",
        "2",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(files_in(&out), ["test.safetensors", "train.safetensors"]);
    let o = lagvae(&["inspect", out.join("test.safetensors").to_str().unwrap()]);
    assert!(o.status.success());
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["images"], serde_json::json!([5, 2, 6, 1, 32, 32]));
    assert_eq!(v["split"], "test");
    assert_eq!(v["seed"], 3);
}

#[test]
fn render_writes_an_upscaled_png() {
    let dir = tempfile::tempdir().unwrap();
    for (system, state, size, color) in [
        ("pendulum", "0.5", 32, image::ColorType::L8),
        ("cartpole", "0.5,-1,0,0", 64, image::ColorType::Rgb8),
        ("acrobot", "-1,0.5", 64, image::ColorType::Rgb8),
    ] {
        let p = dir.path().join(format!("{system}.png"));
        let o = lagvae(&[
            "render",
            "--system",
            system,
            "--state",
            state,
            "--out",
            p.to_str().unwrap(),
            "--scale",
            "3",
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let img = image::open(&p).unwrap();
        assert_eq!((img.width(), img.height()), (3 * size, 3 * size));
        assert_eq!(img.color(), color);
    }
}

#[test]
fn simulate_prints_the_trajectory() {
    let o = lagvae(&[
        "simulate",
        "--system",
        "cartpole",
        "--state",
        "0,3.14,0,0",
        "--control",
        "1,-2",
        "--steps",
        "4",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let states = v["states"].as_array().unwrap();
    assert_eq!(states.len(), 4);
    assert_eq!(states[0], serde_json::json!([0.0, 3.14, 0.0, 0.0]));
    assert_eq!(v["time"], serde_json::json!([0.0, 0.05, 0.1, 0.15]));
    assert_eq!(
        v["state_layout"],
        serde_json::json!(["r", "phi", "rdot", "phidot"])
    );
    // The cart force pushes toward +r.
    assert!(states[3][0].as_f64().unwrap() > 0.0);
}

#[test]
fn output_read_only_in_part_is_no_error() {
    // As `lagvae simulate ... | head -c 1`: the reader is gone before the
    // output is written. The command finishes normally instead of panicking
    // ("failed printing to stdout").
    common::runs_with_its_reader_gone(&[
        "simulate", "--system", "pendulum", "--state", "1,0", "--steps", "2000",
    ]);
}

/// `fails_with` for a command line written as one string (no spaces in paths).
fn line_fails_with(line: &str, needle: &str) {
    let args: Vec<&str> = line.split_whitespace().collect();
    fails_with(&args, needle);
}

#[test]
fn bad_input_is_one_line_and_exit_code_2() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let ds = d.display();
    let png = format!("{ds}/x.png");
    // An output folder below a regular file cannot exist.
    std::fs::write(d.join("blocker"), b"").unwrap();
    for (line, needle) in [
        (
            format!("render --system double-pendulum --state 0 --out {png}"),
            "unknown system 'double-pendulum'",
        ),
        (
            format!("render --system acrobot --state 1,2,3 --out {png}"),
            "expects 4 values",
        ),
        (
            format!("render --system pendulum --state nan --out {png}"),
            "finite",
        ),
        (
            format!("render --system pendulum --state abc --out {png}"),
            "'abc' is not a number",
        ),
        (
            format!("render --system pendulum --state 0 --out {png} --scale 0"),
            "--scale",
        ),
        (
            format!("render --system pendulum --state 0 --out {ds}/blocker/f.png"),
            "f.png",
        ),
        ("simulate --system pendulum --state 0,inf".into(), "finite"),
        (
            "reproduce --plan --budget epochs=zero".into(),
            "--budget: 'epochs=zero'",
        ),
        (
            "reproduce --plan --budget steps=3".into(),
            "expected epochs=N",
        ),
        (
            "simulate --system pendulum --state 0,0 --control 1,2".into(),
            "expects 1 values",
        ),
        (
            "simulate --system pendulum --state 0,0 --control 99".into(),
            "actuator range",
        ),
        (
            "simulate --system cartpole --state 0,0".into(),
            "expects 4 values",
        ),
        (
            format!("generate --system nope --out {ds}/o"),
            "unknown system",
        ),
        (
            format!("generate --system pendulum --out {ds}/o --test-fraction 1.5"),
            "--test-fraction",
        ),
        (
            format!(
                "generate --system pendulum --out {ds}/blocker/data --trajectories 2 --steps 2"
            ),
            "cannot create output folder",
        ),
        (
            format!("inspect {ds}/absent.safetensors"),
            "absent.safetensors",
        ),
        // Tuning reported on the starts it chose on, or a malformed filter.
        (
            "tune pretrained/pendulum --report-seed 0".into(),
            "--report-seed: 0 is the seed the setting is chosen on",
        ),
        (
            "tune pretrained/pendulum --filter 0.3".into(),
            "--filter: expects none or ALPHA,BETA, got 1 values",
        ),
        (
            "tune pretrained/pendulum --filter 0.9,3".into(),
            "--filter: alpha 0.9, beta 3",
        ),
        // --resume of a folder with nothing to resume (a typo) is refused
        // before anything trains, naming the folder.
        (
            format!("train configs/pendulum/cavae.yaml --out {ds}/typo --resume --rerun off"),
            "typo holds no checkpoint to resume",
        ),
    ] {
        line_fails_with(&line, needle);
    }
    assert!(!d.join("typo").exists(), "the refused run wrote nothing");

    // Truncated and foreign data set files.
    let good = d.join("good");
    let made = lagvae(&[
        "generate",
        "--system",
        "pendulum",
        "--out",
        good.to_str().unwrap(),
        "--trajectories",
        "2",
        "--steps",
        "2",
    ]);
    assert!(made.status.success());
    let bytes = std::fs::read(good.join("train.safetensors")).unwrap();
    std::fs::write(d.join("cut.safetensors"), &bytes[..bytes.len() / 2]).unwrap();
    line_fails_with(
        &format!("inspect {ds}/cut.safetensors"),
        "not a safetensors file",
    );
    std::fs::write(
        d.join("foreign.safetensors"),
        b"\x10\x00\x00\x00\x00\x00\x00\x00{\"a\":1}        ",
    )
    .unwrap();
    line_fails_with(
        &format!("inspect {ds}/foreign.safetensors"),
        "foreign.safetensors",
    );

    // None of the failures left a file (or temp file) behind.
    assert_eq!(
        files_in(d),
        ["blocker", "cut.safetensors", "foreign.safetensors", "good"]
    );
    assert_eq!(files_in(&good), ["test.safetensors", "train.safetensors"]);
}

#[test]
fn bad_configs_are_one_line_and_exit_code_2() {
    let dir = tempfile::tempdir().unwrap();
    let good = std::fs::read_to_string("configs/pendulum/cavae.yaml").unwrap();
    let cases = [
        (
            "syntax.yaml",
            good.replace("  lr: 1.0e-3", "  lr: [1.0e-3"),
            "syntax.yaml",
        ),
        (
            "unknown.yaml",
            good.replace("  lr: 1.0e-3", "  lr: 1.0e-3\n  learning_rate: 0.1"),
            "unknown field `learning_rate`",
        ),
        (
            "type.yaml",
            good.replace("  batch: 512", "  batch: lots"),
            "train.batch",
        ),
        (
            "system.yaml",
            good.replace("system: pendulum", "system: triple-pendulum"),
            "unknown system",
        ),
        (
            "nodata.yaml",
            good.replace("data: data/pendulum", "data: /nonexistent/folder"),
            "does not exist",
        ),
    ];
    for (name, text, needle) in cases {
        let p = dir.path().join(name);
        std::fs::write(&p, text).unwrap();
        let out = dir.path().join(format!("run-{name}"));
        fails_with(
            &["train", p.to_str().unwrap(), "--out", out.to_str().unwrap()],
            needle,
        );
    }
    // Line numbers point into the file.
    let out = lagvae(&["train", dir.path().join("type.yaml").to_str().unwrap()]);
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("line "),
        "no line number"
    );
    let cfg = "configs/pendulum/cavae.yaml";
    fails_with(
        &["train", cfg, "--set", "train.nope=1"],
        "unknown key 'train.nope'",
    );
    fails_with(&["train", cfg, "--set", "train.lr=fast"], "train.lr");
    fails_with(&["train", cfg, "--set", "lr"], "not key=value");
    fails_with(
        &[
            "train",
            cfg,
            "--set",
            "train.late_frames={after: 4, weight: 0.5}",
        ],
        "train.late_frames.after: must be below train.t_pred",
    );
    fails_with(
        &[
            "train",
            cfg,
            "--set",
            "train.t_pred=8",
            "--set",
            "train.late_frames={after: 4, weight: 2}",
        ],
        "train.late_frames.weight: must be in [0, 1]",
    );
    fails_with(&["train", "/nonexistent/config.yaml"], "config.yaml");
}

#[test]
fn an_unknown_allocator_setting_is_refused_before_anything_runs() {
    // A misspelt value used to run with the kept heap, silently.
    fails_with_env(
        &["--version"],
        &[("LAGVAE_MALLOC", "one_arena")],
        "invalid LAGVAE_MALLOC: 'one_arena' is not one of keep, one-arena, default",
    );
    for good in ["", "keep", "one-arena", "default"] {
        let out = lagvae_with(&["--version"], &[("LAGVAE_MALLOC", good)]);
        assert!(out.status.success(), "LAGVAE_MALLOC={good:?}: {out:?}");
    }
}

#[test]
fn the_version_names_the_commit_built_from() {
    let out = lagvae(&["--version"]);
    assert!(out.status.success());
    let line = String::from_utf8_lossy(&out.stdout).trim().to_string();
    let head = Command::new("git")
        .args(["rev-parse", "--short=12", "HEAD"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_else(|| "unknown".into());
    assert_eq!(
        line,
        format!("lagvae {} (git {head})", env!("CARGO_PKG_VERSION"))
    );
}

#[test]
fn the_eval_report_renders_as_the_markdown_lagvae_eval_prints() {
    // The pretrained pendulum's committed report, rendered.
    let text = std::fs::read_to_string("pretrained/pendulum/eval.json").unwrap();
    let r: lagvae::eval::EvalReport = serde_json::from_str(&text).unwrap();
    let md = r.to_markdown();
    let lines: Vec<&str> = md.lines().collect();
    assert_eq!(lines[0], "| pendulum (Rk4, 5 frames) | train | test |");
    assert_eq!(lines[1], "|---|---|---|");
    assert_eq!(lines[2], "| per-pixel MSE x 1e-3 | 0.391 | 0.403 |");
    assert!(
        lines.iter().any(|l| l.starts_with("phi: fit scale ")),
        "{md}"
    );
    assert!(
        lines
            .iter()
            .any(|l| l.starts_with("corr(V learned, V true) = 0.9999;")),
        "{md}"
    );
}

#[test]
fn docs_cli_md_is_the_binarys_current_help() {
    let out = lagvae(&["cli-doc"]);
    assert!(out.status.success());
    let now = String::from_utf8(out.stdout).unwrap();
    let committed = std::fs::read_to_string("docs/cli.md").unwrap();
    assert!(
        now == committed,
        "docs/cli.md is stale: run `target/release/lagvae cli-doc > docs/cli.md`"
    );
    for cmd in [
        "generate",
        "train",
        "eval",
        "predict",
        "control",
        "sweep",
        "reproduce",
    ] {
        assert!(now.contains(&format!("## lagvae {cmd}\n")), "{cmd}");
    }
}

#[test]
fn reproduce_plan_lists_every_trial_with_an_estimate_and_trains_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("report");
    let o = lagvae(&[
        "reproduce",
        "--plan",
        "--system",
        "pendulum",
        "--budget",
        "epochs=3",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let md = String::from_utf8(o.stdout).unwrap();
    // 8 variants x 3 seeds, each with its epochs and a measured step.
    let rows: Vec<&str> = md
        .lines()
        .filter(|l| l.starts_with("| pendulum-"))
        .collect();
    assert_eq!(rows.len(), 24, "{md}");
    for r in &rows {
        let cells: Vec<&str> = r.split('|').map(str::trim).collect();
        // | trial | batch | steps an epoch | epochs | threads | s a step | training |
        assert_eq!(cells[3], "64", "the pendulum's 64 steps an epoch: {r}");
        assert_eq!(cells[4], "3", "{r}");
        assert_eq!(cells[5], "1", "one thread a trial: {r}");
        assert!(cells[6].parse::<f64>().unwrap() > 0.0, "{r}");
    }
    assert!(md.contains("--executor slurm"), "{md}");
    // The sweep file the Slurm command names is all it wrote.
    assert_eq!(files_in(&out), vec!["ablations.yaml".to_string()]);
    let sweep = std::fs::read_to_string(out.join("ablations.yaml")).unwrap();
    assert!(
        sweep.contains("train.epochs=3") && sweep.contains("train.threads=1"),
        "{sweep}"
    );
}

#[test]
fn a_gpu_that_is_not_there_is_one_line_and_exit_code_2() {
    // Every command that computes takes --device.
    let run = ["pretrained/pendulum"];
    let cases: [&[&str]; 6] = [
        &[
            "eval",
            run[0],
            "--device",
            "gpu",
            "--out",
            "/nonexistent/eval.json",
        ],
        &["predict", run[0], "--device", "gpu", "--rerun", "off"],
        &["control", run[0], "--device", "gpu", "--rerun", "off"],
        &["tune", run[0], "--device", "gpu"],
        &["bench", "train-step", "--device", "gpu", "--steps", "1"],
        &[
            "train",
            "configs/pendulum/cavae.yaml",
            "--device",
            "gpu",
            "--out",
            "/nonexistent/run",
        ],
    ];
    if cfg!(feature = "gpu") {
        // A kind of adapter this machine may lack: refused in one line (or,
        // where it has one, the eval runs and fails on its --out only).
        let out = lagvae_with(
            cases[0],
            &[("CUBECL_WGPU_DEFAULT_DEVICE", "DiscreteGpu(0)")],
        );
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{err}");
        assert!(!err.contains("panicked"), "{err}");
        assert!(
            err.contains("--device: gpu: no usable wgpu adapter") || err.contains("/nonexistent"),
            "{err}"
        );
    } else {
        for args in cases {
            fails_with(
                args,
                "--device: gpu: this lagvae was built without the `gpu` feature",
            );
        }
    }
    // clap's own message for a bad value (with its --help hint).
    let out = lagvae(&["eval", run[0], "--device", "tpu"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("'tpu' is not a device (cpu or gpu)"), "{err}");
}
