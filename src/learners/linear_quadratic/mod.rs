//! Advantage updating and Q-learning for any [`LinearQuadratic`] system, batched over
//! `n_systems` independent learners: the paper's experiment (notes section 5) beyond its
//! one-dimensional system.
//!
//! Approximators: V(x) = Sum_{i<=j} wv_ij x_i x_j and A(x, u) (or Q(x, u)) =
//! Sum_{i<=j} wa_ij z_i z_j with z = (x, u): every weight of the symmetric matrices of x'Wv x
//! and z'Wa z, the paper's w1 x^2 and w2 x^2 + w3 x u + w4 u^2 when n = m = 1. All weights
//! start uniform in [-1e-4, 1e-4] and are learned by the paper's gradient updates: 11, 12 and
//! 13 for advantage updating (11 is 14 at dt = 0), 7 for Q-learning.
//!
//! The greedy action is by default the linear reading of the maximum (notes section 5;
//! [`Reading::Box`] also offers the box reading for m = 1):
//! u = clip(-Wa_uu^-1 Wa_ux x) to [-1, 1]^m, the vertex of the quadratic in u clipped to the
//! box, and the "maximum" A_ref(x) (or max_u' Q(x', u')) is the quadratic there. The learned
//! gain is K_hat = Wa_uu^-1 Wa_ux (u = -K_hat x) and the criterion the mean over systems of
//! the Frobenius norm ||K_hat - K||.
//!
//! Each time step, for every system: x uniform in [-1, 1]^n, then a coin (explore with
//! probability `explore_prob`) and an action uniform in [-1, 1]^m, all from the system's
//! protocol stream (the action is drawn whether or not the coin explores, so that the stream
//! does not depend on the weights); the exploiting half takes the greedy action; the exact
//! transition and reward of the system; the update; for advantage updating,
//! `normalizations_per_step` normalizing updates 13 at states and actions from the
//! normalizing stream.
//!
//! Update 11's temporal difference is written in the scaled model of
//! `crate::systems` (w = W/dt, y = (x' - x)/dt = a x + b u, d = (1 - g)/dt):
//! [R + g V(x') - V(x)] / dt = -z'wz - d V(x) + g (2 x'Wv y + dt y'Wv y), which loses nothing
//! to cancellation at small dt and at dt = 0 is update 14's r + ln(gamma) V(x) + dV/dt.
//! Reward noise of std s adds s N(0, 1) to R_dt (s N(0, 1)/dt to the difference), and at
//! dt = 0 to the reinforcement rate r.
//!
//! # Driven by the caller
//! Besides `learn`, the learners take the caller's transitions, as the 1-D learners do:
//! [`Learners::update`] makes one learning update per system (11 and 12, or 14 and 12
//! at dt = 0, then `normalizations_per_step` normalizing updates 13 at states and actions
//! from the normalizing stream, as in `learn`; eq. 7 for Q-learning, with the greedy u' at
//! x'), [`Learners::normalize`] one update 13 at given states and actions, and
//! [`Learners::act`] the greedy (or exploring) actions. The per-system arithmetic of
//! an update is the one `learn` does, given the temporal difference of the caller's
//! transition (`learn` computes its own, from the exact transition).
//!
//! # Random streams and determinism
//! As for the 1-D learners: system i owns streams that start i long jumps (2^192 draws) and
//! then k jumps (2^128 draws) after `rng::generator(seed)`: stream 0 the initial weights
//! (A's or Q's first, in the order of the weights, then V's), 1 the protocol, 2 the
//! normalizing updates (of `learn` and of `update`), 3 the reward noise (drawn only when its
//! std is > 0), 4 the exploration of `act` (per system and call: a coin `rng::unit` <
//! `explore_prob`, then m uniform actions, drawn whether or not the coin explores). A
//! system's numbers depend on the seed and its index only, never on `n_systems` or on how
//! `learn` is called; a Q-learner and an advantage learner with the same seed start from the
//! same A/Q weights and see the same states, coins, actions and noise. The streams are not
//! the 1-D learners' (those draw two 32-bit uniforms per output): with n = m = 1 these
//! learners do the same arithmetic on different random numbers. The streams, weights,
//! diverged flags and step count are a [`super::batch::Batch`], as the 1-D learners' are:
//! one place for the initial draw, the pickled state and the checks of a restore.
//!
//! # Kernels
//! Systems with n <= 4 states and m <= 2 actions run through the column kernel of
//! `columns` (systems in SIMD columns, sizes as const parameters), every algorithm and
//! method (the residual ones and advantage learning in `columns::residual`); the others
//! through the scalar loop of [`Learners::learn`]. Both give the same bits (the tests
//! compare them with every chunking and stopping rule, and both against a frozen copy of
//! the scalar kernel of the direct updates, `reference`).
//!
//! # Divergence
//! As the 1-D learners' default (the paper has no divergence rule): a system diverges only
//! when, after a time step (or an `update` or `normalize`), a weight is non-finite. That
//! step is undone and the system frozen: later steps and updates leave it alone, and it is
//! left out of the criterion.

use std::sync::Arc;

pub use residual::{Method, Phi};

use super::Reading;
use super::batch::{Batch, Batched, Layout, SavedState, Split};
use super::checks::{check_explore_prob, check_n_systems, check_noise, check_rate, check_tol};
use super::stopping::Stop;
use super::streams::{N_STREAMS, STREAM_ACT, STREAM_NOISE, STREAM_NORMALIZE, STREAM_PROTOCOL};
use super::threads::Threads;
use crate::error::ParamError;
use crate::memory;
use crate::rng::{self, Generator};
use crate::systems::{Interrupt, LinearQuadratic};
use residual::{Step, Traces};

/// Which algorithm: the paper's two, or advantage learning (Baird 1995, `residual`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Algorithm {
    AdvantageUpdating,
    QLearning,
    /// One function A(x, u), updated toward A_max(x) + [R + g A_max(x') - A_max(x)] / (k dt)
    /// with Q-learning's protocol, streams and criterion (`residual` module docs).
    AdvantageLearning,
}

/// The learners' parameters (see the module documentation).
#[derive(Debug, Clone)]
pub struct Config {
    pub algorithm: Algorithm,
    pub n_systems: usize,
    pub system: Arc<LinearQuadratic>,
    pub alpha: f64,
    /// Advantage updating only.
    pub beta: f64,
    /// Advantage updating only.
    pub omega: f64,
    pub reward_noise_std: f64,
    pub explore_prob: f64,
    /// Advantage updating only.
    pub normalizations_per_step: usize,
    pub seed: u64,
    /// The reading of the greedy action: [`Reading::Linear`] for any m,
    /// [`Reading::Box`] for m = 1 only.
    pub maximizer: Reading,
    /// The update's form: the paper's direct one, or Baird's (1995) residual ones.
    pub method: Method,
    /// Advantage learning only: k > 0 (units 1/time), the update dividing by k dt.
    pub k: f64,
}

/// The number of weights of a symmetric k x k matrix: its upper triangle.
pub fn n_weights(k: usize) -> usize {
    k * (k + 1) / 2
}

/// Sum_{i<=j} w_ij z_i z_j, with w the upper triangle row by row.
#[inline]
fn quadratic(w: &[f64], z: &[f64]) -> f64 {
    let mut k = 0;
    let mut sum = 0.0;
    for i in 0..z.len() {
        let mut row = 0.0;
        for zj in &z[i..] {
            row += w[k] * zj;
            k += 1;
        }
        sum += z[i] * row;
    }
    sum
}

/// w += rate * delta * (z_i z_j)_{i<=j}: one gradient step on (target - Y)^2 / 2.
#[inline]
fn add_gradient(w: &mut [f64], z: &[f64], step: f64) {
    let mut k = 0;
    for i in 0..z.len() {
        let s = step * z[i];
        for zj in &z[i..] {
            w[k] += s * zj;
            k += 1;
        }
    }
}

/// The upper-triangle weights of the quadratic form z'Mz of a symmetric matrix M:
/// M_ii on the diagonal, 2 M_ij off it.
pub fn weights_of(m: &nalgebra::DMatrix<f64>) -> Vec<f64> {
    let k = m.nrows();
    let mut w = Vec::with_capacity(n_weights(k));
    for i in 0..k {
        for j in i..k {
            w.push(if i == j {
                m[(i, i)]
            } else {
                m[(i, j)] + m[(j, i)]
            });
        }
    }
    w
}

/// The symmetric matrix of the weights (the inverse of [`weights_of`]).
pub fn matrix_of(w: &[f64], k: usize) -> nalgebra::DMatrix<f64> {
    let mut m = nalgebra::DMatrix::zeros(k, k);
    let mut idx = 0;
    for i in 0..k {
        for j in i..k {
            if i == j {
                m[(i, i)] = w[idx];
            } else {
                m[(i, j)] = 0.5 * w[idx];
                m[(j, i)] = 0.5 * w[idx];
            }
            idx += 1;
        }
    }
    m
}

/// A component of the linear reading's action, clip(-Wa_uu^-1 Wa_ux x) to [-1, 1]: where
/// Wa_uu is singular the solve gives +-inf (clipped to the end point, as the 1-D reading's
/// -sign(k_hat x) at w4 = 0) or NaN (0/0, undefined), and an undefined component is 0, as
/// the 1-D reading's u = 0 where its end point is undefined. Never NaN.
#[inline(always)]
pub(crate) fn clip_action(v: f64) -> f64 {
    if v.is_nan() { 0.0 } else { v.clamp(-1.0, 1.0) }
}

/// Scratch for the greedy action: Wa_uu and Wa_ux x, solved by Gaussian elimination with
/// partial pivoting (m <= 32, no allocation per call).
struct Greedy {
    n: usize,
    m: usize,
    box_max: bool,
    a: Vec<f64>,
    rhs: Vec<f64>,
}

impl Greedy {
    fn new(n: usize, m: usize) -> Self {
        Self {
            n,
            m,
            box_max: false,
            a: vec![0.0; m * m],
            rhs: vec![0.0; m * n.max(1)],
        }
    }

    /// Loads Wa_uu (m x m) from the weights. The weight of z_i z_j (i <= j) sits at
    /// i p + j - i (i + 1) / 2, p = n + m.
    fn load_uu(&mut self, w: &[f64]) {
        let (n, m) = (self.n, self.m);
        let p = n + m;
        let at = |i: usize, j: usize| i * p + j - i * (i + 1) / 2;
        for k in 0..m {
            for l in 0..m {
                let (i, j) = if k <= l {
                    (n + k, n + l)
                } else {
                    (n + l, n + k)
                };
                let v = w[at(i, j)];
                self.a[k * m + l] = if k == l { v } else { 0.5 * v };
            }
        }
    }

