//! Sweeps: a YAML file names systems, variants (the files
//! `<configs>/<system>/<variant>.yaml`), a grid of `--set`-style overrides and
//! overrides for every trial. Each trial (system x variant x grid point) gets
//! its own run folder named from its overrides; a trial is trained and then
//! evaluated, and rerunning the sweep skips finished trials and resumes the
//! others from their checkpoints. The local executor runs each trial as a
//! child `lagvae sweep FILE --trial I`, `--jobs` at a time, so one failing
//! trial never stops the others; [`slurm`] submits the same trials as a Slurm
//! job array instead. A trial holds a lock on its folder while it runs, so no
//! two executors ever write one folder. At the end the per-pixel MSE table
//! (mean +- std over seeds) is written as Markdown and CSV in the sweep folder.
pub mod figures;
pub mod records;
pub mod slurm;

use crate::run::checkpoint;
use crate::run::config::Config;
use crate::error::{Error, Result};
use crate::eval::EvalReport;
use crate::viewer::{RerunMode, TrainingLog};
use crate::system::SystemKind;
use crate::run::RunDir;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The sweep file.
#[derive(Debug, Clone, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct SweepFile {
    /// Systems to run.
    systems: Vec<String>,
    /// Variant config names: `<configs>/<system>/<variant>.yaml`.
    variants: Vec<String>,
    /// Folder holding the per-system config folders, relative to the sweep
    /// file (default: the folder above the sweep file's, i.e. `configs/`).
    #[serde(default)]
    configs: Option<PathBuf>,
    /// Output folder (default: `runs/sweeps/<sweep file stem>`).
    #[serde(default)]
    out: Option<PathBuf>,
    /// Keys and the values each takes; every combination is a trial.
    #[serde(default)]
    grid: serde_yaml::Mapping,
    /// `key=value` overrides applied to every trial (before the grid's);
    /// `{system}` in them becomes the trial's system name.
    #[serde(default)]
    set: Vec<String>,
}

/// One trial of a sweep.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Trial {
    /// Folder name, from the system, variant and grid values.
    pub name: String,
    /// System.
    pub system: String,
    /// Variant (config file stem).
    pub variant: String,
    /// The variant's config file.
    pub config: PathBuf,
    /// Overrides: the sweep's `set`, then this grid point's.
    pub sets: Vec<String>,
    /// This grid point, key -> value as written.
    pub point: Vec<(String, String)>,
    /// Run folder.
    pub dir: PathBuf,
}

impl Trial {
    /// Its row in the report: the variant and the grid values but the seed.
    pub fn row_label(&self) -> String {
        let rest: Vec<String> = self
            .point
            .iter()
            .filter(|(k, _)| k != "train.seed")
            .map(|(k, v)| format!("{k}={v}"))
            .collect();
        if rest.is_empty() {
            self.variant.clone()
        } else {
            format!("{} ({})", self.variant, rest.join(", "))
        }
    }
}

/// Where a trial stands, for `--status`.
#[derive(Debug, Clone, PartialEq)]
pub struct Progress {
    /// Epochs its latest checkpoint has finished.
    pub done: usize,
    /// Batches of the next epoch in that checkpoint (0 at an epoch's end).
    pub batches: usize,
    /// Epochs its config asks for.
    pub epochs: usize,
    /// Training seconds still to go at its recent pace (see
    /// [`crate::train::time_left`]); None when trained out or without a pace.
    pub seconds_left: Option<f64>,
}

/// A parsed, checked sweep.
#[derive(Debug, Clone)]
pub struct Sweep {
    /// The sweep file.
    pub path: PathBuf,
    /// Where the trials' run folders and the report go.
    pub out: PathBuf,
    /// Trials in a fixed order (systems, variants, then the grid).
    pub trials: Vec<Trial>,
    /// The records folder ([`records`]): a finished trial's record is
    /// written there, and a trial recorded there counts as finished. None
    /// (the default) reads and writes no records.
    pub records: Option<PathBuf>,
    /// Whether `out` came from the command line ([`Sweep::set_out`]).
    out_given: bool,
}

/// Where a trial stands, from its run folder.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Status {
    /// Nothing written yet.
    Pending,
    /// Trained part of the way (a checkpoint), not evaluated.
    Partial,
    /// A live process holds the trial's lock (it is being written now).
    Running,
    /// Trained and evaluated.
    Done,
    /// The last attempt failed (see its `error.txt`).
    Failed,
    /// Not finished here, but finished elsewhere: its record is in the
    /// sweep's records folder.
    Recorded,
}

