//! `lagvae sweep`.
use super::own_binary;
use anyhow::{Context, Result};
use clap::Args;
use lagvae::viewer::RerunMode;
use std::path::PathBuf;

/// Where a sweep's trials run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Executor {
    /// Child processes on this machine.
    Local,
    /// One Slurm job array, then a report job.
    Slurm,
}

#[derive(Debug, Args)]
pub struct SweepArgs {
    /// The sweep file (e.g. configs/sweeps/smoke.yaml).
    file: PathBuf,
    /// Trials run at once (each a child process with cores / jobs threads).
    #[arg(long, default_value_t = 1)]
    jobs: usize,
    /// The trials' run folders (checkpoints) and the report go here instead
    /// of the sweep file's `out:` (default runs/sweeps/<sweep name>): put
    /// long sweeps outside the work tree. Give the same --out to resume,
    /// --status or --report them.
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// List the trials and their state; run nothing.
    #[arg(long)]
    dry_run: bool,
    /// Only write the report table from the finished trials.
    #[arg(long)]
    report: bool,
    /// Also draw every variant's 60-step prediction strip and the per-pixel
    /// MSE against horizon chart per system (`SWEEP_OUT/figures.md`), from
    /// the finished trials; with --report, after the table.
    #[arg(long)]
    figures: bool,
    /// Test trajectories the horizon curves of --figures average.
    #[arg(long, default_value_t = 16, value_name = "N")]
    figure_trajectories: usize,
    /// Run trial I alone in this process (what the executors call).
    #[arg(long, value_name = "I")]
    trial: Option<usize>,
    /// A records folder (e.g. results/sweeps/<name>, to commit): each trial
    /// finished here writes its record there (a few kB: identity, resolved
    /// config, budget, eval.json), and a trial recorded there counts as
    /// finished, so sessions or machines without a shared disk make one
    /// report.
    #[arg(long, value_name = "DIR")]
    records: Option<PathBuf>,
    /// rerun logging of every trial: off, save (TRIAL/run.rrd), spawn or
    /// connect[=HOST:PORT].
    #[arg(long, default_value = "save", value_name = "MODE")]
    rerun: RerunMode,
    /// Where trials run: `local` (child processes here) or `slurm` (one job
    /// array, then a report job; returns after submitting).
    #[arg(long, value_enum, default_value_t = Executor::Local)]
    executor: Executor,
    /// Show every trial's state (pending, queued, running, partial, done,
    /// failed) from its folder and Slurm; run nothing.
    #[arg(long)]
    status: bool,
    /// Slurm partition.
    #[arg(long)]
    partition: Option<String>,
    /// Slurm time limit per trial, HH:MM:SS.
    #[arg(long, value_name = "HH:MM:SS")]
    time: Option<String>,
    /// CPUs per trial (Slurm's --cpus-per-task; also its compute threads).
    #[arg(long, default_value_t = 1)]
    cpus_per_trial: usize,
    /// GPUs per trial (--gres=gpu:N); the trials then train and evaluate
    /// with --device gpu.
    #[arg(long, default_value_t = 0)]
    gpus_per_trial: usize,
    /// Where the trials train and are evaluated: cpu or gpu, over their
    /// configs' train.device (default: the configs'; gpu with
    /// --gpus-per-trial).
    #[arg(long, value_name = "DEVICE")]
    device: Option<lagvae::run::DeviceChoice>,
    /// At most K trials at once (--array=...%K).
    #[arg(long, value_name = "K")]
    max_parallel: Option<usize>,
    /// An extra sbatch argument for both jobs (repeatable), e.g.
    /// --sbatch-arg=--account=me.
    #[arg(long = "sbatch-arg", value_name = "ARG", allow_hyphen_values = true)]
    sbatch_args: Vec<String>,
}

