"""The learners' expected update, its fixed point and its stability (the mean-field ODE).

With small learning rates a batch of learners follows, on average, the ODE dw/dt = G(w):
G is the expectation of one time step's update over the protocol's random draws (notes
section 5: a state uniform in [-1, 1]^n, a coin, an action uniform in [-1, 1]^m or the
greedy one, the exact transition and reward, the update; for advantage updating also one
normalizing update 13 at a fresh uniform state and action). With rates (alpha, beta, omega)
it is G = alpha G_11 + beta G_12 + omega G_13 for advantage updating and alpha G_7 for
Q-learning, each G_k the mean of update k's gradient step per unit rate; to first order in
the rates, update 12's (A_ref_new - A_ref_old) / alpha is delta (phi(z) . phi(z_greedy)).

The exact optimum w* (A* = -(u + Kx)'S(u + Kx) and V* = -x'Px, or Q*) is a fixed point of
G when the greedy action -Kx stays in the box on the protocol's states; where it leaves the
box, clipping moves the fixed point, and K_hat there differs from K. A fixed point that the
Jacobian of G shows unstable (an eigenvalue with positive real part) is one the learners
leave at any small rate: their deviation grows like exp(Re(lambda) alpha t) over t time
steps. The eigenvalues here are per unit rate (rates divided by alpha).

Everything is an average over one fixed sample of the protocol's draws (``n_samples``,
``seed``: common random numbers, so that G is a smooth function of w between clipping
events and finite differences of it are meaningful). Pure NumPy: this is analysis, not the
learners; the weights are ordered as the Rust learners' (the upper triangle of the
symmetric matrix of z = (x, u), row by row; for advantage updating A's weights, then V's).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from advantage_updating._core import LinearQuadratic
from advantage_updating.experiments.learners import _algorithm

__all__ = [
    "Stability",
    "expected_update",
    "fixed_point",
    "jacobian",
    "matrix_of",
    "optimal_weights",
    "stability",
    "weights_of",
]

_F = npt.NDArray[np.float64]


def _pairs(k: int) -> list[tuple[int, int]]:
    return [(i, j) for i in range(k) for j in range(i, k)]


def weights_of(m: npt.ArrayLike) -> _F:
    """The weights of the quadratic form z'Mz of a symmetric M: M_ii, then 2 M_ij (i < j)."""
    m = np.asarray(m, dtype=float)
    return np.array([m[i, i] if i == j else m[i, j] + m[j, i] for i, j in _pairs(len(m))])


def matrix_of(w: npt.ArrayLike, k: int) -> _F:
    """The symmetric k x k matrix of the weights (the inverse of :func:`weights_of`)."""
    w = np.asarray(w, dtype=float)
    m = np.zeros((k, k))
    for idx, (i, j) in enumerate(_pairs(k)):
        if i == j:
            m[i, i] = w[idx]
        else:
            m[i, j] = m[j, i] = 0.5 * w[idx]
    return m


def _features(z: _F) -> _F:
    """(z_i z_j)_{i <= j} of every row of z."""
    i, j = np.triu_indices(z.shape[1])
    return z[:, i] * z[:, j]


def _form(m: _F, z: _F) -> _F:
    return ((z @ m) * z).sum(axis=1)


def optimal_weights(system: LinearQuadratic, algorithm: str) -> _F:
    """w*: A* and V* (advantage updating, as the learners store them: A = z'Wa z with
    Wa = -advantage_matrix, V = x'Wv x with Wv = -P) or Q* (Q-learning)."""
    if _algorithm(algorithm) == "q_learning":
        return weights_of(-system.q_matrix)
    return np.concatenate([weights_of(-system.advantage_matrix), weights_of(-system.P)])


