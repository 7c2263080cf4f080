//! Energy-based control from images (docs/paper.md): the learned
//! potential is cancelled and replaced by a quadratic-like one around the
//! goal, with damping,
//!
//!   u = g^T (g g^T)^-1 ( dV/dq - Kp e - Kd qdot ),
//!
//! e = sin(q - q*) for angles and q - q* for positions. The goal q* is the
//! encoding of one rendered goal image; at every step the MuJoCo scene is
//! rendered and encoded and qdot comes from successive encodings, so the
//! controller never sees a true state. The same law also runs on true states
//! with the true model read off MuJoCo, which is what the tests check the
//! loop with.
pub mod episode;
pub mod filter;
pub mod law;
pub mod observer;
pub mod tune;

pub use episode::{
    goal_error, run_episode, Episode, GOAL_TOLERANCE, SETTLE_STEPS, VELOCITY_TOLERANCE,
};
pub use filter::VelocityFilter;
pub use law::{
    control_law, coordinates, embed, ControlModel, Gains, LearnedControl, MassAt, Observation,
    AUTO_OMEGA, AUTO_ZETA,
};
pub use observer::{ImageObserver, Observer, TrueStates};

use crate::error::{Error, Result};
use crate::run::config::ControlConfig;
use crate::sim::Simulator;
use crate::system::SystemSpec;

/// Which gains an episode runs with.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum GainChoice {
    /// The config's control.kp and control.kd (the paper's).
    #[default]
    Paper,
    /// The config's control.tuned gains and filter, tuned for one model.
    Tuned,
    /// Derived from the learned M at the encoded goal ([`Gains::auto`]):
    /// closed-loop natural frequency omega (rad/s) and damping ratio zeta;
    /// None: the config's `control.auto`, else [`AUTO_OMEGA`], [`AUTO_ZETA`].
    Auto {
        /// Natural frequency, rad/s.
        omega: Option<f64>,
        /// Damping ratio.
        zeta: Option<f64>,
    },
}

impl GainChoice {
    /// `paper`, `tuned` or `auto`, as the CLI and the report name them.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Paper => "paper",
            Self::Tuned => "tuned",
            Self::Auto { .. } => "auto",
        }
    }

    /// Auto gains as the run's config chooses them, else the defaults.
    pub fn auto() -> Self {
        Self::Auto {
            omega: None,
            zeta: None,
        }
    }
}

/// What `lagvae control` was asked for (None: the config's value).
#[derive(Debug, Clone, Default)]
pub struct ControlRequest {
    /// Start state [q, qdot] (or q alone, at rest).
    pub start: Option<Vec<f64>>,
    /// Goal configuration q (or a full state, whose velocities are ignored).
    pub goal: Option<Vec<f64>>,
    /// Control steps.
    pub steps: Option<usize>,
    /// Random starts from the data distribution instead of one start.
    pub starts: Option<usize>,
    /// Seed of the random starts.
    pub seed: u64,
    /// Output folder (default: RUN/control, or RUN/control-NAME with a
    /// `checkpoint`).
    pub dir: Option<std::path::PathBuf>,
    /// Which checkpoint of RUN/checkpoints (best, latest or epoch-N; default
    /// best, else latest).
    pub checkpoint: Option<String>,
    /// Proportional gains (default: those of `gains`).
    pub kp: Option<Vec<f64>>,
    /// Derivative gains (default: those of `gains`).
    pub kd: Option<Vec<f64>>,
    /// The gains `kp` / `kd` default to (`kp` / `kd` / `filter` still
    /// override them).
    pub gains: GainChoice,
    /// Velocities from an alpha-beta filter of the encodings instead of
    /// their plain difference.
    pub filter: Option<VelocityFilter>,
    /// Where auto gains take the learned M (None: the config's
    /// control.auto.mass_at, else at the goal).
    pub mass_at: Option<MassAt>,
    /// Where the model computes (encodings and the learned M, V, g).
    pub device: crate::run::DeviceChoice,
}

/// One episode's result, as `summary.json` lists it.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct StartResult {
    /// Start state.
    pub start: Vec<f64>,
    /// |q - goal| per coordinate at the end.
    pub final_error: Vec<f64>,
    /// Largest goal error over the last [`SETTLE_STEPS`] states.
    pub settle_error: f64,
    /// Largest |velocity| over the last [`SETTLE_STEPS`] states.
    pub settle_velocity: f64,
    /// Steps whose control was clipped to the actuator range.
    pub clipped_steps: usize,
    /// The success criterion.
    pub success: bool,
    /// The step at which the control became non-finite (the episode ended).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub diverged_at: Option<usize>,
}

