//! Advantage updating (notes section 4): the learning updates 11 and 12 (or 14 and 12 in
//! continuous time) and the normalizing update 13, for a batch of independent learners.

use std::ops::Range;

use super::lanes::{self, BLOCK, LANES, Level, Words, frozen_mask};
use super::{
    Kernel, Maximizer, N_STREAMS, STREAM_NOISE, STREAM_NORMALIZE, STREAM_PROTOCOL, Stop,
    Transition, Watch, check_explore_prob, check_n_systems, check_noise, check_rate, greedy,
    initial_weights, quadratic, system_streams, watch_add, watch_diverged, within,
};
use crate::lqr::{self, Lqr, OptimalSolution, ParamError};
use crate::rng::{self, Generator};

/// What a batch of advantage-updating learners is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdvantageConfig {
    pub n_systems: usize,
    /// The time step; 0 means continuous time (update 14).
    pub dt: f64,
    pub gamma: f64,
    /// The rate of the learning update 11 (or 14).
    pub alpha: f64,
    /// The rate of the value update 12.
    pub beta: f64,
    /// The rate of the normalizing update 13.
    pub omega: f64,
    /// The std of Gaussian noise added to each reinforcement of the protocol (to R_dt, or to
    /// the rate r at dt = 0).
    pub reward_noise_std: f64,
    pub explore_prob: f64,
    /// Normalizing updates per learning update (0: learning only).
    pub normalizations_per_step: u32,
    pub seed: u64,
}

impl AdvantageConfig {
    pub fn validate(self) -> Result<Self, ParamError> {
        check_n_systems(self.n_systems)?;
        lqr::check_dt(self.dt)?;
        lqr::check_gamma(self.gamma)?;
        check_rate("alpha", self.alpha)?;
        check_rate("beta", self.beta)?;
        check_rate("omega", self.omega)?;
        check_noise(self.reward_noise_std)?;
        check_explore_prob(self.explore_prob)?;
        Ok(self)
    }
}

/// The per-batch constants of the updates, copied into the kernels.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Consts {
    transition: Transition,
    continuous: bool,
    step_discount: f64,
    inv_dt: f64,
    ln_gamma: f64,
    alpha: f64,
    /// beta / alpha: update 12's rate and its 1 / alpha, folded into one factor.
    beta_over_alpha: f64,
    omega: f64,
    bound: f64,
}

impl Consts {
    /// Update 11 (or 14 at dt = 0), then update 12, on one transition; `w` = [w1, w2, w3, w4].
    ///
    /// (11) A(x,u) <-alpha- A_ref_old(x) + [R + gamma^dt V(x') - V(x)] / dt
    /// (14) A(x,u) <-alpha- A_ref_old(x) + r(x,u) + ln(gamma) V(x) + V'(x) u
    /// (12) V(x)   <-beta-  V(x) + [A_ref_new(x) - A_ref_old(x)] / alpha
    /// Each `<-` is one gradient step on the squared error with the target held fixed.
    #[inline(always)]
    fn learn(&self, w: [f64; 4], x: f64, u: f64, r: f64, x_next: f64) -> [f64; 4] {
        let aref_old = greedy(w[1], w[2], w[3], x).1;
        if self.continuous {
            self.learn_from::<true>(w, aref_old, x, u, r, x_next).0
        } else {
            self.learn_from::<false>(w, aref_old, x, u, r, x_next).0
        }
    }

    /// [`Self::learn`] given A_ref_old(x) (the kernel has it from choosing the greedy
    /// action); also returns the maximizer of the updated A, which the normalizing update
    /// that follows reuses (same weights, so the same reciprocal of w4). CONTINUOUS is
    /// `self.continuous`, a const so that the kernel's loop has no branch.
    #[inline(always)]
    fn learn_from<const CONTINUOUS: bool>(
        &self,
        w: [f64; 4],
        aref_old: f64,
        x: f64,
        u: f64,
        r: f64,
        x_next: f64,
    ) -> ([f64; 4], Maximizer) {
        let [w1, w2, w3, w4] = w;
        let target = if CONTINUOUS {
            aref_old + r + self.ln_gamma * (w1 * (x * x)) + 2.0 * w1 * x * u
        } else {
            // gamma^dt V(x') - V(x) = w1 (gamma^dt x'^2 - x^2): one multiplication by w1.
            let dv = self.step_discount.mul_add(x_next * x_next, -(x * x));
            w1.mul_add(dv, r).mul_add(self.inv_dt, aref_old)
        };
        let a = self.alpha * (target - quadratic(w2, w3, w4, x, u));
        let (w2, w3, w4) = (
            a.mul_add(x * x, w2),
            a.mul_add(x * u, w3),
            a.mul_add(u * u, w4),
        );
        let new = Maximizer::new(w2, w3, w4);
        let (_, aref_new) = new.at(x);
        let w1 = ((aref_new - aref_old) * self.beta_over_alpha).mul_add(x * x, w1);
        ([w1, w2, w3, w4], new)
    }

