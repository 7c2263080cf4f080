//! Checkpoints: the model, the optimiser state and the training position,
//! written into a fresh folder that then replaces the old one by renames, so
//! a checkpoint is whole or absent, never half-written.
use crate::error::{Error, Result};
use crate::model::CaVae;
use burn::module::Module;
use burn::optim::ModuleOptimizer;
use std::path::{Path, PathBuf};

/// Where training stands (kept next to the weights).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TrainState {
    /// Epoch to run next.
    pub epoch: u64,
    /// Optimiser steps done.
    pub step: u64,
    /// Best epoch-mean training loss so far (the paper's monitor).
    #[serde(with = "exact_f64")]
    pub best_loss: f64,
    /// Epoch that reached it.
    pub best_epoch: Option<u64>,
    /// Training wall time so far, seconds.
    pub elapsed_s: f64,
    /// The machines that trained it ([`crate::platform::host::describe`]), in order:
    /// one, unless it was resumed elsewhere. Empty in checkpoints from
    /// before it was kept.
    #[serde(default)]
    pub machines: Vec<String>,
    /// Batches of `epoch` already done: 0 at an epoch's end, more in a
    /// checkpoint written inside an epoch (`train.checkpoint_minutes`).
    #[serde(default)]
    pub batch: u64,
    /// The sum of those batches' losses, so that the epoch's mean (the best
    /// checkpoint's monitor) comes out as without the interruption.
    #[serde(default, with = "exact_f64")]
    pub epoch_loss_sum: f64,
}

/// An f64 kept exactly: written as Rust's shortest round-trip text (which
/// also has `inf`, where JSON has no number), read back with Rust's
/// correctly rounded parser, because serde_json's default float parsing can
/// be one unit in the last place off and a resumed run must retrace an
/// uninterrupted one bit for bit. Plain JSON numbers (older checkpoints)
/// still read.
mod exact_f64 {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&format!("{v:?}"))
    }

    #[derive(Deserialize)]
    #[serde(untagged)]
    enum Either {
        Number(f64),
        Text(String),
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        match Either::deserialize(d)? {
            Either::Number(v) => Ok(v),
            Either::Text(t) => t
                .parse()
                .map_err(|_| serde::de::Error::custom(format!("'{t}' is not a number"))),
        }
    }
}

impl Default for TrainState {
    fn default() -> Self {
        Self {
            epoch: 0,
            step: 0,
            best_loss: f64::INFINITY,
            best_epoch: None,
            elapsed_s: 0.0,
            machines: Vec::new(),
            batch: 0,
            epoch_loss_sum: 0.0,
        }
    }
}

const MODEL: &str = "model.bpk";
const OPTIM: &str = "optim.bpk";
const STATE: &str = "state.json";

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> Error + '_ {
    move |e| Error::io(path, e)
}

fn record_err(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::invalid(path.display().to_string(), format!("checkpoint: {e}"))
}

