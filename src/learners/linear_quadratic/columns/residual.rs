//! The column kernel of Baird's residual methods (1995) and of advantage learning: the
//! arithmetic of the scalar loop's `super::super::residual::Step`, system by system and
//! bit for bit, laid out as the direct kernel of the parent module lays out the paper's
//! updates (systems in columns, sizes as const parameters, phases without data-dependent
//! branches, the new weights committed only when finite).
//!
//! What a step adds to the direct kernel's: the step's phi_mix (fixed, 1 for the residual
//! gradient, or with phi = "auto" from the system's traces, [`auto_phi`]); the features
//! phi(z) and those of the greedy points, and the mixed changes; for advantage updating the
//! direct A step's weights, at which update 12's direct change is taken (the greedy action
//! recomputed there), and the gradient of the temporal difference with respect to V's
//! weights; with phi = "auto" the traces' next values, committed with the weights (a trace
//! that is not finite freezes the system, as in the scalar loop).
//!
//! Every expression is written as the scalar code writes it (the same operations in the same
//! order: `step * (fz - phi fg)`, not `step fz - step phi fg`), and sums start where its
//! sums start, for the bit-identity the parent module's docs explain.

use super::{
    Block, Consts, Generator, draw, frozen_mask, greedy, join, lanes, load, quadratic, store,
};
use crate::learners::linear_quadratic::N_STREAMS;
use crate::rng::{lanes::BLOCK, lanes::Col};

/// Which update a residual kernel makes.
pub(super) const ADVANTAGE_UPDATING: u8 = 0;
pub(super) const Q_LEARNING: u8 = 1;
pub(super) const ADVANTAGE_LEARNING: u8 = 2;

/// The traces of one block of systems in columns (phi = "auto"; T = 0 otherwise): t_d and
/// t_rg (A's weights, then V's), and each system's phi_mix of its last step.
pub(crate) struct Traces<const T: usize> {
    pub(super) td: [Col<f64>; T],
    pub(super) trg: [Col<f64>; T],
    pub(super) phi: Col<f64>,
}

impl<const T: usize> Traces<T> {
    pub(super) fn new() -> Self {
        Self {
            td: [Col::splat(0.0); T],
            trg: [Col::splat(0.0); T],
            phi: Col::splat(0.0),
        }
    }

    /// Systems `range` of the traces `td`, `trg` (T per system) and `phi` (one per system);
    /// the padding copies the last system (its values are never stored).
    pub(super) fn load(
        &mut self,
        (td, trg, phi): (&[f64], &[f64], &[f64]),
        range: std::ops::Range<usize>,
        lanes: usize,
    ) {
        if T == 0 {
            return;
        }
        for j in 0..lanes {
            let i = range.start + j.min(range.len() - 1);
            for k in 0..T {
                self.td[k][j] = td[i * T + k];
                self.trg[k][j] = trg[i * T + k];
            }
            self.phi[j] = phi[i];
        }
    }

    /// The block's first `len` systems back into `td`, `trg` and `phi` from system `start`.
    pub(super) fn store(
        &self,
        (td, trg, phi): (&mut [f64], &mut [f64], &mut [f64]),
        start: usize,
        len: usize,
    ) {
        if T == 0 {
            return;
        }
        for j in 0..len {
            let i = start + j;
            for k in 0..T {
                td[i * T + k] = self.td[k][j];
                trg[i * T + k] = self.trg[k][j];
            }
            phi[i] = self.phi[j];
        }
    }
}

/// a . b summed in order from 0.0 (`residual::dot0`).
#[inline(always)]
fn dot0<const T: usize>(a: &[f64; T], b: &[f64; T]) -> f64 {
    let mut s = 0.0;
    for k in 0..T {
        s += a[k] * b[k];
    }
    s
}

/// phi_mix from one system's traces (`residual::auto_phi`).
#[inline(always)]
fn auto_phi<const T: usize>(mu: f64, td: &[f64; T], trg: &[f64; T]) -> f64 {
    let a = dot0(td, trg);
    let b = dot0(trg, trg);
    let phi0 = if a >= 0.0 { 0.0 } else { a / (a - b) };
    (phi0 + mu).min(1.0)
}

/// The features (z_i z_j)_{i<=j} (`residual::features`).
#[inline(always)]
fn features<const K: usize, const NW: usize>(z: &[f64; K]) -> [f64; NW] {
    let mut out = [0.0; NW];
    let mut k = 0;
    for i in 0..K {
        for zj in &z[i..] {
            out[k] = z[i] * zj;
            k += 1;
        }
    }
    out
}

