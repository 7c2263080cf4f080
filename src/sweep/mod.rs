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
pub mod local;
pub mod lock;
pub mod records;
pub mod slurm;
pub mod table;
pub mod trial;

pub use local::run_local;
pub use lock::is_locked;
pub use table::{report, write_report};
pub use trial::{run_trial, TrialRun};

use crate::error::{Error, Result};
use crate::eval::EvalReport;
use crate::run::checkpoint;
use crate::run::config::Config;
use crate::run::RunDir;
use crate::system::SystemKind;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The sweep file.
#[derive(Debug, Clone, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct SweepFile {
    /// Systems to run.
    systems: Vec<String>,
    /// Variant names: `<configs>/<system>/<variant>.yaml` where it exists,
    /// else `<configs>/variants/<variant>.yaml` on the system's base.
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
    pub system: SystemKind,
    /// Variant (config file stem).
    pub variant: String,
    /// The variant's config files, merged in order (see
    /// [`Config::variant_layers`]).
    pub configs: Vec<PathBuf>,
    /// Overrides: the sweep's `set`, then this grid point's.
    pub sets: Vec<String>,
    /// This grid point, key -> value as written.
    pub point: Vec<(String, String)>,
    /// Run folder.
    pub dir: PathBuf,
}

impl Trial {
    /// The trial's config: its files merged, then its overrides.
    pub fn load_config(&self) -> Result<Config> {
        Config::load_layers(&self.configs, &self.sets)
    }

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
    /// Where the trials train and are evaluated, over their configs'
    /// `train.device` (`--device`; None: the configs'). Not part of a
    /// trial's identity: a trial may resume on the other device.
    pub device: Option<crate::run::DeviceChoice>,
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
                let layers = Config::variant_layers(&configs, kind.name(), variant)
                    .map_err(|e| bad(path, e.to_string()))?;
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
                    Config::load_layers(&layers, &sets)
                        .map_err(|e| bad(path, format!("trial '{name}': {e}")))?;
                    trials.push(Trial {
                        dir: out.join(&name),
                        name,
                        system: kind,
                        variant: variant.clone(),
                        configs: layers.clone(),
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
            device: None,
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
        if let Some(d) = self.device {
            args.extend(["--device".into(), d.to_string()]);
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

/// The trial's latest training state and the epochs its config asks for
/// (None without a checkpoint, or with a config that does not load).
pub(crate) fn checkpoint_of(t: &Trial) -> Option<(checkpoint::TrainState, usize)> {
    let cfg = t.load_config().ok()?;
    let state = checkpoint::load_state(&RunDir::new(&t.dir).latest()).ok()?;
    Some((state, cfg.train.epochs))
}

/// Whether the trial's latest checkpoint has all its epochs. One from inside
/// an epoch never has: training then says why a budget below it is refused.
pub(crate) fn trained_out(t: &Trial) -> bool {
    checkpoint_of(t).is_some_and(|(s, of)| s.epoch >= of as u64 && s.batch == 0)
}

/// The evaluation a trial wrote, if it is there and parses.
pub(crate) fn stored_report(dir: &Path) -> Option<EvalReport> {
    let s = std::fs::read_to_string(dir.join("eval.json")).ok()?;
    serde_json::from_str(&s).ok()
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
            system: SystemKind::Pendulum,
            variant: "cavae".into(),
            configs: vec![config],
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
