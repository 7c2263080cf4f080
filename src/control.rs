//! Energy-based control from images (paper-facts section 6): the learned
//! potential is cancelled and replaced by a quadratic-like one around the
//! goal, with damping,
//!
//!   u = g^T (g g^T)^-1 ( dV/dq - Kp e - Kd qdot ),
//!
//! e = sin(q - q*) for angles and q - q* for positions. The goal q* is the
//! encoding of one rendered goal image; at every step the MuJoCo scene is
//! rendered and encoded and qdot comes from successive encodings, so the
//! controller never sees a true state. The same law also runs on true states
//! with the closed-form model, which is what the tests check the loop with.
use crate::error::{Error, Result};
use crate::model::encoder::{velocity, Code};
use crate::model::lagrangian::LagrangianParts;
use crate::model::CaVae;
use crate::physics::TrueModel;
use crate::sim::{FrameRenderer, Simulator};
use crate::system::{CoordKind, SystemSpec, DT};
use burn::tensor::{Device, Tensor, TensorData};
use nalgebra::{DMatrix, DVector};

/// Frames at the end of an episode over which success is judged.
pub const SETTLE_STEPS: usize = 20;
/// Success: every coordinate within this of the goal (radians, or metres)...
pub const GOAL_TOLERANCE: f64 = 0.1;
/// ... and every velocity below this in magnitude, over [`SETTLE_STEPS`].
pub const VELOCITY_TOLERANCE: f64 = 0.5;

/// An alpha-beta filter of the encoded coordinates, for the velocities:
/// each frame the track is predicted one step (at constant velocity, or by
/// the learned dynamics), and the residual r of the encoding against the
/// prediction corrects it, q += alpha r and qdot += beta r / dt. The paper's plain difference of successive
/// encodings turns an encoder's one-pixel steps (a hard-edged 9-pixel cart
/// moves in steps of 0.075 m) into velocity spikes of 1.5 m/s that the
/// derivative gain amplifies; the filter trades them for a short lag.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VelocityFilter {
    /// Position correction, in (0, 1].
    pub alpha: f64,
    /// Velocity correction, in (0, 4 - 2 alpha) (the filter's stable range).
    pub beta: f64,
    /// How the track is predicted one step.
    #[serde(default)]
    pub predict: Prediction,
}

/// The filter's one-step prediction of the track.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Prediction {
    /// At constant velocity.
    #[default]
    Constant,
    /// By the learned dynamics under the control just applied (RK4): no
    /// lag where the controls accelerate the system.
    Learned,
}

impl VelocityFilter {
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

    /// One update of the track (q, qdot) by a measurement of q taken `dt`
    /// after it, predicting at constant velocity.
    pub fn step(
        &self,
        (q, v): (&[f64], &[f64]),
        measured: &[f64],
        angle: &[bool],
        dt: f64,
    ) -> (Vec<f64>, Vec<f64>) {
        let predicted: Vec<f64> = q.iter().zip(v).map(|(q, v)| q + v * dt).collect();
        self.correct((&predicted, v), measured, angle, dt)
    }

    /// The correction of a predicted track (q, qdot) by a measurement of q;
    /// residuals of angles (`angle[j]`) are wrapped to (-pi, pi].
    pub fn correct(
        &self,
        (q, v): (&[f64], &[f64]),
        measured: &[f64],
        angle: &[bool],
        dt: f64,
    ) -> (Vec<f64>, Vec<f64>) {
        let mut q1 = Vec::with_capacity(q.len());
        let mut v1 = Vec::with_capacity(q.len());
        for j in 0..q.len() {
            let d = measured[j] - q[j];
            let r = if angle[j] { d.sin().atan2(d.cos()) } else { d };
            q1.push(q[j] + self.alpha * r);
            v1.push(v[j] + self.beta * r / dt);
        }
        (q1, v1)
    }
}

/// The controller's diagonal gains.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Gains {
    /// Proportional gains, one per coordinate.
    pub kp: Vec<f64>,
    /// Derivative gains, one per coordinate.
    pub kd: Vec<f64>,
}

/// What the controller knows at one step, in the model's coordinates:
/// the embedding (cos, sin per angle, the value per position) and qdot.
#[derive(Debug, Clone, PartialEq)]
pub struct Observation {
    /// e(q).
    pub embedding: Vec<f64>,
    /// qdot.
    pub velocity: Vec<f64>,
}