/// w + step (z_i z_j)_{i<=j} rounded as `super::add_gradient` rounds it, (step z_i) z_j,
/// written as one expression per weight like the mixed updates.
#[inline(always)]
fn gradient_step<const K: usize, const NW: usize>(
    w: &[f64; NW],
    z: &[f64; K],
    step: f64,
) -> [f64; NW] {
    let (mut left, mut right) = ([0.0; NW], [0.0; NW]);
    let mut k = 0;
    for i in 0..K {
        for zj in &z[i..] {
            left[k] = z[i];
            right[k] = *zj;
            k += 1;
        }
    }
    std::array::from_fn(|k| w[k] + (step * left[k]) * right[k])
}

/// The scaled transition y = a x + b u (advantage updating) or x' = Ad x + Bd u, as the
/// scalar loop's `dot`s (sums from the first product).
#[inline(always)]
fn transition<const N: usize, const M: usize, const P: usize>(
    c: &Consts<N, M, P>,
    x: &[f64; N],
    u: &[f64; M],
) -> [f64; N] {
    std::array::from_fn(|k| {
        let ax = (1..N).fold(c.a[k][0] * x[0], |acc, i| acc + c.a[k][i] * x[i]);
        let bu = (1..M).fold(c.b[k][0] * u[0], |acc, i| acc + c.b[k][i] * u[i]);
        ax + bu
    })
}

/// Scratch columns of one time step.
struct Scratch<const N: usize, const M: usize, const NA: usize, const NV: usize, const T: usize> {
    x: [Col<f64>; N],
    /// The exploratory action and the coin (all ones when the system explores).
    ue: [Col<f64>; M],
    explores: Col<u64>,
    y: [Col<f64>; N],
    aref_old: Col<f64>,
    delta: Col<f64>,
    phi: Col<f64>,
    /// Advantage updating: A's weights after the direct A step.
    wd: [Col<f64>; NA],
    /// The new weights and traces, committed at the end of the step if all are finite.
    na: [Col<f64>; NA],
    nv: [Col<f64>; NV],
    td: [Col<f64>; T],
    trg: [Col<f64>; T],
}

/// Runs `steps` time steps of one block with the residual method or advantage learning
/// (`ALG`; `MIX` false only for advantage learning's direct update; T > 0 with phi =
/// "auto") and, with `errors`, writes each system's ||K_hat - K|| after the last into it.
#[inline(always)]
#[allow(clippy::needless_range_loop, clippy::too_many_arguments)]
pub(super) fn run_body<
    const N: usize,
    const M: usize,
    const P: usize,
    const NA: usize,
    const NV: usize,
    const T: usize,
    const ALG: u8,
    const MIX: bool,
    const BOX: bool,
