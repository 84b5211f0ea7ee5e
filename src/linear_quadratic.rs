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
//! Every quantity is computed in a form scaled by 1/dt that stays O(1) as dt -> 0 and is the
//! continuous-time problem at dt = 0: w = W/dt, a = (Ad - I)/dt, b = Bd/dt and
//! d = (1 - gamma^dt)/dt tend to the cost matrix M = [[Q, N], [N', R]], A, B and ln(1/gamma).
//! The Riccati equation divided by dt,
//!
//!   0 = w_xx - d P + g (a'P + P a + dt a'P a) - L' S^-1 L,
//!   S = w_uu + g dt b'P b,   L = w_ux + g b'P Ad,   K = S^-1 L,   g = gamma^dt,
//!
//! is the discrete Riccati equation for dt > 0 and the continuous one (with A shifted by
//! ln(gamma)/2) at dt = 0, so one Newton iteration (Hewer's for dt > 0, Kleinman's at dt = 0)
//! solves both without the cancellation the unscaled discrete equation suffers at small dt.
//! Its starting gain comes from the structured doubling algorithm (dt > 0) or the matrix sign
//! function of the Hamiltonian (dt = 0).

use nalgebra::{Complex, DMatrix, DVector, Schur};

use crate::lqr::{ParamError, check_dt, check_gamma};

/// The largest state or action dimension accepted. The Newton step solves a Lyapunov-type
/// equation as an n^2 x n^2 linear system (O(n^6)), which at n = 32 takes about a second.
pub const MAX_DIM: usize = 32;

/// Above this 1-norm of the exponentials' arguments (dt times A, B and the discount rate),
/// e^x would overflow or lose every digit; such a dt is rejected.
const MAX_EXP_NORM: f64 = 600.0;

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

fn row_major(m: &DMatrix<f64>) -> Vec<f64> {
    m.transpose().as_slice().to_vec()
}

fn err(name: &'static str, message: impl Into<String>) -> ParamError {
    ParamError::new(name, message)
}

/// The discounted problem in the scaled form of the module docs.
struct Scaled<'a> {
    n: usize,
    m: usize,
    w: &'a DMatrix<f64>,
    a: DMatrix<f64>,
    b: DMatrix<f64>,
    ad: DMatrix<f64>,
    dt: f64,
    g: f64,
    /// (1 - g) / dt, and ln(1/gamma) at dt = 0.
    d: f64,
    /// (1/g - 1) / dt, and ln(1/gamma) at dt = 0.
    d_over_g: f64,
}

