//! The paper's own learners (notes sections 4 and 5): advantage updating and Q-learning on
//! its one-dimensional regulator, with the hand-tuned SIMD kernels of that system. They are
//! the 1 x 1 specialization of `super::linear_quadratic` (the same updates; the closed
//! forms of the 1-D system, one weight vector per weight, and streams drawn two 32-bit
//! numbers per output), kept for speed and for the paper's `divergence_bound`.
//!
//! Both learners use the paper's quadratic approximators: V(x) = w1 x^2 for advantage
//! updating's value and A(x, u) (or Q(x, u)) = w2 x^2 + w3 x u + w4 u^2; the greedy action
//! follows a [`Reading`] ([`Maximizer`]).
//!
//! # Random streams
//! The streams of `super::streams`, used as follows: stream 1 gives one output per time
//! step, the state from its high 32 bits ([`rng::symmetric_pair`]) and the coin and action
//! from its low 32 bits (`Exploration`); stream 2 one output per normalizing update (its
//! state and action, both halves). The initial weights are drawn A's first, in the order
//! w2, w3, w4 (then advantage updating's w1), so that both learners start alike.
//!
//! A diverged system's policy error counts as +inf, so the paper's criterion (the mean over
//! all systems, [`policy_error`]) can no longer be met.

pub mod advantage;
pub mod qlearning;

use std::ops::Range;

use super::Reading;
use super::batch::{Batched, Split};
use super::stopping::Watch;
use super::streams::{N_STREAMS, STREAM_ACT, STREAM_NOISE};
use crate::rng::{self, Generator};
use crate::systems::{OptimalSolution, PaperSystem};

pub use advantage::{AdvantageConfig, AdvantageUpdating};
pub use qlearning::{QLearning, QLearningConfig};

/// What both of the paper's learners answer alike from their weights, written once: A's
/// (or Q's) weights w2, w3, w4 (weight vectors `W2`, `W2 + 1` and `W2 + 2` of the batch,
/// one weight per system each), the learned gains and the paper's criterion.
pub trait PaperLearner<const K: usize>: Batched<K> {
    /// Where w2 is among the batch's weight vectors (advantage updating stores w1 first).
    const W2: usize;

    /// The exact solution of the learner's (dt, gamma): k1 is the criterion's gain.
    fn solution(&self) -> &OptimalSolution;

    /// The explicit divergence bound on |w|, if any (see `crate::learners::checks`).
    fn divergence_bound(&self) -> Option<f64>;

    /// The reading of the greedy action and maximum.
    fn reading(&self) -> Reading;

    /// The probability of an exploratory action (in the protocol and in `act`).
    fn explore_prob(&self) -> f64;

    fn w2(&self) -> &[f64] {
        self.batch().weights(Self::W2)
    }

    fn w3(&self) -> &[f64] {
        self.batch().weights(Self::W2 + 1)
    }

    fn w4(&self) -> &[f64] {
        self.batch().weights(Self::W2 + 2)
    }

    /// w2 to change in place (one weight per system; the caller checks `admits`).
    fn w2_mut(&mut self) -> &mut [f64] {
        self.batch_mut().weights_mut(Self::W2)
    }

    fn w3_mut(&mut self) -> &mut [f64] {
        self.batch_mut().weights_mut(Self::W2 + 1)
    }

    fn w4_mut(&mut self) -> &mut [f64] {
        self.batch_mut().weights_mut(Self::W2 + 2)
    }

    /// k_hat = w3 / (2 w4) for every system.
    fn policy_gains(&self) -> Vec<f64> {
        policy_gains(self.w3(), self.w4())
    }

    /// The paper's criterion, mean |k_hat - k1| over all systems ([`policy_error`]).
    fn policy_error(&self) -> f64 {
        policy_error(self.w3(), self.w4(), self.diverged(), self.solution().k1)
    }

    /// w2 x^2 + w3 x u + w4 u^2 for every system: A(x, u) or Q(x, u).
    fn quadratic_at(&self, x: &[f64], u: &[f64]) -> Vec<f64> {
        let (w2, w3, w4) = (self.w2(), self.w3(), self.w4());
        (0..x.len())
            .map(|i| quadratic(w2[i], w3[i], w4[i], x[i], u[i]))
            .collect()
    }

