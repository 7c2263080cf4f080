//! `lagvae bench`.
use super::system;
use anyhow::Result;
use clap::{Args, Subcommand};

#[derive(Debug, Args)]
pub struct BenchArgs {
    #[command(subcommand)]
    what: BenchWhat,
}

#[derive(Debug, Subcommand)]
enum BenchWhat {
    /// Time the full training step (forward, backward, Adam) of a variant.
    TrainStep {
        /// pendulum, cartpole, acrobot, a folder under systems/ or the path of a system folder (docs/systems.md).
        #[arg(long, default_value = "pendulum")]
        system: String,
        /// The variant: configs/<system>/<variant>.yaml or configs/variants/<variant>.yaml.
        #[arg(long, default_value = "cavae")]
        variant: String,
        /// Windows per batch.
        #[arg(long, default_value_t = 512)]
        batch: usize,
        /// Timed steps.
        #[arg(long, default_value_t = 30)]
        steps: usize,
        /// Untimed steps first.
        #[arg(long, default_value_t = 5)]
        warmup: usize,
        /// Compute threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// Override a config value, KEY=VALUE (repeatable), e.g.
        /// --set model.conv=burn.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        sets: Vec<String>,
        /// Where the step computes: cpu or gpu (sets train.device).
        #[arg(long, default_value = "cpu", value_name = "DEVICE")]
        device: lagvae::run::DeviceChoice,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// Time the PAIG U-Net's convolutions (forward, input and weight
    /// gradient), ours against burn-flex's, on the two frames of a batch.
    Conv {
        /// pendulum, cartpole, acrobot, or a system folder (its frame size and PAIG widths).
        #[arg(long, default_value = "acrobot")]
        system: String,
        /// Windows per batch (the U-Net sees two frames of each).
        #[arg(long, default_value_t = 256)]
        batch: usize,
        /// Timed runs of each pass (the median is kept).
        #[arg(long, default_value_t = 5)]
        reps: usize,
        /// Compute threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
}

/// A benchmark's thread count (all cores by default), given to burn's
/// thread pool, which reads it when it first starts.
fn bench_threads(threads: Option<usize>) -> usize {
    let threads = threads.unwrap_or_else(lagvae::data::generate::default_workers);
    std::env::set_var("RAYON_NUM_THREADS", threads.to_string());
    threads
}

pub fn bench(a: BenchArgs) -> Result<()> {
    match a.what {
        BenchWhat::TrainStep {
            system: s,
            variant,
            batch,
            steps,
            warmup,
            threads,
            mut sets,
            device,
            json,
        } => {
            let kind = system(&s)?;
            let threads = bench_threads(threads);
            sets.push(format!("train.device={device}"));
            let t =
                lagvae::bench::train_step(kind, &variant, &sets, batch, steps, warmup, threads)?;
            if json {
                say!("{}", serde_json::to_string(&t)?);
            } else {
                say!(
                    "{} {} train step on {}, batch {}, {} threads: median {:.1} ms (min {:.1}, max {:.1}) over {} steps",
                    t.system, t.variant, t.device, t.batch, t.threads, t.median_ms, t.min_ms, t.max_ms, t.steps
                );
                say!(
                    "{:.2} GFLOP a step (products, forward + backward): {:.1} GFLOP/s, {:.1} % of the {:.1} GFLOP/s f32 matmul peak of these threads",
                    t.flops as f64 / 1e9,
                    t.gflops,
                    100.0 * t.fraction_of_peak,
                    t.peak_gflops
                );
            }
            Ok(())
        }
        BenchWhat::Conv {
            system: s,
            batch,
            reps,
            threads,
            json,
        } => {
            let kind = system(&s)?;
            let threads = bench_threads(threads);
            let (rows, peak) = lagvae::bench::with_peak(|| lagvae::bench::conv(kind, batch, reps))?;
            if json {
                say!(
                    "{}",
                    serde_json::json!({
                        "system": kind.name(), "batch": batch, "threads": threads,
                        "reps": reps, "peak_gflops": peak, "layers": rows,
                    })
                );
            } else {
                say!("layer\t[n, c_in, c_out, h, w, k]\tGFLOP/s ours (fwd, dx, dW)\tburn's (fwd, dx, dW)");
                for r in &rows {
                    let g = |v: [f64; 3]| format!("{:.1}, {:.1}, {:.1}", v[0], v[1], v[2]);
                    say!(
                        "{}\t{:?}\t{}\t{}",
                        r.layer,
                        r.shape,
                        g(r.ours_gflops),
                        g(r.burn_gflops)
                    );
                }
                say!("f32 matmul peak of these threads: {peak:.1} GFLOP/s");
            }
            Ok(())
        }
    }
}
