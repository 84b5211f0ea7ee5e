//! Q-learning (eq. 7 of the paper) for a batch of independent learners with the paper's
//! quadratic Q(x, u) = w2 x^2 + w3 x u + w4 u^2.

use super::{
    BlockState, Exploration, Maximizer, PaperLearner, Transition, drive_block, load_columns,
    quadratic, store_columns,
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
use crate::learners::streams::{N_STREAMS, STREAM_PROTOCOL};
use crate::rng::lanes::{self, BLOCK, Col, LANES, Level, Words, frozen_mask};
use crate::rng::{self, Generator};
use crate::systems::{self, OptimalSolution, PaperSystem};

/// What a batch of Q-learners is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QLearningConfig {
    pub n_systems: usize,
    /// The time step, > 0: Q-learning has no continuous-time form.
    pub dt: f64,
    pub gamma: f64,
    pub alpha: f64,
    pub reward_noise_std: f64,
    pub explore_prob: f64,
    pub seed: u64,
    /// The reading of the greedy action and maximum ([`Reading`]).
    pub maximizer: Reading,
    /// None (the paper's: only non-finite weights diverge) or a bound on |w|.
    pub divergence_bound: Option<f64>,
}

impl QLearningConfig {
    pub fn validate(self) -> Result<Self, ParamError> {
        check_n_systems(self.n_systems)?;
        systems::check_dt(self.dt)?;
        if self.dt == 0.0 {
            return Err(ParamError::new(
                "dt",
                "dt must be > 0 for Q-learning: at dt = 0 every Q(x, u) equals V(x), so Q \
                 carries no policy and Q-learning has no continuous-time form (use \
                 AdvantageUpdating, which learns at dt = 0 with update 14)",
            ));
        }
        systems::check_gamma(self.gamma)?;
        check_rate("alpha", self.alpha)?;
        check_noise(self.reward_noise_std)?;
        check_explore_prob(self.explore_prob)?;
        check_divergence_bound(self.divergence_bound)?;
        Ok(self)
    }
}

#[derive(Debug, Clone, Copy)]
pub(crate) struct Consts {
    transition: Transition,
    step_discount: f64,
    alpha: f64,
    bound: f64,
}

impl Consts {
    /// Eq. 7, Q(x,u) <-alpha- R + gamma^dt max_u' Q(x', u'), as one gradient step with the
    /// target held fixed; `w` = [w2, w3, w4], the max under the LINEAR reading or not.
    #[inline(always)]
    fn learn<const LINEAR: bool>(
        &self,
        w: [f64; 3],
        x: f64,
        u: f64,
        r: f64,
        x_next: f64,
    ) -> [f64; 3] {
        self.learn_with(
            w,
            &Maximizer::<LINEAR>::new(w[0], w[1], w[2]),
            x,
            u,
            r,
            x_next,
        )
    }

    /// [`Self::learn`] with `m`, the maximizer of w's Q, which the kernel also used to choose
    /// the greedy action (one reciprocal of w4 for both maxima).
    #[inline(always)]
    fn learn_with<const LINEAR: bool>(
        &self,
        w: [f64; 3],
        m: &Maximizer<LINEAR>,
        x: f64,
        u: f64,
        r: f64,
        x_next: f64,
    ) -> [f64; 3] {
        self.step_toward(w, x, u, self.target(m, r, x_next))
    }

    /// Eq. 7's target, R + gamma^dt max_u' Q(x', u'), with `m` the maximizer of Q.
    #[inline(always)]
    fn target<const LINEAR: bool>(&self, m: &Maximizer<LINEAR>, r: f64, x_next: f64) -> f64 {
        self.step_discount.mul_add(m.at(x_next).1, r)
    }

    /// One gradient step of Q(x, u) toward `target` with rate alpha.
    #[inline(always)]
    fn step_toward(&self, w: [f64; 3], x: f64, u: f64, target: f64) -> [f64; 3] {
        let [w2, w3, w4] = w;
        let a = self.alpha * (target - quadratic(w2, w3, w4, x, u));
        [
            a.mul_add(x * x, w2),
            a.mul_add(x * u, w3),
            a.mul_add(u * u, w4),
        ]
    }
}

/// `n_systems` independent Q-learners run with the paper's protocol.
#[derive(Debug, Clone)]
pub struct QLearning {
    config: QLearningConfig,
    consts: Consts,
    solution: OptimalSolution,
    /// w2, w3, w4, one per system each.
    batch: Batch<3>,
    /// The instruction set the kernel runs with (the same numbers at every level).
    pub(crate) level: Level,
}

