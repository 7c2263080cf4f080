//! The Slurm executor against a real single-node Slurm
//! (`scripts/slurm-local.sh`): a 2 x 2 sweep gives the local executor's
//! report; a trial cancelled while running resumes on resubmission without
//! redoing the finished ones; a failing trial is reported and the others
//! still make the table. A cluster that cannot be started (Slurm not
//! installed: `scripts/setup.sh` installs it) fails these tests, unless
//! LAGVAE_SKIP_SLURM=1 says to skip them; the tests never install anything.
mod common;

use lagvae::sweep::{self, slurm, Sweep};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// The tests share one two-CPU cluster: one at a time.
static CLUSTER: Mutex<()> = Mutex::new(());

fn conf() -> PathBuf {
    let dir = std::env::var("LAGVAE_SLURM_DIR").unwrap_or_else(|_| "/tmp/lagvae-slurm".into());
    Path::new(&dir).join("slurm.conf")
}

fn sinfo_ok() -> bool {
    Command::new("sinfo")
        .args(["-h", "-o", "%T"])
        .env("SLURM_CONF", conf())
        .output()
        .is_ok_and(|o| o.status.success() && String::from_utf8_lossy(&o.stdout).contains("idle"))
}

/// Makes sure a cluster answers; false (with the reason printed) if none can
/// be started and the cluster is not required.
fn cluster() -> bool {
    if !sinfo_ok() {
        if std::env::var("LAGVAE_SKIP_SLURM").is_ok_and(|v| v == "1") {
            eprintln!("SKIPPED: no Slurm cluster answers and LAGVAE_SKIP_SLURM=1");
            return false;
        }
        // Starts the daemons only; installing is scripts/setup.sh's job.
        let started = Command::new("scripts/slurm-local.sh")
            .arg("start")
            .status()
            .is_ok_and(|s| s.success());
        assert!(
            started && sinfo_ok(),
            "no Slurm cluster could be started (scripts/slurm-local.sh start failed; \
             scripts/setup.sh installs Slurm, LAGVAE_SKIP_SLURM=1 skips these tests)"
        );
    }
    // Every client the library runs reads this.
    std::env::set_var("SLURM_CONF", conf());
    true
}

/// The paper's pendulum data set in small: 8 initial conditions, 20 frames.
fn data(dir: &Path) -> PathBuf {
    common::tiny_dataset(
        &dir.join("data"),
        lagvae::system::SystemKind::Pendulum,
        8,
        20,
        0,
    )
}

/// The cluster to oneself, a scratch folder and a tiny pendulum data set;
/// None when the test is skipped.
fn setup() -> Option<(
    std::sync::MutexGuard<'static, ()>,
    tempfile::TempDir,
    PathBuf,
)> {
    let one = CLUSTER.lock().unwrap_or_else(|e| e.into_inner());
    if !cluster() {
        return None;
    }
    let dir = tempfile::tempdir().unwrap();
    let data = data(dir.path());
    Some((one, dir, data))
}

fn sweep_file(dir: &Path, name: &str, body: &str) -> Sweep {
    let configs = std::fs::canonicalize("configs").unwrap();
    let text = format!(
        "configs: {}\nout: {}\n{body}",
        configs.display(),
        dir.join(name).display()
    );
    let path = dir.join(format!("{name}.yaml"));
    std::fs::write(&path, text).unwrap();
    Sweep::load(&path).unwrap()
}

fn exe() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_lagvae"))
}

fn opts(max_parallel: Option<usize>) -> slurm::SlurmOptions {
    slurm::SlurmOptions {
        cpus_per_trial: 1,
        max_parallel,
        time: Some("00:10:00".into()),
        ..Default::default()
    }
}

/// Waits until Slurm has no job of `ids` left (queued or running).
fn wait_gone(ids: &[String]) {
    let start = Instant::now();
    loop {
        let out = Command::new("squeue")
            .args([
                "-h",
                "-o",
                "%A %F",
                "-t",
                "PENDING,RUNNING,CONFIGURING,COMPLETING",
            ])
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&out.stdout).to_string();
        let live = text
            .lines()
            .any(|l| l.split_whitespace().any(|f| ids.iter().any(|id| f == id)));
        if !live {
            return;
        }
        assert!(
            start.elapsed() < Duration::from_secs(400),
            "jobs {ids:?} still live:\n{text}"
        );
        std::thread::sleep(Duration::from_millis(200));
    }
}

