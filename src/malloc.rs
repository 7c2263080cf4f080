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

/// The environment variable that, set to `default`, leaves glibc's own
/// settings in place (to measure against, or where memory must be returned),
/// and set to `one-arena` also serves every thread from the main arena.
pub const ENV: &str = "LAGVAE_MALLOC";

/// Applies the settings unless [`ENV`] is `default`; true when they took
/// effect (false off glibc, where there is nothing to set). Call it before
/// any other thread exists: glibc fixes its arena limit at a second thread's
/// first allocation.
pub fn keep_freed_memory() -> bool {
    match std::env::var(ENV).as_deref() {
        Ok("default") => false,
        Ok("one-arena") => imp::keep_freed_memory(true),
        _ => imp::keep_freed_memory(false),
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