/// The model the controller cancels the potential of: dV/dq and g(q) at an
/// embedded configuration.
pub trait ControlModel {
    /// Coordinate kinds, in order.
    fn kinds(&self) -> Vec<CoordKind>;
    /// dV/dq [n].
    fn potential_grad(&self, e: &[f64]) -> DVector<f64>;
    /// g(q) [n, m].
    fn input_matrix(&self, e: &[f64]) -> DMatrix<f64>;
}

/// Coordinates from an embedding (atan2 for angles).
pub fn coordinates(kinds: &[CoordKind], e: &[f64]) -> Vec<f64> {
    let mut at = 0;
    kinds
        .iter()
        .map(|k| match k {
            CoordKind::Angle => {
                at += 2;
                e[at - 1].atan2(e[at - 2])
            }
            CoordKind::Position => {
                at += 1;
                e[at - 1]
            }
        })
        .collect()
}

/// The embedding of coordinates q.
pub fn embed(kinds: &[CoordKind], q: &[f64]) -> Vec<f64> {
    kinds
        .iter()
        .zip(q)
        .flat_map(|(k, &x)| match k {
            CoordKind::Angle => vec![x.cos(), x.sin()],
            CoordKind::Position => vec![x],
        })
        .collect()
}

/// The closed-form model on true coordinates.
impl ControlModel for TrueModel {
    fn kinds(&self) -> Vec<CoordKind> {
        self.kind()
            .spec()
            .coordinates
            .iter()
            .map(|c| c.kind)
            .collect()
    }

    fn potential_grad(&self, e: &[f64]) -> DVector<f64> {
        TrueModel::potential_grad(self, &coordinates(&self.kinds(), e))
    }

    fn input_matrix(&self, e: &[f64]) -> DMatrix<f64> {
        TrueModel::input_matrix(self, &coordinates(&self.kinds(), e))
    }
}

/// A trained model's learned V and g (None for a model without them: MLP
/// dynamics).
pub struct LearnedControl<'a> {
    model: &'a CaVae,
    device: Device,
}

impl<'a> LearnedControl<'a> {
    /// The learned parts of `model`, or why it cannot be controlled.
    pub fn new(model: &'a CaVae, device: &Device) -> Result<Self> {
        if model.parts().is_none() {
            return Err(Error::invalid(
                "run",
                "the energy-based controller needs a learned V(q) and g(q); this run has MLP dynamics",
            ));
        }
        if model.cartesian() {
            return Err(Error::invalid(
                "run",
                "the energy-based controller works on the system's coordinates; this run's latent is Cartesian (PAIG)",
            ));
        }
        Ok(Self {
            model,
            device: device.clone(),
        })
    }

    fn tensor(&self, e: &[f64]) -> Tensor<2> {
        let v: Vec<f32> = e.iter().map(|&x| x as f32).collect();
        Tensor::<2>::from_data(TensorData::new(v, [1, e.len()]), &self.device)
    }
}

impl ControlModel for LearnedControl<'_> {
    fn kinds(&self) -> Vec<CoordKind> {
        self.model.embedding().kinds().to_vec()
    }

    fn potential_grad(&self, e: &[f64]) -> DVector<f64> {
        let parts = self.model.parts().expect("checked in new");
        let et = self.tensor(e);
        let t = self.model.embedding().tangents(et.clone());
        let (_, dv) = parts.potential_jvp(et, t);
        let v: Vec<f32> = dv.try_into_vec_as::<f32>().expect("float tensor");
        DVector::from_iterator(v.len(), v.into_iter().map(f64::from))
    }

    fn input_matrix(&self, e: &[f64]) -> DMatrix<f64> {
        let parts = self.model.parts().expect("checked in new");
        let g = parts.input_matrix(self.tensor(e));
        let [_, n, m] = g.dims();
        let v: Vec<f32> = g.try_into_vec_as::<f32>().expect("float tensor");
        DMatrix::from_row_iterator(n, m, v.into_iter().map(f64::from))
    }
}

