"""Speed of the n-dimensional Rust learners against a plain vectorized NumPy version of the
same protocol.

`AdvantageUpdating`, `QLearning` and `AdvantageLearning` with `system=`, in the paper's
direct form and Baird's (1995) residual forms (src/learners/linear_quadratic/), and
`NumpyLQLearner`, the same n-dimensional protocol written with NumPy arrays for n systems at
once, run side by side in one process, single thread, timed in turns, on the double integrator
(``LinearQuadratic.preset("double_integrator", dt=0.03, gamma=0.9)``, n = 2 states, m = 1
action). Per time step and system: x uniform in [-1, 1]^n, an exploration coin and an action
uniform in [-1, 1]^m (drawn whether or not the coin explores, as the Rust kernel does), the
greedy action u = clip(-Wa_uu^-1 Wa_ux x, -1, 1) (the linear reading; NumPy solves the
batched m x m systems with ``np.linalg.solve``, as general in m as the Rust code), the exact
transition x' = Ad x + Bd u and reward R = -z'Wz, then update 11 and 12 and one normalizing
update 13 at a fresh uniform (x, u) (advantage updating), update 7 (Q-learning) or advantage
learning's, each in its direct form, its residual gradient or their mix at phi (0.25, or
Baird's rule "auto" with its traces), and the divergence check (every weight finite, else
the step is undone and the system frozen).
Prints system-updates per second of both and the ratio at 100 and 100,000 systems, and
whether the issue's targets (Rust >= 100x NumPy at 100 systems, >= 30x at 100,000) are met.

Every timed run starts from fresh learners (made outside the timing): advantage updating
diverges on this system after ~250,000 steps, and the Rust kernel skips frozen systems, so a
learner that kept learning across the rounds would get faster. The number of diverged
systems after each run is printed.

``--threads`` instead times one ``learn`` of each Rust learner on 1, 2 and all the cores
(``learn(..., threads=t)``, fresh learners each run, timed in turns) and prints each count's
speed-up over one thread at 100 and 100,000 systems.

``--check`` instead runs the correctness check: on the paper's 1-D system at dt = 0.1 the
NumPy and the Rust learners of both algorithms (same rates as the benchmark) must learn to
mean ||K_hat - K|| < 0.05 in a number of steps of the same order (ratio within [0.5, 2]).

Run: .venv/bin/python benches/bench_lq_learners.py  (after a release build: scripts/setup.sh)
"""

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from advantage_updating import (  # noqa: E402
    AdvantageLearning,
    AdvantageUpdating,
    LinearQuadratic,
    QLearning,
)
from advantage_updating.experiments.reproduce import cpu_model  # noqa: E402

DT, GAMMA, P = 0.03, 0.9, 0.5
AU_RATE, Q_RATE = 0.03, 0.3
INIT_RANGE = 1e-4
TARGETS = {100: 100.0, 100_000: 30.0}