impl Scaled<'_> {
    fn wxx(&self) -> DMatrix<f64> {
        self.w.view((0, 0), (self.n, self.n)).into_owned()
    }
    fn wux(&self) -> DMatrix<f64> {
        self.w.view((self.n, 0), (self.m, self.n)).into_owned()
    }
    fn wuu(&self) -> DMatrix<f64> {
        self.w.view((self.n, self.n), (self.m, self.m)).into_owned()
    }

    /// S and K = S^-1 L for a value matrix P.
    fn gain(&self, p: &DMatrix<f64>) -> Option<(DMatrix<f64>, DMatrix<f64>)> {
        let bp = self.b.transpose() * p;
        let s = symmetric(&(self.wuu() + (self.g * self.dt) * &bp * &self.b));
        let l = self.wux() + self.g * &bp * &self.ad;
        let k = s.clone().cholesky()?.solve(&l);
        finite(&k).then_some((k, s))
    }

    /// The Riccati residual (the module docs' equation) at P.
    fn residual(&self, p: &DMatrix<f64>) -> Option<DMatrix<f64>> {
        let (k, s) = self.gain(p)?;
        let at = self.a.transpose();
        let r = self.wxx() - self.d * p
            + self.g * (&at * p + p * &self.a + self.dt * &at * p * &self.a)
            - k.transpose() * s * k;
        Some(r)
    }

    /// The value matrix of the policy u = -Kx: the solution of
    /// Z'wZ - d P + g (Ak'P + P Ak + dt Ak'P Ak) = 0, Ak = a - bK, Z = [I; -K],
    /// solved as a linear system in the n^2 entries of P.
    fn evaluate(&self, k: &DMatrix<f64>) -> Option<DMatrix<f64>> {
        let n = self.n;
        let ak = &self.a - &self.b * k;
        let mut z = DMatrix::zeros(n + self.m, n);
        z.view_mut((0, 0), (n, n)).fill_with_identity();
        z.view_mut((n, 0), (self.m, n)).copy_from(&(-k));
        let cost = z.transpose() * self.w * &z;
        // Column-major vec: entry (i, j) of P is P[i + n j]. The coefficient of P[k, l] in
        // row (i, j) of the operator: -d [i=k][j=l] + g (Ak[k,i] [j=l] + [i=k] Ak[l,j]
        // + dt Ak[k,i] Ak[l,j]).
        let nn = n * n;
        let mut op = DMatrix::zeros(nn, nn);
        for j in 0..n {
            for i in 0..n {
                let row = i + n * j;
                for l in 0..n {
                    for kk in 0..n {
                        let mut c = self.g * self.dt * ak[(kk, i)] * ak[(l, j)];
                        if j == l {
                            c += self.g * ak[(kk, i)];
                        }
                        if i == kk {
                            c += self.g * ak[(l, j)];
                            if j == l {
                                c -= self.d;
                            }
                        }
                        op[(row, kk + n * l)] = c;
                    }
                }
            }
        }
        let rhs = DVector::from_iterator(nn, cost.iter().map(|v| -v));
        let sol = op.lu().solve(&rhs)?;
        let p = symmetric(&DMatrix::from_column_slice(n, n, sol.as_slice()));
        finite(&p).then_some(p)
    }

    /// Whether u = -Kx keeps the discounted closed loop stable: for every eigenvalue lambda
    /// of Ak, |1 + dt lambda|^2 g < 1, written as 2 Re(lambda) + dt |lambda|^2 < (1/g - 1)/dt
    /// so that it holds its meaning (Re(lambda) < ln(1/gamma)/2) down to dt = 0.
    fn stabilizes(&self, k: &DMatrix<f64>) -> bool {
        let ak = &self.a - &self.b * k;
        let scale = 1.0 + ak.norm() + self.d_over_g;
        match eigenvalues(&ak) {
            Some(ev) => ev
                .iter()
                .all(|l| 2.0 * l.re + self.dt * l.norm_sqr() - self.d_over_g < -1e-12 * scale),
            None => false,
        }
    }

    /// Hewer's / Kleinman's Newton iteration from a stabilizing gain, until the value matrix
    /// stops changing (or its change stops shrinking, at the rounding floor).
    fn newton(&self, k0: DMatrix<f64>) -> Option<(DMatrix<f64>, DMatrix<f64>, DMatrix<f64>)> {
        let mut k = k0;
        let mut p = self.evaluate(&k)?;
        let mut last_change = f64::INFINITY;
        for _ in 0..100 {
            let (k_new, _) = self.gain(&p)?;
            let p_new = self.evaluate(&k_new)?;
            let change = (&p_new - &p).norm();
            let size = p_new.norm();
            let shrinking = change < 0.5 * last_change;
            if change <= 1e-15 * size || !shrinking {
                if change <= last_change {
                    p = p_new;
                    k = k_new;
                }
                break;
            }
            last_change = change;
            p = p_new;
            k = k_new;
        }
        let _ = k;
        let (k, s) = self.gain(&p)?;
        Some((k, p, s))
    }

    /// A starting value matrix from the structured doubling algorithm (Chu, Fan and Lin, 2005)
    /// applied to the unscaled discrete Riccati equation with the cross term eliminated;
    /// dt > 0 only.
    fn doubling(&self) -> Option<DMatrix<f64>> {
        let (n, dt, g) = (self.n, self.dt, self.g);
        let wuu = self.wuu() * dt;
        let wux = self.wux() * dt;
        let bd = &self.b * dt;
        let chol = wuu.clone().cholesky()?;
        let sg = g.sqrt();
        let mut ak = (&self.ad - &bd * chol.solve(&wux)) * sg;
        let mut gk = symmetric(&(g * &bd * chol.solve(&bd.transpose())));
        let mut hk = symmetric(&((self.wxx() * dt) - wux.transpose() * chol.solve(&wux)));
        let eye = DMatrix::<f64>::identity(n, n);
        for _ in 0..200 {
            let lu = (&eye + &gk * &hk).lu();
            let t = lu.solve(&ak)?;
            let u = lu.solve(&(&gk * ak.transpose()))?;
            let h_new = symmetric(&(&hk + ak.transpose() * &hk * &t));
            let g_new = symmetric(&(&gk + &ak * u));
            let a_new = &ak * t;
            if !(finite(&h_new) && finite(&g_new) && finite(&a_new)) {
                return None;
            }
            let done = (&h_new - &hk).norm() <= 1e-14 * h_new.norm();
            (ak, gk, hk) = (a_new, g_new, h_new);
            if done {
                return Some(hk);
            }
        }
        None
    }
}