class _Sample:
    """One fixed sample of the protocol's draws, and G on it."""

    def __init__(
        self, system: LinearQuadratic, n_samples: int, seed: int, explore_prob: float
    ) -> None:
        if n_samples < 1:
            raise ValueError(f"n_samples must be >= 1, got {n_samples}")
        if not 0.0 <= explore_prob <= 1.0:
            raise ValueError(f"explore_prob must be in [0, 1], got {explore_prob}")
        n, m = system.n_states, system.n_actions
        self.s, self.n, self.m = system, n, m
        rng = np.random.default_rng(seed)
        self.x = rng.uniform(-1.0, 1.0, (n_samples, n))
        self.explores = rng.uniform(size=n_samples) < explore_prob
        self.u_explore = rng.uniform(-1.0, 1.0, (n_samples, m))
        self.zn = rng.uniform(-1.0, 1.0, (n_samples, n + m))
        self.ad, self.bd = system.Ad, system.Bd
        self.w_reward = system.reward_matrix
        self.dt, self.g = system.dt, system.step_discount
        self.na = (n + m) * (n + m + 1) // 2
        self.nv = n * (n + 1) // 2

    def greedy(self, wa: _F, x: _F) -> _F:
        """The linear reading: u = clip(-Wa_uu^-1 Wa_ux x) to the box."""
        n = self.n
        with np.errstate(all="ignore"):
            gain = np.linalg.solve(wa[n:, n:], wa[n:, :n])
        return np.clip(-x @ gain.T, -1.0, 1.0)

    def parts(self, w: _F, algorithm: str) -> tuple[_F, ...]:
        """The mean gradient step of each update, per unit rate, as full weight vectors."""
        n, m = self.n, self.m
        p = n + m
        x = self.x
        wa = matrix_of(w[: self.na], p)
        ug = self.greedy(wa, x)
        u = np.where(self.explores[:, None], self.u_explore, ug)
        z, zg = np.hstack([x, u]), np.hstack([x, ug])
        xp = x @ self.ad.T + u @ self.bd.T
        reward = -_form(self.w_reward, z)
        fz = _features(z)
        if algorithm == "q_learning":
            zp = np.hstack([xp, self.greedy(wa, xp)])
            delta = reward + self.g * _form(wa, zp) - _form(wa, z)
            return ((delta[:, None] * fz).mean(0),)
        wv = matrix_of(w[self.na :], n)
        if self.dt > 0:
            td = (reward + self.g * _form(wv, xp) - _form(wv, x)) / self.dt
        else:
            # Update 14: r + ln(gamma) V(x) + dV/dt, dV/dt = 2 x'Wv (A x + B u).
            rate = -_form(self.s.reward_rate_matrix, z)
            flow = x @ self.s.A.T + u @ self.s.B.T
            td = rate + np.log(self.s.gamma) * _form(wv, x) + 2 * ((x @ wv) * flow).sum(axis=1)
        delta = _form(wa, zg) + td - _form(wa, z)
        zero_v, zero_a = np.zeros(self.nv), np.zeros(self.na)
        g11 = np.concatenate([(delta[:, None] * fz).mean(0), zero_v])
        overlap = (fz * _features(zg)).sum(1)
        g12 = np.concatenate([zero_a, ((delta * overlap)[:, None] * _features(x)).mean(0)])
        zng = np.hstack([self.zn[:, :n], self.greedy(wa, self.zn[:, :n])])
        g13 = np.concatenate([(-_form(wa, zng)[:, None] * _features(self.zn)).mean(0), zero_v])
        return g11, g12, g13

    def update(self, w: _F, algorithm: str, rates: tuple[float, ...]) -> _F:
        return sum(
            (r * g for r, g in zip(rates, self.parts(w, algorithm), strict=True)),
            start=np.zeros(len(w)),
        )


