//! The learners: Baird's advantage updating (1994, eq. 10-14) and Q-learning (eq. 7),
//! batched over `n_systems` independent learners side by side, on linear quadratic systems.
//!
//! The names are the paper's (notes sections 4 and 5): V(x) the value, A(x, u) the
//! advantage and A_ref(x) = max_u A(x, u) its reference (eq. 10), Q(x, u) Q-learning's
//! function; the learning update 11 (14 in continuous time, dt = 0) with rate alpha, the
//! value update 12 with rate beta, the normalizing update 13 with rate omega, Q-learning's
//! update 7; the protocol of the paper's experiment (a uniform state, an exploratory or
//! greedy action, one update, per time step); the criterion, the mean over the systems of
//! the learned gain's error, k_hat = w3 / (2 w4) against k1 (||K_hat - K||_F in n
//! dimensions).
//!
//! One family, from the general to the particular, each module using only those listed
//! before it:
//! - [`reading`]: the two readings of the greedy action (notes section 5);
//! - [`checks`]: the parameters' checks and the divergence check of the weights;
//! - [`streams`]: each system's random streams;
//! - [`batch`]: a batch of systems (weights, diverged flags, streams, step count), its
//!   initial draw and its saved state, the same contract for every learner;
//! - [`threads`]: how one `learn` shares its systems among threads;
//! - [`stopping`]: the shared driver of `learn`: why a run stops and the block driver;
//! - [`linear_quadratic`]: the learners of any `LinearQuadratic` system (n states, m
//!   actions), with a scalar kernel and a SIMD column kernel for small n and m;
//! - [`paper`]: the paper's 1-D learners, the 1 x 1 specialization with hand-tuned SIMD
//!   kernels.

pub mod batch;
pub mod checks;
pub mod linear_quadratic;
pub mod paper;
pub mod reading;
pub mod stopping;
pub mod streams;
pub mod threads;

pub use batch::{Batched, INIT_RANGE, SavedState};
pub use paper::{AdvantageConfig, AdvantageUpdating, PaperLearner, QLearning, QLearningConfig};
pub use reading::Reading;
pub use stopping::Stop;
pub use threads::Threads;

/// `rng::lanes`' tests take their streams from here.
#[cfg(test)]
pub(crate) use streams::system_streams;
