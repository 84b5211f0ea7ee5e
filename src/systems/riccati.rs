//! The exact optimal solution of a linear quadratic system: the discounted Riccati equation,
//! solved in a form scaled by 1/dt that stays O(1) as dt -> 0 and is the continuous-time
//! problem at dt = 0: w = W/dt, a = (Ad - I)/dt, b = Bd/dt and d = (1 - gamma^dt)/dt tend to
//! the cost matrix M = [[Q, N], [N', R]], A, B and ln(1/gamma). The Riccati equation divided
//! by dt,
//!
//!   0 = w_xx - d P + g (a'P + P a + dt a'P a) - L' S^-1 L,
//!   S = w_uu + g dt b'P b,   L = w_ux + g b'P Ad,   K = S^-1 L,   g = gamma^dt,
//!
//! is the discrete Riccati equation for dt > 0 and the continuous one (with A shifted by
//! ln(gamma)/2) at dt = 0, so one Newton iteration (Hewer's for dt > 0, Kleinman's at dt = 0)
//! solves both without the cancellation the unscaled discrete equation suffers at small dt.
//! Its starting gain comes from the structured doubling algorithm (dt > 0) or the matrix sign
//! function of the Hamiltonian (dt = 0).

use std::cell::Cell;

use nalgebra::linalg::{PermutationSequence, gauss_step, gauss_step_swap};
use nalgebra::{DMatrix, DVector, Dyn};

use super::matrix::{eigenvalues, finite, symmetric};

/// A cancellation hook: called between Newton steps and, in the n^2 x n^2 solves, every few
/// columns (at most about 20 ms of work apart at n = 32); `true` stops the solver, which then
/// returns [`Failure::Interrupted`]. The Python bindings check for Ctrl-C in it.
pub type Interrupt<'a> = &'a dyn Fn() -> bool;

/// Why [`solve`] found no solution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Failure {
    /// The interrupt hook asked to stop.
    Interrupted,
    /// A stabilizing gain was found, but no value matrix whose backward error reaches the
    /// acceptance (`ACCEPT`): the best one's is given.
    IllConditioned { backward_error: f64 },
    /// No start led to a stabilizing gain; `condition` is the largest condition number of
    /// the value matrices the iterations ended at (0 if none), a sign of a problem too
    /// ill-conditioned for double precision rather than one without a solution.
    NoSolution { condition: f64 },
}

/// K, P and S.
pub(super) type Solution = (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>);

/// The largest backward error (residual over the sum of its terms' norms) accepted.
pub(super) const ACCEPT: f64 = 1e-8;

/// Above this many unknowns (n^2) the interrupt hook is also called inside the LU
/// factorization, every `LU_CHECK_EVERY` columns.
const LU_CHECK_MIN: usize = 256;
const LU_CHECK_EVERY: usize = 16;

/// `a x = b` by LU with partial pivoting: the arithmetic of nalgebra's `a.lu().solve(b)`,
/// step by step (the same results to the bit), with the interrupt hook called every few
/// columns of large systems (None when it stops, or when `a` is singular).
fn lu_solve(
    mut a: DMatrix<f64>,
    b: &DVector<f64>,
    stop: &dyn Fn() -> bool,
) -> Option<DVector<f64>> {
    let n = a.nrows();
    let mut p = PermutationSequence::<Dyn>::identity_generic(Dyn(n));
    for i in 0..n {
        if n >= LU_CHECK_MIN && i % LU_CHECK_EVERY == 0 && stop() {
            return None;
        }
        let piv = a.view_range(i.., i).icamax() + i;
        let diag = a[(piv, i)];
        if diag == 0.0 {
            continue;
        }
        if piv != i {
            p.append_permutation(i, piv);
            a.columns_range_mut(..i).swap_rows(i, piv);
            gauss_step_swap(&mut a, diag, i, piv);
        } else {
            gauss_step(&mut a, diag, i);
        }
    }
    let mut x = b.clone();
    p.permute_rows(&mut x);
    let _ = a.solve_lower_triangular_with_diag_mut(&mut x, 1.0);
    a.solve_upper_triangular_mut(&mut x).then_some(x)
}

