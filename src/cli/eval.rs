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
    /// Which checkpoint of RUN/checkpoints: best, latest or epoch-N (kept
    /// by train.keep_every); default best, else latest.
    #[arg(long, value_name = "NAME")]
    checkpoint: Option<String>,
    /// Steps of the long rollouts of the valid prediction time (default:
    /// the config's eval.horizon.steps); 0 leaves them out.
    #[arg(long, value_name = "N")]
    horizon_steps: Option<usize>,
    /// Frames of the MSE windows (default: the config's train.t_pred + 1;
    /// 5 is the paper's, for a run trained on longer windows).
    #[arg(long, value_name = "N")]
    window: Option<usize>,
    /// Also run the long rollouts from the true coordinates of the first
    /// two frames (through the coordinate fits) instead of the encoder's:
    /// the VPT of the learned dynamics alone, in eval.json
    /// `horizon_true_start`.
    #[arg(long)]
    true_start: bool,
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
    let opts = lagvae::eval::EvalOptions {
        data: a.data.clone(),
        integrator,
        checkpoint: a.checkpoint.clone(),
        horizon_steps: a.horizon_steps,
        window: a.window,
        true_start: a.true_start,
    };
    let r = lagvae::eval::evaluate_with(&run, &opts, &a.device.plain()?)?;
    let path = a.out.clone().unwrap_or_else(|| a.run.join("eval.json"));
    let json = serde_json::to_string_pretty(&r)?;
    lagvae::files::write_atomically(&path, |f| f.write_all(json.as_bytes()))?;
    say!("{}", r.to_markdown().trim_end());
    eprintln!("wrote {}", path.display());
    Ok(())
}
