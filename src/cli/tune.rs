//! `lagvae tune`.
use crate::cli::control::{FilterPredict, MassAtArg};
use anyhow::Result;
use clap::Args;
use lagvae::run::config::FilterConfig;
use lagvae::system::parse_vector;
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct TuneArgs {
    /// A run folder (or a pretrained model folder).
    run: PathBuf,
    /// Which checkpoint of RUN/checkpoints: best, latest or epoch-N; default
    /// best, else latest. The summary goes to RUN/tune-NAME.
    #[arg(long, value_name = "NAME")]
    checkpoint: Option<String>,
    /// Closed-loop natural frequencies to try, rad/s (default 4,5,6,7).
    #[arg(long, value_name = "W1,W2")]
    omega: Option<String>,
    /// Damping ratios to try (default 0.7,1).
    #[arg(long, value_name = "Z1,Z2")]
    zeta: Option<String>,
    /// Velocity filters to try, each `none` (the plain difference of
    /// encodings) or ALPHA,BETA; repeat the flag for each (default: none,
    /// 0.3,0.1 and 0.6,0.3).
    #[arg(long, value_name = "none|ALPHA,BETA")]
    filter: Vec<String>,
    /// How the filters predict the track one step: at constant velocity, or
    /// by the learned dynamics under the applied control.
    #[arg(long, value_enum, default_value = "learned")]
    filter_predict: FilterPredict,
    /// Where the learned mass matrix is taken, each tried: goal, state, or
    /// both, comma-separated (default goal).
    #[arg(long, value_enum, value_delimiter = ',', value_name = "AT")]
    mass_at: Vec<MassAtArg>,
    /// Random starts from the data distribution per seed.
    #[arg(long, value_name = "K", default_value_t = 50)]
    starts: usize,
    /// Control steps of 0.05 s (default: the config's control.steps, 100).
    #[arg(long)]
    steps: Option<usize>,
    /// Seed of the starts every setting is tried on.
    #[arg(long, value_name = "SEED", default_value_t = 0)]
    choose_seed: u64,
    /// Seed of the starts the chosen setting is reported on (must differ).
    #[arg(long, value_name = "SEED", default_value_t = 1)]
    report_seed: u64,
    /// Keep the chosen setting in RUN/config.yaml as control.auto (its
    /// comments kept), with a note of how it was chosen.
    #[arg(long)]
    write: bool,
    /// Where the model computes: cpu or gpu.
    #[arg(long, default_value = "cpu", value_name = "DEVICE")]
    device: lagvae::run::DeviceChoice,
}

pub fn tune(a: TuneArgs) -> Result<()> {
    let run = lagvae::run::RunDir::new(&a.run);
    let grid = lagvae::control::tune::TuneRequest::default();
    let filters = a
        .filter
        .iter()
        .map(|f| -> Result<Option<FilterConfig>> {
            if f == "none" {
                return Ok(None);
            }
            match parse_vector("--filter", f)?.as_slice() {
                &[alpha, beta] => Ok(Some(FilterConfig {
                    alpha,
                    beta,
                    predict: a.filter_predict.prediction(),
                })),
                v => Err(lagvae::error::Error::invalid(
                    "--filter",
                    format!(
                        "expects none or ALPHA,BETA, got {} values in '{f}'",
                        v.len()
                    ),
                )
                .into()),
            }
        })
        .collect::<Result<Vec<_>>>()?;
    let list = |key: &str, v: &Option<String>, default: &[f64]| -> Result<Vec<f64>> {
        Ok(match v {
            Some(t) => parse_vector(key, t)?,
            None => default.to_vec(),
        })
    };
    let req = lagvae::control::tune::TuneRequest {
        checkpoint: a.checkpoint.clone(),
        omegas: list("--omega", &a.omega, &grid.omegas)?,
        zetas: list("--zeta", &a.zeta, &grid.zetas)?,
        filters: if a.filter.is_empty() {
            // The default filters predict as --filter-predict says.
            grid.filters
                .iter()
                .map(|f| {
                    f.map(|f| FilterConfig {
                        predict: a.filter_predict.prediction(),
                        ..f
                    })
                })
                .collect()
        } else {
            filters
        },
        mass_ats: if a.mass_at.is_empty() {
            grid.mass_ats.clone()
        } else {
            a.mass_at.iter().map(|m| m.at()).collect()
        },
        starts: a.starts,
        steps: a.steps,
        choose_seed: a.choose_seed,
        report_seed: a.report_seed,
        dir: None,
        device: a.device,
    };
    let s = lagvae::control::tune::tune(&run, &req)?;
    let several_at = s.tried.iter().any(|t| t.mass_at != s.tried[0].mass_at);
    let filter = |t: &lagvae::control::tune::Tried| {
        let f = match &t.filter {
            Some(f) => format!("filter {},{}", f.alpha, f.beta),
            None => "no filter".into(),
        };
        match (several_at, t.mass_at) {
            (false, lagvae::control::MassAt::Goal) => f,
            (_, at) => format!("{f}, M at {}", at.name()),
        }
    };
    say!(
        "{}: {} settings on {} starts of seed {} ({} steps), success rate (neighbours' mean):",
        s.system,
        s.tried.len(),
        s.starts,
        s.choose_seed,
        s.steps
    );
    for (i, t) in s.tried.iter().enumerate() {
        say!(
            "{} omega {} zeta {} {}: {:.0} % ({:.0} %)",
            if i == s.chosen { "*" } else { " " },
            t.omega,
            t.zeta,
            filter(t),
            100.0 * t.success_rate,
            100.0 * t.neighbours
        );
    }
    let b = s.best();
    say!(
        "chosen: omega {} zeta {} {}, {:.0} % on seed {}; held out, seed {}: {:.1} % of {} starts",
        b.omega,
        b.zeta,
        filter(b),
        100.0 * b.success_rate,
        s.choose_seed,
        s.report_seed,
        100.0 * s.held_out_success_rate,
        s.starts
    );
    let dir = lagvae::control::tune::default_dir(&run, a.checkpoint.as_deref());
    say!("every setting: {}", dir.join("summary.json").display());
    if a.write {
        let command: Vec<String> = std::env::args()
            .skip(1)
            .filter(|w| w != "--write")
            .collect();
        let command = format!("lagvae {}", command.join(" "));
        lagvae::control::tune::write_auto(&run, &s.auto_settings(&command))?;
        say!(
            "kept as control.auto in {} (lagvae control {} --gains auto uses it)",
            run.config().display(),
            a.run.display()
        );
    }
    Ok(())
}
