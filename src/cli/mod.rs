//! The `lagvae` command line: one subcommand per stage of the method.
use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};
use lagvae::data::{self, generate::total_frames, GenerateOptions};
use lagvae::viz::frames::save_frame_png;
use lagvae::viewer::{RerunMode, RunLog, TrainingLog};
use lagvae::sim::{FrameRenderer, Simulator};
use lagvae::system::{frame_time, parse_vector, SystemKind, DT};
use std::path::{Path, PathBuf};

/// `println!` that goes quiet once the reader has gone (`lagvae eval RUN |
/// head`): Rust ignores SIGPIPE, so `println!` would panic on the closed
/// pipe. The command itself carries on (a run's files are still written).
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        match writeln!(std::io::stdout().lock(), $($arg)*) {
            Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => {
                panic!("failed printing to stdout: {e}")
            }
            _ => {}
        }
    }};
}

/// Learn interpretable Lagrangian dynamics from images (Zhong & Leonard, 2020).
#[derive(Debug, Parser)]
// The version names the commit, as trial records do.
#[command(
    name = "lagvae",
    version = concat!(env!("CARGO_PKG_VERSION"), " (git ", env!("LAGVAE_GIT_COMMIT"), ")"),
    about
)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Simulate and render a data set: DIR/train.safetensors and DIR/test.safetensors.
    Generate(GenerateArgs),
    /// Render one frame of a state to a PNG (upscaled for viewing).
    Render(RenderArgs),
    /// Simulate from a state under a constant control; print the states as JSON.
    Simulate(SimulateArgs),
    /// Print the shapes and metadata of a data set file (validating it).
    Inspect(InspectArgs),
    /// Train a model from a YAML config into a run folder.
    Train(TrainArgs),
    /// Per-pixel MSE (train and test) and interpretability of a trained run.
    Eval(EvalArgs),
    /// Predict a test trajectory far ahead from its first two frames.
    Predict(PredictArgs),
    /// Energy-based swing-up from images with a trained run (one start, or
    /// the success rate over random starts).
    Control(ControlArgs),
    /// Run a sweep of trials (systems x variants x grid), or one trial of it.
    Sweep(SweepArgs),
    /// The whole paper: generate, train (or reuse pretrained), eval,
    /// ablation sweep, control, figures, and report/index.md.
    Reproduce(ReproduceArgs),
    /// Benchmarks (timings, not tests).
    Bench(BenchArgs),
}

#[derive(Debug, Args)]
struct ReproduceArgs {
    /// Systems (repeatable; default: all three).
    #[arg(long = "system", value_name = "SYSTEM")]
    systems: Vec<String>,
    /// Small budgets: minutes instead of days; the report says so.
    #[arg(long)]
    quick: bool,
    /// Report folder.
    #[arg(long, default_value = "report")]
    out: PathBuf,
    /// Ablation trials at once.
    #[arg(long, default_value_t = 1)]
    jobs: usize,
}

/// The one-step predictions of `--filter`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum FilterPredict {
    /// At constant velocity.
    Constant,
    /// By the learned dynamics under the applied control.
    Learned,
}

/// The gain sets a run's config offers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum GainSet {
    /// The paper's (control.kp, control.kd).
    Paper,
    /// Tuned for this model (control.tuned).
    Tuned,
}

#[derive(Debug, Args)]
struct ControlArgs {
    /// A run folder (or a pretrained model folder).
    run: PathBuf,
    /// Start state, comma-separated [q, qdot] (or q alone, at rest);
    /// default: the config's control.start.
    #[arg(long, value_name = "STATE", allow_hyphen_values = true)]
    start: Option<String>,
    /// Goal configuration q (velocities of a full state are ignored); it is
    /// rendered and encoded; default: the config's control.goal.
    #[arg(long, value_name = "STATE", allow_hyphen_values = true)]
    goal: Option<String>,
    /// Control steps of 0.05 s (default: the config's control.steps, 100).
    #[arg(long)]
    steps: Option<usize>,
    /// Run K random starts from the data distribution and report the success
    /// rate (instead of one start).
    #[arg(long, value_name = "K")]
    starts: Option<usize>,
    /// Seed of the random starts.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Proportional gains, one per coordinate (default: the config's control.kp).
    #[arg(long, value_name = "K1,K2", allow_hyphen_values = true)]
    kp: Option<String>,
    /// Derivative gains, one per coordinate (default: the config's control.kd).
    #[arg(long, value_name = "K1,K2", allow_hyphen_values = true)]
    kd: Option<String>,
    /// Which gains --kp / --kd default to: the paper's (control.kp, control.kd)
    /// or those tuned for this model (control.tuned).
    #[arg(long, value_enum, default_value = "paper")]
    gains: GainSet,
    /// Velocities from an alpha-beta filter of the encodings (the paper's:
    /// their plain difference; default: control.tuned.filter with --gains tuned).
    #[arg(long, value_name = "ALPHA,BETA")]
    filter: Option<String>,
    /// How --filter predicts the track one step: at constant velocity, or by
    /// the learned dynamics under the applied control.
    #[arg(long, value_enum, default_value = "constant", requires = "filter")]
    filter_predict: FilterPredict,
    /// rerun logging of the first episode (frames, coordinates, controls):
    /// off, save (RUN/control/run.rrd), spawn or connect[=HOST:PORT].
    #[arg(long, default_value = "save", value_name = "MODE")]
    rerun: String,
}

