//! The library's error type: every failure names what the user got wrong or
//! what the machine could not do, so the CLI can print it on one line.
use std::path::PathBuf;

/// Anything that can go wrong in lagvae's library code.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A system that is neither built in nor a folder.
    #[error("unknown system '{0}' (expected pendulum, cartpole, acrobot, a folder under systems/ or the path of a folder with a system.yaml)")]
    UnknownSystem(String),
    /// A command-line or config value that is out of its domain.
    #[error("invalid {what}: {why}")]
    Invalid {
        /// Which value (flag, key or field).
        what: String,
        /// Why it was refused.
        why: String,
    },
    /// A config file (or override) that does not parse or validate.
    #[error("{path}: {why}")]
    Config {
        /// The file, or `--set`.
        path: String,
        /// What is wrong, with line and key where known.
        why: String,
    },
    /// MuJoCo refused a model or produced a non-finite state.
    #[error("MuJoCo: {0}")]
    Mujoco(String),
    /// The off-screen renderer could not be created or failed to draw.
    #[error("rendering: {0}")]
    Render(String),
    /// A file could not be read or written.
    // The OS error is shown in the message, not chained as a source, so a
    // printed error chain does not repeat it.
    #[error("{path}: {err}")]
    Io {
        /// The file or folder concerned.
        path: PathBuf,
        /// The operating-system error.
        err: std::io::Error,
    },
    /// A data set file exists but is not what lagvae wrote.
    #[error("{path}: not a valid lagvae data set: {why}")]
    BadDataSet {
        /// The file concerned.
        path: PathBuf,
        /// What is wrong with it.
        why: String,
    },
}

/// Result with the library's error type.
pub type Result<T> = std::result::Result<T, Error>;

impl Error {
    /// Shorthand for [`Error::Invalid`].
    pub fn invalid(what: impl Into<String>, why: impl Into<String>) -> Self {
        Error::Invalid {
            what: what.into(),
            why: why.into(),
        }
    }

    /// Shorthand for [`Error::Io`].
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            err: source,
        }
    }
}
