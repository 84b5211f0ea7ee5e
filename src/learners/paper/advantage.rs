//! Advantage updating (notes section 4): the learning updates 11 and 12 (or 14 and 12 in
//! continuous time) and the normalizing update 13, for a batch of independent learners.

use super::{
    BlockState, Exploration, Maximizer, PaperLearner, drive_block, load_columns, quadratic,
    store_columns,
};
use crate::error::ParamError;
use crate::learners::Reading;
use crate::learners::Threads;
use crate::learners::batch::{Batch, Batched, Layout, Split};
use crate::learners::checks::{
    check_divergence_bound, check_explore_prob, check_n_systems, check_noise, check_rate,
    weight_bound, within,
};
use crate::learners::stopping::{self, Kernel, RunBlock, Stop, Watch};
use crate::learners::streams::{N_STREAMS, STREAM_NORMALIZE, STREAM_PROTOCOL};
use crate::rng::lanes::{self, BLOCK, Col, LANES, Level, Words, frozen_mask};
use crate::rng::{self, Generator};
use crate::systems::{self, OptimalSolution, PaperSystem};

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
    /// The reading of the greedy action and maximum ([`Reading`]).
    pub maximizer: Reading,
    /// None (the paper's: only non-finite weights diverge) or a bound on |w|.
    pub divergence_bound: Option<f64>,
}

impl AdvantageConfig {
    pub fn validate(self) -> Result<Self, ParamError> {
        check_n_systems(self.n_systems)?;
        systems::check_dt(self.dt)?;
        systems::check_gamma(self.gamma)?;
        check_rate("alpha", self.alpha)?;
        check_rate("beta", self.beta)?;
        check_rate("omega", self.omega)?;
        check_noise(self.reward_noise_std)?;
        check_explore_prob(self.explore_prob)?;
        check_divergence_bound(self.divergence_bound)?;
        // Update 12 multiplies by beta / alpha: a pair of valid rates whose ratio overflows
        // would turn every value update into inf and report a slow learner as diverged.
        if !(self.beta / self.alpha).is_finite() {
            return Err(ParamError::new(
                "alpha",
                format!(
                    "beta / alpha must be finite (update 12 divides by alpha), got beta = {} \
                     and alpha = {}",
                    self.beta, self.alpha
                ),
            ));
        }
        Ok(self)
    }
}

/// The per-batch constants of the updates, copied into the kernels.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Consts {
    continuous: bool,
    step_discount: f64,
    inv_dt: f64,
    ln_gamma: f64,
    alpha: f64,
    /// beta / alpha: update 12's rate and its 1 / alpha, folded into one factor.
    beta_over_alpha: f64,
    omega: f64,
    bound: f64,
    /// The temporal difference on the protocol's own transitions ([`TdForm`]).
    td: TdForm,
}

/// Update 11's temporal difference [R_dt + noise + gamma^dt V(x') - V(x)] / dt on the
/// protocol's transitions, x' = x + dt u and R_dt from eq. 18, written out as a quadratic
/// form in (x, u): P x^2 + Q x u + S u^2 + noise / dt, where each coefficient is linear
/// in w1 (P = p0 + p1 w1, ...). At dt = 0 the same form is update 14's
/// r(x, u) + noise + ln(gamma) V(x) + V'(x) u.
///
/// Mathematically the same as the general form the `update` method uses, with fewer
/// operations in the kernel (no x', no R_dt), and more accurate at small dt: the general
/// form divides gamma^dt x'^2 - x^2, computed to 1e-16, by dt.
#[derive(Debug, Clone, Copy)]
struct TdForm {
    p: [f64; 2],
    q: [f64; 2],
    s: [f64; 2],
    noise: f64,
}

impl TdForm {
    fn new(model: &PaperSystem, gamma: f64) -> Self {
        let dt = model.dt();
        let ln_gamma = gamma.ln();
        if dt == 0.0 {
            // r = -x^2 - u^2, ln(gamma) w1 x^2 and V'(x) u = 2 w1 x u.
            return Self {
                p: [-1.0, ln_gamma],
                q: [0.0, 2.0],
                s: [-1.0, 0.0],
                noise: 1.0,
            };
        }
        // R_dt / dt = -J0 (x + shift u)^2 - curvature u^2, and
        // w1 (g x'^2 - x^2) / dt = w1 [(g - 1) / dt x^2 + 2 g x u + g dt u^2], g = gamma^dt.
        let (j0, shift, g) = (model.integrals.j[0], model.shift(), model.step_discount());
        Self {
            p: [-j0, (dt * ln_gamma).exp_m1() / dt],
            q: [-2.0 * j0 * shift, 2.0 * g],
            s: [-(j0 * shift * shift + model.curvature()), g * dt],
            noise: 1.0 / dt,
        }
    }