    /// Update 13 in state `x` with action `u`: A(x,u) <-omega- A(x,u) - A_ref(x), whose
    /// error is -A_ref(x).
    #[inline(always)]
    fn normalize(&self, w: [f64; 4], x: f64, u: f64) -> [f64; 4] {
        self.normalize_with(w, &Maximizer::new(w[1], w[2], w[3]), x, u)
    }

    /// [`Self::normalize`] with `m`, the maximizer of w's A.
    #[inline(always)]
    fn normalize_with(&self, w: [f64; 4], m: &Maximizer, x: f64, u: f64) -> [f64; 4] {
        let [w1, w2, w3, w4] = w;
        let (_, aref) = m.at(x);
        let a = -self.omega * aref;
        [
            w1,
            a.mul_add(x * x, w2),
            a.mul_add(x * u, w3),
            a.mul_add(u * u, w4),
        ]
    }
}

/// `n_systems` independent advantage-updating learners with V(x) = w1 x^2 and
/// A(x, u) = w2 x^2 + w3 x u + w4 u^2, run with the paper's protocol.
#[derive(Debug, Clone)]
pub struct AdvantageUpdating {
    config: AdvantageConfig,
    consts: Consts,
    solution: OptimalSolution,
    pub w1: Vec<f64>,
    pub w2: Vec<f64>,
    pub w3: Vec<f64>,
    pub w4: Vec<f64>,
    pub diverged: Vec<bool>,
    streams: Vec<[Generator; N_STREAMS]>,
    steps_taken: u64,
    /// The instruction set the kernel runs with (the same numbers at every level).
    pub(crate) level: Level,
}

impl AdvantageUpdating {
    pub fn new(config: AdvantageConfig) -> Result<Self, ParamError> {
        let c = config.validate()?;
        let model = Lqr::new(c.dt, c.gamma)?;
        let solution = OptimalSolution::new(c.dt, c.gamma)?;
        let (k1, k2, k3) = (solution.k1, solution.k2, solution.k3);
        // The optimal weights: w1 = -k2, (w2, w3, w4) = -k3 (k1^2, 2 k1, 1).
        let largest = k2.max(k3 * k1 * k1).max(2.0 * k3 * k1).max(k3);
        let consts = Consts {
            transition: Transition::new(&model),
            continuous: c.dt == 0.0,
            step_discount: model.step_discount(),
            inv_dt: if c.dt > 0.0 { 1.0 / c.dt } else { 0.0 },
            ln_gamma: c.gamma.ln(),
            alpha: c.alpha,
            beta_over_alpha: c.beta / c.alpha,
            omega: c.omega,
            bound: super::DIVERGENCE_FACTOR * (1.0 + largest),
        };
        let mut streams = system_streams(c.seed, c.n_systems);
        // A first, in the order Q-learning draws its Q weights, then V.
        let mut w = initial_weights(&mut streams, 4).into_iter();
        let (w2, w3, w4, w1) = (
            w.next().unwrap_or_default(),
            w.next().unwrap_or_default(),
            w.next().unwrap_or_default(),
            w.next().unwrap_or_default(),
        );
        Ok(Self {
            config: c,
            consts,
            solution,
            w1,
            w2,
            w3,
            w4,
            diverged: vec![false; c.n_systems],
            streams,
            steps_taken: 0,
            level: lanes::level(),
        })
    }

    pub fn config(&self) -> &AdvantageConfig {
        &self.config
    }

    pub fn solution(&self) -> &OptimalSolution {
        &self.solution
    }

    pub fn n_systems(&self) -> usize {
        self.config.n_systems
    }

