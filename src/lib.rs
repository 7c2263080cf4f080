//! lagvae: learning interpretable Lagrangian dynamics from images, for
//! prediction and control (a reproduction of Zhong & Leonard, NeurIPS 2020).
//!
//! The modules follow the method: [`system`] and [`physics`] describe the three
//! systems, [`sim`] simulates and renders them, [`data`] turns them into data
//! sets, [`model`] holds the caVAE's parts, [`train`], [`eval`] and
//! [`predict`] use it, and [`sweep`] runs grids of configs.
pub mod bench;
pub mod charts;
pub mod checkpoint;
pub mod config;
pub mod control;
pub mod data;
pub mod error;
pub mod eval;
pub mod figures;
pub mod host;
pub mod malloc;
pub mod model;
pub mod paper;
pub mod physics;
pub mod plots;
pub mod predict;
pub mod reproduce;
pub mod rerun_log;
pub mod sim;
pub mod sweep;
pub mod system;
pub mod train;

pub use error::{Error, Result};