class NumpyLQLearner:
    """n learners of `system` with NumPy arrays, one row per system; `advantage` picks
    advantage updating (updates 11, 12, 13) or Q-learning (update 7).

    Weights as the Rust learners': ``wa`` (n, (k + m)(k + m + 1)/2) holds the upper triangle
    of Wa (or Wq) of z = (x, u), row by row, so that A(x, u) = Sum_{i<=j} wa_ij z_i z_j;
    ``wv`` (n, k(k + 1)/2) that of Wv (advantage updating only; k = n_states). All start
    uniform in [-1e-4, 1e-4].
    """

    def __init__(
        self,
        system,
        n,
        advantage,
        seed=0,
        alpha=None,
        beta=None,
        omega=None,
        explore_prob=P,
        closed_form=False,
        method="direct",
        phi=None,
        mu=0.1,
        trace=0.01,
        k=None,
    ):
        if system.dt <= 0:
            raise ValueError("the NumPy learners need dt > 0")
        # advantage: True (advantage updating), False (Q-learning) or "al" (advantage
        # learning: Q-learning's one function, with its own target).
        self.learning = advantage == "al"
        advantage = advantage is True
        self.system, self.n, self.advantage = system, n, advantage
        self.method, self.mu, self.trace = method, mu, trace
        self.phi = {"direct": 0.0, "residual_gradient": 1.0}.get(method, phi)
        self.kdt = (1.0 if k is None else k) * system.dt
        self.alpha = alpha if alpha is not None else (AU_RATE if advantage else Q_RATE)
        self.beta = beta if beta is not None else self.alpha
        self.omega = omega if omega is not None else self.alpha
        self.explore_prob = explore_prob
        self.closed_form = closed_form
        if closed_form and system.n_actions != 1:
            raise ValueError("closed_form needs m = 1")
        self.k, self.m = k, m = system.n_states, system.n_actions
        p = k + m
        self.dt, self.g = system.dt, system.step_discount
        self.ad_t, self.bd_t = system.Ad.T.copy(), system.Bd.T.copy()
        self.w_reward = system.reward_matrix.copy()
        self.gain = system.K.copy()
        # Feature z_i z_j of weight (i, j), i <= j, in the Rust order (row by row).
        self.ia, self.ja = np.triu_indices(p)
        self.iv, self.jv = np.triu_indices(k)
        idx = np.zeros((p, p), dtype=np.intp)
        idx[self.ia, self.ja] = np.arange(len(self.ia))
        idx[self.ja, self.ia] = np.arange(len(self.ia))
        # Wa_uu (m x m): w on the diagonal, w / 2 off it; Wa_ux (m x k): w / 2.
        self.uu_idx = idx[k:, k:]
        self.uu_scale = np.where(np.eye(m, dtype=bool), 1.0, 0.5)
        self.ux_idx = idx[k:, :k]
        self.rng = np.random.default_rng(seed)
        self.wa = self.rng.uniform(-INIT_RANGE, INIT_RANGE, size=(n, len(self.ia)))
        self.wv = self.rng.uniform(-INIT_RANGE, INIT_RANGE, size=(n, len(self.iv) * advantage))
        self.diverged = np.zeros(n, dtype=bool)
        self.steps = 0
        # Baird's traces of the direct and residual-gradient changes (phi = "auto").
        width = self.wa.shape[1] + self.wv.shape[1]
        self.t_d, self.t_rg = np.zeros((n, width)), np.zeros((n, width))

    # The approximators.

    def features(self, z):
        """(z_i z_j)_{i<=j} for z of shape (n, k + m)."""
        return z[:, self.ia] * z[:, self.ja]

    def value_features(self, x):
        return x[:, self.iv] * x[:, self.jv]

    @staticmethod
    def form(w, phi):
        return np.einsum("nk,nk->n", w, phi)

    def quadratic(self, wa, z):
        """A(x, u) (or Q(x, u)) of every system at its z = (x, u)."""
        return self.form(wa, self.features(z))

    def blocks(self, wa):
        """Wa_uu (n, m, m) and Wa_ux (n, m, k)."""
        return wa[:, self.uu_idx] * self.uu_scale, 0.5 * wa[:, self.ux_idx]

    def greedy(self, wa, x):
        """u = clip(-Wa_uu^-1 Wa_ux x, -1, 1) of every system, shape (n, m)."""
        uu, ux = self.blocks(wa)
        rhs = np.einsum("nij,nj->ni", ux, x)
        if self.closed_form:
            return np.clip(-rhs / uu[:, 0], -1.0, 1.0)
        try:
            v = np.linalg.solve(uu, rhs[..., None])[..., 0]
        except np.linalg.LinAlgError:
            v = self._solve_each(uu, rhs)
        return np.clip(-v, -1.0, 1.0)

    def _solve_each(self, uu, rhs):
        # A singular (or non-finite) Wa_uu somewhere in the batch: as the Rust elimination,
        # the division by the zero pivot gives inf or NaN there (for m = 1 exactly; for
        # m > 1 NaN), which the clipping and the divergence check then handle.
        if self.m == 1:
            return rhs / uu[:, 0]
        out = np.empty_like(rhs)
        for i in range(len(rhs)):
            try:
                out[i] = np.linalg.solve(uu[i], rhs[i])
            except np.linalg.LinAlgError:
                out[i] = np.nan
        return out

    def policy_gains(self):
        """K_hat = Wa_uu^-1 Wa_ux of every system, (n, m, k)."""
        uu, ux = self.blocks(self.wa)
        with np.errstate(all="ignore"):
            try:
                return np.linalg.solve(uu, ux)
            except np.linalg.LinAlgError:
                out = np.full_like(ux, np.nan)
                for i in range(len(ux)):
                    try:
                        out[i] = np.linalg.solve(uu[i], ux[i])
                    except np.linalg.LinAlgError:
                        pass
                return out

    def policy_error(self):
        """Mean ||K_hat - K||_F over the systems that have not diverged (+inf if none)."""
        err = np.linalg.norm(self.policy_gains() - self.gain, axis=(1, 2))
        err = np.where(np.isnan(err), np.inf, err)[~self.diverged]
        return float(err.mean()) if len(err) else math.inf

    # The protocol.

    def transition(self, x, u):
        """The exact x' = Ad x + Bd u and R = -z'Wz, z = (x, u)."""
        z = np.concatenate([x, u], axis=1)
        return x @ self.ad_t + u @ self.bd_t, -np.einsum("ni,ni->n", z @ self.w_reward, z)

    def mix(self):
        """The residual form's phi of every system, (n,): fixed, or Baird's rule from the
        traces (the smallest phi whose change does not climb the residual, plus mu)."""
        if self.phi != "auto":
            return np.full(self.n, float(self.phi))
        a = np.einsum("nk,nk->n", self.t_d, self.t_rg)
        b = np.einsum("nk,nk->n", self.t_rg, self.t_rg)
        with np.errstate(all="ignore"):
            phi0 = np.where(a >= 0, 0.0, a / (a - b))
        return np.minimum(1.0, phi0 + self.mu)

    def traces(self, dw_d, dw_rg):
        if self.phi == "auto":
            self.t_d += self.trace * (dw_d - self.t_d)
            self.t_rg += self.trace * (dw_rg - self.t_rg)

    def update(self, x, u, r, xn, zs=None, ug=None):
        """One learning update of every system from the transitions (x, u, r, xn), shapes
        (n, k), (n, m), (n,), (n, k), then (advantage updating, if `zs` (n, k + m) is given)
        one normalizing update 13 at zs, and the divergence check. `ug`: the greedy actions
        at x under the current weights, if already known. The residual forms (Baird 1995)
        as docs/residual.md derives them: the direct step plus phi times the residual
        gradient's extra terms."""
        wa, wv, alpha = self.wa, self.wv, self.alpha
        if ug is None:
            ug = self.greedy(wa, x)
        z = np.concatenate([x, u], axis=1)
        phi = self.features(z)
        # The direct form (the paper's) does exactly its own work, as before.
        direct = self.method == "direct"
        mix = None if direct else self.mix()[:, None]
        if self.advantage and direct:
            # Update 11: A(x, u) toward A_ref_old + [R + g V(x') - V(x)] / dt.
            aref_old = self.quadratic(wa, np.concatenate([x, ug], axis=1))
            phi_v = self.value_features(x)
            td = r + self.g * self.form(wv, self.value_features(xn)) - self.form(wv, phi_v)
            delta = aref_old + td / self.dt - self.form(wa, phi)
            new_a = wa + (alpha * delta)[:, None] * phi
            # Update 12: V(x) toward V(x) + (A_ref_new - A_ref_old) / alpha, at rate beta.
            aref_new = self.quadratic(new_a, np.concatenate([x, self.greedy(new_a, x)], axis=1))
            new_v = wv + (self.beta * (aref_new - aref_old) / alpha)[:, None] * phi_v
            if zs is not None:
                # Update 13 at (xs, us): A(xs, us) moves by -omega A_ref(xs).
                xs = zs[:, : self.k]
                aref = self.quadratic(new_a, np.concatenate([xs, self.greedy(new_a, xs)], axis=1))
                new_a = new_a - (self.omega * aref)[:, None] * self.features(zs)
        elif not self.learning and direct:
            # Update 7: Q(x, u) toward R + g max_u' Q(x', u') at the greedy u'.
            q_next = self.quadratic(wa, np.concatenate([xn, self.greedy(wa, xn)], axis=1))
            delta = r + self.g * q_next - self.form(wa, phi)
            new_a = wa + (alpha * delta)[:, None] * phi
            new_v = wv
        elif self.advantage:
            # Update 11: A(x, u) toward A_ref_old + [R + g V(x') - V(x)] / dt.
            phi_g = self.features(np.concatenate([x, ug], axis=1))
            aref_old = self.form(wa, phi_g)
            phi_v = self.value_features(x)
            grad_td = (self.g * self.value_features(xn) - phi_v) / self.dt
            td = r / self.dt + self.form(wv, grad_td)
            delta = aref_old + td - self.form(wa, phi)
            da = (alpha * delta)[:, None] * phi
            new_a = wa + da - (alpha * delta)[:, None] * mix * phi_g
            # Update 12's direct change, the one the direct A step makes (Baird's mix takes
            # both whole changes from the same weights).
            wd = wa + da
            aref_d = self.quadratic(wd, np.concatenate([x, self.greedy(wd, x)], axis=1))
            dv_d = (self.beta * (aref_d - aref_old) / alpha)[:, None] * phi_v
            dv_rg = -(self.beta * delta)[:, None] * grad_td
            new_v = wv + (1.0 - mix) * dv_d + mix * dv_rg
            self.traces(
                np.concatenate([da, dv_d], axis=1),
                np.concatenate([da - (alpha * delta)[:, None] * phi_g, dv_rg], axis=1),
            )
            if zs is not None:
                # Update 13 at (xs, us): A(xs, us) moves by -omega A_ref(xs).
                xs = zs[:, : self.k]
                phi_s = self.features(np.concatenate([xs, self.greedy(new_a, xs)], axis=1))
                aref = self.form(new_a, phi_s)
                new_a = new_a - (self.omega * aref)[:, None] * (
                    (1.0 - mix) * self.features(zs) + mix * phi_s
                )
        else:
            mix = 0.0 if mix is None else mix
            phi_n = self.features(np.concatenate([xn, self.greedy(wa, xn)], axis=1))
            if self.learning:
                # Advantage learning: A(x, u) toward A_max(x) + [R + g A_max(x') -
                # A_max(x)] / (K dt).
                phi_g = self.features(np.concatenate([x, ug], axis=1))
                a_max, a_next = self.form(wa, phi_g), self.form(wa, phi_n)
                target = a_max + (r + self.g * a_next - a_max) / self.kdt
                grad = (1.0 - 1.0 / self.kdt) * phi_g + (self.g / self.kdt) * phi_n
            else:
                # Update 7: Q(x, u) toward R + g max_u' Q(x', u') at the greedy u'.
                target = r + self.g * self.form(wa, phi_n)
                grad = self.g * phi_n
            delta = target - self.form(wa, phi)
            new_a = wa + (alpha * delta)[:, None] * (phi - mix * grad)
            new_v = wv
            da = (alpha * delta)[:, None] * phi
            self.traces(da, da - (alpha * delta)[:, None] * grad)
        ok = np.isfinite(new_a).all(axis=1) & np.isfinite(new_v).all(axis=1) & ~self.diverged
        self.diverged |= ~ok
        self.wa = np.where(ok[:, None], new_a, wa)
        if self.advantage:
            self.wv = np.where(ok[:, None], new_v, wv)

    def step(self):
        n, k, m = self.n, self.k, self.m
        # One block of uniforms per step: x, the coin, the exploratory action and (advantage
        # updating) the normalizing update's (x, u).
        v = self.rng.random((n, k + 1 + m + (k + m) * self.advantage))
        x = 2.0 * v[:, :k] - 1.0
        explore = v[:, k] < self.explore_prob
        u_explore = 2.0 * v[:, k + 1 : k + 1 + m] - 1.0
        zs = 2.0 * v[:, k + 1 + m :] - 1.0 if self.advantage else None
        ug = self.greedy(self.wa, x)
        u = np.where(explore[:, None], u_explore, ug)
        xn, r = self.transition(x, u)
        self.update(x, u, r, xn, zs, ug)
        self.steps += 1

    def learn(self, steps, tol=None):
        """Up to `steps` time steps; with `tol`, stops right after the first step after
        which the criterion is below tol or at which a system diverged (as the Rust
        `learn`). Returns (steps run, learned)."""
        with np.errstate(all="ignore"):
            for i in range(steps):
                self.step()
                if tol is not None:
                    if self.diverged.any():
                        return i + 1, False
                    if self.policy_error() < tol:
                        return i + 1, True
        return steps, False


