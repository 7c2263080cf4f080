//! Experiment configs: YAML files with every hyper-parameter, `--set key=value`
//! overrides, strict validation (unknown keys and wrong types are errors that
//! name the file, line and key).
use crate::error::{Error, Result};
use crate::model::integrate::Integrator;
use crate::model::ModelConfig;
use crate::system::SystemKind;
use std::path::{Path, PathBuf};

/// One experiment: system, data, model, training and evaluation settings.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// `pendulum`, `cartpole` or `acrobot`.
    pub system: SystemKind,
    /// Folder with train.safetensors and test.safetensors (relative paths
    /// are taken from the current directory).
    pub data: PathBuf,
    /// The model.
    pub model: ModelConfig,
    /// The optimisation.
    pub train: TrainConfig,
    /// The evaluation.
    pub eval: EvalConfig,
    /// The energy-based controller (absent: the system's paper defaults).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub control: Option<ControlConfig>,
}

/// The swing-up task and gains of `lagvae control` (docs/paper.md).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControlConfig {
    /// Start state [q, qdot].
    pub start: Vec<f64>,
    /// Goal configuration q.
    pub goal: Vec<f64>,
    /// Proportional gains, one per coordinate.
    pub kp: Vec<f64>,
    /// Derivative gains, one per coordinate.
    pub kd: Vec<f64>,
    /// Control steps of 0.05 s.
    pub steps: usize,
    /// Gains tuned for one trained model (`lagvae control --gains tuned`):
    /// a learned M, V, g carry a free common scale, which divides the
    /// paper's gains, so a model may need its own.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tuned: Option<TunedGains>,
    /// The closed-loop frequency, damping and filter of `--gains auto`
    /// chosen for one trained model (absent: the defaults, for every
    /// system the same, and no filter).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub auto: Option<AutoSettings>,
}

/// The settings of `--gains auto` chosen for one trained model, and how.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AutoSettings {
    /// Closed-loop natural frequency, rad/s.
    pub omega: f64,
    /// Closed-loop damping ratio.
    pub zeta: f64,
    /// Velocities from an alpha-beta filter of the encodings (absent: their
    /// plain difference).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub filter: Option<FilterConfig>,
    /// Where the learned M that shapes the gains is taken: `goal` (absent)
    /// or `state`.
    #[serde(default, skip_serializing_if = "MassAt::is_goal")]
    pub mass_at: MassAt,
    /// How they were chosen (the command, the starts they were chosen on).
    pub note: String,
}

/// Where `--gains auto` takes the mass matrix that multiplies its rates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MassAt {
    /// M(q*) at the encoded goal, once per episode: the loop is the damped
    /// oscillator near the goal only.
    #[default]
    Goal,
    /// M(q) at every step's encoded state: the PD forces are M(q) times the
    /// rates, so q'' = -w^2 e - 2 z w q' holds along the whole path up to
    /// the Coriolis terms (a computed-torque law on the learned model).
    State,
}

impl MassAt {
    /// `goal` or `state`, as the CLI and the config name them.
    pub fn name(self) -> &'static str {
        match self {
            Self::Goal => "goal",
            Self::State => "state",
        }
    }

    /// The default (`goal`), which configs and summaries leave out.
    pub fn is_goal(&self) -> bool {
        *self == Self::Goal
    }
}

/// Refuses a frequency and damping that auto gains cannot use (omega > 0
/// and zeta >= 0, both finite), naming `key`.
pub fn check_auto_gains(key: &str, omega: f64, zeta: f64) -> Result<()> {
    if omega.is_finite() && omega > 0.0 && zeta.is_finite() && zeta >= 0.0 {
        return Ok(());
    }
    Err(Error::invalid(
        key,
        format!("auto gains need omega > 0 and zeta >= 0, got {omega} and {zeta}"),
    ))
}

/// Gains chosen for one trained model, and how they were chosen.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TunedGains {
    /// Proportional gains, one per coordinate.
    pub kp: Vec<f64>,
    /// Derivative gains, one per coordinate.
    pub kd: Vec<f64>,
    /// Velocities from an alpha-beta filter of the encodings (absent: their
    /// plain difference).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub filter: Option<FilterConfig>,
    /// How they were chosen (the command, the starts they were chosen on).
    pub note: String,
}