    /// Solves Wa_uu X = R in place for the loaded Wa_uu and `cols` right-hand sides stored
    /// row by row in `rhs` (m x cols). Singular pivots give inf / NaN, which the caller's
    /// clipping and divergence check handle.
    fn solve(&mut self, cols: usize) {
        let m = self.m;
        let (a, b) = (&mut self.a, &mut self.rhs);
        for c in 0..m {
            let mut piv = c;
            for r in c + 1..m {
                if a[r * m + c].abs() > a[piv * m + c].abs() {
                    piv = r;
                }
            }
            if piv != c {
                for k in 0..m {
                    a.swap(c * m + k, piv * m + k);
                }
                for k in 0..cols {
                    b.swap(c * cols + k, piv * cols + k);
                }
            }
            let d = a[c * m + c];
            for r in c + 1..m {
                let f = a[r * m + c] / d;
                if f != 0.0 {
                    for k in c..m {
                        a[r * m + k] -= f * a[c * m + k];
                    }
                    for k in 0..cols {
                        b[r * cols + k] -= f * b[c * cols + k];
                    }
                }
            }
        }
        for c in (0..m).rev() {
            let d = a[c * m + c];
            for k in 0..cols {
                let mut v = b[c * cols + k];
                for j in c + 1..m {
                    v -= a[c * m + j] * b[j * cols + k];
                }
                b[c * cols + k] = v / d;
            }
        }
    }

    /// The greedy action for state `x` (length n) into `z[n..]`, with `z[..n] = x`:
    /// u = clip(-Wa_uu^-1 Wa_ux x).
    fn action(&mut self, w: &[f64], z: &mut [f64]) {
        let (n, m) = (self.n, self.m);
        self.load_uu(w);
        let p = n + m;
        // Wa_ux x: row k is Sum_i (1/2) w(i, n + k) x_i.
        let mut idx = 0;
        self.rhs[..m].fill(0.0);
        for (i, &xi) in z.iter().enumerate().take(n) {
            for j in i..p {
                if j >= n {
                    self.rhs[j - n] += 0.5 * w[idx] * xi;
                }
                idx += 1;
            }
        }
        if self.box_max {
            // m = 1: A = ... + c1 u + c2 u^2 with c1 = 2 Wa_ux x, c2 = Wa_uu.
            let (c1, c2) = (2.0 * self.rhs[0], self.a[0]);
            let value = |u: f64| u * (c1 + c2 * u);
            let mut best = if value(1.0) >= value(-1.0) { 1.0 } else { -1.0 };
            let vertex = -c1 / (2.0 * c2);
            if c2 < 0.0 && vertex.abs() <= 1.0 && value(vertex) >= value(best) {
                best = vertex;
            }
            z[n] = best;
            return;
        }
        self.solve(1);
        for k in 0..m {
            z[n + k] = clip_action(-self.rhs[k]);
        }
    }

    /// K_hat = Wa_uu^-1 Wa_ux (m x n, row by row) into `out`.
    fn gain(&mut self, w: &[f64], out: &mut [f64]) {
        let (n, m) = (self.n, self.m);
        self.load_uu(w);
        let p = n + m;
        self.rhs[..m * n].fill(0.0);
        let mut idx = 0;
        for i in 0..p {
            for j in i..p {
                if i < n && j >= n {
                    self.rhs[(j - n) * n + i] = 0.5 * w[idx];
                }
                idx += 1;
            }
        }
        self.solve(n);
        out[..m * n].copy_from_slice(&self.rhs[..m * n]);
    }
}

/// A batch of learners of one [`Algorithm`] on one system.
#[derive(Debug, Clone)]
pub struct Learners {
    config: Config,
    /// A's (or Q's) weights, `n_weights(n + m)` per system, then V's (advantage updating),
    /// `n_weights(n)` per system (none for Q-learning), each system after system; with
    /// phi = "auto" ([`Phi::Auto`]) then the traces t_d and t_rg (A's then V's weights,
    /// per system) and the last step's phi_mix (one per system), all starting at zero.
    batch: Batch<5>,
    /// K row by row, for the criterion.
    k: Vec<f64>,
    /// The instruction set the column kernel runs with (the same numbers at every level).
    pub(crate) level: crate::rng::lanes::Level,
}

impl Learners {
    pub fn new(config: Config) -> Result<Self, ParamError> {
        check_n_systems(config.n_systems)?;
        check_rate("alpha", config.alpha)?;
        check_noise(config.reward_noise_std)?;
        check_explore_prob(config.explore_prob)?;
        let s = &config.system;
        config.method.check()?;
        match config.algorithm {
            Algorithm::AdvantageUpdating => {
                check_rate("beta", config.beta)?;
                check_rate("omega", config.omega)?;
            }
            Algorithm::QLearning if s.dt() == 0.0 => {
                return Err(ParamError::new(
                    "dt",
                    "Q-learning has no continuous-time form: the system's dt must be > 0",
                ));
            }
            Algorithm::AdvantageLearning if s.dt() == 0.0 => {
                return Err(ParamError::new(
                    "dt",
                    "advantage learning divides by k dt: the system's dt must be > 0 \
                     (continuous time, dt = 0, is advantage updating's domain)",
                ));
            }
            Algorithm::AdvantageLearning => {
                let (k, kdt) = (config.k, config.k * s.dt());
                if !(k.is_finite() && k > 0.0) {
                    return Err(ParamError::new(
                        "k",
                        format!("k must be a finite number > 0 (units 1/time), got {k}"),
                    ));
                }
                if !(kdt >= f64::MIN_POSITIVE && (1.0 / kdt).is_finite()) {
                    return Err(ParamError::new(
                        "k",
                        format!(
                            "k * dt must be a normal float64 > 0 (the update divides by it), \
                             got k = {k}, dt = {}",
                            s.dt()
                        ),
                    ));
                }
            }
            Algorithm::QLearning => {}
        }
        let (n, m) = (s.n_states(), s.n_actions());
        if config.maximizer == Reading::Box && m != 1 {
            return Err(ParamError::new(
                "maximizer",
                format!("maximizer='box' needs a single action (m = 1), the system has m = {m}"),
            ));
        }
        let au = config.algorithm == Algorithm::AdvantageUpdating;
        let nv = if au { n_weights(n) } else { 0 };
        let (traces, phi) = if config.method.is_auto() {
            (n_weights(n + m) + nv, 1)
        } else {
            (0, 0)
        };
        let layout = Layout {
            counts: [n_weights(n + m), nv, traces, traces, phi],
            draw: [0, 1, 2, 3, 4],
            zeroed: [false, false, true, true, true],
        };
        let k = s.k().transpose().as_slice().to_vec();
        Ok(Self {
            // Only non-finite weights fail |w| <= f64::MAX.
            batch: Batch::new(config.seed, config.n_systems, layout, f64::MAX)?,
            k,
            config,
            level: crate::rng::lanes::level(),
        })
    }

    pub fn config(&self) -> &Config {
        &self.config
    }
    /// A's (or Q's) weights, system after system.
    pub fn wa(&self) -> &[f64] {
        self.batch.weights(0)
    }
    /// V's weights, system after system (empty for Q-learning and advantage learning).
    pub fn wv(&self) -> &[f64] {
        self.batch.weights(1)
    }
    /// With phi = "auto": the traces t_d and t_rg, per system A's weights then V's,
    /// system after system (empty otherwise).
    pub fn traces(&self) -> (&[f64], &[f64]) {
        (self.batch.weights(2), self.batch.weights(3))
    }
    /// With phi = "auto": each system's phi_mix of its last step (0.0 before the first;
    /// empty otherwise).
    pub fn phi_auto(&self) -> &[f64] {
        self.batch.weights(4)
    }
    /// Whether the update is not the paper's direct arithmetic (the `residual` module's).
    fn is_residual(&self) -> bool {
        self.config.method != Method::Direct
            || self.config.algorithm == Algorithm::AdvantageLearning
    }

    fn dims(&self) -> (usize, usize) {
        (
            self.config.system.n_states(),
            self.config.system.n_actions(),
        )
    }

    /// The maximizer over actions of the learner's reading.
    fn greedy(&self) -> Greedy {
        let (n, m) = self.dims();
        let mut greedy = Greedy::new(n, m);
        greedy.box_max = self.config.maximizer == Reading::Box;
        greedy
    }

    /// Whether `learn` runs the column kernel (n <= 4 states, m <= 2 actions; every
    /// algorithm and method), which is 10 to 20 times faster than the scalar loop of the
    /// other sizes.
    pub fn has_column_kernel(&self) -> bool {
        let (n, m) = self.dims();
        columns::supported(n, m)
    }

    /// K_hat of every system, (n_systems, m, n) row by row, an undefined entry (where Wa_uu
    /// is singular) 0 (an error naming n_systems when it cannot be allocated).
    pub fn policy_gains(&self) -> Result<Vec<f64>, ParamError> {
        let (n, m) = self.dims();
        let na = n_weights(n + m);
        let mut g = Greedy::new(n, m);
        let ns = self.n_systems();
        let mut out = crate::memory::try_filled("n_systems", ns.saturating_mul(m * n), 0.0)?;
        for i in 0..self.n_systems() {
            g.gain(
                &self.wa()[i * na..(i + 1) * na],
                &mut out[i * m * n..(i + 1) * m * n],
            );
        }
        // An entry that Wa_uu's singularity leaves undefined (0/0) is 0, as the greedy
        // action's component is there ([`clip_action`]); infinite entries stay.
        for v in out.iter_mut().filter(|v| v.is_nan()) {
            *v = 0.0;
        }
        Ok(out)
    }

    /// ||K_hat - K||_F of one system (+inf when undefined).
    fn gain_error(&self, g: &mut Greedy, wa: &[f64], scratch: &mut [f64]) -> f64 {
        gain_error(&self.k, g, wa, scratch)
    }

    /// The criterion: mean ||K_hat - K||_F over the systems that have not diverged, summed
    /// in system order; +inf when every system diverged.
    pub fn policy_error(&self) -> f64 {
        let (n, m) = self.dims();
        let na = n_weights(n + m);
        let mut g = Greedy::new(n, m);
        let mut scratch = vec![0.0; m * n];
        let (mut sum, mut count) = (0.0, 0usize);
        let (wa, diverged) = (self.wa(), self.diverged());
        for i in 0..self.n_systems() {
            if !diverged[i] {
                sum += self.gain_error(&mut g, &wa[i * na..(i + 1) * na], &mut scratch);
                count += 1;
            }
        }
        if count == 0 {
            f64::INFINITY
        } else {
            sum / count as f64
        }
    }

    /// Runs up to `max_steps` protocol time steps for every system. With `tol`, stops right
    /// after the first time step at which the criterion is below `tol` or some system has
    /// diverged. Returns the steps run and why it stopped early, if it did. Every time step
    /// is whole, so a run cut into several calls gives the same numbers as one call.
    pub fn learn(
        &mut self,
        max_steps: u64,
        tol: Option<f64>,
    ) -> Result<(u64, Option<Stop>), ParamError> {
        self.learn_interruptible(max_steps, tol, &|| false, Threads::ONE)
    }

