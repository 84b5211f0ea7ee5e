//! The column kernel of [`Learners::learn`] for small systems (n <= 4 states,
//! m <= 2 actions, [`supported`]): the same numbers as the scalar loop of
//! `Learners::learn` (and, for the paper's direct updates, as its frozen copy, the test
//! oracle `tests::reference`), bit for bit, ten to twenty times faster. The paper's direct
//! updates run in [`run`]; Baird's residual methods and advantage learning in
//! `residual::run`, laid out alike, with the traces of phi = "auto" in columns too.
//!
//! What makes it fast, as in the 1-D kernels (`crate::learners::paper::advantage`):
//! - the sizes are const parameters, so every loop over states, actions and weights unrolls
//!   and the weights of a system live in registers;
//! - the greedy action's m x m solve is written out for m = 1 and m = 2: the same
//!   operations, in the same order, as the Gaussian elimination with partial pivoting of
//!   the scalar kernel for those sizes (the pivot choice and the skipped zero factor become
//!   selects);
//! - systems are laid out in columns (blocks of [`BLOCK`] systems, a weight or generator
//!   word per column, [`Words`]), and each phase of a time step is a loop over the block
//!   without data-dependent branches, which the compiler vectorizes across systems: LANES
//!   systems per instruction;
//! - the updated weights go to temporaries and are committed only when finite, instead of
//!   saving every system's weights before every step to undo a divergence.
//!
//! Bit-identity rests on doing each system's arithmetic exactly as the scalar kernel does:
//! the same correctly rounded IEEE operations in the same order (Rust never contracts
//! a * b + c into a fused multiply-add, and this code asks for none), the same draws from
//! the same streams. Sums that the scalar kernel starts at 0.0 start at 0.0 here too (0.0 + x
//! is not x when x = -0.0); its `Iterator::sum`s start at -0.0, which is the identity, so
//! they are written as plain chains of additions. Frozen systems and the padding of a
//! partial block compute too, but neither their weights nor their generators change.

use super::{Algorithm, Learners, Method, Phi, STREAM_NOISE, STREAM_NORMALIZE, STREAM_PROTOCOL};
use crate::learners::Reading;
use crate::learners::batch::Split;
use crate::learners::stopping::Stop;
use crate::learners::threads::{Threads, each_block, groups, lockstep, on_threads};
use crate::rng::lanes::{self, BLOCK, Col, LANES, Words, frozen_mask};
use crate::rng::{self, Generator};

/// The per-run constants of the kernel, as fixed-size arrays.
pub(crate) struct Consts<const N: usize, const M: usize, const P: usize> {
    /// The scaled transition y = a x + b u (advantage updating) or the exact x' = Ad x + Bd u
    /// (Q-learning), row by row.
    a: [[f64; N]; N],
    b: [[f64; M]; N],
    /// W/dt, row by row.
    w: [[f64; P]; P],
    /// The optimal gain K, row by row (the criterion).
    k: [[f64; N]; M],
    dt: f64,
    g: f64,
    d: f64,
    alpha: f64,
    beta: f64,
    omega: f64,
    explore: f64,
    norms: usize,
    /// The residual methods' (`residual`): k dt (advantage learning), the fixed phi_mix
    /// (1 for the residual gradient), and with phi = "auto" mu and the traces' rate.
    kdt: f64,
    phi: f64,
    mu: f64,
    trace: f64,
}

/// One block of systems in columns: system j's weight k in `wa[k][j]`.
pub(crate) struct Block<const NA: usize, const NV: usize> {
    wa: [Col<f64>; NA],
    wv: [Col<f64>; NV],
    frozen: Col<u64>,
    gp: Words,
    gn: Words,
    /// The step's noise term per system: what the scalar kernel adds to the temporal
    /// difference (noise / dt, or noise at dt = 0) or to Q-learning's reward (noise); 0.0
    /// without noise, as there.
    noise: Col<f64>,
    /// The block's systems, and that number rounded up to whole vectors.
    len: usize,
    lanes: usize,
}

/// The index of weight (i, j), i <= j, in the upper triangle of a p x p matrix.
#[inline(always)]
const fn at(p: usize, i: usize, j: usize) -> usize {
    i * p + j - i * (i + 1) / 2
}

