//! Data sets: generating rendered trajectories and storing them as safetensors.
pub mod generate;
pub mod store;
pub mod windows;

pub use generate::{generate, true_frames, GenerateOptions, Generated};
pub use store::{load_dataset, save_dataset, save_datasets, DataMeta, DataSet};