/// The controller's alpha-beta velocity filter (`control.tuned.filter`):
/// each frame the track is predicted one step and corrected by the
/// encoding's residual r, q += alpha r and qdot += beta r / dt.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FilterConfig {
    /// Position correction, in (0, 1].
    pub alpha: f64,
    /// Velocity correction, in (0, 4 - 2 alpha) (the filter's stable range).
    pub beta: f64,
    /// How the track is predicted one step.
    #[serde(default)]
    pub predict: FilterPrediction,
}

impl FilterConfig {
    /// Refuses values outside the stable range, naming `key`.
    pub fn check(&self, key: &str) -> Result<()> {
        let (a, b) = (self.alpha, self.beta);
        if !(a > 0.0 && a <= 1.0 && b > 0.0 && b < 4.0 - 2.0 * a) {
            return Err(Error::invalid(
                key,
                format!("alpha {a}, beta {b}: need 0 < alpha <= 1 and 0 < beta < 4 - 2 alpha"),
            ));
        }
        Ok(())
    }
}

/// The filter's one-step prediction of the track.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FilterPrediction {
    /// At constant velocity.
    #[default]
    Constant,
    /// By the learned dynamics under the control just applied (RK4): no
    /// lag where the controls accelerate the system.
    Learned,
}

impl ControlConfig {
    /// The paper's task and gains for `system`, 100 steps.
    pub fn paper(system: SystemKind) -> Self {
        let d = system.spec().control;
        Self {
            start: d.start.to_vec(),
            goal: d.goal.to_vec(),
            kp: d.kp.to_vec(),
            kd: d.kd.to_vec(),
            steps: 100,
            tuned: None,
            auto: None,
        }
    }
}

/// Training hyper-parameters (docs/paper.md).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// Predicted frames per window (a window has t_pred + 1 frames).
    pub t_pred: usize,
    /// Integrator of the latent dynamics while training.
    pub integrator: Integrator,
    /// Adam learning rate.
    pub lr: f64,
    /// Learning-rate steps: `[[epoch, lr], ...]`, each lr in force from its
    /// epoch on (empty: the constant `lr`).
    #[serde(default)]
    pub lr_steps: Vec<(u64, f64)>,
    /// Adam epsilon (PyTorch's default 1e-8, not burn's 1e-5).
    pub adam_epsilon: f64,
    /// Windows per batch.
    pub batch: usize,
    /// Passes over the training windows.
    pub epochs: usize,
    /// Weight of the (mean ||(alpha, beta)|| - 1)^2 penalty.
    pub lambda: f64,
    /// Anneal lambda as min(epoch / 8000, 0.375) instead of the constant.
    pub lambda_anneal: bool,
    /// One control value per batch, zero-control batches alternating.
    pub homogeneous_controls: bool,
    /// Seed of the initial weights, the data order and the latent samples.
    pub seed: u64,
    /// Compute threads (0: all cores).
    pub threads: usize,
    /// A checkpoint folder whose model weights start this run (fine-tuning);
    /// the optimiser and the epoch count start fresh. Relative paths are
    /// taken from the working directory, like `data`.
    #[serde(default)]
    pub init_from: Option<PathBuf>,
    /// Also checkpoint inside an epoch once this many minutes have passed
    /// since the last checkpoint (0: after every batch; null: at epoch ends
    /// only), so a killed or preempted run loses at most this much. It does
    /// not change what is trained: a run resumed mid-epoch retraces an
    /// uninterrupted one.
    #[serde(default = "default_checkpoint_minutes")]
    pub checkpoint_minutes: Option<f64>,
    /// Also keep the weights of every k-th epoch's end in
    /// `checkpoints/epoch-N` (null: none), for choosing a checkpoint on
    /// something other than the training loss afterwards (`lagvae eval
    /// --checkpoint epoch-N`). Like `checkpoint_minutes`, it may change on
    /// resume.
    #[serde(default)]
    pub keep_every: Option<u64>,
    /// Weights of a window's later frames in the reconstruction error
    /// (null: every frame weighs 1, the paper's loss): long windows that
    /// train the dynamics far without outweighing the first frames.
    #[serde(default)]
    pub late_frames: Option<LateFrames>,
    /// Parts of the model this run does not train (empty: every part);
    /// with `init_from`, e.g. to refit the encoder and decoder to fixed
    /// dynamics.
    #[serde(default)]
    pub freeze: Vec<crate::model::Part>,
    /// Where the training computes: `cpu` (the default) or `gpu` (a binary
    /// built with `--features gpu`); `--device` overrides it, and a resumed
    /// run may change it (the checkpoint holds no device).
    #[serde(default)]
    pub device: crate::run::DeviceChoice,
}

