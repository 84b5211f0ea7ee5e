//! Baird's residual algorithms (1995) for the learners of this module, and advantage
//! learning: the per-system arithmetic of one update when `method` is not the 1994 paper's
//! direct one, or when the algorithm is advantage learning.
//!
//! Every update moves an estimate Y(w) toward a target T(w) that depends on the weights.
//! With delta = T - Y (Baird 1995, section 2): the *direct* update (the paper's, kept in
//! the parent module's own code path) is dw = rate delta dY/dw; the *residual gradient*
//! one is gradient descent on delta^2 / 2, dw = rate delta (dY/dw - dT/dw); the *residual*
//! one mixes them, dw = rate delta (dY/dw - phi dT/dw), phi in [0, 1] (section 4), fixed
//! or chosen per system from traces of the two directions (section 5, [`Phi::Auto`]).
//!
//! Gradients of a maximum (A_ref(x), max_u Q(x', u), max_u A(x', u)) are taken at the
//! greedy action held fixed (Danskin's theorem / the envelope theorem): grad_wa A_ref(x) =
//! phi(x, u*(x)). This is the exact derivative wherever the maximizer is unique and either
//! unclipped or (m = 1) clipped at a bound.
//!
//! One sample gives an unbiased residual gradient here: the transition is deterministic
//! given (x, u), so grad delta depends on (x, u, x') only, and the reward noise enters
//! delta additively with zero mean, independent of (x, u): E[delta grad delta] is the
//! gradient of E[delta^2 / 2] (no second, independent next state is needed).
//!
//! Per algorithm (features phi(z) = (z_i z_j)_{i<=j}, psi(x) likewise, zg(x) = (x, u*(x))
//! at the weights before the update, g = gamma^dt):
//! - advantage updating (eqs 11/14, 12, 13): delta = A_ref(x) + td - A(z), td =
//!   [R + g V(x') - V(x)] / dt (update 14's at dt = 0);
//!   wa += alpha delta (phi(z) - phi_mix phi(zg(x))) and
//!   wv += (1 - phi_mix) beta (A_ref_d - A_ref_old) / alpha psi(x) + phi_mix dwv_rg,
//!   dwv_rg = -beta delta grad_wv td, where A_ref_d is A_ref(x) after the direct A step
//!   wa + alpha delta phi(z) (the greedy action recomputed there): Baird's
//!   dw = (1 - phi_mix) dw_direct + phi_mix dw_rg, both whole changes from the same weights,
//!   update 12's direct change the one the direct algorithm makes; the normalizing update
//!   13 at (xn, un):
//!   wa += -omega A_ref(xn) [(1 - phi_mix) phi(zn) + phi_mix phi(zg(xn))];
//! - Q-learning (eq 7): delta = R + g Q(x', u*(x')) - Q(z),
//!   wa += alpha delta (phi(z) - phi_mix g phi(x', u*(x')));
//! - advantage learning (Baird 1995 section 6; Harmon and Baird 1996): one function A,
//!   target A_max(x) + [R + g A_max(x') - A_max(x)] / (k dt), delta = target - A(z),
//!   wa += alpha delta (phi(z) - phi_mix [(1 - 1/kdt) phi(zg(x)) + (g/kdt) phi(zg(x'))]);
//!   its direct update (phi_mix = 0) is the parent's `add_gradient` step.
//!
//! "residual_gradient" is "residual" with phi_mix = 1.

use super::{Greedy, add_gradient, quadratic};
use crate::error::ParamError;
use crate::rng::{self, Generator};

/// How the residual mix phi is chosen.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Phi {
    /// A fixed phi in [0, 1].
    Fixed(f64),
    /// Per system from traces (Baird 1995, section 5): t_d and t_rg, running averages of
    /// the direct and residual-gradient weight changes of the main update (all weights, A's
    /// then V's), t <- (1 - trace) t + trace dw after each step. Before a step,
    /// with a = t_d . t_rg and b = t_rg . t_rg: phi0 = 0 if a >= 0 (the direct change does
    /// not climb the mean squared residual) and a / (a - b) otherwise, the smallest phi whose
    /// change does not increase it; phi_mix = min(1, phi0 + mu).
    Auto { mu: f64, trace: f64 },
}

