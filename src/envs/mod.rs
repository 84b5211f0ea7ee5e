//! Episodes of a linear quadratic system as gymnasium environments, single and vector,
//! for the paper's 1 x 1 system and the general n x m one alike.
//!
//! The conventions, the same for every environment:
//!
//! - An action is clipped to the box [-1, 1]^m (as in the paper); a step is the system's
//!   exact step, its reward the exact discounted reward of the step plus Gaussian noise of
//!   std `reward_noise_std`. One normal draw is made per step whatever the std, so that
//!   noisy and noise-free runs with one seed share their initial states.
//! - An episode starts from a uniform draw of every coordinate in the initial range (or
//!   from a given state, which still consumes the draws), is truncated after a fixed
//!   physical time (`episode_time`, in steps [`episode::steps_for_time`]) or step count,
//!   and terminates when a coordinate leaves [-x_bound, x_bound]. The default bound is the
//!   largest state reachable within an episode, so that a time-limited episode never
//!   leaves its observation box. Observations are float32, clipped to that box.
//! - Every environment's randomness comes from its own Xoshiro256++ stream, seeded by
//!   `reset`, so that N of them stepped in one batch (seeded s, s + 1, ...) reproduce N
//!   separate environments number for number.
//! - A batch applies gymnasium's autoreset rules, for the three modes of
//!   `gymnasium.vector.AutoresetMode`, exactly as `SyncVectorEnv` applies them:
//!   - `NextStep`: a step that ends an episode returns its last state; the next step
//!     resets that environment instead of stepping it (its action is ignored, its reward
//!     is 0 and its flags are false).
//!   - `SameStep`: a step that ends an episode resets the environment at once, returns the
//!     initial state of the new episode and keeps the last state as the "final" one.
//!   - `Disabled`: the caller resets finished environments itself (a masked reset);
//!     stepping a finished environment is an error.
//! - A restored state (unpickling) is checked to be one the environment could have
//!   reached; a refused call or restore changes nothing.
//!
//! The modules build downwards: [`episode`] (the state machine of one episode, generic
//! over the system), [`systems`] (what the paper's system and a general one bring to it),
//! [`vector`] (the batch: its rules, errors, saved state and checks, and the batch that
//! steps episodes one after the other), [`paper_vector`] (the paper's 1-D batch, a
//! hand-tuned SIMD and threaded kernel on the same rules).

pub mod episode;
pub mod paper_vector;
pub mod systems;
pub mod vector;

pub use episode::{Env, Episode, EpisodeConfig, EpisodeSystem, Step};
pub use paper_vector::PaperVectorEnv;
pub use vector::{AutoresetMode, Status, StepOutput, VectorEnv, VectorEnvError, VectorEnvState};