/// Frames after step `after` of a window weigh `weight` in the
/// reconstruction error; frames 0 to `after` weigh 1.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LateFrames {
    /// The last step that weighs 1 (below `train.t_pred`).
    pub after: usize,
    /// The weight of every later frame, in [0, 1].
    pub weight: f64,
}

impl TrainConfig {
    /// The weight of each frame of a window (None: all 1).
    pub fn frame_weights(&self) -> Option<Vec<f32>> {
        self.late_frames.map(|l| {
            (0..=self.t_pred)
                .map(|t| if t <= l.after { 1.0 } else { l.weight as f32 })
                .collect()
        })
    }
}

fn default_checkpoint_minutes() -> Option<f64> {
    Some(10.0)
}

/// Evaluation settings.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EvalConfig {
    /// Integrator of the latent dynamics at evaluation.
    pub integrator: Integrator,
    /// The long rollouts of the valid prediction time.
    #[serde(default)]
    pub horizon: HorizonConfig,
}

/// How many steps, over how many test trajectories per control.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HorizonConfig {
    /// Steps of each rollout after the initial frame.
    #[serde(default = "default_horizon_steps")]
    pub steps: usize,
    /// The first this many test trajectories under every constant control
    /// (0: every one).
    #[serde(default = "default_horizon_trajectories")]
    pub trajectories: usize,
}

fn default_horizon_steps() -> usize {
    60
}

fn default_horizon_trajectories() -> usize {
    32
}

impl Default for HorizonConfig {
    fn default() -> Self {
        Self {
            steps: default_horizon_steps(),
            trajectories: default_horizon_trajectories(),
        }
    }
}

impl Config {
    /// Reads `path` and applies `key=value` overrides (dotted keys, YAML
    /// values). A file may start from others with `extends: base.yaml` or
    /// `extends: [base.yaml, ../variants/caae.yaml]` (relative to the file,
    /// merged in order; chains allowed): its keys override theirs, section
    /// by section.
    pub fn load(path: &Path, sets: &[String]) -> Result<Self> {
        Self::load_layers(&[path.to_path_buf()], sets)
    }

    /// Merges `layers` in order (each with its own `extends`), then applies
    /// `key=value` overrides: `[configs/cartpole/cavae.yaml,
    /// configs/variants/paig.yaml]` is PAIG on the cartpole.
    pub fn load_layers(layers: &[PathBuf], sets: &[String]) -> Result<Self> {
        let last = layers.last().expect("at least one config layer");
        let bad = |why: String| Error::Config {
            path: last.display().to_string(),
            why,
        };
        let single_plain = layers.len() == 1 && {
            let text = std::fs::read_to_string(last).map_err(|e| Error::io(last, e))?;
            let own: serde_yaml::Value =
                serde_yaml::from_str(&text).map_err(|e| bad(e.to_string()))?;
            own.get("extends").is_none() && !has_old_latent_key(&own)
        };
        let cfg: Config = if single_plain {
            // From the text itself, so errors carry line numbers.
            let text = std::fs::read_to_string(last).map_err(|e| Error::io(last, e))?;
            serde_yaml::from_str(&text).map_err(|e| bad(e.to_string()))?
        } else {
            let mut merged = serde_yaml::Value::Mapping(Default::default());
            for layer in layers {
                let text = std::fs::read_to_string(layer).map_err(|e| Error::io(layer, e))?;
                let layer_bad = |why: String| Error::Config {
                    path: layer.display().to_string(),
                    why,
                };
                let mut own: serde_yaml::Value =
                    serde_yaml::from_str(&text).map_err(|e| layer_bad(e.to_string()))?;
                upgrade_old_keys(&mut own).map_err(layer_bad)?;
                let resolved = resolve_extends(layer, own, &mut vec![layer.clone()])?;
                merge(&mut merged, resolved);
            }
            serde_yaml::from_value(merged).map_err(|e| bad(e.to_string()))?
        };
        if sets.is_empty() {
            cfg.validate().map_err(|e| bad(e.to_string()))?;
            return Ok(cfg);
        }
        // Every key, defaults included, so any of them can be set.
        let mut value = serde_yaml::to_value(&cfg).expect("a config serialises");
        for set in sets {
            apply_set(&mut value, set)?;
        }
        let cfg: Config = serde_yaml::from_value(value)
            .map_err(|e| Error::invalid("--set", format!("{} (after {})", e, sets.join(" "))))?;
        cfg.validate().map_err(|e| bad(e.to_string()))?;
        Ok(cfg)
    }