/// The discounted problem in the scaled form of the module docs.
pub(super) struct Scaled<'a> {
    pub n: usize,
    pub m: usize,
    pub w: &'a DMatrix<f64>,
    pub a: DMatrix<f64>,
    pub b: DMatrix<f64>,
    pub ad: DMatrix<f64>,
    pub dt: f64,
    pub g: f64,
    /// (1 - g) / dt, and ln(1/gamma) at dt = 0.
    pub d: f64,
    /// (1/g - 1) / dt, and ln(1/gamma) at dt = 0.
    pub d_over_g: f64,
    pub interrupt: Interrupt<'a>,
    /// Whether `interrupt` has returned true (it is not called again).
    pub stopped: Cell<bool>,
}

impl Scaled<'_> {
    /// Whether to stop: the interrupt hook, called until it first says so.
    fn stop(&self) -> bool {
        if !self.stopped.get() && (self.interrupt)() {
            self.stopped.set(true);
        }
        self.stopped.get()
    }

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

    /// The Riccati residual (the module docs' equation) at P, and the sum of its terms'
    /// norms: the scale against which the residual is rounding, whatever the conditioning.
    fn residual(&self, p: &DMatrix<f64>) -> Option<(DMatrix<f64>, f64)> {
        let (k, s) = self.gain(p)?;
        let at = self.a.transpose();
        let terms = [
            self.wxx(),
            -self.d * p,
            self.g * (&at * p),
            self.g * (p * &self.a),
            self.g * self.dt * (&at * p * &self.a),
            -(k.transpose() * s * k),
        ];
        let size = terms.iter().map(|t| t.norm()).sum();
        let r = terms.into_iter().reduce(|acc, t| acc + t)?;
        Some((r, size))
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
        self.closed_loop_solve(&ak, &cost)
    }

    /// The solution X of C - d X + g (Ak'X + X Ak + dt Ak'X Ak) = 0 (the closed loop's
    /// discounted Lyapunov / Stein equation, symmetrized), solved as a linear system in the
    /// n^2 entries of X.
    fn closed_loop_solve(&self, ak: &DMatrix<f64>, cost: &DMatrix<f64>) -> Option<DMatrix<f64>> {
        let n = self.n;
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
        let sol = lu_solve(op, &rhs, &|| self.stop())?;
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
            if self.stop() {
                return None;
            }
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

    /// The residual's norm over the sum of its terms' norms at P.
    fn backward_error(&self, p: &DMatrix<f64>) -> Option<f64> {
        let (res, size) = self.residual(p)?;
        let e = res.norm() / size;
        e.is_finite().then_some(e)
    }

    /// Newton's iteration in correction form from P: Delta from the closed loop's equation
    /// with the Riccati residual R(P) as its constant term (the residual's derivative at P
    /// is that equation's operator), then P + Delta. The backward error need not fall at
    /// every step (the first corrections from a stalled Hewer iteration can raise it before
    /// it converges): the iteration stops after `REFINE_PATIENCE` steps without a new
    /// smallest backward error, and K, P and S are those at the smallest seen.
    fn refine(&self, p: DMatrix<f64>) -> Option<(DMatrix<f64>, DMatrix<f64>, DMatrix<f64>)> {
        const REFINE_STEPS: usize = 30;
        const REFINE_PATIENCE: usize = 4;
        let mut best_error = self.backward_error(&p)?;
        let mut best = p.clone();
        let mut p = p;
        let mut since_best = 0;
        for _ in 0..REFINE_STEPS {
            if best_error <= 1e-3 * ACCEPT || since_best >= REFINE_PATIENCE || self.stop() {
                break;
            }
            let Some((k, _)) = self.gain(&p) else { break };
            let Some((res, _)) = self.residual(&p) else {
                break;
            };
            let ak = &self.a - &self.b * &k;
            let Some(delta) = self.closed_loop_solve(&ak, &res) else {
                break;
            };
            p = symmetric(&(&p + delta));
            since_best += 1;
            let Some(e) = self.backward_error(&p) else {
                break;
            };
            if e < best_error {
                (best, best_error, since_best) = (p.clone(), e, 0);
            }
        }
        let (k, s) = self.gain(&best)?;
        Some((k, best, s))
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

/// K, P and S from Newton's iteration, started from the doubling algorithm (dt > 0) and, when
/// that start does not lead to a verified solution, from the sign function (dt = 0 always).
///
/// Both starts lead to the same solution when both succeed (the stabilizing solution is
/// unique); the second is tried because each start fails somewhere: doubling needs about
/// log2(1/dt) iterations and stops early at tiny dt with a start far from the solution, from
/// which Newton's iteration stalls, and the sign function loses accuracy when the
/// Hamiltonian has eigenvalues near the imaginary axis.
///
/// When neither verifies, the ends of both are refined by Newton's iteration on the
/// residual ([`Scaled::refine`]): Hewer's step recomputes P from scratch, to a relative
/// accuracy of the Lyapunov solve's condition number times the rounding unit, and stalls
/// above the acceptance on badly conditioned problems (cond(P) ~ 1e10), where a correction
/// computed from the residual still converges. Problems solved without it are untouched.
pub(super) fn solve(
    scaled: &Scaled<'_>,
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    nn: &DMatrix<f64>,
    rate: f64,
) -> Result<Solution, Failure> {
    let from = |p: Option<DMatrix<f64>>| {
        let k0 = scaled.gain(&p?)?.0;
        if !scaled.stabilizes(&k0) {
            return None;
        }
        scaled.newton(k0)
    };
    let mut ends = Vec::new();
    if scaled.dt > 0.0
        && let Some((k, p, s)) = from(scaled.doubling())
    {
        if verified(scaled, &k, &p) {
            return Ok((k, p, s));
        }
        ends.push(p);
    }
    if let Some((k, p, s)) = from(sign_function_start(a, b, q, r, nn, rate)) {
        if verified(scaled, &k, &p) {
            return Ok((k, p, s));
        }
        ends.push(p);
    }
    let mut best = f64::INFINITY;
    let condition = ends.iter().map(condition_number).fold(0.0, f64::max);
    for p in ends {
        if scaled.stop() {
            break;
        }
        if let Some((k, p, s)) = scaled.refine(p) {
            if verified(scaled, &k, &p) {
                return Ok((k, p, s));
            }
            if scaled.stabilizes(&k)
                && let Some(e) = scaled.backward_error(&p)
            {
                best = best.min(e);
            }
        }
    }
    if scaled.stop() {
        Err(Failure::Interrupted)
    } else if best.is_finite() {
        Err(Failure::IllConditioned {
            backward_error: best,
        })
    } else {
        Err(Failure::NoSolution { condition })
    }
}

/// The 2-norm condition number of a symmetric matrix (inf if singular).
fn condition_number(p: &DMatrix<f64>) -> f64 {
    let ev = p.clone().symmetric_eigenvalues();
    let (lo, hi) = ev.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), v| {
        (lo.min(v.abs()), hi.max(v.abs()))
    });
    if lo > 0.0 { hi / lo } else { f64::INFINITY }
}