    /// The temporal difference for value weight `w1` at the products (x x, x u, u u), plus
    /// `base`. Without NOISY the noise is taken as 0 (the same number, one operation less).
    #[inline(always)]
    fn at<const NOISY: bool>(&self, w1: f64, p: (f64, f64, f64), noise: f64, base: f64) -> f64 {
        let (xx, xu, uu) = p;
        let cp = w1.mul_add(self.p[1], self.p[0]);
        let cq = w1.mul_add(self.q[1], self.q[0]);
        let cs = w1.mul_add(self.s[1], self.s[0]);
        let s = if NOISY {
            cs.mul_add(uu, noise * self.noise)
        } else {
            cs * uu
        };
        // `base` (in the kernel, A_ref_old(x) - A(x, u)) is added last: it is the longest
        // chain of arithmetic into the sum.
        cp.mul_add(xx, cq.mul_add(xu, s)) + base
    }
}

impl Consts {
    /// Update 11 (or 14 at dt = 0), then update 12, on one transition; `w` = [w1, w2, w3, w4].
    ///
    /// (11) A(x,u) <-alpha- A_ref_old(x) + [R + gamma^dt V(x') - V(x)] / dt
    /// (14) A(x,u) <-alpha- A_ref_old(x) + r(x,u) + ln(gamma) V(x) + V'(x) u
    /// (12) V(x)   <-beta-  V(x) + [A_ref_new(x) - A_ref_old(x)] / alpha
    /// Each `<-` is one gradient step on the squared error with the target held fixed.
    #[inline(always)]
    fn learn<const LINEAR: bool>(
        &self,
        w: [f64; 4],
        x: f64,
        u: f64,
        r: f64,
        x_next: f64,
    ) -> [f64; 4] {
        let w1 = w[0];
        self.learn_from::<LINEAR>(w, x, u, |aref_old, a_xu| {
            let target = if self.continuous {
                aref_old + r + self.ln_gamma * (w1 * (x * x)) + 2.0 * w1 * x * u
            } else {
                // gamma^dt V(x') - V(x) = w1 (gamma^dt x'^2 - x^2): one multiplication by w1.
                let dv = self.step_discount.mul_add(x_next * x_next, -(x * x));
                w1.mul_add(dv, r).mul_add(self.inv_dt, aref_old)
            };
            target - a_xu
        })
    }

    /// [`Self::learn`] on the protocol's transition from `x` with action `u` (its own x'
    /// and R_dt, see [`TdForm`]) and reinforcement noise `noise`: what the kernel computes,
    /// written plainly for the tests.
    #[cfg(test)]
    fn learn_protocol<const LINEAR: bool>(
        &self,
        w: [f64; 4],
        x: f64,
        u: f64,
        noise: f64,
    ) -> [f64; 4] {
        self.learn_from::<LINEAR>(w, x, u, |aref_old, a_xu| {
            self.td
                .at::<true>(w[0], (x * x, x * u, u * u), noise, aref_old - a_xu)
        })
    }

    /// Updates 11 (or 14) and 12 given `error`, the error of update 11 (its target minus
    /// A(x, u)) as a function of A_ref_old(x) and A(x, u).
    #[inline(always)]
    fn learn_from<const LINEAR: bool>(
        &self,
        w: [f64; 4],
        x: f64,
        u: f64,
        error: impl FnOnce(f64, f64) -> f64,
    ) -> [f64; 4] {
        let aref_old = Maximizer::<LINEAR>::new(w[1], w[2], w[3]).at(x).1;
        let a_xu = quadratic(w[1], w[2], w[3], x, u);
        let p = (x * x, x * u, u * u);
        let [w2, w3, w4] = self.step_advantage(w, p, error(aref_old, a_xu));
        let aref_new = Maximizer::<LINEAR>::new(w2, w3, w4).at(x).1;
        [self.learn_value(w[0], aref_old, aref_new, p.0), w2, w3, w4]
    }

    /// Update 11 (or 14) on the protocol's transition: the new [w2, w3, w4] given A_ref_old(x)
    /// and A(x, u), which the kernel has from choosing the action.
    #[inline(always)]
    fn learn_advantage_protocol<const NOISY: bool>(
        &self,
        w: [f64; 4],
        aref_old: f64,
        a_xu: f64,
        x: f64,
        u: f64,
        noise: f64,
    ) -> [f64; 3] {
        let p = (x * x, x * u, u * u);
        // target - A(x, u) = [A_ref_old(x) - A(x, u)] + the temporal difference.
        self.step_advantage(w, p, self.td.at::<NOISY>(w[0], p, noise, aref_old - a_xu))
    }