/// The control law, unclipped: g^T (g g^T)^-1 (dV/dq - Kp e - Kd qdot),
/// computed as the pseudo-inverse of g (the same for the fully actuated
/// systems here, where g has full row rank, and still defined where a
/// learned g is near singular).
pub fn control_law(
    model: &dyn ControlModel,
    obs: &Observation,
    goal: &[f64],
    gains: &Gains,
) -> Vec<f64> {
    let kinds = model.kinds();
    let q = coordinates(&kinds, &obs.embedding);
    let n = kinds.len();
    let err: Vec<f64> = kinds
        .iter()
        .enumerate()
        .map(|(j, k)| match k {
            CoordKind::Angle => (q[j] - goal[j]).sin(),
            CoordKind::Position => q[j] - goal[j],
        })
        .collect();
    let dv = model.potential_grad(&obs.embedding);
    let tau = DVector::from_iterator(
        n,
        (0..n).map(|j| dv[j] - gains.kp[j] * err[j] - gains.kd[j] * obs.velocity[j]),
    );
    let g = model.input_matrix(&obs.embedding);
    let pinv = g
        .clone()
        .pseudo_inverse(1e-9)
        .unwrap_or_else(|_| DMatrix::zeros(g.ncols(), g.nrows()));
    (pinv * tau).iter().copied().collect()
}

/// Where the controller's observations come from.
pub trait Observer {
    /// The goal configuration q* in the observer's coordinates, from the
    /// true goal configuration.
    fn goal(&mut self, sim: &mut Simulator, goal: &[f64]) -> Result<Vec<f64>>;
    /// Observes `state`, the successor of the state observed last (None at
    /// the start). Returns the observation and the frame it came from, if any.
    fn observe(
        &mut self,
        sim: &mut Simulator,
        state: &[f64],
    ) -> Result<(Observation, Option<Vec<u8>>)>;
    /// The control held from the last observed state to the next.
    fn applied(&mut self, _u: &[f64]) {}
}

/// True states, as the true model's coordinates: the test of the loop.
pub struct TrueStates;

impl Observer for TrueStates {
    fn goal(&mut self, _sim: &mut Simulator, goal: &[f64]) -> Result<Vec<f64>> {
        Ok(goal.to_vec())
    }

    fn observe(
        &mut self,
        sim: &mut Simulator,
        state: &[f64],
    ) -> Result<(Observation, Option<Vec<u8>>)> {
        let spec = sim.spec();
        let n = spec.nq();
        let kinds: Vec<CoordKind> = spec.coordinates.iter().map(|c| c.kind).collect();
        Ok((
            Observation {
                embedding: embed(&kinds, &state[..n]),
                velocity: state[n..].to_vec(),
            },
            None,
        ))
    }
}

/// Rendered frames through a trained model's encoder; velocities by the
/// model's own finite difference of successive encodings, or by an
/// alpha-beta filter of them.
pub struct ImageObserver<'a> {
    model: &'a CaVae,
    renderer: FrameRenderer,
    device: Device,
    previous: Option<Vec<Code>>,
    filter: Option<VelocityFilter>,
    /// The filter's track (coordinates, velocities) after the last frame.
    track: Option<(Vec<f64>, Vec<f64>)>,
    /// Frames observed this episode.
    frames: usize,
    /// The control applied since the last frame.
    last_u: Vec<f64>,
}

impl<'a> ImageObserver<'a> {
    /// An observer rendering with a new off-screen renderer for `sim`.
    pub fn new(
        model: &'a CaVae,
        sim: &Simulator,
        device: &Device,
        filter: Option<VelocityFilter>,
    ) -> Result<Self> {
        Ok(Self {
            model,
            renderer: FrameRenderer::new(sim)?,
            device: device.clone(),
            previous: None,
            filter,
            track: None,
            frames: 0,
            last_u: Vec::new(),
        })
    }

    /// Forgets the previous frame (a new episode).
    pub fn reset(&mut self) {
        self.previous = None;
        self.track = None;
        self.frames = 0;
        self.last_u.clear();
    }

