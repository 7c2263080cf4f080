//! The Slurm executor: the unfinished trials of a sweep as one job array
//! (task k runs `lagvae sweep FILE --trial <k-th trial>`, writing the same run
//! folders as the local executor), then a job depending on it (`afterany`)
//! that writes the report. The batch scripts are plain files in
//! `SWEEP_OUT/slurm/`, so a user can read, edit and submit them by hand;
//! `jobs.json` there records what was submitted, for `--status`.
//!
//! Resubmitting is safe: finished trials are skipped, trials still queued or
//! running (in Slurm, or holding their folder's lock) are left alone, and the
//! others resume from their last checkpoint, which covers trials killed by a
//! time limit, a preemption or `scancel`.
use super::{Status, Sweep};
use crate::error::{Error, Result};
use std::path::{Path, PathBuf};
use std::process::Command;

/// How to ask Slurm for resources.
#[derive(Debug, Clone, Default)]
pub struct SlurmOptions {
    /// `--partition`.
    pub partition: Option<String>,
    /// `--time` per trial, HH:MM:SS (or D-HH:MM:SS).
    pub time: Option<String>,
    /// `--cpus-per-task` of each trial (also its compute threads).
    pub cpus_per_trial: usize,
    /// GPUs per trial (`--gres=gpu:N`; 0: none).
    pub gpus_per_trial: usize,
    /// At most this many trials at once (`--array=...%K`).
    pub max_parallel: Option<usize>,
    /// Extra `sbatch` arguments for both jobs, as given.
    pub sbatch_args: Vec<String>,
}

/// One submission, as recorded in `jobs.json`.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Submission {
    /// The array job's id (None when every trial was finished or live).
    pub array_job: Option<String>,
    /// The report job's id.
    pub report_job: String,
    /// Trial index of each array task, in task order.
    pub trials: Vec<usize>,
    /// The batch script of the trials.
    pub script: PathBuf,
    /// Seconds since the Unix epoch at submission.
    pub submitted: u64,
}

/// A trial's state for `--status`.
#[derive(Debug, Clone, serde::Serialize)]
pub struct TrialState {
    /// Trial index.
    pub trial: usize,
    /// Folder name.
    pub name: String,
    /// pending, queued, running, partial, done or failed.
    pub state: String,
    /// The Slurm job of its latest submission (`ARRAY_TASK`), if any.
    pub job: Option<String>,
    /// Slurm's state of that job, if Slurm still knows it.
    pub slurm_state: Option<String>,
}

fn slurm_err(what: &str, why: impl std::fmt::Display) -> Error {
    Error::invalid(what, why.to_string())
}

/// Checks `HH:MM:SS` or `D-HH:MM:SS`.
pub fn check_time(t: &str) -> Result<()> {
    let (days, hms) = match t.split_once('-') {
        Some((d, rest)) => (Some(d), rest),
        None => (None, t),
    };
    let parts: Vec<&str> = hms.split(':').collect();
    let num = |s: &str, max: u32| s.len() == 2 && s.parse::<u32>().is_ok_and(|v| v < max);
    let ok = days.is_none_or(|d| d.parse::<u32>().is_ok())
        && parts.len() == 3
        && parts[0].parse::<u32>().is_ok()
        && num(parts[1], 60)
        && num(parts[2], 60);
    if ok {
        Ok(())
    } else {
        Err(slurm_err(
            "--time",
            format!("'{t}' is not HH:MM:SS or D-HH:MM:SS"),
        ))
    }
}

/// Runs a Slurm client command, returning its stdout.
fn client(cmd: &str, args: &[String]) -> Result<String> {
    let out = Command::new(cmd).args(args).output().map_err(|e| {
        slurm_err(
            "slurm",
            format!("cannot run `{cmd}` ({e}): is Slurm installed and SLURM_CONF set? (scripts/slurm-local.sh starts a local cluster)"),
        )
    })?;
    if !out.status.success() {
        return Err(slurm_err(
            "slurm",
            format!(
                "`{cmd} {}` failed: {}",
                args.join(" "),
                String::from_utf8_lossy(&out.stderr).trim()
            ),
        ));
    }
    Ok(String::from_utf8_lossy(&out.stdout).into_owned())
}

fn folder(sweep: &Sweep) -> PathBuf {
    sweep.out.join("slurm")
}

fn jobs_file(sweep: &Sweep) -> PathBuf {
    folder(sweep).join("jobs.json")
}

/// The submissions recorded for this sweep, oldest first.
pub fn submissions(sweep: &Sweep) -> Vec<Submission> {
    std::fs::read_to_string(jobs_file(sweep))
        .ok()
        .and_then(|s| serde_json::from_str(&s).ok())
        .unwrap_or_default()
}