    /// The gradient step of update 11 (or 14) with error `error` at the products
    /// `p` = (x x, x u, u u): the new [w2, w3, w4].
    #[inline(always)]
    fn step_advantage(&self, w: [f64; 4], p: (f64, f64, f64), error: f64) -> [f64; 3] {
        let a = self.alpha * error;
        [
            a.mul_add(p.0, w[1]),
            a.mul_add(p.1, w[2]),
            a.mul_add(p.2, w[3]),
        ]
    }

    /// Update 12: the new w1, given A_ref(x) before and after update 11 (or 14), and x x.
    #[inline(always)]
    fn learn_value(&self, w1: f64, aref_old: f64, aref_new: f64, xx: f64) -> f64 {
        ((aref_new - aref_old) * self.beta_over_alpha).mul_add(xx, w1)
    }

    /// Update 13 in state `x` with action `u`: A(x,u) <-omega- A(x,u) - A_ref(x), whose
    /// error is -A_ref(x).
    #[inline(always)]
    fn normalize<const LINEAR: bool>(&self, w: [f64; 4], x: f64, u: f64) -> [f64; 4] {
        let aref = Maximizer::<LINEAR>::new(w[1], w[2], w[3]).at(x).1;
        self.normalize_from(w, aref, (x * x, x * u, u * u))
    }