/// Whether K and P solve the equation: u = -Kx stabilizes the discounted closed loop, and the
/// residual is small relative to the size of its terms (a backward error: a solution of the
/// equation, not only the end of an iteration, at any conditioning).
fn verified(scaled: &Scaled<'_>, k: &DMatrix<f64>, p: &DMatrix<f64>) -> bool {
    if !scaled.stabilizes(k) {
        return false;
    }
    let Some((res, size)) = scaled.residual(p) else {
        return false;
    };
    res.norm() <= ACCEPT * size
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lu_solve_is_nalgebras_lu_to_the_bit() {
        // Sizes below and above the check threshold, with pivoting.
        for n in [1, 3, 17, 300] {
            let a = DMatrix::from_fn(n, n, |i, j| {
                ((i * 7 + j * 13) % 11) as f64 - 5.0 + 0.1 * i as f64
            });
            let b = DVector::from_fn(n, |i, _| (i as f64).sin());
            let ours = lu_solve(a.clone(), &b, &|| false);
            assert_eq!(ours, a.lu().solve(&b), "n = {n}");
        }
        assert_eq!(
            lu_solve(DMatrix::zeros(2, 2), &DVector::zeros(2), &|| false),
            None
        );
    }

    #[test]
    fn lu_solve_stops_when_asked() {
        let n = 300;
        let a = DMatrix::<f64>::identity(n, n);
        let calls = Cell::new(0);
        let stop = || {
            calls.set(calls.get() + 1);
            calls.get() > 3
        };
        assert_eq!(lu_solve(a, &DVector::zeros(n), &stop), None);
        assert_eq!(calls.get(), 4);
    }
}
