//! `lagvae reproduce`.
use super::{own_binary, system};
use anyhow::Result;
use clap::Args;
use lagvae::reproduce::Mode;
use lagvae::system::SystemKind;
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct ReproduceArgs {
    /// Systems (repeatable; default: all three).
    #[arg(long = "system", value_name = "SYSTEM")]
    systems: Vec<String>,
    /// Small budgets: minutes instead of days; the report says so.
    #[arg(long, conflicts_with = "budget")]
    quick: bool,
    /// The ablation trials at a budget between quick and full:
    /// `epochs=N` on the full data sets, 3 seeds, one thread each (the
    /// committed tables are epochs=20 for the pendulum, 10 for the others).
    #[arg(long, value_name = "epochs=N")]
    budget: Option<String>,
    /// Print the stages and trials with an estimate of each on this machine
    /// (from a short measured step) and the commands for a cluster or a GPU;
    /// train nothing.
    #[arg(long)]
    plan: bool,
    /// A records folder for the ablation sweep (as `lagvae sweep --records`):
    /// recorded trials are not trained again, finished ones are recorded.
    #[arg(long, value_name = "DIR")]
    records: Option<PathBuf>,
    /// Report folder.
    #[arg(long, default_value = "report")]
    out: PathBuf,
    /// Ablation trials at once.
    #[arg(long, default_value_t = 1)]
    jobs: usize,
    /// Where training, evaluation and control compute: cpu or gpu.
    #[arg(long, default_value = "cpu", value_name = "DEVICE")]
    device: lagvae::run::DeviceChoice,
}

pub fn reproduce(a: ReproduceArgs) -> Result<()> {
    let systems = if a.systems.is_empty() {
        SystemKind::ALL.to_vec()
    } else {
        a.systems
            .iter()
            .map(|s| system(s))
            .collect::<Result<Vec<_>>>()?
    };
    let mode = match (a.quick, &a.budget) {
        (true, _) => Mode::Quick,
        (false, None) => Mode::Full,
        (false, Some(b)) => match b.strip_prefix("epochs=").map(str::parse::<usize>) {
            Some(Ok(n)) if n > 0 => Mode::Epochs(n),
            _ => {
                return Err(lagvae::error::Error::invalid(
                    "--budget",
                    format!("'{b}': expected epochs=N with N at least 1"),
                )
                .into())
            }
        },
    };
    let opts = lagvae::reproduce::ReproduceOptions {
        systems,
        mode,
        out: a.out,
        exe: own_binary()?,
        jobs: a.jobs,
        configs: PathBuf::from("configs"),
        work: PathBuf::from("."),
        pretrained: PathBuf::from("pretrained"),
        records: a.records,
        committed: Some(PathBuf::from("results/sweeps")),
        device: a.device,
    };
    if a.plan {
        print!("{}", lagvae::reproduce::plan(&opts)?);
        return Ok(());
    }
    let index = lagvae::reproduce::reproduce(&opts)?;
    say!("{}", index.display());
    Ok(())
}