impl QLearning {
    pub fn new(config: QLearningConfig) -> Result<Self, ParamError> {
        let c = config.validate()?;
        let model = PaperSystem::new(c.dt, c.gamma)?;
        let solution = OptimalSolution::new(c.dt, c.gamma)?;
        let consts = Consts {
            transition: Transition::new(&model),
            step_discount: model.step_discount(),
            alpha: c.alpha,
            bound: weight_bound(c.divergence_bound),
        };
        let layout = Layout {
            counts: [1; 3],
            draw: [0, 1, 2],
            zeroed: [false; 3],
        };
        Ok(Self {
            config: c,
            consts,
            solution,
            batch: Batch::new(c.seed, c.n_systems, layout, consts.bound)?,
            level: lanes::level(),
        })
    }

    pub fn config(&self) -> &QLearningConfig {
        &self.config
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

    /// One Q-learning update (eq. 7) for every system from the given transitions; `r` is
    /// R_dt. Diverged systems are left alone.
    pub fn update(&mut self, x: &[f64], u: &[f64], r: &[f64], x_next: &[f64]) {
        let run = match self.config.maximizer {
            Reading::Box => update_systems::<false>,
            Reading::Linear => update_systems::<true>,
        };
        let Split {
            weights, diverged, ..
        } = self.batch.split_mut();
        run(
            self.level,
            &self.consts,
            [x, u, r, x_next],
            weights,
            diverged,
        );
        self.batch.add_steps(1);
    }

    /// Q(x, u) for every system.
    pub fn q_value(&self, x: &[f64], u: &[f64]) -> Vec<f64> {
        self.quadratic_at(x, u)
    }

    /// max over u in [-1, 1] of Q(x, u) for every system, or Q at the linear policy's
    /// action under the linear reading.
    pub fn max_q_value(&self, x: &[f64]) -> Vec<f64> {
        self.maximum_at(x)
    }
}

impl Batched<3> for QLearning {
    fn batch(&self) -> &Batch<3> {
        &self.batch
    }

    fn batch_mut(&mut self) -> &mut Batch<3> {
        &mut self.batch
    }