/// Sum_{i<=j} w_ij z_i z_j, as `super::quadratic`.
#[inline(always)]
fn quadratic<const K: usize, const NW: usize>(w: &[f64; NW], z: &[f64; K]) -> f64 {
    let mut k = 0;
    let mut sum = 0.0;
    for i in 0..K {
        let mut row = 0.0;
        for zj in &z[i..] {
            row += w[k] * zj;
            k += 1;
        }
        sum += z[i] * row;
    }
    sum
}

/// w + step (z_i z_j)_{i<=j}, as `super::add_gradient`.
#[inline(always)]
fn add_gradient<const K: usize, const NW: usize>(w: &mut [f64; NW], z: &[f64; K], step: f64) {
    let mut k = 0;
    for i in 0..K {
        let s = step * z[i];
        for zj in &z[i..] {
            w[k] += s * zj;
            k += 1;
        }
    }
}

/// (x, u) as one vector.
#[inline(always)]
fn join<const N: usize, const M: usize, const P: usize>(x: &[f64; N], u: &[f64; M]) -> [f64; P] {
    std::array::from_fn(|i| if i < N { x[i] } else { u[i - N] })
}

/// Solves the 2 x 2 system a X = b (C right-hand sides) as the scalar kernel's Gaussian
/// elimination with partial pivoting does for m = 2: the row swap when |a10| > |a00|, the
/// elimination skipped when its factor is zero, then back substitution.
#[inline(always)]
fn solve2<const C: usize>(a: [[f64; 2]; 2], b: [[f64; C]; 2]) -> [[f64; C]; 2] {
    let swap = a[1][0].abs() > a[0][0].abs();
    let (r0, r1) = if swap { (a[1], a[0]) } else { (a[0], a[1]) };
    let (b0, b1) = if swap { (b[1], b[0]) } else { (b[0], b[1]) };
    let f = r1[0] / r0[0];
    let eliminate = f != 0.0;
    let a11 = if eliminate { r1[1] - f * r0[1] } else { r1[1] };
    let mut out = [[0.0; C]; 2];
    for k in 0..C {
        let v1 = if eliminate { b1[k] - f * b0[k] } else { b1[k] };
        out[1][k] = v1 / a11;
        out[0][k] = (b0[k] - r0[1] * out[1][k]) / r0[0];
    }
    out
}

/// Wa_uu (m = 1 or 2) as the scalar kernel loads it: w on the diagonal, w / 2 off it.
#[inline(always)]
fn uu<const N: usize, const M: usize, const NA: usize>(w: &[f64; NA]) -> [[f64; 2]; 2] {
    let p = N + M;
    if M == 1 {
        [[w[at(p, N, N)], 0.0], [0.0, 0.0]]
    } else {
        let off = 0.5 * w[at(p, N, N + 1)];
        [[w[at(p, N, N)], off], [off, w[at(p, N + 1, N + 1)]]]
    }
}

/// The greedy action at x (`super::Greedy::action`): the clipped vertex
/// clip(-Wa_uu^-1 Wa_ux x), or with BOX (m = 1) the maximum over [-1, 1].
#[inline(always)]
fn greedy<const N: usize, const M: usize, const NA: usize, const BOX: bool>(
    w: &[f64; NA],
    x: &[f64; N],
) -> [f64; M] {
    let p = N + M;
    // Wa_ux x, accumulated from 0.0 over the states in order.
    let mut rhs = [0.0; M];
    for (i, &xi) in x.iter().enumerate() {
        for (k, r) in rhs.iter_mut().enumerate() {
            *r += 0.5 * w[at(p, i, N + k)] * xi;
        }
    }
    let a = uu::<N, M, NA>(w);
    let mut u = [0.0; M];
    if M == 1 {
        if BOX {
            let (c1, c2) = (2.0 * rhs[0], a[0][0]);
            let value = |u: f64| u * (c1 + c2 * u);
            let mut best = if value(1.0) >= value(-1.0) { 1.0 } else { -1.0 };
            let vertex = -c1 / (2.0 * c2);
            if c2 < 0.0 && vertex.abs() <= 1.0 && value(vertex) >= value(best) {
                best = vertex;
            }
            u[0] = best;
        } else {
            u[0] = super::clip_action(-(rhs[0] / a[0][0]));
        }
    } else {
        let v = solve2::<1>(a, [[rhs[0]], [rhs[1 % M]]]);
        for k in 0..M {
            u[k] = super::clip_action(-v[k][0]);
        }
    }
    u
}