    /// The divergence bound on |w| (see the module documentation of `learners`).
    pub fn divergence_bound(&self) -> f64 {
        self.consts.bound
    }

    pub fn steps_taken(&self) -> u64 {
        self.steps_taken
    }

    pub fn set_steps_taken(&mut self, steps: u64) {
        self.steps_taken = steps;
    }

    /// k_hat = w3 / (2 w4) for every system.
    pub fn policy_gains(&self) -> Vec<f64> {
        super::policy_gains(&self.w3, &self.w4)
    }

    /// Mean |k_hat - k1| over the systems that have not diverged ([`super::policy_error`]).
    pub fn policy_error(&self) -> f64 {
        super::policy_error(&self.w3, &self.w4, &self.diverged, self.solution.k1)
    }

    /// Runs up to `max_steps` protocol time steps (see [`super::run`]).
    pub fn learn(&mut self, max_steps: u64, tol: Option<f64>) -> (u64, Option<Stop>) {
        super::run(self, max_steps, tol)
    }

    /// One learning update (11 and 12, or 14 and 12 at dt = 0) for every system from the
    /// given transitions, each followed by `normalizations_per_step` normalizing updates at
    /// states and actions drawn uniformly in [-1, 1] from the system's own stream. `r` is
    /// R_dt for dt > 0 and the rate r(x, u) at dt = 0, where `x_next` is not used.
    /// Slices have length n_systems; diverged systems are left alone.
    pub fn update(&mut self, x: &[f64], u: &[f64], r: &[f64], x_next: &[f64]) {
        update_systems(
            self.level,
            &self.consts,
            self.config.normalizations_per_step,
            [x, u, r, x_next],
            [&mut self.w1, &mut self.w2, &mut self.w3, &mut self.w4],
            &mut self.diverged,
            &mut self.streams,
        );
        self.steps_taken += 1;
    }

    /// One normalizing update (13) for every system at the given states and actions.
    pub fn normalize(&mut self, x: &[f64], u: &[f64]) {
        normalize_systems(
            self.level,
            &self.consts,
            [x, u],
            [&mut self.w1, &mut self.w2, &mut self.w3, &mut self.w4],
            &mut self.diverged,
        );
    }

    /// Each system's greedy action at its `x` (argmax of A over [-1, 1]), or, with
    /// `explore`, a uniform action with probability `explore_prob` instead.
    pub fn act(&mut self, x: &[f64], explore: bool) -> Vec<f64> {
        let p = self.config.explore_prob;
        super::act(
            (&self.w2, &self.w3, &self.w4),
            x,
            explore.then_some((p, self.streams.as_mut_slice())),
        )
    }

    /// V(x) = w1 x^2 for every system.
    pub fn value(&self, x: &[f64]) -> Vec<f64> {
        x.iter().zip(&self.w1).map(|(&x, &w)| w * x * x).collect()
    }

    /// A(x, u) for every system.
    pub fn advantage(&self, x: &[f64], u: &[f64]) -> Vec<f64> {
        (0..x.len())
            .map(|i| quadratic(self.w2[i], self.w3[i], self.w4[i], x[i], u[i]))
            .collect()
    }

    /// A_ref(x) = max over u in [-1, 1] of A(x, u) (eq. 10) for every system.
    pub fn advantage_ref(&self, x: &[f64]) -> Vec<f64> {
        (0..x.len())
            .map(|i| greedy(self.w2[i], self.w3[i], self.w4[i], x[i]).1)
            .collect()
    }

    pub fn streams_bytes(&self) -> Vec<u8> {
        super::streams_to_bytes(&self.streams)
    }

    /// Restores the generators saved by [`Self::streams_bytes`]; false if the length is wrong.
    pub fn set_streams_bytes(&mut self, bytes: &[u8]) -> bool {
        match super::streams_from_bytes(bytes, self.config.n_systems) {
            Some(s) => {
                self.streams = s;
                true
            }
            None => false,
        }
    }
}

impl Kernel for AdvantageUpdating {
    fn n_systems(&self) -> usize {
        self.config.n_systems
    }

    fn any_diverged(&self) -> bool {
        self.diverged.iter().any(|&d| d)
    }

    fn add_steps(&mut self, steps: u64) {
        self.steps_taken += steps;
    }

