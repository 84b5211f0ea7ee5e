//! The paper's benchmark, the 1 x 1 member of the family in closed form: a one-dimensional
//! linear quadratic regulator.
//!
//! State `x`, action `u` in [-1, 1], dynamics dx/dt = u, reinforcement rate
//! r(x, u) = -x^2 - u^2 (eq. 16), discount `gamma` per unit of time (eq. 17). A controller
//! that holds `u` for `dt` seconds moves the state exactly to x + dt u and receives the
//! exact discounted integral R_dt(x, u) (eq. 18). [`OptimalSolution`] holds the exact
//! k1, k2, k3 of eq. 20-23.
//!
//! Everything is computed from the scaled integrals J_k(z) = Int_0^1 s^k e^{-z s} ds with
//! z = dt |ln gamma|, since I_k = dt^(k+1) J_k(z). The J_k are smooth and O(1) for every
//! z >= 0, so writing every formula in terms of them removes both the 0/0 at dt = 0 and the
//! cancellation of the closed forms near gamma = 1.

use crate::error::ParamError;
use crate::systems::{check_dt, check_gamma};

/// J_k(z) = Int_0^1 s^k e^{-z s} ds for k = 0, 1, 2 and z >= 0.
///
/// For z < 12 the series J_k = e^{-z} Sum_n z^n / ((k+1)(k+2)...(k+1+n)) (the series of the
/// lower incomplete gamma function) has only positive terms, so it is accurate to a few ulp
/// where the closed form k!/z^(k+1) (1 - e^{-z} Sum_{j<=k} z^j/j!) cancels catastrophically.
/// From z = 12 on the closed form loses less than 1e-3 of its digits to cancellation.
pub fn scaled_integrals(z: f64) -> [f64; 3] {
    debug_assert!(z >= 0.0);
    let e = (-z).exp();
    if z < 12.0 {
        let mut out = [0.0; 3];
        for (k, o) in out.iter_mut().enumerate() {
            let mut denom = (k + 1) as f64;
            let mut term = 1.0 / denom;
            let mut sum = term;
            // About z + 25 terms reach 1e-17 of the sum for z < 12.
            for _ in 0..200 {
                denom += 1.0;
                term *= z / denom;
                sum += term;
                if term <= 1e-17 * sum {
                    break;
                }
            }
            *o = e * sum;
        }
        out
    } else {
        let zi = 1.0 / z;
        [
            (1.0 - e) * zi,
            (1.0 - e * (1.0 + z)) * zi * zi,
            2.0 * (1.0 - e * (1.0 + z + 0.5 * z * z)) * zi * zi * zi,
        ]
    }
}

/// K(z) = 2 J_1(z) - J_0(z) = Int_0^1 (2s - 1) e^{-z s} ds, which vanishes at z = 0.
///
/// Below z = 1 the difference of the J_k would cancel (K ~ -z/6), so it is summed from its
/// own series Sum_{n>=1} (-z)^n n / (n! (n+1) (n+2)); above, the cancellation costs at most
/// a factor of about 6.
fn centered_integral(z: f64, j: &[f64; 3]) -> f64 {
    if z < 1.0 {
        let mut power = 1.0; // (-z)^n / n!
        let mut sum = 0.0;
        for n in 1..40 {
            let nf = n as f64;
            power *= -z / nf;
            let term = power * nf / ((nf + 1.0) * (nf + 2.0));
            sum += term;
            if term.abs() <= 1e-17 * sum.abs() {
                break;
            }
        }
        sum
    } else {
        2.0 * j[1] - j[0]
    }
}

/// The discounted integrals of eq. 18 and their scaled forms for one (dt, gamma).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DiscountIntegrals {
    pub dt: f64,
    pub gamma: f64,
    /// -ln(gamma) >= 0, the discount rate per unit of time.
    pub rate: f64,
    /// J_0, J_1, J_2 at z = dt * rate.
    pub j: [f64; 3],
    /// I_k = Int_0^dt tau^k gamma^tau dtau, k = 0, 1, 2.
    pub i: [f64; 3],
    /// The per-step discount gamma^dt.
    pub step_discount: f64,
}