    fn layout(&self) -> String {
        "QLearning of the paper's 1-D system (w2, w3, w4)".into()
    }
}

impl PaperLearner<3> for QLearning {
    const W2: usize = 0;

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

impl Kernel<3> for QLearning {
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

/// What [`QLearning`]'s blocks share while they run (see [`Kernel::blocks`]).
pub(crate) struct Blocks {
    config: QLearningConfig,
    consts: Consts,
    k1: f64,
    level: Level,
}

impl RunBlock<3> for Blocks {
    fn run_block(&self, part: Split<'_, 3>, steps: usize, watch: Option<&mut Watch<'_>>) {
        let c = self.consts;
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
        let mut gp = Words::load(streams, STREAM_PROTOCOL);
        let mut w = [Col::splat(0.0); 3];
        let mut frozen = Col::splat(0u64);
        load_columns(
            &weights,
            diverged,
            range.clone(),
            lanes,
            &mut w,
            &mut frozen,
        );
        gp.pad(len, lanes);
        let mut b = Box::new(Block {
            w,
            frozen,
            gp,
            noise: Col::splat(0.0),
            scratch: Scratch {
                x: Col::splat(0.0),
                explore: Col::splat(0),
                u: Col::splat(0.0),
                slope: Col::splat(0.0),
            },
        });
        let p = RunParams {
            c,
            exploration: Exploration::new(self.config.explore_prob),
            len,
            lanes,
            noise_std: self.config.reward_noise_std,
            k1: self.k1,
        };
        let run = match (p.noise_std > 0.0, self.config.maximizer) {
            (true, Reading::Box) => run_steps::<true, false>,
            (false, Reading::Box) => run_steps::<false, false>,
            (true, Reading::Linear) => run_steps::<true, true>,
            (false, Reading::Linear) => run_steps::<false, true>,
        };
        run(self.level, &p, &mut b, streams, steps, watch);
        let Block { w, frozen, gp, .. } = *b;
        gp.store(streams, STREAM_PROTOCOL);
        store_columns(&w, &frozen, weights, diverged, range);
    }
}

/// [`QLearning::update`] over the systems, compiled per instruction-set level like the
/// kernel (for its fused multiply-adds); `t` = [x, u, r, x_next].
#[inline(always)]
fn update_body<const LINEAR: bool>(
    c: &Consts,
    t: [&[f64]; 4],
    w: [&mut [f64]; 3],
    diverged: &mut [bool],
) {
    let [x, u, r, x_next] = t;
    let [w2, w3, w4] = w;
    for i in 0..diverged.len() {
        if diverged[i] {
            continue;
        }
        let out = c.learn::<LINEAR>([w2[i], w3[i], w4[i]], x[i], u[i], r[i], x_next[i]);
        if within(c.bound, &out) {
            [w2[i], w3[i], w4[i]] = out;
        } else {
            diverged[i] = true;
        }
    }
}

lanes::multiversion!(
    update_systems,
    update_body,
    [const LINEAR: bool],
    (c: &Consts, t: [&[f64]; 4], w: [&mut [f64]; 3], diverged: &mut [bool])
);

/// One block's state while it runs: weights, frozen flags and generator in lane layout.
pub(crate) struct Block {
    w: [Col<f64>; 3],
    frozen: Col<u64>,
    gp: Words,
    noise: Col<f64>,
    scratch: Scratch,
}

/// What stays fixed while a block runs.
pub(crate) struct RunParams {
    c: Consts,
    exploration: Exploration,
    /// The block's systems, and that number rounded up to whole vectors (padding).
    len: usize,
    lanes: usize,
    noise_std: f64,
    k1: f64,
}

/// Runs `steps` protocol time steps of one block, adding to `watch` if given: the whole
/// loop over steps compiled per instruction-set level (as advantage updating's).
#[inline(always)]
fn run_steps_body<const NOISY: bool, const LINEAR: bool>(
    p: &RunParams,
    b: &mut Block,
    streams: &mut [[Generator; N_STREAMS]],
    steps: usize,
    watch: Option<&mut Watch<'_>>,
) {
    let (c, e, lanes) = (&p.c, &p.exploration, p.lanes);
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
                noise,
                scratch,
            } = b;
            if any {
                step_block_body::<true, LINEAR>(c, e, lanes, w, frozen, gp, noise, scratch);
            } else {
                step_block_body::<false, LINEAR>(c, e, lanes, w, frozen, gp, noise, scratch);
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
        (self.w[1][j], self.w[2][j])
    }
}

lanes::multiversion!(
    run_steps,
    run_steps_body,
    [const NOISY: bool, const LINEAR: bool],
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
}

/// One protocol time step for the first `lanes` systems of a block (a multiple of LANES),
/// branch-free across systems so that it vectorizes; frozen (diverged) systems keep their
/// weights and generators. Two loops, as advantage updating's three: (1) the draw and the
/// maximizer's division, (2) the rest, so that the division's latency overlaps other
/// systems' work. Without FROZEN, no system of the block was frozen before this step, and
/// nothing needs masking but the divergence check's.
#[inline(always)]
#[allow(clippy::too_many_arguments, clippy::needless_range_loop)]
fn step_block_body<const FROZEN: bool, const LINEAR: bool>(
    c: &Consts,
    exploration: &Exploration,
    lanes: usize,
    w: &mut [Col<f64>; 3],
    frozen: &mut Col<u64>,
    gp: &mut Words,
    noise: &Col<f64>,
    scratch: &mut Scratch,
) {
    let lanes = lanes.min(BLOCK);
    let Scratch {
        x,
        explore,
        u,
        slope,
    } = scratch;
    // (1) The protocol's state, coin and exploratory action (one output); the maximizer's
    // division.
    for j in 0..lanes {
        let mut st = gp.get(j);
        // One output: the state from its high half, the coin and action from its low half.
        let r = lanes::next(&mut st);
        let (e, u_explore) = exploration.draw(r);
        (x[j], explore[j], u[j]) = (rng::symmetric_pair(r).0, frozen_mask(e), u_explore);
        gp.set_unless(j, FROZEN && frozen[j] != 0, st);
        slope[j] = Maximizer::<LINEAR>::slope(w[2][j]);
    }
    // Keeps the compiler from fusing the loops back into one (it did, and lost the overlap).
    std::hint::black_box((&mut *x, &mut *explore, &mut *u, &mut *slope));
    // (2) The greedy action, the transition, update 7 and the check.
    for j in 0..lanes {
        let wj = [w[0][j], w[1][j], w[2][j]];
        let m = Maximizer::<LINEAR>::with_slope(wj[0], wj[1], wj[2], slope[j]);
        let uj = if explore[j] != 0 { u[j] } else { m.at(x[j]).0 };
        let (x_next, r) = c.transition.step(x[j], uj, uj * uj);
        let nw = c.learn_with(wj, &m, x[j], uj, r + noise[j], x_next);
        let keep = (FROZEN && frozen[j] != 0) | !within(c.bound, &nw);
        for k in 0..3 {
            w[k][j] = if keep { wj[k] } else { nw[k] };
        }
        frozen[j] = frozen_mask(keep);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learners::paper::{AdvantageConfig, AdvantageUpdating, greedy};
    use crate::learners::streams::STREAM_NOISE;

    fn config(dt: f64) -> QLearningConfig {
        QLearningConfig {
            n_systems: 20,
            dt,
            gamma: 0.9,
            alpha: 0.5,
            reward_noise_std: 0.0,
            explore_prob: 0.5,
            seed: 1,
            maximizer: Reading::Box,
            divergence_bound: None,
        }
    }

    #[test]
    fn starts_from_the_advantage_learners_weights() {
        let q = QLearning::new(config(0.03)).unwrap();
        let a = AdvantageUpdating::new(AdvantageConfig {
            n_systems: 20,
            dt: 0.03,
            gamma: 0.9,
            alpha: 0.1,
            beta: 0.1,
            omega: 0.1,
            reward_noise_std: 0.0,
            explore_prob: 0.5,
            normalizations_per_step: 1,
            seed: 1,
            maximizer: Reading::Box,
            divergence_bound: None,
        })
        .unwrap();
        assert_eq!((q.w2(), q.w3(), q.w4()), (a.w2(), a.w3(), a.w4()));
        assert!(q.w2().iter().chain(a.w1()).all(|w| w.abs() <= 1e-4));
        assert_ne!(a.w1(), a.w2());
    }

    #[test]
    fn the_optimum_is_a_fixed_point_of_the_protocol() {
        let mut l = QLearning::new(config(0.03)).unwrap();
        let s = *l.solution();
        l.w2_mut().fill(-(s.k2 + s.dt * s.k1 * s.k1 * s.k3));
        l.w3_mut().fill(-2.0 * s.dt * s.k1 * s.k3);
        l.w4_mut().fill(-s.dt * s.k3);
        let before = l.w3().to_vec();
        l.learn(200, None);
        for (a, b) in l.w3().iter().zip(&before) {
            assert!((a - b).abs() < 1e-12);
        }
    }

    #[test]
    fn learns_the_optimal_gain() {
        let mut l = QLearning::new(config(0.1)).unwrap();
        let (_, stop) = l.learn(200_000, Some(0.01));
        assert_eq!(stop, Some(Stop::Learned), "{}", l.policy_error());
    }

    #[test]
    fn the_kernel_is_the_plain_protocol_bit_for_bit() {
        for maximizer in [Reading::Box, Reading::Linear] {
            kernel_matches_plain_protocol(maximizer);
        }
    }

    fn kernel_matches_plain_protocol(maximizer: Reading) {
        let mut c = config(0.1);
        c.maximizer = maximizer;
        c.n_systems = 70;
        c.reward_noise_std = 0.3;
        c.alpha = 0.1; // no divergence: the reference has none
        // System 3 starts frozen, so block 0 runs the masked kernel and block 1 (systems
        // 64..70, padded to 72) the unmasked one.
        let frozen = 3;
        let reference = {
            let mut l = QLearning::new(c).unwrap();
            let k = l.consts;
            let Split {
                weights: [w2, w3, w4],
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
                    let noise = c.reward_noise_std * rng::normal(&mut st[STREAM_NOISE]);
                    let w = [w2[i], w3[i], w4[i]];
                    let u = if explore {
                        ue
                    } else {
                        greedy(maximizer, w[0], w[1], w[2], x).0
                    };
                    let (xn, r) = k.transition.step(x, u, u * u);
                    [w2[i], w3[i], w4[i]] = match maximizer {
                        Reading::Box => k.learn::<false>(w, x, u, r + noise, xn),
                        Reading::Linear => k.learn::<true>(w, x, u, r + noise, xn),
                    };
                }
            }
            l
        };
        for level in [Level::Baseline, lanes::level()] {
            let mut l = QLearning::new(c).unwrap();
            l.level = level;
            l.batch.split_mut().diverged[frozen] = true;
            l.learn(300, None);
            assert_eq!(l.diverged().iter().filter(|&&d| d).count(), 1);
            assert_eq!(
                (l.w2(), l.w3(), l.w4()),
                (reference.w2(), reference.w3(), reference.w4())
            );
            assert_eq!(
                l.save().unwrap().streams,
                reference.save().unwrap().streams,
                "{level:?} {maximizer:?}"
            );
        }
    }

    #[test]
    fn continuous_time_is_refused() {
        assert_eq!(QLearning::new(config(0.0)).unwrap_err().name, "dt");
    }
}
