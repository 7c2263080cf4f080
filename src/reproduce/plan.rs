//! `lagvae reproduce --plan`: the stages and trials a reproduction would
//! run, each with an estimate on this machine from a short measured step,
//! and the commands that run them on a Slurm cluster or a GPU; it trains
//! nothing.
use super::{ablation_sweep, Budget, Mode, ReproduceOptions};
use crate::data::windows::batches_per_epoch;
use crate::data::GenerateOptions;
use crate::error::Result;
use crate::run::config::Config;
use crate::system::SystemKind;
use std::collections::BTreeMap;
use std::fmt::Write as _;

/// Windows per measured step: large enough to be in the regime of the real
/// batch, small enough that PAIG's step takes seconds.
const PROBE_BATCH: usize = 128;

/// One trial's estimate.
struct Row {
    name: String,
    batch: usize,
    steps_per_epoch: usize,
    epochs: usize,
    threads: usize,
    step_s: f64,
}

impl Row {
    fn hours(&self) -> f64 {
        self.step_s * (self.steps_per_epoch * self.epochs) as f64 / 3600.0
    }
}

/// Hours as minutes below one.
fn duration(hours: f64) -> String {
    if hours < 1.0 {
        format!("{:.0} min", hours * 60.0)
    } else {
        format!("{hours:.1} h")
    }
}

/// Steps an epoch of `cfg` on `system`'s data set of `trajectories`
/// initial conditions (its train split).
fn steps_per_epoch(system: SystemKind, trajectories: usize, cfg: &Config) -> Result<usize> {
    let mut g = GenerateOptions::paper(system);
    g.trajectories = trajectories;
    let (n_train, _) = g.split_sizes()?;
    let spec = system.spec();
    let zero = spec.control_set.iter().any(|u| u.iter().all(|&x| x == 0.0));
    Ok(batches_per_epoch(
        (n_train, g.frames, spec.control_set.len()),
        zero,
        cfg.train.t_pred + 1,
        cfg.train.batch,
        cfg.train.homogeneous_controls,
    ))
}

