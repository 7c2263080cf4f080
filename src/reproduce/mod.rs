//! `lagvae reproduce`: the whole paper in one command. Per system: generate
//! the data, train the caVAE (or reuse `pretrained/<system>`), evaluate it,
//! run the ablation sweep, control from images, draw the figures; then one
//! Markdown report, `report/index.md`, next to its images. Every stage skips
//! what is already done (data, finished trainings and trials), so an
//! interrupted reproduction continues where it stopped.
pub mod plan;
pub mod report;

use crate::control::tune::TuneRequest;
use crate::control::{control_run, ControlRequest, GainChoice};
use crate::data::GenerateOptions;
use crate::error::{Error, Result};
use crate::eval::evaluate_with;
use crate::paper::VARIANTS;
use crate::run::config::Config;
use crate::run::{load_split, RunDir};
use crate::sweep::Sweep;
use crate::system::SystemKind;
pub use plan::plan;
use report::{ControlRow, Report, SystemResult};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// How much compute a reproduction spends.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Mode {
    /// Small budgets, minutes in all: a check that every stage runs.
    Quick,
    /// The ablation trials at this many epochs on the full data sets (3
    /// seeds, one thread each): the budget of the committed tables.
    Epochs(usize),
    /// The configs' schedules (the paper's).
    #[default]
    Full,
}

impl Mode {
    /// The flag that asks for it (empty for the full run).
    pub fn flag(&self) -> String {
        match self {
            Self::Quick => " --quick".into(),
            Self::Epochs(n) => format!(" --budget epochs={n}"),
            Self::Full => String::new(),
        }
    }

    /// The folder name under runs/ of its trainings.
    fn runs(&self) -> String {
        match self {
            Self::Quick => "reproduce-quick".into(),
            Self::Epochs(n) => format!("reproduce-epochs{n}"),
            Self::Full => "reproduce".into(),
        }
    }
}

/// The sweeps whose committed records make the report's budget ablation
/// tables: (sweep file stem under `configs/sweeps/`, records folder under
/// `ReproduceOptions::committed`). The `_vpt` sweeps trained the same
/// trials again for the valid prediction time, which older records lack.
pub const COMMITTED: &[(&str, &str)] = &[
    ("pendulum_ablations", "pendulum_ablations"),
    ("pendulum_ablations_vpt", "pendulum_ablations_vpt"),
    ("pendulum_paig_vpt", "pendulum_paig_vpt"),
    ("two_dof_ablations", "two_dof_ablations"),
    ("two_dof_cavae_vpt", "two_dof_cavae_vpt"),
    ("two_dof_ablations_vpt", "two_dof_ablations_vpt"),
    ("two_dof_paig", "two_dof_paig"),
];

/// What to reproduce and how much compute to spend.
#[derive(Debug, Clone)]
pub struct ReproduceOptions {
    /// Systems, in order.
    pub systems: Vec<SystemKind>,
    /// Quick, a budget of epochs, or the paper's schedules.
    pub mode: Mode,
    /// Report folder.
    pub out: PathBuf,
    /// The lagvae executable (sweep trials run as its child processes).
    pub exe: PathBuf,
    /// Sweep trials at once.
    pub jobs: usize,
    /// Where the configs are (`configs/`).
    pub configs: PathBuf,
    /// Where data sets (`data/`) and trainings (`runs/`) go.
    pub work: PathBuf,
    /// Pretrained models, `<this>/<system>` (reused when present).
    pub pretrained: PathBuf,
    /// A records folder for this run's ablation sweep (`lagvae sweep
    /// --records`): recorded trials count as done and are not trained.
    pub records: Option<PathBuf>,
    /// Where the committed sweep records are ([`COMMITTED`]; None: leave
    /// that table out).
    pub committed: Option<PathBuf>,
    /// Where training, evaluation and control compute.
    pub device: crate::run::DeviceChoice,
}

impl ReproduceOptions {
    /// The main data folder of `system`.
    fn data(&self, system: SystemKind) -> PathBuf {
        let name = match self.mode {
            Mode::Quick => format!("quick-{system}"),
            _ => system.name().to_string(),
        };
        self.work.join("data").join(name)
    }
}