    /// The quadratic's maximum over u in [-1, 1] for every system, or its value at the
    /// linear policy's action under the linear reading: A_ref(x) or max_u Q(x, u).
    fn maximum_at(&self, x: &[f64]) -> Vec<f64> {
        let r = self.reading();
        let (w2, w3, w4) = (self.w2(), self.w3(), self.w4());
        (0..x.len())
            .map(|i| greedy(r, w2[i], w3[i], w4[i], x[i]).1)
            .collect()
    }

    /// Each system's greedy action at its `x` (under the learner's reading), or, with
    /// `explore`, a uniform action with probability `explore_prob` instead.
    fn act(&mut self, x: &[f64], explore: bool) -> Vec<f64> {
        let (reading, p) = (self.reading(), self.explore_prob());
        let Split {
            weights, streams, ..
        } = self.batch_mut().split_mut();
        let w = &weights[Self::W2..Self::W2 + 3];
        act(
            reading,
            (&*w[0], &*w[1], &*w[2]),
            x,
            explore.then_some((p, streams)),
        )
    }
}

use crate::rng::lanes::{self, BLOCK, LANES};

/// w2 x^2 + w3 x u + w4 u^2, the paper's A(x, u) or Q(x, u), grouped as
/// w2 (x x) + (w3 x) u + w4 (u u) so that the kernels share x x, w3 x and u u between the
/// several quadratics they evaluate at one state, and summed with fused multiply-adds
/// (fewer instructions and roundings; the same bits on every CPU, see `lanes::level`).
#[inline(always)]
pub fn quadratic(w2: f64, w3: f64, w4: f64, x: f64, u: f64) -> f64 {
    w4.mul_add(u * u, (w3 * x).mul_add(u, w2 * (x * x)))
}

/// The greedy action and "maximum" of w2 x^2 + w3 x u + w4 u^2 at any x, under the box
/// reading (LINEAR = false) or the linear one (LINEAR = true): A_ref(x) of eq. 10 for
/// advantage updating, max_u Q(x, u) for Q-learning.
///
/// Box: for w4 < 0 the quadratic is concave and the maximum is at the vertex
/// -w3 x / (2 w4), clipped to [-1, 1]. For w4 >= 0 (convex or, at w4 = 0, linear) it is at
/// an end point: u = sign(w3 x), with the tie w3 x = 0 going to u = +1, where both ends
/// are equal.
///
/// Linear: u = clip(-w3 x / (2 w4), -1, 1) for every sign of w4, the linear policy
/// u = -k_hat x with k_hat = w3 / (2 w4) clipped to the box. At w4 = 0, k_hat = w3 / (2 w4)
/// is infinite and u = clip(-k_hat x) the end point -sign(k_hat x) (IEEE signed zero and
/// infinity give exactly that); where -k_hat x is undefined (w4 = 0 and w3 x = 0), u = 0,
/// the linear policy's action at a zero product.
///
/// The one division, -1 / (2 w4), depends on the weights only: it is done once here and
/// serves every state the same weights are maximized at (division is the slowest
/// arithmetic in the kernels).
#[derive(Debug, Clone, Copy)]
pub struct Maximizer<const LINEAR: bool> {
    w2: f64,
    w3: f64,
    w4: f64,
    /// -1 / (2 w4), except under the box reading for w4 >= 0: +inf, which sends w3 x != 0
    /// to the end point sign(w3 x) through the clipping, and w3 x = 0 to NaN, clipped to +1
    /// (the tie rule). (-1 / (2 w4) overflows to +inf only for subnormal w4 < 0, where the
    /// quadratic is flat in u to 1e-308 and the same rules apply.)
    slope: f64,
}

impl<const LINEAR: bool> Maximizer<LINEAR> {
    #[inline(always)]
    pub fn new(w2: f64, w3: f64, w4: f64) -> Self {
        Self::with_slope(w2, w3, w4, Self::slope(w4))
    }

    /// The one division of a maximizer (see `slope`). The kernels compute it in a loop of
    /// its own, away from the long chain of arithmetic that needs it, so that the
    /// division's latency overlaps with other systems' work.
    #[inline(always)]
    pub fn slope(w4: f64) -> f64 {
        if LINEAR || w4 < 0.0 {
            -0.5 / w4
        } else {
            f64::INFINITY
        }
    }