    /// [`Self::learn`] with a cancellation hook for the scalar loop, whose time step costs
    /// O((n + m)^3) per system: `interrupt` is called at most every [`CHECK_INTERVAL`] of
    /// work, between time steps and, within a long time step, between systems. When it
    /// returns true the call returns the whole time steps done so far (a step it stopped
    /// in is undone: every system's weights, flags and generators put back from a journal
    /// of what the step changed), so an interrupted run is, to the bit, a run of fewer
    /// steps. A journal that cannot be allocated only defers the stop to the step's end.
    /// The column kernel's steps are short (under 0.3 us per system): it calls no hook,
    /// and its caller bounds the work per call by time. The column kernel runs on
    /// `threads` (the same bits for every count, `super::threads`); the scalar loop runs
    /// on the calling thread.
    pub fn learn_interruptible(
        &mut self,
        max_steps: u64,
        tol: Option<f64>,
        interrupt: Interrupt<'_>,
        threads: Threads,
    ) -> Result<(u64, Option<Stop>), ParamError> {
        if let Some(t) = tol {
            check_tol(t)?;
        }
        self.check_more_steps(max_steps, "max_steps")?;
        // The sizes with a column kernel (the same numbers, faster); the scalar loop below
        // runs the others.
        if let Some(done) = columns::learn(self, max_steps, tol, threads) {
            return Ok(done);
        }
        Ok(self.learn_scalar(max_steps, tol, interrupt))
    }

    /// The scalar loop of [`Self::learn_interruptible`] (its arguments checked): every size,
    /// method and algorithm, system after system; the column kernel gives the same bits.
    fn learn_scalar(
        &mut self,
        max_steps: u64,
        tol: Option<f64>,
        interrupt: Interrupt<'_>,
    ) -> (u64, Option<Stop>) {
        let (n, m) = self.dims();
        let p = n + m;
        let (na, nv) = (n_weights(p), n_weights(n));
        let au = self.config.algorithm == Algorithm::AdvantageUpdating;
        let system = Arc::clone(&self.config.system);
        let s = &*system;
        let dt = s.dt();
        let g = s.step_discount();
        let d = if dt > 0.0 {
            -(-dt * -s.gamma().ln()).exp_m1() / dt
        } else {
            -s.gamma().ln()
        };
        let w_rate = s.reward_rate_matrix().clone();
        // The scaled transition: y = (x' - x)/dt = a x + b u, a = (Ad - I)/dt, b = Bd/dt;
        // at dt = 0, A and B.
        let (a_s, b_s) = if dt > 0.0 {
            (
                (s.ad() - nalgebra::DMatrix::identity(n, n)) / dt,
                s.bd() / dt,
            )
        } else {
            (s.a().clone(), s.b().clone())
        };
        let a_rows = a_s.transpose().as_slice().to_vec();
        let b_rows = b_s.transpose().as_slice().to_vec();
        let ad_rows = s.ad().transpose().as_slice().to_vec();
        let bd_rows = s.bd().transpose().as_slice().to_vec();
        let w_rows = w_rate.transpose().as_slice().to_vec();
        let c = &self.config;
        let (alpha, omega) = (c.alpha, c.omega);
        let rates = Rates {
            alpha,
            beta: c.beta,
        };
        let (std, explore) = (c.reward_noise_std, c.explore_prob);
        let norms = c.normalizations_per_step;
        let mut greedy = self.greedy();
        let mut z = vec![0.0; p];
        let mut zg = vec![0.0; p];
        let mut zn = vec![0.0; p];
        let mut y = vec![0.0; n];
        let mut undo = Undo::new(na, nv);
        let mut scratch = vec![0.0; m * n];
        let bound = self.batch.bound();
        let (method, al) = (c.method, c.algorithm == Algorithm::AdvantageLearning);
        let residual = self.is_residual();
        let kdt = c.k * dt;
        let mut rs = Step::new(na, if au { nv } else { 0 });
        let mut traces = Traces::new(method, na + if au { nv } else { 0 });
        let mut clock = Clock::new(interrupt);
        // The first step keeps a journal; later ones only when a step is long enough for
        // the hook to be due within it.
        let mut journal = Journal::default();
        let mut keep_journal = true;
        for step in 0..max_steps {
            if clock.stop() {
                return (step, None);
            }
            let started = std::time::Instant::now();
            journal.start(keep_journal);
            let (mut sum, mut count, mut any_diverged) = (0.0, 0usize, false);
            let Split {
                weights: [all_wa, all_wv, all_td, all_trg, all_phi],
                diverged,
                streams,
            } = self.batch.split_mut();
            for i in 0..self.config.n_systems {
                if i % 8 == 7 && journal.usable() && clock.stop() {
                    let traces = [&mut *all_td, &mut *all_trg, &mut *all_phi];
                    journal.roll_back((na, nv), all_wa, all_wv, traces, diverged, streams);
                    return (step, None);
                }
                if diverged[i] {
                    any_diverged = true;
                    continue;
                }
                let (wa, wv) = undo.weights(i, au, all_wa, all_wv);
                let ns = self.config.n_systems;
                journal.record(
                    (i, ns),
                    wa,
                    wv,
                    [&*all_td, &*all_trg, &*all_phi],
                    &streams[i],
                );
                if residual {
                    traces.set_phi(&mut rs, i, all_td, all_trg);
                }
                let st = &mut streams[i];
                // The protocol's draws: x, the coin, the exploratory action.
                let gp = &mut st[STREAM_PROTOCOL];
                for v in z[..n].iter_mut() {
                    *v = rng::uniform(gp, -1.0, 1.0);
                }
                let explores = rng::unit(gp) < explore;
                for v in z[n..].iter_mut() {
                    *v = rng::uniform(gp, -1.0, 1.0);
                }
                zg[..n].copy_from_slice(&z[..n]);
                greedy.action(wa, &mut zg);
                if !explores {
                    z[n..].copy_from_slice(&zg[n..]);
                }
                let noise = if std > 0.0 {
                    std * rng::normal(&mut st[STREAM_NOISE])
                } else {
                    0.0
                };
                let (x, u) = z.split_at(n);
                if au {
                    let aref_old = quadratic(wa, &zg);
                    // [R + g V(x') - V(x)] / dt in the scaled model (module docs).
                    for (k, yk) in y.iter_mut().enumerate() {
                        *yk = dot(&a_rows[k * n..(k + 1) * n], x)
                            + dot(&b_rows[k * m..(k + 1) * m], u);
                    }
                    let reward_rate = -quadratic_full(&w_rows, &z);
                    let vx = quadratic(wv, x);
                    let cross = bilinear(wv, x, &y);
                    let td = reward_rate - d * vx
                        + g * (cross + dt * quadratic(wv, &y))
                        + if dt > 0.0 { noise / dt } else { noise };
                    let gn = &mut st[STREAM_NORMALIZE];
                    if residual {
                        let t = residual::Td {
                            td,
                            y: &y,
                            d,
                            g,
                            dt,
                        };
                        rs.advantage(&mut greedy, wa, wv, &z, &mut zg, aref_old, t, alpha, c.beta);
                        rs.normalize_drawn(&mut greedy, wa, gn, norms, &mut zn, &mut zg, omega);
                    } else {
                        learn_advantage(&mut greedy, wa, wv, &z, &mut zg, aref_old, td, rates);
                        normalize_drawn(&mut greedy, wa, gn, norms, &mut zn, &mut zg, omega);
                    }
                } else {
                    // Eq. 7: Q(x, u) <- R + g max_u' Q(x', u'), at the greedy u'.
                    for (k, v) in y.iter_mut().enumerate() {
                        *v = dot(&ad_rows[k * n..(k + 1) * n], x)
                            + dot(&bd_rows[k * m..(k + 1) * m], u);
                    }
                    let r = s.reward(x, u) + noise;
                    if al {
                        let direct = method == Method::Direct;
                        rs.advantage_learning(
                            &mut greedy,
                            wa,
                            &z,
                            &mut zg,
                            &y,
                            r,
                            g,
                            kdt,
                            alpha,
                            direct,
                        );
                    } else if residual {
                        rs.q(&mut greedy, wa, &z, &mut zg, &y, r, g, alpha);
                    } else {
                        learn_q(&mut greedy, wa, &z, &mut zg, &y, r, g, alpha);
                    }
                }
                let within = |w: &[f64]| w.iter().all(|v| v.abs() <= bound);
                if !(within(wa) && within(wv) && traces.next(&rs, i, all_td, all_trg, within)) {
                    undo.restore(wa, wv);
                    diverged[i] = true;
                    any_diverged = true;
                    continue;
                }
                traces.commit(&rs, i, all_td, all_trg, all_phi);
                if tol.is_some() {
                    let wa = &all_wa[i * na..(i + 1) * na];
                    sum += gain_error(&self.k, &mut greedy, wa, &mut scratch);
                    count += 1;
                }
            }
            self.batch.add_steps(1);
            keep_journal = started.elapsed() > CHECK_INTERVAL / 4;
            if let Some(t) = tol
                && let Some(why) = Stop::after_step(any_diverged, sum, count, t)
            {
                return (step + 1, Some(why));
            }
        }
        (max_steps, None)
    }
}

/// The caller-driven API: updates from given transitions, actions, the approximators'
/// values, the weights as matrices, and the state for pickling. Every slice holds one row
/// per system, system after system (x: n_systems x n, u: n_systems x m, one reward per
/// system); a bad length, a non-finite number or an action outside [-1, 1]^m is an error
/// naming the argument, and changes nothing.
impl Learners {
    fn is_advantage(&self) -> bool {
        self.config.algorithm == Algorithm::AdvantageUpdating
    }

    fn require_advantage(&self, what: &'static str) -> Result<(), ParamError> {
        if self.is_advantage() {
            Ok(())
        } else {
            Err(ParamError::new(
                what,
                format!("{what} is advantage updating's: Q-learning has no value function"),
            ))
        }
    }

    /// Checks one row per system of `width` finite numbers.
    fn check_rows(
        &self,
        name: &'static str,
        v: &[f64],
        width: usize,
        what: &str,
    ) -> Result<(), ParamError> {
        let ns = self.n_systems();
        if Some(v.len()) != ns.checked_mul(width) {
            return Err(ParamError::new(
                name,
                format!(
                    "{name} must hold {ns} x {width} numbers (one {what} per system), got {}",
                    v.len()
                ),
            ));
        }
        check_finite(name, v)
    }