/// The budgets of one mode.
struct Budget {
    /// Initial conditions of the main data set.
    data_trajectories: usize,
    /// Initial conditions of the ablation sweep's data set.
    sweep_trajectories: usize,
    /// Overrides of the main training (empty: the config's schedule).
    train_sets: Vec<String>,
    /// Overrides of every ablation trial.
    sweep_sets: Vec<String>,
    /// Seeds of the ablation sweep.
    seeds: Vec<u64>,
    /// Random control starts.
    control_starts: usize,
    /// Test trajectories averaged in the horizon curves.
    horizon_trajectories: usize,
}

impl Budget {
    fn new(mode: Mode) -> Self {
        if let Mode::Epochs(n) = mode {
            // The committed budget sweeps' overrides, so that their records
            // stand for these trials; a main model not in pretrained/ gets
            // the same epochs.
            return Self {
                train_sets: vec![format!("train.epochs={n}")],
                sweep_sets: vec![format!("train.epochs={n}"), "train.threads=1".into()],
                ..Self::new(Mode::Full)
            };
        }
        if mode == Mode::Quick {
            Self {
                data_trajectories: 64,
                sweep_trajectories: 8,
                train_sets: vec!["train.epochs=10".into(), "train.batch=256".into()],
                sweep_sets: vec![
                    "train.epochs=1".into(),
                    "train.batch=64".into(),
                    "model.unet=[4, 8, 8]".into(),
                ],
                seeds: vec![0],
                control_starts: 10,
                horizon_trajectories: 4,
            }
        } else {
            Self {
                data_trajectories: 512,
                sweep_trajectories: 512,
                train_sets: Vec::new(),
                sweep_sets: Vec::new(),
                seeds: vec![0, 1, 2],
                control_starts: 50,
                horizon_trajectories: 16,
            }
        }
    }
}

fn write_text(path: &Path, text: &str) -> Result<()> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    }
    crate::files::write_atomically(path, |f| f.write_all(text.as_bytes()))
}

/// Generates `trajectories` initial conditions of `system` into `dir`
/// unless a data set is already there.
fn ensure_data(system: SystemKind, dir: &Path, trajectories: usize) -> Result<()> {
    if dir.join("train.safetensors").is_file() && dir.join("test.safetensors").is_file() {
        return Ok(());
    }
    eprintln!(
        "[reproduce] generating {system} data ({trajectories} initial conditions) in {}",
        dir.display()
    );
    let mut opts = GenerateOptions::paper(system);
    opts.trajectories = trajectories;
    let g = crate::data::generate(&opts, &|_| {})?;
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    crate::data::save_datasets(&[
        (&dir.join("train.safetensors"), &g.train),
        (&dir.join("test.safetensors"), &g.test),
    ])
}

/// The main caVAE run: `pretrained/<system>` when it exists, else a
/// training of the system's cavae.yaml (resumed if interrupted).
fn main_run(
    opts: &ReproduceOptions,
    budget: &Budget,
    system: SystemKind,
    data: &Path,
) -> Result<(RunDir, bool)> {
    let pretrained = RunDir::new(opts.pretrained.join(system.name()));
    if pretrained.config().is_file() {
        return Ok((pretrained, true));
    }
    let run = RunDir::new(
        opts.work
            .join("runs")
            .join(opts.mode.runs())
            .join(format!("{system}-cavae")),
    );
    let mut sets = vec![
        format!("data={}", data.display()),
        format!("train.device={}", opts.device),
    ];
    sets.extend(budget.train_sets.iter().cloned());
    let cfg = Config::load(&opts.configs.join(system.name()).join("cavae.yaml"), &sets)?;
    let resume = crate::run::checkpoint::exists(&run.latest());
    let done = resume
        && crate::run::checkpoint::load_state(&run.latest())
            .is_ok_and(|s| s.epoch as usize >= cfg.train.epochs);
    if !done {
        eprintln!(
            "[reproduce] training {system} caVAE ({} epochs) in {}",
            cfg.train.epochs,
            run.root.display()
        );
        crate::train::train(&cfg, &run, resume, &mut |_| {})?;
    }
    Ok((run, false))
}