def _rates(algorithm: str, rates: Mapping[str, float] | None) -> tuple[float, ...]:
    names = ("alpha",) if algorithm == "q_learning" else ("alpha", "beta", "omega")
    given = dict(rates or {})
    unknown = set(given) - set(names)
    if unknown:
        raise ValueError(f"rates for {algorithm} take the keys {names}, got {sorted(unknown)}")
    values = tuple(float(given.get(k, 1.0)) for k in names)
    if not all(np.isfinite(v) and v >= 0 for v in values):
        raise ValueError(f"rates must be finite and >= 0, got {given}")
    return values


def _setup(
    system: LinearQuadratic,
    algorithm: str,
    rates: Mapping[str, float] | None,
    n_samples: int,
    seed: int,
    explore_prob: float,
) -> tuple[str, _Sample, tuple[float, ...]]:
    """The canonical algorithm name, the fixed sample and the rates of a public call."""
    algorithm = _algorithm(algorithm)
    return algorithm, _Sample(system, n_samples, seed, explore_prob), _rates(algorithm, rates)


def expected_update(
    system: LinearQuadratic,
    algorithm: str,
    weights: npt.ArrayLike,
    rates: Mapping[str, float] | None = None,
    *,
    n_samples: int = 100_000,
    seed: int = 0,
    explore_prob: float = 0.5,
) -> _F:
    """G(w): the mean of one time step's updates at ``weights``, with ``rates`` (default all
    1; e.g. ``{"beta": 0.1}`` for a value rate a tenth of alpha)."""
    algorithm, sample, r = _setup(system, algorithm, rates, n_samples, seed, explore_prob)
    return sample.update(_check(sample, algorithm, weights), algorithm, r)


def _check(sample: _Sample, algorithm: str, weights: npt.ArrayLike) -> _F:
    w = np.asarray(weights, dtype=float)
    size = sample.na + (0 if algorithm == "q_learning" else sample.nv)
    if w.shape != (size,) or not np.all(np.isfinite(w)):
        raise ValueError(
            f"weights must be {size} finite numbers for {algorithm}, got shape {w.shape}"
        )
    return w


def _jacobian(
    sample: _Sample, algorithm: str, w: _F, rates: tuple[float, ...], central: bool
) -> _F:
    k = len(w)
    jac = np.empty((k, k))
    base = None if central else sample.update(w, algorithm, rates)
    for j in range(k):
        h = 1e-6 * max(1.0, abs(w[j]))
        e = np.zeros(k)
        e[j] = h
        up = sample.update(w + e, algorithm, rates)
        if central:
            jac[:, j] = (up - sample.update(w - e, algorithm, rates)) / (2 * h)
        else:
            jac[:, j] = (up - base) / h
    return jac


def jacobian(
    system: LinearQuadratic,
    algorithm: str,
    weights: npt.ArrayLike,
    rates: Mapping[str, float] | None = None,
    *,
    n_samples: int = 100_000,
    seed: int = 0,
    explore_prob: float = 0.5,
) -> _F:
    """dG/dw at ``weights`` by central differences on the fixed sample."""
    algorithm, sample, r = _setup(system, algorithm, rates, n_samples, seed, explore_prob)
    return _jacobian(sample, algorithm, _check(sample, algorithm, weights), r, central=True)


def _newton(
    sample: _Sample, algorithm: str, w: _F, rates: tuple[float, ...], iterations: int
) -> tuple[_F, float]:
    """Newton's method on G, each step halved (up to 4 times) until it shrinks max |G|; it
    stops where none does (no zero nearby, or one across a clipping boundary that the
    piecewise-smooth G hides from its Jacobian)."""
    scale = max(1.0, float(np.abs(w).max()))
    g = sample.update(w, algorithm, rates)
    best = float(np.abs(g).max())
    for _ in range(iterations):
        if best <= 1e-12 * scale:
            break
        jac = _jacobian(sample, algorithm, w, rates, central=False)
        step = np.linalg.lstsq(jac, -g, rcond=None)[0]
        for _ in range(5):
            trial = w + step
            g_trial = sample.update(trial, algorithm, rates)
            size = float(np.abs(g_trial).max())
            if size < best:
                break
            step = step / 2
        else:
            break
        w, g, best = trial, g_trial, size
    return w, best


