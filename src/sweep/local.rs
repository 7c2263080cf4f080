//! The local executor: trials as child processes, `--jobs` at a time.
use super::Sweep;
use crate::error::{Error, Result};
use crate::viewer::RerunMode;
use std::path::Path;

/// Runs the unfinished trials as child processes of `exe` (`exe sweep FILE
/// --trial I --rerun MODE`), `jobs` at a time, each with `threads` compute
/// threads;
/// `on_done(trial, ok)` after each. Returns the failed trials' indices.
pub fn run_local(
    sweep: &Sweep,
    exe: &Path,
    (jobs, threads): (usize, usize),
    rerun: &RerunMode,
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
                .arg(rerun.to_string())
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
