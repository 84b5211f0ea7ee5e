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
//! [`Maximizer`] also offers the box reading for m = 1):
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
//! `crate::linear_quadratic` (w = W/dt, y = (x' - x)/dt = a x + b u, d = (1 - g)/dt):
//! [R + g V(x') - V(x)] / dt = -z'wz - d V(x) + g (2 x'Wv y + dt y'Wv y), which loses nothing
//! to cancellation at small dt and at dt = 0 is update 14's r + ln(gamma) V(x) + dV/dt.
//! Reward noise of std s adds s N(0, 1) to R_dt (s N(0, 1)/dt to the difference), and at
//! dt = 0 to the reinforcement rate r.
//!
//! # Random streams and determinism
//! As for the 1-D learners: system i owns streams that start i long jumps (2^192 draws) and
//! then k jumps (2^128 draws) after `rng::generator(seed)`: stream 0 the initial weights
//! (A's or Q's first, in the order of the weights, then V's), 1 the protocol, 2 the
//! normalizing updates, 3 the reward noise (drawn only when its std is > 0). A system's
//! numbers depend on the seed and its index only, never on `n_systems` or on how `learn` is
//! called; a Q-learner and an advantage learner with the same seed start from the same A/Q
//! weights and see the same states, coins, actions and noise. The streams are not the 1-D
//! learners' (those draw two 32-bit uniforms per output): with n = m = 1 these learners do
//! the same arithmetic on different random numbers.
//!
//! # Kernels
//! Systems with n <= 4 states and m <= 2 actions run through the column kernel of
//! `columns` (systems in SIMD columns, sizes as const parameters); the others through the
//! scalar loop of [`GeneralLearners::learn`]. Both give the same bits (the tests compare
//! them, and the column kernel with every chunking and stopping rule, against a frozen copy
//! of the scalar kernel, `reference`).
//!
//! # Divergence
//! As the 1-D learners' default (the paper has no divergence rule): a system diverges only
//! when, after a time step, a weight is non-finite. That step is undone and the system
//! frozen; diverged systems are left out of the criterion.

use std::sync::Arc;

use crate::learners::{
    INIT_RANGE, Stop, check_explore_prob, check_n_systems, check_noise, check_rate, check_tol,
};
use crate::linear_quadratic::LinearQuadratic;
use crate::lqr::ParamError;
use crate::rng::{self, Generator};

const STREAM_INIT: usize = 0;
const STREAM_PROTOCOL: usize = 1;
const STREAM_NORMALIZE: usize = 2;
const STREAM_NOISE: usize = 3;
const N_STREAMS: usize = 4;

/// Which of the paper's two algorithms.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Algorithm {
    AdvantageUpdating,
    QLearning,
}

/// Which action the "maximum" over actions is taken at (notes section 5).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Maximizer {
    /// u = clip(-Wa_uu^-1 Wa_ux x): the vertex of the quadratic in u, clipped to the box.
    Linear,
    /// The true maximum of the quadratic over [-1, 1] (m = 1 only): the vertex when the
    /// quadratic is concave there and the vertex lies inside, else the better end point.
    Box,
}

/// The learners' parameters (see the module documentation).
#[derive(Debug, Clone)]
pub struct GeneralConfig {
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
    pub maximizer: Maximizer,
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
            z[n + k] = (-self.rhs[k]).clamp(-1.0, 1.0);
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
pub struct GeneralLearners {
    config: GeneralConfig,
    /// A's (or Q's) weights, `n_weights(n + m)` per system, system after system.
    wa: Vec<f64>,
    /// V's weights (advantage updating), `n_weights(n)` per system.
    wv: Vec<f64>,
    diverged: Vec<bool>,
    streams: Vec<[Generator; N_STREAMS]>,
    steps: u64,
    bound: f64,
    /// K row by row, for the criterion.
    k: Vec<f64>,
}

fn streams(seed: u64, n: usize) -> Vec<[Generator; N_STREAMS]> {
    let mut start = rng::generator(seed);
    (0..n)
        .map(|_| {
            let mut g = start.clone();
            start.long_jump();
            std::array::from_fn(|_| {
                let s = g.clone();
                g.jump();
                s
            })
        })
        .collect()
}

impl GeneralLearners {
    pub fn new(config: GeneralConfig) -> Result<Self, ParamError> {
        check_n_systems(config.n_systems)?;
        check_rate("alpha", config.alpha)?;
        check_noise(config.reward_noise_std)?;
        check_explore_prob(config.explore_prob)?;
        let s = &config.system;
        if config.algorithm == Algorithm::AdvantageUpdating {
            check_rate("beta", config.beta)?;
            check_rate("omega", config.omega)?;
        } else if s.dt() == 0.0 {
            return Err(ParamError::new(
                "dt",
                "Q-learning has no continuous-time form: the system's dt must be > 0",
            ));
        }
        let (n, m) = (s.n_states(), s.n_actions());
        if config.maximizer == Maximizer::Box && m != 1 {
            return Err(ParamError::new(
                "maximizer",
                format!("maximizer='box' needs a single action (m = 1), the system has m = {m}"),
            ));
        }
        let (na, nv) = (n_weights(n + m), n_weights(n));
        let total = config
            .n_systems
            .checked_mul(na + nv)
            .filter(|&t| t <= isize::MAX as usize / 8)
            .ok_or_else(|| ParamError::new("n_systems", "n_systems is too large to allocate"))?;
        let _ = total;
        let mut st = streams(config.seed, config.n_systems);
        let au = config.algorithm == Algorithm::AdvantageUpdating;
        let mut wa = Vec::new();
        let mut wv = Vec::new();
        wa.try_reserve_exact(config.n_systems * na)
            .map_err(|_| ParamError::new("n_systems", "n_systems is too large to allocate"))?;
        if au {
            wv.try_reserve_exact(config.n_systems * nv)
                .map_err(|_| ParamError::new("n_systems", "n_systems is too large to allocate"))?;
        }
        for g in st.iter_mut() {
            let g = &mut g[STREAM_INIT];
            for _ in 0..na {
                wa.push(rng::uniform(g, -INIT_RANGE, INIT_RANGE));
            }
            if au {
                for _ in 0..nv {
                    wv.push(rng::uniform(g, -INIT_RANGE, INIT_RANGE));
                }
            }
        }
        let k = s.k().transpose().as_slice().to_vec();
        Ok(Self {
            wa,
            wv,
            diverged: vec![false; config.n_systems],
            streams: st,
            steps: 0,
            // Only non-finite weights fail |w| <= f64::MAX.
            bound: f64::MAX,
            k,
            config,
        })
    }