#: The benchmark's learners: (name, algorithm as NumpyLQLearner's `advantage`, method,
#: phi). The first two are the paper's direct forms, whose figures must not change.
LEARNERS = (
    ("advantage updating", True, "direct", None),
    ("Q-learning", False, "direct", None),
    ("AU residual 0.25", True, "residual", 0.25),
    ("AU residual auto", True, "residual", "auto"),
    ("AU residual gradient", True, "residual_gradient", None),
    ("Q residual auto", False, "residual", "auto"),
    ("Q residual gradient", False, "residual_gradient", None),
    ("advantage learning", "al", "direct", None),
    ("AL residual auto", "al", "residual", "auto"),
)
#: Advantage learning's rate: its target divides the temporal difference by K dt (K = 1),
#: so Q-learning's rate scaled by K dt keeps it from diverging here.
AL_RATE = Q_RATE * DT


def _options(method, phi):
    return {"method": method, **({"phi": phi} if method == "residual" else {})}


def rust_learner(system, n, advantage, seed=0, method="direct", phi=None):
    options = _options(method, phi)
    if advantage == "al":
        return AdvantageLearning(
            n, system=system, alpha=AL_RATE, explore_prob=P, seed=seed, **options
        )
    if advantage:
        return AdvantageUpdating(
            n,
            system=system,
            alpha=AU_RATE,
            beta=AU_RATE,
            omega=AU_RATE,
            explore_prob=P,
            seed=seed,
            **options,
        )
    return QLearning(n, system=system, alpha=Q_RATE, explore_prob=P, seed=seed, **options)


