//! The run folder: where a training writes its config, metrics and
//! checkpoints, and where every later task reads them.
use super::config::Config;
use crate::error::Result;
use std::path::PathBuf;

/// The files of a run folder.
#[derive(Debug, Clone)]
pub struct RunDir {
    /// The folder.
    pub root: PathBuf,
}

impl RunDir {
    /// A run folder at `root`.
    pub fn new(root: impl Into<PathBuf>) -> Self {
        Self { root: root.into() }
    }
    /// The resolved config.
    pub fn config(&self) -> PathBuf {
        self.root.join("config.yaml")
    }
    /// JSON lines, one per step.
    pub fn metrics(&self) -> PathBuf {
        self.root.join("metrics.jsonl")
    }
    /// The checkpoint folder `name` (`latest`, `best`, `epoch-N`).
    pub fn checkpoint(&self, name: &str) -> PathBuf {
        self.root.join("checkpoints").join(name)
    }
    /// Latest checkpoint.
    pub fn latest(&self) -> PathBuf {
        self.checkpoint("latest")
    }
    /// The weights kept at the end of epoch `epoch` (`train.keep_every`),
    /// counted from 1 like the epochs a run reports.
    pub fn kept(&self, epoch: u64) -> PathBuf {
        self.checkpoint(&format!("epoch-{epoch}"))
    }
    /// Best checkpoint by the epoch-mean training loss.
    pub fn best(&self) -> PathBuf {
        self.checkpoint("best")
    }
    /// Where a command that reads a checkpoint writes: RUN/`stem` for the
    /// run's default checkpoint, RUN/`stem`-NAME for checkpoint NAME, so
    /// that two checkpoints' outputs sit side by side.
    pub fn output(&self, stem: &str, checkpoint: Option<&str>) -> PathBuf {
        match checkpoint {
            Some(name) => self.root.join(format!("{stem}-{name}")),
            None => self.root.join(stem),
        }
    }
    /// Loads the run's config.
    pub fn load_config(&self) -> Result<Config> {
        Config::load(&self.config(), &[])
    }
}

/// One optimiser step, as logged to metrics.jsonl.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StepLog {
    /// Optimiser step (0-based).
    pub step: u64,
    /// Epoch.
    pub epoch: u64,
    /// Batch within the epoch.
    pub batch: usize,
    /// Batches in this epoch.
    pub batches: usize,
    /// Total loss.
    pub loss: f64,
    /// Reconstruction / prediction term.
    pub recon: f64,
    /// KL term.
    pub kl: f64,
    /// Norm penalty (before lambda).
    pub norm_penalty: f64,
    /// Lambda used.
    pub lambda: f64,
    /// Learning rate.
    pub lr: f64,
    /// Training wall time so far, seconds.
    pub wall_s: f64,
}
