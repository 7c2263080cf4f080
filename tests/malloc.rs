//! The allocator settings of `src/platform/malloc.rs`: a large buffer freed at the end
//! of one step is reused by the next without its pages faulting in again.

/// Minor page faults of this process so far (`/proc/self/stat`, field 10).
#[cfg(all(target_os = "linux", target_env = "gnu"))]
fn minor_faults() -> u64 {
    let stat = std::fs::read_to_string("/proc/self/stat").expect("reading /proc/self/stat");
    // The command name in brackets may hold spaces; count fields after it.
    let after = &stat[stat.rfind(')').expect("a ')' in /proc/self/stat") + 2..];
    after
        .split(' ')
        .nth(7)
        .expect("field 10")
        .parse()
        .expect("a count")
}

#[cfg(all(target_os = "linux", target_env = "gnu"))]
#[test]
fn a_freed_large_buffer_is_reused_without_faulting_in_again() {
    // Above glibc's largest dynamic mmap threshold (32 MiB), below the 64 MiB
    // a thread's arena can serve, and not zeroed (so every page is written).
    const BYTES: usize = 48 << 20;
    let step = || std::hint::black_box(vec![1u8; BYTES]).len();
    let faults_of_step = || {
        let before = minor_faults();
        step();
        minor_faults() - before
    };
    let pages = (BYTES / 4096) as u64;
    let with_defaults = faults_of_step();
    assert!(
        with_defaults > pages / 2,
        "with glibc's defaults a {BYTES}-byte buffer faulted only {with_defaults} pages in (of {pages}); the test no longer measures what it should"
    );
    assert!(
        lagvae::platform::malloc::apply(lagvae::platform::malloc::Mode::Keep),
        "mallopt refused the settings"
    );
    step(); // the heap grows once to hold it
    let again = faults_of_step();
    assert!(
        again < pages / 20,
        "a second {BYTES}-byte buffer faulted {again} of its {pages} pages in again"
    );
}
