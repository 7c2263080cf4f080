//! MuJoCo simulation of a system, its EGL renders (flat or shaded), and its
//! true M, V and g read off MuJoCo.
pub mod mujoco;
pub mod render;
pub mod truth;

pub use self::mujoco::Simulator;
pub use self::render::FrameRenderer;
