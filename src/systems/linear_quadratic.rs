//! Beyond the paper's one-dimensional system: any linear system with a quadratic reward.
//!
//! dx/dt = A x + B u, r(x, u) = -(x'Qx + 2 x'Nu + u'Ru), x in R^n, u in R^m, the action held
//! for `dt` seconds (zero-order hold) and rewards discounted by gamma per unit of time, as in
//! the paper's eq. 1 and 17. [`LinearQuadratic`] holds, for one (dt, gamma):
//!
//! - the exact one-step map x' = Ad x + Bd u and the exact discounted reward of one step,
//!   R_dt(x, u) = -Int_0^dt gamma^tau r(x(tau), u) dtau = -z'Wz with z = (x, u) (eq. 18 in
//!   n dimensions), both from block matrix exponentials (Van Loan, 1978);
//! - the exact optimal solution: pi*(x) = -K x, V*(x) = -x'Px, A*(x, u) =
//!   -(u + Kx)'S(u + Kx) and Q*(x, u) = V*(x) + dt A*(x, u) (eq. 20-23 generalized: K, P and
//!   S are k1, k2 and k3 of the 1-D system), from the discounted Riccati equation.
//!
//! The one-step model comes from [`super::discretize`], the solution from [`super::riccati`].

use nalgebra::DMatrix;

use super::checks::{check_matrix, check_modes, check_symmetric, err};
use super::discretize::{Discretized, discretize};
use super::matrix::{dot, min_symmetric_eigenvalue, quadratic_form, row_major, symmetric};
use super::riccati::{ACCEPT, Failure, Interrupt, Scaled, solve};
use super::{check_dt, check_gamma};
use crate::error::ParamError;

/// The largest state or action dimension accepted. The Newton step solves a Lyapunov-type
/// equation as an n^2 x n^2 linear system (O(n^6)), which at n = 32 takes about a second.
pub const MAX_DIM: usize = 32;

/// Above this condition number of the value matrices an iteration ends at, a failure to
/// solve is reported as ill-conditioning (1/sqrt(eps): half the digits lost).
const ILL_CONDITIONED: f64 = 1e8;

/// The name of the error [`LinearQuadratic::new_interruptible`] returns when its interrupt
/// hook stops it.
pub const INTERRUPTED: &str = "interrupted";

/// A linear system with a quadratic reward, its exact one-step model and its exact optimal
/// solution for one (dt, gamma). Matrices are stored as nalgebra matrices (column-major).
#[derive(Debug, Clone, PartialEq)]
pub struct LinearQuadratic {
    a: DMatrix<f64>,
    b: DMatrix<f64>,
    q: DMatrix<f64>,
    r: DMatrix<f64>,
    nn: DMatrix<f64>,
    dt: f64,
    gamma: f64,
    step_discount: f64,
    ad: DMatrix<f64>,
    bd: DMatrix<f64>,
    /// W/dt: R_dt(x, u) = -dt z'(W/dt)z. At dt = 0 it is the cost matrix M itself.
    reward_rate_matrix: DMatrix<f64>,
    k: DMatrix<f64>,
    p: DMatrix<f64>,
    s: DMatrix<f64>,
    // Row-major copies for the per-state evaluations.
    rows: Rows,
}

#[derive(Debug, Clone, PartialEq)]
struct Rows {
    ad: Vec<f64>,
    bd: Vec<f64>,
    w: Vec<f64>,
    k: Vec<f64>,
    p: Vec<f64>,
    s: Vec<f64>,
}

impl LinearQuadratic {
    /// Validates the problem, computes the exact one-step model for (dt, gamma) and solves
    /// the discounted Riccati equation.
    ///
    /// Requirements, each with its own error: A (n x n), B (n x m), Q (n x n), R (m x m) and
    /// N (n x m, zero if `None`) finite, 1 <= n, m <= [`MAX_DIM`]; Q and R symmetric, R
    /// positive definite and the cost [[Q, N], [N', R]] positive semidefinite; every mode of
    /// A with Re(lambda) >= ln(1/gamma)/2 (a mode the discount does not make summable)
    /// reachable by the input (stabilizability) and seen by the cost (detectability: else
    /// the optimum would leave it alone, and the stabilizing Riccati solution would not be
    /// the optimal one).
    pub fn new(
        a: DMatrix<f64>,
        b: DMatrix<f64>,
        q: DMatrix<f64>,
        r: DMatrix<f64>,
        nn: Option<DMatrix<f64>>,
        dt: f64,
        gamma: f64,
    ) -> Result<Self, ParamError> {
        Self::new_interruptible(a, b, q, r, nn, dt, gamma, &|| false)
    }