def numpy_learner(system, n, advantage, seed=0, method="direct", phi=None, closed_form=False):
    alpha = AL_RATE if advantage == "al" else None
    return NumpyLQLearner(
        system,
        n,
        advantage,
        seed=seed,
        alpha=alpha,
        closed_form=closed_form,
        method=method,
        phi=phi,
    )


def rates(runs, repeats):
    """Best system-updates per second of each (make, n, steps) in `runs`, timed in turns
    (one of each per round), so that a change in the machine's speed during the benchmark
    (a busy neighbour, the clock) reaches both sides of a ratio alike. `make()` builds fresh
    learners outside the timing and returns their `learn`. Also returns the largest number of
    diverged systems after a run of each."""
    best = [math.inf] * len(runs)
    diverged = [0] * len(runs)
    for _ in range(repeats):
        for i, (make, _, steps) in enumerate(runs):
            learn, n_diverged = make()
            t = time.perf_counter()
            learn(steps)
            best[i] = min(best[i], time.perf_counter() - t)
            diverged[i] = max(diverged[i], n_diverged())
    return [n * steps / b for (_, n, steps), b in zip(runs, best, strict=True)], diverged


def check(n=100, seeds=(0, 1, 2), tol=0.05, max_steps=20_000):
    """Steps to learn the paper's system (dt = 0.1) to mean ||K_hat - K|| < tol, NumPy and
    Rust, every learner of :data:`LEARNERS`; True if all learned and the medians are within
    a factor 2."""
    paper = LinearQuadratic.preset("paper", dt=0.1)
    print(f"check: paper's system, dt = 0.1, gamma = {paper.gamma}, {n} systems, tol = {tol}")
    print(
        f"rates: advantage updating {AU_RATE} (alpha = beta = omega), Q-learning {Q_RATE}, "
        f"advantage learning {AL_RATE}\n"
    )
    ok = True
    for name, advantage, method, phi in LEARNERS:
        steps = {"NumPy": [], "Rust": []}
        for seed in seeds:
            ref = numpy_learner(paper, n, advantage, seed=seed, method=method, phi=phi)
            s, learned = ref.learn(max_steps, tol=tol)
            steps["NumPy"].append(s if learned else math.inf)
            learner = rust_learner(paper, n, advantage, seed=seed, method=method, phi=phi)
            r = learner.learn(max_steps, tol=tol)
            steps["Rust"].append(r.steps if r.learned else math.inf)
        med = {k: float(np.median(v)) for k, v in steps.items()}
        ratio = med["NumPy"] / med["Rust"]
        same = math.isfinite(ratio) and 0.5 <= ratio <= 2.0
        ok &= same
        print(
            f"{name:<22} steps to learn, seeds {list(seeds)}: NumPy {steps['NumPy']}, "
            f"Rust {steps['Rust']}; median ratio {ratio:.2f} ({'ok' if same else 'FAILED'})"
        )
    print(f"\ncheck {'passed' if ok else 'FAILED'}")
    return ok


