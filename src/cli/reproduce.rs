//! `lagvae reproduce`.
use super::{own_binary, system};
use anyhow::Result;
use clap::Args;
use lagvae::system::SystemKind;
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct ReproduceArgs {
    /// Systems (repeatable; default: all three).
    #[arg(long = "system", value_name = "SYSTEM")]
    systems: Vec<String>,
    /// Small budgets: minutes instead of days; the report says so.
    #[arg(long)]
    quick: bool,
    /// Report folder.
    #[arg(long, default_value = "report")]
    out: PathBuf,
    /// Ablation trials at once.
    #[arg(long, default_value_t = 1)]
    jobs: usize,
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
    let opts = lagvae::reproduce::ReproduceOptions {
        systems,
        quick: a.quick,
        out: a.out,
        exe: own_binary()?,
        jobs: a.jobs,
        configs: PathBuf::from("configs"),
        work: PathBuf::from("."),
        pretrained: PathBuf::from("pretrained"),
    };
    let index = lagvae::reproduce::reproduce(&opts)?;
    say!("{}", index.display());
    Ok(())
}