impl DiscountIntegrals {
    pub fn new(dt: f64, gamma: f64) -> Result<Self, ParamError> {
        let dt = check_dt(dt)?;
        let gamma = check_gamma(gamma)?;
        let rate = -gamma.ln();
        let z = dt * rate;
        let j = scaled_integrals(z);
        let i = [dt * j[0], dt * dt * j[1], dt * dt * dt * j[2]];
        Ok(Self {
            dt,
            gamma,
            rate,
            j,
            i,
            step_discount: (-z).exp(),
        })
    }
}

/// I_k = Int_0^dt tau^k gamma^tau dtau for k = 0, 1, 2.
pub fn discount_integrals(dt: f64, gamma: f64) -> Result<[f64; 3], ParamError> {
    Ok(DiscountIntegrals::new(dt, gamma)?.i)
}

/// The exact one-step model of the benchmark for a fixed (dt, gamma): the transition
/// x' = x + dt u and the reinforcement R_dt(x, u) of eq. 18.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PaperSystem {
    pub integrals: DiscountIntegrals,
    // R_dt(x, u) = -dt [ J0 (x + shift u)^2 + curvature u^2 ]: the completed square keeps
    // both terms non-negative, so R_dt is accurate even where its expanded form
    // -(I0 x^2 + 2 I1 x u + (I0 + I2) u^2) would cancel.
    shift: f64,
    curvature: f64,
}

impl PaperSystem {
    pub fn new(dt: f64, gamma: f64) -> Result<Self, ParamError> {
        let integrals = DiscountIntegrals::new(dt, gamma)?;
        let [j0, j1, j2] = integrals.j;
        let h = integrals.dt;
        Ok(Self {
            integrals,
            shift: h * j1 / j0,
            curvature: j0 + h * h * (j0 * j2 - j1 * j1) / j0,
        })
    }

    pub fn dt(&self) -> f64 {
        self.integrals.dt
    }

    pub fn gamma(&self) -> f64 {
        self.integrals.gamma
    }

    /// The shift of R_dt's completed square: R_dt = -dt [J0 (x + shift u)^2 + curvature u^2].
    pub fn shift(&self) -> f64 {
        self.shift
    }

    /// The curvature of R_dt's completed square (see [`Self::shift`]).
    pub fn curvature(&self) -> f64 {
        self.curvature
    }

    /// gamma^dt, the discount of one step (eq. 19).
    pub fn step_discount(&self) -> f64 {
        self.integrals.step_discount
    }

    /// R_dt(x, u), the exact discounted reinforcement of holding `u` for `dt` (eq. 18).
    #[inline]
    pub fn reward(&self, x: f64, u: f64) -> f64 {
        let y = x + self.shift * u;
        -self.integrals.dt * (self.integrals.j[0] * y * y + self.curvature * u * u)
    }

    /// The exact step: (x + dt u, R_dt(x, u)). `u` is used as given; clipping it to the
    /// action bounds is the caller's policy.
    #[inline]
    pub fn step(&self, x: f64, u: f64) -> (f64, f64) {
        (x + self.integrals.dt * u, self.reward(x, u))
    }

    /// The reinforcement rate r(x, u) = -x^2 - u^2 (eq. 16).
    #[inline]
    pub fn reward_rate(x: f64, u: f64) -> f64 {
        -(x * x + u * u)
    }
}

/// The exact optimal solution of eq. 20-23 for one (dt, gamma):
/// pi*(x) = -k1 x, V*(x) = -k2 x^2, A*(x, u) = -k3 (k1 x + u)^2 and
/// Q*(x, u) = V*(x) + dt A*(x, u). Exact while |k1 x| <= 1 (the action bound).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OptimalSolution {
    pub dt: f64,
    pub gamma: f64,
    pub k1: f64,
    pub k2: f64,
    pub k3: f64,
}