/// ||K_hat - K||_F of one system, +inf when undefined (`Learners::gain_error`).
#[inline(always)]
fn gain_error<const N: usize, const M: usize, const NA: usize>(
    w: &[f64; NA],
    k: &[[f64; N]; M],
) -> f64 {
    let p = N + M;
    let a = uu::<N, M, NA>(w);
    // Wa_ux, row by row.
    let b: [[f64; N]; M] =
        std::array::from_fn(|r| std::array::from_fn(|i| 0.5 * w[at(p, i, N + r)]));
    let gain: [[f64; N]; M] = if M == 1 {
        std::array::from_fn(|r| std::array::from_fn(|i| b[r][i] / a[0][0]))
    } else {
        let x = solve2::<N>(a, [b[0], b[1 % M]]);
        std::array::from_fn(|r| x[r])
    };
    let mut sum = 0.0;
    for r in 0..M {
        for i in 0..N {
            let d = gain[r][i] - k[r][i];
            // The scalar kernel's `sum` starts at -0.0, so its first addition is exact.
            sum = if r == 0 && i == 0 { d * d } else { sum + d * d };
        }
    }
    let e = sum.sqrt();
    if e.is_nan() { f64::INFINITY } else { e }
}

/// A system's state draws and coin (`explore`) and exploratory action from its protocol
/// generator state `st`, as `rng::uniform(g, -1.0, 1.0)` and `rng::unit(g) < explore`.
#[inline(always)]
fn draw<const K: usize>(st: &mut [u64; 4]) -> [f64; K] {
    std::array::from_fn(|_| -1.0 + 2.0 * lanes::unit(lanes::next(st)))
}

/// Scratch columns of one time step.
struct Scratch<const N: usize, const NA: usize, const NV: usize> {
    x: [Col<f64>; N],
    aref_old: Col<f64>,
    /// The new weights, committed at the end of the step if finite.
    na: [Col<f64>; NA],
    nv: [Col<f64>; NV],
}

#[inline(always)]
fn load<const K: usize>(c: &[Col<f64>; K], j: usize) -> [f64; K] {
    std::array::from_fn(|k| c[k][j])
}

#[inline(always)]
fn store<const K: usize>(c: &mut [Col<f64>; K], j: usize, v: [f64; K]) {
    for (col, v) in c.iter_mut().zip(v) {
        col[j] = v;
    }
}

/// Runs `steps` time steps of one block and, with `errors`, writes each system's
/// ||K_hat - K|| after the last into it (meaningful for the unfrozen systems only).
#[inline(always)]
#[allow(clippy::needless_range_loop)]
fn run_body<
    const N: usize,
    const M: usize,
    const P: usize,
    const NA: usize,
    const NV: usize,
    const AU: bool,
    const BOX: bool,