impl Status {
    /// Whether an executor should (re)start the trial: not finished, here
    /// or elsewhere, and not being written by a live process.
    pub fn needs_running(self) -> bool {
        matches!(self, Status::Pending | Status::Partial | Status::Failed)
    }
}

fn bad(path: &Path, why: impl Into<String>) -> Error {
    Error::Config {
        path: path.display().to_string(),
        why: why.into(),
    }
}

/// A YAML scalar as it would be written after `key=`.
fn scalar(v: &serde_yaml::Value) -> Option<String> {
    match v {
        serde_yaml::Value::Bool(_)
        | serde_yaml::Value::Number(_)
        | serde_yaml::Value::String(_) => {
            let s = serde_yaml::to_string(v).ok()?;
            Some(s.trim().to_string())
        }
        _ => None,
    }
}

/// Folder-safe form of a grid value.
fn slug(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '.' || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

impl Sweep {
    /// Reads and checks a sweep file: known systems and variants (their
    /// config files exist and load), a non-empty grid of scalar lists, no two
    /// trials with one name.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let file: SweepFile = serde_yaml::from_str(&text).map_err(|e| bad(path, e.to_string()))?;
        let here = path.parent().unwrap_or(Path::new("."));
        let configs = match &file.configs {
            Some(c) => here.join(c),
            None => here.parent().unwrap_or(Path::new(".")).to_path_buf(),
        };
        let stem = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "sweep".into());
        let out = file
            .out
            .clone()
            .unwrap_or_else(|| PathBuf::from("runs").join("sweeps").join(&stem));
        if file.systems.is_empty() || file.variants.is_empty() {
            return Err(bad(
                path,
                "'systems' and 'variants' must each list at least one",
            ));
        }
        // The grid: every key a list of scalars, at least one value each.
        let mut axes: Vec<(String, Vec<String>)> = Vec::new();
        for (k, v) in &file.grid {
            let key = k
                .as_str()
                .ok_or_else(|| bad(path, "grid keys are dotted config keys"))?
                .to_string();
            let values = v
                .as_sequence()
                .ok_or_else(|| bad(path, format!("grid.{key} must be a list of values")))?;
            if values.is_empty() {
                return Err(bad(
                    path,
                    format!("grid.{key} is empty: no trial would run"),
                ));
            }
            let values = values
                .iter()
                .map(|x| {
                    scalar(x).ok_or_else(|| {
                        bad(
                            path,
                            format!("grid.{key}: values must be numbers, strings or booleans"),
                        )
                    })
                })
                .collect::<Result<Vec<_>>>()?;
            axes.push((key, values));
        }
        let mut points: Vec<Vec<(String, String)>> = vec![Vec::new()];
        for (key, values) in &axes {
            points = points
                .into_iter()
                .flat_map(|p| {
                    values.iter().map(move |v| {
                        let mut q = p.clone();
                        q.push((key.clone(), v.clone()));
                        q
                    })
                })
                .collect();
        }
        let mut trials = Vec::new();
        let mut names = BTreeMap::new();
        for system in &file.systems {
            let kind: SystemKind = system
                .parse()
                .map_err(|e: Error| bad(path, e.to_string()))?;
            for variant in &file.variants {
                let config = configs.join(kind.name()).join(format!("{variant}.yaml"));
                if !config.is_file() {
                    return Err(bad(
                        path,
                        format!(
                            "unknown variant '{variant}' for {system}: no {}",
                            config.display()
                        ),
                    ));
                }
                for point in &points {
                    let mut name = format!("{}-{}", kind.name(), slug(variant));
                    for (k, v) in point {
                        let short = k.rsplit('.').next().unwrap_or(k);
                        name.push_str(&format!("_{}{}", slug(short), slug(v)));
                    }
                    if let Some(prev) = names.insert(name.clone(), trials.len()) {
                        return Err(bad(
                            path,
                            format!(
                                "trials {prev} and {} would share the run folder '{name}'",
                                trials.len()
                            ),
                        ));
                    }
                    let mut sets: Vec<String> = file
                        .set
                        .iter()
                        .map(|x| x.replace("{system}", kind.name()))
                        .collect();
                    sets.extend(point.iter().map(|(k, v)| format!("{k}={v}")));
                    // Loading now turns a bad key or value into an error
                    // before anything runs.
                    Config::load(&config, &sets)
                        .map_err(|e| bad(path, format!("trial '{name}': {e}")))?;
                    trials.push(Trial {
                        dir: out.join(&name),
                        name,
                        system: kind.name().to_string(),
                        variant: variant.clone(),
                        config: config.clone(),
                        sets,
                        point: point.clone(),
                    });
                }
            }
        }
        Ok(Self {
            path: path.to_path_buf(),
            out,
            trials,
            records: None,
            out_given: false,
        })
    }

    /// Where trial `i` stands.
    pub fn status(&self, i: usize) -> Status {
        self.status_with_record(i).0
    }

    /// Where trial `i` stands, and what its records folder said where it
    /// was read: the record, for [`Status::Recorded`]; why the record there
    /// cannot stand for the trial, for a trial not finished here (so a
    /// caller neither parses the file again nor passes over a bad one).
    pub fn status_with_record(&self, i: usize) -> (Status, Result<Option<records::Record>>) {
        let t = &self.trials[i];
        let run = RunDir::new(&t.dir);
        if is_locked(&t.dir) {
            return (Status::Running, Ok(None));
        }
        if t.dir.join("eval.json").is_file() && trained_out(t) {
            return (Status::Done, Ok(None));
        }
        let read = match &self.records {
            Some(dir) => records::read(dir, t),
            None => Ok(None),
        };
        if let Ok(Some(_)) = read {
            return (Status::Recorded, read);
        }
        let status = if t.dir.join("error.txt").is_file() {
            Status::Failed
        } else if checkpoint::exists(&run.latest()) {
            Status::Partial
        } else {
            Status::Pending
        };
        (status, read)
    }

    /// The arguments that pass this sweep's settings from the command line
    /// (the records folder) on to the processes it starts.
    pub fn child_args(&self) -> Vec<String> {
        let mut args = Vec::new();
        if let Some(d) = &self.records {
            args.extend(["--records".into(), d.display().to_string()]);
        }
        if self.out_given {
            args.extend(["--out".into(), self.out.display().to_string()]);
        }
        args
    }

    /// Puts the trials' run folders and the report in `out` instead of the
    /// sweep file's folder (e.g. outside the work tree, on a disk that
    /// outlives it); the processes the sweep starts get the same.
    pub fn set_out(&mut self, out: &Path) {
        self.out = out.to_path_buf();
        for t in &mut self.trials {
            t.dir = out.join(&t.name);
        }
        self.out_given = true;
    }

    /// Where trial `i` stands, from its latest checkpoint and its log (None
    /// before its first checkpoint).
    pub fn progress(&self, i: usize) -> Option<Progress> {
        let t = self.trials.get(i)?;
        let (state, epochs) = checkpoint_of(t)?;
        let done = state.epoch as usize;
        Some(Progress {
            done,
            batches: state.batch as usize,
            epochs,
            seconds_left: (done < epochs)
                .then(|| crate::train::time_left(&RunDir::new(&t.dir), epochs))
                .flatten(),
        })
    }
}

