//! `lagvae predict`.
use anyhow::Result;
use clap::Args;
use lagvae::viewer::{RerunMode, RunLog};
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct PredictArgs {
    /// A run folder (or a pretrained model folder).
    run: PathBuf,
    /// Which checkpoint of RUN/checkpoints: best, latest or epoch-N (kept
    /// by train.keep_every); default best, else latest. A named one writes
    /// to RUN/predict-NAME.
    #[arg(long, value_name = "NAME")]
    checkpoint: Option<String>,
    /// Frames to predict.
    #[arg(long, default_value_t = 60)]
    steps: usize,
    /// Test trajectory.
    #[arg(long, default_value_t = 0)]
    trajectory: usize,
    /// Control of the data set (0: the zero control).
    #[arg(long, default_value_t = 0)]
    control_index: usize,
    /// Keep every k-th frame in the PNG strip.
    #[arg(long, default_value_t = 4)]
    every: usize,
    /// rerun logging of the frames and errors: off, save
    /// (RUN/predict/<name>.rrd), spawn or connect[=HOST:PORT].
    #[arg(long, default_value = "save", value_name = "MODE")]
    rerun: RerunMode,
    /// Where the model computes: cpu or gpu.
    #[arg(long, default_value = "cpu", value_name = "DEVICE")]
    device: lagvae::run::DeviceChoice,
}

pub fn predict(a: PredictArgs) -> Result<()> {
    let run = lagvae::run::RunDir::new(&a.run);
    let mode = a.rerun.clone();
    let device = a.device.plain()?;
    let p = lagvae::predict::predict(
        &run,
        a.checkpoint.as_deref(),
        a.steps,
        a.trajectory,
        a.control_index,
        a.every,
        &device,
    )?;
    let log = RunLog::open(&mode, &p.strip.with_extension("rrd"))?;
    if let Some(n) = &log.note {
        eprintln!("{n}");
    }
    let system = run.load_config()?.system;
    lagvae::viewer::log_prediction(&log, system.spec(), &p)?;
    log.finish()?;
    say!("{}", serde_json::to_string(&p)?);
    Ok(())
}
