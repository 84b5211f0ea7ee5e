//! How one `learn` shares its systems among threads: contiguous groups of whole blocks
//! (`lanes::BLOCK` systems), one group per thread, the first on the calling thread.
//!
//! Systems are independent and each has its own streams, so a system's numbers do not
//! depend on which thread runs it; what threads could change is only the order in which
//! the criterion's sums are added, and the drivers (`stopping::run` and the n-dimensional
//! learners' loops) add the threads' per-block (or per-system) terms in system order on
//! the calling thread, so that a run is the same bits for every thread count.

use std::num::NonZeroUsize;
use std::ops::Range;
use std::panic::AssertUnwindSafe;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Mutex, mpsc};

use super::batch::Split;
use crate::rng::lanes::BLOCK;

/// The most threads a `learn` may be asked for (more than any machine this runs on has
/// cores; a larger number is a mistake rather than a wish).
pub const MAX_THREADS: usize = 1024;

/// Work per call, in system-updates of the paper's 1-D kernel (about 3 ns each on one idle
/// core), below which [`Threads::Auto`] keeps to one thread: 2^20 updates, about 3 ms of
/// one core. Measured with `learn(steps, threads=2)` against `threads=1` on this 2-core
/// machine shared with other jobs (load average 9): starting and joining a thread cost
/// 0.2 to 0.7 ms per call there (14.8 us per call against 691 us at 128 systems and one
/// step; 723 against 945 us at 10,000 systems and 13 steps), and on an idle machine it
/// costs some 20 to 50 us; at 2^20 updates the start is then under 2% of the call, and
/// smaller calls gain too little to be worth the risk of a loaded machine.
pub const BREAK_EVEN_UPDATES: u64 = 1 << 20;

/// How many threads a `learn` uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Threads {
    /// Every core ([`std::thread::available_parallelism`]) when the call's work is at
    /// least [`BREAK_EVEN_UPDATES`], else one.
    #[default]
    Auto,
    /// Exactly this many (at most one per block of systems).
    Fixed(NonZeroUsize),
}

impl Threads {
    /// One thread: the default of the Rust API's `learn`.
    pub const ONE: Threads = Threads::Fixed(NonZeroUsize::MIN);

    /// `threads` as given to `learn` (None: [`Threads::Auto`]), or an error message naming
    /// `threads` and its range.
    pub fn from_arg(threads: Option<i128>) -> Result<Self, String> {
        match threads {
            None => Ok(Threads::Auto),
            Some(t) if (1..=MAX_THREADS as i128).contains(&t) => Ok(Threads::Fixed(
                NonZeroUsize::new(t as usize).expect("t >= 1"),
            )),
            Some(t) => Err(format!(
                "threads must be None or an integer in [1, {MAX_THREADS}], got {t}"
            )),
        }
    }

    /// The threads for a call of `work` (in 1-D system-updates, see
    /// [`BREAK_EVEN_UPDATES`]) over `n_systems` systems: never more than their blocks.
    pub fn count(self, n_systems: usize, work: u64) -> usize {
        let wanted = match self {
            Threads::Fixed(t) => t.get(),
            Threads::Auto if work < BREAK_EVEN_UPDATES => 1,
            Threads::Auto => std::thread::available_parallelism().map_or(1, NonZeroUsize::get),
        };
        wanted.clamp(1, n_systems.div_ceil(BLOCK).max(1))
    }
}