fn jobs(sub: &slurm::Submission) -> Vec<String> {
    let mut v = vec![sub.report_job.clone()];
    v.extend(sub.array_job.clone());
    v
}

/// The table rows of a report (its title names the sweep file).
/// The report's first table (the MSEs; the paper's numbers and the
/// coordinates follow it).
fn table(sweep: &Sweep) -> Vec<String> {
    std::fs::read_to_string(sweep.out.join("report.md"))
        .unwrap()
        .lines()
        .skip_while(|l| !l.starts_with('|'))
        .take_while(|l| l.starts_with('|'))
        .map(str::to_string)
        .collect()
}

#[test]
fn a_slurm_sweep_writes_the_local_executors_report() {
    let Some((_one, dir, data)) = setup() else {
        return;
    };
    let body = format!(
        "systems: [pendulum]\nvariants: [cavae, caae]\ngrid:\n  train.seed: [0, 1]\nset:\n  - data={}\n  - train.epochs=2\n  - train.batch=16\n",
        data.display()
    );
    let mut on_slurm = sweep_file(dir.path(), "slurm", &body);
    let records = dir.path().join("records");
    on_slurm.records = Some(records.clone());
    let sub = slurm::submit(&on_slurm, &exe(), &opts(Some(2))).unwrap();
    assert_eq!(sub.trials, vec![0, 1, 2, 3]);
    assert!(sub.script.is_file(), "the batch script is kept");
    let script = std::fs::read_to_string(&sub.script).unwrap();
    assert!(
        script.contains("#SBATCH --array=0-3%2")
            && script.contains("--trial")
            && script.contains(&format!("--records {}", records.display())),
        "{script}"
    );
    wait_gone(&jobs(&sub));
    let states = slurm::status(&on_slurm);
    assert!(states.iter().all(|s| s.state == "done"), "{states:?}");
    // The jobs wrote the trials' records, as a local run would.
    for t in &on_slurm.trials {
        assert!(
            lagvae::sweep::records::path(&records, t).is_file(),
            "{}",
            t.name
        );
    }
    let local = sweep_file(dir.path(), "local", &body);
    let failed = sweep::run_local(
        &local,
        &exe(),
        (2, 1),
        &lagvae::viewer::RerunMode::Off,
        &mut |_, _| {},
    )
    .unwrap();
    assert!(failed.is_empty());
    sweep::write_report(&local).unwrap();
    assert_eq!(table(&on_slurm), table(&local));
    assert_eq!(
        table(&on_slurm).len(),
        6,
        "header, rule, two variants and the two learned-nothing rows"
    );
}