/// The continuous-time starting value matrix (dt = 0, or a fallback for tiny dt > 0): the
/// stable invariant subspace of the Hamiltonian of the discounted problem, from the matrix
/// sign function (Newton's iteration with determinant scaling).
fn sign_function_start(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    nn: &DMatrix<f64>,
    rate: f64,
) -> Option<DMatrix<f64>> {
    let n = a.nrows();
    let chol = r.clone().cholesky()?;
    let at = a - b * chol.solve(&nn.transpose()) - DMatrix::identity(n, n) * (0.5 * rate);
    let gm = b * chol.solve(&b.transpose());
    let qt = q - nn * chol.solve(&nn.transpose());
    let mut h = DMatrix::zeros(2 * n, 2 * n);
    h.view_mut((0, 0), (n, n)).copy_from(&at);
    h.view_mut((0, n), (n, n)).copy_from(&(-&gm));
    h.view_mut((n, 0), (n, n)).copy_from(&(-&qt));
    h.view_mut((n, n), (n, n)).copy_from(&(-at.transpose()));
    let mut z = h;
    let mut converged = false;
    let mut scaled = true;
    for _ in 0..100 {
        let lu = z.clone().lu();
        let zi = lu.try_inverse()?;
        let mu = if scaled {
            // |det Z|^(-1/2n), from the logarithms of U's diagonal.
            let u = lu.u();
            let log_det: f64 = u.diagonal().iter().map(|v| v.abs().ln()).sum();
            (-log_det / (2 * n) as f64).exp()
        } else {
            1.0
        };
        let z_new = (&z * mu + zi / mu) * 0.5;
        if !finite(&z_new) {
            return None;
        }
        let change = (&z_new - &z).norm() / z_new.norm();
        z = z_new;
        if change < 1e-2 {
            scaled = false;
        }
        if change < 1e-13 {
            converged = true;
            break;
        }
    }
    if !converged {
        return None;
    }
    // (sign(H) + I) [I; P] = 0: [W12; W22 + I] P = -[W11 + I; W21], by least squares.
    let mut lhs = DMatrix::zeros(2 * n, n);
    let mut rhs = DMatrix::zeros(2 * n, n);
    lhs.view_mut((0, 0), (n, n))
        .copy_from(&z.view((0, n), (n, n)));
    lhs.view_mut((n, 0), (n, n))
        .copy_from(&(z.view((n, n), (n, n)) + DMatrix::identity(n, n)));
    rhs.view_mut((0, 0), (n, n))
        .copy_from(&(-(z.view((0, 0), (n, n)) + DMatrix::identity(n, n))));
    rhs.view_mut((n, 0), (n, n))
        .copy_from(&(-z.view((n, 0), (n, n))));
    let p = lhs.svd(true, true).solve(&rhs, 1e-14).ok()?;
    let p = symmetric(&p);
    finite(&p).then_some(p)
}

fn symmetric(m: &DMatrix<f64>) -> DMatrix<f64> {
    (m + m.transpose()) * 0.5
}

fn finite(m: &DMatrix<f64>) -> bool {
    m.iter().all(|v| v.is_finite())
}

fn eigenvalues(m: &DMatrix<f64>) -> Option<Vec<Complex<f64>>> {
    if m.nrows() == 0 {
        return Some(Vec::new());
    }
    Schur::try_new(m.clone(), f64::EPSILON, 10_000)
        .map(|s| s.complex_eigenvalues().iter().copied().collect())
}

/// The smallest singular value of a complex matrix with at least as many columns as rows
/// (or rows as columns), the distance to rank deficiency in the PBH tests.
fn min_singular_value(m: DMatrix<Complex<f64>>) -> Option<f64> {
    let svd = nalgebra::SVD::try_new(m, false, false, f64::EPSILON, 10_000)?;
    svd.singular_values.iter().copied().reduce(f64::min)
}