/// The ablation sweep over the chosen systems, as a sweep file in the report
/// folder (so `lagvae sweep` can continue or inspect it).
fn ablation_sweep(opts: &ReproduceOptions, budget: &Budget) -> Result<Sweep> {
    let systems: Vec<&str> = opts.systems.iter().map(|s| s.name()).collect();
    let variants: Vec<&str> = VARIANTS.iter().map(|v| v.0).collect();
    let data = opts.work.join("data").join(if opts.mode == Mode::Quick {
        "quick-sweep-{system}"
    } else {
        "{system}"
    });
    // The configs' own data paths are data/<system> of the working folder:
    // no override then, so trials match the committed records' overrides.
    let mut sets = Vec::new();
    if opts.mode == Mode::Quick || opts.work != Path::new(".") {
        let data = std::path::absolute(&data).map_err(|e| Error::io(&data, e))?;
        sets.push(format!("data={}", data.display()));
    }
    sets.extend(budget.sweep_sets.iter().cloned());
    let configs = std::fs::canonicalize(&opts.configs).map_err(|e| Error::io(&opts.configs, e))?;
    // Trial folders (checkpoints: gigabytes) live with the other runs; the
    // report keeps a copy of the table.
    let out = opts
        .work
        .join("runs")
        .join(opts.mode.runs())
        .join("ablations");
    let out = std::path::absolute(&out).map_err(|e| Error::io(&out, e))?;
    let yaml = format!(
        "# Written by `lagvae reproduce{}`: the ablation table (docs/paper.md).\nsystems: [{}]\nvariants: [{}]\nconfigs: {}\nout: {}\ngrid:\n  train.seed: [{}]\nset:\n{}",
        opts.mode.flag(),
        systems.join(", "),
        variants.join(", "),
        configs.display(),
        out.display(),
        budget.seeds.iter().map(|s| s.to_string()).collect::<Vec<_>>().join(", "),
        sets.iter().map(|s| format!("  - \"{s}\"\n")).collect::<String>()
    );
    let path = opts.out.join("ablations.yaml");
    write_text(&path, &yaml)?;
    let mut sweep = Sweep::load(&path)?;
    sweep.records = opts.records.clone();
    sweep.device = Some(opts.device);
    Ok(sweep)
}

/// One budget ablation table made from committed sweep records.
pub(crate) struct CommittedTable {
    /// The sweep file.
    pub(crate) sweep: PathBuf,
    /// Its records folder.
    pub(crate) records: PathBuf,
    /// The sweep's report ([`crate::sweep::report`]): Markdown and CSV.
    pub(crate) md: String,
    pub(crate) csv: String,
}

/// The tables of [`COMMITTED`] that cover one of the chosen systems and
/// whose sweep file and records folder are both there.
fn committed_tables(opts: &ReproduceOptions) -> Result<Vec<CommittedTable>> {
    let Some(root) = &opts.committed else {
        return Ok(Vec::new());
    };
    let mut out = Vec::new();
    for (stem, dir) in COMMITTED {
        let sweep = opts.configs.join("sweeps").join(format!("{stem}.yaml"));
        let records = root.join(dir);
        if !sweep.is_file() || !records.is_dir() {
            continue;
        }
        let mut sw = Sweep::load(&sweep)?;
        if !sw.trials.iter().any(|t| opts.systems.contains(&t.system)) {
            continue;
        }
        sw.records = Some(records.clone());
        let (md, csv) = crate::sweep::report(&sw);
        out.push(CommittedTable {
            sweep,
            records,
            md,
            csv,
        });
    }
    Ok(out)
}

/// Refuses, naming `--system`, a system the paper's pipeline cannot run on:
/// it starts from the caVAE, which reads and draws flat frames, and ends in
/// the energy-based controller, which needs one control per coordinate.
pub fn check_systems(systems: &[SystemKind]) -> Result<()> {
    if systems.is_empty() {
        return Err(Error::invalid("--system", "name at least one system"));
    }
    for kind in systems {
        let spec = kind.spec();
        if spec.image.style == crate::system::Style::Shaded {
            return Err(Error::invalid(
                "--system",
                format!(
                    "{kind}: its frames are shaded, and the pipeline's main model, the caVAE, needs flat ones; train the whole-image variants with lagvae sweep (docs/systems.md)"
                ),
            ));
        }
        crate::control::check_fully_actuated(spec)
            .map_err(|e| Error::invalid("--system", format!("{e}; the pipeline ends in that controller (train and sweep it without reproduce)")))?;
    }
    Ok(())
}