    /// The config files of `variant` on `system` under the `configs`
    /// folder: [`Config::variant_of`] the system's base,
    /// `<configs>/<system>/cavae.yaml`.
    pub fn variant_layers(configs: &Path, system: &str, variant: &str) -> Result<Vec<PathBuf>> {
        Self::variant_of(&configs.join(system).join("cavae.yaml"), variant)
    }

    /// The config files of `variant` composed onto the base config `base`
    /// (in `<configs>/<system>/`): `<system>/<variant>.yaml` where that file
    /// exists (the base itself, or an ablation with a system-specific
    /// exception), else `[base, <configs>/variants/<variant>.yaml]`.
    pub fn variant_of(base: &Path, variant: &str) -> Result<Vec<PathBuf>> {
        let dir = base.parent().unwrap_or(Path::new("."));
        let own = dir.join(format!("{variant}.yaml"));
        if own.is_file() {
            return Ok(vec![own]);
        }
        let shared = dir
            .parent()
            .unwrap_or(Path::new("."))
            .join("variants")
            .join(format!("{variant}.yaml"));
        if base.is_file() && shared.is_file() {
            return Ok(vec![base.to_path_buf(), shared]);
        }
        Err(Error::invalid(
            "variant",
            format!(
                "unknown variant '{variant}' for {}: neither {} nor {} exists",
                base.display(),
                own.display(),
                shared.display()
            ),
        ))
    }

    /// The controller settings: the `control` section, or the paper's.
    pub fn control_settings(&self) -> Result<ControlConfig> {
        match &self.control {
            Some(c) => Ok(c.clone()),
            None => Ok(ControlConfig::paper(self.system)),
        }
    }