/// exp(m) after checking that its argument is in the range where it is accurate.
fn expm(m: &DMatrix<f64>) -> Result<DMatrix<f64>, ParamError> {
    let norm = m
        .column_iter()
        .map(|c| c.iter().map(|v| v.abs()).sum::<f64>())
        .fold(0.0, f64::max);
    if norm.is_nan() || norm > MAX_EXP_NORM {
        return Err(err(
            "dt",
            format!(
                "dt is too long for this system: the one-step map needs exp of a matrix of \
                 1-norm {norm:e} (dt times A, B and ln(1/gamma)), above the {MAX_EXP_NORM} at \
                 which it would overflow; take a shorter dt"
            ),
        ));
    }
    let e = m.exp();
    if finite(&e) {
        Ok(e)
    } else {
        Err(err("dt", "dt is too long for this system: exp overflows"))
    }
}

/// Checks a matrix argument: the given shape and finite entries.
fn check_matrix(
    name: &'static str,
    m: &DMatrix<f64>,
    rows: usize,
    cols: usize,
    shape: &str,
) -> Result<(), ParamError> {
    if m.shape() != (rows, cols) {
        return Err(err(
            name,
            format!(
                "{name} must have shape {shape} = ({rows}, {cols}), got ({}, {})",
                m.nrows(),
                m.ncols()
            ),
        ));
    }
    if !finite(m) {
        return Err(err(
            name,
            format!("{name} must be finite, but it contains NaN or inf"),
        ));
    }
    Ok(())
}

/// Checks that a square matrix is symmetric to rounding and returns its symmetric part.
fn check_symmetric(name: &'static str, m: &DMatrix<f64>) -> Result<DMatrix<f64>, ParamError> {
    let asym = (m - m.transpose()).amax();
    if asym > 1e-10 * m.amax() {
        return Err(err(
            name,
            format!("{name} must be symmetric, but {name} - {name}' has an entry of {asym:e}"),
        ));
    }
    Ok(symmetric(m))
}