/// Runs the whole reproduction; returns the report's path.
pub fn reproduce(opts: &ReproduceOptions) -> Result<PathBuf> {
    check_systems(&opts.systems)?;
    let start = Instant::now();
    let budget = Budget::new(opts.mode);
    std::fs::create_dir_all(&opts.out).map_err(|e| Error::io(&opts.out, e))?;
    let device = opts.device.plain()?;
    let mut results = Vec::new();
    // Data first for everything, so the sweep's children find theirs.
    for &system in &opts.systems {
        ensure_data(system, &opts.data(system), budget.data_trajectories)?;
        if opts.mode == Mode::Quick {
            let sweep_data = opts.work.join("data").join(format!("quick-sweep-{system}"));
            ensure_data(system, &sweep_data, budget.sweep_trajectories)?;
        }
    }
    let t = Instant::now();
    let sweep = ablation_sweep(opts, &budget)?;
    eprintln!(
        "[reproduce] ablation sweep: {} trials in {}",
        sweep.trials.len(),
        sweep.out.display()
    );
    let threads = (crate::data::generate::default_workers() / opts.jobs.max(1)).max(1);
    let failed = crate::sweep::run_local(
        &sweep,
        &opts.exe,
        (opts.jobs, threads),
        &crate::viewer::RerunMode::Off,
        &mut |i, ok| {
            eprintln!(
                "[reproduce]   trial {} {}",
                sweep.trials[i].name,
                if ok {
                    "done"
                } else {
                    "FAILED (see its error.txt)"
                }
            )
        },
    )?;
    let (md, csv) = crate::sweep::write_report(&sweep)?;
    let sweep_md = opts.out.join("ablations.md");
    for (from, to) in [(&md, &sweep_md), (&csv, &opts.out.join("ablations.csv"))] {
        std::fs::copy(from, to).map_err(|e| Error::io(to, e))?;
    }
    let sweep_s = t.elapsed().as_secs_f64();
    for &system in &opts.systems {
        let data = opts.data(system);
        let mut stages = Vec::new();
        let t = Instant::now();
        let (main, reused) = main_run(opts, &budget, system, &data)?;
        stages.push(("train".to_string(), t.elapsed().as_secs_f64()));
        let t = Instant::now();
        let eval = evaluate_with(
            &main,
            &crate::eval::EvalOptions {
                data: Some(data.clone()),
                ..Default::default()
            },
            &device,
        )?;
        let dir = opts.out.join(system.name());
        write_text(
            &dir.join("eval.json"),
            &serde_json::to_string_pretty(&eval).expect("serialises"),
        )?;
        stages.push(("eval".to_string(), t.elapsed().as_secs_f64()));
        let t = Instant::now();
        let mut controls = Vec::new();
        // The paper's gains, those derived from the model (auto), and those
        // tuned for the model where its config has them.
        let tuned = main.load_config()?.control_settings()?.tuned;
        let mut sets = vec![(GainChoice::Paper, ""), (GainChoice::auto(), "-auto")];
        if tuned.is_some() {
            sets.push((GainChoice::Tuned, "-tuned"));
        }
        // The pretrained models' control.auto and tuned gains, and the auto
        // default, were chosen on seed-0 starts: the report runs others.
        let grid = TuneRequest::default();
        for &(gains, tag) in &sets {
            for steps in [100, 200] {
                let (summary, _) = control_run(
                    &main,
                    &ControlRequest {
                        steps: Some(steps),
                        starts: Some(budget.control_starts),
                        seed: grid.report_seed,
                        dir: Some(dir.join(format!("control{tag}-{steps}"))),
                        gains,
                        device: opts.device,
                        ..Default::default()
                    },
                )?;
                controls.push(ControlRow {
                    dir: format!("control{tag}-{steps}"),
                    steps,
                    summary,
                });
            }
        }
        // The protocol in one step: auto settings chosen on seed 0 by
        // `lagvae tune`, reported on the same held-out starts.
        let tune = crate::control::tune::tune(
            &main,
            &TuneRequest {
                starts: budget.control_starts,
                steps: Some(100),
                dir: Some(dir.join("tune")),
                device: opts.device,
                ..grid
            },
        )?;
        // The paper's single start, for the control chart.
        let (single_summary, single) = control_run(
            &main,
            &ControlRequest {
                steps: Some(200),
                dir: Some(dir.join("control-paper-start")),
                device: opts.device,
                ..Default::default()
            },
        )?;
        stages.push(("control".to_string(), t.elapsed().as_secs_f64()));
        let t = Instant::now();
        let figures = system_figures(
            &dir,
            system,
            (&main, &data),
            &sweep,
            &budget,
            (&single[0], &single_summary.goal),
            (&eval.coordinates, &device),
        )?;
        stages.push(("figures".to_string(), t.elapsed().as_secs_f64()));
        results.push(SystemResult {
            system,
            main,
            reused_pretrained: reused,
            eval,
            controls,
            tuned,
            tune,
            figures,
            stages,
        });
    }
    let committed = committed_tables(opts)?;
    let index = opts.out.join("index.md");
    let report = Report {
        opts,
        results: &results,
        sweep: &sweep,
        sweep_md: &sweep_md,
        sweep_csv: &std::fs::read_to_string(&csv).map_err(|e| Error::io(&csv, e))?,
        committed: &committed,
        failed: &failed,
        sweep_s,
        total_s: start.elapsed().as_secs_f64(),
    };
    write_text(&index, &report.to_markdown())?;
    write_text(&opts.out.join("summary.json"), &report.to_summary_json())?;
    log_figures(&opts.out, &results);
    Ok(index)
}