    fn run_block(&mut self, range: Range<usize>, steps: usize, mut watch: Option<&mut Watch>) {
        let c = self.consts;
        let k1 = self.solution.k1;
        let coin = lanes::coin_threshold(self.config.explore_prob);
        let noise_std = self.config.reward_noise_std;
        let norms = self.config.normalizations_per_step;
        let len = range.len();
        debug_assert!(len <= BLOCK);
        let lanes = len.next_multiple_of(LANES).min(BLOCK);
        let streams = &mut self.streams[range.clone()];
        let mut gp = Words::load(streams, STREAM_PROTOCOL);
        let mut gn = Words::load(streams, STREAM_NORMALIZE);
        let mut w = [[0.0; BLOCK]; 4];
        for (k, src) in [&self.w1, &self.w2, &self.w3, &self.w4]
            .into_iter()
            .enumerate()
        {
            w[k][..len].copy_from_slice(&src[range.clone()]);
        }
        let mut frozen = [0u64; BLOCK];
        for (f, &d) in frozen.iter_mut().zip(&self.diverged[range.clone()]) {
            *f = frozen_mask(d);
        }
        // The padding systems len..lanes copy the last system, so that they compute on
        // ordinary numbers; they are never stored back.
        for j in len..lanes {
            for wk in w.iter_mut() {
                wk[j] = wk[len - 1];
            }
            frozen[j] = frozen[len - 1];
        }
        gp.pad(len, lanes);
        gn.pad(len, lanes);
        let mut noise = [0.0; BLOCK];
        for s in 0..steps {
            if noise_std > 0.0 {
                for j in 0..len {
                    if frozen[j] == 0 {
                        noise[j] = noise_std * rng::normal(&mut streams[j][STREAM_NOISE]);
                    }
                }
            }
            // Only the criterion needs to know which systems diverged during the step.
            let before = if watch.is_some() { frozen } else { [0; BLOCK] };
            // Until a system of the block diverges, the kernel need not mask anything.
            // (A branch-free fold: an early-exit `any` costs a branch per system.)
            let any_frozen = frozen[..len].iter().fold(0, |a, &f| a | f) != 0;
            let step = match (c.continuous, norms, any_frozen) {
                (false, 0, false) => step_block::<false, 0, false>,
                (false, 1, false) => step_block::<false, 1, false>,
                (false, _, false) => step_block::<false, 2, false>,
                (true, 0, false) => step_block::<true, 0, false>,
                (true, 1, false) => step_block::<true, 1, false>,
                (true, _, false) => step_block::<true, 2, false>,
                (false, 0, true) => step_block::<false, 0, true>,
                (false, 1, true) => step_block::<false, 1, true>,
                (false, _, true) => step_block::<false, 2, true>,
                (true, 0, true) => step_block::<true, 0, true>,
                (true, 1, true) => step_block::<true, 1, true>,
                (true, _, true) => step_block::<true, 2, true>,
            };
            step(
                self.level,
                &c,
                coin,
                norms,
                lanes,
                &mut w,
                &mut frozen,
                &mut gp,
                &mut gn,
                &noise,
            );
            if let Some(wt) = watch.as_deref_mut() {
                for j in 0..len {
                    if (frozen[j] != 0) != (before[j] != 0) {
                        watch_diverged(&mut Some(&mut *wt), s);
                    } else if frozen[j] == 0 {
                        watch_add(&mut Some(&mut *wt), s, w[2][j], w[3][j], k1);
                    }
                }
            }
        }
        gp.store(streams, STREAM_PROTOCOL);
        gn.store(streams, STREAM_NORMALIZE);
        for (k, dst) in [&mut self.w1, &mut self.w2, &mut self.w3, &mut self.w4]
            .into_iter()
            .enumerate()
        {
            dst[range.clone()].copy_from_slice(&w[k][..len]);
        }
        for (d, &f) in self.diverged[range].iter_mut().zip(&frozen) {
            *d = f != 0;
        }
    }
}