    /// Checks values serde cannot: ranges, and gains and states per coordinate.
    pub fn validate(&self) -> Result<()> {
        let t = &self.train;
        let checks = [
            (t.t_pred >= 1, "train.t_pred", "must be at least 1"),
            (t.batch >= 1, "train.batch", "must be at least 1"),
            (
                t.lr > 0.0 && t.lr.is_finite(),
                "train.lr",
                "must be positive",
            ),
            (
                t.adam_epsilon > 0.0,
                "train.adam_epsilon",
                "must be positive",
            ),
            (
                t.lambda >= 0.0 && t.lambda.is_finite(),
                "train.lambda",
                "must be >= 0",
            ),
            (
                t.checkpoint_minutes
                    .is_none_or(|m| m >= 0.0 && m.is_finite()),
                "train.checkpoint_minutes",
                "must be >= 0 minutes, or null for epoch ends only",
            ),
            (
                t.keep_every.is_none_or(|k| k >= 1),
                "train.keep_every",
                "must be at least 1 epoch, or null to keep none",
            ),
            (
                t.late_frames.is_none_or(|l| l.after < t.t_pred),
                "train.late_frames.after",
                "must be below train.t_pred (a later frame must exist)",
            ),
            (
                t.late_frames
                    .is_none_or(|l| (0.0..=1.0).contains(&l.weight)),
                "train.late_frames.weight",
                "must be in [0, 1]",
            ),
            (
                t.freeze
                    .iter()
                    .filter(|&&p| p != crate::model::Part::InputMatrix)
                    .collect::<std::collections::HashSet<_>>()
                    .len()
                    < 3,
                "train.freeze",
                "freezes every part (encoder, decoder, dynamics): nothing would train",
            ),
            (
                !t.freeze.contains(&crate::model::Part::InputMatrix)
                    || self.model.dynamics == crate::model::DynamicsKind::Lagrangian,
                "train.freeze",
                "input_matrix is the Lagrangian's g: model.dynamics must be lagrangian",
            ),
            (
                self.model.encoder_hidden >= 1,
                "model.encoder_hidden",
                "must be at least 1",
            ),
            (
                self.model.content_hidden >= 1,
                "model.content_hidden",
                "must be at least 1",
            ),
        ];
        for (ok, key, why) in checks {
            if !ok {
                return Err(Error::invalid(key, why));
            }
        }
        let spec = self.system.spec();
        for name in &self.model.ignorable {
            if spec.coordinate_index(name).is_none() {
                let names: Vec<&str> = spec.coordinates.iter().map(|c| c.name).collect();
                return Err(Error::invalid(
                    "model.ignorable",
                    format!(
                        "{}: no coordinate {name} (it has {})",
                        spec.name,
                        names.join(", ")
                    ),
                ));
            }
        }
        if let Some(c) = &self.control {
            spec.check_state("control.start", &c.start)?;
            for (key, v) in [
                ("control.goal", &c.goal),
                ("control.kp", &c.kp),
                ("control.kd", &c.kd),
            ] {
                spec.check_per_coordinate(key, v, "values")?;
            }
            if c.steps == 0 {
                return Err(Error::invalid("control.steps", "must be at least 1"));
            }
            if let Some(t) = &c.tuned {
                spec.check_per_coordinate("control.tuned.kp", &t.kp, "values")?;
                spec.check_per_coordinate("control.tuned.kd", &t.kd, "values")?;
                if let Some(f) = &t.filter {
                    f.check("control.tuned.filter")?;
                }
            }
            if let Some(a) = &c.auto {
                check_auto_gains("control.auto", a.omega, a.zeta)?;
                if let Some(f) = &a.filter {
                    f.check("control.auto.filter")?;
                }
            }
        }
        if let Some((key, why)) = self.model.incompatibility() {
            return Err(Error::invalid(key, why));
        }
        let hamiltonian = self.model.dynamics == crate::model::DynamicsKind::Hamiltonian;
        for (key, method) in [
            ("train.integrator", self.train.integrator),
            ("eval.integrator", self.eval.integrator),
        ] {
            if method == Integrator::Leapfrog && !hamiltonian {
                return Err(Error::invalid(
                    key,
                    "leapfrog steps a Hamiltonian's (q, p) (model.dynamics: hamiltonian); use euler or rk4",
                ));
            }
        }
        if self.model.cartesian() && self.model.unet.contains(&0) {
            return Err(Error::invalid(
                "model.unet",
                "every level needs at least one channel",
            ));
        }
        Ok(())
    }

    /// The learning rate of `epoch`.
    pub fn lr_at(&self, epoch: u64) -> f64 {
        self.train
            .lr_steps
            .iter()
            .filter(|(e, _)| *e <= epoch)
            .max_by_key(|(e, _)| *e)
            .map_or(self.train.lr, |(_, lr)| *lr)
    }

    /// The lambda of `epoch` (constant, or the paper's annealing).
    pub fn lambda_at(&self, epoch: u64) -> f64 {
        if self.train.lambda_anneal {
            (epoch as f64 / 8000.0).min(0.375)
        } else {
            self.train.lambda
        }
    }

    /// The config as YAML (what a run folder keeps).
    pub fn to_yaml(&self) -> String {
        serde_yaml::to_string(self).expect("configs serialise")
    }
}

