//! The state every batched learner shares: `n_systems` independent systems' weights,
//! diverged (frozen) flags, random streams and step count, with the divergence bound that
//! decides which weights a system may hold.
//!
//! The paper's 1-D learners (`paper::AdvantageUpdating`, `paper::QLearning`) and those of
//! any linear quadratic system (`linear_quadratic::Learners`) differ in their arithmetic
//! only. What a batch *is* (its systems, where their random numbers come from, how its
//! initial weights are drawn, what pickling saves and what a restore accepts) is one
//! contract, kept here once so that the three cannot drift apart: a pickle's bytes, the
//! checks a restore makes, and the rule that a system's numbers depend on the seed and its
//! index only.
//!
//! The weights are `K` vectors, each holding a fixed number of weights per system, system
//! after system (the 1-D learners: one vector per weight, one weight per system; the
//! n-dimensional ones: A's (or Q's) and V's). They stay plain `Vec<f64>`s with the
//! learner's own layout, and [`Batch::split_mut`] lends them out together with the flags
//! and streams once per call or per block, so that the kernels' inner loops see the same
//! slices they would see as fields of their own.

use super::checks::within;
use super::streams::{
    N_STREAMS, STREAM_INIT, streams_from_bytes, streams_to_bytes, system_streams,
};
use crate::error::ParamError;
use crate::memory;
use crate::rng::{self, Generator};

/// Initial weights are uniform in [-INIT_RANGE, INIT_RANGE] (paper, section 5 of the notes).
pub const INIT_RANGE: f64 = 1e-4;

/// A batch of learners' mutable state as bytes, for pickling (each learner's `save` and
/// `restore`): its weights one after another as little-endian f64, its diverged flags one
/// byte each, its generators (`streams::streams_to_bytes`), its step count, and the layout
/// of the learner that saved it ([`Batched::layout`]). Made and checked by [`Batch::save`]
/// and [`Batch::restore`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SavedState {
    pub weights: Vec<u8>,
    pub diverged: Vec<u8>,
    pub streams: Vec<u8>,
    pub steps_taken: u64,
    /// What the weights mean: the learner's kind, system size and update form. Lengths
    /// alone do not tell: the paper's 1-D advantage updating and advantage updating of an
    /// n = m = 1 `LinearQuadratic` both hold four weights per system, in other orders, and
    /// (n = 1, m = 4) and (n = 3, m = 1) both hold 15 A weights and 1 V weight.
    pub layout: String,
}

/// How a batch's weights are laid out and drawn (see [`Batch::new`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Layout<const K: usize> {
    /// `counts[j]`: how many weights of vector j each system has (0: an empty vector).
    pub counts: [usize; K],
    /// The order in which each system draws its vectors' initial weights: a permutation
    /// of 0..K. The storage (and pickle) order is the vectors' own, which need not be the
    /// order the learners have always drawn them in.
    pub draw: [usize; K],
    /// Vectors that are state rather than weights (running averages that start at zero,
    /// e.g. the traces of the residual algorithms): not drawn, their `counts[j]` values per
    /// system start at 0.0. They are saved and restored, and checked, as the weights are.
    pub zeroed: [bool; K],
}

/// `n_systems` systems' weights, flags, streams and step count (see the module docs).
#[derive(Debug, Clone)]
pub struct Batch<const K: usize> {
    weights: [Vec<f64>; K],
    diverged: Vec<bool>,
    streams: Vec<[Generator; N_STREAMS]>,
    steps: u64,
    bound: f64,
}

/// A batch's parts, borrowed mutably at once (see [`Batch::split_mut`]).
pub struct Split<'a, const K: usize> {
    pub weights: [&'a mut [f64]; K],
    pub diverged: &'a mut [bool],
    pub streams: &'a mut [[Generator; N_STREAMS]],
}

impl<'a, const K: usize> Split<'a, K> {
    /// How many systems the parts hold.
    pub fn n_systems(&self) -> usize {
        self.diverged.len()
    }