/// The figures of one system, into `dir`; returns (caption, path) pairs
/// for the report, each a file that exists.
fn system_figures(
    dir: &Path,
    system: SystemKind,
    (main, data): (&RunDir, &Path),
    sweep: &Sweep,
    budget: &Budget,
    (episode, goal): (&crate::control::Episode, &[f64]),
    (fits, device): (&[crate::eval::CoordFit], &burn::tensor::Device),
) -> Result<Vec<(String, PathBuf)>> {
    use crate::paper::figures::*;
    let mut figs = Vec::new();
    let (cfg, model, _) = crate::run::load_model(main, device)?;
    let mut cfg = cfg;
    cfg.data = data.to_path_buf();
    let test = load_split(&cfg, "test")?;
    let spec = system.spec();
    // Every variant's model: the main one, then seed 0 of each finished trial.
    let mut models = vec![("main".to_string(), model)];
    for (i, t) in sweep.trials.iter().enumerate() {
        let seed0 = t.point.iter().any(|(k, v)| k == "train.seed" && v == "0");
        if t.system != system || !seed0 || sweep.status(i) != crate::sweep::Status::Done {
            continue;
        }
        let (_, m, _) = crate::run::load_model(&RunDir::new(&t.dir), device)?;
        models.push((t.variant.clone(), m));
    }
    let named: Vec<(String, String, &crate::model::CaVae)> = models
        .iter()
        .map(|(file, m)| {
            let name = if file == "main" {
                format!("caVAE, main model ({})", main.root.display())
            } else {
                file.clone()
            };
            (file.clone(), name, m)
        })
        .collect();
    let (variant_figs, mut firsts) = variant_figures(
        dir,
        &named,
        &test,
        (60, budget.horizon_trajectories),
        device,
    )?;
    figs.extend(variant_figs);
    let main_model = &models[0].1;
    let p = dir.join("coordinates.png");
    coordinates_chart(&p, main_model, fits, &test, device)?;
    figs.push((
        "learned against true coordinates (test frames, after the fit)".into(),
        p,
    ));
    let p = dir.join("potential.png");
    if potential_chart(&p, main_model, fits, spec, device)? {
        figs.push(("learned V against the true potential".into(), p));
    }
    let p = dir.join("energy.png");
    let r = firsts.swap_remove(0);
    if energy_chart(&p, main_model, spec, &r, 0)? {
        figs.push(("energy along a 60-step prediction".into(), p));
    }
    let p = dir.join("control.png");
    control_chart(&p, spec, episode, goal)?;
    figs.push(("control from the paper's start (200 steps)".into(), p));
    let strip = dir.join("control-paper-start").join("episode.png");
    if strip.is_file() {
        figs.push((
            "control from the paper's start: frames the controller saw (every 5th)".into(),
            strip,
        ));
    }
    Ok(figs)
}

/// Every figure of the report into `report/figures.rrd`, for the viewer.
fn log_figures(out: &Path, results: &[SystemResult]) {
    let log = match crate::viewer::RunLog::open(
        &crate::viewer::RerunMode::Save,
        &out.join("figures.rrd"),
    ) {
        Ok(l) => l,
        Err(e) => {
            eprintln!("warning: report/figures.rrd not written: {e}");
            return;
        }
    };
    if let Some(rec) = log.stream() {
        for r in results {
            for (k, (_, path)) in r.figures.iter().enumerate() {
                let name = path
                    .file_stem()
                    .map(|s| s.to_string_lossy().into_owned())
                    .unwrap_or_default();
                if let Ok(img) = crate::viewer::rerun::EncodedImage::from_file(path) {
                    let _ = rec.log(format!("figures/{}/{k:02}_{name}", r.system), &img);
                }
            }
        }
    }
    if let Err(e) = log.finish() {
        eprintln!("warning: report/figures.rrd: {e}");
    }
}