    /// One learning update for every system from the caller's transitions, as `learn` makes
    /// on its own (module docs), without reward noise:
    ///
    /// - advantage updating: updates 11 and 12 (14 and 12 at dt = 0), then
    ///   `normalizations_per_step` normalizing updates 13 at states and actions uniform in
    ///   [-1, 1] drawn from each system's normalizing stream. `reward` is R_dt for dt > 0,
    ///   and the rate r(x, u) at dt = 0, where update 14 uses dV/dt = V'(x)(Ax + Bu) and
    ///   not a transition: `x_next` must then be None (and is required for dt > 0);
    /// - Q-learning: eq. 7 with the greedy u' at `x_next` (required), `reward` R_dt.
    ///
    /// A system whose weights become non-finite is restored and frozen; frozen systems are
    /// skipped (and draw nothing). Counts as one step.
    pub fn update(
        &mut self,
        x: &[f64],
        u: &[f64],
        reward: &[f64],
        x_next: Option<&[f64]>,
    ) -> Result<(), ParamError> {
        let (n, m) = self.dims();
        let au = self.is_advantage();
        self.check_more_steps(1, "update")?;
        self.check_rows("x", x, n, "state")?;
        self.check_rows("u", u, m, "action")?;
        check_actions("u", u)?;
        self.check_rows("reward", reward, 1, "reward")?;
        let system = Arc::clone(&self.config.system);
        let s = &*system;
        let dt = s.dt();
        let x_next = match (x_next, dt == 0.0) {
            (Some(v), false) => {
                self.check_rows("x_next", v, n, "state")?;
                v
            }
            (None, false) => {
                return Err(ParamError::new(
                    "x_next",
                    if au {
                        "x_next is required when dt > 0 (update 11 uses V(x_next))"
                    } else {
                        "x_next is required (eq. 7 uses max_u' Q(x_next, u'))"
                    },
                ));
            }
            (None, true) => x,
            (Some(_), true) => {
                return Err(ParamError::new(
                    "x_next",
                    "x_next must be None at dt = 0: update 14 uses dV/dt = V'(x) (Ax + Bu), \
                     not a transition, and reward is the rate r(x, u)",
                ));
            }
        };
        let p = n + m;
        let (na, nv) = (n_weights(p), n_weights(n));
        let g = s.step_discount();
        let g_minus_1 = (dt * s.gamma().ln()).exp_m1();
        let ln_gamma = s.gamma().ln();
        let a_rows = s.a().transpose().as_slice().to_vec();
        let b_rows = s.b().transpose().as_slice().to_vec();
        let c = &self.config;
        let rates = Rates {
            alpha: c.alpha,
            beta: c.beta,
        };
        let (alpha, omega, norms) = (c.alpha, c.omega, c.normalizations_per_step);
        let mut greedy = self.greedy();
        let (mut z, mut zg, mut zn) = (vec![0.0; p], vec![0.0; p], vec![0.0; p]);
        let (mut d, mut sum, mut y) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        let mut undo = Undo::new(na, nv);
        let (method, al) = (c.method, c.algorithm == Algorithm::AdvantageLearning);
        let residual = self.is_residual();
        let kdt = c.k * dt;
        let mut rs = Step::new(na, if au { nv } else { 0 });
        let mut traces = Traces::new(method, na + if au { nv } else { 0 });
        let Split {
            weights: [all_wa, all_wv, all_td, all_trg, all_phi],
            diverged,
            streams,
        } = self.batch.split_mut();
        for i in 0..self.config.n_systems {
            if diverged[i] {
                continue;
            }
            let (wa, wv) = undo.weights(i, au, all_wa, all_wv);
            if residual {
                traces.set_phi(&mut rs, i, all_td, all_trg);
            }
            let (xi, xn) = (&x[i * n..(i + 1) * n], &x_next[i * n..(i + 1) * n]);
            z[..n].copy_from_slice(xi);
            z[n..].copy_from_slice(&u[i * m..(i + 1) * m]);
            let r = reward[i];
            if au {
                zg[..n].copy_from_slice(xi);
                greedy.action(wa, &mut zg);
                let aref_old = quadratic(wa, &zg);
                let vx = quadratic(wv, xi);
                let td = if dt > 0.0 {
                    // [R + g V(x') - V(x)] / dt with g V(x') - V(x) written as
                    // g [V(x') - V(x)] + (g - 1) V(x), V(x') - V(x) = (x' - x)'Wv(x' + x):
                    // no cancellation between g V(x') and V(x) at small dt.
                    for k in 0..n {
                        d[k] = xn[k] - xi[k];
                        sum[k] = xn[k] + xi[k];
                    }
                    let dv = 0.5 * bilinear(wv, &d, &sum);
                    if residual {
                        for (k, yk) in y.iter_mut().enumerate() {
                            *yk = d[k] / dt;
                        }
                    }
                    (r + g * dv + g_minus_1 * vx) / dt
                } else {
                    // Update 14: r + ln(gamma) V(x) + V'(x) dx/dt, dx/dt = Ax + Bu.
                    let ui = &z[n..];
                    for (k, yk) in y.iter_mut().enumerate() {
                        *yk = dot(&a_rows[k * n..(k + 1) * n], xi)
                            + dot(&b_rows[k * m..(k + 1) * m], ui);
                    }
                    r + ln_gamma * vx + bilinear(wv, xi, &y)
                };
                let gn = &mut streams[i][STREAM_NORMALIZE];
                if residual {
                    // grad_wv td in the scaled model, y = (x' - x)/dt (dx/dt at dt = 0).
                    let d = if dt > 0.0 { -g_minus_1 / dt } else { -ln_gamma };
                    let t = residual::Td {
                        td,
                        y: &y,
                        d,
                        g,
                        dt,
                    };
                    rs.advantage(&mut greedy, wa, wv, &z, &mut zg, aref_old, t, alpha, c.beta);
                    rs.normalize_drawn(&mut greedy, wa, gn, norms, &mut zn, &mut zg, omega);
                } else {
                    learn_advantage(&mut greedy, wa, wv, &z, &mut zg, aref_old, td, rates);
                    normalize_drawn(&mut greedy, wa, gn, norms, &mut zn, &mut zg, omega);
                }
            } else if al {
                zg[..n].copy_from_slice(xi);
                greedy.action(wa, &mut zg);
                let direct = method == Method::Direct;
                rs.advantage_learning(&mut greedy, wa, &z, &mut zg, xn, r, g, kdt, alpha, direct);
            } else if residual {
                rs.q(&mut greedy, wa, &z, &mut zg, xn, r, g, alpha);
            } else {
                learn_q(&mut greedy, wa, &z, &mut zg, xn, r, g, alpha);
            }
            if !(all_finite(wa)
                && all_finite(wv)
                && traces.next(&rs, i, all_td, all_trg, all_finite))
            {
                undo.restore(wa, wv);
                diverged[i] = true;
                continue;
            }
            traces.commit(&rs, i, all_td, all_trg, all_phi);
        }
        self.batch.add_steps(1);
        Ok(())
    }

    /// One normalizing update (13) for every system at the given states and actions
    /// (advantage updating only). Divergence as in [`Self::update`]; not a step.
    pub fn normalize(&mut self, x: &[f64], u: &[f64]) -> Result<(), ParamError> {
        self.require_advantage("normalize")?;
        let (n, m) = self.dims();
        self.check_rows("x", x, n, "state")?;
        self.check_rows("u", u, m, "action")?;
        check_actions("u", u)?;
        let na = n_weights(n + m);
        let mut greedy = self.greedy();
        let omega = self.config.omega;
        let (mut zn, mut zg) = (vec![0.0; n + m], vec![0.0; n + m]);
        let mut saved = vec![0.0; na];
        let residual = self.is_residual();
        let nv = n_weights(n);
        let mut rs = Step::new(na, nv);
        let traces = Traces::new(self.config.method, na + nv);
        let Split {
            weights: [all_wa, _, all_td, all_trg, _],
            diverged,
            ..
        } = self.batch.split_mut();
        for i in 0..self.config.n_systems {
            if diverged[i] {
                continue;
            }
            let wa = &mut all_wa[i * na..(i + 1) * na];
            saved.copy_from_slice(wa);
            zn[..n].copy_from_slice(&x[i * n..(i + 1) * n]);
            zn[n..].copy_from_slice(&u[i * m..(i + 1) * m]);
            if residual {
                // The phi_mix the next step would take (the traces are not changed).
                traces.set_phi(&mut rs, i, all_td, all_trg);
                rs.normalize(&mut greedy, wa, &zn, &mut zg, omega);
            } else {
                normalize_at(&mut greedy, wa, &zn, &mut zg, omega);
            }
            if !all_finite(wa) {
                wa.copy_from_slice(&saved);
                diverged[i] = true;
            }
        }
        Ok(())
    }

    /// Each system's greedy action at its state (n_systems x m), the maximizer of `learn`;
    /// with `explore`, per system a coin from its `act` stream (`rng::unit` <
    /// `explore_prob`) and then m actions uniform in [-1, 1] from the same stream, drawn
    /// whether or not it explores, which replace the greedy action when it does.
    pub fn act(&mut self, x: &[f64], explore: bool) -> Result<Vec<f64>, ParamError> {
        let (n, m) = self.dims();
        self.check_rows("x", x, n, "state")?;
        let na = n_weights(n + m);
        let mut greedy = self.greedy();
        let p = self.config.explore_prob;
        let mut zg = vec![0.0; n + m];
        let mut out = memory::try_buffer("n_systems", self.n_systems(), self.n_systems() * m)?;
        let Split {
            weights: [wa, ..],
            streams,
            ..
        } = self.batch.split_mut();
        for i in 0..self.config.n_systems {
            zg[..n].copy_from_slice(&x[i * n..(i + 1) * n]);
            greedy.action(&wa[i * na..(i + 1) * na], &mut zg);
            if explore {
                let ga = &mut streams[i][STREAM_ACT];
                let explores = rng::unit(ga) < p;
                for v in zg[n..].iter_mut() {
                    let ue = rng::uniform(ga, -1.0, 1.0);
                    if explores {
                        *v = ue;
                    }
                }
            }
            out.extend_from_slice(&zg[n..]);
        }
        Ok(out)
    }

    /// V(x) = x'Wv x for every system (advantage updating only).
    pub fn value(&self, x: &[f64]) -> Result<Vec<f64>, ParamError> {
        self.require_advantage("value")?;
        let n = self.dims().0;
        self.check_rows("x", x, n, "state")?;
        let nv = n_weights(n);
        let ns = self.n_systems();
        memory::try_collect(
            "n_systems",
            ns,
            (0..ns).map(|i| quadratic(&self.wv()[i * nv..(i + 1) * nv], &x[i * n..(i + 1) * n])),
        )
    }

    /// A(x, u) = z'Wa z for every system (Q(x, u) for Q-learning).
    pub fn advantage(&self, x: &[f64], u: &[f64]) -> Result<Vec<f64>, ParamError> {
        let (n, m) = self.dims();
        self.check_rows("x", x, n, "state")?;
        self.check_rows("u", u, m, "action")?;
        let na = n_weights(n + m);
        let mut z = vec![0.0; n + m];
        let ns = self.n_systems();
        let values = (0..ns).map(|i| {
            z[..n].copy_from_slice(&x[i * n..(i + 1) * n]);
            z[n..].copy_from_slice(&u[i * m..(i + 1) * m]);
            quadratic(&self.wa()[i * na..(i + 1) * na], &z)
        });
        memory::try_collect("n_systems", ns, values)
    }

    /// A_ref(x) (eq. 10) for every system: A at the greedy action of the learner's reading
    /// (for Q-learning the max_u' Q(x, u') of eq. 7).
    pub fn advantage_ref(&self, x: &[f64]) -> Result<Vec<f64>, ParamError> {
        let (n, m) = self.dims();
        self.check_rows("x", x, n, "state")?;
        let na = n_weights(n + m);
        let mut greedy = self.greedy();
        let mut zg = vec![0.0; n + m];
        let ns = self.n_systems();
        let values = (0..ns).map(|i| {
            let wa = &self.wa()[i * na..(i + 1) * na];
            zg[..n].copy_from_slice(&x[i * n..(i + 1) * n]);
            greedy.action(wa, &mut zg);
            quadratic(wa, &zg)
        });
        memory::try_collect("n_systems", ns, values)
    }

