//! A trial's lock on its run folder, so no two executors write one folder.
use crate::error::{Error, Result};
use std::path::{Path, PathBuf};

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
pub(crate) fn lock(dir: &Path) -> Result<std::fs::File> {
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