/// The update's form (Baird 1995).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Method {
    /// The 1994 paper's updates (the target held fixed).
    Direct,
    /// The mix of the direct and residual-gradient updates.
    Residual(Phi),
    /// Gradient descent on the squared residual (phi_mix = 1).
    ResidualGradient,
}

impl Method {
    pub fn name(&self) -> &'static str {
        match self {
            Method::Direct => "direct",
            Method::Residual(_) => "residual",
            Method::ResidualGradient => "residual_gradient",
        }
    }

    /// Checks phi, mu and trace (each an error naming it and its range).
    pub fn check(&self) -> Result<(), ParamError> {
        match *self {
            Method::Residual(Phi::Fixed(phi)) if !(0.0..=1.0).contains(&phi) => Err(
                ParamError::new("phi", format!("phi must be in [0, 1] or 'auto', got {phi}")),
            ),
            Method::Residual(Phi::Auto { mu, .. }) if !(0.0..=1.0).contains(&mu) => Err(
                ParamError::new("mu", format!("mu must be in [0, 1], got {mu}")),
            ),
            Method::Residual(Phi::Auto { trace, .. }) if !(trace > 0.0 && trace <= 1.0) => Err(
                ParamError::new("trace", format!("trace must be in (0, 1], got {trace}")),
            ),
            _ => Ok(()),
        }
    }

    /// Whether the learner keeps traces (phi = "auto").
    pub fn is_auto(&self) -> bool {
        matches!(self, Method::Residual(Phi::Auto { .. }))
    }
}

/// a . b, summed in order from 0.0.
fn dot0(a: &[f64], b: &[f64]) -> f64 {
    let mut s = 0.0;
    for (x, y) in a.iter().zip(b) {
        s += x * y;
    }
    s
}

/// The phi_mix of one system's next step (`Phi::Auto`), from its traces.
pub(super) fn auto_phi(mu: f64, t_d: &[f64], t_rg: &[f64]) -> f64 {
    let a = dot0(t_d, t_rg);
    let b = dot0(t_rg, t_rg);
    let phi0 = if a >= 0.0 { 0.0 } else { a / (a - b) };
    (phi0 + mu).min(1.0)
}

/// The features (z_i z_j)_{i<=j} into `out`.
fn features(z: &[f64], out: &mut [f64]) {
    let mut k = 0;
    for i in 0..z.len() {
        for zj in &z[i..] {
            out[k] = z[i] * zj;
            k += 1;
        }
    }
}

/// One system's residual arithmetic: the step's phi_mix and scratch for the features and
/// for the direct and residual-gradient changes of the main update (A's weights, then V's),
/// which the traces average.
pub(super) struct Step {
    /// phi_mix of this step.
    pub phi: f64,
    fz: Vec<f64>,
    fg: Vec<f64>,
    fn_: Vec<f64>,
    psi: Vec<f64>,
    gtd: Vec<f64>,
    /// A's weights after the direct A step (update 12's direct change is taken there).
    wd: Vec<f64>,
    /// The direct and residual-gradient changes of the last main update (na + nv each).
    pub dw_d: Vec<f64>,
    pub dw_rg: Vec<f64>,
}

/// The temporal difference of advantage updating's transition and what its gradient with
/// respect to V's weights needs: td = [R + g V(x') - V(x)] / dt (update 14's at dt = 0),
/// y = (x' - x)/dt (dx/dt at dt = 0), d = (1 - g)/dt (-ln gamma at dt = 0).
#[derive(Debug, Clone, Copy)]
pub(super) struct Td<'a> {
    pub td: f64,
    pub y: &'a [f64],
    pub d: f64,
    pub g: f64,
    pub dt: f64,
}