    pub fn config(&self) -> &GeneralConfig {
        &self.config
    }
    pub fn n_systems(&self) -> usize {
        self.config.n_systems
    }
    pub fn steps(&self) -> u64 {
        self.steps
    }
    pub fn diverged(&self) -> &[bool] {
        &self.diverged
    }
    /// A's (or Q's) weights, system after system.
    pub fn wa(&self) -> &[f64] {
        &self.wa
    }
    /// V's weights, system after system (empty for Q-learning).
    pub fn wv(&self) -> &[f64] {
        &self.wv
    }

    fn dims(&self) -> (usize, usize) {
        (
            self.config.system.n_states(),
            self.config.system.n_actions(),
        )
    }

    /// Whether `learn` runs the column kernel (n <= 4 states, m <= 2 actions), which is
    /// 10 to 20 times faster than the scalar loop of the other sizes.
    pub fn has_column_kernel(&self) -> bool {
        let (n, m) = self.dims();
        columns::supported(n, m)
    }

    /// K_hat of every system, (n_systems, m, n) row by row.
    pub fn policy_gains(&self) -> Vec<f64> {
        let (n, m) = self.dims();
        let na = n_weights(n + m);
        let mut g = Greedy::new(n, m);
        let mut out = vec![0.0; self.n_systems() * m * n];
        for i in 0..self.n_systems() {
            g.gain(
                &self.wa[i * na..(i + 1) * na],
                &mut out[i * m * n..(i + 1) * m * n],
            );
        }
        out
    }

    /// ||K_hat - K||_F of one system (+inf when undefined).
    fn gain_error(&self, g: &mut Greedy, wa: &[f64], scratch: &mut [f64]) -> f64 {
        g.gain(wa, scratch);
        let e = scratch
            .iter()
            .zip(&self.k)
            .map(|(a, b)| (a - b) * (a - b))
            .sum::<f64>()
            .sqrt();
        if e.is_nan() { f64::INFINITY } else { e }
    }