    /// The maximizer of w2 x^2 + w3 x u + w4 u^2 given `slope` = [`Self::slope`]`(w4)`.
    #[inline(always)]
    pub fn with_slope(w2: f64, w3: f64, w4: f64, slope: f64) -> Self {
        Self { w2, w3, w4, slope }
    }

    /// The greedy action and the maximum at `x`.
    #[inline(always)]
    pub fn at(&self, x: f64) -> (f64, f64) {
        let v = (self.w3 * x) * self.slope;
        // NaN comes only from 0 * inf: the undefined product of the linear reading (-> 0),
        // or the box reading's tie (-> +1, through the first comparison below).
        #[allow(clippy::eq_op)]
        let v = if LINEAR && v != v { 0.0 } else { v };
        // Comparisons rather than `clamp`, in single min/max instructions.
        let v = if v < 1.0 { v } else { 1.0 };
        let u = if v > -1.0 { v } else { -1.0 };
        (u, quadratic(self.w2, self.w3, self.w4, x, u))
    }
}

/// The greedy action and the maximum of w2 x^2 + w3 x u + w4 u^2 under `reading`
/// ([`Maximizer`]).
#[inline(always)]
pub fn greedy(reading: Reading, w2: f64, w3: f64, w4: f64, x: f64) -> (f64, f64) {
    match reading {
        Reading::Box => Maximizer::<false>::new(w2, w3, w4).at(x),
        Reading::Linear => Maximizer::<true>::new(w2, w3, w4).at(x),
    }
}

/// The exact transition of the LQR (eq. 17, 18) in the kernels' form: x' = x + dt u and
/// R_dt = c0 y^2 + c1 u^2 with y = x + shift u, c0 = -dt J0 and c1 = -dt curvature, which is
/// [`PaperSystem::step`]'s completed square with the constants folded and fused multiply-adds
/// (equal to it up to rounding, with five operations fewer per step).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Transition {
    dt: f64,
    shift: f64,
    c0: f64,
    c1: f64,
}

impl Transition {
    pub fn new(model: &PaperSystem) -> Self {
        let dt = model.dt();
        Self {
            dt,
            shift: model.shift(),
            c0: -dt * model.integrals.j[0],
            c1: -dt * model.curvature(),
        }
    }

    /// (x', R_dt(x, u)) given u and u2 = u * u.
    #[inline(always)]
    pub fn step(&self, x: f64, u: f64, u2: f64) -> (f64, f64) {
        let y = self.shift.mul_add(u, x);
        (self.dt.mul_add(u, x), self.c0.mul_add(y * y, self.c1 * u2))
    }
}

/// The protocol's exploration, from the low 32 bits k of one generator output (the high
/// half gives the state, [`rng::symmetric_pair`]): with probability `p` the action is
/// exploratory and uniform in [-1, 1], otherwise greedy.
///
/// The coin is k < t with t = ceil(p 2^32), so it explores with probability t 2^-32 (p to
/// within 2.4e-10, exactly for p = 0.5 or 1). Given that it explores, k is uniform on
/// 0..t, so the action 2 k / t - 1 is uniform on [-1, 1) over t points (2^31 at p = 0.5);
/// k (2 / t) < 2 however 2 / t rounds, so it never leaves [-1, 1]. One draw serves both,
/// where a coin and then an action would take two: the kernels are bound by their
/// arithmetic, and the generator is most of it.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Exploration {
    /// The bits of 1 + t 2^-32: k < t exactly when the bits of 1 + k 2^-32 are below them.
    threshold: u64,
    /// 2^33 / t: (1 + k 2^-32 - 1) times this is 2 k / t.
    scale: f64,
}

/// The bits of 1.0, and the top 32 bits of the mantissa.
const ONE_BITS: u64 = 0x3ff0_0000_0000_0000;
const MANTISSA_TOP: u64 = 0x000f_ffff_fff0_0000;

impl Exploration {
    pub fn new(p: f64) -> Self {
        let t = (p.clamp(0.0, 1.0) * (1u64 << 32) as f64).ceil() as u64;
        let scale = if t > 0 {
            (1u64 << 33) as f64 / t as f64
        } else {
            0.0
        };
        Self {
            threshold: ONE_BITS + (t << 20),
            scale,
        }
    }