// Indices run over several slices of one length at once.
#[allow(clippy::needless_range_loop)]
impl Step {
    pub fn new(na: usize, nv: usize) -> Self {
        Self {
            phi: 0.0,
            fz: vec![0.0; na],
            fg: vec![0.0; na],
            fn_: vec![0.0; na],
            psi: vec![0.0; nv],
            gtd: vec![0.0; nv],
            wd: vec![0.0; na],
            dw_d: vec![0.0; na + nv],
            dw_rg: vec![0.0; na + nv],
        }
    }

    /// Sets the step's phi_mix for `method` (not Direct) and one system's traces.
    pub fn set_phi(&mut self, method: Method, t_d: &[f64], t_rg: &[f64]) {
        self.phi = match method {
            Method::Residual(Phi::Fixed(phi)) => phi,
            Method::Residual(Phi::Auto { mu, .. }) => auto_phi(mu, t_d, t_rg),
            Method::ResidualGradient | Method::Direct => 1.0,
        };
    }

    /// The traces after this step: t <- (1 - trace) t + trace dw, into `new_d`, `new_rg`.
    pub fn traces(&self, trace: f64, t_d: &[f64], t_rg: &[f64], new: &mut [f64]) {
        let len = t_d.len();
        let (nd, nrg) = new.split_at_mut(len);
        for k in 0..len {
            nd[k] = (1.0 - trace) * t_d[k] + trace * self.dw_d[k];
            nrg[k] = (1.0 - trace) * t_rg[k] + trace * self.dw_rg[k];
        }
    }

    /// wa += step (fz - c fg), and the direct and residual-gradient changes of A's weights
    /// (step fz and step (fz - fg)).
    fn mix_a(&mut self, wa: &mut [f64], step: f64, c: f64) {
        for k in 0..wa.len() {
            wa[k] += step * (self.fz[k] - c * self.fg[k]);
            self.dw_d[k] = step * self.fz[k];
            self.dw_rg[k] = step * (self.fz[k] - self.fg[k]);
        }
    }

    /// Updates 11 (or 14) and 12, residual form (module docs). On entry `zg` holds
    /// (x, u*(x)) at the weights before the update and `aref_old` = A(zg).
    #[allow(clippy::too_many_arguments)]
    pub fn advantage(
        &mut self,
        gr: &mut Greedy,
        wa: &mut [f64],
        wv: &mut [f64],
        z: &[f64],
        zg: &mut [f64],
        aref_old: f64,
        t: Td<'_>,
        alpha: f64,
        beta: f64,
    ) {
        let n = gr.n;
        let phi = self.phi;
        let delta = aref_old + t.td - quadratic(wa, z);
        features(z, &mut self.fz);
        features(zg, &mut self.fg);
        let step = alpha * delta;
        for k in 0..wa.len() {
            self.wd[k] = wa[k] + step * self.fz[k];
        }
        self.mix_a(wa, step, phi);
        let x = &z[..n];
        zg[..n].copy_from_slice(x);
        gr.action(&self.wd, zg);
        let aref_direct = quadratic(&self.wd, zg);
        let direct = beta * (aref_direct - aref_old) / alpha;
        features(x, &mut self.psi);
        // grad_wv td: -d x_i x_j + g [(x_i y_j + y_i x_j) + dt y_i y_j].
        let y = t.y;
        let mut k = 0;
        for i in 0..n {
            for j in i..n {
                self.gtd[k] = -t.d * (x[i] * x[j])
                    + t.g * ((x[i] * y[j] + y[i] * x[j]) + t.dt * (y[i] * y[j]));
                k += 1;
            }
        }
        let na = wa.len();
        let rg = -(beta * delta);
        for k in 0..wv.len() {
            let d_k = direct * self.psi[k];
            let rg_k = rg * self.gtd[k];
            wv[k] += (1.0 - phi) * d_k + phi * rg_k;
            self.dw_d[na + k] = d_k;
            self.dw_rg[na + k] = rg_k;
        }
    }

