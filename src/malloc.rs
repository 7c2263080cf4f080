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
//! next step anyway. glibc still maps anew what a thread other than the main
//! one asks for above 64 MiB (its arenas' heaps are that large); with 2
//! threads the PAIG step's kernel time fell as far as with one.

/// The environment variable that, set to `default`, leaves glibc's own
/// settings in place (to measure against, or where memory must be returned).
pub const ENV: &str = "LAGVAE_MALLOC";

/// Applies the settings unless [`ENV`] is `default`; true when they took
/// effect (false off glibc, where there is nothing to set).
pub fn keep_freed_memory() -> bool {
    if std::env::var(ENV).is_ok_and(|v| v == "default") {
        return false;
    }
    imp::keep_freed_memory()
}

#[cfg(all(target_os = "linux", target_env = "gnu"))]
mod imp {
    pub fn keep_freed_memory() -> bool {
        // SAFETY: mallopt only changes two tunables of glibc's allocator, with
        // values its manual allows; it takes the arena locks itself, so it is
        // sound at any time, even with other threads allocating.
        unsafe {
            libc::mallopt(libc::M_MMAP_MAX, 0) == 1
                && libc::mallopt(libc::M_TRIM_THRESHOLD, libc::c_int::MAX) == 1
        }
    }
}

#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
mod imp {
    pub fn keep_freed_memory() -> bool {
        false
    }
}