    /// The parts of systems `..mid` and `mid..`, for threads that run disjoint systems.
    /// Each weight vector is cut at its own multiple of `mid` (its weights per system).
    pub fn split_at(self, mid: usize) -> (Split<'a, K>, Split<'a, K>) {
        let n = self.n_systems();
        let mut low: [&'a mut [f64]; K] = std::array::from_fn(|_| <&mut [f64]>::default());
        let mut high: [&'a mut [f64]; K] = std::array::from_fn(|_| <&mut [f64]>::default());
        for (j, w) in self.weights.into_iter().enumerate() {
            let per = w.len().checked_div(n).unwrap_or(0);
            let (a, b) = w.split_at_mut(mid * per);
            (low[j], high[j]) = (a, b);
        }
        let (da, db) = self.diverged.split_at_mut(mid);
        let (sa, sb) = self.streams.split_at_mut(mid);
        (
            Split {
                weights: low,
                diverged: da,
                streams: sa,
            },
            Split {
                weights: high,
                diverged: db,
                streams: sb,
            },
        )
    }

    /// The same parts, reborrowed (to lend out and use again).
    pub fn reborrow(&mut self) -> Split<'_, K> {
        Split {
            weights: self.weights.each_mut().map(|w| &mut **w),
            diverged: self.diverged,
            streams: self.streams,
        }
    }
}

impl<const K: usize> Batch<K> {
    /// `n_systems` systems with the streams of `seed` (`streams::system_streams`) and
    /// initial weights uniform in [-INIT_RANGE, INIT_RANGE] from each system's stream 0:
    /// system after system, vector after vector in `layout.draw` order, `counts[j]`
    /// weights of vector j each. Nothing diverged, no steps taken; `bound` is the
    /// learner's `checks::weight_bound`. A size that cannot be allocated is an error
    /// naming `n_systems`.
    pub fn new(
        seed: u64,
        n_systems: usize,
        layout: Layout<K>,
        bound: f64,
    ) -> Result<Self, ParamError> {
        let mut streams = system_streams(seed, n_systems)?;
        let mut weights: [Vec<f64>; K] = std::array::from_fn(|_| Vec::new());
        for (w, &count) in weights.iter_mut().zip(&layout.counts) {
            *w = weight_buffer(n_systems, count)?;
        }
        for (j, w) in weights.iter_mut().enumerate() {
            if layout.zeroed[j] {
                w.resize(n_systems * layout.counts[j], 0.0);
            }
        }
        for s in streams.iter_mut() {
            let g = &mut s[STREAM_INIT];
            for &j in layout.draw.iter().filter(|&&j| !layout.zeroed[j]) {
                for _ in 0..layout.counts[j] {
                    weights[j].push(rng::uniform(g, -INIT_RANGE, INIT_RANGE));
                }
            }
        }
        Ok(Self {
            weights,
            diverged: memory::try_filled("n_systems", n_systems, false)?,
            streams,
            steps: 0,
            bound,
        })
    }

    pub fn n_systems(&self) -> usize {
        self.diverged.len()
    }

    /// The steps taken: time steps of `learn` and calls of `update`.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Adds to the step count. The callers check first ([`Self::check_more_steps`]) where
    /// the count is the caller's to choose.
    pub fn add_steps(&mut self, steps: u64) {
        self.steps += steps;
    }

    /// Whether `more` steps fit the 64-bit step count (an error naming `name` if not).
    pub fn check_more_steps(&self, more: u64, name: &'static str) -> Result<(), ParamError> {
        if self.steps.checked_add(more).is_some() {
            Ok(())
        } else {
            Err(ParamError::new(
                name,
                format!(
                    "{name}: the learner has taken {} steps, and {more} more would overflow \
                     its 64-bit step count",
                    self.steps
                ),
            ))
        }
    }

    /// Which systems diverged (and are frozen).
    pub fn diverged(&self) -> &[bool] {
        &self.diverged
    }

    pub fn any_diverged(&self) -> bool {
        self.diverged.iter().any(|&d| d)
    }

    /// The bound on |w| ([`within`]): f64::MAX when only non-finite weights diverge.
    pub fn bound(&self) -> f64 {
        self.bound
    }

    /// Whether `w` is a weight a system may hold: finite and within the bound.
    pub fn admits(&self, w: f64) -> bool {
        within(self.bound, &[w])
    }

    /// Vector `j` of the weights, system after system.
    pub fn weights(&self, j: usize) -> &[f64] {
        &self.weights[j]
    }

    /// Vector `j` of the weights, to change in place (its length is the batch's).
    pub fn weights_mut(&mut self, j: usize) -> &mut [f64] {
        &mut self.weights[j]
    }

    pub fn streams(&self) -> &[[Generator; N_STREAMS]] {
        &self.streams
    }

    pub fn streams_mut(&mut self) -> &mut [[Generator; N_STREAMS]] {
        &mut self.streams
    }

    /// Every part at once, for the kernels: borrowed once per call or block, so that
    /// their loops index plain slices.
    pub fn split_mut(&mut self) -> Split<'_, K> {
        Split {
            weights: self.weights.each_mut().map(Vec::as_mut_slice),
            diverged: &mut self.diverged,
            streams: &mut self.streams,
        }
    }

    /// The mutable state as bytes, for pickling: the weight vectors one after another as
    /// little-endian f64 (in storage order), the diverged flags one byte each, the
    /// generators (`streams::streams_to_bytes`), the step count and `layout`.
    /// An error naming n_systems when the bytes cannot be allocated.
    pub fn save(&self, layout: String) -> Result<SavedState, ParamError> {
        let n = self.n_systems();
        let total: usize = self.weights.iter().map(Vec::len).sum();
        let mut weights = memory::try_buffer("n_systems", n, total.saturating_mul(8))?;
        weights.extend(
            self.weights
                .iter()
                .flat_map(|w| w.iter().flat_map(|v| v.to_le_bytes())),
        );
        let diverged = memory::try_collect("n_systems", n, self.diverged.iter().map(|&d| d as u8))?;
        Ok(SavedState {
            weights,
            diverged,
            streams: streams_to_bytes(&self.streams)?,
            steps_taken: self.steps,
            layout,
        })
    }