/// `part` cut into `threads` contiguous groups of whole blocks (fewer when it has fewer
/// blocks; one, maybe empty, at least).
pub(crate) fn groups<const K: usize>(part: Split<'_, K>, threads: usize) -> Vec<Split<'_, K>> {
    let n = part.n_systems();
    let n_blocks = n.div_ceil(BLOCK);
    let t = threads.clamp(1, n_blocks.max(1));
    let mut out = Vec::with_capacity(t);
    let (mut rest, mut start) = (part, 0);
    for i in 0..t {
        let end = n_blocks * (i + 1) / t;
        let (group, tail) = rest.split_at((end * BLOCK).min(n) - (start * BLOCK).min(n));
        out.push(group);
        (rest, start) = (tail, end);
    }
    out
}

/// Runs `f(first_block, part)` for `part` cut into `threads` contiguous groups of whole
/// blocks, the first group on the calling thread, and returns the results in system order.
/// A thread that cannot be started runs its group on the calling thread instead; a panic
/// in a thread is resumed on the calling thread.
pub(crate) fn on_threads<const K: usize, R: Send>(
    part: Split<'_, K>,
    threads: usize,
    f: impl Fn(usize, Split<'_, K>) -> R + Sync,
) -> Vec<R> {
    let groups = groups(part, threads);
    if groups.len() == 1 {
        return groups.into_iter().map(|g| f(0, g)).collect();
    }
    let mut start = 0;
    let groups: Vec<_> = groups
        .into_iter()
        .map(|g| {
            let b = start;
            start += g.n_systems().div_ceil(BLOCK);
            (b, g)
        })
        .collect();
    // Each group waits in a cell for its thread; one that no thread took (a thread that
    // could not be started) runs on the calling thread afterwards.
    let cells: Vec<_> = groups.into_iter().map(|g| Mutex::new(Some(g))).collect();
    let mut out: Vec<Option<R>> = std::thread::scope(|s| {
        let f = &f;
        let handles: Vec<_> = cells[1..]
            .iter()
            .map(|c| {
                std::thread::Builder::new()
                    .spawn_scoped(s, move || take(c).map(|(b, g)| f(b, g)))
                    .ok()
            })
            .collect();
        let (b0, first) = take(&cells[0]).expect("the first group");
        let mut out = vec![Some(f(b0, first))];
        for h in handles {
            out.push(h.and_then(|h| h.join().unwrap_or_else(|e| std::panic::resume_unwind(e))));
        }
        out
    });
    for (r, c) in out.iter_mut().zip(&cells) {
        if r.is_none()
            && let Some((b, g)) = take(c)
        {
            *r = Some(f(b, g));
        }
    }
    out.into_iter()
        .map(|r| r.expect("every group ran"))
        .collect()
}

/// Runs `f(i, block)` for each block of `part` in system order (i counts the blocks).
pub(crate) fn each_block<const K: usize>(
    part: Split<'_, K>,
    mut f: impl FnMut(usize, Split<'_, K>),
) {
    let mut rest = part;
    let mut i = 0;
    while rest.n_systems() > 0 {
        let len = rest.n_systems().min(BLOCK);
        let (block, tail) = rest.split_at(len);
        f(i, block);
        rest = tail;
        i += 1;
    }
}

/// What a cell holds, taken out (a poisoned lock still holds it).
fn take<T>(c: &Mutex<Option<T>>) -> Option<T> {
    c.lock().unwrap_or_else(|p| p.into_inner()).take()
}

/// Each system's term of the criterion after a time step, written by the thread that ran
/// it and read in system order by the calling thread ([`lockstep`]): the error, or `None`
/// for a system that has diverged (and is not counted).
pub(crate) struct Terms<'a>(&'a [AtomicU64]);

/// The bits of a diverged system's term: a NaN that no error is (errors are never NaN).
const DIVERGED: u64 = u64::MAX;

impl Terms<'_> {
    pub fn set(&self, i: usize, e: Option<f64>) {
        self.0[i].store(e.map_or(DIVERGED, f64::to_bits), Ordering::Relaxed);
    }

    pub fn get(&self, i: usize) -> Option<f64> {
        let b = self.0[i].load(Ordering::Relaxed);
        (b != DIVERGED).then(|| f64::from_bits(b))
    }

    /// The terms of systems `range`, numbered from 0.
    fn slice(&self, range: Range<usize>) -> Terms<'_> {
        Terms(&self.0[range])
    }
}