/// What `lagvae control` writes to RUN/control/summary.json (and prints).
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct ControlSummary {
    /// System.
    pub system: String,
    /// The checkpoint controlled (its folder).
    #[serde(default)]
    pub checkpoint: String,
    /// Goal configuration q*.
    pub goal: Vec<f64>,
    /// Which gains: `paper`, `tuned` or `auto`.
    #[serde(default = "paper_name")]
    pub gain_set: String,
    /// Gains used.
    pub gains: Gains,
    /// The velocity filter used (None: the plain difference of encodings).
    #[serde(default)]
    pub velocity_filter: Option<VelocityFilter>,
    /// Control steps per episode (of 0.05 s).
    pub steps: usize,
    /// Episodes run.
    pub starts: usize,
    /// Seed of the random starts (None: one given start).
    pub seed: Option<u64>,
    /// Share of episodes meeting the success criterion.
    pub success_rate: f64,
    /// The actuator range |u_i| <= this that controls were clipped to.
    pub control_limit: f64,
    /// The success criterion, in words.
    pub criterion: String,
    /// One entry per episode.
    pub results: Vec<StartResult>,
    /// Files written (strips, GIFs, JSON of the episodes kept in full).
    pub files: Vec<std::path::PathBuf>,
}

impl StartResult {
    /// The result of episode `ep` from `start`.
    pub fn of(start: &[f64], ep: &Episode) -> Self {
        Self {
            start: start.to_vec(),
            final_error: ep.final_error.clone(),
            settle_error: ep.settle_error,
            settle_velocity: ep.settle_velocity,
            clipped_steps: ep.clipped_steps,
            success: ep.success,
            diverged_at: ep.diverged_at,
        }
    }
}

fn paper_name() -> String {
    "paper".into()
}

/// Random starting states from the data set's initial distribution (the
/// system's uniform ranges and rejection bounds), reproducible from `seed`.
pub fn random_starts(spec: &SystemSpec, k: usize, seed: u64) -> Vec<Vec<f64>> {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut out = Vec::with_capacity(k);
    while out.len() < k {
        let s: Vec<f64> = spec
            .initial_ranges
            .iter()
            .map(|&(lo, hi)| rng.random_range(lo..hi))
            .collect();
        if spec.accepts_state(&s) {
            out.push(s);
        }
    }
    out
}

/// Refuses a system with fewer controls than coordinates: the law cancels
/// dV/dq and imposes a PD force on every coordinate through g(q)^+, which
/// an underactuated g cannot deliver (a swing-up there needs another
/// controller, e.g. energy pumping on the unactuated coordinate).
pub fn check_fully_actuated(spec: &SystemSpec) -> Result<()> {
    let (n, m) = (spec.nq(), spec.control_dim());
    if m < n {
        return Err(Error::invalid(
            "system",
            format!(
                "{}: {m} control(s) for {n} coordinates; the energy-based controller needs one control per coordinate (a fully actuated system)",
                spec.name
            ),
        ));
    }
    Ok(())
}

/// Episodes kept in full (strip, GIF, JSON) when many starts are run.
const KEPT_EPISODES: usize = 3;

/// Where `lagvae control` writes when not told: RUN/control, or
/// RUN/control-NAME for checkpoint NAME.
pub fn default_dir(run: &crate::run::RunDir, checkpoint: Option<&str>) -> std::path::PathBuf {
    run.output("control", checkpoint)
}

/// The run's checkpoint `name` (None: best, else latest), its folder, its
/// control settings and its system, refused unless the system is fully
/// actuated.
pub(crate) fn load_for_control(
    run: &crate::run::RunDir,
    name: Option<&str>,
    device: &burn::tensor::Device,
) -> Result<(
    crate::model::CaVae,
    String,
    ControlConfig,
    &'static SystemSpec,
)> {
    let (cfg, model, checkpoint) = crate::run::load_model_at(run, name, device)?;
    let spec = cfg.system.spec();
    check_fully_actuated(spec)?;
    Ok((model, checkpoint, cfg.control_settings()?, spec))
}

