//! advantage-updating: Baird's advantage updating (1994) and Q-learning on the paper's
//! linear quadratic regulator, as plain Rust. The Python bindings live in `python` alone.

pub mod batch;
pub mod env;
pub mod general_learners;
pub(crate) mod lanes;
pub mod learners;
pub mod linear_quadratic;
pub mod lq_env;
pub mod lqr;
pub mod memory;
pub mod rng;
pub mod vector_env;
pub mod ziggurat;

#[cfg(feature = "python")]
mod python;
