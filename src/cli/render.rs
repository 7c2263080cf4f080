//! `lagvae render`.
use super::system;
use anyhow::Result;
use clap::Args;
use lagvae::sim::{FrameRenderer, Simulator};
use lagvae::system::parse_vector;
use lagvae::viz::frames::save_frame_png;
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct RenderArgs {
    /// pendulum, cartpole, acrobot, a folder under systems/ or the path of a system folder (docs/systems.md).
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

pub fn render(a: RenderArgs) -> Result<()> {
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