#[test]
fn a_cancelled_trial_resumes_on_resubmission_and_finished_ones_are_not_redone() {
    let Some((_one, dir, data)) = setup() else {
        return;
    };
    // 20 batches per epoch; enough epochs that a trial runs for seconds.
    let body = format!(
        "systems: [pendulum]\nvariants: [caae]\ngrid:\n  train.seed: [0, 1, 2]\nset:\n  - data={}\n  - train.epochs=60\n  - train.batch=16\n",
        data.display()
    );
    let sw = sweep_file(dir.path(), "cancel", &body);
    let sub = slurm::submit(&sw, &exe(), &opts(Some(1))).unwrap();
    let array = sub.array_job.clone().unwrap();
    // Wait until trial 1 runs and has a checkpoint, then cancel it.
    let start = Instant::now();
    let ckpt = sw.trials[1].dir.join("checkpoints").join("latest");
    while !(sweep::is_locked(&sw.trials[1].dir) && ckpt.exists()) {
        assert!(
            start.elapsed() < Duration::from_secs(300),
            "{:?}",
            slurm::status(&sw)
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    let st = Command::new("scancel")
        .arg(format!("{array}_1"))
        .status()
        .unwrap();
    assert!(st.success());
    wait_gone(&jobs(&sub));
    let states = slurm::status(&sw);
    assert_eq!(states[0].state, "done", "{states:?}");
    assert_eq!(states[2].state, "done", "{states:?}");
    assert_eq!(states[1].state, "partial", "cancelled mid-run: {states:?}");
    let stamp = |i: usize| {
        std::fs::metadata(sw.trials[i].dir.join("eval.json"))
            .unwrap()
            .modified()
            .unwrap()
    };
    let (t0, t2) = (stamp(0), stamp(2));
    let epoch_before = lagvae::run::checkpoint::load_state(&ckpt).unwrap().epoch;
    assert!(epoch_before >= 1);
    // Resubmission: only the cancelled trial, resumed from its checkpoint.
    let again = slurm::submit(&sw, &exe(), &opts(Some(1))).unwrap();
    assert_eq!(again.trials, vec![1]);
    wait_gone(&jobs(&again));
    let states = slurm::status(&sw);
    assert!(states.iter().all(|s| s.state == "done"), "{states:?}");
    assert_eq!((stamp(0), stamp(2)), (t0, t2), "finished trials untouched");
    let metrics = std::fs::read_to_string(sw.trials[1].dir.join("metrics.jsonl")).unwrap();
    let line0: serde_json::Value = serde_json::from_str(metrics.lines().next().unwrap()).unwrap();
    let batches = line0["batches"].as_u64().unwrap() as usize;
    let first_epoch = metrics
        .lines()
        .filter(|l| l.contains("\"epoch\":0,"))
        .count();
    assert_eq!(
        first_epoch, batches,
        "epoch 0 was trained once, not again after the cancel"
    );
    assert!(sw.out.join("report.md").is_file());
}

#[test]
fn a_failing_trial_is_reported_and_the_others_make_the_table() {
    let Some((_one, dir, data)) = setup() else {
        return;
    };
    let missing = dir.path().join("no-such-data");
    let body = format!(
        "systems: [pendulum]\nvariants: [cavae]\ngrid:\n  data: [{}, {}]\nset:\n  - train.epochs=1\n  - train.batch=16\n",
        data.display(),
        missing.display()
    );
    let sw = sweep_file(dir.path(), "failing", &body);
    let sub = slurm::submit(&sw, &exe(), &opts(None)).unwrap();
    wait_gone(&jobs(&sub));
    let states = slurm::status(&sw);
    let by_state = |s: &str| states.iter().filter(|x| x.state == s).count();
    assert_eq!((by_state("done"), by_state("failed")), (1, 1), "{states:?}");
    let failed = states.iter().find(|s| s.state == "failed").unwrap();
    let why = std::fs::read_to_string(sw.trials[failed.trial].dir.join("error.txt")).unwrap();
    assert!(why.contains("no-such-data"), "{why}");
    let report = std::fs::read_to_string(sw.out.join("report.md")).unwrap();
    assert!(report.contains("Not in the table"), "{report}");
    assert!(report.contains(&sw.trials[failed.trial].name), "{report}");
}

#[test]
fn bad_slurm_options_are_refused() {
    for t in ["1:00", "aa:00:00", "01:60:00", "1-2:00"] {
        let e = slurm::check_time(t).unwrap_err().to_string();
        assert!(e.contains("--time"), "{e}");
    }
    for t in ["01:00:00", "100:00:00", "2-03:04:05"] {
        slurm::check_time(t).unwrap();
    }
}

#[test]
fn trials_given_gpus_ask_slurm_for_them_and_compute_on_one() {
    let Some((_one, dir, data)) = setup() else {
        return;
    };
    let body = format!(
        "systems: [pendulum]\nvariants: [cavae]\nset:\n  - data={}\n  - train.epochs=1\n",
        data.display()
    );
    let mut sweep = sweep_file(dir.path(), "gpus", &body);
    let gpus = slurm::SlurmOptions {
        gpus_per_trial: 1,
        sbatch_args: vec!["--hold".into()],
        ..opts(None)
    };
    // The local cluster has no GPUs: sbatch may refuse the array, which is
    // Slurm's answer, not ours; the script is written first either way.
    let submitted = slurm::submit(&sweep, &exe(), &gpus);
    let script = std::fs::read_to_string(sweep.out.join("slurm").join("trials.sbatch")).unwrap();
    assert!(
        script.contains("#SBATCH --gres=gpu:1\n") && script.contains("--device gpu"),
        "{script}"
    );
    if let Ok(sub) = &submitted {
        let ids = jobs(sub);
        let _ = std::process::Command::new("scancel").args(&ids).status();
        wait_gone(&ids);
    }
    // Asking for GPUs and the CPU at once is refused before anything is submitted.
    sweep.device = Some(lagvae::run::DeviceChoice::Cpu);
    let e = slurm::submit(&sweep, &exe(), &gpus)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("--device") && e.contains("--gpus-per-trial"),
        "{e}"
    );
}