    /// Sets A's (or Q's) weights from symmetric matrices, n_systems x (n+m) x (n+m) row by
    /// row ([`weights_from_matrices`]); `name` is the argument's, for errors. All or nothing.
    pub fn set_advantage_matrices(
        &mut self,
        name: &'static str,
        matrices: &[f64],
    ) -> Result<(), ParamError> {
        let (n, m) = self.dims();
        let wa = weights_from_matrices(name, matrices, self.n_systems(), n + m)?;
        self.batch.weights_mut(0).copy_from_slice(&wa);
        Ok(())
    }

    /// Sets V's weights from symmetric matrices, n_systems x n x n (advantage updating).
    pub fn set_value_matrices(&mut self, matrices: &[f64]) -> Result<(), ParamError> {
        self.require_advantage("value_matrices")?;
        let n = self.dims().0;
        let wv = weights_from_matrices("value_matrices", matrices, self.n_systems(), n)?;
        self.batch.weights_mut(1).copy_from_slice(&wv);
        Ok(())
    }
}

/// The saved state ([`Batched::save`]) holds A's (or Q's) weights, then V's, as
/// little-endian f64, the diverged flags, the generators and the step count: the 1-D
/// learners' format.
impl Batched<5> for Learners {
    fn batch(&self) -> &Batch<5> {
        &self.batch
    }

    fn batch_mut(&mut self) -> &mut Batch<5> {
        &mut self.batch
    }

    /// The algorithm, the system's n and m, and the update's form: the weights' meaning
    /// (Wa's and Wv's sizes, and with phi = "auto" the traces after them).
    fn layout(&self) -> String {
        let c = &self.config;
        let algorithm = match c.algorithm {
            Algorithm::AdvantageUpdating => "AdvantageUpdating",
            Algorithm::QLearning => "QLearning",
            Algorithm::AdvantageLearning => "AdvantageLearning",
        };
        let auto = if c.method.is_auto() {
            ", phi='auto'"
        } else {
            ""
        };
        format!(
            "{algorithm} of a LinearQuadratic system (n_states = {}, n_actions = {}, \
             method='{}'{auto})",
            c.system.n_states(),
            c.system.n_actions(),
            c.method.name()
        )
    }

    /// [`Batch::restore`], and with phi = "auto" each system's last phi_mix in [0, 1].
    fn restore(&mut self, saved: &SavedState) -> Result<(), String> {
        let layout = self.layout();
        Batch::<5>::check_layout(saved, &layout)?;
        let total: usize = (0..5).map(|j| self.batch.weights(j).len()).sum();
        let n_phi = self.phi_auto().len();
        if saved.weights.len() == total * 8 {
            let tail = &saved.weights[(total - n_phi) * 8..];
            for c in tail.chunks_exact(8) {
                let v = f64::from_le_bytes(c.try_into().expect("8 bytes"));
                if !(0.0..=1.0).contains(&v) {
                    return Err(format!("the state holds a phi_mix {v}, not in [0, 1]"));
                }
            }
        }
        self.batch.restore(saved, &layout)
    }
}

/// The largest asymmetry a weight matrix may have, relative to its largest entry: what
/// `LinearQuadratic` allows of Q and R (symmetric to rounding).
pub const SYMMETRY_TOL: f64 = 1e-10;

/// The weights of `systems` symmetric k x k matrices stored row by row, system after system:
/// each finite and symmetric to [`SYMMETRY_TOL`] times its largest entry, its weights those
/// of its quadratic form ([`weights_of`]: M_ii, and M_ij + M_ji, which must not overflow).
pub fn weights_from_matrices(
    name: &'static str,
    matrices: &[f64],
    systems: usize,
    k: usize,
) -> Result<Vec<f64>, ParamError> {
    let per = k * k;
    if Some(matrices.len()) != systems.checked_mul(per) {
        return Err(ParamError::new(
            name,
            format!(
                "{name} must hold {systems} matrices of {k} x {k}, got {} numbers",
                matrices.len()
            ),
        ));
    }
    check_finite(name, matrices)?;
    let mut out = Vec::with_capacity(systems * n_weights(k));
    for (sys, mat) in matrices.chunks_exact(per.max(1)).take(systems).enumerate() {
        let largest = mat.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        for i in 0..k {
            for j in i..k {
                let (a, b) = (mat[i * k + j], mat[j * k + i]);
                // Finite entries: the difference is finite or +inf (refused), never NaN.
                let asym = (a - b).abs();
                if asym > SYMMETRY_TOL * largest {
                    return Err(ParamError::new(
                        name,
                        format!(
                            "{name} must be symmetric: system {sys}'s matrix has [{i}, {j}] = \
                             {a:e} and [{j}, {i}] = {b:e} (they may differ by at most \
                             {SYMMETRY_TOL:e} times its largest entry, {largest:e})"
                        ),
                    ));
                }
                let w = if i == j { a } else { a + b };
                if !w.is_finite() {
                    return Err(ParamError::new(
                        name,
                        format!(
                            "{name}: system {sys}'s entries [{i}, {j}] + [{j}, {i}] overflow \
                             float64 (the weight of z_{i} z_{j} is their sum)"
                        ),
                    ));
                }
                out.push(w);
            }
        }
    }
    Ok(out)
}

/// r . v, summed in order.
fn dot(r: &[f64], v: &[f64]) -> f64 {
    r.iter().zip(v).map(|(a, b)| a * b).sum::<f64>()
}

/// The most work between two calls of `learn`'s interrupt hook.
pub const CHECK_INTERVAL: std::time::Duration = std::time::Duration::from_millis(20);

/// Calls an interrupt hook when [`CHECK_INTERVAL`] has passed since the last call.
struct Clock<'a> {
    interrupt: Interrupt<'a>,
    last: std::time::Instant,
}

impl<'a> Clock<'a> {
    fn new(interrupt: Interrupt<'a>) -> Self {
        Self {
            interrupt,
            last: std::time::Instant::now(),
        }
    }

    /// Whether the hook, if due, asks to stop.
    fn stop(&mut self) -> bool {
        if self.last.elapsed() < CHECK_INTERVAL {
            return false;
        }
        self.last = std::time::Instant::now();
        (self.interrupt)()
    }
}

/// What the systems of the current time step held before it, system by system, to undo a
/// step that was interrupted: their weights, generators (their flags were all clear, as
/// diverged systems are skipped). Grown fallibly: when it cannot grow it is dropped, and
/// the step can no longer be undone ([`Journal::usable`]).
#[derive(Default)]
struct Journal {
    on: bool,
    systems: Vec<usize>,
    a: Vec<f64>,
    v: Vec<f64>,
    /// The residual form's traces and phi of each recorded system (phi = "auto"; empty
    /// otherwise), the three per-system rows one after another.
    t: Vec<f64>,
    streams: Vec<[Generator; N_STREAMS]>,
}

impl Journal {
    /// Starts a time step, keeping a journal of it or not (then freeing it).
    fn start(&mut self, keep: bool) {
        if keep {
            self.on = true;
            self.systems.clear();
            self.a.clear();
            self.v.clear();
            self.t.clear();
            self.streams.clear();
        } else if self.on || self.a.capacity() > 0 {
            *self = Self::default();
        }
    }

    /// Whether the current step can be undone.
    fn usable(&self) -> bool {
        self.on
    }

    /// Notes system `i`'s state before its update: its weights, generators and its rows of
    /// the batch-wide `traces` (each one row per system of `n_systems`, or empty).
    fn record(
        &mut self,
        (i, n_systems): (usize, usize),
        wa: &[f64],
        wv: &[f64],
        traces: [&[f64]; 3],
        streams: &[Generator; N_STREAMS],
    ) {
        if !self.on {
            return;
        }
        let rows = traces.map(|t| {
            let w = t.len() / n_systems;
            &t[i * w..(i + 1) * w]
        });
        let width: usize = rows.iter().map(|r| r.len()).sum();
        let grown = self.systems.try_reserve(1).is_ok()
            && self.a.try_reserve(wa.len()).is_ok()
            && self.v.try_reserve(wv.len()).is_ok()
            && self.t.try_reserve(width).is_ok()
            && self.streams.try_reserve(1).is_ok();
        if !grown {
            *self = Self::default();
            return;
        }
        self.systems.push(i);
        self.a.extend_from_slice(wa);
        self.v.extend_from_slice(wv);
        for r in rows {
            self.t.extend_from_slice(r);
        }
        self.streams.push(streams.clone());
    }

    /// Puts back every recorded system's state (`na`, `nv` weights each; `nv` = 0 for
    /// Q-learning's empty V) and its rows of `traces`.
    fn roll_back(
        &self,
        (na, nv): (usize, usize),
        wa: &mut [f64],
        wv: &mut [f64],
        traces: [&mut [f64]; 3],
        diverged: &mut [bool],
        streams: &mut [[Generator; N_STREAMS]],
    ) {
        let nv = if wv.is_empty() { 0 } else { nv };
        let n_systems = diverged.len();
        let widths = traces.each_ref().map(|t| t.len() / n_systems);
        let width: usize = widths.iter().sum();
        let mut traces = traces;
        for (k, &i) in self.systems.iter().enumerate() {
            wa[i * na..(i + 1) * na].copy_from_slice(&self.a[k * na..(k + 1) * na]);
            wv[i * nv..(i + 1) * nv].copy_from_slice(&self.v[k * nv..(k + 1) * nv]);
            let mut at = k * width;
            for (t, &w) in traces.iter_mut().zip(&widths) {
                t[i * w..(i + 1) * w].copy_from_slice(&self.t[at..at + w]);
                at += w;
            }
            streams[i] = self.streams[k].clone();
            diverged[i] = false;
        }
    }
}

/// One system's weights as they were before an update, to undo an update that diverged.
struct Undo {
    a: Vec<f64>,
    v: Vec<f64>,
}

impl Undo {
    fn new(na: usize, nv: usize) -> Self {
        Self {
            a: vec![0.0; na],
            v: vec![0.0; nv],
        }
    }

    /// System `i`'s Wa and, for advantage updating (`au`), its Wv (empty for Q-learning),
    /// out of all systems' `wa` and `wv`, saved first.
    fn weights<'w>(
        &mut self,
        i: usize,
        au: bool,
        wa: &'w mut [f64],
        wv: &'w mut [f64],
    ) -> (&'w mut [f64], &'w mut [f64]) {
        let (na, nv) = (self.a.len(), self.v.len());
        let wa = &mut wa[i * na..(i + 1) * na];
        let wv = if au {
            &mut wv[i * nv..(i + 1) * nv]
        } else {
            &mut wv[0..0]
        };
        self.a.copy_from_slice(wa);
        self.v[..wv.len()].copy_from_slice(wv);
        (wa, wv)
    }

    /// Puts back the weights saved by the last `weights`.
    fn restore(&self, wa: &mut [f64], wv: &mut [f64]) {
        wa.copy_from_slice(&self.a);
        wv.copy_from_slice(&self.v[..wv.len()]);
    }
}