>(
    c: &Consts<N, M, P>,
    b: &mut Block<NA, NV>,
    streams: &mut [[Generator; super::N_STREAMS]],
    steps: u64,
    noise_std: f64,
    errors: Option<&mut [f64; BLOCK]>,
) {
    let z = Col::splat(0.0);
    let mut s = Scratch::<N, NA, NV> {
        x: [z; N],
        aref_old: z,
        na: [z; NA],
        nv: [z; NV],
    };
    let lanes = b.lanes.min(BLOCK);
    for _ in 0..steps {
        draw_noise(b, streams, noise_std, AU, c.dt);
        // (1) The protocol's draws, the greedy action and the learning update (11 or 7).
        for j in 0..lanes {
            let frozen = b.frozen[j] != 0;
            let mut st = b.gp.get(j);
            let x: [f64; N] = draw(&mut st);
            let explores = lanes::unit(lanes::next(&mut st)) < c.explore;
            let u_explore: [f64; M] = draw(&mut st);
            b.gp.set_unless(j, frozen, st);
            let mut w = load(&b.wa, j);
            let ug = greedy::<N, M, NA, BOX>(&w, &x);
            let u: [f64; M] = std::array::from_fn(|k| if explores { u_explore[k] } else { ug[k] });
            let zu: [f64; P] = join(&x, &u);
            let noise = b.noise[j];
            let delta = if AU {
                let aref_old = quadratic(&w, &join::<N, M, P>(&x, &ug));
                s.aref_old[j] = aref_old;
                // [R + g V(x') - V(x)] / dt in the scaled model (module docs of `super`).
                let y: [f64; N] = std::array::from_fn(|k| {
                    let ax = (1..N).fold(c.a[k][0] * x[0], |acc, i| acc + c.a[k][i] * x[i]);
                    let bu = (1..M).fold(c.b[k][0] * u[0], |acc, i| acc + c.b[k][i] * u[i]);
                    ax + bu
                });
                // -z'(W/dt)z as `super::quadratic_full`.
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
                // `super::bilinear`.
                let mut cross = 0.0;
                let mut k = 0;
                for i in 0..N {
                    for l in i..N {
                        cross += wv[k] * (x[i] * y[l] + y[i] * x[l]);
                        k += 1;
                    }
                }
                let td = reward_rate - c.d * vx + c.g * (cross + c.dt * quadratic(&wv, &y)) + noise;
                aref_old + td - quadratic(&w, &zu)
            } else {
                // Eq. 7: Q(x, u) <- R + g max_u' Q(x', u'), at the greedy u'.
                let y: [f64; N] = std::array::from_fn(|k| {
                    let ax = (1..N).fold(c.a[k][0] * x[0], |acc, i| acc + c.a[k][i] * x[i]);
                    let bu = (1..M).fold(c.b[k][0] * u[0], |acc, i| acc + c.b[k][i] * u[i]);
                    ax + bu
                });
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
                let un = greedy::<N, M, NA, BOX>(&w, &y);
                let target = r + c.g * quadratic(&w, &join::<N, M, P>(&y, &un));
                target - quadratic(&w, &zu)
            };
            add_gradient(&mut w, &zu, c.alpha * delta);
            store(&mut s.na, j, w);
            store(&mut s.x, j, x);
        }
        if AU {
            // (2) The value update 12 at the new weights' maximum.
            for j in 0..lanes {
                let w = load(&s.na, j);
                let x = load(&s.x, j);
                let ug = greedy::<N, M, NA, BOX>(&w, &x);
                let aref_new = quadratic(&w, &join::<N, M, P>(&x, &ug));
                let mut wv = load(&b.wv, j);
                add_gradient(&mut wv, &x, c.beta * (aref_new - s.aref_old[j]) / c.alpha);
                store(&mut s.nv, j, wv);
            }
            // (3) The normalizing updates 13.
            for _ in 0..c.norms {
                for j in 0..lanes {
                    let frozen = b.frozen[j] != 0;
                    let mut st = b.gn.get(j);
                    let zn: [f64; P] = draw(&mut st);
                    b.gn.set_unless(j, frozen, st);
                    let mut w = load(&s.na, j);
                    let xn: [f64; N] = std::array::from_fn(|i| zn[i]);
                    let ug = greedy::<N, M, NA, BOX>(&w, &xn);
                    let aref = quadratic(&w, &join::<N, M, P>(&xn, &ug));
                    add_gradient(&mut w, &zn, -c.omega * aref);
                    store(&mut s.na, j, w);
                }
            }
        }
        // (4) The divergence check: commit the new weights if all are finite, else keep
        // the old ones and freeze the system.
        for j in 0..lanes {
            let (na, nv) = (load(&s.na, j), load(&s.nv, j));
            let finite = na.iter().chain(&nv).all(|v| v.abs() <= f64::MAX);
            let keep = b.frozen[j] != 0 || !finite;
            for k in 0..NA {
                b.wa[k][j] = if keep { b.wa[k][j] } else { na[k] };
            }
            for k in 0..NV {
                b.wv[k][j] = if keep { b.wv[k][j] } else { nv[k] };
            }
            b.frozen[j] = frozen_mask(keep);
        }
    }
    write_errors(c, b, errors);
}

/// The step's reward noise of the block's unfrozen systems, each from its noise stream, as
/// the scalar kernel adds it: to advantage updating's temporal difference at dt > 0 divided
/// by dt (`au`), else as drawn. Nothing without noise (0.0 stays).
#[inline(always)]
fn draw_noise<const NA: usize, const NV: usize>(
    b: &mut Block<NA, NV>,
    streams: &mut [[Generator; super::N_STREAMS]],
    noise_std: f64,
    au: bool,
    dt: f64,
) {
    if noise_std > 0.0 {
        for (j, g) in streams[..b.len].iter_mut().enumerate() {
            if b.frozen[j] == 0 {
                let noise = noise_std * rng::normal(&mut g[STREAM_NOISE]);
                b.noise[j] = if au && dt > 0.0 { noise / dt } else { noise };
            }
        }
    }
}