    /// Whether `saved` was saved by a learner of `layout` (an error saying whose it is if
    /// not), the first check of every restore.
    pub fn check_layout(saved: &SavedState, layout: &str) -> Result<(), String> {
        if saved.layout == layout {
            Ok(())
        } else {
            Err(format!(
                "the state does not fit this learner: it was saved by {}, this is {layout}",
                saved.layout
            ))
        }
    }

    /// Restores what [`Self::save`] gave, all or nothing, with the checks construction and
    /// the weight setters make: it was saved by a learner of `layout`, its lengths fit this batch's systems and weight vectors,
    /// every weight is finite and within the bound, every diverged flag is 0 or 1, and no
    /// generator state is all zeros (a Xoshiro256++ state that is never reached, and that
    /// `from_seed` would silently replace). On error, nothing is changed and the message
    /// says what is wrong.
    pub fn restore(&mut self, saved: &SavedState, layout: &str) -> Result<(), String> {
        Self::check_layout(saved, layout)?;
        let n = self.n_systems();
        let total: usize = self.weights.iter().map(|w| w.len()).sum();
        let (want_w, want_s) = (total * 8, n * N_STREAMS * 32);
        if saved.weights.len() != want_w
            || saved.diverged.len() != n
            || saved.streams.len() != want_s
        {
            return Err(format!(
                "the state does not fit n_systems = {n}: expected {want_w} bytes of weights, \
                 {n} of flags and {want_s} of generators, got {}, {} and {}",
                saved.weights.len(),
                saved.diverged.len(),
                saved.streams.len()
            ));
        }
        // Checked and copied straight from the bytes: a restore allocates nothing.
        let values = || {
            saved
                .weights
                .chunks_exact(8)
                .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")))
        };
        let bound = self.bound;
        if let Some(v) = values().find(|&v| !within(bound, &[v])) {
            return Err(if v.is_finite() {
                format!("the state holds a weight {v:e} beyond divergence_bound = {bound:e}")
            } else {
                format!("the state holds a non-finite weight ({v})")
            });
        }
        if let Some(b) = saved.diverged.iter().find(|&&b| b > 1) {
            return Err(format!("the state holds a diverged flag {b}, not 0 or 1"));
        }
        if saved
            .streams
            .chunks_exact(32)
            .any(|c| c.iter().all(|&b| b == 0))
        {
            return Err(
                "the state holds an all-zero generator state, which no stream reaches".into(),
            );
        }
        let mut rest = values();
        for w in self.weights.iter_mut() {
            for (dst, v) in w.iter_mut().zip(rest.by_ref()) {
                *dst = v;
            }
        }
        for (d, &b) in self.diverged.iter_mut().zip(&saved.diverged) {
            *d = b != 0;
        }
        streams_from_bytes(&mut self.streams, &saved.streams);
        self.steps = saved.steps_taken;
        Ok(())
    }
}

/// What every batched learner (the paper's 1-D learners and those of any linear quadratic
/// system) answers from its [`Batch`], written once: its size, step count, diverged flags,
/// the weights it admits, and its saved state.
pub trait Batched<const K: usize> {
    fn batch(&self) -> &Batch<K>;

    fn batch_mut(&mut self) -> &mut Batch<K>;

    /// What the saved weights mean, carried by the saved state and checked on restore: the
    /// learner's kind, its system's size and its update form, in words (the restore's
    /// error quotes it).
    fn layout(&self) -> String;

    fn n_systems(&self) -> usize {
        self.batch().n_systems()
    }

    /// The steps taken: time steps of `learn` and calls of `update`.
    fn steps_taken(&self) -> u64 {
        self.batch().steps()
    }

    /// Whether `more` steps fit the 64-bit step count (an error naming `name` if not).
    fn check_more_steps(&self, more: u64, name: &'static str) -> Result<(), ParamError> {
        self.batch().check_more_steps(more, name)
    }

    /// Which systems diverged (and are frozen).
    fn diverged(&self) -> &[bool] {
        self.batch().diverged()
    }

    /// Whether `w` is a weight a system may hold: finite and within any divergence bound.
    fn admits(&self, w: f64) -> bool {
        self.batch().admits(w)
    }

    /// The mutable state (weights, diverged flags, generators, step count), for pickling
    /// ([`Batch::save`]; an error naming n_systems when it cannot be allocated).
    fn save(&self) -> Result<SavedState, ParamError> {
        self.batch().save(self.layout())
    }

    /// Restores what [`Self::save`] gave, all or nothing (see [`Batch::restore`]).
    fn restore(&mut self, saved: &SavedState) -> Result<(), String> {
        let layout = self.layout();
        self.batch_mut().restore(saved, &layout)
    }
}

/// Room for `count` weights of each of `n` systems, or an error naming `n_systems`.
fn weight_buffer(n: usize, count: usize) -> Result<Vec<f64>, ParamError> {
    let len = n
        .checked_mul(count)
        .ok_or_else(|| memory::out_of_memory("n_systems", n, None))?;
    let mut v = Vec::new();
    v.try_reserve_exact(len)
        .map_err(|_| memory::out_of_memory("n_systems", n, len.checked_mul(8)))?;
    Ok(v)
}