#[derive(Debug, Args)]
struct SweepArgs {
    /// The sweep file (e.g. configs/sweeps/smoke.yaml).
    file: PathBuf,
    /// Trials run at once (each a child process with cores / jobs threads).
    #[arg(long, default_value_t = 1)]
    jobs: usize,
    /// The trials' run folders (checkpoints) and the report go here instead
    /// of the sweep file's `out:` (default runs/sweeps/<sweep name>): put
    /// long sweeps outside the work tree. Give the same --out to resume,
    /// --status or --report them.
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// List the trials and their state; run nothing.
    #[arg(long)]
    dry_run: bool,
    /// Only write the report table from the finished trials.
    #[arg(long)]
    report: bool,
    /// Also draw every variant's 60-step prediction strip and the per-pixel
    /// MSE against horizon chart per system (`SWEEP_OUT/figures.md`), from
    /// the finished trials; with --report, after the table.
    #[arg(long)]
    figures: bool,
    /// Test trajectories the horizon curves of --figures average.
    #[arg(long, default_value_t = 16, value_name = "N")]
    figure_trajectories: usize,
    /// Run trial I alone in this process (what the executors call).
    #[arg(long, value_name = "I")]
    trial: Option<usize>,
    /// A records folder (e.g. results/sweeps/NAME, to commit): each trial
    /// finished here writes its record there (a few kB: identity, resolved
    /// config, budget, eval.json), and a trial recorded there counts as
    /// finished, so sessions or machines without a shared disk make one
    /// report.
    #[arg(long, value_name = "DIR")]
    records: Option<PathBuf>,
    /// rerun logging of every trial: off, save (TRIAL/run.rrd), spawn or
    /// connect[=HOST:PORT].
    #[arg(long, default_value = "save", value_name = "MODE")]
    rerun: String,
    /// Where trials run: `local` (child processes here) or `slurm` (one job
    /// array, then a report job; returns after submitting).
    #[arg(long, default_value = "local", value_name = "local|slurm")]
    executor: String,
    /// Show every trial's state (pending, queued, running, partial, done,
    /// failed) from its folder and Slurm; run nothing.
    #[arg(long)]
    status: bool,
    /// Slurm partition.
    #[arg(long)]
    partition: Option<String>,
    /// Slurm time limit per trial, HH:MM:SS.
    #[arg(long, value_name = "HH:MM:SS")]
    time: Option<String>,
    /// CPUs per trial (Slurm's --cpus-per-task; also its compute threads).
    #[arg(long, default_value_t = 1)]
    cpus_per_trial: usize,
    /// GPUs per trial (--gres=gpu:N).
    #[arg(long, default_value_t = 0)]
    gpus_per_trial: usize,
    /// At most K trials at once (--array=...%K).
    #[arg(long, value_name = "K")]
    max_parallel: Option<usize>,
    /// An extra sbatch argument for both jobs (repeatable), e.g.
    /// --sbatch-arg=--account=me.
    #[arg(long = "sbatch-arg", value_name = "ARG", allow_hyphen_values = true)]
    sbatch_args: Vec<String>,
}

#[derive(Debug, Args)]
struct BenchArgs {
    #[command(subcommand)]
    what: BenchWhat,
}