/// With `errors`, each system's ||K_hat - K|| of the block's weights into it.
#[inline(always)]
fn write_errors<
    const N: usize,
    const M: usize,
    const P: usize,
    const NA: usize,
    const NV: usize,
>(
    c: &Consts<N, M, P>,
    b: &Block<NA, NV>,
    errors: Option<&mut [f64; BLOCK]>,
) {
    if let Some(e) = errors {
        for (j, v) in e.iter_mut().enumerate().take(b.lanes.min(BLOCK)) {
            *v = gain_error::<N, M, NA>(&load(&b.wa, j), &c.k);
        }
    }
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
        const AU: bool,
        const BOX: bool,
    ],
    (
        c: &Consts<N, M, P>,
        b: &mut Block<NA, NV>,
        streams: &mut [[Generator; super::N_STREAMS]],
        steps: u64,
        noise_std: f64,
        errors: Option<&mut [f64; BLOCK]>,
    )
);

/// Whether systems of n states and m actions have a column kernel (the sizes `learn`
/// instantiates).
pub(super) fn supported(n: usize, m: usize) -> bool {
    (1..=4).contains(&n) && (1..=2).contains(&m)
}

/// Runs `learn` through the column kernel when the sizes have one ([`supported`]), else
/// returns None.
pub(super) fn learn(
    l: &mut Learners,
    max_steps: u64,
    tol: Option<f64>,
    threads: Threads,
) -> Option<(u64, Option<Stop>)> {
    let s = &l.config.system;
    macro_rules! sizes {
        ($(($n:literal, $m:literal)),*) => {
            match (s.n_states(), s.n_actions()) {
                $(($n, $m) => Some(by_algorithm::<
                    $n,
                    $m,
                    { $n + $m },
                    { ($n + $m) * ($n + $m + 1) / 2 },
                    { $n * ($n + 1) / 2 },
                    { ($n + $m) * ($n + $m + 1) / 2 + $n * ($n + 1) / 2 },
                >(l, max_steps, tol, threads)),)*
                _ => None,
            }
        };
    }
    sizes!(
        (1, 1),
        (2, 1),
        (3, 1),
        (4, 1),
        (1, 2),
        (2, 2),
        (3, 2),
        (4, 2)
    )
}

/// The kernel of the learner's algorithm, method and reading: the direct `run`, or
/// `residual::run` (T = NA + NV traces with phi = "auto", NTA for advantage updating).
fn by_algorithm<
    const N: usize,
    const M: usize,
    const P: usize,
    const NA: usize,
    const NV: usize,
    const NTA: usize,
>(
    l: &mut Learners,
    max_steps: u64,
    tol: Option<f64>,
    threads: Threads,
) -> (u64, Option<Stop>) {
    use residual::{ADVANTAGE_LEARNING as AL, ADVANTAGE_UPDATING as AU, Q_LEARNING as Q};
    let algorithm = l.config.algorithm;
    let auto = l.config.method.is_auto();
    let direct = l.config.method == Method::Direct;
    let au = algorithm == Algorithm::AdvantageUpdating;
    // The direct kernels take no traces.
    macro_rules! direct {
        ($nv:expr, $au:literal, $box:literal) => {
            learn_sized::<N, M, P, NA, $nv, 0>(
                l,
                max_steps,
                tol,
                threads,
                $au,
                |lv, c, b, _, s, k, n, e| run::<N, M, P, NA, $nv, $au, $box>(lv, c, b, s, k, n, e),
            )
        };
    }
    macro_rules! residual {
        ($nv:expr, $t:expr, $alg:ident, $mix:literal, $box:literal) => {
            learn_sized::<N, M, P, NA, $nv, $t>(
                l,
                max_steps,
                tol,
                threads,
                au,
                |lv, c, b, t, s, k, n, e| {
                    residual::run::<N, M, P, NA, $nv, $t, $alg, $mix, $box>(lv, c, b, t, s, k, n, e)
                },
            )
        };
    }
    macro_rules! kernels {
        ($box:literal) => {
            match (algorithm, direct, auto) {
                (Algorithm::AdvantageUpdating, true, _) => direct!(NV, true, $box),
                (Algorithm::QLearning, true, _) => direct!(0, false, $box),
                (Algorithm::AdvantageUpdating, false, false) => residual!(NV, 0, AU, true, $box),
                (Algorithm::AdvantageUpdating, false, true) => residual!(NV, NTA, AU, true, $box),
                (Algorithm::QLearning, false, false) => residual!(0, 0, Q, true, $box),
                (Algorithm::QLearning, false, true) => residual!(0, NA, Q, true, $box),
                (Algorithm::AdvantageLearning, true, _) => residual!(0, 0, AL, false, $box),
                (Algorithm::AdvantageLearning, false, false) => residual!(0, 0, AL, true, $box),
                (Algorithm::AdvantageLearning, false, true) => residual!(0, NA, AL, true, $box),
            }
        };
    }
    if l.config.maximizer == Reading::Box && M == 1 {
        kernels!(true)
    } else {
        kernels!(false)
    }
}