/// Runs `lagvae control` on a trained run: the goal image encoded, then
/// one episode from the start (or `starts` random ones), writing
/// RUN/control/ files. Returns the summary and the episodes.
pub fn control_run(
    run: &crate::run::RunDir,
    req: &ControlRequest,
) -> Result<(ControlSummary, Vec<Episode>)> {
    let device = req.device.plain()?;
    let (model, checkpoint, settings, spec) =
        load_for_control(run, req.checkpoint.as_deref(), &device)?;
    let n = spec.nq();
    let start = match &req.start {
        Some(s) if s.len() == n => {
            let mut s = s.clone();
            s.extend(vec![0.0; n]);
            s
        }
        Some(s) => s.clone(),
        None => settings.start.clone(),
    };
    spec.check_state("--start", &start)?;
    let goal = match &req.goal {
        Some(g) if g.len() == 2 * n => g[..n].to_vec(),
        Some(g) => g.clone(),
        None => settings.goal.clone(),
    };
    let steps = req.steps.unwrap_or(settings.steps);
    if steps == 0 {
        return Err(Error::invalid("--steps", "must be at least 1"));
    }
    if req.starts == Some(0) {
        return Err(Error::invalid("--starts", "must be at least 1"));
    }
    let learned = LearnedControl::new(&model, &device)?;
    let mut sim = Simulator::new(spec)?;
    let mut observer = ImageObserver::new(&model, &sim, &device, None)?;
    let mut auto_used = None;
    let (mut gains, filter) = match req.gains {
        GainChoice::Paper => (Gains::diagonal(settings.kp, settings.kd), None),
        GainChoice::Tuned => {
            let t = settings.tuned.clone().ok_or_else(|| {
                Error::invalid(
                    "--gains",
                    format!(
                        "tuned: {} has no control.tuned section (kp, kd, note)",
                        run.config().display()
                    ),
                )
            })?;
            (Gains::diagonal(t.kp, t.kd), t.filter)
        }
        GainChoice::Auto { omega, zeta } => {
            let chosen = settings.auto.as_ref();
            let omega = omega.or(chosen.map(|a| a.omega)).unwrap_or(AUTO_OMEGA);
            let zeta = zeta.or(chosen.map(|a| a.zeta)).unwrap_or(AUTO_ZETA);
            crate::run::config::check_auto_gains("--omega", omega, zeta)?;
            auto_used = Some((omega, zeta));
            // M at the goal as the controller sees it: the encoded goal image.
            let q_goal = observer.goal(&mut sim, &goal)?;
            let at = req
                .mass_at
                .or(chosen.map(|a| a.mass_at))
                .unwrap_or_default();
            (
                Gains::auto(&learned, &q_goal, omega, zeta).with_mass_at(at),
                chosen.and_then(|a| a.filter),
            )
        }
    };
    if let Some(kp) = &req.kp {
        gains.kp = kp.clone();
    }
    if let Some(kd) = &req.kd {
        gains.kd = kd.clone();
    }
    // Checked here too, so the error names the flag rather than the config.
    spec.check_per_coordinate("--kp", &gains.kp, "gains")?;
    spec.check_per_coordinate("--kd", &gains.kd, "gains")?;
    let filter = req.filter.or(filter.map(VelocityFilter::from));
    if let Some(f) = &req.filter {
        f.check("--filter")?;
    }
    observer.set_filter(filter);
    let starts = match req.starts {
        Some(k) => random_starts(spec, k, req.seed),
        None => vec![start],
    };
    let dir = req
        .dir
        .clone()
        .unwrap_or_else(|| default_dir(run, req.checkpoint.as_deref()));
    std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
    let (mut episodes, mut results, mut files) = (Vec::new(), Vec::new(), Vec::new());
    for (i, s) in starts.iter().enumerate() {
        observer.reset();
        let ep = run_episode(&mut sim, &mut observer, &learned, s, &goal, &gains, steps)?;
        results.push(StartResult::of(s, &ep));
        if i < KEPT_EPISODES {
            let name = match req.starts {
                Some(_) => format!("start{i:02}"),
                None => "episode".to_string(),
            };
            files.extend(write_episode(&dir, &name, spec, &ep)?);
        }
        episodes.push(ep);
    }
    let successes = results.iter().filter(|r| r.success).count();
    let summary = ControlSummary {
        system: spec.name.to_string(),
        checkpoint,
        goal,
        gain_set: match auto_used {
            Some((omega, zeta)) => format!("auto (omega {omega}, zeta {zeta})"),
            None => req.gains.name().to_string(),
        },
        gains,
        velocity_filter: filter,
        steps,
        starts: results.len(),
        seed: req.starts.map(|_| req.seed),
        success_rate: successes as f64 / results.len() as f64,
        control_limit: spec.control_limit,
        criterion: format!(
            "every coordinate within {GOAL_TOLERANCE} (rad or m) of the goal and every |velocity| < {VELOCITY_TOLERANCE} over the last {SETTLE_STEPS} states"
        ),
        results,
        files,
    };
    let path = dir.join("summary.json");
    let text = serde_json::to_string_pretty(&summary).expect("a summary serialises");
    crate::files::write_atomically(&path, |f| f.write_all(text.as_bytes()))?;
    Ok((summary, episodes))
}

/// RUN/control/<name>.{png,gif,json}: every 5th frame as a strip, the
/// whole rollout as a GIF, and the trajectory, controls and result.
fn write_episode(
    dir: &std::path::Path,
    name: &str,
    spec: &SystemSpec,
    ep: &Episode,
) -> Result<Vec<std::path::PathBuf>> {
    let strip = dir.join(format!("{name}.png"));
    let every: Vec<Vec<u8>> = ep.frames.iter().step_by(5).cloned().collect();
    crate::viz::frames::save_grid_png(&strip, &[every], spec.image, 2)?;
    let gif = dir.join(format!("{name}.gif"));
    crate::viz::frames::save_gif(&gif, std::slice::from_ref(&ep.frames), spec.image, 4, 50)?;
    let json = dir.join(format!("{name}.json"));
    let text = serde_json::to_string(ep).expect("an episode serialises");
    crate::files::write_atomically(&json, |f| f.write_all(text.as_bytes()))?;
    Ok(vec![strip, gif, json])
}
