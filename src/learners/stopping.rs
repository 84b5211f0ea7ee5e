//! The shared driver of `learn`: why a run stops ([`Stop`], decided once for every learner
//! by [`Stop::after_step`]), and the block-by-block driver of the paper's 1-D kernels
//! ([`run`]), which watches the criterion over a whole chunk and reruns up to the stopping
//! step.

use std::ops::Range;

use super::batch::Batched;
use crate::rng::lanes::BLOCK;

/// Why `learn` stopped before its step budget.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stop {
    /// The mean |k_hat - k1| fell below the tolerance.
    Learned,
    /// A system diverged, so the criterion can no longer be met.
    Diverged,
}

impl Stop {
    /// The stopping rule of every learner, checked after each time step when `learn` has a
    /// tolerance: [`Stop::Diverged`] if some system has diverged (the criterion can then
    /// never be met), else [`Stop::Learned`] if the mean error `error_sum / count` over the
    /// `count` systems counted is below `tol`, else none.
    #[inline]
    pub fn after_step(diverged: bool, error_sum: f64, count: usize, tol: f64) -> Option<Stop> {
        if diverged {
            Some(Stop::Diverged)
        } else if count > 0 && error_sum / (count as f64) < tol {
            Some(Stop::Learned)
        } else {
            None
        }
    }
}

/// What a kernel reports about one chunk when a stopping criterion is watched.
pub(crate) struct Watch {
    /// err[s]: the sum over non-diverged systems of |k_hat - k1| after step s of the chunk,
    /// block by block in system order ([`block_error_sum`]).
    pub err: Vec<f64>,
    /// The first step of the chunk at which some system diverged.
    pub first_divergence: usize,
}

/// A batch of learners that the shared `learn` driver can run.
pub(crate) trait Kernel<const K: usize>: Batched<K> + Clone {
    /// Runs `steps` time steps of the paper's protocol for the systems in `range`, adding to
    /// `watch` if given.
    fn run_block(&mut self, range: Range<usize>, steps: usize, watch: Option<&mut Watch>);
}

/// Runs up to `steps` protocol time steps for every system. With `tol`, checks after every
/// time step whether a system has diverged or the mean |k_hat - k1| is below `tol` and stops
/// right after that step. Returns the steps run and why it stopped early, if it did.
///
/// The result does not depend on how a run is cut into calls: systems are independent,
/// and the criterion's sum runs over the systems in index order whatever the blocking.
pub(crate) fn run<const W: usize, L: Kernel<W>>(
    k: &mut L,
    steps: u64,
    tol: Option<f64>,
) -> (u64, Option<Stop>) {
    let n = k.n_systems();
    let blocks = |k: &mut L, steps: usize, mut watch: Option<&mut Watch>| {
        let mut lo = 0;
        while lo < n {
            let hi = (lo + BLOCK).min(n);
            k.run_block(lo..hi, steps, watch.as_deref_mut());
            lo = hi;
        }
    };
    let Some(tol) = tol else {
        blocks(k, steps as usize, None);
        k.batch_mut().add_steps(steps);
        return (steps, None);
    };
    if k.batch().any_diverged() {
        return (0, Some(Stop::Diverged));
    }
    let start = k.clone();
    let len = steps as usize;
    let mut watch = Watch {
        err: vec![0.0; len],
        first_divergence: usize::MAX,
    };
    blocks(k, len, Some(&mut watch));
    // Every system counts: none had diverged before the chunk, and none has before
    // `first_divergence`.
    let stop = (0..len).find_map(|s| {
        Stop::after_step(watch.first_divergence <= s, watch.err[s], n, tol).map(|why| (s, why))
    });
    match stop {
        None => {
            k.batch_mut().add_steps(steps);
            (steps, None)
        }
        Some((s, why)) => {
            // Rerun from the chunk's start to exactly the stopping step.
            *k = start;
            blocks(k, s + 1, None);
            k.batch_mut().add_steps(s as u64 + 1);
            (s as u64 + 1, Some(why))
        }
    }
}