/// `value` with its `extends` files merged under it; `chain` holds the
/// files being resolved, so a cycle is named instead of followed.
fn resolve_extends(
    path: &Path,
    mut value: serde_yaml::Value,
    chain: &mut Vec<PathBuf>,
) -> Result<serde_yaml::Value> {
    let bad = |why: String| Error::Config {
        path: path.display().to_string(),
        why,
    };
    let Some(map) = value.as_mapping_mut() else {
        return Err(bad("a config is a mapping of sections".into()));
    };
    let Some(bases) = map.remove("extends") else {
        return Ok(value);
    };
    let names: Vec<String> = match &bases {
        serde_yaml::Value::String(s) => vec![s.clone()],
        serde_yaml::Value::Sequence(v) => v
            .iter()
            .map(|x| x.as_str().map(str::to_string))
            .collect::<Option<_>>()
            .ok_or_else(|| bad("'extends' must be a file name or a list of them".into()))?,
        _ => return Err(bad("'extends' must be a file name or a list of them".into())),
    };
    let mut merged = serde_yaml::Value::Mapping(Default::default());
    for name in names {
        let base_path = path.parent().unwrap_or(Path::new(".")).join(&name);
        let same = |p: &PathBuf| match (std::fs::canonicalize(p), std::fs::canonicalize(&base_path))
        {
            (Ok(a), Ok(b)) => a == b,
            _ => false,
        };
        if chain.iter().any(same) {
            let names: Vec<String> = chain
                .iter()
                .chain(std::iter::once(&base_path))
                .map(|p| p.display().to_string())
                .collect();
            return Err(bad(format!("'extends' cycle: {}", names.join(" -> "))));
        }
        let text = std::fs::read_to_string(&base_path).map_err(|e| Error::io(&base_path, e))?;
        let base_bad = |why: String| Error::Config {
            path: base_path.display().to_string(),
            why,
        };
        let mut base_value: serde_yaml::Value =
            serde_yaml::from_str(&text).map_err(|e| base_bad(e.to_string()))?;
        upgrade_old_keys(&mut base_value).map_err(base_bad)?;
        chain.push(base_path.clone());
        let resolved = resolve_extends(&base_path, base_value, chain)?;
        chain.pop();
        merge(&mut merged, resolved);
    }
    merge(&mut merged, value);
    Ok(merged)
}

/// Whether `value` still says `model.variant` (the key before
/// `model.latent`).
fn has_old_latent_key(value: &serde_yaml::Value) -> bool {
    value.get("model").and_then(|m| m.get("variant")).is_some()
}

/// Maps keys of an older config file (run folders keep theirs) to today's:
/// `model.variant: cavae|caae` is `model.latent: stochastic|deterministic`.
fn upgrade_old_keys(value: &mut serde_yaml::Value) -> std::result::Result<(), String> {
    let Some(model) = value.get_mut("model").and_then(|m| m.as_mapping_mut()) else {
        return Ok(());
    };
    let Some(old) = model.remove("variant") else {
        return Ok(());
    };
    let latent = match old.as_str() {
        Some("cavae") => "stochastic",
        Some("caae") => "deterministic",
        _ => return Err(format!("model.variant: {old:?} is not cavae or caae (the key is now model.latent: stochastic | deterministic)")),
    };
    if model.contains_key("latent") {
        return Err("model.variant and model.latent: say only model.latent".into());
    }
    model.insert("latent".into(), latent.into());
    Ok(())
}

/// Overrides `base` with `top`: mappings merge key by key, anything else is replaced.
fn merge(base: &mut serde_yaml::Value, top: serde_yaml::Value) {
    match (base, top) {
        (serde_yaml::Value::Mapping(b), serde_yaml::Value::Mapping(t)) => {
            for (k, v) in t {
                match b.get_mut(&k) {
                    Some(slot) => merge(slot, v),
                    None => {
                        b.insert(k, v);
                    }
                }
            }
        }
        (slot, top) => *slot = top,
    }
}

/// Applies one `a.b.c=value` override; the key must already exist, so a typo
/// is an error, not a silently ignored setting.
fn apply_set(root: &mut serde_yaml::Value, set: &str) -> Result<()> {
    let (key, raw) = set
        .split_once('=')
        .ok_or_else(|| Error::invalid("--set", format!("'{set}' is not key=value")))?;
    let value: serde_yaml::Value = serde_yaml::from_str(raw)
        .map_err(|e| Error::invalid("--set", format!("{key}: value '{raw}' is not YAML ({e})")))?;
    let mut node = root;
    let parts: Vec<&str> = key.split('.').collect();
    for (i, part) in parts.iter().enumerate() {
        let map = node.as_mapping_mut().ok_or_else(|| {
            Error::invalid(
                "--set",
                format!("{key}: '{}' is not a section", parts[..i].join(".")),
            )
        })?;
        let k = serde_yaml::Value::String(part.to_string());
        if !map.contains_key(&k) {
            return Err(Error::invalid("--set", format!("unknown key '{key}'")));
        }
        node = map.get_mut(&k).expect("key exists");
    }
    *node = value;
    Ok(())
}
