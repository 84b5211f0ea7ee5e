//! The scalar kernel of `Learners::learn` as it was before the column kernels, kept
//! verbatim (with its helpers) as the oracle of the tests: every configuration, chunking
//! and stopping rule must give the same bits through the fast kernels as through this one.
//! (Its arithmetic is verbatim; only its access to the learners' state goes through
//! [`crate::learners::batch::Batch`] now, and the names are today's.) Compiled for the
//! tests only: it is declared in `linear_quadratic`'s `#[cfg(test)] mod tests`.

use crate::error::ParamError;
use crate::learners::Reading;
use crate::learners::batch::{Batched, Split};
use crate::learners::checks::check_tol;
use crate::learners::linear_quadratic::{
    Algorithm, Learners, STREAM_NOISE, STREAM_NORMALIZE, STREAM_PROTOCOL, n_weights,
};
use crate::learners::stopping::Stop;
use crate::rng;
use std::sync::Arc;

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

/// ||K_hat - K||_F of one system (+inf when undefined).
fn gain_error(l: &Learners, g: &mut Greedy, wa: &[f64], scratch: &mut [f64]) -> f64 {
    g.gain(wa, scratch);
    let e = scratch
        .iter()
        .zip(&l.k)
        .map(|(a, b)| (a - b) * (a - b))
        .sum::<f64>()
        .sqrt();
    if e.is_nan() { f64::INFINITY } else { e }
}