impl OptimalSolution {
    /// Solves the one-dimensional discounted Riccati equation.
    ///
    /// With g = gamma^dt, Q*(x, u) = R_dt(x, u) + g V*(x + dt u). Maximising over u gives
    /// k1 = (I1 + g dt k2) / (I0 + I2 + g dt^2 k2), and substituting back gives
    /// g dt^2 k2^2 + [(I0 + I2)(1 - g) + g dt (2 I1 - dt I0)] k2 - (I0 (I0 + I2) - I1^2) = 0.
    /// Divided by dt^2 and written with the J_k (1 - g = z J0, 2 I1 - dt I0 = dt^2 K) every
    /// coefficient stays O(1) as dt -> 0, where the equation tends to
    /// k2^2 + ln(1/gamma) k2 - 1 = 0, the continuous-time solution. k3 = (I0 + I2 + g dt^2 k2) / dt.
    pub fn new(dt: f64, gamma: f64) -> Result<Self, ParamError> {
        let d = DiscountIntegrals::new(dt, gamma)?;
        let h = d.dt;
        let z = h * d.rate;
        let g = d.step_discount;
        let [j0, j1, j2] = d.j;
        let kk = centered_integral(z, &d.j);
        let a = g;
        let b = d.rate * j0 * (j0 + h * h * j2) + g * h * kk;
        let c = j0 * j0 + h * h * (j0 * j2 - j1 * j1);
        let disc = (b * b + 4.0 * a * c).sqrt();
        // The two algebraically equal forms of the positive root, each free of cancellation
        // on its side of b = 0.
        let k2 = if b >= 0.0 {
            2.0 * c / (b + disc)
        } else {
            (disc - b) / (2.0 * a)
        };
        let k3 = j0 + h * h * j2 + g * h * k2;
        let k1 = (h * j1 + g * k2) / k3;
        Ok(Self {
            dt: d.dt,
            gamma: d.gamma,
            k1,
            k2,
            k3,
        })
    }

    /// pi*(x) = -k1 x (eq. 20), the unconstrained optimal action.
    #[inline]
    pub fn policy(&self, x: f64) -> f64 {
        -self.k1 * x
    }

    /// V*(x) = -k2 x^2 (eq. 21).
    #[inline]
    pub fn value(&self, x: f64) -> f64 {
        -self.k2 * x * x
    }

    /// A*(x, u) = -k3 (k1 x + u)^2 (eq. 22).
    #[inline]
    pub fn advantage(&self, x: f64, u: f64) -> f64 {
        let y = self.k1 * x + u;
        -self.k3 * y * y
    }

