//! The run layer, below every task: the config ([`config`]), the run folder
//! ([`dir`]), checkpoints ([`checkpoint`]), devices ([`device`]) and loading
//! data and models ([`load`]).
pub mod checkpoint;
pub mod config;
pub mod device;
pub mod dir;
pub mod load;

pub use config::Config;
pub use device::{eval_device, training_device, DeviceChoice};
pub use dir::{RunDir, StepLog};
pub use load::{load_model, load_model_at, load_split, load_split_or_generate, new_model};