/// One block's kernel: (level, constants, block, its traces, its systems' streams, steps,
/// noise std, where to write the criterion's terms).
trait Kernel<
    const N: usize,
    const M: usize,
    const P: usize,
    const NA: usize,
    const NV: usize,
    const T: usize,
>:
    Sync
    + Fn(
        lanes::Level,
        &Consts<N, M, P>,
        &mut Block<NA, NV>,
        &mut residual::Traces<T>,
        &mut [[Generator; super::N_STREAMS]],
        u64,
        f64,
        Option<&mut [f64; BLOCK]>,
    )
{
}

impl<
    F,
    const N: usize,
    const M: usize,
    const P: usize,
    const NA: usize,
    const NV: usize,
    const T: usize,
> Kernel<N, M, P, NA, NV, T> for F
where
    F: Sync
        + Fn(
            lanes::Level,
            &Consts<N, M, P>,
            &mut Block<NA, NV>,
            &mut residual::Traces<T>,
            &mut [[Generator; super::N_STREAMS]],
            u64,
            f64,
            Option<&mut [f64; BLOCK]>,
        ),
{
}

/// A column kernel's system-update costs about this many of the 1-D kernel's (5e6 to 2e7
/// updates per second against about 3e8), for [`Threads::count`].
const UPDATE_COST: u64 = 32;

fn learn_sized<
    const N: usize,
    const M: usize,
    const P: usize,
    const NA: usize,
    const NV: usize,
    const T: usize,
