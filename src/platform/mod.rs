//! What the code needs to know about the machine it runs on: its CPU and
//! cores ([`host`]) and the allocator's arenas ([`malloc`]).
pub mod host;
pub mod malloc;
