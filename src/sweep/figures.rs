//! The figures of a finished sweep: per system, a 60-step prediction strip
//! of every variant (and, for the acrobot, a reconstruction strip) from its
//! first finished trial, and all their per-pixel MSE curves against the
//! horizon in one chart; `figures.md` in the sweep folder links them.
use super::{Status, Sweep};
use crate::error::Result;
use crate::paper::figures::variant_figures;
use crate::run::{load_split, RunDir};
use burn::tensor::Device;
use std::path::{Path, PathBuf};

/// Writes `<sweep out>/figures/<system>/` and `<sweep out>/figures.md` from
/// the first finished trial of each (system, variant, non-seed grid point),
/// with `steps`-step RK4 rollouts averaged over the first `trajectories`
/// test trajectories of that system's data. Returns the Markdown's path.
pub fn write_figures(
    sweep: &Sweep,
    (steps, trajectories): (usize, usize),
    device: &Device,
) -> Result<PathBuf> {
    let mut md = format!(
        "# Figures of sweep `{}`\n\nEach row of the table (variant and grid values but the seed) drawn from its first finished trial in the sweep's order (the lowest seed); {steps}-step RK4 predictions from the first two frames of test trajectories, zero control, against MuJoCo's truth; the horizon curves average the first {trajectories} test trajectories.\n",
        sweep.path.display()
    );
    let mut systems: Vec<&str> = Vec::new();
    for t in &sweep.trials {
        if !systems.contains(&t.system.name()) {
            systems.push(t.system.name());
        }
    }
    for system in systems {
        let mut picked: Vec<(String, usize)> = Vec::new();
        for (i, t) in sweep.trials.iter().enumerate() {
            if t.system.name() != system || sweep.status(i) != Status::Done {
                continue;
            }
            let row = t.row_label();
            if !picked.iter().any(|(r, _)| *r == row) {
                picked.push((row, i));
            }
        }
        md.push_str(&format!("\n## {system}\n\n"));
        let Some(&(_, first)) = picked.first() else {
            md.push_str("No finished trial.\n");
            continue;
        };
        let t = &sweep.trials[first];
        let cfg = t.load_config()?;
        let test = load_split(&cfg, "test")?;
        let mut models = Vec::new();
        for (row, i) in &picked {
            let t = &sweep.trials[*i];
            let (_, m, _) = crate::run::load_model(&RunDir::new(&t.dir), device)?;
            models.push((t.name.clone(), format!("{row} ({})", t.name), m));
        }
        let named: Vec<_> = models
            .iter()
            .map(|(tag, name, m)| (tag.clone(), name.clone(), m))
            .collect();
        let dir = sweep.out.join("figures").join(system);
        let (figs, _) = variant_figures(&dir, &named, &test, (steps, trajectories), device)?;
        for (caption, path) in figs {
            md.push_str(&format!(
                "{caption}:\n\n![{caption}]({})\n\n",
                relative(&sweep.out, &path)
            ));
        }
    }
    let p = sweep.out.join("figures.md");
    crate::files::write_atomically(&p, |f| f.write_all(md.as_bytes()))?;
    Ok(p)
}

/// `p` relative to `base` where it lies under it.
fn relative(base: &Path, p: &Path) -> String {
    p.strip_prefix(base)
        .map(|r| r.display().to_string())
        .unwrap_or_else(|_| p.display().to_string())
}