pub fn sweep(a: SweepArgs) -> Result<()> {
    use lagvae::sweep::{self, Sweep};
    let mut sw = Sweep::load(&a.file)?;
    sw.records = a.records.clone();
    sw.device = a.device;
    if let Some(out) = &a.out {
        sw.set_out(out);
    }
    if let Some(i) = a.trial {
        // The executors hand each trial its share of the cores this way
        // (local children and Slurm tasks alike).
        let threads = std::env::var("RAYON_NUM_THREADS")
            .ok()
            .and_then(|v| v.parse::<usize>().ok())
            .filter(|&n| n > 0);
        let run = sweep::run_trial(&sw, i, &a.rerun, threads)?;
        let r = run.report;
        say!(
            "trial {i} {}{}: per-pixel MSE x 1e-3 train {:.3} test {:.3}",
            sw.trials[i].name,
            if run.already_done {
                " (already finished, not rerun)"
            } else {
                ""
            },
            r.train_mse * 1e3,
            r.test_mse * 1e3
        );
        if let Some(note) = r.diverged_note() {
            say!("warning: {note}");
        }
        return Ok(());
    }
    if a.status {
        for st in sweep::slurm::status(&sw) {
            say!(
                "{}\t{}\t{}\t{}\t{}",
                st.trial,
                st.state,
                st.name,
                match (&st.job, &st.slurm_state) {
                    (Some(j), Some(s)) => format!("slurm {j} {s}"),
                    (Some(j), None) => format!("slurm {j}"),
                    _ => String::new(),
                },
                sw.progress(st.trial)
                    .map(|p| {
                        let at = match p.batches {
                            0 => format!("epochs {}/{}", p.done, p.epochs),
                            b => format!("epochs {}/{} + {b} batches", p.done, p.epochs),
                        };
                        match p.seconds_left {
                            Some(s) => format!("{at}, {}", about_left(s)),
                            None => at,
                        }
                    })
                    .unwrap_or_default()
            );
        }
        return Ok(());
    }
    match a.executor {
        Executor::Local => {}
        Executor::Slurm if !a.dry_run && !a.report => {
            let exe = std::env::current_exe().context("locating the lagvae binary")?;
            let opts = sweep::slurm::SlurmOptions {
                partition: a.partition.clone(),
                time: a.time.clone(),
                cpus_per_trial: a.cpus_per_trial,
                gpus_per_trial: a.gpus_per_trial,
                max_parallel: a.max_parallel,
                sbatch_args: a.sbatch_args.clone(),
            };
            let sub = sweep::slurm::submit(&sw, &exe, &opts)?;
            match &sub.array_job {
                Some(j) => eprintln!(
                    "submitted {} trial(s) as job array {j} ({}); the others are done, queued or running",
                    sub.trials.len(),
                    sub.script.display()
                ),
                None => eprintln!("no trial to submit: every trial is done, queued or running"),
            }
            eprintln!(
                "report job {} (after the trials); `lagvae sweep {} --status` shows progress",
                sub.report_job,
                a.file.display()
            );
            say!("{}", serde_json::to_string(&sub)?);
            return Ok(());
        }
        Executor::Slurm => {}
    }
    if a.dry_run {
        for (i, t) in sw.trials.iter().enumerate() {
            say!(
                "{i}\t{:?}\t{}\t{} {}",
                sw.status(i),
                t.dir.display(),
                t.configs
                    .iter()
                    .map(|c| format!("--config {}", c.display()))
                    .collect::<Vec<_>>()
                    .join(" "),
                t.sets
                    .iter()
                    .map(|s| format!("--set {s}"))
                    .collect::<Vec<_>>()
                    .join(" ")
            );
        }
        return Ok(());
    }
    if !a.report {
        let exe = own_binary()?;
        let cores = lagvae::data::generate::default_workers();
        let threads = (cores / a.jobs.max(1)).max(1);
        let total = sw.trials.len();
        let todo = (0..total).filter(|&i| sw.status(i).needs_running()).count();
        eprintln!(
            "sweep {}: {total} trials, {} finished, running {todo} ({} at a time, {threads} threads each)",
            a.file.display(),
            total - todo,
            a.jobs.max(1)
        );
        let failed = sweep::run_local(&sw, &exe, (a.jobs, threads), &a.rerun, &mut |i, ok| {
            let t = &sw.trials[i];
            if ok {
                eprintln!("done    {}", t.name);
            } else {
                eprintln!(
                    "FAILED  {} (see {})",
                    t.name,
                    t.dir.join("log.txt").display()
                );
            }
        })?;
        report_and_figures(&sw, &a)?;
        if !failed.is_empty() {
            anyhow::bail!(
                "{} of {total} trials failed: {}",
                failed.len(),
                failed
                    .iter()
                    .map(|&i| sw.trials[i].name.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
        return Ok(());
    }
    report_and_figures(&sw, &a)
}

/// A trial's remaining training time for `--status`, in words.
fn about_left(seconds: f64) -> String {
    if seconds >= 3600.0 {
        format!("about {:.1} h left", seconds / 3600.0)
    } else {
        format!("about {:.0} min left", (seconds / 60.0).ceil())
    }
}

/// The sweep's report table, then its figures when `--figures` asks.
fn report_and_figures(sw: &lagvae::sweep::Sweep, a: &SweepArgs) -> Result<()> {
    let (md, csv) = lagvae::sweep::write_report(sw)?;
    eprintln!("wrote {} and {}", md.display(), csv.display());
    if !a.figures {
        return Ok(());
    }
    let trajectories = a.figure_trajectories;
    if trajectories == 0 {
        anyhow::bail!(lagvae::Error::invalid(
            "--figure-trajectories",
            "must be at least 1"
        ));
    }
    let device = a.device.unwrap_or_default().plain()?;
    let p = lagvae::sweep::figures::write_figures(sw, (60, trajectories), &device)?;
    eprintln!("wrote {}", p.display());
    Ok(())
}
