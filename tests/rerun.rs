//! rerun logging: a short training's .rrd read back holds the expected
//! entities with the expected row counts; an absent viewer never blocks.
mod common;

use lagvae::system::SystemKind;
use lagvae::viewer::{RerunMode, RunLog};
use std::collections::BTreeMap;
use std::io::BufReader;
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

/// Rows per entity path in the recording (not the blueprint) of an .rrd file.
fn rows(path: &Path) -> BTreeMap<String, usize> {
    use re_sdk::external::re_log_encoding::DecoderApp;
    use re_sdk::log::{Chunk, LogMsg};
    let file = std::fs::File::open(path).unwrap();
    let mut out = BTreeMap::new();
    for msg in DecoderApp::decode_eager(BufReader::new(file)).unwrap() {
        if let LogMsg::ArrowMsg(store, m) = msg.unwrap() {
            if store.kind() != re_sdk::StoreKind::Recording {
                continue;
            }
            let c = Chunk::from_arrow_msg(&m).unwrap();
            if c.is_static() {
                continue;
            }
            *out.entry(c.entity_path().to_string()).or_insert(0) += c.num_rows();
        }
    }
    out
}

#[test]
fn a_training_run_rrd_holds_losses_frames_coordinates_potential_and_energy() {
    let dir = tempfile::tempdir().unwrap();
    let data_dir = common::tiny_dataset(&dir.path().join("data"), SystemKind::Pendulum, 6, 8, 11);
    let run = dir.path().join("run");
    let out = Command::new(env!("CARGO_BIN_EXE_lagvae"))
        .args(["train", "configs/pendulum/cavae.yaml", "--out"])
        .arg(&run)
        .args(["--set", &format!("data={}", data_dir.display())])
        .args([
            "--set",
            "train.epochs=3",
            "--set",
            "train.batch=16",
            "--rerun",
            "save",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let steps = std::fs::read_to_string(run.join("metrics.jsonl"))
        .unwrap()
        .lines()
        .count();
    let r = rows(&run.join("run.rrd"));
    for term in ["loss", "recon", "kl", "norm_penalty", "lr"] {
        assert_eq!(r.get(&format!("/train/{term}")), Some(&steps), "{r:?}");
    }
    for e in [
        "/frames/true",
        "/frames/predicted",
        "/coordinates/phi",
        "/potential/V",
        "/energy/learned",
    ] {
        assert_eq!(r.get(e), Some(&3), "{e} once per epoch: {r:?}");
    }
    // A prediction is logged frame by frame next to its strip.
    let out = Command::new(env!("CARGO_BIN_EXE_lagvae"))
        .arg("predict")
        .arg(&run)
        .args(["--steps", "6", "--rerun", "save"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r = rows(&run.join("predict").join("traj0-u0-6steps.rrd"));
    for e in ["/predict/true", "/predict/predicted", "/predict/mse"] {
        assert_eq!(r.get(e), Some(&7), "{e}: {r:?}");
    }
}

#[test]
fn an_absent_viewer_returns_promptly_and_the_file_is_still_written() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("run.rrd");
    let t0 = Instant::now();
    // Nothing listens on port 9 (discard) here.
    let log = RunLog::open(&RerunMode::Connect("127.0.0.1:9".into()), &rrd).unwrap();
    assert!(
        log.note
            .as_deref()
            .unwrap_or("")
            .contains("no rerun viewer"),
        "{:?}",
        log.note
    );
    log.training_blueprint().unwrap();
    log.finish().unwrap();
    assert!(
        t0.elapsed() < Duration::from_secs(5),
        "took {:?}",
        t0.elapsed()
    );
    assert!(std::fs::metadata(&rrd).unwrap().len() > 0);
    // Modes parse, and a bad one is refused.
    assert_eq!("off".parse::<RerunMode>().unwrap(), RerunMode::Off);
    assert_eq!(
        "connect=10.0.0.1:9000".parse::<RerunMode>().unwrap(),
        RerunMode::Connect("10.0.0.1:9000".into())
    );
    assert!("viewer".parse::<RerunMode>().is_err());
}