fn min_symmetric_eigenvalue(m: &DMatrix<f64>) -> f64 {
    if m.nrows() == 0 {
        return f64::INFINITY;
    }
    m.clone()
        .symmetric_eigenvalues()
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min)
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
        check_modes(&a, &b, &q_tilde, &nn, &chol, rate)?;

        // The one-step map: exp(dt [[A, I, B], [0, 0, 0], [0, 0, 0]]) holds Ad, phi1(A dt)
        // = Int_0^1 e^{A dt s} ds and phi1(A dt) B = Bd/dt.
        let p_dim = n + m;
        let (ad, a_scaled, b_scaled, w) = if dt == 0.0 {
            let mut w = DMatrix::zeros(p_dim, p_dim);
            w.view_mut((0, 0), (n, n)).copy_from(&q);
            w.view_mut((0, n), (n, m)).copy_from(&nn);
            w.view_mut((n, 0), (m, n)).copy_from(&nn.transpose());
            w.view_mut((n, n), (m, m)).copy_from(&r);
            (DMatrix::identity(n, n), a.clone(), b.clone(), w)
        } else {
            let mut f = DMatrix::zeros(2 * n + m, 2 * n + m);
            f.view_mut((0, 0), (n, n)).copy_from(&(&a * dt));
            f.view_mut((0, n), (n, n)).fill_with_identity();
            f.view_mut((0, 2 * n), (n, m)).copy_from(&b);
            // Scaling the I and B blocks by 1 instead of dt gives phi1 and Bd/dt directly.
            let e = expm(&f)?;
            let ad = e.view((0, 0), (n, n)).into_owned();
            let phi1 = e.view((0, n), (n, n)).into_owned();
            let b_scaled = e.view((0, 2 * n), (n, m)).into_owned();
            let a_scaled = &a * phi1;
            // The reward: with G = F - (rate/2) I, F = [[A, B], [0, 0]] the dynamics of
            // z = (x, u), W = Int_0^dt e^{G'tau} M e^{G tau} dtau. Van Loan: the top right
            // block of exp([[-G'dt, M], [0, G dt]]) is W/dt once multiplied by e^{G dt}'
            // (M unscaled again gives W/dt rather than W).
            let mut g = DMatrix::zeros(p_dim, p_dim);
            g.view_mut((0, 0), (n, n)).copy_from(&a);
            g.view_mut((0, n), (n, m)).copy_from(&b);
            for i in 0..p_dim {
                g[(i, i)] -= 0.5 * rate;
            }
            let g = g * dt;
            let mut c = DMatrix::zeros(2 * p_dim, 2 * p_dim);
            c.view_mut((0, 0), (p_dim, p_dim))
                .copy_from(&(-g.transpose()));
            c.view_mut((0, p_dim), (n, n)).copy_from(&q);
            c.view_mut((0, p_dim + n), (n, m)).copy_from(&nn);
            c.view_mut((n, p_dim), (m, n)).copy_from(&nn.transpose());
            c.view_mut((n, p_dim + n), (m, m)).copy_from(&r);
            c.view_mut((p_dim, p_dim), (p_dim, p_dim)).copy_from(&g);
            let e = expm(&c)?;
            let w = e.view((p_dim, p_dim), (p_dim, p_dim)).transpose()
                * e.view((0, p_dim), (p_dim, p_dim));
            (ad, a_scaled, b_scaled, symmetric(&w))
        };
        if !(finite(&ad) && finite(&a_scaled) && finite(&b_scaled) && finite(&w)) {
            return Err(err("dt", "dt is too long for this system: exp overflows"));
        }
        let z = dt * rate;
        let g = (-z).exp();
        let (d, d_over_g) = if dt > 0.0 {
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
        };
        let (k, p, s) = solve(&scaled, &a, &b, &q, &r, &nn, rate).ok_or_else(|| {
            err(
                "dt",
                format!(
                    "the discounted Riccati equation at dt = {dt:?} has no stabilizing solution \
                     although the continuous-time problem is stabilizable and detectable: the \
                     sampled system loses one of them at this dt (dt times an oscillation \
                     frequency of A a multiple of pi, say); try another dt"
                ),
            )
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

/// The named systems of the environment and the experiments.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Preset {
    /// The paper's system: dx/dt = u, r = -x^2 - u^2.
    Paper,
    /// dx1/dt = x2, dx2/dt = u, r = -(x1^2 + x2^2 + u^2).
    DoubleIntegrator,
    /// A and B with independent N(0, 1/n) entries from a Xoshiro256++ stream seeded by
    /// `seed` (typically a few unstable modes), Q = I, R = I, N = 0; draws are repeated
    /// (from the same stream) until the system is stabilizable.
    Random {
        n_states: usize,
        n_actions: usize,
        seed: u64,
    },
}

impl Preset {
    pub fn build(self, dt: f64, gamma: f64) -> Result<LinearQuadratic, ParamError> {
        let eye = |k: usize| DMatrix::<f64>::identity(k, k);
        match self {
            Preset::Paper => LinearQuadratic::new(
                DMatrix::zeros(1, 1),
                eye(1),
                eye(1),
                eye(1),
                None,
                dt,
                gamma,
            ),
            Preset::DoubleIntegrator => LinearQuadratic::new(
                DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.0]),
                DMatrix::from_row_slice(2, 1, &[0.0, 1.0]),
                eye(2),
                eye(1),
                None,
                dt,
                gamma,
            ),
            Preset::Random {
                n_states: n,
                n_actions: m,
                seed,
            } => {
                if n == 0 || n > MAX_DIM {
                    return Err(err(
                        "n_states",
                        format!("n_states must be in [1, {MAX_DIM}], got {n}"),
                    ));
                }
                if m == 0 || m > MAX_DIM {
                    return Err(err(
                        "n_actions",
                        format!("n_actions must be in [1, {MAX_DIM}], got {m}"),
                    ));
                }
                let mut rng = crate::rng::generator(seed);
                let scale = 1.0 / (n as f64).sqrt();
                let mut last = None;
                for _ in 0..100 {
                    let a = DMatrix::from_fn(n, n, |_, _| scale * crate::rng::normal(&mut rng));
                    let b = DMatrix::from_fn(n, m, |_, _| scale * crate::rng::normal(&mut rng));
                    match LinearQuadratic::new(a, b, eye(n), eye(m), None, dt, gamma) {
                        Ok(s) => return Ok(s),
                        // Only a draw that is not stabilizable is redrawn; a bad dt or
                        // gamma is the caller's error.
                        Err(e) if e.name == "B" => last = Some(e),
                        Err(e) => return Err(e),
                    }
                }
                Err(last.expect("the loop ran"))
            }
        }
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(p, q)| p * q).sum()
}

fn quadratic_form(m: &[f64], y: &[f64]) -> f64 {
    let k = y.len();
    (0..k).map(|i| y[i] * dot(&m[i * k..(i + 1) * k], y)).sum()
}