/// Writes a checkpoint to `dir` (e.g. RUN/checkpoints/latest) atomically.
pub fn save(
    dir: &Path,
    model: &CaVae,
    optim: Option<&ModuleOptimizer>,
    state: &TrainState,
) -> Result<()> {
    let parent = dir.parent().unwrap_or(Path::new("."));
    std::fs::create_dir_all(parent).map_err(io(parent))?;
    let name = dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = parent.join(format!(".{name}.tmp-{}", std::process::id()));
    let old = parent.join(format!(".{name}.old-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp).map_err(io(&tmp))?;
    let written = (|| -> Result<()> {
        model
            .clone()
            .save_file(tmp.join(MODEL))
            .map_err(|e| record_err(&tmp, e))?;
        if let Some(o) = optim {
            o.save(tmp.join(OPTIM)).map_err(|e| record_err(&tmp, e))?;
        }
        let json = serde_json::to_vec_pretty(state).expect("state serialises");
        std::fs::write(tmp.join(STATE), json).map_err(io(&tmp))?;
        Ok(())
    })();
    if let Err(e) = written {
        let _ = std::fs::remove_dir_all(&tmp);
        return Err(e);
    }
    if dir.exists() {
        std::fs::rename(dir, &old).map_err(io(dir))?;
    }
    std::fs::rename(&tmp, dir).map_err(io(dir))?;
    let _ = std::fs::remove_dir_all(&old);
    Ok(())
}

/// The checkpoint folder to read: `dir`, or the previous one left by a save
/// interrupted between its two renames.
fn readable(dir: &Path) -> Option<PathBuf> {
    if dir.join(STATE).exists() {
        return Some(dir.to_path_buf());
    }
    let parent = dir.parent()?;
    let name = dir.file_name()?.to_string_lossy().into_owned();
    std::fs::read_dir(parent)
        .ok()?
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .find(|p| {
            p.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with(&format!(".{name}.old-")))
                && p.join(STATE).exists()
        })
}

/// Whether a checkpoint can be read from `dir`.
pub fn exists(dir: &Path) -> bool {
    readable(dir).is_some()
}

/// Reads only the training position of a checkpoint.
pub fn load_state(dir: &Path) -> Result<TrainState> {
    let dir = readable(dir)
        .ok_or_else(|| Error::invalid(dir.display().to_string(), "no checkpoint here"))?;
    serde_json::from_slice(&std::fs::read(dir.join(STATE)).map_err(io(&dir))?)
        .map_err(|e| record_err(&dir, e))
}

/// Loads a checkpoint into `model` (and `optim` when given).
pub fn load(
    dir: &Path,
    model: CaVae,
    optim: Option<ModuleOptimizer>,
) -> Result<(CaVae, Option<ModuleOptimizer>, TrainState)> {
    let dir = readable(dir)
        .ok_or_else(|| Error::invalid(dir.display().to_string(), "no checkpoint here"))?;
    let state: TrainState =
        serde_json::from_slice(&std::fs::read(dir.join(STATE)).map_err(io(&dir))?)
            .map_err(|e| record_err(&dir, e))?;
    let model = model
        .try_load_file(dir.join(MODEL))
        .map_err(|e| record_err(&dir.join(MODEL), e))?;
    let optim = match optim {
        Some(o) => Some(
            o.load(dir.join(OPTIM))
                .map_err(|e| record_err(&dir.join(OPTIM), e))?,
        ),
        None => None,
    };
    Ok((model, optim, state))
}

#[cfg(test)]
mod tests {
    use super::TrainState;

    #[test]
    fn training_state_round_trips_bit_for_bit_and_old_files_still_read() {
        // Values spread over the whole f64 range, where serde_json's default
        // parser is not always correctly rounded; and infinity, which JSON
        // numbers cannot hold (a checkpoint before the first epoch's end).
        let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
        for i in 0..20_000 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let v = f64::from_bits(x);
            if !v.is_finite() {
                continue;
            }
            let s = TrainState {
                best_loss: if i == 0 { f64::INFINITY } else { v.abs() },
                epoch_loss_sum: v,
                batch: 3,
                ..TrainState::default()
            };
            let back: TrainState =
                serde_json::from_str(&serde_json::to_string(&s).unwrap()).unwrap();
            assert_eq!(back.best_loss.to_bits(), s.best_loss.to_bits(), "{v:e}");
            assert_eq!(back.epoch_loss_sum.to_bits(), v.to_bits(), "{v:e}");
        }
        let old =
            r#"{"epoch": 4, "step": 40, "best_loss": 12.5, "best_epoch": 3, "elapsed_s": 1.0}"#;
        let s: TrainState = serde_json::from_str(old).unwrap();
        assert_eq!(
            (s.epoch, s.batch, s.best_loss, s.epoch_loss_sum),
            (4, 0, 12.5, 0.0)
        );
        let bad =
            r#"{"epoch": 4, "step": 40, "best_loss": "twelve", "best_epoch": 3, "elapsed_s": 1.0}"#;
        let e = serde_json::from_str::<TrainState>(bad)
            .unwrap_err()
            .to_string();
        assert!(e.contains("'twelve' is not a number"), "{e}");
    }
}
