//! The `lagvae` command line: one subcommand per stage of the method.

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use lagvae::system::SystemKind;
use std::path::{Path, PathBuf};

/// `println!` that goes quiet once the reader has gone (`lagvae eval RUN |
/// head`): Rust ignores SIGPIPE, so `println!` would panic on the closed
/// pipe. The command itself carries on (a run's files are still written).
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        match writeln!(std::io::stdout().lock(), $($arg)*) {
            Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => {
                panic!("failed printing to stdout: {e}")
            }
            _ => {}
        }
    }};
}

mod bench;
mod control;
mod eval;
mod generate;
mod inspect;
mod predict;
mod render;
mod reproduce;
mod simulate;
mod sweep;
mod train;
mod tune;

use bench::{bench, BenchArgs};
use control::{control, ControlArgs};
use eval::{eval, EvalArgs};
use generate::{generate, GenerateArgs};
use inspect::{inspect, InspectArgs};
use predict::{predict, PredictArgs};
use render::{render, RenderArgs};
use reproduce::{reproduce, ReproduceArgs};
use simulate::{simulate, SimulateArgs};
use sweep::{sweep, SweepArgs};
use train::{train, TrainArgs};
use tune::{tune, TuneArgs};

/// Learn interpretable Lagrangian dynamics from images (Zhong & Leonard, 2020).
#[derive(Debug, Parser)]
// The version names the commit, as trial records do.
#[command(
    name = "lagvae",
    version = concat!(env!("CARGO_PKG_VERSION"), " (git ", env!("LAGVAE_GIT_COMMIT"), ")"),
    about
)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Simulate and render a data set: DIR/train.safetensors and DIR/test.safetensors.
    Generate(GenerateArgs),
    /// Render one frame of a state to a PNG (upscaled for viewing).
    Render(RenderArgs),
    /// Simulate from a state under a constant control; print the states as JSON.
    Simulate(SimulateArgs),
    /// Print the shapes and metadata of a data set file (validating it).
    Inspect(InspectArgs),
    /// Train a model from a YAML config into a run folder.
    Train(TrainArgs),
    /// Per-pixel MSE (train and test) and interpretability of a trained run.
    Eval(EvalArgs),
    /// Predict a test trajectory far ahead from its first two frames.
    Predict(PredictArgs),
    /// Energy-based swing-up from images with a trained run (one start, or
    /// the success rate over random starts).
    Control(ControlArgs),
    /// Choose the frequency, damping and filter of `control --gains auto`
    /// for a trained run on one seed's starts, report them on another's.
    Tune(TuneArgs),
    /// Run a sweep of trials (systems x variants x grid), or one trial of it.
    Sweep(SweepArgs),
    /// The whole paper: generate, train (or reuse pretrained), eval,
    /// ablation sweep, control, figures, and report/index.md.
    Reproduce(ReproduceArgs),
    /// Benchmarks (timings, not tests).
    Bench(BenchArgs),
    /// Print docs/cli.md: every command's help, from this binary.
    #[command(hide = true)]
    CliDoc,
}

impl Cli {
    /// Runs the chosen subcommand.
    pub fn run(self) -> Result<()> {
        match self.command {
            Command::Generate(a) => generate(a),
            Command::Render(a) => render(a),
            Command::Simulate(a) => simulate(a),
            Command::Inspect(a) => inspect(a),
            Command::Train(a) => train(a),
            Command::Eval(a) => eval(a),
            Command::Predict(a) => predict(a),
            Command::Control(a) => control(a),
            Command::Tune(a) => tune(a),
            Command::Reproduce(a) => reproduce(a),
            Command::Sweep(a) => sweep(a),
            Command::Bench(a) => bench(a),
            Command::CliDoc => {
                say!("{}", cli_markdown().trim_end());
                Ok(())
            }
        }
    }
}

pub(crate) fn system(name: &str) -> Result<SystemKind> {
    Ok(name.parse::<SystemKind>()?)
}

/// Creates `dir` if needed and proves it writable before any long work.
pub(crate) fn ensure_writable_dir(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir)
        .with_context(|| format!("cannot create output folder {}", dir.display()))?;
    let probe = dir.join(format!(".lagvae-write-probe-{}", std::process::id()));
    std::fs::write(&probe, b"")
        .with_context(|| format!("output folder {} is not writable", dir.display()))?;
    let _ = std::fs::remove_file(probe);
    Ok(())
}

/// The binary local child processes (sweep trials) start: on Linux the
/// very file this process runs (`/proc/self/exe`), so rebuilding lagvae
/// while a long sweep runs does not change what its later trials run.
pub(crate) fn own_binary() -> Result<PathBuf> {
    let running = Path::new("/proc/self/exe");
    if running.exists() {
        return Ok(running.to_path_buf());
    }
    std::env::current_exe().context("locating the lagvae binary")
}

/// Every command's long help as Markdown: what docs/cli.md holds
/// (`lagvae cli-doc > docs/cli.md`; a test keeps it current).
fn cli_markdown() -> String {
    use clap::CommandFactory;
    let mut top = Cli::command().term_width(100);
    let mut md = String::from(
        "# Command line\n\nGenerated by `lagvae cli-doc > docs/cli.md` from the binary's own help;\n`tests/cli.rs` fails when it is stale.\n",
    );
    md.push_str(&format!(
        "\n## lagvae\n\n```text\n{}\n```\n",
        top.render_long_help().to_string().trim_end()
    ));
    let names: Vec<String> = top
        .get_subcommands()
        .filter(|c| !c.is_hide_set() && c.get_name() != "help")
        .map(|c| c.get_name().to_string())
        .collect();
    for name in names {
        let sub = top.find_subcommand_mut(&name).expect("listed above");
        let mut sub = sub.clone().bin_name(format!("lagvae {name}"));
        md.push_str(&format!(
            "\n## lagvae {name}\n\n```text\n{}\n```\n",
            sub.render_long_help().to_string().trim_end()
        ));
        let nested: Vec<String> = sub
            .get_subcommands()
            .filter(|c| !c.is_hide_set() && c.get_name() != "help")
            .map(|c| c.get_name().to_string())
            .collect();
        for n in nested {
            let mut c = sub
                .find_subcommand_mut(&n)
                .expect("listed above")
                .clone()
                .bin_name(format!("lagvae {name} {n}"));
            md.push_str(&format!(
                "\n### lagvae {name} {n}\n\n```text\n{}\n```\n",
                c.render_long_help().to_string().trim_end()
            ));
        }
    }
    md
}