/// Slurm's state of every task of the recorded jobs it still knows:
/// `ARRAY_TASK` (or `JOB`) -> state (PENDING, RUNNING, COMPLETED, ...).
fn slurm_states(subs: &[Submission]) -> std::collections::BTreeMap<String, String> {
    let mut states = std::collections::BTreeMap::new();
    for s in subs {
        let Some(job) = &s.array_job else { continue };
        // scontrol keeps finished jobs for MinJobAge; one line per task.
        if let Ok(out) = client(
            "scontrol",
            &["-o".into(), "show".into(), "job".into(), job.clone()],
        ) {
            for line in out.lines() {
                let field = |k: &str| {
                    line.split_whitespace()
                        .find_map(|f| f.strip_prefix(k))
                        .map(str::to_string)
                };
                if let (Some(state), Some(task)) = (field("JobState="), field("ArrayTaskId=")) {
                    // A pending remainder shows as a range ("2-3" or "2-3%1").
                    let range = task.split('%').next().unwrap_or("").to_string();
                    for idx in expand(&range) {
                        states.insert(format!("{job}_{idx}"), state.clone());
                    }
                }
            }
        }
    }
    states
}

/// "0-2,5" -> [0, 1, 2, 5].
fn expand(range: &str) -> Vec<usize> {
    range
        .split(',')
        .flat_map(|part| match part.split_once('-') {
            Some((a, b)) => match (a.parse::<usize>(), b.parse::<usize>()) {
                (Ok(a), Ok(b)) => (a..=b).collect(),
                _ => Vec::new(),
            },
            None => part.parse().map(|v| vec![v]).unwrap_or_default(),
        })
        .collect()
}

/// Every trial's state: its folder, its lock, and Slurm's view of the
/// latest job that ran it.
pub fn status(sweep: &Sweep) -> Vec<TrialState> {
    let subs = submissions(sweep);
    let states = slurm_states(&subs);
    (0..sweep.trials.len())
        .map(|i| {
            let job = subs.iter().rev().find_map(|s| {
                let k = s.trials.iter().position(|&t| t == i)?;
                Some(format!("{}_{k}", s.array_job.as_ref()?))
            });
            let slurm_state = job.as_ref().and_then(|j| states.get(j).cloned());
            let state = match (sweep.status(i), slurm_state.as_deref()) {
                (Status::Done, _) => "done",
                (Status::Recorded, _) => "recorded",
                (Status::Running, _) | (_, Some("RUNNING")) | (_, Some("COMPLETING")) => "running",
                (_, Some("PENDING")) | (_, Some("CONFIGURING")) => "queued",
                (Status::Failed, _) => "failed",
                (Status::Partial, _) => "partial",
                (Status::Pending, _) => "pending",
            };
            TrialState {
                trial: i,
                name: sweep.trials[i].name.clone(),
                state: state.to_string(),
                job,
                slurm_state,
            }
        })
        .collect()
}

/// Shell-quotes one word.
fn quote(s: &str) -> String {
    if !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "/._-=:,+@%".contains(c))
    {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', "'\\''"))
    }
}

fn absolute(p: &Path) -> Result<PathBuf> {
    std::path::absolute(p).map_err(|e| Error::io(p, e))
}