#[derive(Debug, Subcommand)]
enum BenchWhat {
    /// Time the full training step (forward, backward, Adam) of a variant.
    TrainStep {
        /// pendulum, cartpole or acrobot.
        #[arg(long, default_value = "pendulum")]
        system: String,
        /// The variant's config: configs/<system>/<variant>.yaml.
        #[arg(long, default_value = "cavae")]
        variant: String,
        /// Windows per batch.
        #[arg(long, default_value_t = 512)]
        batch: usize,
        /// Timed steps.
        #[arg(long, default_value_t = 30)]
        steps: usize,
        /// Untimed steps first.
        #[arg(long, default_value_t = 5)]
        warmup: usize,
        /// Compute threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// Override a config value, KEY=VALUE (repeatable), e.g.
        /// --set model.conv=burn.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        sets: Vec<String>,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// Time the PAIG U-Net's convolutions (forward, input and weight
    /// gradient), ours against burn-flex's, on the two frames of a batch.
    Conv {
        /// pendulum, cartpole or acrobot (its frame size and PAIG widths).
        #[arg(long, default_value = "acrobot")]
        system: String,
        /// Windows per batch (the U-Net sees two frames of each).
        #[arg(long, default_value_t = 256)]
        batch: usize,
        /// Timed runs of each pass (the median is kept).
        #[arg(long, default_value_t = 5)]
        reps: usize,
        /// Compute threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Debug, Args)]
struct EvalArgs {
    /// A run folder (or a pretrained model folder).
    run: PathBuf,
    /// Data folder to evaluate on (default: the config's).
    #[arg(long)]
    data: Option<PathBuf>,
    /// Integrator of the rollouts (default: the config's eval.integrator).
    #[arg(long, value_enum)]
    integrator: Option<EvalIntegrator>,
    /// Where to write the report (default: RUN/eval.json).
    #[arg(long)]
    out: Option<PathBuf>,
}

/// The rollout integrators `lagvae eval --integrator` offers.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum EvalIntegrator {
    /// Classical fourth-order Runge-Kutta (the paper's for evaluation).
    Rk4,
    /// Explicit Euler (the paper's for training).
    Euler,
}

#[derive(Debug, Args)]
struct PredictArgs {
    /// A run folder (or a pretrained model folder).
    run: PathBuf,
    /// Frames to predict.
    #[arg(long, default_value_t = 60)]
    steps: usize,
    /// Test trajectory.
    #[arg(long, default_value_t = 0)]
    trajectory: usize,
    /// Control of the data set (0: the zero control).
    #[arg(long, default_value_t = 0)]
    control_index: usize,
    /// Keep every k-th frame in the PNG strip.
    #[arg(long, default_value_t = 4)]
    every: usize,
    /// rerun logging of the frames and errors: off, save
    /// (RUN/predict/<name>.rrd), spawn or connect[=HOST:PORT].
    #[arg(long, default_value = "save", value_name = "MODE")]
    rerun: String,
}

#[derive(Debug, Args)]
struct TrainArgs {
    /// The experiment config (e.g. configs/pendulum/cavae.yaml).
    config: PathBuf,
    /// Override a config key, e.g. --set train.epochs=10 (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    sets: Vec<String>,
    /// Run folder (default: runs/<config name>).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Continue the run in --out from its latest checkpoint.
    #[arg(long)]
    resume: bool,
    /// rerun logging: off, save (RUN/run.rrd), spawn (a viewer, and the
    /// file) or connect[=HOST:PORT] (a running viewer, and the file).
    #[arg(long, default_value = "save", value_name = "MODE")]
    rerun: String,
}

#[derive(Debug, Args)]
struct GenerateArgs {
    /// pendulum, cartpole or acrobot.
    #[arg(long)]
    system: String,
    /// Output folder (created if missing).
    #[arg(long)]
    out: PathBuf,
    /// Initial conditions in all, split into train and test; each is run under every control.
    #[arg(long, default_value_t = 512)]
    trajectories: usize,
    /// Frames per trajectory, the initial one included.
    #[arg(long, default_value_t = 20)]
    steps: usize,
    /// Seed of the initial conditions.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Share of the initial conditions held out as the test split.
    #[arg(long, default_value_t = 0.5)]
    test_fraction: f64,
    /// Worker threads (default: available cores); the output does not depend on it.
    #[arg(long)]
    workers: Option<usize>,
}

#[derive(Debug, Args)]
struct RenderArgs {
    /// pendulum, cartpole or acrobot.
    #[arg(long)]
    system: String,
    /// Comma-separated state [q, qdot], or just q (e.g. 0.5 or 0.5,0).
    #[arg(long, allow_hyphen_values = true)]
    state: String,
    /// Output PNG.
    #[arg(long)]
    out: PathBuf,
    /// Each pixel becomes a K x K block.
    #[arg(long, default_value_t = 8)]
    scale: usize,
}

#[derive(Debug, Args)]
struct SimulateArgs {
    /// pendulum, cartpole or acrobot.
    #[arg(long)]
    system: String,
    /// Comma-separated initial state [q, qdot].
    #[arg(long, allow_hyphen_values = true)]
    state: String,
    /// Comma-separated constant control (default: zeros).
    #[arg(long, allow_hyphen_values = true)]
    control: Option<String>,
    /// Frames to print, the initial state included (as in a data set).
    #[arg(long, default_value_t = 20)]
    steps: usize,
}

#[derive(Debug, Args)]
struct InspectArgs {
    /// A train.safetensors or test.safetensors file.
    file: PathBuf,
}

impl Cli {
    /// Runs the chosen subcommand.
    pub fn run(self) -> Result<()> {
        match self.command {
            Command::Generate(a) => generate(a),
            Command::Render(a) => render(a),
            Command::Simulate(a) => simulate(a),
            Command::Inspect(a) => inspect(a),
            Command::Train(a) => train(a),
            Command::Eval(a) => eval(a),
            Command::Predict(a) => predict(a),
            Command::Control(a) => control(a),
            Command::Reproduce(a) => reproduce(a),
            Command::Sweep(a) => sweep(a),
            Command::Bench(a) => bench(a),
        }
    }
}

fn system(name: &str) -> Result<SystemKind> {
    Ok(name.parse::<SystemKind>()?)
}

/// Creates `dir` if needed and proves it writable before any long work.
fn ensure_writable_dir(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir)
        .with_context(|| format!("cannot create output folder {}", dir.display()))?;
    let probe = dir.join(format!(".lagvae-write-probe-{}", std::process::id()));
    std::fs::write(&probe, b"")
        .with_context(|| format!("output folder {} is not writable", dir.display()))?;
    let _ = std::fs::remove_file(probe);
    Ok(())
}

fn generate(a: GenerateArgs) -> Result<()> {
    let kind = system(&a.system)?;
    let mut opts = GenerateOptions::paper(kind);
    opts.trajectories = a.trajectories;
    opts.frames = a.steps;
    opts.seed = a.seed;
    opts.test_fraction = a.test_fraction;
    if let Some(w) = a.workers {
        opts.workers = w;
    }
    opts.split_sizes()?;
    ensure_writable_dir(&a.out)?;
    let bar = indicatif::ProgressBar::new(total_frames(&opts));
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{msg} [{bar:30}] {pos}/{len} frames {per_sec} ETA {eta}",
        )
        .expect("valid template")
        .progress_chars("=> "),
    );
    bar.set_message(format!("{kind}"));
    let start = std::time::Instant::now();
    let g = data::generate(&opts, &|n| bar.inc(n))?;
    bar.finish_and_clear();
    let (train, test) = (&g.train, &g.test);
    let (tr, te) = (
        a.out.join("train.safetensors"),
        a.out.join("test.safetensors"),
    );
    let t_write = std::time::Instant::now();
    data::save_datasets(&[(&tr, train), (&te, test)])?;
    let write_s = t_write.elapsed().as_secs_f64();
    let secs = start.elapsed().as_secs_f64();
    let frames = total_frames(&opts);
    eprintln!(
        "{kind}: {} train + {} test trajectories x {} controls x {} frames -> {}",
        train.n_traj,
        test.n_traj,
        train.n_controls,
        train.n_frames,
        a.out.display(),
    );
    eprintln!(
        "{frames} frames in {secs:.1} s ({:.0} frames/s, {} workers): {} candidates simulated in {:.1} s, rendered in {:.1} s, written in {write_s:.1} s",
        frames as f64 / secs,
        opts.workers,
        g.candidates,
        g.sample_seconds,
        g.render_seconds,
    );
    Ok(())
}

