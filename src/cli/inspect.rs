//! `lagvae inspect`.
use anyhow::Result;
use clap::Args;
use lagvae::data::{self};
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct InspectArgs {
    /// A train.safetensors or test.safetensors file.
    file: PathBuf,
}

pub fn inspect(a: InspectArgs) -> Result<()> {
    let ds = data::load_dataset(&a.file)?;
    let out = serde_json::json!({
        "system": ds.spec().name,
        "split": ds.meta.split,
        "seed": ds.meta.seed,
        "dt": ds.meta.dt,
        "generator": ds.meta.generator,
        "mjcf_sha256": ds.meta.mjcf_sha256,
        "images": ds.images_shape(),
        "states": ds.states_shape(),
        "controls": ds.controls.chunks(ds.spec().control_dim()).collect::<Vec<_>>(),
        "state_layout": ds.spec().state_names(),
    });
    say!("{}", serde_json::to_string_pretty(&out)?);
    Ok(())
}