>(
    l: &mut Learners,
    max_steps: u64,
    tol: Option<f64>,
    threads: Threads,
    au: bool,
    kernel: impl Kernel<N, M, P, NA, NV, T>,
) -> (u64, Option<Stop>) {
    let c = consts::<N, M, P>(l, au);
    let n_systems = l.config.n_systems;
    let noise_std = l.config.reward_noise_std;
    let level = l.level;
    let per_step = (n_systems as u64).saturating_mul(UPDATE_COST);
    let Some(t) = tol else {
        // Systems are independent: each block runs all its steps at once, in columns only
        // meanwhile (a batch's worth of columns would be a large allocation per call).
        let threads = threads.count(n_systems, per_step.saturating_mul(max_steps));
        on_threads(l.batch.split_mut(), threads, |_, part| {
            each_block(part, |_, mut part| {
                let (mut b, mut tr) = load_block::<NA, NV, T>(&part);
                let streams = &mut *part.streams;
                kernel(
                    level, &c, &mut b, &mut tr, streams, max_steps, noise_std, None,
                );
                store_block(&mut part, &b, &tr);
            })
        });
        l.batch.add_steps(max_steps);
        return (max_steps, None);
    };
    // The criterion is over all systems after each step: every block stays in columns for
    // the whole call and the blocks take turns, one step each, the threads in lockstep
    // (a step's work decides whether threads gain).
    let threads = threads.count(n_systems, per_step);
    let groups = groups(l.batch.split_mut(), threads)
        .into_iter()
        .map(|part| {
            let mut blocks = Vec::with_capacity(part.n_systems().div_ceil(BLOCK));
            let mut rest = part.n_systems();
            let mut start = 0;
            while rest > 0 {
                let len = rest.min(BLOCK);
                blocks.push(load_block_at::<NA, NV, T>(&part, start..start + len));
                (start, rest) = (start + len, rest - len);
            }
            (part.n_systems(), (part, blocks))
        })
        .collect();
    let mut result = (max_steps, None);
    let (groups, run) = lockstep(
        groups,
        max_steps,
        |(part, blocks), terms| {
            let mut errors = [0.0; BLOCK];
            for (i, (b, tr)) in blocks.iter_mut().enumerate() {
                let streams = &mut part.streams[i * BLOCK..i * BLOCK + b.len];
                kernel(level, &c, b, tr, streams, 1, noise_std, Some(&mut errors));
                for (j, &e) in errors[..b.len].iter().enumerate() {
                    terms.set(i * BLOCK + j, (b.frozen[j] == 0).then_some(e));
                }
            }
        },
        |step, terms| {
            // Summed in system order, as the scalar kernel does, whichever thread ran them.
            let (mut sum, mut count, mut any_diverged) = (0.0, 0usize, false);
            for i in 0..n_systems {
                match terms.get(i) {
                    None => any_diverged = true,
                    Some(e) => {
                        sum += e;
                        count += 1;
                    }
                }
            }
            let stop = Stop::after_step(any_diverged, sum, count, t);
            if let Some(why) = stop {
                result = (step + 1, Some(why));
            }
            stop.is_some()
        },
    );
    for (mut part, blocks) in groups {
        for (i, (b, tr)) in blocks.iter().enumerate() {
            store_block_at(&mut part, i * BLOCK, b, tr);
        }
    }
    l.batch.add_steps(run);
    result
}

/// The constants exactly as the scalar kernel computes them.
fn consts<const N: usize, const M: usize, const P: usize>(
    l: &Learners,
    au: bool,
) -> Consts<N, M, P> {
    let s = &*l.config.system;
    let (n, dt) = (N, s.dt());
    let (a, b) = if !au {
        (s.ad().clone(), s.bd().clone())
    } else if dt > 0.0 {
        (
            (s.ad() - nalgebra::DMatrix::identity(n, n)) / dt,
            s.bd() / dt,
        )
    } else {
        (s.a().clone(), s.b().clone())
    };
    let d = if dt > 0.0 {
        -(-dt * -s.gamma().ln()).exp_m1() / dt
    } else {
        -s.gamma().ln()
    };
    let w = s.reward_rate_matrix();
    let k = s.k();
    let cfg = &l.config;
    Consts {
        a: std::array::from_fn(|r| std::array::from_fn(|i| a[(r, i)])),
        b: std::array::from_fn(|r| std::array::from_fn(|i| b[(r, i)])),
        w: std::array::from_fn(|r| std::array::from_fn(|i| w[(r, i)])),
        k: std::array::from_fn(|r| std::array::from_fn(|i| k[(r, i)])),
        dt,
        g: s.step_discount(),
        d,
        alpha: cfg.alpha,
        beta: cfg.beta,
        omega: cfg.omega,
        explore: cfg.explore_prob,
        norms: cfg.normalizations_per_step,
        kdt: cfg.k * dt,
        phi: match cfg.method {
            Method::Residual(Phi::Fixed(phi)) => phi,
            _ => 1.0,
        },
        mu: match cfg.method {
            Method::Residual(Phi::Auto { mu, .. }) => mu,
            _ => 0.0,
        },
        trace: match cfg.method {
            Method::Residual(Phi::Auto { trace, .. }) => trace,
            _ => 0.0,
        },
    }
}

/// A part's systems (at most BLOCK) into columns ([`load_block_at`]).
fn load_block<const NA: usize, const NV: usize, const T: usize>(
    part: &Split<'_, 5>,
) -> (Block<NA, NV>, residual::Traces<T>) {
    load_block_at(part, 0..part.n_systems())
}