    /// [`LinearQuadratic::new`] with a cancellation hook for the Riccati solver (up to about
    /// a second per Newton step at n = 32): when `interrupt` returns true the construction
    /// stops with an error named [`INTERRUPTED`] (the hook's owner knows why).
    #[allow(clippy::too_many_arguments)]
    pub fn new_interruptible(
        a: DMatrix<f64>,
        b: DMatrix<f64>,
        q: DMatrix<f64>,
        r: DMatrix<f64>,
        nn: Option<DMatrix<f64>>,
        dt: f64,
        gamma: f64,
        interrupt: Interrupt<'_>,
    ) -> Result<Self, ParamError> {
        let dt = check_dt(dt)?;
        let gamma = check_gamma(gamma)?;
        let n = a.nrows();
        if n == 0 || n > MAX_DIM || a.ncols() != n {
            return Err(err(
                "A",
                format!(
                    "A must be a square matrix of size 1 to {MAX_DIM}, got shape ({}, {})",
                    a.nrows(),
                    a.ncols()
                ),
            ));
        }
        check_matrix("A", &a, n, n, "(n, n)")?;
        let m = b.ncols();
        if m == 0 || m > MAX_DIM {
            return Err(err(
                "B",
                format!(
                    "B must have 1 to {MAX_DIM} columns (the actions), got shape ({}, {})",
                    b.nrows(),
                    b.ncols()
                ),
            ));
        }
        check_matrix("B", &b, n, m, "(n, m)")?;
        check_matrix("Q", &q, n, n, "(n, n)")?;
        check_matrix("R", &r, m, m, "(m, m)")?;
        let nn = nn.unwrap_or_else(|| DMatrix::zeros(n, m));
        check_matrix("N", &nn, n, m, "(n, m)")?;
        let q = check_symmetric("Q", &q)?;
        let r = check_symmetric("R", &r)?;
        let r_min = min_symmetric_eigenvalue(&r);
        if r_min.is_nan() || r_min <= 1e-14 * r.amax() {
            return Err(err(
                "R",
                format!(
                    "R must be positive definite (every action must cost something), but its \
                     smallest eigenvalue is {r_min:e}"
                ),
            ));
        }
        let chol = r.clone().cholesky().ok_or_else(|| {
            err(
                "R",
                "R must be positive definite, but its Cholesky factorization fails",
            )
        })?;
        let q_tilde = symmetric(&(&q - &nn * chol.solve(&nn.transpose())));
        let scale = q.amax() + nn.amax() * nn.amax() / r_min;
        let q_min = min_symmetric_eigenvalue(&q_tilde);
        if q_min < -1e-12 * scale {
            return Err(err(
                "Q",
                format!(
                    "the cost [[Q, N], [N', R]] must be positive semidefinite, but \
                     Q - N R^-1 N' has the eigenvalue {q_min:e}"
                ),
            ));
        }
        let rate = -gamma.ln();
        // The checks and the discretization take tens of ms at n = 32 before the solver
        // first calls the hook: it is called between them too.
        let interrupted = || err(INTERRUPTED, "the construction was interrupted");
        if interrupt() {
            return Err(interrupted());
        }
        check_modes(&a, &b, &q_tilde, &nn, &chol, rate)?;
        if interrupt() {
            return Err(interrupted());
        }

        let Discretized {
            ad,
            a: a_scaled,
            b: b_scaled,
            w,
        } = discretize(&a, &b, &q, &r, &nn, dt, rate)?;
        if interrupt() {
            return Err(interrupted());
        }
        let z = dt * rate;
        let g = (-z).exp();
        // (1 - g)/dt and (1/g - 1)/dt are rate (1 + O(z)); below the normal range z has lost
        // digits (or is 0 at dt = 5e-324), and the quotients would be off by as much (d = 0
        // there: the undiscounted problem), so there they are rate, exact to rounding.
        let (d, d_over_g) = if z >= f64::MIN_POSITIVE {
            (-(-z).exp_m1() / dt, z.exp_m1() / dt)
        } else {
            (rate, rate)
        };
        let scaled = Scaled {
            n,
            m,
            w: &w,
            a: a_scaled,
            b: b_scaled,
            ad: ad.clone(),
            dt,
            g,
            d,
            d_over_g,
            interrupt,
            stopped: Default::default(),
        };
        let (k, p, s) = solve(&scaled, &a, &b, &q, &r, &nn, rate).map_err(|f| match f {
            Failure::Interrupted => err(INTERRUPTED, "the construction was interrupted"),
            Failure::IllConditioned { backward_error } => err(
                "dt",
                format!(
                    "the discounted Riccati equation at dt = {dt:?} is too ill-conditioned to \
                     solve to a backward error of {ACCEPT:e} at this size: a stabilizing gain \
                     was found, but the best value matrix has a backward error of \
                     {backward_error:.1e} (the problem is stabilizable and detectable, but \
                     nearly not: rescale the states to comparable units, or try another dt or \
                     gamma)"
                ),
            ),
            Failure::NoSolution { condition } if condition > ILL_CONDITIONED => err(
                "dt",
                format!(
                    "the discounted Riccati equation at dt = {dt:?} is too ill-conditioned to \
                     solve at this size: no iteration reached a stabilizing solution with a \
                     backward error of {ACCEPT:e}, and the value matrices they ended at have \
                     condition numbers up to {condition:.1e} (the problem is stabilizable and \
                     detectable, but nearly not: rescale the states to comparable units, or try \
                     another dt or gamma)"
                ),
            ),
            Failure::NoSolution { .. } => err(
                "dt",
                format!(
                    "the discounted Riccati equation at dt = {dt:?} has no stabilizing solution \
                     although the continuous-time problem is stabilizable and detectable: the \
                     sampled system loses one of them at this dt (dt times an oscillation \
                     frequency of A a multiple of pi, say); try another dt"
                ),
            ),
        })?;
        let bd = &scaled.b * dt;
        let rows = Rows {
            ad: row_major(&ad),
            bd: row_major(&bd),
            w: row_major(&w),
            k: row_major(&k),
            p: row_major(&p),
            s: row_major(&s),
        };
        Ok(Self {
            a,
            b,
            q,
            r,
            nn,
            dt,
            gamma,
            step_discount: g,
            ad,
            bd,
            reward_rate_matrix: w,
            k,
            p,
            s,
            rows,
        })
    }