fn render(a: RenderArgs) -> Result<()> {
    let kind = system(&a.system)?;
    let spec = kind.spec();
    let mut state = parse_vector("--state", &a.state)?;
    if state.len() == spec.nq() {
        state.resize(spec.state_dim(), 0.0);
    } else if state.len() != spec.state_dim() {
        anyhow::bail!(
            "invalid --state: {} expects {} values [{}] or {} positions, got {}",
            spec.name,
            spec.state_dim(),
            spec.state_names().join(", "),
            spec.nq(),
            state.len()
        );
    }
    spec.check_state("--state", &state)?;
    if a.scale == 0 || a.scale > 64 {
        anyhow::bail!("invalid --scale: {} is not in 1..=64", a.scale);
    }
    let mut sim = Simulator::new(spec)?;
    let mut renderer = FrameRenderer::new(&sim)?;
    let frame = renderer.render_state(&mut sim, &state)?;
    save_frame_png(&a.out, &frame, spec.image, a.scale)?;
    Ok(())
}

fn simulate(a: SimulateArgs) -> Result<()> {
    let kind = system(&a.system)?;
    let spec = kind.spec();
    let state = parse_vector("--state", &a.state)?;
    spec.check_state("--state", &state)?;
    let control = match &a.control {
        Some(c) => parse_vector("--control", c)?,
        None => vec![0.0; spec.control_dim()],
    };
    spec.check_control("--control", &control)?;
    if a.steps == 0 {
        anyhow::bail!("invalid --steps: must be at least 1");
    }
    let mut sim = Simulator::new(spec)?;
    let states = sim.rollout(&state, &control, a.steps)?;
    let time: Vec<f64> = (0..a.steps).map(frame_time).collect();
    let out = serde_json::json!({
        "system": spec.name,
        "dt": DT,
        "state_layout": spec.state_names(),
        "control_layout": spec.control_names,
        "control": control,
        "time": time,
        "states": states,
    });
    say!("{}", serde_json::to_string(&out)?);
    Ok(())
}

fn inspect(a: InspectArgs) -> Result<()> {
    let ds = data::load_dataset(&a.file)?;
    let out = serde_json::json!({
        "system": ds.spec().name,
        "split": ds.meta.split,
        "seed": ds.meta.seed,
        "dt": ds.meta.dt,
        "generator": ds.meta.generator,
        "mjcf_sha256": ds.meta.mjcf_sha256,
        "images": ds.images_shape(),
        "states": ds.states_shape(),
        "controls": ds.controls.chunks(ds.spec().control_dim()).collect::<Vec<_>>(),
        "state_layout": ds.spec().state_names(),
    });
    say!("{}", serde_json::to_string_pretty(&out)?);
    Ok(())
}