/// Runs time steps of `groups` (each with the number of systems it holds, in system order,
/// one per thread, the first on the calling thread) in lockstep: after every step of every
/// group, `after(step, terms)` decides on the calling thread, from all the systems' terms
/// (which `step(group, terms)` writes, numbered from the group's first system), whether to
/// stop. Up to `steps` steps; returns the groups and the steps run.
///
/// A group whose thread cannot be started is stepped on the calling thread; a panic in a
/// step stops the run at the end of that step and is resumed on the calling thread.
pub(crate) fn lockstep<S: Send>(
    groups: Vec<(usize, S)>,
    steps: u64,
    step: impl Fn(&mut S, &Terms<'_>) + Sync,
    mut after: impl FnMut(u64, &Terms<'_>) -> bool,
) -> (Vec<S>, u64) {
    let n: usize = groups.iter().map(|g| g.0).sum();
    let cells: Vec<AtomicU64> = (0..n).map(|_| AtomicU64::new(0)).collect();
    let all = Terms(&cells);
    let mut ranges = Vec::with_capacity(groups.len());
    let mut start = 0;
    for (len, _) in &groups {
        ranges.push(start..start + len);
        start += len;
    }
    let states: Vec<Mutex<S>> = groups.into_iter().map(|g| Mutex::new(g.1)).collect();
    let panicked: Mutex<Option<Box<dyn std::any::Any + Send>>> = Mutex::new(None);
    // One step of one group, a panic recorded rather than unwound past the other threads.
    let guarded = |i: usize| {
        let mut g = states[i].lock().unwrap_or_else(|p| p.into_inner());
        let terms = all.slice(ranges[i].clone());
        if let Err(e) = std::panic::catch_unwind(AssertUnwindSafe(|| step(&mut g, &terms))) {
            *panicked.lock().unwrap_or_else(|p| p.into_inner()) = Some(e);
        }
    };
    let mut run = 0;
    if steps > 0 && !states.is_empty() {
        std::thread::scope(|s| {
            let guarded = &guarded;
            let (done_tx, done_rx) = mpsc::channel::<()>();
            // Each other group's thread steps it when told to (true), and ends on false or
            // when the calling thread hangs up.
            let workers: Vec<Option<mpsc::Sender<bool>>> = (1..states.len())
                .map(|i| {
                    let (tx, rx) = mpsc::channel::<bool>();
                    let done = done_tx.clone();
                    std::thread::Builder::new()
                        .spawn_scoped(s, move || {
                            while let Ok(true) = rx.recv() {
                                guarded(i);
                                if done.send(()).is_err() {
                                    break;
                                }
                            }
                        })
                        .ok()
                        .map(|_| tx)
                })
                .collect();
            loop {
                for w in workers.iter().flatten() {
                    let _ = w.send(true);
                }
                guarded(0);
                for (i, w) in workers.iter().enumerate() {
                    if w.is_none() {
                        guarded(i + 1);
                    }
                }
                for _ in workers.iter().flatten() {
                    let _ = done_rx.recv();
                }
                run += 1;
                let failed = panicked.lock().unwrap_or_else(|p| p.into_inner()).is_some();
                if failed || after(run - 1, &all) || run >= steps {
                    break;
                }
            }
            for w in workers.iter().flatten() {
                let _ = w.send(false);
            }
        });
    }
    if let Some(e) = panicked.into_inner().unwrap_or_else(|p| p.into_inner()) {
        std::panic::resume_unwind(e);
    }
    let groups = states
        .into_iter()
        .map(|m| m.into_inner().unwrap_or_else(|p| p.into_inner()))
        .collect();
    (groups, run)
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use super::*;
    use crate::learners::linear_quadratic::{Algorithm, Config, Learners, Method, Phi};
    use crate::learners::{
        AdvantageConfig, AdvantageUpdating, Batched, QLearning, QLearningConfig, Reading, Stop,
    };
    use crate::systems::Preset;

    fn fixed(t: usize) -> Threads {
        Threads::Fixed(NonZeroUsize::new(t).unwrap())
    }

    /// Two calls of `learn` (a run cut in two) and the saved state after them.
    type Outcome = (
        (u64, Option<Stop>),
        (u64, Option<Stop>),
        crate::learners::SavedState,
    );

    fn same_bits(mut run: impl FnMut(Threads) -> Outcome) {
        let one = run(Threads::ONE);
        for t in [2, 3, 7, 1000] {
            assert_eq!(run(fixed(t)), one, "{t} threads");
        }
        assert_eq!(run(Threads::Auto), one, "auto");
    }

    #[test]
    fn the_paper_learners_are_the_same_bits_on_every_thread_count() {
        for (n, tol, alpha) in [
            (500, None, 0.3),
            (500, Some(1e-3), 0.3),
            (1, Some(1e-3), 0.3),
        ]
        .into_iter()
        .chain([(300, Some(1e-9), 40.0), (65, None, 0.3)])
        {
            same_bits(|t| {
                let mut l = QLearning::new(QLearningConfig {
                    n_systems: n,
                    dt: 0.1,
                    gamma: 0.9,
                    alpha,
                    reward_noise_std: 0.1,
                    explore_prob: 0.5,
                    seed: 4,
                    maximizer: Reading::Box,
                    divergence_bound: None,
                })
                .unwrap();
                (
                    l.learn_on(700, tol, t),
                    l.learn_on(700, tol, t),
                    l.save().unwrap(),
                )
            });
            same_bits(|t| {
                let mut l = AdvantageUpdating::new(AdvantageConfig {
                    n_systems: n,
                    dt: 0.1,
                    gamma: 0.9,
                    alpha,
                    beta: alpha,
                    omega: alpha,
                    reward_noise_std: 0.0,
                    explore_prob: 0.5,
                    normalizations_per_step: 1,
                    seed: 5,
                    maximizer: Reading::Linear,
                    divergence_bound: None,
                })
                .unwrap();
                (
                    l.learn_on(700, tol, t),
                    l.learn_on(700, tol, t),
                    l.save().unwrap(),
                )
            });
        }
    }

    #[test]
    fn the_column_kernels_are_the_same_bits_on_every_thread_count() {
        let system = Arc::new(
            Preset::Random {
                n_states: 3,
                n_actions: 2,
                seed: 1,
            }
            .build(0.1, 0.9)
            .unwrap(),
        );
        let methods = [
            Method::Direct,
            Method::Residual(Phi::Fixed(0.5)),
            Method::Residual(Phi::Auto {
                mu: 0.1,
                trace: 0.01,
            }),
            Method::ResidualGradient,
        ];
        for algorithm in [
            Algorithm::AdvantageUpdating,
            Algorithm::QLearning,
            Algorithm::AdvantageLearning,
        ] {
            for method in methods {
                for (n, tol) in [(400, None), (400, Some(0.05)), (1, Some(0.05))] {
                    same_bits(|t| {
                        let mut l = Learners::new(Config {
                            algorithm,
                            n_systems: n,
                            system: system.clone(),
                            alpha: 0.2,
                            beta: 0.2,
                            omega: 0.2,
                            reward_noise_std: 0.05,
                            explore_prob: 0.5,
                            normalizations_per_step: 1,
                            seed: 0,
                            maximizer: Reading::Linear,
                            method,
                            k: 1.0,
                        })
                        .unwrap();
                        let mut go = || l.learn_interruptible(40, tol, &|| false, t).unwrap();
                        let (a, b) = (go(), go());
                        (a, b, l.save().unwrap())
                    });
                }
            }
        }
    }

    #[test]
    fn threads_are_checked_and_capped_by_the_blocks() {
        assert_eq!(Threads::from_arg(None), Ok(Threads::Auto));
        assert_eq!(Threads::from_arg(Some(3)), Ok(fixed(3)));
        for bad in [0, -1, MAX_THREADS as i128 + 1] {
            assert!(
                Threads::from_arg(Some(bad))
                    .unwrap_err()
                    .contains("threads")
            );
        }
        assert_eq!(fixed(7).count(100, u64::MAX), 2);
        assert_eq!(fixed(7).count(0, u64::MAX), 1);
        assert_eq!(Threads::Auto.count(1 << 20, BREAK_EVEN_UPDATES - 1), 1);
    }
}