    /// Q*(x, u) = V*(x) + dt A*(x, u) (eq. 23).
    #[inline]
    pub fn q_value(&self, x: f64, u: f64) -> f64 {
        self.value(x) + self.dt * self.advantage(x, u)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rel(a: f64, b: f64) -> f64 {
        if a == b { 0.0 } else { (a - b).abs() / b.abs() }
    }

    /// J_k by brute force: a Gauss-Legendre rule on many panels is exact to rounding for
    /// these smooth integrands.
    fn j_quadrature(k: i32, z: f64) -> f64 {
        quadrature(|s| s.powi(k) * (-z * s).exp())
    }

    fn quadrature(f: impl Fn(f64) -> f64) -> f64 {
        // 8-point Gauss-Legendre on 400 panels.
        const X: [f64; 4] = [
            0.183_434_642_495_649_8,
            0.525_532_409_916_329,
            0.796_666_477_413_626_7,
            0.960_289_856_497_536_3,
        ];
        const W: [f64; 4] = [
            0.362_683_783_378_362,
            0.313_706_645_877_887_3,
            0.222_381_034_453_374_5,
            0.101_228_536_290_376_3,
        ];
        let panels = 400;
        let hw = 0.5 / panels as f64;
        let mut sum = 0.0;
        for p in 0..panels {
            let mid = (2 * p + 1) as f64 * hw;
            for (x, w) in X.iter().zip(W) {
                for s in [mid - hw * x, mid + hw * x] {
                    sum += w * hw * f(s);
                }
            }
        }
        sum
    }

    #[test]
    fn scaled_integrals_match_quadrature_across_the_switch() {
        for &z in &[
            0.0, 1e-12, 1e-3, 0.5, 0.999, 1.0, 3.0, 11.999, 12.0, 40.0, 300.0,
        ] {
            let j = scaled_integrals(z);
            for (k, &jk) in j.iter().enumerate() {
                let q = j_quadrature(k as i32, z);
                assert!(rel(jk, q) < 1e-13, "J{k}({z}) = {jk} vs {q}");
            }
            let kk = centered_integral(z, &j);
            if z > 0.0 {
                let q = quadrature(|s| (2.0 * s - 1.0) * (-z * s).exp());
                // The quadrature sums O(1) terms, so it resolves K only to ~1e-16 absolute;
                // the relative accuracy at tiny z is checked against mpmath in Python.
                assert!((kk - q).abs() < 1e-15, "K({z}) = {kk} vs {q}");
                assert!(z < 0.5 || rel(kk, q) < 1e-13, "K({z}) = {kk} vs {q}");
            } else {
                assert_eq!(kk, 0.0);
            }
        }
    }

    #[test]
    fn gamma_one_gives_the_polynomial_integrals() {
        for &dt in &[0.0, 1e-9, 0.03, 1.0, 100.0] {
            let i = discount_integrals(dt, 1.0).unwrap();
            assert!(rel(i[0], dt) < 1e-15);
            assert!(rel(i[1], dt * dt / 2.0) < 1e-15);
            assert!(rel(i[2], dt * dt * dt / 3.0) < 1e-15);
        }
    }

    #[test]
    fn strong_discounting_gives_the_gamma_function_limit() {
        // dt * ln(1/gamma) = 1381: the integrals are k! / rate^(k+1).
        let i = discount_integrals(100.0, 1e-6).unwrap();
        let c = -(1e-6f64).ln();
        assert!(rel(i[0], 1.0 / c) < 1e-14);
        assert!(rel(i[1], 1.0 / (c * c)) < 1e-14);
        assert!(rel(i[2], 2.0 / (c * c * c)) < 1e-14);
    }

    #[test]
    fn solution_limits() {
        for &gamma in &[1e-6, 0.01, 0.5, 0.9, 1.0] {
            let s = OptimalSolution::new(0.0, gamma).unwrap();
            let l = gamma.ln();
            let k = (l + (l * l + 4.0).sqrt()) / 2.0;
            assert!(rel(s.k1, k) < 1e-14 && rel(s.k2, k) < 1e-14, "{s:?}");
            assert_eq!(s.k3, 1.0);
        }
        let s = OptimalSolution::new(0.0, 1.0).unwrap();
        assert_eq!((s.k1, s.k2, s.k3), (1.0, 1.0, 1.0));
    }

    #[test]
    fn papers_setting() {
        // "at dt = 0.03 the optimal policy reduces x by 90% in 81 time steps" (gamma = 0.9).
        let s = OptimalSolution::new(0.03, 0.9).unwrap();
        assert!((s.k1 - 0.93537).abs() < 5e-6, "{}", s.k1);
        let shrink = 1.0 - 0.03 * s.k1;
        assert!(shrink.powi(80) > 0.1 && shrink.powi(81) < 0.1);
    }

    #[test]
    fn solution_satisfies_the_bellman_equation() {
        // V*(x) = max_u [R_dt(x, u) + g V*(x + dt u)], attained at u = -k1 x.
        for &dt in &[1e-6, 1e-3, 0.03, 0.3, 1.0, 10.0] {
            for &gamma in &[0.01, 0.5, 0.9, 0.999_999, 1.0] {
                let s = OptimalSolution::new(dt, gamma).unwrap();
                let m = PaperSystem::new(dt, gamma).unwrap();
                let g = m.step_discount();
                let x = 0.7;
                let q = |u: f64| {
                    let (xn, r) = m.step(x, u);
                    r + g * s.value(xn)
                };
                let u = s.policy(x);
                let scale = s.k2 * x * x;
                assert!(
                    (q(u) - s.value(x)).abs() < 1e-12 * scale,
                    "dt={dt} g={gamma}"
                );
                for du in [-1e-3, 1e-3] {
                    assert!(q(u + du) < q(u));
                }
                // Q* written through k3 agrees with the one-step look-ahead.
                let u2 = 0.3;
                assert!((q(u2) - s.q_value(x, u2)).abs() < 1e-12 * (scale + dt));
            }
        }
    }

    #[test]
    fn bad_parameters_are_errors() {
        for dt in [-1e-300, -1.0, f64::NAN, f64::INFINITY, 2e6] {
            assert_eq!(PaperSystem::new(dt, 0.9).unwrap_err().name, "dt");
        }
        for gamma in [0.0, -0.1, 1.0 + 1e-15, f64::NAN, f64::INFINITY] {
            assert_eq!(OptimalSolution::new(0.1, gamma).unwrap_err().name, "gamma");
        }
    }

    #[test]
    fn step_at_zero_dt_is_the_identity() {
        let m = PaperSystem::new(0.0, 0.9).unwrap();
        assert_eq!(m.step(0.4, -1.0), (0.4, -0.0));
    }
}