/// The PBH tests for the modes the discount does not make summable (2 Re(lambda) >=
/// ln(1/gamma)): each must be reachable by the input and seen by the cost.
fn check_modes(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q_tilde: &DMatrix<f64>,
    nn: &DMatrix<f64>,
    chol: &nalgebra::Cholesky<f64, nalgebra::Dyn>,
    rate: f64,
) -> Result<(), ParamError> {
    let n = a.nrows();
    let m = b.ncols();
    let complex = |m: &DMatrix<f64>| m.map(|v| Complex::new(v, 0.0));
    let boundary_tol = 1e-9 * (1.0 + a.amax());
    let rank_tol = |scale: f64| 1e-9 * (1.0 + scale);
    let undamped = |l: &Complex<f64>| 2.0 * l.re >= rate - boundary_tol;
    let failed = || err("A", "the eigenvalues of A could not be computed");

    let ev = eigenvalues(a).ok_or_else(failed)?;
    for l in ev.iter().filter(|l| undamped(l)) {
        let mut pbh = DMatrix::zeros(n, n + m);
        pbh.view_mut((0, 0), (n, n))
            .copy_from(&(complex(a) - DMatrix::identity(n, n) * *l));
        pbh.view_mut((0, n), (n, m)).copy_from(&complex(b));
        let sigma = min_singular_value(pbh).ok_or_else(failed)?;
        if sigma <= rank_tol(a.amax() + b.amax()) {
            return Err(err(
                "B",
                format!(
                    "the problem is not stabilizable: A has the eigenvalue {l} (Re >= \
                     ln(1/gamma)/2 = {h}, so discounting does not bound its cost) in a \
                     direction B cannot reach",
                    h = 0.5 * rate
                ),
            ));
        }
    }
    // Detectability of (Q~, A~), A~ = A - B R^-1 N': the closed loop the cost sees.
    let at = a - b * chol.solve(&nn.transpose());
    let ev = eigenvalues(&at).ok_or_else(failed)?;
    for l in ev.iter().filter(|l| undamped(l)) {
        let mut pbh = DMatrix::zeros(2 * n, n);
        pbh.view_mut((0, 0), (n, n))
            .copy_from(&(complex(&at) - DMatrix::identity(n, n) * *l));
        pbh.view_mut((n, 0), (n, n)).copy_from(&complex(q_tilde));
        let sigma = min_singular_value(pbh).ok_or_else(failed)?;
        if sigma <= rank_tol(at.amax() + q_tilde.amax()) {
            return Err(err(
                "Q",
                format!(
                    "the cost does not see a mode that discounting leaves unbounded (Q - N \
                     R^-1 N' vanishes on an eigenvector of A - B R^-1 N' with eigenvalue {l}, \
                     Re >= ln(1/gamma)/2 = {h}): the optimum would leave that mode alone \
                     instead of stabilizing it, and the Riccati equation has no stabilizing \
                     solution that is optimal; make Q positive on it",
                    h = 0.5 * rate
                ),
            ));
        }
    }
    Ok(())
}

/// K, P and S from Newton's iteration, started from the doubling algorithm (dt > 0) or the
/// sign function (dt = 0, or dt > 0 when doubling does not give a stabilizing start).
fn solve(
    scaled: &Scaled<'_>,
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    nn: &DMatrix<f64>,
    rate: f64,
) -> Option<(DMatrix<f64>, DMatrix<f64>, DMatrix<f64>)> {
    let start = |p: Option<DMatrix<f64>>| {
        let k = scaled.gain(&p?)?.0;
        scaled.stabilizes(&k).then_some(k)
    };
    let k0 = if scaled.dt > 0.0 {
        start(scaled.doubling())
    } else {
        None
    };
    let k0 = k0.or_else(|| start(sign_function_start(a, b, q, r, nn, rate)))?;
    let (k, p, s) = scaled.newton(k0)?;
    if !scaled.stabilizes(&k) {
        return None;
    }
    // The residual relative to the size of its terms: a solution of the equation, not only
    // the end of an iteration.
    let res = scaled.residual(&p)?;
    let size = scaled.w.norm() + p.norm() * (scaled.d + 2.0 * scaled.a.norm() + 1.0);
    (res.norm() <= 1e-8 * size).then_some((k, p, s))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lqr::OptimalSolution;

    fn m(rows: usize, cols: usize, v: &[f64]) -> DMatrix<f64> {
        DMatrix::from_row_slice(rows, cols, v)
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
                let model = crate::lqr::Lqr::new(dt, gamma).unwrap();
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
}