    /// Whether output `r` explores, and the exploratory action it gives if it does.
    #[inline(always)]
    pub fn draw(&self, r: u64) -> (bool, f64) {
        // 1 + k 2^-32, exactly: k as the top of the mantissa.
        let b = ((r << 20) & MANTISSA_TOP) | ONE_BITS;
        (
            b < self.threshold,
            (f64::from_bits(b) - 1.0).mul_add(self.scale, -1.0),
        )
    }

    /// [`Self::draw`] from the next output of `g`.
    #[inline]
    pub fn sample(&self, g: &mut Generator) -> (bool, f64) {
        self.draw(rng::next(g))
    }
}

/// The learned linear policy's gain, k_hat = w3 / (2 w4) (u = -k_hat x).
#[inline(always)]
pub fn gain(w3: f64, w4: f64) -> f64 {
    w3 / (2.0 * w4)
}

/// |k_hat - k1| for one system; +inf when k_hat is undefined (w3 = w4 = 0).
#[inline(always)]
fn gain_error(w3: f64, w4: f64, k1: f64) -> f64 {
    let e = (gain(w3, w4) - k1).abs();
    if e.is_nan() { f64::INFINITY } else { e }
}

/// k_hat = w3 / (2 w4) for every system.
pub fn policy_gains(w3: &[f64], w4: &[f64]) -> Vec<f64> {
    w3.iter().zip(w4).map(|(&a, &b)| gain(a, b)).collect()
}

/// The paper's criterion: mean |k_hat - k1| over all the systems, summed block by block in
/// the kernels' order ([`block_error_sum`]), so that it is the number `learn` stopped on.
/// A diverged system counts as +inf (it can never learn), and so does one whose k_hat is
/// infinite (w4 = 0) or undefined; never NaN.
pub fn policy_error(w3: &[f64], w4: &[f64], diverged: &[bool], k1: f64) -> f64 {
    if diverged.iter().any(|&d| d) {
        return f64::INFINITY;
    }
    let mut sum = 0.0;
    for (a, b) in w3.chunks(BLOCK).zip(w4.chunks(BLOCK)) {
        let mut e = [0.0; BLOCK];
        for (j, (&a, &b)) in a.iter().zip(b).enumerate() {
            e[j] = gain_error(a, b, k1);
        }
        sum += block_error_sum(&e);
    }
    sum / diverged.len().max(1) as f64
}

/// The sum of one block's per-system errors `e` (0 for the systems not counted, and for
/// padding), in the criterion's fixed order: LANES running sums, system j into sum j mod
/// LANES, then the sums added pairwise. The order depends on the system indices only
/// (blocks always start at multiples of BLOCK), never on chunking or threads; and it
/// vectorizes, where one running sum in system order was a chain of dependent additions as
/// long as the kernel's whole step.
#[inline(always)]
pub(crate) fn block_error_sum(e: &[f64; BLOCK]) -> f64 {
    let mut acc = [0.0; LANES];
    for chunk in e.chunks_exact(LANES) {
        for l in 0..LANES {
            acc[l] += chunk[l];
        }
    }
    ((acc[0] + acc[1]) + (acc[2] + acc[3])) + ((acc[4] + acc[5]) + (acc[6] + acc[7]))
}

/// Systems `range` (at most a block) of a batch's weight vectors and diverged flags in
/// lane layout, for a kernel, into `w` (one column per weight vector) and `frozen` (the
/// masks), in place (a block lives on the heap). The padding systems
/// `range.len()..lanes` copy the last system, so that they compute on ordinary numbers;
/// [`store_columns`] never stores them back.
pub(crate) fn load_columns<const K: usize>(
    weights: &[&mut [f64]; K],
    diverged: &[bool],
    range: Range<usize>,
    lanes: usize,
    w: &mut [lanes::Col<f64>; K],
    frozen: &mut lanes::Col<u64>,
) {
    let len = range.len();
    for (k, src) in weights.iter().enumerate() {
        w[k][..len].copy_from_slice(&src[range.clone()]);
    }
    for (f, &d) in frozen.iter_mut().zip(&diverged[range]) {
        *f = lanes::frozen_mask(d);
    }
    for j in len..lanes {
        for wk in w.iter_mut() {
            wk[j] = wk[len - 1];
        }
        frozen[j] = frozen[len - 1];
    }
}