    /// The state dimension n.
    pub fn n_states(&self) -> usize {
        self.a.nrows()
    }
    /// The action dimension m.
    pub fn n_actions(&self) -> usize {
        self.b.ncols()
    }
    pub fn dt(&self) -> f64 {
        self.dt
    }
    pub fn gamma(&self) -> f64 {
        self.gamma
    }
    /// gamma^dt, the discount of one step (eq. 19).
    pub fn step_discount(&self) -> f64 {
        self.step_discount
    }
    pub fn a(&self) -> &DMatrix<f64> {
        &self.a
    }
    pub fn b(&self) -> &DMatrix<f64> {
        &self.b
    }
    pub fn q(&self) -> &DMatrix<f64> {
        &self.q
    }
    pub fn r(&self) -> &DMatrix<f64> {
        &self.r
    }
    pub fn n(&self) -> &DMatrix<f64> {
        &self.nn
    }
    /// Ad = e^{A dt}: x' = Ad x + Bd u.
    pub fn ad(&self) -> &DMatrix<f64> {
        &self.ad
    }
    /// Bd = Int_0^dt e^{A s} ds B.
    pub fn bd(&self) -> &DMatrix<f64> {
        &self.bd
    }
    /// The discounted reward of one step as a matrix: R_dt(x, u) = -z'Wz, z = (x, u)
    /// (the integrals I0, I1, I0 + I2 of eq. 18 in 1-D). Zero at dt = 0.
    pub fn reward_matrix(&self) -> DMatrix<f64> {
        &self.reward_rate_matrix * self.dt
    }
    /// W/dt, O(1) for every dt, and the cost matrix [[Q, N], [N', R]] at dt = 0.
    pub fn reward_rate_matrix(&self) -> &DMatrix<f64> {
        &self.reward_rate_matrix
    }
    /// The optimal gain K (m x n): pi*(x) = -Kx (k1 in 1-D).
    pub fn k(&self) -> &DMatrix<f64> {
        &self.k
    }
    /// The value matrix P (n x n): V*(x) = -x'Px (k2 in 1-D).
    pub fn p(&self) -> &DMatrix<f64> {
        &self.p
    }
    /// The advantage's curvature S (m x m): A*(x, u) = -(u + Kx)'S(u + Kx) (k3 in 1-D).
    pub fn s(&self) -> &DMatrix<f64> {
        &self.s
    }
    /// The advantage matrix: A*(x, u) = -z' [[K'SK, K'S], [SK, S]] z.
    pub fn advantage_matrix(&self) -> DMatrix<f64> {
        let n = self.n_states();
        let m = self.n_actions();
        let mut e = DMatrix::zeros(m, n + m);
        e.view_mut((0, 0), (m, n)).copy_from(&self.k);
        e.view_mut((0, n), (m, m)).fill_with_identity();
        symmetric(&(e.transpose() * &self.s * e))
    }
    /// The Q matrix: Q*(x, u) = -z'Hz, H = [[P, 0], [0, 0]] + dt (advantage matrix).
    pub fn q_matrix(&self) -> DMatrix<f64> {
        let n = self.n_states();
        let mut h = self.advantage_matrix() * self.dt;
        let mut top = h.view_mut((0, 0), (n, n));
        top += &self.p;
        h
    }