fn all_finite(w: &[f64]) -> bool {
    w.iter().all(|v| v.is_finite())
}

fn check_finite(name: &'static str, v: &[f64]) -> Result<(), ParamError> {
    if all_finite(v) {
        Ok(())
    } else {
        Err(ParamError::new(
            name,
            format!("{name} must be finite, but it contains NaN or inf"),
        ))
    }
}

/// Actions must lie in the action bounds, where the approximators are evaluated.
fn check_actions(name: &'static str, u: &[f64]) -> Result<(), ParamError> {
    if u.iter().all(|u| (-1.0..=1.0).contains(u)) {
        Ok(())
    } else {
        Err(ParamError::new(
            name,
            format!(
                "{name} must be in the action bounds [-1, 1] (clip it as the environment does)"
            ),
        ))
    }
}

/// ||K_hat - K||_F of one system (+inf when undefined), `k` being K row by row.
fn gain_error(k: &[f64], g: &mut Greedy, wa: &[f64], scratch: &mut [f64]) -> f64 {
    g.gain(wa, scratch);
    let e = scratch
        .iter()
        .zip(k)
        .map(|(a, b)| (a - b) * (a - b))
        .sum::<f64>()
        .sqrt();
    if e.is_nan() { f64::INFINITY } else { e }
}

/// The rates of updates 11 (or 14) and 12.
#[derive(Debug, Clone, Copy)]
struct Rates {
    alpha: f64,
    beta: f64,
}

/// Updates 11 (or 14) and 12 on one system's weights, given A_ref_old(x) and `td`, the
/// temporal difference [R + g V(x') - V(x)] / dt of the transition (at dt = 0 update 14's
/// r + ln(gamma) V(x) + dV/dt):
///
/// (11) A(x,u) <-alpha- A_ref_old(x) + td
/// (12) V(x)   <-beta-  V(x) + [A_ref_new(x) - A_ref_old(x)] / alpha
///
/// `z` = (x, u); `zg` is scratch of length n + m for the greedy action at x.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn learn_advantage(
    g: &mut Greedy,
    wa: &mut [f64],
    wv: &mut [f64],
    z: &[f64],
    zg: &mut [f64],
    aref_old: f64,
    td: f64,
    rates: Rates,
) {
    let n = g.n;
    let Rates { alpha, beta } = rates;
    let delta = aref_old + td - quadratic(wa, z);
    add_gradient(wa, z, alpha * delta);
    zg[..n].copy_from_slice(&z[..n]);
    g.action(wa, zg);
    let aref_new = quadratic(wa, zg);
    add_gradient(wv, &z[..n], beta * (aref_new - aref_old) / alpha);
}

/// Update 13 at `zn` = (x, u): A(x,u) <-omega- A(x,u) - A_ref(x), whose error is -A_ref(x).
#[inline(always)]
fn normalize_at(g: &mut Greedy, wa: &mut [f64], zn: &[f64], zg: &mut [f64], omega: f64) {
    let n = g.n;
    zg[..n].copy_from_slice(&zn[..n]);
    g.action(wa, zg);
    let aref = quadratic(wa, zg);
    add_gradient(wa, zn, -omega * aref);
}

/// `count` normalizing updates 13, each at a state and an action uniform in [-1, 1] drawn
/// (state first, then action) from `gn`, the system's normalizing stream.
#[inline(always)]
fn normalize_drawn(
    g: &mut Greedy,
    wa: &mut [f64],
    gn: &mut Generator,
    count: usize,
    zn: &mut [f64],
    zg: &mut [f64],
    omega: f64,
) {
    for _ in 0..count {
        for v in zn.iter_mut() {
            *v = rng::uniform(gn, -1.0, 1.0);
        }
        normalize_at(g, wa, zn, zg, omega);
    }
}

/// Eq. 7 on one system's weights: Q(x,u) <-alpha- r + g max_u' Q(x', u'), the maximum at
/// the greedy u' under the learner's reading. `z` = (x, u), `x_next` = x', `r` = R_dt.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn learn_q(
    gr: &mut Greedy,
    wa: &mut [f64],
    z: &[f64],
    zg: &mut [f64],
    x_next: &[f64],
    r: f64,
    g: f64,
    alpha: f64,
) {
    let delta = q_delta(gr, wa, z, zg, x_next, r, g);
    add_gradient(wa, z, alpha * delta);
}

/// Eq. 7's residual r + g Q(x', u*(x')) - Q(z), every form's: `zg` gets (x', u*(x')).
#[inline(always)]
fn q_delta(
    gr: &mut Greedy,
    wa: &[f64],
    z: &[f64],
    zg: &mut [f64],
    x_next: &[f64],
    r: f64,
    g: f64,
) -> f64 {
    let n = gr.n;
    zg[..n].copy_from_slice(x_next);
    gr.action(wa, zg);
    r + g * quadratic(wa, zg) - quadratic(wa, z)
}

/// z'Mz for a full matrix M stored row by row.
fn quadratic_full(m: &[f64], z: &[f64]) -> f64 {
    let k = z.len();
    (0..k)
        .map(|i| {
            z[i] * m[i * k..(i + 1) * k]
                .iter()
                .zip(z)
                .map(|(a, b)| a * b)
                .sum::<f64>()
        })
        .sum()
}

/// 2 x'Wv y for the symmetric Wv of the weights (x'Wv y + y'Wv x).
fn bilinear(w: &[f64], x: &[f64], y: &[f64]) -> f64 {
    let mut k = 0;
    let mut sum = 0.0;
    for i in 0..x.len() {
        for j in i..x.len() {
            // w_ij z_i z_j differentiated along y: w_ij (x_i y_j + y_i x_j).
            sum += w[k] * (x[i] * y[j] + y[i] * x[j]);
            k += 1;
        }
    }
    sum
}

mod columns;
mod residual;

#[cfg(test)]
mod tests {
    /// The frozen copy of the old scalar kernel, the oracle of the kernels' tests: compiled
    /// for the tests only, never into the library.
    mod reference;

    use super::*;
    use crate::systems::Preset;

    fn config(algorithm: Algorithm, preset: Preset, dt: f64, n_systems: usize) -> Config {
        Config {
            algorithm,
            n_systems,
            system: Arc::new(preset.build(dt, 0.9).unwrap()),
            alpha: if algorithm == Algorithm::QLearning {
                1.0
            } else {
                0.3
            },
            beta: 0.3,
            omega: 0.3,
            reward_noise_std: 0.0,
            explore_prob: 0.5,
            normalizations_per_step: 1,
            seed: 0,
            maximizer: Reading::Linear,
            method: Method::Direct,
            k: 1.0,
        }
    }

    #[test]
    fn weights_and_matrices_round_trip() {
        let m =
            nalgebra::DMatrix::from_row_slice(3, 3, &[1.0, 2.0, 3.0, 2.0, 4.0, 5.0, 3.0, 5.0, 6.0]);
        let w = weights_of(&m);
        assert_eq!(w, vec![1.0, 4.0, 6.0, 4.0, 10.0, 6.0]);
        assert_eq!(matrix_of(&w, 3), m);
        let z = [0.3, -0.7, 1.1];
        let direct = (m.transpose() * nalgebra::DVector::from_column_slice(&z))
            .dot(&nalgebra::DVector::from_column_slice(&z));
        assert!((quadratic(&w, &z) - direct).abs() < 1e-14);
    }

    #[test]
    fn greedy_is_the_clipped_vertex() {
        // n = 2, m = 2: Wa_uu = [[-2, 0.5], [0.5, -1]], Wa_ux = [[1, 0], [0, 2]] / 2 ...
        let (n, m) = (2, 2);
        let full = nalgebra::DMatrix::from_row_slice(
            4,
            4,
            &[
                0.0, 0.0, 0.3, -0.1, 0.0, 0.0, 0.2, 0.4, 0.3, 0.2, -2.0, 0.5, -0.1, 0.4, 0.5, -1.0,
            ],
        );
        let w = weights_of(&full);
        let mut g = Greedy::new(n, m);
        let mut k = vec![0.0; 4];
        g.gain(&w, &mut k);
        let uu = full.view((2, 2), (2, 2)).into_owned();
        let ux = full.view((2, 0), (2, 2)).into_owned();
        let want = uu.try_inverse().unwrap() * ux;
        for (a, b) in k.iter().zip(want.transpose().as_slice()) {
            assert!((a - b).abs() < 1e-14, "{k:?} {want}");
        }
        let mut z = vec![0.5, -0.25, 0.0, 0.0];
        g.action(&w, &mut z);
        let u = -(&want * nalgebra::DVector::from_column_slice(&[0.5, -0.25]));
        assert!((z[2] - u[0].clamp(-1.0, 1.0)).abs() < 1e-14);
        assert!((z[3] - u[1].clamp(-1.0, 1.0)).abs() < 1e-14);
    }

    #[test]
    fn the_box_maximizer_is_the_maximum_over_the_interval() {
        // n = m = 1: A = w2 x^2 + w3 x u + w4 u^2.
        let mut g = Greedy::new(1, 1);
        g.box_max = true;
        for (w3, w4) in [
            (1.0, -2.0),
            (3.0, -1.0),
            (-0.5, 0.3),
            (0.5, 0.0),
            (0.0, 1.0),
        ] {
            let w = [0.7, w3, w4];
            let mut z = [0.8, 0.0];
            g.action(&w, &mut z);
            let best = (0..=2000)
                .map(|k| -1.0 + k as f64 / 1000.0)
                .map(|u| w3 * 0.8 * u + w4 * u * u)
                .fold(f64::NEG_INFINITY, f64::max);
            let got = w3 * 0.8 * z[1] + w4 * z[1] * z[1];
            assert!(got >= best - 1e-12 && z[1].abs() <= 1.0, "{w3} {w4}: {z:?}");
        }
    }

    #[test]
    fn both_learn_the_papers_system() {
        for alg in [Algorithm::AdvantageUpdating, Algorithm::QLearning] {
            let mut l = Learners::new(config(alg, Preset::Paper, 0.1, 20)).unwrap();
            let (steps, stop) = l.learn(200_000, Some(0.05)).unwrap();
            assert_eq!(stop, Some(Stop::Learned), "{alg:?}: {steps}");
        }
    }