    /// Update 13 at `zn` = (xn, un), residual form: A(zn) <-omega- A(zn) - A_ref(xn)
    /// descends (1 - phi_mix) along phi(zn) and phi_mix along phi(zg(xn)), the gradient of
    /// A_ref(xn)^2 / 2.
    pub fn normalize(
        &mut self,
        gr: &mut Greedy,
        wa: &mut [f64],
        zn: &[f64],
        zg: &mut [f64],
        omega: f64,
    ) {
        let n = gr.n;
        zg[..n].copy_from_slice(&zn[..n]);
        gr.action(wa, zg);
        let step = -omega * quadratic(wa, zg);
        features(zn, &mut self.fz);
        features(zg, &mut self.fg);
        let phi = self.phi;
        for k in 0..wa.len() {
            wa[k] += step * ((1.0 - phi) * self.fz[k] + phi * self.fg[k]);
        }
    }

    /// `count` normalizing updates 13 (residual form), each at a state and an action
    /// uniform in [-1, 1] drawn as the parent's `normalize_drawn` draws them.
    #[allow(clippy::too_many_arguments)]
    pub fn normalize_drawn(
        &mut self,
        gr: &mut Greedy,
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
            self.normalize(gr, wa, zn, zg, omega);
        }
    }

    /// Eq. 7, residual form: `z` = (x, u), `zg` scratch, `x_next` = x', `r` = R_dt.
    #[allow(clippy::too_many_arguments)]
    pub fn q(
        &mut self,
        gr: &mut Greedy,
        wa: &mut [f64],
        z: &[f64],
        zg: &mut [f64],
        x_next: &[f64],
        r: f64,
        g: f64,
        alpha: f64,
    ) {
        let delta = super::q_delta(gr, wa, z, zg, x_next, r, g);
        features(z, &mut self.fz);
        features(zg, &mut self.fg);
        for v in self.fg.iter_mut() {
            *v *= g;
        }
        self.mix_a(wa, alpha * delta, self.phi);
    }

    /// Advantage learning's update (module docs) with `method`: the direct one is the
    /// parent's gradient step along phi(z). `z` = (x, u), `zg` = (x, u*(x)) at the weights
    /// before the update on entry (scratch after), `x_next` = x', `r` = R_dt, `kdt` = k dt.
    #[allow(clippy::too_many_arguments)]
    pub fn advantage_learning(
        &mut self,
        gr: &mut Greedy,
        wa: &mut [f64],
        z: &[f64],
        zg: &mut [f64],
        x_next: &[f64],
        r: f64,
        g: f64,
        kdt: f64,
        alpha: f64,
        direct: bool,
    ) {
        let n = gr.n;
        let amax = quadratic(wa, zg);
        if !direct {
            features(zg, &mut self.fg);
        }
        zg[..n].copy_from_slice(x_next);
        gr.action(wa, zg);
        let amax_next = quadratic(wa, zg);
        let target = amax + (r + g * amax_next - amax) / kdt;
        let delta = target - quadratic(wa, z);
        if direct {
            add_gradient(wa, z, alpha * delta);
            return;
        }
        features(zg, &mut self.fn_);
        features(z, &mut self.fz);
        // grad_wa target = (1 - 1/kdt) phi(zg(x)) + (g/kdt) phi(zg(x')).
        let (cx, cn) = (1.0 - 1.0 / kdt, g / kdt);
        for k in 0..self.fg.len() {
            self.fg[k] = cx * self.fg[k] + cn * self.fn_[k];
        }
        self.mix_a(wa, alpha * delta, self.phi);
    }
}

/// The traces of every system (phi = "auto"; nothing otherwise): each system's phi_mix
/// from them before its step, their next values after it, committed with the step.
pub(super) struct Traces {
    method: Method,
    /// Weights per system (A's, then V's).
    len: usize,
    /// One system's next t_d, then t_rg.
    new: Vec<f64>,
}

