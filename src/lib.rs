//! advantage-updating: Baird's advantage updating (1994) and Q-learning on linear quadratic
//! systems, the paper's one-dimensional regulator first among them, as plain Rust.
//!
//! The modules build on each other downwards: `systems` (the family of linear quadratic
//! systems and their exact solutions; the paper's is the 1 x 1 one, in closed form) is used
//! by `envs` (episodes of a system) and `learners` (batched learners of a system); `rng`,
//! `memory` and `error` serve them all. The Python bindings live in `python` alone.

pub mod envs;
pub mod error;
pub mod learners;
pub mod memory;
pub mod rng;
pub mod systems;

#[cfg(feature = "python")]
mod python;