fn train(a: TrainArgs) -> Result<()> {
    let cfg = lagvae::run::config::Config::load(&a.config, &a.sets)?;
    if cfg.train.threads > 0 {
        // Read by burn's thread pool when it first starts, which is below.
        std::env::set_var("RAYON_NUM_THREADS", cfg.train.threads.to_string());
    }
    let out = a.out.clone().unwrap_or_else(|| {
        let stem = a
            .config
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        let system = &cfg.system;
        PathBuf::from("runs").join(format!("{system}-{stem}"))
    });
    let run = lagvae::run::RunDir::new(&out);
    // Counted in steps, not epochs: a PAIG epoch is an hour here, and the
    // ETA should move within it. The length is known at the first step.
    let bar = indicatif::ProgressBar::new(0);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "step {pos}/{len} [{bar:25}] {msg} {elapsed_precise} ETA {eta}",
        )
        .expect("valid template")
        .progress_chars("=> "),
    );
    let epochs = cfg.train.epochs as u64;
    let mode: RerunMode = a.rerun.parse()?;
    let log = TrainingLog::open(&mode, &cfg, &out)?;
    let state = lagvae::train::train_observed(
        &cfg,
        &run,
        a.resume,
        &mut |s| {
            log.step(s);
            let first = bar.length() == Some(0);
            bar.set_length(epochs * s.batches as u64);
            bar.set_position(s.step + 1);
            if first {
                // A resumed run starts part-way: its pace starts here.
                bar.reset_eta();
            }
            bar.set_message(format!(
                "epoch {}/{epochs} batch {}/{} loss {:.3} (recon {:.3} kl {:.3})",
                s.epoch + 1,
                s.batch + 1,
                s.batches,
                s.loss,
                s.recon,
                s.kl
            ));
        },
        &mut |epoch, model| log.epoch(epoch, model),
    )?;
    bar.finish_and_clear();
    log.finish()?;
    eprintln!(
        "trained {} epochs ({} steps) in {:.0} s; best epoch-mean loss {:.4} at epoch {}; run folder {}",
        state.epoch,
        state.step,
        state.elapsed_s,
        state.best_loss,
        state.best_epoch.map_or("-".into(), |e| e.to_string()),
        out.display()
    );
    Ok(())
}

fn eval(a: EvalArgs) -> Result<()> {
    let run = lagvae::run::RunDir::new(&a.run);
    let integrator = a.integrator.map(|m| match m {
        EvalIntegrator::Rk4 => lagvae::model::integrate::Integrator::Rk4,
        EvalIntegrator::Euler => lagvae::model::integrate::Integrator::Euler,
    });
    let r = lagvae::eval::evaluate_with(&run, a.data.as_deref(), integrator)?;
    let path = a.out.clone().unwrap_or_else(|| a.run.join("eval.json"));
    let json = serde_json::to_string_pretty(&r)?;
    lagvae::files::write_atomically(&path, |f| f.write_all(json.as_bytes()))?;
    say!(
        "| {} ({:?}, {} frames) | train | test |",
        r.system,
        r.integrator,
        r.window
    );
    say!("|---|---|---|");
    say!(
        "| per-pixel MSE x 1e-3 | {:.3} | {:.3} |",
        r.train_mse * 1e3,
        r.test_mse * 1e3
    );
    if let Some(f) = &r.reference {
        say!(
            "| black frames (draws nothing) x 1e-3 | {:.3} | {:.3} |",
            f.black.0 * 1e3,
            f.black.1 * 1e3
        );
        say!(
            "| the mean training frame x 1e-3 | {:.3} | {:.3} |",
            f.mean_frame.0 * 1e3,
            f.mean_frame.1 * 1e3
        );
    }
    say!("| windows | {} | {} |", r.windows.0, r.windows.1);
    if let Some(note) = r.diverged_note() {
        say!("warning: {note}");
    }
    if let Some(b) = &r.test_breakdown {
        let fmt = |v: &[f64]| {
            v.iter()
                .map(|x| format!("{:.3}", x * 1e3))
                .collect::<Vec<_>>()
                .join(" / ")
        };
        say!(
            "test per-pixel MSE x 1e-3 by frame (0 reconstructed, the rest rolled out): {}",
            fmt(&b.by_frame)
        );
        say!(
            "test per-pixel MSE x 1e-3 by channel (sums to the total): {}",
            fmt(&b.by_channel)
        );
    }
    for c in &r.coordinates {
        let unit = match c.kind {
            lagvae::system::CoordKind::Angle => "rad",
            lagvae::system::CoordKind::Position => "m",
        };
        say!(
            "{}: fit scale {:+.4}, offset {:.3} {unit}; test error median {:.4} {unit}, p90 {:.4} {unit}",
            c.name, c.scale, c.offset, c.median_error, c.p90_error
        );
        let bins: Vec<String> = c
            .by_range
            .iter()
            .map(|b| {
                format!(
                    "[{:+.2}, {:+.2}) {:.3} (n={})",
                    b.from, b.to, b.median_error, b.frames
                )
            })
            .collect();
        say!(
            "  median error by true {} range: {}",
            c.name,
            bins.join(", ")
        );
    }
    if let Some(l) = r.link_length_m {
        say!("learned link length: {l:.3} m");
    }
    match r.potential_corr {
        Some(c) => say!(
            "corr(V learned, V true) = {c:.4}; V learned = {:.4} x V true + const (the learned energy scale; the control gains act divided by it)",
            r.potential_scale.unwrap_or(f64::NAN)
        ),
        None => say!(
            "no V compared (MLP dynamics have no V; PAIG's V is on Cartesian positions, not the true coordinates)"
        ),
    }
    if let Some(ir) = &r.input_response {
        let fmt = |a: &[Vec<f64>]| {
            a.iter()
                .map(|row| {
                    row.iter()
                        .map(|x| format!("{x:+.3}"))
                        .collect::<Vec<_>>()
                        .join(" ")
                })
                .collect::<Vec<_>>()
                .join("; ")
        };
        say!(
            "M^-1 g at the control goal q = {:?} (true coordinates): learned [{}], true [{}]",
            ir.at,
            fmt(&ir.learned),
            fmt(&ir.truth)
        );
        if let (Some(a), Some(b), Some(round)) = (ir.det_learned, ir.det_true, ir.turned_round()) {
            let verdict = if round {
                "OPPOSITE orientation: the controller's inverse of the learned g pushes the wrong way there"
            } else {
                "same orientation"
            };
            say!("  det learned {a:+.3}, true {b:+.3}: {verdict}");
        }
    }
    eprintln!("wrote {}", path.display());
    Ok(())
}

