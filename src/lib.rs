//! lagvae: learning interpretable Lagrangian dynamics from images, for
//! prediction and control (a reproduction of Zhong & Leonard, NeurIPS 2020).
//!
//! The modules are the pipeline, bottom to top; each uses only the ones
//! above it in this list (`tests/layers.rs` checks it):
//!
//! - [`error`], [`files`] (atomic writes), [`platform`] (host facts, the
//!   allocator): infrastructure.
//! - [`system`] (the three systems' tables) and [`physics`] (their
//!   closed-form dynamics).
//! - [`sim`]: MuJoCo simulation and off-screen rendering.
//! - [`data`]: rendered data sets, their files and training windows.
//! - [`model`]: the caVAE's parts (encoder, Lagrangian, integrator,
//!   decoder) and the fused CPU kernels they run on.
//! - [`run`]: configs, run folders, checkpoints, devices, loading data and
//!   models, the layer every task stands on.
//! - [`viz`]: frames, plots and rerun logging.
//! - the tasks: [`train`], [`eval`], [`predict`], [`control`], [`bench`].
//! - [`paper`]: the paper's numbers and figures, built from the tasks.
//! - [`sweep`] (grids of configs, local or Slurm) and [`reproduce`] (the
//!   paper's tables and figures in one command) on top.
pub mod error;
pub mod files;
pub mod platform;

pub mod physics;
pub mod system;

pub mod data;
pub mod sim;

pub mod model;

pub mod run;

pub mod viz;

pub mod bench;
pub mod control;
pub mod eval;
pub mod predict;
pub mod train;

pub mod paper;
pub mod viewer;

pub mod reproduce;
pub mod sweep;

pub use error::{Error, Result};