def fixed_point(
    system: LinearQuadratic,
    algorithm: str,
    rates: Mapping[str, float] | None = None,
    start: npt.ArrayLike | None = None,
    *,
    n_samples: int = 100_000,
    seed: int = 0,
    explore_prob: float = 0.5,
    iterations: int = 30,
) -> tuple[_F, float]:
    """A zero of G by Newton's method from ``start`` (default w*): (weights, max |G| there)."""
    algorithm, sample, r = _setup(system, algorithm, rates, n_samples, seed, explore_prob)
    w0 = optimal_weights(system, algorithm) if start is None else start
    return _newton(sample, algorithm, _check(sample, algorithm, w0), r, iterations)


def _gain(w: _F, n: int, m: int) -> _F:
    wa = matrix_of(w[: (n + m) * (n + m + 1) // 2], n + m)
    return np.linalg.solve(wa[n:, n:], wa[n:, :n])


@dataclass(frozen=True)
class Stability:
    """What :func:`stability` measured for one system and algorithm."""

    #: The fraction of the protocol's states at which the optimal action -Kx leaves the box.
    clipped_fraction: float
    #: max |G(w*)|, relative to max |w*|: 0 (to sampling) when w* is a fixed point.
    residual_at_optimum: float
    #: The largest real part of the Jacobian's eigenvalues at w* (per unit rate).
    max_real_at_optimum: float
    #: The fixed point Newton's method found from w*, max |G| there (relative), and
    #: ||K_hat - K||_F / ||K||_F of its gain.
    fixed_point_residual: float
    fixed_point_gain_error: float
    #: The largest real part of the Jacobian's eigenvalues at that fixed point.
    max_real_at_fixed_point: float

    @property
    def stable(self) -> bool:
        """The fixed point found is one (residual below 1e-6) and attracts the learners."""
        return self.fixed_point_residual < 1e-6 and self.max_real_at_fixed_point < 0


def stability(
    system: LinearQuadratic,
    algorithm: str,
    rates: Mapping[str, float] | None = None,
    *,
    n_samples: int = 100_000,
    seed: int = 0,
    explore_prob: float = 0.5,
) -> Stability:
    """The optimum's and the learners' fixed point's stability under the mean-field ODE."""
    algorithm, sample, r = _setup(system, algorithm, rates, n_samples, seed, explore_prob)
    w_star = optimal_weights(system, algorithm)
    scale = max(1.0, float(np.abs(w_star).max()))
    clipped = float(np.mean(np.abs(sample.x @ system.K.T).max(axis=1) > 1.0))
    residual = float(np.abs(sample.update(w_star, algorithm, r)).max()) / scale
    eig_star = np.linalg.eigvals(_jacobian(sample, algorithm, w_star, r, central=True))
    w_fp, res_fp = _newton(sample, algorithm, w_star, r, 20)
    n, m = system.n_states, system.n_actions
    try:
        gain_error = float(np.linalg.norm(_gain(w_fp, n, m) - system.K) / np.linalg.norm(system.K))
        # Where Newton took no step (w* is the fixed point), its Jacobian is the one above.
        eig_fp = (
            eig_star
            if w_fp is w_star
            else np.linalg.eigvals(_jacobian(sample, algorithm, w_fp, r, central=True))
        )
        max_fp = float(eig_fp.real.max())
    except np.linalg.LinAlgError:
        gain_error, max_fp = float("inf"), float("nan")
    return Stability(
        clipped_fraction=clipped,
        residual_at_optimum=residual,
        max_real_at_optimum=float(eig_star.real.max()),
        fixed_point_residual=res_fp / scale,
        fixed_point_gain_error=gain_error,
        max_real_at_fixed_point=max_fp,
    )
