//! One controlled rollout in the simulator, and how success is judged.
use super::law::{control_law, coordinates, ControlModel, Gains};
use super::observer::Observer;
use crate::error::Result;
use crate::sim::Simulator;
use crate::system::{CoordKind, SystemSpec};

/// Frames at the end of an episode over which success is judged.
pub const SETTLE_STEPS: usize = 20;
/// Success: every coordinate within this of the goal (radians, or metres)...
pub const GOAL_TOLERANCE: f64 = 0.1;
/// ... and every velocity below this in magnitude, over [`SETTLE_STEPS`].
pub const VELOCITY_TOLERANCE: f64 = 0.5;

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
