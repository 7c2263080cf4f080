//! Running one trial: train (or resume) its config, then evaluate it.
use super::{records, stored_report, trained_out, Status, Sweep};
use crate::error::{Error, Result};
use crate::eval::EvalReport;
use crate::run::checkpoint;
use crate::run::RunDir;
use crate::viewer::{RerunMode, TrainingLog};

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
pub fn run_trial(
    sweep: &Sweep,
    i: usize,
    rerun: &RerunMode,
    threads: Option<usize>,
) -> Result<TrialRun> {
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
    let _lock = super::lock::lock(&t.dir)?;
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
        let mut cfg = t.load_config()?;
        if let Some(n) = threads {
            cfg.train.threads = n;
        }
        if let Some(d) = sweep.device {
            cfg.train.device = d;
        }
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
        let device = cfg.train.device.plain()?;
        let report = crate::eval::evaluate_with(&run, &Default::default(), &device)?;
        let json = serde_json::to_string_pretty(&report).expect("report serialises");
        crate::files::write_atomically(&t.dir.join("eval.json"), |f| f.write_all(json.as_bytes()))?;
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