/// Stores back what [`load_columns`] loaded for systems `range`, once a kernel has run.
pub(crate) fn store_columns<const K: usize>(
    w: &[lanes::Col<f64>; K],
    frozen: &lanes::Col<u64>,
    weights: [&mut [f64]; K],
    diverged: &mut [bool],
    range: Range<usize>,
) {
    let len = range.len();
    for (k, dst) in weights.into_iter().enumerate() {
        dst[range.clone()].copy_from_slice(&w[k][..len]);
    }
    for (d, &f) in diverged[range].iter_mut().zip(frozen.iter()) {
        *d = f != 0;
    }
}

/// A block of systems in lane layout, as [`drive_block`] sees it.
pub(crate) trait BlockState {
    fn frozen(&self) -> &lanes::Col<u64>;
    fn noise_mut(&mut self) -> &mut lanes::Col<f64>;
    /// System j's (w3, w4), the weights of its policy gain.
    fn gain_weights(&self, j: usize) -> (f64, f64);
}

/// Runs `steps` protocol time steps of a block's first `len` systems with `step` (given
/// whether some system of the block is frozen), drawing the reinforcement noise first when
/// NOISY and adding to `watch` after each step if given. Both learners' kernels run their
/// blocks through this, inlined into their per-instruction-set step loops; `step` must be
/// an `#[inline(always)]` closure, or its body is compiled apart from the caller's target
/// features (for the baseline instruction set, 20 times slower).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(crate) fn drive_block<B: BlockState, const NOISY: bool>(
    b: &mut B,
    len: usize,
    noise_std: f64,
    k1: f64,
    streams: &mut [[Generator; N_STREAMS]],
    steps: usize,
    mut watch: Option<&mut Watch<'_>>,
    mut step: impl FnMut(&mut B, bool),
) {
    for s in 0..steps {
        if NOISY {
            for (j, g) in streams[..len].iter_mut().enumerate() {
                if b.frozen()[j] == 0 {
                    b.noise_mut()[j] = noise_std * rng::normal(&mut g[STREAM_NOISE]);
                }
            }
        }
        // Only the criterion needs to know which systems diverged during the step.
        let before = watch.is_some().then(|| *b.frozen());
        // Until a system of the block diverges, the kernel need not mask anything.
        // (A branch-free fold: an early-exit `any` costs a branch per system.)
        let any_frozen = b.frozen()[..len].iter().fold(0, |a, &f| a | f) != 0;
        step(b, any_frozen);
        if let (Some(wt), Some(before)) = (watch.as_deref_mut(), before) {
            let mut e = [0.0; BLOCK];
            let mut newly = 0;
            for j in 0..len {
                let f = b.frozen()[j];
                newly |= f & !before[j];
                let (w3, w4) = b.gain_weights(j);
                let v = gain_error(w3, w4, k1);
                e[j] = if f == 0 { v } else { 0.0 };
            }
            if newly != 0 {
                wt.first_divergence = wt.first_divergence.min(s);
            }
            wt.err[s] += block_error_sum(&e);
        }
    }
}

