//! `lagvae control`.
use anyhow::Result;
use clap::Args;
use lagvae::control::GainChoice;
use lagvae::system::parse_vector;
use lagvae::viewer::{RerunMode, RunLog};
use std::path::PathBuf;

/// The one-step predictions of `--filter`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum FilterPredict {
    /// At constant velocity.
    Constant,
    /// By the learned dynamics under the applied control.
    Learned,
}

impl FilterPredict {
    /// The library's name for it.
    pub(crate) fn prediction(self) -> lagvae::run::config::FilterPrediction {
        match self {
            Self::Constant => lagvae::run::config::FilterPrediction::Constant,
            Self::Learned => lagvae::run::config::FilterPrediction::Learned,
        }
    }
}

/// Where `--gains auto` takes the learned mass matrix.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum MassAtArg {
    /// M(q*) at the encoded goal.
    Goal,
    /// M(q) at every step's encoded state.
    State,
}

impl MassAtArg {
    /// The library's name for it.
    pub(crate) fn at(self) -> lagvae::control::MassAt {
        match self {
            Self::Goal => lagvae::control::MassAt::Goal,
            Self::State => lagvae::control::MassAt::State,
        }
    }
}

/// The gain sets a run's config offers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum GainSet {
    /// The paper's (control.kp, control.kd).
    Paper,
    /// Tuned for this model (control.tuned).
    Tuned,
    /// Derived from the learned mass matrix at the encoded goal:
    /// Kp = M(q*) omega^2, Kd = M(q*) 2 zeta omega (no tuning; scale-free).
    Auto,
}

#[derive(Debug, Args)]
pub struct ControlArgs {
    /// A run folder (or a pretrained model folder).
    run: PathBuf,
    /// Which checkpoint of RUN/checkpoints: best, latest or epoch-N (kept
    /// with train.keep_every); default best, else latest. The episodes go
    /// to RUN/control-NAME.
    #[arg(long, value_name = "NAME")]
    checkpoint: Option<String>,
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
    /// Which gains --kp / --kd default to: the paper's (control.kp, control.kd),
    /// those tuned for this model (control.tuned), or derived from the learned
    /// model at the goal (auto).
    #[arg(long, value_enum, default_value = "paper")]
    gains: GainSet,
    /// Closed-loop natural frequency of --gains auto, rad/s (default: the
    /// config's control.auto.omega, else 5).
    #[arg(long)]
    omega: Option<f64>,
    /// Closed-loop damping ratio of --gains auto (default: the config's
    /// control.auto.zeta, else 0.7).
    #[arg(long)]
    zeta: Option<f64>,
    /// Where --gains auto takes the learned mass matrix that multiplies its
    /// rates: at the encoded goal, or at every step's encoded state
    /// (default: the config's control.auto.mass_at, else goal).
    #[arg(long, value_enum, value_name = "AT")]
    mass_at: Option<MassAtArg>,
    /// Velocities from an alpha-beta filter of the encodings (the paper's:
    /// their plain difference; default: control.tuned.filter with --gains
    /// tuned, control.auto.filter with --gains auto).
    #[arg(long, value_name = "ALPHA,BETA")]
    filter: Option<String>,
    /// How --filter predicts the track one step: at constant velocity, or by
    /// the learned dynamics under the applied control.
    #[arg(long, value_enum, default_value = "constant", requires = "filter")]
    filter_predict: FilterPredict,
    /// rerun logging of the first episode (frames, coordinates, controls):
    /// off, save (RUN/control/run.rrd), spawn or connect[=HOST:PORT].
    #[arg(long, default_value = "save", value_name = "MODE")]
    rerun: RerunMode,
    /// Where the model computes (encoding the frames, the learned M, V, g):
    /// cpu or gpu.
    #[arg(long, default_value = "cpu", value_name = "DEVICE")]
    device: lagvae::run::DeviceChoice,
}

pub fn control(a: ControlArgs) -> Result<()> {
    let run = lagvae::run::RunDir::new(&a.run);
    let mode = a.rerun.clone();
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
        checkpoint: a.checkpoint.clone(),
        kp: vector("--kp", &a.kp)?,
        kd: vector("--kd", &a.kd)?,
        gains: match a.gains {
            GainSet::Paper => GainChoice::Paper,
            GainSet::Tuned => GainChoice::Tuned,
            GainSet::Auto => GainChoice::Auto {
                omega: a.omega,
                zeta: a.zeta,
            },
        },
        filter: match vector("--filter", &a.filter)? {
            Some(v) if v.len() == 2 => Some(lagvae::control::VelocityFilter(
                lagvae::run::config::FilterConfig {
                    alpha: v[0],
                    beta: v[1],
                    predict: a.filter_predict.prediction(),
                },
            )),
            Some(v) => anyhow::bail!("--filter: expects ALPHA,BETA, got {} values", v.len()),
            None => None,
        },
        mass_at: a.mass_at.map(MassAtArg::at),
        device: a.device,
    };
    let (summary, episodes) = lagvae::control::control_run(&run, &req)?;
    let dir = lagvae::control::default_dir(&run, a.checkpoint.as_deref());
    let log = RunLog::open(&mode, &dir.join("run.rrd"))?;
    if let Some(n) = &log.note {
        eprintln!("{n}");
    }
    let spec = run.load_config()?.system.spec();
    if let Some(ep) = episodes.first() {
        lagvae::viewer::log_control(&log, spec, ep)?;
    }
    log.finish()?;
    // A few episodes, then the rate; every episode is in summary.json.
    for (i, r) in summary.results.iter().enumerate().take(5) {
        say!(
            "start {i}: final error {}, clipped {} of {} steps, {}",
            r.final_error
                .iter()
                .map(|e| format!("{e:.3}"))
                .collect::<Vec<_>>()
                .join(" "),
            r.clipped_steps,
            summary.steps,
            match (r.success, r.diverged_at) {
                (true, _) => "success".to_string(),
                (false, Some(k)) => format!("failure (non-finite control at step {k}: ended)"),
                (false, None) => "failure".to_string(),
            }
        );
    }
    if summary.results.len() > 5 {
        say!("... {} more", summary.results.len() - 5);
    }
    // RUN/eval.json speaks of the run's default checkpoint only.
    if a.checkpoint.is_none() {
        if let Some(w) = lagvae::eval::orientation_warning(&run.root, &summary.goal) {
            eprintln!("warning: {w}");
        }
    }
    let fmt = |v: &[f64]| {
        v.iter()
            .map(|x| format!("{x:.3}"))
            .collect::<Vec<_>>()
            .join(",")
    };
    say!(
        "{}: success rate {:.1} % of {} start(s), {} steps, {} gains (kp {}, kd {}{}); {}",
        summary.system,
        100.0 * summary.success_rate,
        summary.starts,
        summary.steps,
        summary.gain_set,
        fmt(&summary.gains.kp),
        fmt(&summary.gains.kd),
        match (&summary.gains.mass, summary.gains.mass_at) {
            (None, _) => "",
            (Some(_), lagvae::control::MassAt::Goal) => ", times the learned M(q*)",
            (Some(_), lagvae::control::MassAt::State) => ", times the learned M(q) of each step",
        },
        summary.criterion
    );
    say!("every episode: {}", dir.join("summary.json").display());
    Ok(())
}
