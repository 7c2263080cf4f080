//! `lagvae simulate`.
use super::system;
use anyhow::Result;
use clap::Args;
use lagvae::sim::Simulator;
use lagvae::system::{frame_time, parse_vector, DT};

#[derive(Debug, Args)]
pub struct SimulateArgs {
    /// pendulum, cartpole, acrobot, a folder under systems/ or the path of a system folder (docs/systems.md).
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

pub fn simulate(a: SimulateArgs) -> Result<()> {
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
