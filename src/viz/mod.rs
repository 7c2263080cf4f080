//! Drawing primitives the tasks write their pictures with: frame grids and
//! GIFs ([`frames`]) and line charts ([`plots`]).
pub mod frames;
pub mod plots;
