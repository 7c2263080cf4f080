//! `lagvae train`.
use anyhow::Result;
use clap::Args;
use lagvae::viewer::{RerunMode, TrainingLog};
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct TrainArgs {
    /// The experiment config (e.g. configs/pendulum/cavae.yaml).
    config: PathBuf,
    /// An ablation composed onto the config: configs/variants/NAME.yaml (or
    /// the system's own configs/<system>/NAME.yaml where one exists), e.g.
    /// --variant paig.
    #[arg(long, value_name = "NAME")]
    variant: Option<String>,
    /// Override a config key, e.g. --set train.epochs=10 (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    sets: Vec<String>,
    /// Run folder (default: runs/<config name>).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Continue the run in --out from its latest checkpoint.
    #[arg(long)]
    resume: bool,
    /// Like --resume, but start a fresh run when --out holds no checkpoint
    /// yet (what sweeps and requeued jobs want).
    #[arg(long, conflicts_with = "resume")]
    resume_or_start: bool,
    /// rerun logging: off, save (RUN/run.rrd), spawn (a viewer, and the
    /// file) or connect[=HOST:PORT] (a running viewer, and the file).
    #[arg(long, default_value = "save", value_name = "MODE")]
    rerun: RerunMode,
    /// Where the training computes: cpu or gpu (default: the config's
    /// train.device, itself cpu by default). A resumed run may change it.
    #[arg(long, value_name = "DEVICE")]
    device: Option<lagvae::run::DeviceChoice>,
}

pub fn train(a: TrainArgs) -> Result<()> {
    let layers = match &a.variant {
        Some(v) => lagvae::run::config::Config::variant_of(&a.config, v)?,
        None => vec![a.config.clone()],
    };
    let mut sets = a.sets.clone();
    if let Some(d) = a.device {
        sets.push(format!("train.device={d}"));
    }
    let cfg = lagvae::run::config::Config::load_layers(&layers, &sets)?;
    if cfg.train.device != lagvae::run::DeviceChoice::Cpu {
        eprintln!("training on {}", cfg.train.device.describe()?);
    }
    let out = a.out.clone().unwrap_or_else(|| {
        let stem = a.variant.clone().unwrap_or_else(|| {
            a.config
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default()
        });
        let system = &cfg.system;
        PathBuf::from("runs").join(format!("{system}-{stem}"))
    });
    let run = lagvae::run::RunDir::new(&out);
    if a.resume && !lagvae::run::checkpoint::exists(&run.latest()) {
        // A mistyped folder would otherwise start the whole schedule afresh.
        anyhow::bail!(lagvae::Error::invalid(
            "--resume",
            format!(
                "{} holds no checkpoint to resume (--resume-or-start starts a fresh run there instead)",
                out.display()
            )
        ));
    }
    // Counted in steps, not epochs: a PAIG epoch is an hour here, and the
    // ETA should move within it. The length is known at the first step.
    let bar = indicatif::ProgressBar::new(0);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "step {pos}/{len} [{bar:25}] {msg} {elapsed_precise} ETA {eta}",
        )
        .expect("valid template")
        .progress_chars("=> "),
    );
    let epochs = cfg.train.epochs as u64;
    let mode = a.rerun.clone();
    let log = TrainingLog::open(&mode, &cfg, &out)?;
    let state = lagvae::train::train_observed(
        &cfg,
        &run,
        a.resume || a.resume_or_start,
        &mut |s| {
            log.step(s);
            let first = bar.length() == Some(0);
            bar.set_length(epochs * s.batches as u64);
            bar.set_position(s.step + 1);
            if first {
                // A resumed run starts part-way: its pace starts here.
                bar.reset_eta();
            }
            bar.set_message(format!(
                "epoch {}/{epochs} batch {}/{} loss {:.3} (recon {:.3} kl {:.3})",
                s.epoch + 1,
                s.batch + 1,
                s.batches,
                s.loss,
                s.recon,
                s.kl
            ));
        },
        &mut |epoch, model| log.epoch(epoch, model),
    )?;
    bar.finish_and_clear();
    log.finish()?;
    eprintln!(
        "trained {} epochs ({} steps) in {:.0} s; best epoch-mean loss {:.4} at epoch {}; run folder {}",
        state.epoch,
        state.step,
        state.elapsed_s,
        state.best_loss,
        state.best_epoch.map_or("-".into(), |e| e.to_string()),
        out.display()
    );
    Ok(())
}