/// [`AdvantageUpdating::update`] over the systems, compiled per instruction-set level like
/// the kernels (for its fused multiply-adds); `t` = [x, u, r, x_next].
#[inline(always)]
fn update_body(
    c: &Consts,
    norms: u32,
    t: [&[f64]; 4],
    w: [&mut [f64]; 4],
    diverged: &mut [bool],
    streams: &mut [[Generator; N_STREAMS]],
) {
    let [x, u, r, x_next] = t;
    let [w1, w2, w3, w4] = w;
    for i in 0..diverged.len() {
        if diverged[i] {
            continue;
        }
        let xn = if c.continuous { x[i] } else { x_next[i] };
        let mut out = c.learn([w1[i], w2[i], w3[i], w4[i]], x[i], u[i], r[i], xn);
        let g = &mut streams[i][STREAM_NORMALIZE];
        for _ in 0..norms {
            let xs = rng::uniform(g, -1.0, 1.0);
            let us = rng::uniform(g, -1.0, 1.0);
            out = c.normalize(out, xs, us);
        }
        if within(c.bound, &out) {
            [w1[i], w2[i], w3[i], w4[i]] = out;
        } else {
            diverged[i] = true;
        }
    }
}

lanes::multiversion!(
    update_systems,
    update_body,
    [],
    (
        c: &Consts,
        norms: u32,
        t: [&[f64]; 4],
        w: [&mut [f64]; 4],
        diverged: &mut [bool],
        streams: &mut [[Generator; N_STREAMS]],
    )
);

/// [`AdvantageUpdating::normalize`] over the systems, per instruction-set level.
#[inline(always)]
fn normalize_body(c: &Consts, t: [&[f64]; 2], w: [&mut [f64]; 4], diverged: &mut [bool]) {
    let [x, u] = t;
    let [w1, w2, w3, w4] = w;
    for i in 0..diverged.len() {
        if !diverged[i] {
            let out = c.normalize([w1[i], w2[i], w3[i], w4[i]], x[i], u[i]);
            if within(c.bound, &out) {
                [w1[i], w2[i], w3[i], w4[i]] = out;
            } else {
                diverged[i] = true;
            }
        }
    }
}

lanes::multiversion!(
    normalize_systems,
    normalize_body,
    [],
    (c: &Consts, t: [&[f64]; 2], w: [&mut [f64]; 4], diverged: &mut [bool])
);

/// One protocol time step for the first `lanes` systems of a block (a multiple of LANES),
/// written as one loop over the systems without data-dependent control flow, so that it
/// vectorizes across systems with everything of a system in registers: draws, learning
/// update, normalizing update and divergence check. Frozen (diverged) systems
/// compute too, but neither their weights nor their generators change.
///
/// The branches that are the same for every system are const parameters, so each case is
/// its own loop: CONTINUOUS (update 14 instead of 11) and NORMS, the normalizing updates
/// per step: 0, 1 (fused into the loop), or 2 meaning `norms` >= 2 (the first fused, the
/// others in passes of their own, then the check); and FROZEN, whether some system of the
/// block may be frozen: without, no system's generators or weights need masking, only the
/// divergence check's.
#[inline(always)]
#[allow(clippy::too_many_arguments, clippy::needless_range_loop)]
fn step_block_body<const CONTINUOUS: bool, const NORMS: u8, const FROZEN: bool>(
    c: &Consts,
    coin: u64,
    norms: u32,
    lanes: usize,
    w: &mut [[f64; BLOCK]; 4],
    frozen: &mut [u64; BLOCK],
    gp: &mut Words,
    gn: &mut Words,
    noise: &[f64; BLOCK],
) {
    let lanes = lanes.min(BLOCK);
    // Where the learning update leaves the weights when more normalizations follow.
    let mut nw = [[0.0; BLOCK]; 4];
    for j in 0..lanes {
        let f = FROZEN && frozen[j] != 0;
        let mut st = gp.get(j);
        let x = lanes::symmetric(lanes::next(&mut st));
        let explore = lanes::below(lanes::next(&mut st), coin);
        let u_explore = lanes::symmetric(lanes::next(&mut st));
        gp.set_unless(j, f, st);
        let wj = [w[0][j], w[1][j], w[2][j], w[3][j]];
        let (u_greedy, aref_old) = Maximizer::new(wj[1], wj[2], wj[3]).at(x);
        let u = if explore { u_explore } else { u_greedy };
        let (x_next, r) = if CONTINUOUS {
            (x, Lqr::reward_rate(x, u))
        } else {
            c.transition.step(x, u, u * u)
        };
        let (mut out, new) = c.learn_from::<CONTINUOUS>(wj, aref_old, x, u, r + noise[j], x_next);
        if NORMS >= 1 {
            let mut st = gn.get(j);
            let xs = lanes::symmetric(lanes::next(&mut st));
            let us = lanes::symmetric(lanes::next(&mut st));
            gn.set_unless(j, f, st);
            out = c.normalize_with(out, &new, xs, us);
        }
        if NORMS >= 2 {
            for k in 0..4 {
                nw[k][j] = out[k];
            }
        } else {
            commit::<FROZEN>(c.bound, j, out, w, frozen);
        }
    }
    if NORMS >= 2 {
        for _ in 1..norms {
            for j in 0..lanes {
                let mut st = gn.get(j);
                let xs = lanes::symmetric(lanes::next(&mut st));
                let us = lanes::symmetric(lanes::next(&mut st));
                gn.set_unless(j, FROZEN && frozen[j] != 0, st);
                let out = c.normalize([nw[0][j], nw[1][j], nw[2][j], nw[3][j]], xs, us);
                for k in 0..4 {
                    nw[k][j] = out[k];
                }
            }
        }
        for j in 0..lanes {
            commit::<FROZEN>(
                c.bound,
                j,
                [nw[0][j], nw[1][j], nw[2][j], nw[3][j]],
                w,
                frozen,
            );
        }
    }
}