impl Traces {
    pub fn new(method: Method, len: usize) -> Self {
        let auto = method.is_auto();
        Self {
            method,
            len,
            new: vec![0.0; if auto { 2 * len } else { 0 }],
        }
    }

    fn auto(&self) -> Option<f64> {
        match self.method {
            Method::Residual(Phi::Auto { trace, .. }) => Some(trace),
            _ => None,
        }
    }

    /// Sets system `i`'s phi_mix for its next step into `rs`.
    pub fn set_phi(&self, rs: &mut Step, i: usize, t_d: &[f64], t_rg: &[f64]) {
        let l = self.len;
        if self.auto().is_some() {
            rs.set_phi(
                self.method,
                &t_d[i * l..(i + 1) * l],
                &t_rg[i * l..(i + 1) * l],
            );
        } else {
            rs.set_phi(self.method, &[], &[]);
        }
    }

    /// System `i`'s traces after the step `rs` made, kept until [`Self::commit`]; whether
    /// they are admissible (`within`).
    pub fn next(
        &mut self,
        rs: &Step,
        i: usize,
        t_d: &[f64],
        t_rg: &[f64],
        within: impl Fn(&[f64]) -> bool,
    ) -> bool {
        let Some(trace) = self.auto() else {
            return true;
        };
        let l = self.len;
        let r = i * l..(i + 1) * l;
        rs.traces(trace, &t_d[r.clone()], &t_rg[r], &mut self.new);
        within(&self.new)
    }

    /// Stores system `i`'s traces of [`Self::next`] and the step's phi_mix.
    pub fn commit(&self, rs: &Step, i: usize, t_d: &mut [f64], t_rg: &mut [f64], phi: &mut [f64]) {
        if self.auto().is_none() {
            return;
        }
        let l = self.len;
        t_d[i * l..(i + 1) * l].copy_from_slice(&self.new[..l]);
        t_rg[i * l..(i + 1) * l].copy_from_slice(&self.new[l..]);
        phi[i] = rs.phi;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn auto_phi_is_the_smallest_phi_that_does_not_climb_plus_mu() {
        // Zero traces: phi0 = 0.
        assert_eq!(auto_phi(0.1, &[0.0; 3], &[0.0; 3]), 0.1);
        // The direct change descends (a >= 0): phi0 = 0.
        assert_eq!(auto_phi(0.0, &[1.0, 0.0], &[1.0, 1.0]), 0.0);
        // a = -1, b = 1: phi0 = 1/2, and (1 - phi) t_d + phi t_rg is orthogonal to t_rg.
        let (t_d, t_rg) = ([-1.0, 0.0], [1.0, 0.0]);
        let phi = auto_phi(0.0, &t_d, &t_rg);
        assert_eq!(phi, 0.5);
        let mixed: Vec<f64> = (0..2)
            .map(|k| (1.0 - phi) * t_d[k] + phi * t_rg[k])
            .collect();
        assert_eq!(dot0(&mixed, &t_rg), 0.0);
        assert_eq!(auto_phi(0.7, &t_d, &t_rg), 1.0);
    }

    #[test]
    fn checks_name_the_argument() {
        let name = |m: Method| m.check().unwrap_err().name;
        assert_eq!(name(Method::Residual(Phi::Fixed(1.5))), "phi");
        assert_eq!(name(Method::Residual(Phi::Fixed(f64::NAN))), "phi");
        let auto = |mu, trace| Method::Residual(Phi::Auto { mu, trace });
        assert_eq!(name(auto(-0.1, 0.5)), "mu");
        assert_eq!(name(auto(0.1, 0.0)), "trace");
        assert_eq!(name(auto(0.1, f64::NAN)), "trace");
        assert!(auto(1.0, 1.0).check().is_ok());
        assert!(Method::Residual(Phi::Fixed(0.0)).check().is_ok());
    }
}