def thread_counts():
    """1, 2 and all the cores (fewer when the machine has fewer)."""
    return sorted({1, min(2, os.cpu_count() or 1), os.cpu_count() or 1})


def sweep_threads(args, system, chosen):
    """One learn of each chosen Rust learner on 1, 2 and all threads, timed in turns."""
    counts = thread_counts()
    print(f"CPU: {cpu_model()}, {os.cpu_count()} logical cores, threads {counts}")
    print(f"load average before: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    print(
        "| learner | systems | "
        + " | ".join(f"{t} thread{'s' if t > 1 else ''} (upd/s)" for t in counts)
        + " | "
        + " | ".join(f"speed-up at {t}" for t in counts[1:])
        + " |"
    )
    print("|---|---:|" + "---:|" * (2 * len(counts) - 1))
    for name, advantage, method, phi in LEARNERS:
        if name not in chosen:
            continue
        for n in (100, 100_000):
            runs = []
            for t in counts:

                def make(n=n, advantage=advantage, method=method, phi=phi, t=t):
                    learner = rust_learner(system, n, advantage, method=method, phi=phi)
                    learner.learn(2)
                    return lambda s: learner.learn(s, threads=t), lambda: 0

                runs.append((make, n, max(2, int(args.updates // n))))
            rate = dict(zip(counts, rates(runs, args.repeats)[0], strict=True))
            cells = [f"{rate[t]:.3g}" for t in counts]
            cells += [f"{rate[t] / rate[1]:.2f}x" for t in counts[1:]]
            print(f"| {name} | {n:,} | " + " | ".join(cells) + " |", flush=True)
    print(f"load average after: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")


def main():
    parser = argparse.ArgumentParser(description=" ".join(__doc__.split("\n\n")[0].split()))
    parser.add_argument("--updates", type=float, default=2e7, help="Rust system-updates per run")
    parser.add_argument("--repeats", type=int, default=5, help="rounds of timing (best kept)")
    parser.add_argument(
        "--numpy-updates",
        type=float,
        default=None,
        help="NumPy system-updates per run (default 2e5 at 100 systems, 2e6 at 100,000)",
    )
    parser.add_argument(
        "--closed-form",
        action="store_true",
        help="NumPy greedy action by the m = 1 closed form instead of np.linalg.solve",
    )
    parser.add_argument(
        "--check", action="store_true", help="run the correctness check instead of timing"
    )
    parser.add_argument(
        "--threads", action="store_true", help="time one learn on 1, 2 and all threads instead"
    )
    parser.add_argument(
        "--learners",
        default="all",
        help="comma-separated learner names of LEARNERS (default all), e.g. "
        "'advantage updating,Q-learning' for the paper's two",
    )
    args = parser.parse_args()
    names = [v[0] for v in LEARNERS]
    chosen = names if args.learners == "all" else [v.strip() for v in args.learners.split(",")]
    unknown = [v for v in chosen if v not in names]
    if unknown:
        parser.error(f"--learners: unknown {unknown}; choose from {names}")
    if args.check:
        sys.exit(0 if check() else 1)
    system = LinearQuadratic.preset("double_integrator", dt=DT, gamma=GAMMA)
    if args.threads:
        sweep_threads(args, system, chosen)
        return
    print(f"CPU: {cpu_model()}, {os.cpu_count()} logical cores, single thread")
    print(f"numpy {np.__version__}, Python {platform.python_version()}")
    print(f"load average: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    print(
        f"double integrator (n = {system.n_states}, m = {system.n_actions}), dt = {DT}, "
        f"gamma = {GAMMA}, explore_prob = {P}, rates: AU {AU_RATE}, Q {Q_RATE}, AL {AL_RATE}; "
        "NumPy greedy: "
        f"{'closed form (m = 1)' if args.closed_form else 'np.linalg.solve'}\n"
    )
    header = (
        f"{'learner':<22}{'systems':>9}{'NumPy (upd/s)':>16}{'Rust (upd/s)':>16}{'ratio':>9}"
        f"{'target':>8}{'met':>5}{'diverged N/R':>14}"
    )
    print(header)
    print("-" * len(header))
    rows = []
    start = time.perf_counter()
    for name, advantage, method, phi in LEARNERS:
        if name not in chosen:
            continue
        for n in (100, 100_000):
            np_updates = args.numpy_updates or (2e5 if n < 1000 else 2e6)
            np_steps = max(2, int(np_updates // n))
            rust_steps = max(2, int(args.updates // n))

            def make_numpy(n=n, advantage=advantage, method=method, phi=phi):
                ref = numpy_learner(
                    system, n, advantage, method=method, phi=phi, closed_form=args.closed_form
                )
                ref.learn(2)
                return ref.learn, lambda: int(ref.diverged.sum())

            def make_rust(n=n, advantage=advantage, method=method, phi=phi):
                learner = rust_learner(system, n, advantage, method=method, phi=phi)
                learner.learn(2)
                return lambda s: learner.learn(s, threads=1), lambda: int(learner.diverged.sum())

            (numpy_rate, rust_rate), (np_div, rust_div) = rates(
                [(make_numpy, n, np_steps), (make_rust, n, rust_steps)], args.repeats
            )
            ratio = rust_rate / numpy_rate
            target = TARGETS[n]
            met = ratio >= target
            rows.append((name, n, numpy_rate, rust_rate, ratio, target, met, np_div, rust_div))
            print(
                f"{name:<22}{n:>9,}{numpy_rate:>16.3g}{rust_rate:>16.3g}{ratio:>8.1f}x"
                f"{target:>7.0f}x{'yes' if met else 'no':>5}{f'{np_div}/{rust_div}':>14}",
                flush=True,
            )
    print(f"\ntook {time.perf_counter() - start:.0f} s\n")
    print("| learner | systems | NumPy (upd/s) | Rust (upd/s) | ratio | target |")
    print("|---|---:|---:|---:|---:|---:|")
    for name, n, numpy_rate, rust_rate, ratio, target, met, _, _ in rows:
        print(
            f"| {name} | {n:,} | {numpy_rate:.3g} | {rust_rate:.3g} | {ratio:.1f}x | "
            f"{target:.0f}x, {'met' if met else 'not met'} |"
        )
    if any(r[8] for r in rows):
        print(
            "\nwarning: some Rust systems diverged during a timed run (frozen systems are skipped)"
        )


if __name__ == "__main__":
    main()