/// Writes the two batch scripts and submits them: the array of `trials`
/// (if any) and the report job after it.
fn write_and_submit(
    sweep: &Sweep,
    exe: &Path,
    opts: &SlurmOptions,
    trials: &[usize],
) -> Result<Submission> {
    let dir = folder(sweep);
    std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
    let (exe, file, cwd) = (
        absolute(exe)?,
        absolute(&sweep.path)?,
        std::env::current_dir().map_err(|e| Error::io(Path::new("."), e))?,
    );
    let logs = absolute(&dir)?;
    let stem = sweep
        .path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "sweep".into());
    let mut common = String::new();
    if let Some(p) = &opts.partition {
        common.push_str(&format!("#SBATCH --partition={p}\n"));
    }
    let when = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let extra = opts
        .sbatch_args
        .iter()
        .map(|a| quote(a))
        .collect::<Vec<_>>()
        .join(" ");
    // The sweep's command-line settings (its records folder) reach the jobs,
    // and trials given GPUs compute on one.
    let mut args = sweep.child_args();
    if opts.gpus_per_trial > 0 && sweep.device.is_none() {
        args.extend(["--device".into(), "gpu".into()]);
    }
    let passed: String = args.iter().map(|a| format!(" {}", quote(a))).collect();
    let script = dir.join("trials.sbatch");
    let array_job = if trials.is_empty() {
        None
    } else {
        let array = match opts.max_parallel {
            Some(k) => format!("0-{}%{k}", trials.len() - 1),
            None => format!("0-{}", trials.len() - 1),
        };
        let mut res = format!("#SBATCH --cpus-per-task={}\n", opts.cpus_per_trial.max(1));
        if let Some(t) = &opts.time {
            res.push_str(&format!("#SBATCH --time={t}\n"));
        }
        if opts.gpus_per_trial > 0 {
            res.push_str(&format!("#SBATCH --gres=gpu:{}\n", opts.gpus_per_trial));
        }
        let list: Vec<String> = trials.iter().map(|i| i.to_string()).collect();
        let names: String = trials
            .iter()
            .enumerate()
            .map(|(k, &i)| format!("#   task {k}: trial {i} {}\n", sweep.trials[i].name))
            .collect();
        let text = format!(
            "#!/bin/bash\n\
             # The trials of sweep {file} as a Slurm job array, written by\n\
             # `lagvae sweep --executor slurm`. Task k runs trial TRIALS[k]:\n\
             {names}\
             # Submit by hand with: sbatch {extra_hint}{script}\n\
             # A trial resumes from its last checkpoint when rerun, so\n\
             # resubmitting after a time limit or scancel loses at most an epoch.\n\
             #SBATCH --job-name=lagvae-{stem}\n\
             #SBATCH --array={array}\n\
             #SBATCH --output={logs}/trial_%A_%a.out\n\
             {res}{common}\
             set -euo pipefail\n\
             cd {cwd}\n\
             TRIALS=({list})\n\
             export RAYON_NUM_THREADS=\"${{SLURM_CPUS_PER_TASK:-1}}\"\n\
             exec {exe} sweep {file} --trial \"${{TRIALS[$SLURM_ARRAY_TASK_ID]}}\" --rerun off{passed}\n",
            file = quote(&file.display().to_string()),
            extra_hint = if extra.is_empty() {
                String::new()
            } else {
                format!("{extra} ")
            },
            script = quote(&script.display().to_string()),
            logs = logs.display(),
            cwd = quote(&cwd.display().to_string()),
            list = list.join(" "),
            exe = quote(&exe.display().to_string()),
        );
        crate::files::write_atomically(&script, |f| f.write_all(text.as_bytes()))?;
        Some(sbatch(opts, None, &script)?)
    };
    let report = dir.join("report.sbatch");
    let text = format!(
        "#!/bin/bash\n\
         # Writes the report table of sweep {file} once its trials have ended\n\
         # (submitted with --dependency=afterany on the trials' array job).\n\
         #SBATCH --job-name=lagvae-{stem}-report\n\
         #SBATCH --output={logs}/report_%j.out\n\
         #SBATCH --cpus-per-task=1\n\
         {common}\
         set -euo pipefail\n\
         cd {cwd}\n\
         exec {exe} sweep {file} --report{passed}\n",
        file = quote(&file.display().to_string()),
        logs = logs.display(),
        cwd = quote(&cwd.display().to_string()),
        exe = quote(&exe.display().to_string()),
    );
    crate::files::write_atomically(&report, |f| f.write_all(text.as_bytes()))?;
    let after = array_job
        .as_ref()
        .map(|j| format!("--dependency=afterany:{j}"));
    let report_job = sbatch(opts, after, &report)?;
    Ok(Submission {
        array_job,
        report_job,
        trials: trials.to_vec(),
        script,
        submitted: when,
    })
}

/// Submits `script` with the user's extra arguments (and `dependency`);
/// returns the job id.
fn sbatch(opts: &SlurmOptions, dependency: Option<String>, script: &Path) -> Result<String> {
    let mut args = vec!["--parsable".to_string()];
    args.extend(dependency);
    args.extend(opts.sbatch_args.iter().cloned());
    args.push(script.display().to_string());
    Ok(parse_id(&client("sbatch", &args)?))
}

/// `sbatch --parsable` prints `ID` or `ID;CLUSTER`.
fn parse_id(out: &str) -> String {
    out.trim().split(';').next().unwrap_or("").to_string()
}

/// Submits the sweep's unfinished trials that are not queued or running
/// already, and the report job; records the submission in `jobs.json`.
pub fn submit(sweep: &Sweep, exe: &Path, opts: &SlurmOptions) -> Result<Submission> {
    if let Some(t) = &opts.time {
        check_time(t)?;
    }
    if opts.max_parallel == Some(0) {
        return Err(slurm_err("--max-parallel", "must be at least 1"));
    }
    if opts.cpus_per_trial == 0 {
        return Err(slurm_err("--cpus-per-trial", "must be at least 1"));
    }
    if opts.gpus_per_trial > 0 && sweep.device == Some(crate::run::DeviceChoice::Cpu) {
        return Err(slurm_err(
            "--device",
            format!(
                "cpu would leave the {} GPU(s) of --gpus-per-trial unused",
                opts.gpus_per_trial
            ),
        ));
    }
    let live: Vec<usize> = status(sweep)
        .into_iter()
        .filter(|s| matches!(s.state.as_str(), "running" | "queued" | "done" | "recorded"))
        .map(|s| s.trial)
        .collect();
    let trials: Vec<usize> = (0..sweep.trials.len())
        .filter(|i| !live.contains(i))
        .collect();
    let sub = write_and_submit(sweep, exe, opts, &trials)?;
    let mut all = submissions(sweep);
    all.push(sub.clone());
    let text = serde_json::to_string_pretty(&all).expect("submissions serialise");
    crate::files::write_atomically(&jobs_file(sweep), |f| f.write_all(text.as_bytes()))?;
    Ok(sub)
}
