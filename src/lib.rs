//! lagvae: learning interpretable Lagrangian dynamics from images, for
//! prediction and control (a reproduction of Zhong & Leonard, NeurIPS 2020).
//!
//! The modules follow the method: [`system`] and [`physics`] describe the three
//! systems, [`sim`] simulates and renders them, [`data`] turns them into data
//! sets.
pub mod data;
pub mod error;
pub mod figures;
pub mod physics;
pub mod sim;
pub mod system;

pub use error::{Error, Result};
