//! `lagvae eval`.
use anyhow::Result;
use clap::Args;
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct EvalArgs {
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
    /// Where the model computes: cpu or gpu.
    #[arg(long, default_value = "cpu", value_name = "DEVICE")]
    device: lagvae::run::DeviceChoice,
}

/// The rollout integrators `lagvae eval --integrator` offers.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum EvalIntegrator {
    /// Classical fourth-order Runge-Kutta (the paper's for evaluation).
    Rk4,
    /// Explicit Euler (the paper's for training).
    Euler,
}

pub fn eval(a: EvalArgs) -> Result<()> {
    let run = lagvae::run::RunDir::new(&a.run);
    let integrator = a.integrator.map(|m| match m {
        EvalIntegrator::Rk4 => lagvae::model::integrate::Integrator::Rk4,
        EvalIntegrator::Euler => lagvae::model::integrate::Integrator::Euler,
    });
    let r = lagvae::eval::evaluate_with(&run, a.data.as_deref(), integrator, &a.device.plain()?)?;
    let path = a.out.clone().unwrap_or_else(|| a.run.join("eval.json"));
    let json = serde_json::to_string_pretty(&r)?;
    lagvae::files::write_atomically(&path, |f| f.write_all(json.as_bytes()))?;
    say!("{}", r.to_markdown().trim_end());
    eprintln!("wrote {}", path.display());
    Ok(())
}
