//! Fused CPU operations for burn's flex backend, each a custom op with a
//! hand-written backward: the model's parts call them on flex and burn's
//! generic ops elsewhere. [`flex_data`] reads and builds flex tensors,
//! [`gemm`] is the one wrapper over the `gemm` crate.
pub mod activation;
pub mod conv;
pub mod flex_data;
pub mod gemm;
pub mod linear;
pub mod spatial;
pub mod translate;