    /// [`Self::normalize`] given A_ref(x) and the products `p` = (x x, x u, u u).
    #[inline(always)]
    fn normalize_from(&self, w: [f64; 4], aref: f64, p: (f64, f64, f64)) -> [f64; 4] {
        let [w1, w2, w3, w4] = w;
        let a = -self.omega * aref;
        [
            w1,
            a.mul_add(p.0, w2),
            a.mul_add(p.1, w3),
            a.mul_add(p.2, w4),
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
    /// w1, w2, w3, w4, one per system each.
    batch: Batch<4>,
    /// The instruction set the kernel runs with (the same numbers at every level).
    pub(crate) level: Level,
}

impl AdvantageUpdating {
    pub fn new(config: AdvantageConfig) -> Result<Self, ParamError> {
        let c = config.validate()?;
        let model = PaperSystem::new(c.dt, c.gamma)?;
        let solution = OptimalSolution::new(c.dt, c.gamma)?;
        let consts = Consts {
            continuous: c.dt == 0.0,
            step_discount: model.step_discount(),
            inv_dt: if c.dt > 0.0 { 1.0 / c.dt } else { 0.0 },
            ln_gamma: c.gamma.ln(),
            alpha: c.alpha,
            beta_over_alpha: c.beta / c.alpha,
            omega: c.omega,
            bound: weight_bound(c.divergence_bound),
            td: TdForm::new(&model, c.gamma),
        };
        // A first, in the order Q-learning draws its Q weights, then V; stored (and saved)
        // in the order w1, w2, w3, w4.
        let layout = Layout {
            counts: [1; 4],
            draw: [1, 2, 3, 0],
            zeroed: [false; 4],
        };
        Ok(Self {
            config: c,
            consts,
            solution,
            batch: Batch::new(c.seed, c.n_systems, layout, consts.bound)?,
            level: lanes::level(),
        })
    }

    pub fn config(&self) -> &AdvantageConfig {
        &self.config
    }

    pub fn w1(&self) -> &[f64] {
        self.batch.weights(0)
    }

    /// w1 to change in place (one weight per system; the caller checks [`Self::admits`]).
    pub fn w1_mut(&mut self) -> &mut [f64] {
        self.batch.weights_mut(0)
    }

    /// Runs up to `max_steps` protocol time steps on one thread (see [`stopping::run`]).
    pub fn learn(&mut self, max_steps: u64, tol: Option<f64>) -> (u64, Option<Stop>) {
        self.learn_on(max_steps, tol, Threads::ONE)
    }

    /// [`Self::learn`] on `threads`: the same bits for every thread count.
    pub fn learn_on(
        &mut self,
        max_steps: u64,
        tol: Option<f64>,
        threads: Threads,
    ) -> (u64, Option<Stop>) {
        stopping::run(self, max_steps, tol, threads)
    }

    /// One learning update (11 and 12, or 14 and 12 at dt = 0) for every system from the
    /// given transitions, each followed by `normalizations_per_step` normalizing updates at
    /// states and actions drawn uniformly in [-1, 1] from the system's own stream. `r` is
    /// R_dt for dt > 0 and the rate r(x, u) at dt = 0, where `x_next` is not used.
    /// Slices have length n_systems; diverged systems are left alone.
    pub fn update(&mut self, x: &[f64], u: &[f64], r: &[f64], x_next: &[f64]) {
        let run = match self.config.maximizer {
            Reading::Box => update_systems::<false>,
            Reading::Linear => update_systems::<true>,
        };
        let Split {
            weights,
            diverged,
            streams,
        } = self.batch.split_mut();
        run(
            self.level,
            &self.consts,
            self.config.normalizations_per_step,
            [x, u, r, x_next],
            weights,
            diverged,
            streams,
        );
        self.batch.add_steps(1);
    }

    /// One normalizing update (13) for every system at the given states and actions.
    pub fn normalize(&mut self, x: &[f64], u: &[f64]) {
        let run = match self.config.maximizer {
            Reading::Box => normalize_systems::<false>,
            Reading::Linear => normalize_systems::<true>,
        };
        let Split {
            weights, diverged, ..
        } = self.batch.split_mut();
        run(self.level, &self.consts, [x, u], weights, diverged);
    }

    /// V(x) = w1 x^2 for every system.
    pub fn value(&self, x: &[f64]) -> Vec<f64> {
        x.iter().zip(self.w1()).map(|(&x, &w)| w * x * x).collect()
    }

    /// A(x, u) for every system.
    pub fn advantage(&self, x: &[f64], u: &[f64]) -> Vec<f64> {
        self.quadratic_at(x, u)
    }

    /// A_ref(x) (eq. 10) for every system: max over u in [-1, 1] of A(x, u), or A at the
    /// linear policy's action under the linear reading.
    pub fn advantage_ref(&self, x: &[f64]) -> Vec<f64> {
        self.maximum_at(x)
    }
}

impl Batched<4> for AdvantageUpdating {
    fn batch(&self) -> &Batch<4> {
        &self.batch
    }

    fn batch_mut(&mut self) -> &mut Batch<4> {
        &mut self.batch
    }

    fn layout(&self) -> String {
        "AdvantageUpdating of the paper's 1-D system (w1, w2, w3, w4)".into()
    }
}

impl PaperLearner<4> for AdvantageUpdating {
    const W2: usize = 1;

    fn solution(&self) -> &OptimalSolution {
        &self.solution
    }

    fn divergence_bound(&self) -> Option<f64> {
        self.config.divergence_bound
    }

    fn reading(&self) -> Reading {
        self.config.maximizer
    }

    fn explore_prob(&self) -> f64 {
        self.config.explore_prob
    }
}

impl Kernel<4> for AdvantageUpdating {
    type Blocks = Blocks;

    fn blocks(&self) -> Blocks {
        Blocks {
            config: self.config,
            consts: self.consts,
            k1: self.solution.k1,
            level: self.level,
        }
    }
}

/// What [`AdvantageUpdating`]'s blocks share while they run (see [`Kernel::blocks`]).
pub(crate) struct Blocks {
    config: AdvantageConfig,
    consts: Consts,
    k1: f64,
    level: Level,
}

impl RunBlock<4> for Blocks {
    fn run_block(&self, part: Split<'_, 4>, steps: usize, watch: Option<&mut Watch<'_>>) {
        let c = self.consts;
        let norms = self.config.normalizations_per_step;
        let len = part.n_systems();
        let range = 0..len;
        debug_assert!(len <= BLOCK);
        let lanes = len.next_multiple_of(LANES).min(BLOCK);
        let Split {
            weights,
            diverged,
            streams,
        } = part;
        let streams = &mut streams[range.clone()];
        let mut b = Box::new(Block {
            w: [Col::splat(0.0); 4],
            frozen: Col::splat(0),
            gp: Words::load(streams, STREAM_PROTOCOL),
            gn: Words::load(streams, STREAM_NORMALIZE),
            noise: Col::splat(0.0),
            scratch: Scratch::new(),
        });
        load_columns(
            &weights,
            diverged,
            range.clone(),
            lanes,
            &mut b.w,
            &mut b.frozen,
        );
        b.gp.pad(len, lanes);
        b.gn.pad(len, lanes);
        let p = RunParams {
            c,
            exploration: Exploration::new(self.config.explore_prob),
            norms,
            len,
            lanes,
            noise_std: self.config.reward_noise_std,
            k1: self.k1,
        };
        let noisy = p.noise_std > 0.0;
        let run = match self.config.maximizer {
            Reading::Box => runner::<false>(norms, noisy),
            Reading::Linear => runner::<true>(norms, noisy),
        };
        run(self.level, &p, &mut b, streams, steps, watch);
        let Block {
            w, frozen, gp, gn, ..
        } = *b;
        gp.store(streams, STREAM_PROTOCOL);
        gn.store(streams, STREAM_NORMALIZE);
        store_columns(&w, &frozen, weights, diverged, range);
    }
}

/// The kernel for a block: [`run_steps`] for the given reading, normalizations and noise.
type Runner =
    fn(Level, &RunParams, &mut Block, &mut [[Generator; N_STREAMS]], usize, Option<&mut Watch<'_>>);

fn runner<const LINEAR: bool>(norms: u32, noisy: bool) -> Runner {
    match (norms, noisy) {
        (0, false) => run_steps::<0, false, LINEAR>,
        (1, false) => run_steps::<1, false, LINEAR>,
        (_, false) => run_steps::<2, false, LINEAR>,
        (0, true) => run_steps::<0, true, LINEAR>,
        (1, true) => run_steps::<1, true, LINEAR>,
        (_, true) => run_steps::<2, true, LINEAR>,
    }
}

/// [`AdvantageUpdating::update`] over the systems, compiled per instruction-set level like
/// the kernels (for its fused multiply-adds); `t` = [x, u, r, x_next].
#[inline(always)]
fn update_body<const LINEAR: bool>(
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
        let mut out = c.learn::<LINEAR>([w1[i], w2[i], w3[i], w4[i]], x[i], u[i], r[i], xn);
        let g = &mut streams[i][STREAM_NORMALIZE];
        for _ in 0..norms {
            let (xs, us) = rng::pair(g);
            out = c.normalize::<LINEAR>(out, xs, us);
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
    [const LINEAR: bool],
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
fn normalize_body<const LINEAR: bool>(
    c: &Consts,
    t: [&[f64]; 2],
    w: [&mut [f64]; 4],
    diverged: &mut [bool],
) {
    let [x, u] = t;
    let [w1, w2, w3, w4] = w;
    for i in 0..diverged.len() {
        if !diverged[i] {
            let out = c.normalize::<LINEAR>([w1[i], w2[i], w3[i], w4[i]], x[i], u[i]);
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
    [const LINEAR: bool],
    (c: &Consts, t: [&[f64]; 2], w: [&mut [f64]; 4], diverged: &mut [bool])
);

/// One block's state while it runs: weights, frozen flags and generators in lane layout.
pub(crate) struct Block {
    w: [Col<f64>; 4],
    frozen: Col<u64>,
    gp: Words,
    gn: Words,
    noise: Col<f64>,
    scratch: Scratch,
}

/// What stays fixed while a block runs.
pub(crate) struct RunParams {
    c: Consts,
    exploration: Exploration,
    norms: u32,
    /// The block's systems, and that number rounded up to whole vectors (padding).
    len: usize,
    lanes: usize,
    noise_std: f64,
    k1: f64,
}

/// Runs `steps` protocol time steps of one block, adding to `watch` if given. The whole
/// loop over steps is compiled per instruction-set level, so the constants are set up once
/// per block rather than once per step.
#[inline(always)]
fn run_steps_body<const NORMS: u8, const NOISY: bool, const LINEAR: bool>(
    p: &RunParams,
    b: &mut Block,
    streams: &mut [[Generator; N_STREAMS]],
    steps: usize,
    watch: Option<&mut Watch<'_>>,
) {
    let (c, e) = (&p.c, &p.exploration);
    let (norms, lanes) = (p.norms, p.lanes);
    drive_block::<_, NOISY>(
        b,
        p.len,
        p.noise_std,
        p.k1,
        streams,
        steps,
        watch,
        #[inline(always)]
        |b, any| {
            let Block {
                w,
                frozen,
                gp,
                gn,
                noise,
                scratch,
            } = b;
            if any {
                step_block_body::<NORMS, true, NOISY, LINEAR>(
                    c, e, norms, lanes, w, frozen, gp, gn, noise, scratch,
                );
            } else {
                step_block_body::<NORMS, false, NOISY, LINEAR>(
                    c, e, norms, lanes, w, frozen, gp, gn, noise, scratch,
                );
            }
        },
    );
}

impl BlockState for Block {
    fn frozen(&self) -> &Col<u64> {
        &self.frozen
    }

    fn noise_mut(&mut self) -> &mut Col<f64> {
        &mut self.noise
    }

    fn gain_weights(&self, j: usize) -> (f64, f64) {
        (self.w[2][j], self.w[3][j])
    }
}

lanes::multiversion!(
    run_steps,
    run_steps_body,
    [const NORMS: u8, const NOISY: bool, const LINEAR: bool],
    (
        p: &RunParams,
        b: &mut Block,
        streams: &mut [[Generator; N_STREAMS]],
        steps: usize,
        watch: Option<&mut Watch<'_>>,
    )
);

/// The kernel's intermediate columns (see [`step_block_body`]), made once per run of a
/// block rather than zeroed on every step.
#[derive(Clone, Copy)]
pub(crate) struct Scratch {
    x: Col<f64>,
    explore: Col<u64>,
    u: Col<f64>,
    slope: Col<f64>,
    aref_old: Col<f64>,
    a: [Col<f64>; 3],
    xs: Col<f64>,
    us: Col<f64>,
    /// Where the learning update leaves the weights when more normalizations follow.
    nw: [Col<f64>; 4],
}

impl Scratch {
    fn new() -> Self {
        let z = Col::splat(0.0);
        Self {
            x: z,
            explore: Col::splat(0),
            u: z,
            slope: z,
            aref_old: z,
            a: [z; 3],
            xs: z,
            us: z,
            nw: [z; 4],
        }
    }
}

/// One protocol time step for the first `lanes` systems of a block (a multiple of LANES),
/// written as loops over the systems without data-dependent control flow, so that they
/// vectorize across systems: draws, learning update, normalizing update and divergence
/// check. Frozen (diverged) systems compute too, but neither their weights nor their
/// generators change.
///
/// The step is cut into three loops over the block, each a short chain of arithmetic whose
/// results wait in L1 for the next: (1) every draw of the step and the division in the old
/// maximizer, (2) the greedy action, update 11 (or 14, in the protocol's form, see
/// [`TdForm`]) and the division in the new maximizer, (3) update 12, update 13 and the
/// check. In one loop, a system's chain (two divisions deep) was too long for the processor
/// to overlap enough systems. Each system's numbers are computed by the same operations in
/// the same order either way ([`Consts::learn_protocol`] writes them plainly for the tests).
///
/// The branches that are the same for every system are const parameters, so each case is
/// its own loop: LINEAR, the reading of the greedy action ([`Maximizer`]); NORMS, the normalizing updates per step: 0, 1 (fused into the loops), or 2
/// meaning `norms` >= 2 (the first fused, the others in passes of their own, then the
/// check); FROZEN, whether some system of the block may be frozen: without, no system's
/// generators or weights need masking, only the divergence check's; and NOISY, whether the
/// reinforcement has noise.
#[inline(always)]
#[allow(clippy::too_many_arguments, clippy::needless_range_loop)]
fn step_block_body<const NORMS: u8, const FROZEN: bool, const NOISY: bool, const LINEAR: bool>(
    c: &Consts,
    exploration: &Exploration,
    norms: u32,
    lanes: usize,
    w: &mut [Col<f64>; 4],
    frozen: &mut Col<u64>,
    gp: &mut Words,
    gn: &mut Words,
    noise: &Col<f64>,
    scratch: &mut Scratch,
) {
    let lanes = lanes.min(BLOCK);
    let Scratch {
        x,
        explore,
        u,
        slope,
        aref_old,
        a,
        xs,
        us,
        nw,
    } = scratch;
    // (1) Every draw of the step: the protocol's state, coin and exploratory action (one
    // output), and the normalizing update's state and action (another); the old
    // maximizer's division.
    for j in 0..lanes {
        let f = FROZEN && frozen[j] != 0;
        let mut st = gp.get(j);
        // The state from the output's high half, the coin and action from its low half.
        let r = lanes::next(&mut st);
        let (e, u_explore) = exploration.draw(r);
        (x[j], explore[j], u[j]) = (rng::symmetric_pair(r).0, frozen_mask(e), u_explore);
        gp.set_unless(j, f, st);
        if NORMS >= 1 {
            let mut st = gn.get(j);
            (xs[j], us[j]) = rng::symmetric_pair(lanes::next(&mut st));
            gn.set_unless(j, f, st);
        }
        slope[j] = Maximizer::<LINEAR>::slope(w[3][j]);
    }
    // Keeps the compiler from fusing the loops back into one (see above).
    std::hint::black_box((
        &mut *x,
        &mut *explore,
        &mut *u,
        &mut *slope,
        &mut *xs,
        &mut *us,
    ));
    // (2) The greedy action, the learning update of A and the new maximizer's division.
    for j in 0..lanes {
        let wj = [w[0][j], w[1][j], w[2][j], w[3][j]];
        let (u_greedy, aref) =
            Maximizer::<LINEAR>::with_slope(wj[1], wj[2], wj[3], slope[j]).at(x[j]);
        let uj = if explore[j] != 0 { u[j] } else { u_greedy };
        let a_xu = quadratic(wj[1], wj[2], wj[3], x[j], uj);
        let out = c.learn_advantage_protocol::<NOISY>(wj, aref, a_xu, x[j], uj, noise[j]);
        for k in 0..3 {
            a[k][j] = out[k];
        }
        aref_old[j] = aref;
        slope[j] = Maximizer::<LINEAR>::slope(out[2]);
    }
    std::hint::black_box((&mut *aref_old, &mut *a, &mut *slope));
    // (3) The value update, the first normalizing update and the check.
    for j in 0..lanes {
        let new = Maximizer::<LINEAR>::with_slope(a[0][j], a[1][j], a[2][j], slope[j]);
        let w1 = c.learn_value(w[0][j], aref_old[j], new.at(x[j]).1, x[j] * x[j]);
        let mut out = [w1, a[0][j], a[1][j], a[2][j]];
        if NORMS >= 1 {
            let (xs, us) = (xs[j], us[j]);
            out = c.normalize_from(out, new.at(xs).1, (xs * xs, xs * us, us * us));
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
                let (xs, us) = rng::symmetric_pair(lanes::next(&mut st));
                gn.set_unless(j, FROZEN && frozen[j] != 0, st);
                let out = c.normalize::<LINEAR>([nw[0][j], nw[1][j], nw[2][j], nw[3][j]], xs, us);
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
    w: &mut [Col<f64>; 4],
    frozen: &mut Col<u64>,
) {
    let keep = (FROZEN && frozen[j] != 0) | !within(bound, &out);
    for k in 0..4 {
        w[k][j] = if keep { w[k][j] } else { out[k] };
    }
    frozen[j] = frozen_mask(keep);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learners::INIT_RANGE;
    use crate::learners::paper::greedy;
    use crate::learners::streams::{STREAM_INIT, STREAM_NOISE};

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
            maximizer: Reading::Box,
            divergence_bound: None,
        }
    }

    fn set_optimal(l: &mut AdvantageUpdating) {
        let s = *l.solution();
        l.w1_mut().fill(-s.k2);
        l.w2_mut().fill(-s.k3 * s.k1 * s.k1);
        l.w3_mut().fill(-2.0 * s.k3 * s.k1);
        l.w4_mut().fill(-s.k3);
    }

    #[test]
    fn the_optimum_is_a_fixed_point_of_the_protocol() {
        for dt in [0.0, 0.03, 0.3] {
            let mut l = AdvantageUpdating::new(config(dt)).unwrap();
            set_optimal(&mut l);
            let before = l.clone();
            l.learn(200, None);
            for (a, b) in [
                (l.w1(), before.w1()),
                (l.w2(), before.w2()),
                (l.w3(), before.w3()),
                (l.w4(), before.w4()),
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
        assert_eq!(a.w3(), b.w3());
        assert_eq!(a.w1(), b.w1());
        assert_eq!(a.steps_taken(), b.steps_taken());
    }

    #[test]
    fn a_huge_rate_diverges_without_nan() {
        for bound in [None, Some(1e3)] {
            let mut c = config(0.03);
            c.alpha = 1e4;
            c.divergence_bound = bound;
            let mut l = AdvantageUpdating::new(c).unwrap();
            let (_, stop) = l.learn(1000, Some(0.01));
            assert_eq!(stop, Some(Stop::Diverged));
            l.learn(1000, None);
            assert!(l.diverged().iter().all(|&d| d));
            for w in [l.w1(), l.w2(), l.w3(), l.w4()] {
                assert!(w.iter().all(|&v| l.admits(v)), "{bound:?}");
            }
            assert_eq!(l.policy_error(), f64::INFINITY);
        }
    }

    /// The protocol written plainly, one system after another with the project's generator,
    /// against the vectorized kernel at every instruction-set level this CPU has.
    #[test]
    fn the_kernel_is_the_plain_protocol_bit_for_bit() {
        for (dt, norms, noise, maximizer) in [
            (0.3, 2, 0.05, Reading::Box),
            (0.3, 1, 0.0, Reading::Box),
            (0.3, 0, 0.05, Reading::Box),
            (0.0, 1, 0.05, Reading::Box),
            (0.3, 2, 0.05, Reading::Linear),
            (0.3, 1, 0.0, Reading::Linear),
            (0.3, 0, 0.05, Reading::Linear),
            (0.0, 1, 0.05, Reading::Linear),
        ] {
            let mut c = config(dt);
            c.maximizer = maximizer;
            c.n_systems = 70; // a full block and a partial one
            c.reward_noise_std = noise;
            c.normalizations_per_step = norms;
            (c.alpha, c.beta, c.omega) = (0.1, 0.1, 0.1); // no divergence: the reference has none
            kernel_matches_plain_protocol(c);
        }
    }

    fn kernel_matches_plain_protocol(c: AdvantageConfig) {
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
            let k = l.consts;
            let Split {
                weights: [w1, w2, w3, w4],
                diverged,
                streams,
            } = l.batch.split_mut();
            diverged[frozen] = true;
            for _ in 0..300 {
                for i in (0..c.n_systems).filter(|&i| i != frozen) {
                    let st = &mut streams[i];
                    let g = &mut st[STREAM_PROTOCOL];
                    let r = rng::next(g);
                    let x = rng::symmetric_pair(r).0;
                    let (explore, ue) = Exploration::new(c.explore_prob).draw(r);
                    // The kernel leaves the noise stream alone when there is no noise.
                    let noise = if c.reward_noise_std > 0.0 {
                        c.reward_noise_std * rng::normal(&mut st[STREAM_NOISE])
                    } else {
                        0.0
                    };
                    let w = [w1[i], w2[i], w3[i], w4[i]];
                    let u = if explore {
                        ue
                    } else {
                        greedy(c.maximizer, w[1], w[2], w[3], x).0
                    };
                    let linear = c.maximizer == Reading::Linear;
                    let mut w = if linear {
                        k.learn_protocol::<true>(w, x, u, noise)
                    } else {
                        k.learn_protocol::<false>(w, x, u, noise)
                    };
                    for _ in 0..c.normalizations_per_step {
                        let g = &mut st[STREAM_NORMALIZE];
                        let (xs, us) = rng::pair(g);
                        w = if linear {
                            k.normalize::<true>(w, xs, us)
                        } else {
                            k.normalize::<false>(w, xs, us)
                        };
                    }
                    [w1[i], w2[i], w3[i], w4[i]] = w;
                }
            }
            l
        };
        for level in levels {
            let mut l = AdvantageUpdating::new(c).unwrap();
            l.level = level;
            l.batch.split_mut().diverged[frozen] = true;
            l.learn(300, None);
            assert_eq!(l.diverged().iter().filter(|&&d| d).count(), 1);
            let what = format!("{level:?} {c:?}");
            assert_eq!(l.w1(), reference.w1(), "{what}");
            assert_eq!(l.w2(), reference.w2(), "{what}");
            assert_eq!(l.w3(), reference.w3(), "{what}");
            assert_eq!(l.w4(), reference.w4(), "{what}");
            assert_eq!(
                l.save().unwrap().streams,
                reference.save().unwrap().streams,
                "{what}"
            );
        }
    }

    /// The kernel's temporal difference (a quadratic form, [`TdForm`]) against the general
    /// form of update 11 (or 14) on the protocol's own transition.
    #[test]
    fn the_protocol_form_is_update_11_on_the_exact_transition() {
        let mut g = rng::generator(5);
        for dt in [0.0, 1e-3, 0.03, 0.3, 1.0] {
            let l = AdvantageUpdating::new(config(dt)).unwrap();
            let (k, model) = (l.consts, PaperSystem::new(dt, 0.9).unwrap());
            for _ in 0..2000 {
                let w: [f64; 4] = std::array::from_fn(|_| rng::uniform(&mut g, -3.0, 3.0));
                let (x, u) = rng::pair(&mut g);
                let noise = rng::uniform(&mut g, -0.5, 0.5);
                let general = if dt == 0.0 {
                    k.learn::<false>(w, x, u, PaperSystem::reward_rate(x, u) + noise, x)
                } else {
                    let (x_next, r) = model.step(x, u);
                    k.learn::<false>(w, x, u, r + noise, x_next)
                };
                let protocol = k.learn_protocol::<false>(w, x, u, noise);
                // The general form loses about eps / dt to gamma^dt x'^2 - x^2.
                let tol = 1e-12 * (1.0 + if dt > 0.0 { 1e-3 / dt } else { 0.0 });
                for (a, b) in general.iter().zip(&protocol) {
                    assert!(
                        (a - b).abs() <= tol * (1.0 + a.abs()),
                        "dt={dt}: {a} vs {b}"
                    );
                }
            }
        }
    }

    /// Each system draws A's weights first (as Q-learning does) and then V's, while pickles
    /// hold them in the order w1, w2, w3, w4, as they always have.
    #[test]
    fn draws_w2_w3_w4_w1_and_saves_w1_w2_w3_w4() {
        let l = AdvantageUpdating::new(config(0.03)).unwrap();
        let mut g = crate::learners::streams::system_streams(1, 1).unwrap()[0][STREAM_INIT].clone();
        let drawn: Vec<f64> = (0..4)
            .map(|_| rng::uniform(&mut g, -INIT_RANGE, INIT_RANGE))
            .collect();
        assert_eq!([l.w2()[0], l.w3()[0], l.w4()[0], l.w1()[0]], drawn[..]);
        let bytes: Vec<u8> = [l.w1(), l.w2(), l.w3(), l.w4()]
            .iter()
            .flat_map(|w| w.iter().flat_map(|v| v.to_le_bytes()))
            .collect();
        assert_eq!(l.save().unwrap().weights, bytes);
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