/// The old `Learners::learn`.
pub(super) fn learn_reference(
    l: &mut Learners,
    max_steps: u64,
    tol: Option<f64>,
) -> Result<(u64, Option<Stop>), ParamError> {
    if let Some(t) = tol {
        check_tol(t)?;
    }
    let (n, m) = (l.config.system.n_states(), l.config.system.n_actions());
    let p = n + m;
    let (na, nv) = (n_weights(p), n_weights(n));
    let au = l.config.algorithm == Algorithm::AdvantageUpdating;
    let system = Arc::clone(&l.config.system);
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
    let c = &l.config;
    let (alpha, beta, omega) = (c.alpha, c.beta, c.omega);
    let (std, explore) = (c.reward_noise_std, c.explore_prob);
    let norms = c.normalizations_per_step;
    let mut greedy = Greedy::new(n, m);
    greedy.box_max = c.maximizer == Reading::Box;
    let mut z = vec![0.0; p];
    let mut zg = vec![0.0; p];
    let mut zn = vec![0.0; p];
    let mut y = vec![0.0; n];
    let mut saved_a = vec![0.0; na];
    let mut saved_v = vec![0.0; nv];
    let mut scratch = vec![0.0; m * n];
    let dot = |r: &[f64], v: &[f64]| r.iter().zip(v).map(|(a, b)| a * b).sum::<f64>();
    let bound = l.batch.bound();
    for step in 0..max_steps {
        let (mut sum, mut count, mut any_diverged) = (0.0, 0usize, false);
        for i in 0..l.config.n_systems {
            let Split {
                weights: [all_wa, all_wv, ..],
                diverged,
                streams,
            } = l.batch.split_mut();
            if diverged[i] {
                any_diverged = true;
                continue;
            }
            let wa = &mut all_wa[i * na..(i + 1) * na];
            let wv = if au {
                &mut all_wv[i * nv..(i + 1) * nv]
            } else {
                &mut all_wv[0..0]
            };
            saved_a.copy_from_slice(wa);
            saved_v[..wv.len()].copy_from_slice(wv);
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
                    *yk = dot(&a_rows[k * n..(k + 1) * n], x) + dot(&b_rows[k * m..(k + 1) * m], u);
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
                    *v =
                        dot(&ad_rows[k * n..(k + 1) * n], x) + dot(&bd_rows[k * m..(k + 1) * m], u);
                }
                let r = s.reward(x, u) + noise;
                zg[..n].copy_from_slice(&y);
                greedy.action(wa, &mut zg);
                let target = r + g * quadratic(wa, &zg);
                let delta = target - quadratic(wa, &z);
                add_gradient(wa, &z, alpha * delta);
            }
            let within = |w: &[f64]| w.iter().all(|v| v.abs() <= bound);
            if !(within(wa) && within(wv)) {
                wa.copy_from_slice(&saved_a);
                wv.copy_from_slice(&saved_v[..wv.len()]);
                diverged[i] = true;
                any_diverged = true;
                continue;
            }
            if tol.is_some() {
                let wa = &l.wa()[i * na..(i + 1) * na];
                sum += gain_error(l, &mut greedy, wa, &mut scratch);
                count += 1;
            }
        }
        l.batch.add_steps(1);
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learners::linear_quadratic::{Config, Method, Phi};
    use crate::systems::{LinearQuadratic, Preset};

    /// Every piece of a batch's state, as bits: weights A and V, with phi = "auto" the
    /// traces and the last phi_mix, diverged flags, steps, generators and the criterion.
    type State = (Vec<Vec<u64>>, Vec<bool>, u64, Vec<[u8; 32]>, u64);

    fn state(l: &Learners) -> State {
        let bits = |w: &[f64]| w.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        (
            (0..5).map(|j| bits(l.batch.weights(j))).collect(),
            l.diverged().to_vec(),
            l.steps_taken(),
            l.batch.streams().iter().flatten().map(rng::state).collect(),
            l.policy_error().to_bits(),
        )
    }

    /// The scalar oracle of `learn`: the frozen reference for the paper's direct updates
    /// (which today's scalar loop must also match), today's scalar loop for the residual
    /// methods and advantage learning.
    fn oracle(l: &mut Learners, steps: u64, tol: Option<f64>) -> (u64, Option<Stop>) {
        let c = l.config.clone();
        if c.method == Method::Direct && c.algorithm != Algorithm::AdvantageLearning {
            let mut scalar = l.clone();
            let r = learn_reference(l, steps, tol).unwrap();
            assert_eq!(scalar.learn_scalar(steps, tol, &|| false), r);
            assert!(state(&scalar) == state(l), "{c:?}: the scalar loop");
            r
        } else {
            l.learn_scalar(steps, tol, &|| false)
        }
    }

    /// The methods of the tests: direct, a fixed mix, phi = "auto" (a fast trace, so that
    /// phi_mix moves within the runs), the residual gradient.
    const METHODS: [Method; 4] = [
        Method::Direct,
        Method::Residual(Phi::Fixed(0.3)),
        Method::Residual(Phi::Auto {
            mu: 0.1,
            trace: 0.2,
        }),
        Method::ResidualGradient,
    ];

    /// A small deterministic generator for the configurations.
    struct Pick(rng::Generator);
    impl Pick {
        fn below(&mut self, n: usize) -> usize {
            (rng::next(&mut self.0) % n as u64) as usize
        }
        fn of<T: Copy>(&mut self, v: &[T]) -> T {
            v[self.below(v.len())]
        }
    }

    fn config(
        algorithm: Algorithm,
        system: LinearQuadratic,
        n_systems: usize,
        rate: f64,
    ) -> Config {
        Config {
            algorithm,
            n_systems,
            system: Arc::new(system),
            alpha: rate,
            beta: rate,
            omega: rate,
            reward_noise_std: 0.0,
            explore_prob: 0.5,
            normalizations_per_step: 1,
            seed: 3,
            maximizer: Reading::Linear,
            method: Method::Direct,
            k: 1.0,
        }
    }

    /// Runs `c` for `steps` steps through the scalar oracle and through `learn` cut into
    /// the calls `chunks` (then the rest), and with `tol` both ways; asserts equal bits.
    fn check(
        c: &Config,
        steps: u64,
        chunks: &[u64],
        tol: Option<f64>,
    ) -> (Learners, Vec<Option<Stop>>) {
        let start = Learners::new(c.clone()).unwrap();
        let mut want = start.clone();
        let r = oracle(&mut want, steps, None);
        assert_eq!(r, (steps, None));
        let mut wanted = vec![];
        if let Some(t) = tol {
            // Continues from there, with the stopping rule, twice (a second call right
            // after a stop must also agree, e.g. right after a divergence).
            for _ in 0..2 {
                let r = oracle(&mut want, steps, Some(t));
                wanted.push((r, state(&want)));
            }
        }
        let mut out = None;
        // The column kernel at every instruction set this CPU has: the same bits.
        for level in levels() {
            let mut got = start.clone();
            got.level = level;
            let mut done = 0;
            for &k in chunks.iter().chain(std::iter::once(&u64::MAX)) {
                let k = k.min(steps - done);
                assert_eq!(got.learn(k, None).unwrap(), (k, None));
                done += k;
            }
            let what = format!("{c:?} at {level:?}: {steps} steps in {chunks:?}");
            let mut stops = vec![];
            let mut plain = start.clone();
            oracle(&mut plain, steps, None);
            assert!(state(&got) == state(&plain), "{what}");
            if let Some(t) = tol {
                for (r, st) in &wanted {
                    assert_eq!(got.learn(steps, Some(t)).unwrap(), *r, "{what}: tol {t}");
                    stops.push(r.1);
                    assert!(state(&got) == *st, "{what}: tol {t}");
                }
            }
            out = Some((got, stops));
        }
        out.expect("at least the baseline level")
    }

    /// The instruction sets this CPU can run (the baseline always).
    fn levels() -> Vec<crate::rng::lanes::Level> {
        let mut levels = vec![crate::rng::lanes::Level::Baseline];
        #[cfg(target_arch = "x86_64")]
        {
            use crate::rng::lanes::{self, Level};
            match lanes::level() {
                Level::Avx512 => levels.extend([Level::Avx2, Level::Avx512]),
                Level::Avx2 => levels.push(Level::Avx2),
                Level::Baseline => {}
            }
        }
        levels
    }

    /// The fixed configurations (direct method) and their stopping tolerances: every size
    /// class, dt = 0, pivots on ties and zeros, divergence, noise, the box reading.
    fn fixed_cases() -> Vec<(Config, Option<f64>)> {
        let paper = |dt| Preset::Paper.build(dt, 0.9).unwrap();
        let di = |dt| Preset::DoubleIntegrator.build(dt, 0.9).unwrap();
        let random = |n, m, seed, dt| {
            Preset::Random {
                n_states: n,
                n_actions: m,
                seed,
            }
            .build(dt, 0.9)
            .unwrap()
        };
        // Two copies of the paper's system side by side: Wa_uu is 2 x 2 and its
        // elimination pivots on ties and zeros.
        let decoupled = |dt| {
            let eye = nalgebra::DMatrix::<f64>::identity(2, 2);
            LinearQuadratic::new(
                nalgebra::DMatrix::zeros(2, 2),
                eye.clone(),
                eye.clone(),
                eye,
                None,
                dt,
                0.9,
            )
            .unwrap()
        };
        use Algorithm::{AdvantageUpdating as Au, QLearning as Q};
        let mut cases = vec![
            (config(Au, paper(0.1), 100, 0.3), Some(0.05)),
            (config(Q, paper(0.1), 100, 1.0), Some(0.05)),
            (config(Au, paper(0.0), 37, 0.1), Some(0.05)),
            (config(Au, di(0.03), 100, 0.03), Some(0.5)),
            (config(Q, di(0.03), 100, 0.3), Some(0.5)),
            (config(Au, random(4, 2, 1, 0.05), 65, 0.03), Some(1.0)),
            (config(Q, random(4, 2, 1, 0.05), 65, 0.3), Some(1.0)),
            (config(Au, random(3, 3, 2, 0.05), 9, 0.03), Some(1.0)),
            (config(Q, random(3, 3, 2, 0.05), 9, 0.3), Some(1.0)),
            (config(Au, random(3, 1, 3, 0.1), 130, 0.03), Some(1.0)),
            (config(Au, random(5, 1, 4, 0.1), 3, 0.03), Some(1.0)),
            (config(Au, decoupled(0.1), 64, 0.3), Some(0.1)),
            (config(Q, decoupled(0.1), 64, 1.0), Some(0.1)),
            (config(Au, decoupled(0.0), 8, 0.3), Some(0.1)),
            // These diverge.
            (config(Au, di(0.03), 71, 30.0), Some(0.5)),
            (config(Q, di(0.3), 71, 30.0), Some(0.5)),
            (config(Au, random(4, 2, 5, 0.05), 17, 10.0), Some(1.0)),
        ];
        for (c, _) in cases.clone() {
            let mut noisy = c.clone();
            noisy.reward_noise_std = 0.7;
            noisy.explore_prob = 0.2;
            noisy.normalizations_per_step = 3;
            cases.push((noisy, Some(0.3)));
            if c.system.n_actions() == 1 {
                let mut boxed = c.clone();
                boxed.maximizer = Reading::Box;
                boxed.normalizations_per_step = 0;
                cases.push((boxed, Some(0.3)));
            }
        }
        cases
    }

    #[test]
    fn fixed_configurations_match_the_reference() {
        let cases = fixed_cases();
        let (mut diverged, mut learned) = (0, 0);
        for (c, tol) in &cases {
            let (l, stops) = check(c, 150, &[1, 7, 50], *tol);
            diverged += l.diverged().iter().any(|&d| d) as usize;
            learned += stops.contains(&Some(Stop::Learned)) as usize;
        }
        // Both ways of stopping are exercised.
        assert!(
            diverged >= 3,
            "the divergence cases must diverge: {diverged}"
        );
        assert!(learned >= 3, "some cases must learn: {learned}");
    }

    #[test]
    fn fixed_configurations_of_every_method_match_the_scalar_loop() {
        let mut cases = vec![];
        for (c, tol) in fixed_cases() {
            for method in METHODS {
                if method != Method::Direct {
                    cases.push((
                        Config {
                            method,
                            ..c.clone()
                        },
                        tol,
                    ));
                }
                if c.algorithm == Algorithm::QLearning {
                    // Advantage learning with k dt = 3 (k dt = 1 is Q-learning).
                    let k = 3.0 / c.system.dt();
                    let algorithm = Algorithm::AdvantageLearning;
                    cases.push((
                        Config {
                            algorithm,
                            method,
                            k,
                            ..c.clone()
                        },
                        tol,
                    ));
                }
            }
        }
        let (mut diverged, mut learned, mut moved) = (0, 0, 0);
        for (c, tol) in &cases {
            let (l, stops) = check(c, 150, &[1, 7, 50], *tol);
            diverged += l.diverged().iter().any(|&d| d) as usize;
            learned += stops.contains(&Some(Stop::Learned)) as usize;
            // phi = "auto": the traces moved phi_mix off its first value, min(1, mu).
            moved += l.phi_auto().iter().any(|&p| p != 0.1) as usize;
        }
        assert!(
            diverged >= 3,
            "the divergence cases must diverge: {diverged}"
        );
        assert!(learned >= 3, "some cases must learn: {learned}");
        assert!(moved >= 10, "phi_mix must move: {moved}");
    }

    #[test]
    fn random_configurations_of_every_method_match_the_scalar_loop() {
        let mut pick = Pick(rng::generator(12));
        for case in 0..80 {
            // Mostly the column kernel's sizes.
            let n = 1 + pick.below(4);
            let m = 1 + pick.below(2);
            let algorithm = pick.of(&[
                Algorithm::AdvantageUpdating,
                Algorithm::QLearning,
                Algorithm::AdvantageLearning,
            ]);
            let dt = if algorithm == Algorithm::AdvantageUpdating {
                pick.of(&[0.0, 0.01, 0.1, 0.5])
            } else {
                pick.of(&[0.01, 0.1, 0.5])
            };
            let system = Preset::Random {
                n_states: n,
                n_actions: m,
                seed: case,
            }
            .build(dt, pick.of(&[0.5, 0.9, 0.99]))
            .unwrap();
            let mut c = config(
                algorithm,
                system,
                1 + pick.below(140),
                pick.of(&[1e-3, 0.03, 0.3, 3.0, 100.0]),
            );
            c.beta = pick.of(&[1e-3, 0.1, 1.0]);
            c.omega = pick.of(&[1e-3, 0.1, 1.0]);
            c.reward_noise_std = pick.of(&[0.0, 0.0, 0.1, 2.0]);
            c.explore_prob = pick.of(&[0.0, 0.3, 1.0]);
            c.normalizations_per_step = pick.below(4);
            c.seed = case;
            c.k = pick.of(&[0.5, 1.0, 3.0]) / dt.max(0.01);
            c.method = match pick.below(4) {
                0 => Method::Direct,
                1 => Method::Residual(Phi::Fixed(pick.of(&[0.0, 0.5, 1.0]))),
                2 => Method::Residual(Phi::Auto {
                    mu: pick.of(&[0.0, 0.1, 1.0]),
                    trace: pick.of(&[0.01, 0.3, 1.0]),
                }),
                _ => Method::ResidualGradient,
            };
            if m == 1 && pick.below(2) == 0 {
                c.maximizer = Reading::Box;
            }
            let chunks = [1 + pick.below(20) as u64, 1 + pick.below(20) as u64];
            check(&c, 60, &chunks, Some(pick.of(&[0.1, 1.0, 10.0])));
        }
    }

    #[test]
    fn random_configurations_match_the_reference() {
        let mut pick = Pick(rng::generator(11));
        for case in 0..60 {
            let n = 1 + pick.below(5);
            let m = 1 + pick.below(3);
            let algorithm = pick.of(&[Algorithm::AdvantageUpdating, Algorithm::QLearning]);
            let dt = if algorithm == Algorithm::AdvantageUpdating {
                pick.of(&[0.0, 0.01, 0.1, 0.5])
            } else {
                pick.of(&[0.01, 0.1, 0.5])
            };
            let system = Preset::Random {
                n_states: n,
                n_actions: m,
                seed: case,
            }
            .build(dt, pick.of(&[0.5, 0.9, 0.99]))
            .unwrap();
            let mut c = config(
                algorithm,
                system,
                1 + pick.below(140),
                pick.of(&[1e-3, 0.03, 0.3, 3.0, 100.0]),
            );
            c.beta = pick.of(&[1e-3, 0.1, 1.0]);
            c.omega = pick.of(&[1e-3, 0.1, 1.0]);
            c.reward_noise_std = pick.of(&[0.0, 0.0, 0.1, 2.0]);
            c.explore_prob = pick.of(&[0.0, 0.3, 1.0]);
            c.normalizations_per_step = pick.below(4);
            c.seed = case;
            if m == 1 && pick.below(2) == 0 {
                c.maximizer = Reading::Box;
            }
            let chunks = [1 + pick.below(20) as u64, 1 + pick.below(20) as u64];
            check(&c, 60, &chunks, Some(pick.of(&[0.1, 1.0, 10.0])));
        }
    }
}