    /// The track (q, qdot) one frame on under the learned dynamics and the
    /// control applied since (RK4, as the evaluation).
    fn predict_learned(&self, q: &[f64], v: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let kinds = self.model.embedding().kinds();
        let mut z = embed(kinds, q);
        let de = z.len();
        z.extend(v);
        let row = |x: &[f64]| {
            let x: Vec<f32> = x.iter().map(|&x| x as f32).collect();
            let n = x.len();
            Tensor::<2>::from_data(TensorData::new(x, [1, n]), &self.device)
        };
        let z1 = to_f64(
            self.model
                .rollout(
                    row(&z),
                    row(&self.last_u),
                    1,
                    crate::model::integrate::Integrator::Rk4,
                )
                .pop()
                .expect("a rollout of one step has two states"),
        );
        let (e1, v1) = z1.split_at(de);
        (coordinates(kinds, e1), v1.to_vec())
    }

    /// The filter's velocity for this frame's codes, given the plain
    /// difference `diff`: the first two frames start the track (at the
    /// encoding, with the plain difference as velocity), later ones update
    /// it. Only the velocity is used: the track's position lags the
    /// encoding wherever the prediction is biased (measured on the cartpole:
    /// the pole held 0.3 rad off the goal), while the encoding's own error
    /// is a fraction of a pixel.
    fn filtered(&mut self, f: VelocityFilter, codes: &[Code], diff: Vec<f64>) -> Vec<f64> {
        let angle: Vec<bool> = (self.model.embedding().kinds().iter())
            .map(|&k| k == CoordKind::Angle)
            .collect();
        let measured: Vec<f64> = codes
            .iter()
            .flat_map(|c| to_f64(c.mean_coordinate()))
            .collect();
        let Some((q, v)) = self.track.take().filter(|_| self.frames >= 2) else {
            self.track = Some((measured, diff.clone()));
            return diff;
        };
        let (q1, v1) = match f.predict {
            Prediction::Learned if !self.last_u.is_empty() => {
                let predicted = self.predict_learned(&q, &v);
                f.correct((&predicted.0, &predicted.1), &measured, &angle, DT)
            }
            _ => f.step((&q, &v), &measured, &angle, DT),
        };
        self.track = Some((q1, v1.clone()));
        v1
    }

    fn encode(&mut self, sim: &mut Simulator, state: &[f64]) -> Result<(Vec<Code>, Vec<u8>)> {
        let frame = self.renderer.render_state(sim, state)?;
        let v: Vec<f32> = frame.iter().map(|&x| x as f32 / 255.0).collect();
        let x = Tensor::<2>::from_data(TensorData::new(v, [1, frame.len()]), &self.device);
        Ok((self.model.encode(x), frame))
    }
}

fn to_f64(t: Tensor<2>) -> Vec<f64> {
    t.try_into_vec_as::<f32>()
        .expect("float tensor")
        .into_iter()
        .map(f64::from)
        .collect()
}

impl Observer for ImageObserver<'_> {
    fn goal(&mut self, sim: &mut Simulator, goal: &[f64]) -> Result<Vec<f64>> {
        // One image of the goal, at rest.
        let mut state = goal.to_vec();
        state.extend(vec![0.0; goal.len()]);
        let (codes, _) = self.encode(sim, &state)?;
        Ok(codes
            .iter()
            .flat_map(|c| to_f64(c.mean_coordinate()))
            .collect())
    }

    fn observe(
        &mut self,
        sim: &mut Simulator,
        state: &[f64],
    ) -> Result<(Observation, Option<Vec<u8>>)> {
        let (codes, frame) = self.encode(sim, state)?;
        let embedding: Vec<f64> = codes
            .iter()
            .flat_map(|c| to_f64(c.mean_embedding()))
            .collect();
        let mut velocity: Vec<f64> = match &self.previous {
            Some(prev) => prev
                .iter()
                .zip(&codes)
                .flat_map(|(a, b)| to_f64(velocity(a, b, DT)))
                .collect(),
            None => vec![0.0; codes.len()],
        };
        if let Some(f) = self.filter {
            velocity = self.filtered(f, &codes, velocity);
        }
        self.frames += 1;
        self.previous = Some(codes);
        Ok((
            Observation {
                embedding,
                velocity,
            },
            Some(frame),
        ))
    }

    fn applied(&mut self, u: &[f64]) {
        self.last_u = u.to_vec();
    }
}

