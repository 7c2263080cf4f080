//! MuJoCo simulation of the three systems and their flat-colour EGL renders.
pub mod mujoco;
pub mod render;
pub mod truth;

pub use self::mujoco::Simulator;
pub use self::render::FrameRenderer;