/// A part's systems `range` (at most BLOCK) into columns; the padding up to whole vectors
/// copies the last system and is frozen.
fn load_block_at<const NA: usize, const NV: usize, const T: usize>(
    part: &Split<'_, 5>,
    range: std::ops::Range<usize>,
) -> (Block<NA, NV>, residual::Traces<T>) {
    let len = range.len();
    let lanes = len.div_ceil(LANES) * LANES;
    let (wa, wv, diverged) = (&*part.weights[0], &*part.weights[1], &*part.diverged);
    let streams = &part.streams[range.clone()];
    let mut b = Block {
        wa: [Col::splat(0.0); NA],
        wv: [Col::splat(0.0); NV],
        frozen: Col::splat(frozen_mask(true)),
        gp: Words::load(streams, STREAM_PROTOCOL),
        gn: Words::load(streams, STREAM_NORMALIZE),
        noise: Col::splat(0.0),
        len,
        lanes,
    };
    b.gp.pad(len, lanes);
    b.gn.pad(len, lanes);
    for j in 0..lanes {
        let i = range.start + j.min(len - 1);
        for k in 0..NA {
            b.wa[k][j] = wa[i * NA + k];
        }
        for k in 0..NV {
            b.wv[k][j] = wv[i * NV + k];
        }
        b.frozen[j] = frozen_mask(j >= len || diverged[i]);
    }
    let mut traces = residual::Traces::new();
    let all = (&*part.weights[2], &*part.weights[3], &*part.weights[4]);
    traces.load(all, range, lanes);
    (b, traces)
}

/// Stores back what [`load_block`] loaded.
fn store_block<const NA: usize, const NV: usize, const T: usize>(
    part: &mut Split<'_, 5>,
    b: &Block<NA, NV>,
    traces: &residual::Traces<T>,
) {
    store_block_at(part, 0, b, traces);
}

/// Stores back what [`load_block_at`] loaded from systems `start..`.
fn store_block_at<const NA: usize, const NV: usize, const T: usize>(
    part: &mut Split<'_, 5>,
    start: usize,
    b: &Block<NA, NV>,
    traces: &residual::Traces<T>,
) {
    let Split {
        weights: [wa, wv, td, trg, phi],
        diverged,
        streams,
    } = part.reborrow();
    b.gp.store(&mut streams[start..start + b.len], STREAM_PROTOCOL);
    b.gn.store(&mut streams[start..start + b.len], STREAM_NORMALIZE);
    for j in 0..b.len {
        let i = start + j;
        for k in 0..NA {
            wa[i * NA + k] = b.wa[k][j];
        }
        for k in 0..NV {
            wv[i * NV + k] = b.wv[k][j];
        }
        diverged[i] = b.frozen[j] != 0;
    }
    traces.store((td, trg, phi), start, b.len);
}

mod residual;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learners::linear_quadratic::Config;
    use crate::systems::Preset;
    use std::sync::Arc;

    #[test]
    fn supported_names_the_instantiated_sizes_of_every_algorithm_and_method() {
        let auto = Method::Residual(Phi::Auto {
            mu: 0.1,
            trace: 0.01,
        });
        let methods = [
            Method::Direct,
            Method::Residual(Phi::Fixed(0.5)),
            auto,
            Method::ResidualGradient,
        ];
        let algorithms = [
            Algorithm::AdvantageUpdating,
            Algorithm::QLearning,
            Algorithm::AdvantageLearning,
        ];
        for n in 1..=6 {
            for m in 1..=3 {
                let system = Arc::new(
                    Preset::Random {
                        n_states: n,
                        n_actions: m,
                        seed: 1,
                    }
                    .build(0.1, 0.9)
                    .unwrap(),
                );
                for (algorithm, method) in algorithms
                    .iter()
                    .flat_map(|&a| methods.iter().map(move |&m| (a, m)))
                {
                    let mut l = Learners::new(Config {
                        algorithm,
                        n_systems: 3,
                        system: system.clone(),
                        alpha: 0.1,
                        beta: 0.1,
                        omega: 0.1,
                        reward_noise_std: 0.0,
                        explore_prob: 0.5,
                        normalizations_per_step: 1,
                        seed: 0,
                        maximizer: Reading::Linear,
                        method,
                        k: 1.0,
                    })
                    .unwrap();
                    let what = format!("{n} {m} {algorithm:?} {method:?}");
                    assert_eq!(l.has_column_kernel(), supported(n, m), "{what}");
                    assert_eq!(
                        learn(&mut l, 1, None, Threads::ONE).is_some(),
                        supported(n, m),
                        "{what}"
                    );
                }
            }
        }
    }
}
