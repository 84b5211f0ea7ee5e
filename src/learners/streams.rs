//! Each system's random streams.
//!
//! System `i` owns [`N_STREAMS`] streams that are non-overlapping pieces of one
//! Xoshiro256++ sequence: stream `k` of system `i` starts `i` long jumps (2^192 draws) and
//! then `k` jumps (2^128 draws) after `rng::generator(seed)`. Stream 0 ([`STREAM_INIT`])
//! draws the initial weights, 1 the protocol's states, exploration coins and exploratory
//! actions, 2 the states and actions of the normalizing updates, 3 the reinforcement noise,
//! 4 `act`'s exploration. Each system's numbers therefore depend on the seed and its index
//! only, never on the number of systems, the chunking or the thread count; and a Q-learner
//! and an advantage learner with the same seed start from the same A/Q weights and see the
//! same states, coins, exploratory actions and noise. How many numbers each step takes from
//! a stream is the learner's (the paper's 1-D kernels and the n-dimensional ones differ).

use crate::error::ParamError;
use crate::memory;
use crate::rng::{self, Generator};

/// The number of random streams each system owns (see the module documentation).
pub(crate) const N_STREAMS: usize = 5;
pub(crate) const STREAM_INIT: usize = 0;
pub(crate) const STREAM_PROTOCOL: usize = 1;
pub(crate) const STREAM_NORMALIZE: usize = 2;
pub(crate) const STREAM_NOISE: usize = 3;
pub(crate) const STREAM_ACT: usize = 4;

/// The `N_STREAMS` generators of each of `n` systems (see the module documentation), or an
/// error naming `n_systems` when they cannot be allocated.
pub(crate) fn system_streams(
    seed: u64,
    n: usize,
) -> Result<Vec<[Generator; N_STREAMS]>, ParamError> {
    let mut out = memory::try_with_capacity("n_systems", n)?;
    let mut start = rng::generator(seed);
    out.extend((0..n).map(|_| {
        let mut g = start.clone();
        start.long_jump();
        std::array::from_fn(|_| {
            let s = g.clone();
            g.jump();
            s
        })
    }));
    Ok(out)
}

/// The generators of every system as bytes (N_STREAMS x 32 per system), for pickling, or an
/// error naming n_systems when they cannot be allocated.
pub(crate) fn streams_to_bytes(streams: &[[Generator; N_STREAMS]]) -> Result<Vec<u8>, ParamError> {
    let n = streams.len();
    let mut out = memory::try_buffer("n_systems", n, n.saturating_mul(N_STREAMS * 32))?;
    out.extend(streams.iter().flat_map(|s| s.iter().flat_map(rng::state)));
    Ok(out)
}

/// Sets `streams` from [`streams_to_bytes`]' bytes of as many systems, in place (a
/// restore allocates nothing), or returns false, changing nothing, if the length differs.
pub(crate) fn streams_from_bytes(streams: &mut [[Generator; N_STREAMS]], bytes: &[u8]) -> bool {
    if Some(bytes.len()) != streams.len().checked_mul(N_STREAMS * 32) {
        return false;
    }
    for (s, sys) in streams.iter_mut().zip(bytes.chunks_exact(N_STREAMS * 32)) {
        *s = std::array::from_fn(|k| {
            let mut st = [0u8; 32];
            st.copy_from_slice(&sys[k * 32..(k + 1) * 32]);
            rng::from_state(st)
        });
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_do_not_depend_on_the_number_of_systems() {
        let a = system_streams(9, 3).unwrap();
        let b = system_streams(9, 7).unwrap();
        for i in 0..3 {
            for k in 0..N_STREAMS {
                assert_eq!(rng::state(&a[i][k]), rng::state(&b[i][k]));
            }
        }
        assert_ne!(rng::state(&a[0][0]), rng::state(&a[0][1]));
        assert_ne!(rng::state(&a[0][0]), rng::state(&a[1][0]));
    }
}