/// The lock file a running trial holds (released by the OS when its
/// process ends, however it ends: a killed job never leaves a stale lock).
fn lock_path(dir: &Path) -> PathBuf {
    dir.join(".lock")
}

/// Whether a live process holds the lock of the trial folder `dir`.
pub fn is_locked(dir: &Path) -> bool {
    let Ok(f) = std::fs::File::open(lock_path(dir)) else {
        return false;
    };
    matches!(f.try_lock(), Err(std::fs::TryLockError::WouldBlock))
}

/// Takes the lock of trial folder `dir`, or says who holds it.
fn lock(dir: &Path) -> Result<std::fs::File> {
    let path = lock_path(dir);
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .read(true)
        .write(true)
        .open(&path)
        .map_err(|e| Error::io(&path, e))?;
    // A status check holds the lock for an instant: retry for a second
    // before taking a held lock for a live trial.
    let mut held = f.try_lock();
    for _ in 0..20 {
        if !matches!(held, Err(std::fs::TryLockError::WouldBlock)) {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
        held = f.try_lock();
    }
    match held {
        Ok(()) => {
            // Who holds it, for a user looking at the folder.
            let who = format!(
                "pid {} on {}{}\n",
                std::process::id(),
                std::env::var("HOSTNAME").unwrap_or_default(),
                std::env::var("SLURM_JOB_ID")
                    .map(|j| format!(", Slurm job {j}"))
                    .unwrap_or_default()
            );
            let _ = f.set_len(0);
            let _ = std::io::Write::write_all(&mut f, who.as_bytes());
            Ok(f)
        }
        Err(std::fs::TryLockError::WouldBlock) => {
            let who = std::fs::read_to_string(&path).unwrap_or_default();
            Err(Error::invalid(
                dir.display().to_string(),
                format!(
                    "this trial is being written by a live process ({}); not starting it twice",
                    who.trim()
                ),
            ))
        }
        Err(std::fs::TryLockError::Error(e)) => Err(Error::io(&path, e)),
    }
}

/// The trial's latest training state and the epochs its config asks for
/// (None without a checkpoint, or with a config that does not load).
fn checkpoint_of(t: &Trial) -> Option<(checkpoint::TrainState, usize)> {
    let cfg = Config::load(&t.config, &t.sets).ok()?;
    let state = checkpoint::load_state(&RunDir::new(&t.dir).latest()).ok()?;
    Some((state, cfg.train.epochs))
}

/// Whether the trial's latest checkpoint has all its epochs. One from inside
/// an epoch never has: training then says why a budget below it is refused.
fn trained_out(t: &Trial) -> bool {
    checkpoint_of(t).is_some_and(|(s, of)| s.epoch >= of as u64 && s.batch == 0)
}

/// The evaluation a trial wrote, if it is there and parses.
fn stored_report(dir: &Path) -> Option<EvalReport> {
    let s = std::fs::read_to_string(dir.join("eval.json")).ok()?;
    serde_json::from_str(&s).ok()
}

/// The learned-nothing reference ([`crate::eval::reference_mse`]) of a trial's
/// data folder; None when its config does not load or its data is missing.
fn reference_from_data(t: &Trial) -> Option<crate::eval::ReferenceMse> {
    let cfg = Config::load(&t.config, &t.sets).ok()?;
    let train = crate::run::load_split(&cfg, "train").ok()?;
    let test = crate::run::load_split(&cfg, "test").ok()?;
    Some(crate::eval::reference_mse(
        &train,
        &test,
        cfg.train.t_pred + 1,
    ))
}

/// What [`run_trial`] did.
#[derive(Debug, Clone)]
pub struct TrialRun {
    /// The trial's evaluation.
    pub report: EvalReport,
    /// True when the trial was already finished: nothing was trained or
    /// evaluated, the report is the stored one.
    pub already_done: bool,
}

/// Trains (or resumes) and evaluates trial `i` in this process; a finished
/// trial is left as it is (delete its eval.json to evaluate it again), and
/// so is one the records folder holds, as the executors count it (delete
/// its record, or leave out `--records`, to train it again). A failure is
/// written to the trial's `error.txt` and returned.
pub fn run_trial(sweep: &Sweep, i: usize, rerun: &RerunMode) -> Result<TrialRun> {
    let t = sweep.trials.get(i).ok_or_else(|| {
        Error::invalid(
            "--trial",
            format!(
                "{i} is out of range (the sweep has {} trials)",
                sweep.trials.len()
            ),
        )
    })?;
    if let (Status::Recorded, Ok(Some(r))) = sweep.status_with_record(i) {
        return Ok(TrialRun {
            report: r.eval,
            already_done: true,
        });
    }
    std::fs::create_dir_all(&t.dir).map_err(|e| Error::io(&t.dir, e))?;
    // Held until this function returns (or the process dies).
    let _lock = lock(&t.dir)?;
    if trained_out(t) {
        if let Some(report) = stored_report(&t.dir) {
            records::ensure(sweep, i, &report)?;
            return Ok(TrialRun {
                report,
                already_done: true,
            });
        }
    }
    let error_file = t.dir.join("error.txt");
    let _ = std::fs::remove_file(&error_file);
    let result = (|| {
        let cfg = Config::load(&t.config, &t.sets)?;
        let run = RunDir::new(&t.dir);
        let resume = checkpoint::exists(&run.latest());
        if !trained_out(t) {
            let log = TrainingLog::open(rerun, &cfg, &t.dir)?;
            crate::train::train_observed(
                &cfg,
                &run,
                resume,
                &mut |s| log.step(s),
                &mut |epoch, model| log.epoch(epoch, model),
            )?;
            log.finish()?;
        }
        let report = crate::eval::evaluate(&run, None)?;
        let json = serde_json::to_string_pretty(&report).expect("report serialises");
        crate::files::write_atomically(&t.dir.join("eval.json"), |f| {
            f.write_all(json.as_bytes())
        })?;
        records::write(sweep, i, &report)?;
        Ok(report)
    })();
    if let Err(e) = &result {
        let _ = std::fs::write(&error_file, format!("{e}\n"));
    }
    result.map(|report| TrialRun {
        report,
        already_done: false,
    })
}

/// The finished seeds of one table cell.
#[derive(Default)]
struct Cell {
    /// Train MSE x 1e-3 per seed.
    train: Vec<f64>,
    /// Test MSE x 1e-3 per seed.
    test: Vec<f64>,
    /// Per seed, the learned coordinates' median test errors (name, error,
    /// unit) after the fit.
    coords: Vec<Vec<(String, f64, &'static str)>>,
    /// Test windows whose rollout diverged, and test windows, summed over
    /// the seeds.
    diverged: (usize, usize),
}

/// Mean and sample standard deviation.
fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let s = if v.len() > 1 {
        (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
    } else {
        0.0
    };
    (m, s)
}

/// The report: per (variant and non-seed grid values) row and system column,
/// train / test per-pixel MSE x 1e-3 as mean +- std over the finished seeds.
/// Returns (markdown, csv).
pub fn report(sweep: &Sweep) -> (String, String) {
    // row label -> system -> (train, test) values
    let mut cells: BTreeMap<(usize, String), BTreeMap<String, Cell>> = BTreeMap::new();
    let mut missing = Vec::new();
    // Rows in the sweep file's order: variants as listed, and within one
    // variant its grid values as listed (not sorted as text).
    let rows: Vec<String> = {
        let mut v: Vec<String> = Vec::new();
        for t in &sweep.trials {
            let label = t.row_label();
            if !v.contains(&label) {
                v.push(label);
            }
        }
        v
    };
    let mut systems: Vec<String> = Vec::new();
    // Per system, the learned-nothing reference rows, from the first finished trial
    // whose eval.json has it (it depends on the data only).
    let mut references: BTreeMap<String, crate::eval::ReferenceMse> = BTreeMap::new();
    // Per system, its first finished trial (to read the reference from its
    // data when no eval.json has it).
    let mut first_done: BTreeMap<String, &Trial> = BTreeMap::new();
    // Trials read from the records folder, and records that could not be.
    let (mut recorded, mut ignored) = (0usize, Vec::new());
    // Per finished trial, the machines that trained it.
    let mut trained_on: Vec<Vec<String>> = Vec::new();
    for (i, t) in sweep.trials.iter().enumerate() {
        if !systems.contains(&t.system) {
            systems.push(t.system.clone());
        }
        let label = t.row_label();
        let order = rows.iter().position(|r| *r == label).unwrap_or(0);
        let entry = cells
            .entry((order, label))
            .or_default()
            .entry(t.system.clone())
            .or_default();
        let (status, record) = sweep.status_with_record(i);
        let r = match (status, record) {
            (Status::Done, _) => {
                let state = checkpoint::load_state(&RunDir::new(&t.dir).latest());
                trained_on.push(state.map(|s| s.machines).unwrap_or_default());
                stored_report(&t.dir)
            }
            (Status::Recorded, Ok(Some(r))) => {
                recorded += 1;
                trained_on.push(r.machines);
                Some(r.eval)
            }
            // A record that is there but cannot stand for the trial is
            // said, not silently passed over.
            (_, Err(e)) => {
                ignored.push(e.to_string());
                None
            }
            _ => None,
        };
        match (status, r) {
            (Status::Done | Status::Recorded, Some(r)) => {
                first_done.entry(t.system.clone()).or_insert(t);
                if let Some(f) = r.reference {
                    references.entry(t.system.clone()).or_insert(f);
                }
                entry.train.push(r.train_mse * 1e3);
                entry.test.push(r.test_mse * 1e3);
                entry.diverged.0 += r.diverged.1;
                entry.diverged.1 += r.windows.1;
                entry.coords.push(
                    r.coordinates
                        .iter()
                        .map(|c| {
                            let unit = match c.kind {
                                crate::system::CoordKind::Angle => "rad",
                                crate::system::CoordKind::Position => "m",
                            };
                            (c.name.clone(), c.median_error, unit)
                        })
                        .collect(),
                );
            }
            (s, _) => missing.push((t.name.clone(), s)),
        }
    }
    let mut md = format!(
        "# Sweep `{}`: per-pixel MSE x 1e-3, train / test\n\nMean +- sample std over the finished seeds (n; no spread for one), RK4 over 5-frame windows (paper-facts section 5).\n\n",
        sweep.path.display()
    );
    let mut csv = String::from(
        "variant,system,n,train_mean,train_std,test_mean,test_std,coordinate_median_errors,test_windows_diverged\n",
    );
    md.push_str(&table_head(&systems));
    let (mut paper_rows, mut coord_rows) = (String::new(), String::new());
    for ((_, label), by_system) in &cells {
        let named = crate::paper::VARIANTS.iter().find(|(v, _)| v == label);
        let shown = match named {
            Some((v, name)) => format!("{name} (`{v}`)"),
            None => label.clone(),
        };
        coord_rows.push_str(&format!("| {shown} |"));
        for s in &systems {
            let cell = by_system.get(s).map(|c| coordinate_cell(&c.coords));
            coord_rows.push_str(&format!(" {} |", cell.unwrap_or_else(|| "-".into())));
        }
        coord_rows.push('\n');
        md.push_str(&format!("| {shown} |"));
        if let Some((v, _)) = named {
            paper_rows.push_str(&format!("| {shown} |"));
            for s in &systems {
                let cell = s
                    .parse::<SystemKind>()
                    .ok()
                    .and_then(|k| crate::paper::paper_mse(k, v))
                    .unwrap_or("-");
                paper_rows.push_str(&format!(" {cell} |"));
            }
            paper_rows.push('\n');
        }
        for s in &systems {
            match by_system.get(s) {
                Some(cell) if !cell.train.is_empty() => {
                    let n = cell.train.len();
                    let ((a, b), (c, d)) = (mean_std(&cell.train), mean_std(&cell.test));
                    // A diverged rollout is the paper's "diverged": said in
                    // the cell, next to the MSE of the windows that held.
                    let diverged = match cell.diverged {
                        (0, _) => String::new(),
                        (k, of) => format!("; RK4 diverged on {k} of {of} test windows, left out"),
                    };
                    // One seed has no spread to show.
                    md.push_str(&if n > 1 {
                        format!(" {a:.3} +- {b:.3} / {c:.3} +- {d:.3} (n={n}{diverged}) |")
                    } else {
                        format!(" {a:.3} / {c:.3} (n=1{diverged}) |")
                    });
                    let errs: Vec<String> = coordinate_means(&cell.coords)
                        .iter()
                        .map(|(name, mean, _, _)| format!("{name}={mean}"))
                        .collect();
                    csv.push_str(&format!(
                        "{label},{s},{n},{a},{b},{c},{d},{},{}\n",
                        errs.join(";"),
                        cell.diverged.0
                    ));
                }
                Some(_) => md.push_str(" not finished |"),
                None => md.push_str(" - |"),
            }
        }
        md.push('\n');
    }
    // Trials evaluated before eval.json had the reference: from their data.
    for (s, t) in first_done {
        if let std::collections::btree_map::Entry::Vacant(e) = references.entry(s) {
            if let Some(f) = reference_from_data(t) {
                e.insert(f);
            }
        }
    }
    if !references.is_empty() {
        // Two rows that learned nothing, so that a failed variant reads
        // against them: near "black frames" means it draws nothing.
        let reference_row = |name: &str, pick: fn(&crate::eval::ReferenceMse) -> (f64, f64)| {
            let mut row = format!("| *{name}* |");
            for s in &systems {
                row.push_str(&match references.get(s) {
                    Some(f) => {
                        let (a, b) = pick(f);
                        format!(" {:.3} / {:.3} |", a * 1e3, b * 1e3)
                    }
                    None => " - |".into(),
                });
            }
            row + "\n"
        };
        md.push_str(&reference_row("black frames (draws nothing)", |f| f.black));
        md.push_str(&reference_row("the mean training frame", |f| f.mean_frame));
    }
    if !missing.is_empty() {
        // Pending trials are only counted; the others are named, a failed
        // one first, since it needs a look.
        let named: Vec<String> = [
            Status::Failed,
            Status::Running,
            Status::Partial,
            Status::Done,
        ]
        .iter()
        .flat_map(|want| {
            missing
                .iter()
                .filter(move |(_, s)| s == want)
                .map(|(n, s)| format!("{n} ({})", format!("{s:?}").to_lowercase()))
        })
        .collect();
        let pending = missing
            .iter()
            .filter(|(_, s)| *s == Status::Pending)
            .count();
        md.push_str(&format!(
            "\nNot in the table: {} of {} trials{}{}.\n",
            missing.len(),
            sweep.trials.len(),
            if named.is_empty() {
                String::new()
            } else {
                format!(": {}", named.join(", "))
            },
            if pending > 0 {
                format!(
                    "{}{pending} pending",
                    if named.is_empty() { ", " } else { "; " }
                )
            } else {
                String::new()
            }
        ));
    }
    if recorded > 0 {
        if let Some(dir) = &sweep.records {
            md.push_str(&format!(
                "\nFinished elsewhere, read from their records in `{}`: {recorded} of the trials in the table.\n",
                dir.display()
            ));
        }
    }
    md.push_str(&machines_note(&trained_on));
    for why in &ignored {
        md.push_str(&format!("\nA record left out: {why}.\n"));
    }
    if !paper_rows.is_empty() {
        md.push_str("\nThe paper's numbers for the same rows (paper-facts section 5; its training schedules, not this sweep's):\n\n");
        md.push_str(&table_head(&systems));
        md.push_str(&paper_rows);
    }
    md.push_str("\nLearned coordinates against the truth: median test error after the affine fit (`lagvae eval`), mean over the finished seeds, the worst seed in brackets:\n\n");
    md.push_str(&table_head(&systems));
    md.push_str(&coord_rows);
    (md, csv)
}

/// The header and rule of a table with one column per system.
fn table_head(systems: &[String]) -> String {
    format!(
        "| model |{}\n|---|{}\n",
        systems
            .iter()
            .map(|s| format!(" {s} |"))
            .collect::<String>(),
        "---|".repeat(systems.len())
    )
}

/// Per coordinate (in the first seed's order): name, mean and worst median
/// error over the seeds, unit.
fn coordinate_means(
    seeds: &[Vec<(String, f64, &'static str)>],
) -> Vec<(String, f64, f64, &'static str)> {
    let Some(first) = seeds.first() else {
        return Vec::new();
    };
    first
        .iter()
        .map(|(name, _, unit)| {
            let errs: Vec<f64> = seeds
                .iter()
                .filter_map(|s| s.iter().find(|c| c.0 == *name).map(|c| c.1))
                .collect();
            let mean = errs.iter().sum::<f64>() / errs.len() as f64;
            let worst = errs.iter().cloned().fold(f64::NAN, f64::max);
            (name.clone(), mean, worst, *unit)
        })
        .collect()
}

/// One cell of the coordinate table.
fn coordinate_cell(seeds: &[Vec<(String, f64, &'static str)>]) -> String {
    if seeds.is_empty() {
        return "not finished".into();
    }
    let means = coordinate_means(seeds);
    if means.is_empty() {
        return "Cartesian (no fit)".into();
    }
    means
        .iter()
        .map(|(name, mean, worst, unit)| format!("{name} {mean:.3} ({worst:.3}) {unit}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The report's line on the machines that trained its trials (a count per
/// machine when they differ or one is unknown): training repeats bit for
/// bit only where the L1 data cache and SIMD level match
/// ([`crate::host`]), so a reader should know when a table mixes machines.
fn machines_note(trained_on: &[Vec<String>]) -> String {
    const UNKNOWN: &str = "not recorded (trained before machines were kept)";
    let mut count: Vec<(String, usize)> = Vec::new();
    for m in trained_on {
        let name = if m.is_empty() {
            UNKNOWN.to_string()
        } else {
            m.join(", then ")
        };
        match count.iter_mut().find(|(n, _)| *n == name) {
            Some((_, k)) => *k += 1,
            None => count.push((name, 1)),
        }
    }
    // The most used machine first, the unknown last.
    count.sort_by_key(|(n, k)| (n == UNKNOWN, std::cmp::Reverse(*k)));
    match count.as_slice() {
        [] => String::new(),
        [(one, _)] if !trained_on[0].is_empty() => format!("\nTrained on: {one}.\n"),
        _ => format!(
            "\nTrained on (a trial repeats bit for bit where the L1 data cache and SIMD level are the same, not elsewhere): {}.\n",
            count
                .iter()
                .map(|(n, k)| format!("{n}: {k} {}", if *k == 1 { "trial" } else { "trials" }))
                .collect::<Vec<_>>()
                .join("; ")
        ),
    }
}

/// Writes `report.md` and `report.csv` in the sweep folder (and, with a
/// records folder, the records of the trials finished here); returns the
/// report's paths.
pub fn write_report(sweep: &Sweep) -> Result<(PathBuf, PathBuf)> {
    std::fs::create_dir_all(&sweep.out).map_err(|e| Error::io(&sweep.out, e))?;
    // Every trial finished here gets its record if it has none, so a
    // records folder also gathers trials finished before it was named.
    // One that cannot be recorded is said in the report, which still counts
    // it from its run folder.
    let mut unrecorded = Vec::new();
    for i in 0..sweep.trials.len() {
        if sweep.status(i) == Status::Done {
            if let Some(r) = stored_report(&sweep.trials[i].dir) {
                if let Err(e) = records::ensure(sweep, i, &r) {
                    unrecorded.push(format!(
                        "\nNo record written for trial '{}': {e}.\n",
                        sweep.trials[i].name
                    ));
                }
            }
        }
    }
    let (mut md, csv) = report(sweep);
    md.extend(unrecorded);
    let (pm, pc) = (sweep.out.join("report.md"), sweep.out.join("report.csv"));
    crate::files::write_atomically(&pm, |f| f.write_all(md.as_bytes()))?;
    crate::files::write_atomically(&pc, |f| f.write_all(csv.as_bytes()))?;
    Ok((pm, pc))
}

/// Runs the unfinished trials as child processes of `exe` (`exe sweep FILE
/// --trial I --rerun MODE`), `jobs` at a time, each with `threads` compute
/// threads;
/// `on_done(trial, ok)` after each. Returns the failed trials' indices.
pub fn run_local(
    sweep: &Sweep,
    exe: &Path,
    (jobs, threads): (usize, usize),
    rerun: &str,
    on_done: &mut dyn FnMut(usize, bool),
) -> Result<Vec<usize>> {
    // A trial another process is writing is left to it.
    let todo: Vec<usize> = (0..sweep.trials.len())
        .filter(|&i| sweep.status(i).needs_running())
        .collect();
    let mut queue = todo.into_iter();
    let mut running: Vec<(usize, std::process::Child)> = Vec::new();
    let mut failed = Vec::new();
    loop {
        while running.len() < jobs.max(1) {
            let Some(i) = queue.next() else { break };
            let t = &sweep.trials[i];
            std::fs::create_dir_all(&t.dir).map_err(|e| Error::io(&t.dir, e))?;
            let log = t.dir.join("log.txt");
            let out = std::fs::File::create(&log).map_err(|e| Error::io(&log, e))?;
            let err = out.try_clone().map_err(|e| Error::io(&log, e))?;
            let child = std::process::Command::new(exe)
                .arg("sweep")
                .arg(&sweep.path)
                .arg("--trial")
                .arg(i.to_string())
                .arg("--rerun")
                .arg(rerun)
                .args(sweep.child_args())
                .env("RAYON_NUM_THREADS", threads.max(1).to_string())
                .stdout(out)
                .stderr(err)
                .spawn()
                .map_err(|e| Error::io(exe, e))?;
            running.push((i, child));
        }
        if running.is_empty() {
            break;
        }
        let mut k = 0;
        while k < running.len() {
            match running[k].1.try_wait().map_err(|e| Error::io(exe, e))? {
                Some(status) => {
                    let (i, _) = running.remove(k);
                    let ok = status.success();
                    if !ok {
                        failed.push(i);
                    }
                    on_done(i, ok);
                }
                None => k += 1,
            }
        }
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    failed.sort_unstable();
    Ok(failed)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_checkpoint_from_inside_an_epoch_is_never_trained_out() {
        let dir = tempfile::tempdir().unwrap();
        let config = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/pendulum/cavae.yaml");
        let trial = Trial {
            name: "t".into(),
            system: "pendulum".into(),
            variant: "cavae".into(),
            config,
            sets: vec!["train.epochs=2".into()],
            point: Vec::new(),
            dir: dir.path().to_path_buf(),
        };
        let latest = RunDir::new(dir.path()).latest();
        std::fs::create_dir_all(&latest).unwrap();
        let with = |epoch: u64, batch: u64| {
            let state = checkpoint::TrainState {
                epoch,
                batch,
                ..Default::default()
            };
            std::fs::write(
                latest.join("state.json"),
                serde_json::to_vec(&state).unwrap(),
            )
            .unwrap();
            trained_out(&trial)
        };
        assert!(!with(1, 0));
        assert!(with(2, 0));
        assert!(with(3, 0));
        assert!(!with(2, 5), "inside the third epoch of a 2-epoch budget");
    }
}
