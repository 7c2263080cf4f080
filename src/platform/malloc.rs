//! Allocator settings: keep freed memory in the process for the next step.
//!
//! A training step allocates and frees the same large tensor buffers every
//! step. glibc's malloc serves each buffer above its mmap threshold (128 KiB,
//! rising to at most 32 MiB) with a fresh mapping and unmaps it on free, so
//! the next step faults every page in again: on one thread a PAIG step spent
//! about 1.5 s of its 7 s in the kernel doing that
//! (`results/bench_malloc_pendulum_paig.md`). Serving every request from the
//! heap and never trimming it lets the pages be reused; the price is that
//! resident memory stays at the run's peak, which a training run needs again
//! next step anyway.
//!
//! glibc also gives each thread an arena of its own, whose heaps hold at most
//! 64 MiB: a larger buffer asked for by a rayon worker (where burn's kernels
//! run, even with one thread) is mapped anew whatever the settings above. A
//! cartpole PAIG step at batch 1024 has many such buffers (`perf record` of
//! a running trial: 14 % of its samples were the kernel clearing fresh
//! pages); `LAGVAE_MALLOC=one-arena` also puts every thread on the main
//! arena, which grows without that limit. It is not the default: at batch
//! 1024 it cut a process's kernel time from 62 s to 24 s
//! (`results/bench_malloc_cartpole_paig.md`), but in two 32-step trainings
//! at batch 64 it raised it from 7-12 s to 19-31 s with the same page
//! faults (the README's paragraph on it names the commands).

use crate::error::{Error, Result};

/// The environment variable that picks a [`Mode`]: unset (or `keep`) keeps
/// freed memory, `one-arena` also serves every thread from the main arena,
/// and `default` leaves glibc's own settings in place (to measure against, or
/// where memory must be returned).
pub const ENV: &str = "LAGVAE_MALLOC";

/// The allocator settings a process runs with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Serve every request from the heap and never trim it.
    Keep,
    /// [`Mode::Keep`], with every thread on the main arena.
    OneArena,
    /// glibc's own settings.
    Default,
}

impl Mode {
    /// The mode [`ENV`] asks for. A value that is not one of the three is
    /// refused rather than read as `keep`: a misspelt `one_arena` used to
    /// run a long trial with settings other than those asked for.
    pub fn from_env() -> Result<Mode> {
        match std::env::var(ENV) {
            Ok(value) => Mode::parse(&value),
            Err(std::env::VarError::NotPresent) => Ok(Mode::Keep),
            Err(std::env::VarError::NotUnicode(value)) => Mode::parse(&value.to_string_lossy()),
        }
    }

    /// The mode a value of [`ENV`] names; empty is the same as unset.
    pub fn parse(value: &str) -> Result<Mode> {
        match value {
            "" | "keep" => Ok(Mode::Keep),
            "one-arena" => Ok(Mode::OneArena),
            "default" => Ok(Mode::Default),
            other => Err(Error::invalid(
                ENV,
                format!("'{other}' is not one of keep, one-arena, default (unset means keep)"),
            )),
        }
    }
}

/// Applies `mode`; true when settings took effect (never for
/// [`Mode::Default`], nor off glibc, where there is nothing to set). Call it
/// before any other thread exists: glibc fixes its arena limit at a second
/// thread's first allocation.
pub fn apply(mode: Mode) -> bool {
    match mode {
        Mode::Default => false,
        Mode::Keep => imp::keep_freed_memory(false),
        Mode::OneArena => imp::keep_freed_memory(true),
    }
}

#[cfg(all(target_os = "linux", target_env = "gnu"))]
mod imp {
    pub fn keep_freed_memory(one_arena: bool) -> bool {
        // SAFETY: mallopt only changes tunables of glibc's allocator, with
        // values its manual allows; it takes the arena locks itself, so it is
        // sound at any time, even with other threads allocating.
        unsafe {
            libc::mallopt(libc::M_MMAP_MAX, 0) == 1
                && libc::mallopt(libc::M_TRIM_THRESHOLD, libc::c_int::MAX) == 1
                && (!one_arena || libc::mallopt(libc::M_ARENA_MAX, 1) == 1)
        }
    }
}

#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
mod imp {
    pub fn keep_freed_memory(_one_arena: bool) -> bool {
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_named_mode_parses_and_anything_else_is_refused_by_name() {
        assert_eq!(Mode::parse("").unwrap(), Mode::Keep);
        assert_eq!(Mode::parse("keep").unwrap(), Mode::Keep);
        assert_eq!(Mode::parse("one-arena").unwrap(), Mode::OneArena);
        assert_eq!(Mode::parse("default").unwrap(), Mode::Default);
        for bad in ["one_arena", "One-Arena", "kept", " default"] {
            let err = Mode::parse(bad).unwrap_err().to_string();
            assert!(
                err.starts_with("invalid LAGVAE_MALLOC: '") && err.contains(bad),
                "{bad:?}: {err}"
            );
        }
    }
}
