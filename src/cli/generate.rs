//! `lagvae generate`.
use super::{ensure_writable_dir, system};
use anyhow::Result;
use clap::Args;
use lagvae::data::{self, generate::total_frames, GenerateOptions};
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct GenerateArgs {
    /// pendulum, cartpole, acrobot, a folder under systems/ or the path of a system folder (docs/systems.md).
    #[arg(long)]
    system: String,
    /// Output folder (created if missing).
    #[arg(long)]
    out: PathBuf,
    /// Initial conditions in all, split into train and test; each is run under every control.
    #[arg(long, default_value_t = 512)]
    trajectories: usize,
    /// Frames per trajectory, the initial one included.
    #[arg(long, default_value_t = 20)]
    steps: usize,
    /// Seed of the initial conditions.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Share of the initial conditions held out as the test split.
    #[arg(long, default_value_t = 0.5)]
    test_fraction: f64,
    /// Worker threads (default: available cores); the output does not depend on it.
    #[arg(long)]
    workers: Option<usize>,
}

pub fn generate(a: GenerateArgs) -> Result<()> {
    let kind = system(&a.system)?;
    let mut opts = GenerateOptions::paper(kind);
    opts.trajectories = a.trajectories;
    opts.frames = a.steps;
    opts.seed = a.seed;
    opts.test_fraction = a.test_fraction;
    if let Some(w) = a.workers {
        opts.workers = w;
    }
    opts.split_sizes()?;
    ensure_writable_dir(&a.out)?;
    let bar = indicatif::ProgressBar::new(total_frames(&opts));
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{msg} [{bar:30}] {pos}/{len} frames {per_sec} ETA {eta}",
        )
        .expect("valid template")
        .progress_chars("=> "),
    );
    bar.set_message(format!("{kind}"));
    let start = std::time::Instant::now();
    let g = data::generate(&opts, &|n| bar.inc(n))?;
    bar.finish_and_clear();
    let (train, test) = (&g.train, &g.test);
    let (tr, te) = (
        a.out.join("train.safetensors"),
        a.out.join("test.safetensors"),
    );
    let t_write = std::time::Instant::now();
    data::save_datasets(&[(&tr, train), (&te, test)])?;
    let write_s = t_write.elapsed().as_secs_f64();
    let secs = start.elapsed().as_secs_f64();
    let frames = total_frames(&opts);
    eprintln!(
        "{kind}: {} train + {} test trajectories x {} controls x {} frames -> {}",
        train.n_traj,
        test.n_traj,
        train.n_controls,
        train.n_frames,
        a.out.display(),
    );
    eprintln!(
        "{frames} frames in {secs:.1} s ({:.0} frames/s, {} workers): {} candidates simulated in {:.1} s, rendered in {:.1} s, written in {write_s:.1} s",
        frames as f64 / secs,
        opts.workers,
        g.candidates,
        g.sample_seconds,
        g.render_seconds,
    );
    Ok(())
}