/// The plan as Markdown. Measures one short training step per (system,
/// variant) at [`PROBE_BATCH`] windows on the trial's threads and scales it
/// to the trial's batch; writes the sweep file the Slurm command needs.
pub fn plan(opts: &ReproduceOptions) -> Result<String> {
    super::check_systems(&opts.systems)?;
    let budget = Budget::new(opts.mode);
    std::fs::create_dir_all(&opts.out).map_err(|e| crate::error::Error::io(&opts.out, e))?;
    let sweep = ablation_sweep(opts, &budget)?;
    let workers = crate::data::generate::default_workers();
    let jobs = opts.jobs.max(1);
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# Plan of `lagvae reproduce{}` on this machine ({workers} cores)\n",
        opts.mode.flag()
    );
    let _ = writeln!(md, "1. **Data**: the default data set of each system ({} initial conditions, every control), generated in seconds where missing.", budget.data_trajectories);
    let _ = writeln!(md, "2. **Main models**:");
    let mut main_hours = 0.0;
    let mut step_cache: BTreeMap<(SystemKind, String, usize), f64> = BTreeMap::new();
    let mut measure = |system: SystemKind, variant: &str, sets: &[String], threads: usize| {
        let key = (system, variant.to_string(), threads);
        if let Some(&s) = step_cache.get(&key) {
            return Ok::<f64, crate::error::Error>(s);
        }
        eprintln!("[plan] timing a step of {system} {variant} ({threads} thread(s))");
        let t = crate::bench::train_step(system, variant, sets, PROBE_BATCH, 2, 1, threads.max(1))?;
        let s = t.median_ms / 1e3;
        step_cache.insert(key, s);
        Ok(s)
    };
    for &system in &opts.systems {
        let pretrained = opts.pretrained.join(system.name());
        if pretrained.join("config.yaml").is_file() {
            let _ = writeln!(
                md,
                "   - {system}: `{}` is reused (no training).",
                pretrained.display()
            );
            continue;
        }
        let cfg = Config::load(
            &opts.configs.join(system.name()).join("cavae.yaml"),
            &budget.train_sets,
        )?;
        let row = Row {
            name: format!("{system}-cavae"),
            batch: cfg.train.batch,
            steps_per_epoch: steps_per_epoch(system, budget.data_trajectories, &cfg)?,
            epochs: cfg.train.epochs,
            threads: workers,
            step_s: measure(system, "cavae", &budget.train_sets, workers)?
                * (cfg.train.batch as f64 / PROBE_BATCH as f64),
        };
        main_hours += row.hours();
        let _ = writeln!(
            md,
            "   - {system}: train `configs/{system}/cavae.yaml`, {} epochs of {} steps at {:.2} s: about {}.",
            row.epochs,
            row.steps_per_epoch,
            row.step_s,
            duration(row.hours())
        );
    }
    let trial_threads = |cfg: &Config| match cfg.train.threads {
        0 => (workers / jobs).max(1),
        t => t,
    };
    let mut rows = Vec::new();
    for t in &sweep.trials {
        let cfg = t.load_config()?;
        let threads = trial_threads(&cfg);
        let step = measure(t.system, &t.variant, &t.sets, threads)?;
        rows.push(Row {
            name: t.name.clone(),
            batch: cfg.train.batch,
            steps_per_epoch: steps_per_epoch(t.system, budget.sweep_trajectories, &cfg)?,
            epochs: cfg.train.epochs,
            threads,
            step_s: step * (cfg.train.batch as f64 / PROBE_BATCH as f64),
        });
    }
    let trial_hours: f64 = rows.iter().map(Row::hours).sum();
    let _ = writeln!(
        md,
        "3. **Ablation sweep** `{}`: {} trials, {jobs} at a time; about {:.1} trial-hours, so about {:.1} days here.\n",
        sweep.path.display(),
        rows.len(),
        trial_hours,
        trial_hours / jobs as f64 / 24.0
    );
    let _ = writeln!(md, "| trial | batch | steps an epoch | epochs | threads | s a step | training |\n|---|---|---|---|---|---|---|");
    for r in &rows {
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {:.2} | {} |",
            r.name,
            r.batch,
            r.steps_per_epoch,
            r.epochs,
            r.threads,
            r.step_s,
            duration(r.hours())
        );
    }
    let _ = writeln!(
        md,
        "\n4. **Evaluation, control, figures**: minutes per system.\n"
    );
    let _ = writeln!(
        md,
        "In all about {:.2} days on this machine. Step times: the median of 2 steps after 1 warm-up at {PROBE_BATCH} windows, scaled linearly to the trial's batch (an estimate: larger batches use the cores a little better). Trials already finished, or recorded in a `--records` folder, are not trained again.\n",
        (main_hours + trial_hours / jobs as f64) / 24.0
    );
    let _ = writeln!(md, "## Elsewhere\n");
    let _ = writeln!(
        md,
        "- **A Slurm cluster**: `lagvae sweep {} --executor slurm [--gpus-per-trial 1]` submits the {} trials as one job array (docs/sweeps.md); its wall time is then about the longest trial, {} here. Then `lagvae reproduce{}` on the same folders reports them without training.",
        sweep.path.display(),
        rows.len(),
        duration(rows.iter().map(Row::hours).fold(0.0, f64::max)),
        opts.mode.flag()
    );
    let _ = writeln!(md, "- **A GPU**: `cargo build --release --features gpu`, then `lagvae reproduce{} --device gpu` (burn's wgpu backend, docs/gpu.md); no GPU timing is measured here.", opts.mode.flag());
    if opts.mode == Mode::Full {
        let _ = writeln!(md, "- **A budget**: `lagvae reproduce --budget epochs=10` trains every ablation trial 10 epochs on the full data (3 seeds), the budget of the committed tables.");
    }
    Ok(md)
}