    #[test]
    fn the_optimum_is_a_fixed_point_of_advantage_updating() {
        // Double integrator with R = 20, so that |Kx| <= 1 on the protocol's states and the
        // quadratic optimum is the box-constrained one there.
        let a = nalgebra::DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.0]);
        let b = nalgebra::DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
        let eye = nalgebra::DMatrix::identity(2, 2);
        let r = nalgebra::DMatrix::from_element(1, 1, 20.0);
        let sys = Arc::new(LinearQuadratic::new(a, b, eye, r, None, 0.1, 0.9).unwrap());
        for method in [
            Method::Direct,
            Method::Residual(Phi::Fixed(0.25)),
            Method::Residual(Phi::Auto {
                mu: 0.1,
                trace: 0.01,
            }),
            Method::ResidualGradient,
        ] {
            optimum_is_a_fixed_point(sys.clone(), method);
        }
    }

    /// The optimum zeroes every residual (11's, 13's), so it is a fixed point of each method.
    fn optimum_is_a_fixed_point(sys: Arc<LinearQuadratic>, method: Method) {
        let mut c = config(Algorithm::AdvantageUpdating, Preset::Paper, 0.1, 3);
        c.system = sys.clone();
        c.alpha = 0.01;
        c.beta = 0.01;
        c.omega = 0.01;
        c.method = method;
        let mut l = Learners::new(c).unwrap();
        let wa: Vec<f64> = weights_of(&sys.advantage_matrix())
            .iter()
            .map(|v| -v)
            .collect();
        let wv: Vec<f64> = weights_of(sys.p()).iter().map(|v| -v).collect();
        for i in 0..3 {
            l.batch.weights_mut(0)[i * 6..(i + 1) * 6].copy_from_slice(&wa);
            l.batch.weights_mut(1)[i * 3..(i + 1) * 3].copy_from_slice(&wv);
        }
        l.learn(2000, None).unwrap();
        for i in 0..3 {
            for (got, want) in l.wa()[i * 6..(i + 1) * 6].iter().zip(&wa) {
                assert!(
                    (got - want).abs() < 1e-12 * want.abs().max(1.0),
                    "{got} {want}"
                );
            }
            for (got, want) in l.wv()[i * 3..(i + 1) * 3].iter().zip(&wv) {
                assert!(
                    (got - want).abs() < 1e-12 * want.abs().max(1.0),
                    "{got} {want}"
                );
            }
        }
        assert!(l.policy_error() < 1e-12);
    }

    #[test]
    fn chunking_and_batch_size_do_not_change_a_number() {
        let c = config(
            Algorithm::AdvantageUpdating,
            Preset::DoubleIntegrator,
            0.03,
            5,
        );
        let mut a = Learners::new(c.clone()).unwrap();
        a.learn(300, None).unwrap();
        let mut b = Learners::new(c.clone()).unwrap();
        for _ in 0..3 {
            b.learn(100, None).unwrap();
        }
        assert_eq!(a.wa(), b.wa());
        assert_eq!(a.wv(), b.wv());
        let mut big = Learners::new(Config { n_systems: 7, ..c }).unwrap();
        big.learn(300, None).unwrap();
        let na = n_weights(3);
        assert_eq!(a.wa()[..5 * na], big.wa()[..5 * na]);
    }

    #[test]
    fn an_interrupted_learn_is_a_shorter_run_to_the_bit() {
        // The scalar kernel, with steps long enough (tens of ms) for the hook to be due
        // within one: the interrupted step is undone from the journal.
        let preset = Preset::Random {
            n_states: 8,
            n_actions: 3,
            seed: 1,
        };
        // Baird's phi = "auto" too: its traces are part of what the journal puts back.
        let auto = Method::Residual(residual::Phi::Auto {
            mu: 0.1,
            trace: 0.01,
        });
        for (alg, method) in [
            (Algorithm::AdvantageUpdating, Method::Direct),
            (Algorithm::QLearning, Method::Direct),
            (Algorithm::AdvantageUpdating, auto),
            (Algorithm::AdvantageLearning, auto),
        ] {
            for (stop_at, tol) in [(1, None), (3, None), (2, Some(1e-12))] {
                let c = Config {
                    reward_noise_std: 0.1,
                    method,
                    ..config(alg, preset, 0.03, 40_000)
                };
                let mut a = Learners::new(c.clone()).unwrap();
                let calls = std::cell::Cell::new(0);
                let hook = || {
                    calls.set(calls.get() + 1);
                    calls.get() >= stop_at
                };
                let (done, why) = a
                    .learn_interruptible(1000, tol, &hook, Threads::ONE)
                    .unwrap();
                assert!(done < 1000 && why.is_none() && calls.get() == stop_at);
                assert_eq!(a.steps_taken(), done);
                let mut b = Learners::new(c).unwrap();
                b.learn(done, tol).unwrap();
                assert!(
                    a.save().unwrap() == b.save().unwrap(),
                    "{alg:?} stopped after {done} steps"
                );
            }
        }
    }

    /// The protocol's transition of every system for the next time step of `l`, drawn from
    /// copies of the streams as `learn` draws them: (x, u, R_dt, x', r(x, u)).
    #[allow(clippy::type_complexity)]
    fn protocol_transitions(l: &Learners) -> (Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>) {
        let s = l.config.system.clone();
        let (n, m) = l.dims();
        let na = n_weights(n + m);
        let mut g = Greedy::new(n, m);
        g.box_max = l.config.maximizer == Reading::Box;
        let (mut xs, mut us, mut rs, mut xns, mut rates) = (vec![], vec![], vec![], vec![], vec![]);
        for i in 0..l.n_systems() {
            let mut gp = l.batch.streams()[i][STREAM_PROTOCOL].clone();
            let mut z = vec![0.0; n + m];
            for v in z[..n].iter_mut() {
                *v = rng::uniform(&mut gp, -1.0, 1.0);
            }
            let explores = rng::unit(&mut gp) < l.config.explore_prob;
            let ue: Vec<f64> = (0..m).map(|_| rng::uniform(&mut gp, -1.0, 1.0)).collect();
            g.action(&l.wa()[i * na..(i + 1) * na], &mut z);
            if explores {
                z[n..].copy_from_slice(&ue);
            }
            let (x, u) = z.split_at(n);
            let mut xn = vec![0.0; n];
            s.next_state(x, u, &mut xn);
            let w_rows = s.reward_rate_matrix().transpose().as_slice().to_vec();
            xs.extend_from_slice(x);
            us.extend_from_slice(u);
            rs.push(s.reward(x, u));
            xns.extend_from_slice(&xn);
            rates.push(-quadratic_full(&w_rows, &z));
        }
        (xs, us, rs, xns, rates)
    }

    fn assert_close(a: &[f64], b: &[f64], tol: f64) {
        assert_eq!(a.len(), b.len());
        for (x, y) in a.iter().zip(b) {
            assert!(
                (x - y).abs() <= tol * x.abs().max(y.abs()).max(1.0),
                "{x} vs {y}"
            );
        }
    }

    #[test]
    fn update_on_the_protocols_transitions_is_a_step_of_learn() {
        let methods = [
            Method::Direct,
            Method::Residual(Phi::Fixed(0.3)),
            Method::Residual(Phi::Auto {
                mu: 0.1,
                trace: 0.05,
            }),
            Method::ResidualGradient,
        ];
        for method in methods {
            update_is_a_step_of_learn(method);
        }
    }

    fn update_is_a_step_of_learn(method: Method) {
        let cases = [
            (Algorithm::AdvantageUpdating, Preset::DoubleIntegrator, 0.03),
            (Algorithm::AdvantageUpdating, Preset::DoubleIntegrator, 0.0),
            (Algorithm::QLearning, Preset::DoubleIntegrator, 0.1),
            (Algorithm::AdvantageLearning, Preset::DoubleIntegrator, 0.1),
            (
                Algorithm::AdvantageUpdating,
                Preset::Random {
                    n_states: 3,
                    n_actions: 2,
                    seed: 2,
                },
                0.05,
            ),
        ];
        for (alg, preset, dt) in cases {
            let mut c = config(alg, preset, dt, 6);
            c.normalizations_per_step = 2;
            c.alpha = 0.1;
            c.method = method;
            c.k = 3.0;
            let mut a = Learners::new(c.clone()).unwrap();
            a.learn(50, None).unwrap();
            let mut b = a.clone();
            for _ in 0..20 {
                let (x, u, r, xn, rate) = protocol_transitions(&b);
                a.learn(1, None).unwrap();
                if dt > 0.0 {
                    b.update(&x, &u, &r, Some(&xn)).unwrap();
                } else {
                    b.update(&x, &u, &rate, None).unwrap();
                }
                if alg != Algorithm::AdvantageUpdating {
                    // The same arithmetic on the same numbers.
                    assert_eq!(a.wa(), b.wa());
                    assert_eq!(a.traces(), b.traces());
                    assert_eq!(a.phi_auto(), b.phi_auto());
                } else {
                    // learn's temporal difference is written in the scaled model.
                    assert_close(a.wa(), b.wa(), 1e-12);
                    assert_close(a.wv(), b.wv(), 1e-12);
                }
                // The weights agree to rounding only: carry on from the same ones.
                b.batch.weights_mut(0).copy_from_slice(a.wa());
                b.batch.weights_mut(1).copy_from_slice(a.wv());
                for j in 2..5 {
                    let w = a.batch.weights(j).to_vec();
                    b.batch.weights_mut(j).copy_from_slice(&w);
                }
                // update draws the normalizing updates as learn does, and nothing else.
                for i in 0..6 {
                    let st = |l: &Learners, k| rng::state(&l.batch.streams()[i][k]);
                    assert_eq!(st(&a, STREAM_NORMALIZE), st(&b, STREAM_NORMALIZE));
                    assert_eq!(st(&b, STREAM_ACT), st(&a, STREAM_ACT));
                }
                // The protocol's draws were the caller's: move on to the next ones.
                b.batch.streams_mut().clone_from_slice(a.batch.streams());
            }
            assert_eq!(b.steps_taken(), 70);
        }
    }

    #[test]
    fn update_diverges_system_by_system_and_skips_frozen_systems() {
        let c = config(
            Algorithm::AdvantageUpdating,
            Preset::DoubleIntegrator,
            0.1,
            3,
        );
        let mut l = Learners::new(c).unwrap();
        let (wa, wv) = (l.wa().to_vec(), l.wv().to_vec());
        let mut x = vec![0.5; 6];
        x[2] = 1e200; // system 1: x^2 x^2 overflows
        let (u, r) = (vec![0.1; 3], vec![-1.0; 3]);
        l.update(&x, &u, &r, Some(&x.clone())).unwrap();
        assert_eq!(l.diverged(), &[false, true, false]);
        assert_eq!(l.wa()[6..12], wa[6..12]);
        assert_eq!(l.wv()[3..6], wv[3..6]);
        assert_ne!(l.wa()[..6], wa[..6]);
        let before = l.save().unwrap();
        let x = vec![0.3; 6];
        l.update(&x, &u, &r, Some(&x)).unwrap();
        let after = l.save().unwrap();
        // The frozen system's weights and generators are untouched.
        assert_eq!(l.wa()[6..12], wa[6..12]);
        assert_eq!(before.streams[160..320], after.streams[160..320]);
        assert!(l.normalize(&[1e200; 6], &u).is_ok());
        assert!(l.diverged().iter().all(|&d| d));
    }

    #[test]
    fn update_and_normalize_refuse_bad_input_and_change_nothing() {
        let c = config(
            Algorithm::AdvantageUpdating,
            Preset::DoubleIntegrator,
            0.1,
            2,
        );
        let mut l = Learners::new(c).unwrap();
        let before = l.save().unwrap();
        let (x, u, r) = (vec![0.1; 4], vec![0.2; 2], vec![0.0; 2]);
        let name = |e: ParamError| e.name;
        assert_eq!(name(l.update(&x[..3], &u, &r, Some(&x)).unwrap_err()), "x");
        assert_eq!(
            name(l.update(&x, &u, &r[..1], Some(&x)).unwrap_err()),
            "reward"
        );
        assert_eq!(
            name(l.update(&x, &[1.5, 0.0], &r, Some(&x)).unwrap_err()),
            "u"
        );
        assert_eq!(
            name(l.update(&x, &u, &[f64::NAN, 0.0], Some(&x)).unwrap_err()),
            "reward"
        );
        assert_eq!(name(l.update(&x, &u, &r, None).unwrap_err()), "x_next");
        assert_eq!(name(l.normalize(&x, &[2.0, 0.0]).unwrap_err()), "u");
        assert_eq!(name(l.act(&x[..2], false).unwrap_err()), "x");
        assert_eq!(l.save().unwrap(), before);
        let c0 = config(
            Algorithm::AdvantageUpdating,
            Preset::DoubleIntegrator,
            0.0,
            2,
        );
        let mut l0 = Learners::new(c0).unwrap();
        assert!(
            l0.update(&x, &u, &r, Some(&x))
                .unwrap_err()
                .message
                .contains("dt = 0")
        );
        let mut q = Learners::new(config(
            Algorithm::QLearning,
            Preset::DoubleIntegrator,
            0.1,
            2,
        ))
        .unwrap();
        assert!(q.normalize(&x, &u).is_err() && q.value(&x).is_err());
        assert!(q.set_value_matrices(&[0.0; 8]).is_err());
        // A step count that one more update would wrap.
        l.batch.add_steps(u64::MAX);
        assert_eq!(name(l.update(&x, &u, &r, Some(&x)).unwrap_err()), "update");
        assert_eq!(name(l.learn(1, None).unwrap_err()), "max_steps");
        assert_eq!(l.learn(0, None).unwrap().0, 0);
    }

    #[test]
    fn act_is_greedy_or_explores_from_its_own_stream() {
        let mut c = config(
            Algorithm::AdvantageUpdating,
            Preset::DoubleIntegrator,
            0.1,
            400,
        );
        let mut l = Learners::new(c.clone()).unwrap();
        l.learn(30, None).unwrap();
        let x: Vec<f64> = (0..800).map(|k| ((k % 17) as f64 / 8.0) - 1.0).collect();
        let greedy = l.act(&x, false).unwrap();
        let mut g = Greedy::new(2, 1);
        for i in 0..400 {
            let mut z = [x[2 * i], x[2 * i + 1], 0.0];
            g.action(&l.wa()[i * 6..(i + 1) * 6], &mut z);
            assert_eq!(greedy[i], z[2]);
        }
        let protocol = |l: &Learners| rng::state(&l.batch.streams()[7][STREAM_PROTOCOL]);
        let p0 = protocol(&l);
        let explored = l.act(&x, true).unwrap();
        // act draws from its own stream only.
        assert_eq!(protocol(&l), p0);
        let changed = explored.iter().zip(&greedy).filter(|(a, b)| a != b).count();
        assert!((120..280).contains(&changed), "{changed}");
        assert!(explored.iter().all(|u| (-1.0..=1.0).contains(u)));
        c.explore_prob = 0.0;
        let mut never = Learners::new(c.clone()).unwrap();
        assert_eq!(never.act(&x, true).unwrap(), never.act(&x, false).unwrap());
        c.explore_prob = 1.0;
        let mut always = Learners::new(c).unwrap();
        let u = always.act(&x, true).unwrap();
        let mean = u.iter().sum::<f64>() / 400.0;
        let mean2 = u.iter().map(|v| v * v).sum::<f64>() / 400.0;
        assert!(
            mean.abs() < 0.15 && (mean2 - 1.0 / 3.0).abs() < 0.06,
            "{mean} {mean2}"
        );
    }

    #[test]
    fn values_are_the_quadratic_forms() {
        let c = config(
            Algorithm::AdvantageUpdating,
            Preset::DoubleIntegrator,
            0.1,
            2,
        );
        let mut l = Learners::new(c).unwrap();
        l.learn(40, None).unwrap();
        let x = [0.3, -0.7, 1.1, 0.2];
        let u = [0.4, -0.9];
        let v = l.value(&x).unwrap();
        let a = l.advantage(&x, &u).unwrap();
        let aref = l.advantage_ref(&x).unwrap();
        let greedy = l.act(&x, false).unwrap();
        let at_greedy = l.advantage(&x, &greedy).unwrap();
        for i in 0..2 {
            let mv = matrix_of(&l.wv()[i * 3..(i + 1) * 3], 2);
            let ma = matrix_of(&l.wa()[i * 6..(i + 1) * 6], 3);
            let xv = nalgebra::DVector::from_column_slice(&x[2 * i..2 * i + 2]);
            let zv = nalgebra::DVector::from_column_slice(&[x[2 * i], x[2 * i + 1], u[i]]);
            assert!((v[i] - xv.dot(&(&mv * &xv))).abs() < 1e-15);
            assert!((a[i] - zv.dot(&(&ma * &zv))).abs() < 1e-15);
            assert_eq!(aref[i], at_greedy[i]);
        }
    }

    #[test]
    fn matrices_set_the_weights_all_or_nothing() {
        let c = config(
            Algorithm::AdvantageUpdating,
            Preset::DoubleIntegrator,
            0.1,
            2,
        );
        let mut l = Learners::new(c).unwrap();
        let sym = [1.0, 2.0, 3.0, 2.0, 4.0, 5.0, 3.0, 5.0, 6.0];
        let mut two = sym.to_vec();
        two.extend(sym.iter().map(|v| -v));
        l.set_advantage_matrices("advantage_matrices", &two)
            .unwrap();
        assert_eq!(&l.wa()[..6], [1.0, 4.0, 6.0, 4.0, 10.0, 6.0]);
        assert_eq!(matrix_of(&l.wa()[6..], 3), -matrix_of(&l.wa()[..6], 3));
        let before = l.save().unwrap();
        let mut asym = two.clone();
        asym[10] += 1e-6; // system 1, [0, 1]
        let e = l
            .set_advantage_matrices("advantage_matrices", &asym)
            .unwrap_err();
        assert!(
            e.message.contains("symmetric") && e.message.contains("system 1"),
            "{e}"
        );
        let mut huge = two.clone();
        huge[1] = f64::MAX;
        huge[3] = f64::MAX;
        let e = l
            .set_advantage_matrices("advantage_matrices", &huge)
            .unwrap_err();
        assert!(e.message.contains("overflow"), "{e}");
        let mut nan = two.clone();
        nan[4] = f64::NAN;
        assert!(l.set_advantage_matrices("q_matrices", &nan).is_err());
        assert!(l.set_advantage_matrices("a", &two[..9]).is_err());
        assert!(
            l.set_value_matrices(&[1.0, 2.0, 2.5, 3.0, 0.0, 0.0, 0.0, 0.0])
                .is_err()
        );
        assert_eq!(l.save().unwrap(), before);
        // Rounding-level asymmetry is accepted; the quadratic form is kept.
        let mut nearly = two.clone();
        nearly[1] *= 1.0 + 1e-14;
        l.set_advantage_matrices("advantage_matrices", &nearly)
            .unwrap();
        assert_eq!(l.wa()[1], nearly[1] + nearly[3]);
        l.set_value_matrices(&[1.0, 0.5, 0.5, 2.0, 0.0, 0.0, 0.0, 0.0])
            .unwrap();
        assert_eq!(l.wv(), vec![1.0, 1.0, 2.0, 0.0, 0.0, 0.0]);
    }

    #[test]
    fn advantage_learning_refuses_dt_0_and_a_bad_k() {
        let mut c = config(
            Algorithm::AdvantageLearning,
            Preset::DoubleIntegrator,
            0.0,
            2,
        );
        assert_eq!(Learners::new(c.clone()).unwrap_err().name, "dt");
        c.system = Arc::new(Preset::DoubleIntegrator.build(0.1, 0.9).unwrap());
        for k in [0.0, -1.0, f64::NAN, f64::INFINITY, 1e-320] {
            c.k = k;
            assert_eq!(Learners::new(c.clone()).unwrap_err().name, "k", "{k}");
        }
        c.k = 2.0;
        c.method = Method::Residual(Phi::Fixed(2.0));
        assert_eq!(Learners::new(c).unwrap_err().name, "phi");
    }

    #[test]
    fn advantage_learning_with_k_dt_1_is_q_learning() {
        let mut q = config(Algorithm::QLearning, Preset::DoubleIntegrator, 0.1, 8);
        q.alpha = 0.5;
        let mut al = q.clone();
        al.algorithm = Algorithm::AdvantageLearning;
        al.k = 10.0;
        let (mut q, mut al) = (Learners::new(q).unwrap(), Learners::new(al).unwrap());
        assert_eq!(q.wa(), al.wa());
        q.learn(30, None).unwrap();
        al.learn(30, None).unwrap();
        assert_close(q.wa(), al.wa(), 1e-12);
    }

    #[test]
    fn a_saved_state_continues_bit_for_bit_and_bad_states_change_nothing() {
        let auto = Method::Residual(Phi::Auto {
            mu: 0.1,
            trace: 0.01,
        });
        for (alg, method) in [
            (Algorithm::AdvantageUpdating, Method::Direct),
            (Algorithm::QLearning, Method::Direct),
            (Algorithm::AdvantageUpdating, auto),
            (Algorithm::QLearning, auto),
            (Algorithm::AdvantageLearning, auto),
        ] {
            let mut c = config(alg, Preset::DoubleIntegrator, 0.1, 5);
            c.method = method;
            c.alpha = 0.1;
            c.reward_noise_std = 0.2;
            let mut a = Learners::new(c.clone()).unwrap();
            a.learn(100, None).unwrap();
            a.act(&[0.1; 10], true).unwrap();
            let saved = a.save().unwrap();
            let mut b = Learners::new(c.clone()).unwrap();
            b.restore(&saved).unwrap();
            assert_eq!(b.save().unwrap(), saved);
            a.learn(100, None).unwrap();
            b.learn(100, None).unwrap();
            assert_eq!(
                (a.wa(), a.wv(), a.steps_taken()),
                (b.wa(), b.wv(), b.steps_taken())
            );
            assert_eq!(a.save(), b.save());
            assert_eq!(a.act(&[0.2; 10], true), b.act(&[0.2; 10], true));
            let state = b.save().unwrap();
            let mut short = saved.clone();
            short.weights.pop();
            let mut nan = saved.clone();
            nan.weights[8..16].copy_from_slice(&f64::NAN.to_le_bytes());
            let mut flag = saved.clone();
            flag.diverged[1] = 2;
            let mut zero = saved.clone();
            zero.streams[32..64].fill(0);
            let other = Learners::new(Config {
                n_systems: 6,
                ..c.clone()
            })
            .unwrap()
            .save()
            .unwrap();
            for (bad, why) in [
                (short, "does not fit"),
                (nan, "non-finite"),
                (flag, "flag"),
                (zero, "all-zero"),
                (other, "does not fit"),
            ] {
                assert!(b.restore(&bad).unwrap_err().contains(why), "{why}");
                assert_eq!(b.save().unwrap(), state);
            }
        }
    }
}
