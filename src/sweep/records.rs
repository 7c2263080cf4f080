//! Trial records: the few kilobytes that stand for one finished trial (its
//! identity, its resolved config, its training budget and its eval.json), one
//! JSON file per trial in a records folder. Run folders hold checkpoints of
//! megabytes and stay where they ran; a records folder can be committed or
//! copied, so trials run on different machines or in different sessions make
//! one report. With `--records DIR` a sweep writes a record for each trial it
//! finishes, counts a recorded trial as finished (it does not train it again)
//! and reports it beside the trials it has here.
use super::{Sweep, Trial};
use crate::error::{Error, Result};
use crate::eval::EvalReport;
use crate::run::checkpoint;
use crate::run::RunDir;
use std::path::{Path, PathBuf};

/// What a record file holds.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Record {
    /// The trial's name (its run folder's name).
    pub name: String,
    /// System.
    pub system: String,
    /// Variant (config file stem).
    pub variant: String,
    /// The overrides the trial ran with, in order.
    pub sets: Vec<String>,
    /// The trial's resolved config as it ran (`RUN_DIR/config.yaml`).
    pub config: String,
    /// Epochs trained.
    pub epochs: u64,
    /// Optimiser steps taken.
    pub steps: u64,
    /// Training wall time, seconds (evaluation not included).
    pub train_wall_s: f64,
    /// The machines that trained it, in order (one unless it was resumed
    /// elsewhere; training repeats bit for bit only on the same CPU).
    /// Empty in records from before it was kept.
    #[serde(default)]
    pub machines: Vec<String>,
    /// The lagvae that wrote the record: version and the git commit it was
    /// built from (uncommitted changes, if any, are not seen). That is the
    /// one that evaluated the trial, except for a trial finished before its
    /// sweep had a records folder: then the one that first recorded it.
    pub lagvae: String,
    /// The trial's evaluation (its eval.json).
    pub eval: EvalReport,
}

/// The record file of trial `t` in the folder `dir`.
pub fn path(dir: &Path, t: &Trial) -> PathBuf {
    dir.join(format!("{}.json", t.name))
}

/// Why a record cannot stand for a trial of this sweep, if it cannot: the
/// same trial is the same system, variant and overrides (the resolved config
/// may differ where the code's defaults changed since; it is kept for a
/// reader to compare).
fn mismatch(r: &Record, t: &Trial) -> Option<String> {
    if r.name != t.name || r.system != t.system.name() || r.variant != t.variant {
        return Some(format!(
            "it records trial '{}' ({} {}), not '{}'",
            r.name, r.system, r.variant, t.name
        ));
    }
    if r.sets != t.sets {
        let only = |a: &[String], b: &[String]| -> String {
            let v: Vec<&str> = a
                .iter()
                .filter(|x| !b.contains(x))
                .map(String::as_str)
                .collect();
            if v.is_empty() {
                "the same overrides in another order".into()
            } else {
                v.join(" ")
            }
        };
        return Some(format!(
            "it ran with --set {}, where the sweep now asks for --set {}",
            only(&r.sets, &t.sets),
            only(&t.sets, &r.sets)
        ));
    }
    None
}

/// The record of trial `t` in `dir`: None where there is none; an error
/// naming the file where it does not parse or is another trial's.
pub fn read(dir: &Path, t: &Trial) -> Result<Option<Record>> {
    let p = path(dir, t);
    let text = match std::fs::read_to_string(&p) {
        Ok(s) => s,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(Error::io(&p, e)),
    };
    let r: Record = serde_json::from_str(&text).map_err(|e| Error::Config {
        path: p.display().to_string(),
        why: format!("not a trial record: {e}"),
    })?;
    match mismatch(&r, t) {
        Some(why) => Err(Error::Config {
            path: p.display().to_string(),
            why: format!("{why}; move it away or rerun that trial"),
        }),
        None => Ok(Some(r)),
    }
}

/// Builds the record of a trained and evaluated trial from its run folder.
pub fn from_run(t: &Trial, eval: &EvalReport) -> Result<Record> {
    let run = RunDir::new(&t.dir);
    let state = checkpoint::load_state(&run.latest())?;
    // Training writes config.yaml before its first step, so a run folder
    // without it was altered by hand; a record must not guess its config.
    let config = std::fs::read_to_string(run.config()).map_err(|e| Error::io(run.config(), e))?;
    Ok(Record {
        name: t.name.clone(),
        system: t.system.to_string(),
        variant: t.variant.clone(),
        sets: t.sets.clone(),
        config,
        epochs: state.epoch,
        steps: state.step,
        train_wall_s: state.elapsed_s,
        machines: state.machines,
        lagvae: format!(
            "{} (git {})",
            env!("CARGO_PKG_VERSION"),
            env!("LAGVAE_GIT_COMMIT")
        ),
        eval: eval.clone(),
    })
}

/// Writes trial `i`'s record into the sweep's records folder (atomically);
/// returns its path, or None when the sweep has no records folder.
pub fn write(sweep: &Sweep, i: usize, eval: &EvalReport) -> Result<Option<PathBuf>> {
    let Some(dir) = &sweep.records else {
        return Ok(None);
    };
    let t = &sweep.trials[i];
    let record = from_run(t, eval)?;
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let p = path(dir, t);
    let json = serde_json::to_string_pretty(&record).expect("a record serialises");
    crate::files::write_atomically(&p, |f| f.write_all(format!("{json}\n").as_bytes()))?;
    Ok(Some(p))
}

/// Writes trial `i`'s record unless a valid one is there already: a record
/// is not rewritten later by another build, so its commit stays the one
/// that made the trial's numbers.
pub fn ensure(sweep: &Sweep, i: usize, eval: &EvalReport) -> Result<Option<PathBuf>> {
    match &sweep.records {
        Some(dir) if matches!(read(dir, &sweep.trials[i]), Ok(Some(_))) => Ok(None),
        _ => write(sweep, i, eval),
    }
}