/// Stores system j's updated weights `out`, unless it is frozen or `out` diverges, in which
/// case it becomes (or stays) frozen with its old weights. Without FROZEN, no system of the
/// block was frozen before this step.
#[inline(always)]
fn commit<const FROZEN: bool>(
    bound: f64,
    j: usize,
    out: [f64; 4],
    w: &mut [[f64; BLOCK]; 4],
    frozen: &mut [u64; BLOCK],
) {
    let keep = (FROZEN && frozen[j] != 0) | !within(bound, &out);
    for k in 0..4 {
        w[k][j] = if keep { w[k][j] } else { out[k] };
    }
    frozen[j] = frozen_mask(keep);
}

lanes::multiversion!(
    step_block,
    step_block_body,
    [const CONTINUOUS: bool, const NORMS: u8, const FROZEN: bool],
    (
        c: &Consts,
        coin: u64,
        norms: u32,
        lanes: usize,
        w: &mut [[f64; BLOCK]; 4],
        frozen: &mut [u64; BLOCK],
        gp: &mut Words,
        gn: &mut Words,
        noise: &[f64; BLOCK],
    )
);

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) fn config(dt: f64) -> AdvantageConfig {
        AdvantageConfig {
            n_systems: 20,
            dt,
            gamma: 0.9,
            alpha: 0.5,
            beta: 0.5,
            omega: 0.5,
            reward_noise_std: 0.0,
            explore_prob: 0.5,
            normalizations_per_step: 1,
            seed: 1,
        }
    }

    fn set_optimal(l: &mut AdvantageUpdating) {
        let s = *l.solution();
        l.w1.fill(-s.k2);
        l.w2.fill(-s.k3 * s.k1 * s.k1);
        l.w3.fill(-2.0 * s.k3 * s.k1);
        l.w4.fill(-s.k3);
    }

    #[test]
    fn the_optimum_is_a_fixed_point_of_the_protocol() {
        for dt in [0.0, 0.03, 0.3] {
            let mut l = AdvantageUpdating::new(config(dt)).unwrap();
            set_optimal(&mut l);
            let before = (l.w1.clone(), l.w2.clone(), l.w3.clone(), l.w4.clone());
            l.learn(200, None);
            for (a, b) in [
                (&l.w1, &before.0),
                (&l.w2, &before.1),
                (&l.w3, &before.2),
                (&l.w4, &before.3),
            ] {
                for (x, y) in a.iter().zip(b) {
                    assert!((x - y).abs() < 1e-12, "dt={dt}: {x} vs {y}");
                }
            }
        }
    }

    #[test]
    fn learns_the_optimal_gain() {
        for dt in [0.0, 0.1] {
            let mut l = AdvantageUpdating::new(config(dt)).unwrap();
            let (steps, stop) = l.learn(100_000, Some(0.01));
            assert_eq!(stop, Some(Stop::Learned), "dt={dt}: {}", l.policy_error());
            assert_eq!(l.steps_taken(), steps);
            assert!(l.policy_error() < 0.01);
        }
    }

    #[test]
    fn chunking_does_not_change_the_numbers() {
        let mut a = AdvantageUpdating::new(config(0.03)).unwrap();
        let mut b = a.clone();
        a.learn(300, None);
        for _ in 0..3 {
            b.learn(100, Some(1e-300));
        }
        assert_eq!(a.w3, b.w3);
        assert_eq!(a.w1, b.w1);
        assert_eq!(a.steps_taken(), b.steps_taken());
    }

    #[test]
    fn a_huge_rate_diverges_without_nan() {
        let mut c = config(0.03);
        c.alpha = 1e4;
        let mut l = AdvantageUpdating::new(c).unwrap();
        let (_, stop) = l.learn(1000, Some(0.01));
        assert_eq!(stop, Some(Stop::Diverged));
        l.learn(1000, None);
        assert!(l.diverged.iter().all(|&d| d));
        for w in [&l.w1, &l.w2, &l.w3, &l.w4] {
            assert!(w.iter().all(|v| v.abs() <= l.divergence_bound()));
        }
        assert!(!l.policy_error().is_nan());
    }

    /// The protocol written plainly, one system after another with the project's generator,
    /// against the vectorized kernel at every instruction-set level this CPU has.
    #[test]
    fn the_kernel_is_the_plain_protocol_bit_for_bit() {
        let mut c = config(0.3);
        c.n_systems = 70; // a full block and a partial one
        c.reward_noise_std = 0.05;
        c.normalizations_per_step = 2;
        (c.alpha, c.beta, c.omega) = (0.1, 0.1, 0.1); // no divergence: the reference has none
        let mut levels = vec![Level::Baseline];
        if lanes::level() != Level::Baseline {
            levels.push(lanes::level());
        }
        #[cfg(target_arch = "x86_64")]
        if lanes::level() == Level::Avx512 {
            levels.push(Level::Avx2);
        }
        // System 3 starts frozen, so block 0 runs the masked kernel and block 1 (systems
        // 64..70, padded to 72) the unmasked one.
        let frozen = 3;
        let reference = {
            let mut l = AdvantageUpdating::new(c).unwrap();
            l.diverged[frozen] = true;
            let k = l.consts;
            for _ in 0..300 {
                for i in (0..c.n_systems).filter(|&i| i != frozen) {
                    let st = &mut l.streams[i];
                    let g = &mut st[STREAM_PROTOCOL];
                    let x = rng::uniform(g, -1.0, 1.0);
                    let explore = rng::unit(g) < c.explore_prob;
                    let ue = rng::uniform(g, -1.0, 1.0);
                    let noise = c.reward_noise_std * rng::normal(&mut st[STREAM_NOISE]);
                    let w = [l.w1[i], l.w2[i], l.w3[i], l.w4[i]];
                    let u = if explore {
                        ue
                    } else {
                        greedy(w[1], w[2], w[3], x).0
                    };
                    let (xn, r) = k.transition.step(x, u, u * u);
                    let mut w = k.learn(w, x, u, r + noise, xn);
                    for _ in 0..2 {
                        let g = &mut st[STREAM_NORMALIZE];
                        let (xs, us) = (rng::uniform(g, -1.0, 1.0), rng::uniform(g, -1.0, 1.0));
                        w = k.normalize(w, xs, us);
                    }
                    [l.w1[i], l.w2[i], l.w3[i], l.w4[i]] = w;
                }
            }
            l
        };
        for level in levels {
            let mut l = AdvantageUpdating::new(c).unwrap();
            l.level = level;
            l.diverged[frozen] = true;
            l.learn(300, None);
            assert_eq!(l.diverged.iter().filter(|&&d| d).count(), 1);
            assert_eq!(l.w1, reference.w1, "{level:?}");
            assert_eq!(l.w3, reference.w3, "{level:?}");
            assert_eq!(l.w4, reference.w4, "{level:?}");
            assert_eq!(l.streams_bytes(), reference.streams_bytes(), "{level:?}");
        }
    }

    #[test]
    fn bad_config_names_the_argument() {
        let mut c = config(0.03);
        c.omega = -1.0;
        assert_eq!(AdvantageUpdating::new(c).unwrap_err().name, "omega");
        let mut c = config(0.03);
        c.explore_prob = 1.5;
        assert_eq!(AdvantageUpdating::new(c).unwrap_err().name, "explore_prob");
        let mut c = config(0.03);
        c.n_systems = 0;
        assert_eq!(AdvantageUpdating::new(c).unwrap_err().name, "n_systems");
    }
}