/// The binary local child processes (sweep trials) start: on Linux the
/// very file this process runs (`/proc/self/exe`), so rebuilding lagvae
/// while a long sweep runs does not change what its later trials run.
fn own_binary() -> Result<PathBuf> {
    let running = Path::new("/proc/self/exe");
    if running.exists() {
        return Ok(running.to_path_buf());
    }
    std::env::current_exe().context("locating the lagvae binary")
}

fn sweep(a: SweepArgs) -> Result<()> {
    use lagvae::sweep::{self, Sweep};
    let mut sw = Sweep::load(&a.file)?;
    sw.records = a.records.clone();
    if let Some(out) = &a.out {
        sw.set_out(out);
    }
    if let Some(i) = a.trial {
        if std::env::var_os("RAYON_NUM_THREADS").is_none() {
            if let Some(t) = sw.trials.get(i) {
                let cfg = lagvae::run::config::Config::load(&t.config, &t.sets)?;
                if cfg.train.threads > 0 {
                    std::env::set_var("RAYON_NUM_THREADS", cfg.train.threads.to_string());
                }
            }
        }
        let run = sweep::run_trial(&sw, i, &a.rerun.parse()?)?;
        let r = run.report;
        say!(
            "trial {i} {}{}: per-pixel MSE x 1e-3 train {:.3} test {:.3}",
            sw.trials[i].name,
            if run.already_done {
                " (already finished, not rerun)"
            } else {
                ""
            },
            r.train_mse * 1e3,
            r.test_mse * 1e3
        );
        if let Some(note) = r.diverged_note() {
            say!("warning: {note}");
        }
        return Ok(());
    }
    if a.status {
        for st in sweep::slurm::status(&sw) {
            say!(
                "{}\t{}\t{}\t{}\t{}",
                st.trial,
                st.state,
                st.name,
                match (&st.job, &st.slurm_state) {
                    (Some(j), Some(s)) => format!("slurm {j} {s}"),
                    (Some(j), None) => format!("slurm {j}"),
                    _ => String::new(),
                },
                sw.progress(st.trial)
                    .map(|p| {
                        let at = match p.batches {
                            0 => format!("epochs {}/{}", p.done, p.epochs),
                            b => format!("epochs {}/{} + {b} batches", p.done, p.epochs),
                        };
                        match p.seconds_left {
                            Some(s) => format!("{at}, {}", about_left(s)),
                            None => at,
                        }
                    })
                    .unwrap_or_default()
            );
        }
        return Ok(());
    }
    match a.executor.as_str() {
        "local" => {}
        "slurm" if !a.dry_run && !a.report => {
            let exe = std::env::current_exe().context("locating the lagvae binary")?;
            let opts = sweep::slurm::SlurmOptions {
                partition: a.partition.clone(),
                time: a.time.clone(),
                cpus_per_trial: a.cpus_per_trial,
                gpus_per_trial: a.gpus_per_trial,
                max_parallel: a.max_parallel,
                sbatch_args: a.sbatch_args.clone(),
            };
            let sub = sweep::slurm::submit(&sw, &exe, &opts)?;
            match &sub.array_job {
                Some(j) => eprintln!(
                    "submitted {} trial(s) as job array {j} ({}); the others are done, queued or running",
                    sub.trials.len(),
                    sub.script.display()
                ),
                None => eprintln!("no trial to submit: every trial is done, queued or running"),
            }
            eprintln!(
                "report job {} (after the trials); `lagvae sweep {} --status` shows progress",
                sub.report_job,
                a.file.display()
            );
            say!("{}", serde_json::to_string(&sub)?);
            return Ok(());
        }
        "slurm" => {}
        other => anyhow::bail!(lagvae::Error::invalid(
            "--executor",
            format!("'{other}' is not local or slurm")
        )),
    }
    if a.dry_run {
        for (i, t) in sw.trials.iter().enumerate() {
            say!(
                "{i}\t{:?}\t{}\t{} {}",
                sw.status(i),
                t.dir.display(),
                t.config.display(),
                t.sets
                    .iter()
                    .map(|s| format!("--set {s}"))
                    .collect::<Vec<_>>()
                    .join(" ")
            );
        }
        return Ok(());
    }
    if !a.report {
        let exe = own_binary()?;
        let cores = lagvae::data::generate::default_workers();
        let threads = (cores / a.jobs.max(1)).max(1);
        let total = sw.trials.len();
        let todo = (0..total).filter(|&i| sw.status(i).needs_running()).count();
        eprintln!(
            "sweep {}: {total} trials, {} finished, running {todo} ({} at a time, {threads} threads each)",
            a.file.display(),
            total - todo,
            a.jobs.max(1)
        );
        let _: RerunMode = a.rerun.parse()?;
        let failed = sweep::run_local(&sw, &exe, (a.jobs, threads), &a.rerun, &mut |i, ok| {
            let t = &sw.trials[i];
            if ok {
                eprintln!("done    {}", t.name);
            } else {
                eprintln!(
                    "FAILED  {} (see {})",
                    t.name,
                    t.dir.join("log.txt").display()
                );
            }
        })?;
        report_and_figures(&sw, &a)?;
        if !failed.is_empty() {
            anyhow::bail!(
                "{} of {total} trials failed: {}",
                failed.len(),
                failed
                    .iter()
                    .map(|&i| sw.trials[i].name.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
        return Ok(());
    }
    report_and_figures(&sw, &a)
}

/// A trial's remaining training time for `--status`, in words.
fn about_left(seconds: f64) -> String {
    if seconds >= 3600.0 {
        format!("about {:.1} h left", seconds / 3600.0)
    } else {
        format!("about {:.0} min left", (seconds / 60.0).ceil())
    }
}

/// The sweep's report table, then its figures when `--figures` asks.
fn report_and_figures(sw: &lagvae::sweep::Sweep, a: &SweepArgs) -> Result<()> {
    let (md, csv) = lagvae::sweep::write_report(sw)?;
    eprintln!("wrote {} and {}", md.display(), csv.display());
    if !a.figures {
        return Ok(());
    }
    let trajectories = a.figure_trajectories;
    if trajectories == 0 {
        anyhow::bail!(lagvae::Error::invalid(
            "--figure-trajectories",
            "must be at least 1"
        ));
    }
    let device = lagvae::run::eval_device();
    let p = lagvae::sweep::figures::write_figures(sw, (60, trajectories), &device)?;
    eprintln!("wrote {}", p.display());
    Ok(())
}

fn predict(a: PredictArgs) -> Result<()> {
    let run = lagvae::run::RunDir::new(&a.run);
    let mode: RerunMode = a.rerun.parse()?;
    let p = lagvae::predict::predict(&run, a.steps, a.trajectory, a.control_index, a.every)?;
    let log = RunLog::open(&mode, &p.strip.with_extension("rrd"))?;
    if let Some(n) = &log.note {
        eprintln!("{n}");
    }
    let system = run.load_config()?.system_kind()?;
    lagvae::viewer::log_prediction(&log, system.spec(), &p)?;
    log.finish()?;
    say!("{}", serde_json::to_string(&p)?);
    Ok(())
}

fn reproduce(a: ReproduceArgs) -> Result<()> {
    let systems = if a.systems.is_empty() {
        SystemKind::ALL.to_vec()
    } else {
        a.systems
            .iter()
            .map(|s| system(s))
            .collect::<Result<Vec<_>>>()?
    };
    let opts = lagvae::reproduce::ReproduceOptions {
        systems,
        quick: a.quick,
        out: a.out,
        exe: own_binary()?,
        jobs: a.jobs,
        configs: PathBuf::from("configs"),
        work: PathBuf::from("."),
        pretrained: PathBuf::from("pretrained"),
    };
    let index = lagvae::reproduce::reproduce(&opts)?;
    say!("{}", index.display());
    Ok(())
}

fn control(a: ControlArgs) -> Result<()> {
    let run = lagvae::run::RunDir::new(&a.run);
    let mode: RerunMode = a.rerun.parse()?;
    let vector = |what: &str, v: &Option<String>| -> Result<Option<Vec<f64>>> {
        Ok(match v {
            Some(t) => Some(parse_vector(what, t)?),
            None => None,
        })
    };
    let req = lagvae::control::ControlRequest {
        start: vector("--start", &a.start)?,
        goal: vector("--goal", &a.goal)?,
        steps: a.steps,
        starts: a.starts,
        seed: a.seed,
        dir: None,
        kp: vector("--kp", &a.kp)?,
        kd: vector("--kd", &a.kd)?,
        tuned: a.gains == GainSet::Tuned,
        filter: match vector("--filter", &a.filter)? {
            Some(v) if v.len() == 2 => Some(lagvae::control::VelocityFilter {
                alpha: v[0],
                beta: v[1],
                predict: match a.filter_predict {
                    FilterPredict::Constant => lagvae::run::config::FilterPrediction::Constant,
                    FilterPredict::Learned => lagvae::run::config::FilterPrediction::Learned,
                },
            }),
            Some(v) => anyhow::bail!("--filter: expects ALPHA,BETA, got {} values", v.len()),
            None => None,
        },
    };
    let (summary, episodes) = lagvae::control::control_run(&run, &req)?;
    let log = RunLog::open(&mode, &run.root.join("control").join("run.rrd"))?;
    if let Some(n) = &log.note {
        eprintln!("{n}");
    }
    let spec = run.load_config()?.system_kind()?.spec();
    if let Some(ep) = episodes.first() {
        lagvae::viewer::log_control(&log, spec, ep)?;
    }
    log.finish()?;
    for (i, r) in summary.results.iter().enumerate().take(10) {
        eprintln!(
            "start {i}: final error {:?}, clipped {} of {} steps, {}",
            r.final_error
                .iter()
                .map(|e| format!("{e:.3}"))
                .collect::<Vec<_>>(),
            r.clipped_steps,
            summary.steps,
            match (r.success, r.diverged_at) {
                (true, _) => "success".to_string(),
                (false, Some(k)) => format!("failure (non-finite control at step {k}: ended)"),
                (false, None) => "failure".to_string(),
            }
        );
    }
    if let Some(w) = lagvae::eval::orientation_warning(&run.root, &summary.goal) {
        eprintln!("warning: {w}");
    }
    eprintln!(
        "{}: success rate {:.1} % of {} start(s) ({})",
        summary.system,
        100.0 * summary.success_rate,
        summary.starts,
        summary.criterion
    );
    say!("{}", serde_json::to_string(&summary)?);
    Ok(())
}

/// A benchmark's thread count (all cores by default), given to burn's
/// thread pool, which reads it when it first starts.
fn bench_threads(threads: Option<usize>) -> usize {
    let threads = threads.unwrap_or_else(lagvae::data::generate::default_workers);
    std::env::set_var("RAYON_NUM_THREADS", threads.to_string());
    threads
}

fn bench(a: BenchArgs) -> Result<()> {
    match a.what {
        BenchWhat::TrainStep {
            system: s,
            variant,
            batch,
            steps,
            warmup,
            threads,
            sets,
            json,
        } => {
            let kind = system(&s)?;
            let threads = bench_threads(threads);
            let t =
                lagvae::bench::train_step(kind, &variant, &sets, batch, steps, warmup, threads)?;
            if json {
                say!("{}", serde_json::to_string(&t)?);
            } else {
                say!(
                    "{} {} train step, batch {}, {} threads: median {:.1} ms (min {:.1}, max {:.1}) over {} steps",
                    t.system, t.variant, t.batch, t.threads, t.median_ms, t.min_ms, t.max_ms, t.steps
                );
                say!(
                    "{:.2} GFLOP a step (products, forward + backward): {:.1} GFLOP/s, {:.1} % of the {:.1} GFLOP/s f32 matmul peak of these threads",
                    t.flops as f64 / 1e9,
                    t.gflops,
                    100.0 * t.fraction_of_peak,
                    t.peak_gflops
                );
            }
            Ok(())
        }
        BenchWhat::Conv {
            system: s,
            batch,
            reps,
            threads,
            json,
        } => {
            let kind = system(&s)?;
            let threads = bench_threads(threads);
            let (rows, peak) = lagvae::bench::with_peak(|| lagvae::bench::conv(kind, batch, reps))?;
            if json {
                say!(
                    "{}",
                    serde_json::json!({
                        "system": kind.name(), "batch": batch, "threads": threads,
                        "reps": reps, "peak_gflops": peak, "layers": rows,
                    })
                );
            } else {
                say!("layer\t[n, c_in, c_out, h, w, k]\tGFLOP/s ours (fwd, dx, dW)\tburn's (fwd, dx, dW)");
                for r in &rows {
                    let g = |v: [f64; 3]| format!("{:.1}, {:.1}, {:.1}", v[0], v[1], v[2]);
                    say!(
                        "{}\t{:?}\t{}\t{}",
                        r.layer,
                        r.shape,
                        g(r.ours_gflops),
                        g(r.burn_gflops)
                    );
                }
                say!("f32 matmul peak of these threads: {peak:.1} GFLOP/s");
            }
            Ok(())
        }
    }
}