    /// x' = Ad x + Bd u for one state `x` (length n) and action `u` (length m), written to
    /// `out` (length n). `u` is used as given: clipping it is the caller's policy.
    #[inline]
    pub fn next_state(&self, x: &[f64], u: &[f64], out: &mut [f64]) {
        let (n, m) = (self.n_states(), self.n_actions());
        for (i, o) in out.iter_mut().enumerate().take(n) {
            *o = dot(&self.rows.ad[i * n..(i + 1) * n], x)
                + dot(&self.rows.bd[i * m..(i + 1) * m], u);
        }
    }

    /// R_dt(x, u) = -dt z'(W/dt)z, the exact discounted reward of one step.
    #[inline]
    pub fn reward(&self, x: &[f64], u: &[f64]) -> f64 {
        let p = self.n_states() + self.n_actions();
        let z = |i: usize| {
            if i < x.len() { x[i] } else { u[i - x.len()] }
        };
        let mut sum = 0.0;
        for i in 0..p {
            let row = &self.rows.w[i * p..(i + 1) * p];
            let mut s = 0.0;
            for (j, wij) in row.iter().enumerate() {
                s += wij * z(j);
            }
            sum += z(i) * s;
        }
        -self.dt * sum
    }

    /// pi*(x) = -Kx, written to `out` (length m): the unconstrained optimal action.
    #[inline]
    pub fn policy(&self, x: &[f64], out: &mut [f64]) {
        let n = self.n_states();
        for (i, o) in out.iter_mut().enumerate() {
            *o = -dot(&self.rows.k[i * n..(i + 1) * n], x);
        }
    }

    /// V*(x) = -x'Px.
    #[inline]
    pub fn value(&self, x: &[f64]) -> f64 {
        -quadratic_form(&self.rows.p, x)
    }

    /// A*(x, u) = -(u + Kx)'S(u + Kx).
    #[inline]
    pub fn advantage(&self, x: &[f64], u: &[f64]) -> f64 {
        let n = self.n_states();
        let y: Vec<f64> = u
            .iter()
            .enumerate()
            .map(|(i, ui)| ui + dot(&self.rows.k[i * n..(i + 1) * n], x))
            .collect();
        -quadratic_form(&self.rows.s, &y)
    }