    /// The criterion: mean ||K_hat - K||_F over the systems that have not diverged, summed
    /// in system order; +inf when every system diverged.
    pub fn policy_error(&self) -> f64 {
        let (n, m) = self.dims();
        let na = n_weights(n + m);
        let mut g = Greedy::new(n, m);
        let mut scratch = vec![0.0; m * n];
        let (mut sum, mut count) = (0.0, 0usize);
        for i in 0..self.n_systems() {
            if !self.diverged[i] {
                sum += self.gain_error(&mut g, &self.wa[i * na..(i + 1) * na], &mut scratch);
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
        if let Some(t) = tol {
            check_tol(t)?;
        }
        // The sizes with a column kernel (the same numbers, faster); the scalar loop below
        // runs the others.
        if let Some(done) = columns::learn(self, max_steps, tol) {
            return Ok(done);
        }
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
        let (alpha, beta, omega) = (c.alpha, c.beta, c.omega);
        let (std, explore) = (c.reward_noise_std, c.explore_prob);
        let norms = c.normalizations_per_step;
        let mut greedy = Greedy::new(n, m);
        greedy.box_max = c.maximizer == Maximizer::Box;
        let mut z = vec![0.0; p];
        let mut zg = vec![0.0; p];
        let mut zn = vec![0.0; p];
        let mut y = vec![0.0; n];
        let mut saved_a = vec![0.0; na];
        let mut saved_v = vec![0.0; nv];
        let mut scratch = vec![0.0; m * n];
        let dot = |r: &[f64], v: &[f64]| r.iter().zip(v).map(|(a, b)| a * b).sum::<f64>();
        for step in 0..max_steps {
            let (mut sum, mut count, mut any_diverged) = (0.0, 0usize, false);
            for i in 0..self.config.n_systems {
                if self.diverged[i] {
                    any_diverged = true;
                    continue;
                }
                let wa = &mut self.wa[i * na..(i + 1) * na];
                let wv = if au {
                    &mut self.wv[i * nv..(i + 1) * nv]
                } else {
                    &mut self.wv[0..0]
                };
                saved_a.copy_from_slice(wa);
                saved_v[..wv.len()].copy_from_slice(wv);
                let st = &mut self.streams[i];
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
                    let delta = aref_old + td - quadratic(wa, &z);
                    add_gradient(wa, &z, alpha * delta);
                    zg[..n].copy_from_slice(x);
                    greedy.action(wa, &mut zg);
                    let aref_new = quadratic(wa, &zg);
                    add_gradient(wv, x, beta * (aref_new - aref_old) / alpha);
                    let gn = &mut st[STREAM_NORMALIZE];
                    for _ in 0..norms {
                        for v in zn.iter_mut() {
                            *v = rng::uniform(gn, -1.0, 1.0);
                        }
                        zg[..n].copy_from_slice(&zn[..n]);
                        greedy.action(wa, &mut zg);
                        let aref = quadratic(wa, &zg);
                        add_gradient(wa, &zn, -omega * aref);
                    }
                } else {
                    // Eq. 7: Q(x, u) <- R + g max_u' Q(x', u'), at the greedy u'.
                    for (k, v) in y.iter_mut().enumerate() {
                        *v = dot(&ad_rows[k * n..(k + 1) * n], x)
                            + dot(&bd_rows[k * m..(k + 1) * m], u);
                    }
                    let r = s.reward(x, u) + noise;
                    zg[..n].copy_from_slice(&y);
                    greedy.action(wa, &mut zg);
                    let target = r + g * quadratic(wa, &zg);
                    let delta = target - quadratic(wa, &z);
                    add_gradient(wa, &z, alpha * delta);
                }
                let within = |w: &[f64]| w.iter().all(|v| v.abs() <= self.bound);
                if !(within(wa) && within(wv)) {
                    wa.copy_from_slice(&saved_a);
                    wv.copy_from_slice(&saved_v[..wv.len()]);
                    self.diverged[i] = true;
                    any_diverged = true;
                    continue;
                }
                if tol.is_some() {
                    let wa = &self.wa[i * na..(i + 1) * na];
                    sum += self.gain_error(&mut greedy, wa, &mut scratch);
                    count += 1;
                }
            }
            self.steps += 1;
            if let Some(t) = tol {
                if any_diverged {
                    return Ok((step + 1, Some(Stop::Diverged)));
                }
                if count > 0 && sum / (count as f64) < t {
                    return Ok((step + 1, Some(Stop::Learned)));
                }
            }
        }
        Ok((max_steps, None))
    }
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
#[cfg(test)]
mod reference;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::linear_quadratic::Preset;

    fn config(algorithm: Algorithm, preset: Preset, dt: f64, n_systems: usize) -> GeneralConfig {
        GeneralConfig {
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
            maximizer: Maximizer::Linear,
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
            let mut l = GeneralLearners::new(config(alg, Preset::Paper, 0.1, 20)).unwrap();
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
        let mut c = config(Algorithm::AdvantageUpdating, Preset::Paper, 0.1, 3);
        c.system = sys.clone();
        c.alpha = 0.01;
        c.beta = 0.01;
        c.omega = 0.01;
        let mut l = GeneralLearners::new(c).unwrap();
        let wa: Vec<f64> = weights_of(&sys.advantage_matrix())
            .iter()
            .map(|v| -v)
            .collect();
        let wv: Vec<f64> = weights_of(sys.p()).iter().map(|v| -v).collect();
        for i in 0..3 {
            l.wa[i * 6..(i + 1) * 6].copy_from_slice(&wa);
            l.wv[i * 3..(i + 1) * 3].copy_from_slice(&wv);
        }
        l.learn(2000, None).unwrap();
        for i in 0..3 {
            for (got, want) in l.wa[i * 6..(i + 1) * 6].iter().zip(&wa) {
                assert!(
                    (got - want).abs() < 1e-12 * want.abs().max(1.0),
                    "{got} {want}"
                );
            }
            for (got, want) in l.wv[i * 3..(i + 1) * 3].iter().zip(&wv) {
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
        let mut a = GeneralLearners::new(c.clone()).unwrap();
        a.learn(300, None).unwrap();
        let mut b = GeneralLearners::new(c.clone()).unwrap();
        for _ in 0..3 {
            b.learn(100, None).unwrap();
        }
        assert_eq!(a.wa, b.wa);
        assert_eq!(a.wv, b.wv);
        let mut big = GeneralLearners::new(GeneralConfig { n_systems: 7, ..c }).unwrap();
        big.learn(300, None).unwrap();
        let na = n_weights(3);
        assert_eq!(a.wa[..5 * na], big.wa[..5 * na]);
    }
}