/// One controlled rollout.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Episode {
    /// True states [q, qdot], steps + 1 of them (the start first).
    pub states: Vec<Vec<f64>>,
    /// Controls applied (clipped), one per step.
    pub controls: Vec<Vec<f64>>,
    /// The controller's coordinates at every step (model coordinates).
    pub observed: Vec<Vec<f64>>,
    /// The goal in model coordinates.
    pub goal_observed: Vec<f64>,
    /// Steps at which some control component hit the actuator range.
    pub clipped_steps: usize,
    /// |true q - goal| per coordinate at the end (angles wrapped).
    pub final_error: Vec<f64>,
    /// The largest |velocity| over the last [`SETTLE_STEPS`] states.
    pub settle_velocity: f64,
    /// The largest goal error over the last [`SETTLE_STEPS`] states.
    pub settle_error: f64,
    /// Within [`GOAL_TOLERANCE`] and [`VELOCITY_TOLERANCE`] over the last
    /// [`SETTLE_STEPS`] states (never for an episode that diverged).
    pub success: bool,
    /// The step at which the control law gave a non-finite control (a
    /// learned model driven far outside its data); the episode ends there.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub diverged_at: Option<usize>,
    /// Rendered frames (when the observer renders), one per state observed.
    #[serde(skip)]
    pub frames: Vec<Vec<u8>>,
}

/// Wrapped error of q against the goal: circular for angles.
pub fn goal_error(spec: &SystemSpec, q: &[f64], goal: &[f64]) -> Vec<f64> {
    spec.coordinates
        .iter()
        .zip(q.iter().zip(goal))
        .map(|(c, (x, g))| match c.kind {
            CoordKind::Angle => {
                let d = (x - g).rem_euclid(2.0 * std::f64::consts::PI);
                d.min(2.0 * std::f64::consts::PI - d)
            }
            CoordKind::Position => (x - g).abs(),
        })
        .collect()
}