    /// Q*(x, u) = V*(x) + dt A*(x, u).
    #[inline]
    pub fn q_value(&self, x: &[f64], u: &[f64]) -> f64 {
        self.value(x) + self.dt * self.advantage(x, u)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::systems::{OptimalSolution, PaperSystem, Preset};

    fn m(rows: usize, cols: usize, v: &[f64]) -> DMatrix<f64> {
        DMatrix::from_row_slice(rows, cols, v)
    }

    #[test]
    fn the_interrupt_hook_stops_the_solver_and_does_not_change_results() {
        let preset = Preset::Random {
            n_states: 5,
            n_actions: 2,
            seed: 3,
        };
        let calls = std::cell::Cell::new(0);
        let counted = preset
            .build_interruptible(0.03, 0.9, &|| {
                calls.set(calls.get() + 1);
                false
            })
            .unwrap();
        assert!(calls.get() > 0);
        assert_eq!(counted, preset.build(0.03, 0.9).unwrap());
        let e = preset.build_interruptible(0.03, 0.9, &|| true).unwrap_err();
        assert_eq!(e.name, INTERRUPTED);
    }

    fn paper(dt: f64, gamma: f64) -> LinearQuadratic {
        LinearQuadratic::new(
            m(1, 1, &[0.0]),
            m(1, 1, &[1.0]),
            m(1, 1, &[1.0]),
            m(1, 1, &[1.0]),
            None,
            dt,
            gamma,
        )
        .unwrap()
    }

    fn rel(a: f64, b: f64) -> f64 {
        if a == b { 0.0 } else { (a - b).abs() / b.abs() }
    }

    #[test]
    fn the_papers_system_matches_the_closed_form() {
        for &dt in &[0.0, 1e-12, 1e-6, 1e-3, 0.03, 0.3, 1.0, 10.0] {
            for &gamma in &[0.01, 0.5, 0.9, 0.999_999, 1.0] {
                let lq = paper(dt, gamma);
                let s = OptimalSolution::new(dt, gamma).unwrap();
                let (k1, k2, k3) = (lq.k()[(0, 0)], lq.p()[(0, 0)], lq.s()[(0, 0)]);
                assert!(rel(k1, s.k1) < 1e-12, "dt={dt} g={gamma}: {k1} vs {}", s.k1);
                assert!(rel(k2, s.k2) < 1e-12, "dt={dt} g={gamma}: {k2} vs {}", s.k2);
                assert!(rel(k3, s.k3) < 1e-12, "dt={dt} g={gamma}: {k3} vs {}", s.k3);
                let model = PaperSystem::new(dt, gamma).unwrap();
                let (x, u) = (0.7, -0.3);
                let mut xn = [0.0];
                lq.next_state(&[x], &[u], &mut xn);
                let (x1, r1) = model.step(x, u);
                assert!((xn[0] - x1).abs() < 1e-15);
                assert!((lq.reward(&[x], &[u]) - r1).abs() <= 1e-13 * r1.abs().max(1e-300));
            }
        }
    }

    #[test]
    fn double_integrator_satisfies_the_bellman_equation() {
        for &dt in &[0.01, 0.1, 1.0] {
            let lq = LinearQuadratic::new(
                m(2, 2, &[0.0, 1.0, 0.0, 0.0]),
                m(2, 1, &[0.0, 1.0]),
                m(2, 2, &[1.0, 0.0, 0.0, 0.5]),
                m(1, 1, &[0.2]),
                Some(m(2, 1, &[0.1, 0.0])),
                dt,
                0.9,
            )
            .unwrap();
            let g = lq.step_discount();
            let x = [0.4, -0.8];
            let q = |u: f64| {
                let mut xn = [0.0; 2];
                lq.next_state(&x, &[u], &mut xn);
                lq.reward(&x, &[u]) + g * lq.value(&xn)
            };
            let mut u = [0.0];
            lq.policy(&x, &mut u);
            let v = lq.value(&x);
            assert!((q(u[0]) - v).abs() < 1e-12 * v.abs(), "dt={dt}");
            assert!(q(u[0] + 1e-3) < q(u[0]) && q(u[0] - 1e-3) < q(u[0]));
            let u2 = 0.25;
            assert!((q(u2) - lq.q_value(&x, &[u2])).abs() < 1e-12 * v.abs());
        }
    }

    #[test]
    fn bad_problems_are_errors() {
        let e = |a: &[f64], b: &[f64], q: &[f64], r: f64, gamma: f64| {
            LinearQuadratic::new(
                m(2, 2, a),
                m(2, 1, b),
                m(2, 2, q),
                m(1, 1, &[r]),
                None,
                0.1,
                gamma,
            )
            .unwrap_err()
            .name
        };
        let di = [0.0, 1.0, 0.0, 0.0];
        let eye = [1.0, 0.0, 0.0, 1.0];
        assert_eq!(e(&di, &[0.0, 1.0], &eye, 0.0, 0.9), "R");
        assert_eq!(e(&di, &[0.0, 1.0], &[1.0, 0.0, 0.0, -1.0], 1.0, 0.9), "Q");
        assert_eq!(e(&di, &[0.0, 1.0], &[1.0, 0.5, 0.0, 1.0], 1.0, 0.9), "Q");
        // The first state is out of the input's reach and unstable.
        assert_eq!(e(&[1.0, 0.0, 0.0, 0.0], &[0.0, 1.0], &eye, 1.0, 0.9), "B");
        // ... but discounted strongly enough it does not need stabilizing.
        assert!(
            LinearQuadratic::new(
                m(2, 2, &[1.0, 0.0, 0.0, 0.0]),
                m(2, 1, &[0.0, 1.0]),
                m(2, 2, &eye),
                m(1, 1, &[1.0]),
                None,
                0.1,
                0.1,
            )
            .is_ok()
        );
        // Unstable and not seen by the cost: the optimum leaves it alone.
        assert_eq!(
            e(
                &[1.0, 0.0, 0.0, 0.0],
                &eye[..2],
                &[0.0, 0.0, 0.0, 1.0],
                1.0,
                0.9
            ),
            "Q"
        );
        let nan = LinearQuadratic::new(
            m(1, 1, &[f64::NAN]),
            m(1, 1, &[1.0]),
            m(1, 1, &[1.0]),
            m(1, 1, &[1.0]),
            None,
            0.1,
            0.9,
        );
        assert_eq!(nan.unwrap_err().name, "A");
        let shape = LinearQuadratic::new(
            m(1, 1, &[0.0]),
            m(2, 1, &[1.0, 1.0]),
            m(1, 1, &[1.0]),
            m(1, 1, &[1.0]),
            None,
            0.1,
            0.9,
        );
        assert_eq!(shape.unwrap_err().name, "B");
        let long = LinearQuadratic::new(
            m(1, 1, &[1.0]),
            m(1, 1, &[1.0]),
            m(1, 1, &[1.0]),
            m(1, 1, &[1.0]),
            None,
            1e5,
            0.9,
        );
        assert_eq!(long.unwrap_err().name, "dt");
    }

    #[test]
    fn a_subnormal_dt_is_the_continuous_problem() {
        // z = dt ln(1/gamma) underflows below dt ~ 1e-307: the discount must not vanish.
        for preset in [Preset::Paper, Preset::DoubleIntegrator] {
            let k0 = preset.build(0.0, 0.9).unwrap().k().clone();
            for dt in [5e-324, 1e-322, 1e-320, 1e-300, 1e-200, 1e-150] {
                let k = preset.build(dt, 0.9).unwrap().k().clone();
                assert!(
                    (&k - &k0).amax() <= 1e-12 * k0.amax(),
                    "{preset:?} dt = {dt:e}: K = {k} against {k0} at dt = 0"
                );
            }
        }
        let exact = OptimalSolution::new(5e-324, 0.9).unwrap();
        let k = Preset::Paper.build(5e-324, 0.9).unwrap().k()[(0, 0)];
        assert!(rel(k, exact.k1) < 1e-14, "{k} against {}", exact.k1);
    }

    #[test]
    fn clustered_eigenvalues_are_solved() {
        // A = -I with one input: 13 modes the input cannot reach, all stable, so the problem
        // is stabilizable; Schur at one ulp does not deflate A - BK here.
        let n = 14;
        let s = LinearQuadratic::new(
            -DMatrix::identity(n, n),
            DMatrix::from_element(n, 1, 1.0),
            DMatrix::identity(n, n),
            DMatrix::identity(1, 1),
            None,
            0.03,
            0.9,
        )
        .unwrap();
        let k = s.k();
        assert!(k.iter().all(|v| rel(*v, k[(0, 0)]) < 1e-12), "{k}");
        assert!(k[(0, 0)] > 0.0);
    }
}
