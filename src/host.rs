//! The machine a run trains on, named the way `scripts/bench.sh` names it.
//! Training repeats bit for bit on one machine but not across CPU models
//! (the pendulum caVAE's seeds gave other numbers on another CPU,
//! `results/pendulum_ablations.md`), so checkpoints and trial records keep it.

/// "N cores, CPU model" (N as `nproc` counts), e.g. "2 cores, AMD EPYC".
pub fn describe() -> String {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let model = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, v)| v.trim().to_string())
        })
        .filter(|m| !m.is_empty())
        .unwrap_or_else(|| "unknown CPU".into());
    format!("{cores} cores, {model}")
}

#[cfg(test)]
mod tests {
    #[test]
    fn names_the_cores_and_the_cpu() {
        let d = super::describe();
        let (cores, model) = d.split_once(" cores, ").expect(&d);
        assert!(cores.parse::<usize>().unwrap() >= 1, "{d}");
        assert!(!model.is_empty() && !model.starts_with(' '), "{d}");
    }
}