/// Runs the controller for `steps` frames from the state `start` toward the
/// configuration `goal`: observe, compute u, clip it to the actuator range,
/// hold it for one frame of the simulator.
pub fn run_episode(
    sim: &mut Simulator,
    observer: &mut dyn Observer,
    model: &dyn ControlModel,
    start: &[f64],
    goal: &[f64],
    gains: &Gains,
    steps: usize,
) -> Result<Episode> {
    let spec = sim.spec();
    let (n, m) = (spec.nq(), spec.control_dim());
    spec.check_state("start", start)?;
    spec.check_configuration("goal", goal)?;
    spec.check_per_coordinate("control.kp", &gains.kp, "gains")?;
    spec.check_per_coordinate("control.kd", &gains.kd, "gains")?;
    let goal_observed = observer.goal(sim, goal)?;
    let goal_true = goal;
    let limit = spec.control_limit;
    let mut state = start.to_vec();
    let mut states = vec![state.clone()];
    let (mut controls, mut observed, mut frames) = (Vec::new(), Vec::new(), Vec::new());
    let mut clipped_steps = 0;
    let mut diverged_at = None;
    for step in 0..=steps {
        let (obs, frame) = observer.observe(sim, &state)?;
        observed.push(coordinates(&model.kinds(), &obs.embedding));
        frames.extend(frame);
        if step == steps {
            break;
        }
        // The encoder needs two frames for a velocity: the first step holds
        // zero control, like the frame pair a prediction starts from.
        let u = if step == 0 {
            vec![0.0; m]
        } else {
            control_law(model, &obs, &goal_observed, gains)
        };
        if u.iter().any(|x| !x.is_finite()) {
            // One diverging episode is that start's failure, not the end of
            // a run over many starts.
            diverged_at = Some(step);
            break;
        }
        if u.iter().any(|x| x.abs() > limit) {
            clipped_steps += 1;
        }
        let u: Vec<f64> = u.iter().map(|x| x.clamp(-limit, limit)).collect();
        observer.applied(&u);
        sim.set(&state, &u)?;
        sim.step_frame()?;
        state = sim.state();
        states.push(state.clone());
        controls.push(u);
    }
    let tail = &states[states.len().saturating_sub(SETTLE_STEPS)..];
    let settle_error = tail
        .iter()
        .flat_map(|s| goal_error(spec, &s[..n], goal_true))
        .fold(0.0, f64::max);
    let settle_velocity = tail
        .iter()
        .flat_map(|s| s[n..].iter().map(|v| v.abs()))
        .fold(0.0, f64::max);
    let last = states.last().expect("the start is a state");
    Ok(Episode {
        final_error: goal_error(spec, &last[..n], goal_true),
        success: diverged_at.is_none()
            && settle_error < GOAL_TOLERANCE
            && settle_velocity < VELOCITY_TOLERANCE,
        diverged_at,
        settle_error,
        settle_velocity,
        states,
        controls,
        observed,
        goal_observed,
        clipped_steps,
        frames,
    })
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
    /// Output folder (default: RUN/control).
    pub dir: Option<std::path::PathBuf>,
    /// Proportional gains (default: the config's control.kp).
    pub kp: Option<Vec<f64>>,
    /// Derivative gains (default: the config's control.kd).
    pub kd: Option<Vec<f64>>,
    /// Start from the config's `control.tuned` gains (and its filter)
    /// instead of the paper's (`kp` / `kd` / `filter` still override them).
    pub tuned: bool,
    /// Velocities from an alpha-beta filter of the encodings instead of
    /// their plain difference.
    pub filter: Option<VelocityFilter>,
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
    /// Goal configuration q*.
    pub goal: Vec<f64>,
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

/// Episodes kept in full (strip, GIF, JSON) when many starts are run.
const KEPT_EPISODES: usize = 3;

/// Runs `lagvae control` on a trained run: the goal image encoded, then
/// one episode from the start (or `starts` random ones), writing
/// RUN/control/ files. Returns the summary and the episodes.
pub fn control_run(
    run: &crate::train::RunDir,
    req: &ControlRequest,
) -> Result<(ControlSummary, Vec<Episode>)> {
    let device = crate::eval::eval_device();
    let (cfg, model, _) = crate::eval::load_model(run, &device)?;
    let settings = cfg.control_settings()?;
    let spec = cfg.system_kind()?.spec();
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
    let (kp, kd, filter) = if req.tuned {
        let t = settings.tuned.clone().ok_or_else(|| {
            Error::invalid(
                "--gains",
                format!(
                    "tuned: {} has no control.tuned section (kp, kd, note)",
                    run.config().display()
                ),
            )
        })?;
        (t.kp, t.kd, t.filter)
    } else {
        (settings.kp, settings.kd, None)
    };
    let gains = Gains {
        kp: req.kp.clone().unwrap_or(kp),
        kd: req.kd.clone().unwrap_or(kd),
    };
    // Checked here too, so the error names the flag rather than the config.
    spec.check_per_coordinate("--kp", &gains.kp, "gains")?;
    spec.check_per_coordinate("--kd", &gains.kd, "gains")?;
    let filter = req.filter.or(filter);
    if let Some(f) = &req.filter {
        f.check("--filter")?;
    }
    let starts = match req.starts {
        Some(k) => random_starts(spec, k, req.seed),
        None => vec![start],
    };
    let learned = LearnedControl::new(&model, &device)?;
    let mut sim = Simulator::new(spec)?;
    let mut observer = ImageObserver::new(&model, &sim, &device, filter)?;
    let dir = req.dir.clone().unwrap_or_else(|| run.root.join("control"));
    std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
    let (mut episodes, mut results, mut files) = (Vec::new(), Vec::new(), Vec::new());
    for (i, s) in starts.iter().enumerate() {
        observer.reset();
        let ep = run_episode(&mut sim, &mut observer, &learned, s, &goal, &gains, steps)?;
        results.push(StartResult {
            start: s.clone(),
            final_error: ep.final_error.clone(),
            settle_error: ep.settle_error,
            settle_velocity: ep.settle_velocity,
            clipped_steps: ep.clipped_steps,
            success: ep.success,
            diverged_at: ep.diverged_at,
        });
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
        goal,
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
    crate::data::store::write_atomically(&path, |f| f.write_all(text.as_bytes()))?;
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
    crate::figures::save_grid_png(&strip, &[every], spec.image, 2)?;
    let gif = dir.join(format!("{name}.gif"));
    crate::figures::save_gif(&gif, std::slice::from_ref(&ep.frames), spec.image, 4, 50)?;
    let json = dir.join(format!("{name}.json"));
    let text = serde_json::to_string(ep).expect("an episode serialises");
    crate::data::store::write_atomically(&json, |f| f.write_all(text.as_bytes()))?;
    Ok(vec![strip, gif, json])
}
