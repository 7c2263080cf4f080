//! The machine a run trains on, named the way `scripts/bench.sh` names it,
//! plus the two things that decide its float rounding (measured:
//! `results/pendulum_ablations.md`). `gemm` splits a matrix product's
//! summed dimension into blocks sized from the L1 data cache (blocks of 512
//! on a 32 KiB 8-way L1d, 1024 on a 48 KiB 12-way one), and burn's
//! element-wise and reduction kernels use AVX-512 where the CPU has it.
//! Where both match, training repeats bit for bit; checkpoints and trial
//! records keep this string.

use std::path::Path;

/// "N cores, CPU model, L1d SIZE W-way, SIMD", e.g.
/// "2 cores, AMD EPYC, L1d 32K 8-way, avx2"; a part that cannot be read is
/// left out.
pub fn describe() -> String {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let cpuinfo = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    let field = |name: &str| {
        cpuinfo
            .lines()
            .find(|l| l.split(':').next().is_some_and(|k| k.trim() == name))
            .and_then(|l| l.split_once(':'))
            .map(|(_, v)| v.trim().to_string())
    };
    let model = field("model name")
        .filter(|m| !m.is_empty())
        .unwrap_or_else(|| "unknown CPU".into());
    let mut parts = vec![format!("{cores} cores"), model];
    parts.extend(l1_data_cache(Path::new(
        "/sys/devices/system/cpu/cpu0/cache",
    )));
    parts.extend(field("flags").and_then(|f| simd_level(&f)));
    parts.join(", ")
}

/// "L1d 48K 12-way" from a sysfs `cpuN/cache` folder: the cache `gemm` sizes
/// its blocks from.
fn l1_data_cache(cache_dir: &Path) -> Option<String> {
    let read = |dir: &Path, name: &str| {
        std::fs::read_to_string(dir.join(name))
            .ok()
            .map(|s| s.trim().to_string())
    };
    let mut dirs: Vec<_> = std::fs::read_dir(cache_dir)
        .ok()?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .collect();
    dirs.sort();
    dirs.iter().find_map(|dir| {
        let is_l1d = read(dir, "level")? == "1" && read(dir, "type")? == "Data";
        is_l1d.then(|| {
            let size = read(dir, "size")?;
            let ways = read(dir, "ways_of_associativity")?;
            Some(format!("L1d {size} {ways}-way"))
        })?
    })
}

/// The widest x86 vector extension among the CPU flags that burn's kernels
/// dispatch on.
fn simd_level(flags: &str) -> Option<String> {
    let has = |f: &str| flags.split_whitespace().any(|x| x == f);
    ["avx512f", "avx2", "sse4_1"]
        .into_iter()
        .find(|f| has(f))
        .map(str::to_string)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_the_cores_and_the_cpu() {
        let d = describe();
        let (cores, rest) = d.split_once(" cores, ").expect(&d);
        assert!(cores.parse::<usize>().unwrap() >= 1, "{d}");
        assert!(!rest.is_empty() && !rest.starts_with(' '), "{d}");
    }

    #[test]
    fn reads_the_l1_data_cache_not_the_instruction_cache() {
        let dir = std::env::temp_dir().join(format!("lagvae-host-{}", std::process::id()));
        let index = |i: usize, level: &str, ty: &str, size: &str, ways: &str| {
            let d = dir.join(format!("index{i}"));
            std::fs::create_dir_all(&d).unwrap();
            for (name, v) in [
                ("level", level),
                ("type", ty),
                ("size", size),
                ("ways_of_associativity", ways),
            ] {
                std::fs::write(d.join(name), format!("{v}\n")).unwrap();
            }
        };
        index(0, "1", "Instruction", "64K", "16");
        index(1, "1", "Data", "32K", "8");
        index(2, "2", "Unified", "512K", "8");
        let got = l1_data_cache(&dir);
        std::fs::remove_dir_all(&dir).unwrap();
        assert_eq!(got.as_deref(), Some("L1d 32K 8-way"));
        assert_eq!(l1_data_cache(&dir), None, "a missing folder gives nothing");
    }

    #[test]
    fn picks_the_widest_simd_flag() {
        assert_eq!(
            simd_level("fpu sse4_1 avx2 fma avx512f").as_deref(),
            Some("avx512f")
        );
        assert_eq!(simd_level("fpu sse4_1 avx2 fma").as_deref(), Some("avx2"));
        assert_eq!(simd_level("fpu").as_deref(), None);
        assert_eq!(
            simd_level("avx512fp16").as_deref(),
            None,
            "whole flags only"
        );
    }
}
