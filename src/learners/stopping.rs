//! The shared driver of `learn`: why a run stops ([`Stop`], decided once for every learner
//! by [`Stop::after_step`]), and the block-by-block driver of the paper's 1-D kernels
//! ([`run`]), which watches the criterion over a whole chunk and reruns up to the stopping
//! step, on one thread or several (`super::threads`).

use super::batch::{Batched, Split};
use super::threads::{Threads, each_block, on_threads};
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

/// What a kernel reports about one block's run when a stopping criterion is watched.
pub(crate) struct Watch<'a> {
    /// err[s]: the block's sum over its non-diverged systems of |k_hat - k1| after step s of
    /// the run, added to (`paper::block_error_sum`); [`run`] adds the blocks' sums in block
    /// order.
    pub err: &'a mut [f64],
    /// The first step of the run at which some system diverged.
    pub first_divergence: usize,
}

/// A batch of learners that the shared `learn` driver can run.
pub(crate) trait Kernel<const K: usize>: Batched<K> + Clone {
    /// What a block's run needs besides the batch's parts (the constants), copied out of
    /// the learner so that threads share it while they hold disjoint parts of the batch.
    type Blocks: RunBlock<K>;

    fn blocks(&self) -> Self::Blocks;
}

/// The kernel of one block of systems.
pub(crate) trait RunBlock<const K: usize>: Sync {
    /// Runs `steps` time steps of the paper's protocol for the systems of `part` (at most
    /// a block, starting at a multiple of BLOCK), adding to `watch` if given.
    fn run_block(&self, part: Split<'_, K>, steps: usize, watch: Option<&mut Watch<'_>>);
}

/// The most per-block sums (f64) a watched call keeps at once: longer calls are cut into
/// shorter ones, which changes nothing (see [`run`]).
const WATCHED_TERMS: usize = 1 << 20;

/// Runs up to `steps` protocol time steps for every system, on `threads` (see
/// [`Threads::count`]). With `tol`, checks after every time step whether a system has
/// diverged or the mean |k_hat - k1| is below `tol` and stops right after that step.
/// Returns the steps run and why it stopped early, if it did.
///
/// The result does not depend on how a run is cut into calls or threads: systems are
/// independent, and the criterion's sum after each step adds the blocks' sums in block
/// order on the calling thread, whichever thread ran each block.
pub(crate) fn run<const W: usize, L: Kernel<W>>(
    k: &mut L,
    steps: u64,
    tol: Option<f64>,
    threads: Threads,
) -> (u64, Option<Stop>) {
    let n = k.n_systems();
    let t = threads.count(n, (n as u64).saturating_mul(steps));
    let blocks = k.blocks();
    let unwatched = |k: &mut L, steps: usize| {
        on_threads(k.batch_mut().split_mut(), t, |_, part| {
            each_block(part, |_, b| blocks.run_block(b, steps, None))
        });
        k.batch_mut().add_steps(steps as u64);
    };
    let Some(tol) = tol else {
        unwatched(k, steps as usize);
        return (steps, None);
    };
    if k.batch().any_diverged() {
        return (0, Some(Stop::Diverged));
    }
    let per_call = (WATCHED_TERMS / n.div_ceil(BLOCK).max(1)).max(1) as u64;
    let mut done = 0;
    while done < steps {
        let len = (steps - done).min(per_call) as usize;
        let start = k.clone();
        let runs = on_threads(k.batch_mut().split_mut(), t, |_, part| {
            let mut err = vec![0.0; part.n_systems().div_ceil(BLOCK) * len];
            let mut first = usize::MAX;
            each_block(part, |i, b| {
                let mut watch = Watch {
                    err: &mut err[i * len..(i + 1) * len],
                    first_divergence: usize::MAX,
                };
                blocks.run_block(b, len, Some(&mut watch));
                first = first.min(watch.first_divergence);
            });
            (err, first)
        });
        let mut err = vec![0.0; len];
        let mut first_divergence = usize::MAX;
        for (blocks_err, first) in &runs {
            first_divergence = first_divergence.min(*first);
            for block in blocks_err.chunks_exact(len) {
                for (e, &b) in err.iter_mut().zip(block) {
                    *e += b;
                }
            }
        }
        // Every system counts: none had diverged before the call, and none has before
        // `first_divergence`.
        let stop = (0..len).find_map(|s| {
            Stop::after_step(first_divergence <= s, err[s], n, tol).map(|why| (s, why))
        });
        match stop {
            None => {
                k.batch_mut().add_steps(len as u64);
                done += len as u64;
            }
            Some((s, why)) => {
                // Rerun from the call's start to exactly the stopping step.
                *k = start;
                unwatched(k, s + 1);
                return (done + s as u64 + 1, Some(why));
            }
        }
    }
    (done, None)
}