/// Greedy actions for `x`, with exploration (probability `explore_prob`, uniform action)
/// drawn from each system's `act` stream when `explore` is set.
pub(crate) fn act(
    reading: Reading,
    w: (&[f64], &[f64], &[f64]),
    x: &[f64],
    explore: Option<(f64, &mut [[Generator; N_STREAMS]])>,
) -> Vec<f64> {
    let (w2, w3, w4) = w;
    match explore {
        None => (0..x.len())
            .map(|i| greedy(reading, w2[i], w3[i], w4[i], x[i]).0)
            .collect(),
        Some((p, streams)) => {
            let exploration = Exploration::new(p);
            (0..x.len())
                .map(|i| {
                    let (coin, ue) = exploration.sample(&mut streams[i][STREAM_ACT]);
                    if coin {
                        ue
                    } else {
                        greedy(reading, w2[i], w3[i], w4[i], x[i]).0
                    }
                })
                .collect()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn greedy_matches_a_grid() {
        let mut g = rng::generator(3);
        let grid: Vec<f64> = (0..=20_000).map(|j| -1.0 + j as f64 / 10_000.0).collect();
        for case in 0..2000 {
            let mut w = [0.0; 3];
            for v in w.iter_mut() {
                *v = rng::uniform(&mut g, -2.0, 2.0);
            }
            if case % 10 == 0 {
                w[2] = 0.0;
            }
            let x = rng::uniform(&mut g, -1.5, 1.5);
            let (u, m) = greedy(Reading::Box, w[0], w[1], w[2], x);
            assert!((-1.0..=1.0).contains(&u));
            assert_eq!(m, quadratic(w[0], w[1], w[2], x, u));
            let best = grid
                .iter()
                .map(|&v| quadratic(w[0], w[1], w[2], x, v))
                .fold(f64::NEG_INFINITY, f64::max);
            // The true maximum is >= every grid point and exceeds the best one by at most
            // the quadratic's change over half a grid spacing.
            let h = 0.5e-4;
            assert!(m >= best - 1e-14, "{w:?} {x}: {m} < {best}");
            assert!(m - best <= (w[1] * x).abs() * h + w[2].abs() * h * h * 4.0 + 1e-14);
        }
    }

    #[test]
    fn policy_error_is_the_mean_over_all_systems_and_never_nan() {
        let k1 = 0.5;
        assert_eq!(
            policy_error(&[1.0, 3.0], &[1.0, 1.0], &[false, false], k1),
            0.5
        );
        // A diverged system can never learn: it counts as +inf.
        let e = policy_error(&[1.0, 1.0], &[1.0, 1.0], &[false, true], k1);
        assert_eq!(e, f64::INFINITY);
        assert_eq!(policy_error(&[0.0], &[0.0], &[false], k1), f64::INFINITY);
        assert_eq!(policy_error(&[1.0], &[0.0], &[false], k1), f64::INFINITY);
    }

    /// The linear reading against its definition, u = clip(-w3 x / (2 w4), -1, 1) written
    /// with the gain, for every sign of w4, w4 = 0 (both zeros) and the undefined ties.
    #[test]
    fn the_linear_reading_is_the_clipped_linear_policy() {
        let mut g = rng::generator(8);
        let mut cases: Vec<[f64; 4]> = Vec::new();
        for case in 0..20_000 {
            let mut c: [f64; 4] = std::array::from_fn(|_| rng::uniform(&mut g, -2.0, 2.0));
            match case % 7 {
                0 => c[2] = 0.0,
                1 => c[2] = -0.0,
                2 => c[3] = 0.0,
                3 => c[1] = 0.0,
                4 => c[2] = c[2].abs() * 1e-3, // w4 > 0, small: the vertex far outside
                _ => {}
            }
            cases.push(c);
        }
        for [w2, w3, w4, x] in cases {
            let (u, m) = greedy(Reading::Linear, w2, w3, w4, x);
            let v = -gain(w3, w4) * x;
            let expected = if v.is_nan() { 0.0 } else { v.clamp(-1.0, 1.0) };
            // -(w3 / (2 w4)) x and (w3 x) (-1 / (2 w4)) may differ in the last bits.
            assert!(
                (u - expected).abs() <= 4.0 * f64::EPSILON,
                "{w2} {w3} {w4} {x}: {u} vs {expected}"
            );
            assert_eq!(m, quadratic(w2, w3, w4, x, u));
            // Where A is concave and the vertex is in range, both readings agree exactly.
            if w4 < 0.0 {
                assert_eq!((u, m), greedy(Reading::Box, w2, w3, w4, x));
            }
        }
        // The edge cases, exactly.
        assert_eq!(greedy(Reading::Linear, 0.0, 1.0, 0.0, 0.5).0, -1.0);
        assert_eq!(greedy(Reading::Linear, 0.0, 1.0, -0.0, 0.5).0, 1.0);
        assert_eq!(greedy(Reading::Linear, 0.0, 1.0, 0.0, 0.0).0, 0.0);
        assert_eq!(greedy(Reading::Linear, 0.0, 0.0, 0.0, 0.5).0, 0.0);
        assert_eq!(greedy(Reading::Linear, 0.0, 1.0, 1.0, 0.5).0, -0.25);
        // The box reading at the same w4 > 0 takes the end point that maximizes.
        assert_eq!(greedy(Reading::Box, 0.0, 1.0, 1.0, 0.5).0, 1.0);
        assert_eq!(greedy(Reading::Box, 0.0, 1.0, 0.0, 0.0).0, 1.0);
    }

    #[test]
    fn one_draw_explores_with_probability_p_and_a_uniform_action() {
        let mut g = rng::generator(3);
        for p in [0.0, 1e-3, 0.3, 0.5, 0.9, 1.0] {
            let e = Exploration::new(p);
            let t = (p * 2f64.powi(32)).ceil();
            let n = 400_000;
            let (mut explored, mut s, mut s2) = (0usize, 0.0, 0.0);
            for _ in 0..n {
                let r = rng::next(&mut g);
                let k = (r & 0xffff_ffff) as f64;
                let (coin, u) = e.draw(r);
                assert_eq!(coin, k < t, "p={p}");
                if coin {
                    assert!((-1.0..=1.0).contains(&u), "p={p}: {u}");
                    // 2 k / t - 1 up to the rounding of 2^33 / t and of the fused step.
                    assert!(
                        (u - (2.0 * k / t - 1.0)).abs() <= 4.0 * f64::EPSILON,
                        "p={p}"
                    );
                    explored += 1;
                    s += u;
                    s2 += u * u;
                }
            }
            let freq = explored as f64 / n as f64;
            assert!((freq - p).abs() < 5.0 * (p * (1.0 - p) / n as f64).sqrt() + 1e-9);
            if explored > 10_000 {
                let m = explored as f64;
                // Uniform on [-1, 1]: mean 0, E[u^2] = 1/3, within 5 standard errors.
                assert!((s / m).abs() < 5.0 * (1.0 / (3.0 * m)).sqrt(), "p={p}");
                assert!((s2 / m - 1.0 / 3.0).abs() < 5.0 * (4.0 / (45.0 * m)).sqrt());
            }
        }
        // At p = 0.5 the action is k 2^-30 - 1, exactly.
        let e = Exploration::new(0.5);
        for _ in 0..1000 {
            let r = rng::next(&mut g);
            if let (true, u) = e.draw(r) {
                assert_eq!(u, (r & 0xffff_ffff) as f64 * 2f64.powi(-30) - 1.0);
            }
        }
        // The largest value that explores stays in [-1, 1] for awkward p; p = 1 always does.
        for p in [1.0 / 3.0, 0.7, 1.0 - 1e-9, 1e-9, 1.0] {
            let k_max = (p * 2f64.powi(32)).ceil() as u64 - 1;
            let (coin, u) = Exploration::new(p).draw(0xdead_beef_0000_0000 | k_max);
            assert!(coin && u <= 1.0, "p={p}: {u}");
        }
        assert!(Exploration::new(1.0).draw(u64::MAX).0);
        assert!(!Exploration::new(0.0).draw(0).0);
    }

    #[test]
    fn a_saved_state_restores_all_or_nothing() {
        let config = |n| QLearningConfig {
            n_systems: n,
            dt: 0.1,
            gamma: 0.9,
            alpha: 0.5,
            reward_noise_std: 0.1,
            explore_prob: 0.5,
            seed: 4,
            maximizer: Reading::Box,
            divergence_bound: None,
        };
        let mut a = QLearning::new(config(10)).unwrap();
        a.learn(50, None);
        let saved = a.save().unwrap();
        let mut b = QLearning::new(config(10)).unwrap();
        assert!(b.restore(&saved).is_ok());
        assert_eq!(b.save().unwrap(), saved);
        a.learn(50, None);
        b.learn(50, None);
        assert_eq!(a.save().unwrap(), b.save().unwrap());
        // Another number of systems: refused, and nothing changed.
        let mut c = QLearning::new(config(11)).unwrap();
        let before = c.save().unwrap();
        assert!(c.restore(&saved).is_err());
        assert_eq!(c.save().unwrap(), before);
        let state = b.save().unwrap();
        let mut bad = saved.clone();
        bad.diverged.pop();
        // Each kind of bad content: refused, and nothing changed.
        let mut nan = saved.clone();
        nan.weights[8..16].copy_from_slice(&f64::NAN.to_le_bytes());
        let mut flag = saved.clone();
        flag.diverged[2] = 0xff;
        let mut zero = saved.clone();
        zero.streams[32..64].fill(0);
        for bad in [bad, nan, flag, zero] {
            assert!(b.restore(&bad).is_err());
            assert_eq!(b.save().unwrap(), state);
        }
        // A weight beyond an explicit bound is refused too.
        let mut bounded = config(10);
        bounded.divergence_bound = Some(1e-6);
        let mut d = QLearning::new(bounded).unwrap();
        let mut big = d.save().unwrap();
        big.weights[0..8].copy_from_slice(&1.0f64.to_le_bytes());
        assert!(d.restore(&big).unwrap_err().contains("divergence_bound"));
    }
}
