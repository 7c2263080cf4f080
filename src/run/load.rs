//! Loading what a task needs from a config or a run folder: the data
//! splits, a new model, a trained one.
use super::checkpoint;
use super::config::Config;
use super::dir::RunDir;
use crate::data::{load_dataset, DataSet};
use crate::error::{Error, Result};
use crate::model::CaVae;
use burn::tensor::Device;

/// The data folder's train or test split, checked against the config.
pub fn load_split(cfg: &Config, split: &str) -> Result<DataSet> {
    let path = cfg.data.join(format!("{split}.safetensors"));
    if !cfg.data.is_dir() {
        return Err(Error::invalid(
            "data",
            format!(
                "data folder {} does not exist (make it with `lagvae generate --system {} --out {}`)",
                cfg.data.display(),
                cfg.system,
                cfg.data.display()
            ),
        ));
    }
    let ds = load_dataset(&path)?;
    if ds.system != cfg.system {
        return Err(Error::invalid(
            "data",
            format!(
                "{} holds {} data, the config trains {}",
                path.display(),
                ds.system,
                cfg.system
            ),
        ));
    }
    if ds.n_frames < cfg.train.t_pred + 1 {
        return Err(Error::invalid(
            "train.t_pred",
            format!(
                "{} frames per trajectory cannot hold windows of {}",
                ds.n_frames,
                cfg.train.t_pred + 1
            ),
        ));
    }
    Ok(ds)
}

/// Like [`load_split`], but first generates the paper's default data set
/// (seed 0) into the config's data folder when that folder does not exist:
/// evaluating a pretrained model needs no separate step. Training never does
/// this; it wants the data it was told to use.
pub fn load_split_or_generate(cfg: &Config, split: &str) -> Result<DataSet> {
    if !cfg.data.exists() {
        let kind = cfg.system;
        eprintln!(
            "data folder {} is missing: generating the default {kind} data set there (lagvae generate --system {kind} --out {})",
            cfg.data.display(),
            cfg.data.display()
        );
        let opts = crate::data::GenerateOptions::paper(kind);
        let g = crate::data::generate(&opts, &|_| {})?;
        std::fs::create_dir_all(&cfg.data).map_err(|e| Error::io(&cfg.data, e))?;
        let (tr, te) = (
            cfg.data.join("train.safetensors"),
            cfg.data.join("test.safetensors"),
        );
        crate::data::save_datasets(&[(&tr, &g.train), (&te, &g.test)])?;
    }
    load_split(cfg, split)
}

/// A new model for the config's system, its weights drawn from a generator
/// seeded by `train.seed` (so the same config gives the same model, in any
/// process and whatever ran before it).
pub fn new_model(cfg: &Config, device: &Device) -> Result<CaVae> {
    let mut rng = crate::model::init::InitRng::seeded(cfg.train.seed);
    CaVae::new(&cfg.model, cfg.system, &mut rng, device)
}

/// Loads the run's best checkpoint (or its latest) on `device`.
pub fn load_model(run: &RunDir, device: &Device) -> Result<(Config, CaVae, String)> {
    load_model_at(run, None, device)
}

/// Loads the checkpoint `name` of the run (a folder of RUN/checkpoints:
/// `best`, `latest`, `epoch-N`), or with None its best (else its latest).
pub fn load_model_at(
    run: &RunDir,
    name: Option<&str>,
    device: &Device,
) -> Result<(Config, CaVae, String)> {
    let cfg = run.load_config()?;
    let dir = match name {
        Some(n) => run.checkpoint(n),
        None if checkpoint::exists(&run.best()) => run.best(),
        None => run.latest(),
    };
    if !checkpoint::exists(&dir) {
        return Err(match name {
            Some(_) => Error::invalid(
                "--checkpoint",
                format!("{}: no checkpoint here", dir.display()),
            ),
            None => Error::invalid(
                run.root.display().to_string(),
                "no checkpoint in this run folder (train it first)",
            ),
        });
    }
    let model = new_model(&cfg, device)?;
    let (model, _, _) = checkpoint::load(&dir, model, None)?;
    Ok((cfg, model, dir.display().to_string()))
}