>(
    c: &Consts<N, M, P>,
    b: &mut Block<NA, NV>,
    t: &mut Traces<T>,
    streams: &mut [[Generator; N_STREAMS]],
    steps: u64,
    noise_std: f64,
    errors: Option<&mut [f64; BLOCK]>,
) {
    let au = ALG == ADVANTAGE_UPDATING;
    let auto = T > 0;
    let z = Col::splat(0.0);
    let mut s = Scratch::<N, M, NA, NV, T> {
        x: [z; N],
        ue: [z; M],
        explores: Col::splat(0),
        y: [z; N],
        aref_old: z,
        delta: z,
        phi: Col::splat(c.phi),
        wd: [z; NA],
        na: [z; NA],
        nv: [z; NV],
        td: [z; T],
        trg: [z; T],
    };
    let lanes = b.lanes.min(BLOCK);
    // The traces' rates, as `residual::Step::traces` computes them.
    let (keep, take) = (1.0 - c.trace, c.trace);
    for _ in 0..steps {
        super::draw_noise(b, streams, noise_std, au, c.dt);
        // (0) The step's phi_mix, from the traces so far.
        if auto {
            for j in 0..lanes {
                s.phi[j] = auto_phi(c.mu, &load(&t.td, j), &load(&t.trg, j));
            }
        }
        // (1) The protocol's draws, in a loop of their own: the generator's integer work
        // (which AVX2 vectorizes poorly) would otherwise keep the update's arithmetic from
        // vectorizing.
        for j in 0..lanes {
            let frozen = b.frozen[j] != 0;
            let mut st = b.gp.get(j);
            let x: [f64; N] = draw(&mut st);
            let explores = lanes::unit(lanes::next(&mut st)) < c.explore;
            let u_explore: [f64; M] = draw(&mut st);
            b.gp.set_unless(j, frozen, st);
            store(&mut s.x, j, x);
            store(&mut s.ue, j, u_explore);
            s.explores[j] = frozen_mask(explores);
        }
        // (2) The greedy action and the main update of A's weights.
        for j in 0..lanes {
            let (x, u_explore) = (load(&s.x, j), load(&s.ue, j));
            let explores = s.explores[j] != 0;
            let w = load(&b.wa, j);
            let ug = greedy::<N, M, NA, BOX>(&w, &x);
            let u: [f64; M] = std::array::from_fn(|k| if explores { u_explore[k] } else { ug[k] });
            let zu: [f64; P] = join(&x, &u);
            let zg: [f64; P] = join(&x, &ug);
            let noise = b.noise[j];
            let phi = s.phi[j];
            // The step and the features of the estimate and of the target's gradient.
            let (step, fz, fg): (f64, [f64; NA], [f64; NA]) = if au {
                let aref_old = quadratic(&w, &zg);
                s.aref_old[j] = aref_old;
                let y = transition(c, &x, &u);
                // -z'(W/dt)z as `super::super::quadratic_full`.
                let mut zwz = 0.0;
                for i in 0..P {
                    let row = (1..P).fold(c.w[i][0] * zu[0], |acc, l| acc + c.w[i][l] * zu[l]);
                    zwz = if i == 0 {
                        zu[i] * row
                    } else {
                        zwz + zu[i] * row
                    };
                }
                let reward_rate = -zwz;
                let wv = load(&b.wv, j);
                let vx = quadratic(&wv, &x);
                let mut cross = 0.0;
                let mut k = 0;
                for i in 0..N {
                    for l in i..N {
                        cross += wv[k] * (x[i] * y[l] + y[i] * x[l]);
                        k += 1;
                    }
                }
                let td = reward_rate - c.d * vx + c.g * (cross + c.dt * quadratic(&wv, &y)) + noise;
                let delta = aref_old + td - quadratic(&w, &zu);
                s.delta[j] = delta;
                store(&mut s.y, j, y);
                (c.alpha * delta, features(&zu), features(&zg))
            } else {
                let xn = transition(c, &x, &u);
                // `LinearQuadratic::reward`: -dt z'(W/dt)z, its sums from 0.0.
                let mut sum = 0.0;
                for i in 0..P {
                    let mut row = 0.0;
                    for l in 0..P {
                        row += c.w[i][l] * zu[l];
                    }
                    sum += zu[i] * row;
                }
                let r = -c.dt * sum + noise;
                let un = greedy::<N, M, NA, BOX>(&w, &xn);
                let zn: [f64; P] = join(&xn, &un);
                if ALG == Q_LEARNING {
                    let delta = r + c.g * quadratic(&w, &zn) - quadratic(&w, &zu);
                    let fg: [f64; NA] = features(&zn);
                    (c.alpha * delta, features(&zu), fg.map(|v| v * c.g))
                } else {
                    let amax = quadratic(&w, &zg);
                    let amax_next = quadratic(&w, &zn);
                    let target = amax + (r + c.g * amax_next - amax) / c.kdt;
                    let delta = target - quadratic(&w, &zu);
                    if !MIX {
                        // The direct update: no features (below).
                        (c.alpha * delta, [0.0; NA], [0.0; NA])
                    } else {
                        // grad_wa target = (1 - 1/kdt) phi(zg(x)) + (g/kdt) phi(zg(x')).
                        let (fx, fnx): ([f64; NA], [f64; NA]) = (features(&zg), features(&zn));
                        let (cx, cn) = (1.0 - 1.0 / c.kdt, c.g / c.kdt);
                        let fg = std::array::from_fn(|k| cx * fx[k] + cn * fnx[k]);
                        (c.alpha * delta, features(&zu), fg)
                    }
                }
            };
            if au {
                store(&mut s.wd, j, std::array::from_fn(|k| w[k] + step * fz[k]));
            }
            let na = if ALG == ADVANTAGE_LEARNING && !MIX {
                // Advantage learning's direct update: the parent's gradient step along phi(z)
                // (a branch per system would keep the loop from vectorizing).
                gradient_step(&w, &zu, step)
            } else {
                std::array::from_fn(|k| w[k] + step * (fz[k] - phi * fg[k]))
            };
            store(&mut s.na, j, na);
            if auto {
                let (td, trg) = (load(&t.td, j), load(&t.trg, j));
                for k in 0..NA {
                    s.td[k][j] = keep * td[k] + take * (step * fz[k]);
                    s.trg[k][j] = keep * trg[k] + take * (step * (fz[k] - fg[k]));
                }
            }
        }
        if au {
            // (3) The value update: (1 - phi) update 12's direct change, at the direct A
            // step's maximum, plus phi the residual gradient's -beta delta grad_wv td.
            for j in 0..lanes {
                let wd = load(&s.wd, j);
                let (x, y) = (load(&s.x, j), load(&s.y, j));
                let ug = greedy::<N, M, NA, BOX>(&wd, &x);
                let aref_direct = quadratic(&wd, &join::<N, M, P>(&x, &ug));
                let direct = c.beta * (aref_direct - s.aref_old[j]) / c.alpha;
                let psi: [f64; NV] = features(&x);
                let mut gtd = [0.0; NV];
                let mut k = 0;
                for i in 0..N {
                    for l in i..N {
                        gtd[k] = -c.d * (x[i] * x[l])
                            + c.g * ((x[i] * y[l] + y[i] * x[l]) + c.dt * (y[i] * y[l]));
                        k += 1;
                    }
                }
                let rg = -(c.beta * s.delta[j]);
                let phi = s.phi[j];
                let wv = load(&b.wv, j);
                let mut nv = [0.0; NV];
                for k in 0..NV {
                    let (d_k, rg_k) = (direct * psi[k], rg * gtd[k]);
                    nv[k] = wv[k] + ((1.0 - phi) * d_k + phi * rg_k);
                    if auto {
                        s.td[NA + k][j] = keep * t.td[NA + k][j] + take * d_k;
                        s.trg[NA + k][j] = keep * t.trg[NA + k][j] + take * rg_k;
                    }
                }
                store(&mut s.nv, j, nv);
            }
            // (4) The normalizing updates 13, mixed.
            for _ in 0..c.norms {
                for j in 0..lanes {
                    let frozen = b.frozen[j] != 0;
                    let mut st = b.gn.get(j);
                    let zn: [f64; P] = draw(&mut st);
                    b.gn.set_unless(j, frozen, st);
                    let w = load(&s.na, j);
                    let xn: [f64; N] = std::array::from_fn(|i| zn[i]);
                    let ug = greedy::<N, M, NA, BOX>(&w, &xn);
                    let zg = join::<N, M, P>(&xn, &ug);
                    let step = -c.omega * quadratic(&w, &zg);
                    let (fz, fg): ([f64; NA], [f64; NA]) = (features(&zn), features(&zg));
                    let phi = s.phi[j];
                    let w: [f64; NA] =
                        std::array::from_fn(|k| w[k] + step * ((1.0 - phi) * fz[k] + phi * fg[k]));
                    store(&mut s.na, j, w);
                }
            }
        }
        // (5) The divergence check: commit the new weights and traces if all are finite,
        // else keep the old ones and freeze the system.
        for j in 0..lanes {
            let (na, nv) = (load(&s.na, j), load(&s.nv, j));
            let (td, trg) = (load(&s.td, j), load(&s.trg, j));
            let finite = na
                .iter()
                .chain(&nv)
                .chain(&td)
                .chain(&trg)
                .all(|v| v.abs() <= f64::MAX);
            let kept = b.frozen[j] != 0 || !finite;
            for k in 0..NA {
                b.wa[k][j] = if kept { b.wa[k][j] } else { na[k] };
            }
            for k in 0..NV {
                b.wv[k][j] = if kept { b.wv[k][j] } else { nv[k] };
            }
            for k in 0..T {
                t.td[k][j] = if kept { t.td[k][j] } else { td[k] };
                t.trg[k][j] = if kept { t.trg[k][j] } else { trg[k] };
            }
            if auto {
                t.phi[j] = if kept { t.phi[j] } else { s.phi[j] };
            }
            b.frozen[j] = frozen_mask(kept);
        }
    }
    super::write_errors(c, b, errors);
}

lanes::multiversion!(
    run,
    run_body,
    [
        const N: usize,
        const M: usize,
        const P: usize,
        const NA: usize,
        const NV: usize,
        const T: usize,
        const ALG: u8,
        const MIX: bool,
        const BOX: bool,
    ],
    (
        c: &Consts<N, M, P>,
        b: &mut Block<NA, NV>,
        t: &mut Traces<T>,
        streams: &mut [[Generator; N_STREAMS]],
        steps: u64,
        noise_std: f64,
        errors: Option<&mut [f64; BLOCK]>,
    )
);
