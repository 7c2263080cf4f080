//! `lagvae` binary: parse arguments, run, and turn any error into one line on
//! stderr with exit code 2.
mod cli;

use clap::Parser;

fn main() {
    // Before the first large buffer exists (see the module's note).
    match lagvae::platform::malloc::Mode::from_env() {
        Ok(mode) => {
            lagvae::platform::malloc::apply(mode);
        }
        Err(e) => fail(e),
    }
    // Mesa's llvmpipe spawns its own raster threads per context; our workers
    // already use every core, and measured single-context speed is best with
    // none (docs/performance.md). Set before any thread or EGL context exists.
    if std::env::var_os("LP_NUM_THREADS").is_none() {
        std::env::set_var("LP_NUM_THREADS", "0");
    }
    let cli = cli::Cli::parse();
    if let Err(e) = cli.run() {
        fail(e);
    }
}

/// Prints `e` (with its causes) as one `error:` line on stderr and exits
/// with code 2.
fn fail(e: impl std::fmt::Display) -> ! {
    let msg = format!("{e:#}").replace('\n', " ");
    eprintln!("error: {msg}");
    std::process::exit(2);
}
