"""The learners' expected update, its fixed point and its stability (the mean-field ODE).

With small learning rates a batch of learners follows, on average, the ODE dw/dt = G(w):
G is the expectation of one time step's update over the protocol's random draws (notes
section 5: a state uniform in [-1, 1]^n, a coin, an action uniform in [-1, 1]^m or the
greedy one, the exact transition and reward, the update; for advantage updating also one
normalizing update 13 at a fresh uniform state and action). With rates (alpha, beta, omega)
it is G = alpha G_11 + beta G_12 + omega G_13 for advantage updating and alpha G_7 for
Q-learning (and for advantage learning), each G_k the mean of update k's step per unit
rate; to first order in the rates, update 12's (A_ref_new - A_ref_old) / alpha is
delta (phi(z) . phi(z_greedy)) (Danskin), A_ref_new after the direct A step.

**Methods** (``method=``; the residual algorithms of Baird 1995, the spec's forms, see the
documentation page "Residual algorithms"): ``"direct"`` (the paper's updates, the default),
``"residual_gradient"`` (gradient descent on half the squared residual of each update,
through every weight-dependent term of its target, the maxima differentiated at the greedy
action held fixed) and ``"residual"`` with a fixed ``phi`` in [0, 1] (phi times the residual
gradient's target term; for advantage updating update 12's direct change, the one the direct
A step makes, scaled by 1 - phi and phi times the residual gradient's V step
-beta delta grad_wv td: Baird's dw = (1 - phi) dw_direct + phi dw_rg, both from the same
weights, so that G_mix = (1 - phi) G_direct + phi G_rg exactly). The learners' ``phi="auto"``
is not accepted here: its phi follows traces of the learners' own steps, so its mean field
is no fixed-phi ODE. ``algorithm="advantage_learning"`` (``k=``) is Baird's advantage
learning on the same features and protocol as Q-learning.

**Fixed points.** The exact optimum w* (A* = -(u + Kx)'S(u + Kx) and V* = -x'Px, Q*, or
advantage learning's V* + A*/k) makes every update's residual zero at every sample, so it is
a fixed point of G for every method when the greedy action -Kx stays in the box on the
protocol's states; where it leaves the box, clipping moves the fixed point, and K_hat there
differs from K. A fixed point that the Jacobian of G shows unstable (an eigenvalue with
positive real part) is one the learners leave at any small rate: their deviation grows like
exp(Re(lambda) alpha t) over t time steps. The eigenvalues here are per unit rate (rates
divided by alpha).

**Quadrature** (``quadrature=``). Where the greedy action does not clip on any state the
update can meet (|(K_hat x)_j| <= 1 on the box [-1, 1]^n, checked exactly by the row 1-norms
of K_hat; for Q-learning and advantage learning also at every next state x' = Ad x + Bd u),
the integrands are polynomials of degree <= 8 in (x, u), and tensor Gauss-Legendre
quadrature with ``nodes`` >= 5 nodes per variable (exact to degree 2 nodes - 1) gives G
exactly, to rounding; its Jacobian is then taken by the complex step (exact to rounding).
The degree is 8 only in the states of advantage updating (update 12's delta
(phi(z) . phi(z_greedy)) psi(x)); in each action it is at most 4 (delta times a feature
vector, each quadratic), and for Q-learning and advantage learning in each state too, so
those variables get min(``nodes``, 3) nodes, exact as well and up to 20 times fewer points.
``"auto"`` (the default) uses it where nothing clips at the evaluation point (for
``fixed_point`` and ``stability``: at the start, for the whole call) and the grid has at most
2^21 points; else, and with ``"monte_carlo"``, G is an average over one fixed sample of the
protocol's draws (``n_samples``, ``seed``: common random numbers, so that G is a smooth
function of w between clipping events and finite differences of it are meaningful), with
the Jacobian by central differences, as before the quadrature existed.

Pure NumPy: this is analysis, not the learners; the weights are ordered as the Rust
learners' (the upper triangle of the symmetric matrix of z = (x, u), row by row; for
advantage updating A's weights, then V's). Update 11's temporal difference is written in
the scaled model, [R + g V(x') - V(x)] / dt = R/dt - d V(x) + g (2 x'Wv y + dt y'Wv y) with
y = (x' - x)/dt and d = (1 - g)/dt, which at dt = 0 is update 14's r + ln(gamma) V + dV/dt.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, TypedDict, Unpack

import numpy as np
import numpy.typing as npt

from advantage_updating._core import LinearQuadratic
from advantage_updating.experiments import learners as _learners

__all__ = [
    "ALGORITHMS",
    "METHODS",
    "QUADRATURES",
    "TABLE_COLUMNS",
    "Options",
    "Stability",
    "beta_boundary",
    "expected_update",
    "fixed_point",
    "jacobian",
    "matrix_of",
    "max_real_part",
    "optimal_weights",
    "stability",
    "stability_table",
    "weights_of",
]

_F = npt.NDArray[np.float64]

#: The algorithms of the mean field: the paper's two and Baird's advantage learning.
ALGORITHMS = ("advantage_updating", "q_learning", "advantage_learning")
#: The update methods (Baird 1995): the paper's, the mix with a fixed phi, pure gradient.
METHODS = ("direct", "residual", "residual_gradient")
#: How the expectation is taken (see the module documentation).
QUADRATURES = ("auto", "gauss", "monte_carlo")
#: The columns of :func:`stability_table`'s rows.
TABLE_COLUMNS = (
    "algorithm",
    "method",
    "phi",
    "k",
    "beta_ratio",
    "omega_ratio",
    "residual_at_optimum",
    "max_real",
    "stable",
    "quadrature",
)

#: The largest tensor grid ``"auto"`` uses (points of the explore and normalizing grids).
_GAUSS_MAX_POINTS = 2**21


# -- arguments ------------------------------------------------------------------------------


def _real(name: str, value: Any) -> float:
    """A real number (not a bool, not complex), as a float."""
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a real number, got {value!r}")
    return float(value)


def _integer(name: str, value: Any, low: int) -> int:
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be an integer, got {value!r}")
    if value < low:
        raise ValueError(f"{name} must be >= {low}, got {value}")
    return int(value)


def _real_array(name: str, value: npt.ArrayLike) -> _F:
    """Real numbers (no bools, no complex numbers), as floats."""
    a = np.asarray(value)
    if a.dtype == np.bool_ or a.dtype.kind not in "iuf":
        raise TypeError(f"{name} must be real numbers, got an array of dtype {a.dtype}")
    return a.astype(float)


def _algorithm(name: str) -> str:
    if isinstance(name, str) and name.lower() in ("advantage_learning", "al"):
        return "advantage_learning"
    try:
        return _learners._algorithm(name)
    except ValueError:
        raise ValueError(
            f"algorithm must be one of {ALGORITHMS} (or 'advantage', 'q', 'al'), got {name!r}"
        ) from None


def _pairs(k: int) -> list[tuple[int, int]]:
    return [(i, j) for i in range(k) for j in range(i, k)]


def weights_of(m: npt.ArrayLike) -> _F:
    """The weights of the quadratic form z'Mz of a square M: M_ii, then M_ij + M_ji (i < j)."""
    m = _real_array("m", m)
    if m.ndim != 2 or m.shape[0] != m.shape[1] or m.shape[0] == 0:
        raise ValueError(f"m must be a square matrix, got shape {m.shape}")
    return np.array([m[i, i] if i == j else m[i, j] + m[j, i] for i, j in _pairs(len(m))])


def matrix_of(w: npt.ArrayLike, k: int) -> _F:
    """The symmetric k x k matrix of the weights (the inverse of :func:`weights_of`)."""
    k = _integer("k", k, 1)
    w = _real_array("w", w)
    if w.shape != (k * (k + 1) // 2,):
        raise ValueError(f"w must be {k * (k + 1) // 2} weights for k = {k}, got shape {w.shape}")
    return _matrix(w, k)


def _matrix(w: np.ndarray, k: int) -> np.ndarray:
    """matrix_of without the checks, for real or complex weights."""
    m = np.zeros((k, k), dtype=w.dtype)
    i, j = np.triu_indices(k)
    m[i, j] = 0.5 * w
    m[j, i] += 0.5 * w
    return m


def _features(z: np.ndarray) -> np.ndarray:
    """(z_i z_j)_{i <= j} of every row of z."""
    i, j = np.triu_indices(z.shape[1])
    return z[:, i] * z[:, j]


def _cross_features(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The weights' gradient of 2 x'Wv y: x_i y_j + y_i x_j (i < j), 2 x_i y_i (i = j)."""
    i, j = np.triu_indices(x.shape[1])
    return x[:, i] * y[:, j] + y[:, i] * x[:, j]


def _mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a @ b; for the complex step's complex arrays by real products (NumPy's complex
    matrix product is many times slower than four real ones)."""
    if not (np.iscomplexobj(a) or np.iscomplexobj(b)):
        return a @ b
    ar, ai, br, bi = a.real, np.imag(a), b.real, np.imag(b)
    return (ar @ br - ai @ bi) + 1j * (ar @ bi + ai @ br)


def _form(m: np.ndarray, z: np.ndarray) -> np.ndarray:
    return (_mul(z, m) * z).sum(axis=1)


@dataclass(frozen=True)
class _Method:
    """One algorithm and update method, its arguments checked."""

    algorithm: str
    method: str
    #: The mixing coefficient: 0 direct, phi residual, 1 residual gradient.
    mix: float
    #: Advantage learning's k (per unit time), else None.
    k: float | None


def _method(system: LinearQuadratic, algorithm: str, method: str, phi: Any, k: Any) -> _Method:
    algorithm = _algorithm(algorithm)
    if not isinstance(method, str) or method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    if method == "residual":
        if phi is None or isinstance(phi, str):
            raise ValueError(
                "phi must be a number in [0, 1] with method='residual', got "
                f"{phi!r}: the mean field takes a fixed phi only (the learners' phi='auto' "
                "follows traces of their own steps, so its mean field is no fixed-phi ODE)"
            )
        mix = _real("phi", phi)
        if not 0.0 <= mix <= 1.0:
            raise ValueError(f"phi must be in [0, 1], got {phi!r}")
    elif phi is not None:
        raise ValueError(f"phi is for method='residual' only, got phi={phi!r} with {method!r}")
    else:
        mix = 1.0 if method == "residual_gradient" else 0.0
    if algorithm == "advantage_learning":
        kk = 1.0 if k is None else _real("k", k)
        if not (math.isfinite(kk) and kk > 0):
            raise ValueError(f"k must be a finite number > 0, got {k!r}")
    elif k is not None:
        raise ValueError(f"k is advantage learning's, got k={k!r} with {algorithm}")
    else:
        kk = None
    if algorithm != "advantage_updating" and system.dt == 0:
        raise ValueError(
            f"dt must be > 0 for {algorithm}: it has no continuous-time form (at dt = 0 "
            "Q-learning's Q carries no policy and advantage learning divides by k dt)"
        )
    return _Method(algorithm, method, mix, kk)


def _rates(algorithm: str, rates: Mapping[str, float] | None) -> tuple[float, ...]:
    names = ("alpha", "beta", "omega") if algorithm == "advantage_updating" else ("alpha",)
    if rates is not None and not isinstance(rates, Mapping):
        raise TypeError(f"rates must be a mapping of {names} to numbers, got {rates!r}")
    given = dict(rates or {})
    unknown = set(given) - set(names)
    if unknown:
        raise ValueError(f"rates for {algorithm} take the keys {names}, got {sorted(unknown)}")
    values = tuple(_real(f"rates[{key!r}]", given.get(key, 1.0)) for key in names)
    if not all(math.isfinite(v) and v >= 0 for v in values):
        raise ValueError(f"rates must be finite and >= 0, got {given}")
    return values


def optimal_weights(system: LinearQuadratic, algorithm: str, *, k: float | None = None) -> _F:
    """w*: A* and V* (advantage updating, as the learners store them: A = z'Wa z with
    Wa = -advantage_matrix, V = x'Wv x with Wv = -P), Q* (Q-learning), or advantage
    learning's V*(x) + A*(x, u)/k (``k`` default 1; its target at w* is w*'s own value)."""
    algorithm = _algorithm(algorithm)
    if algorithm == "q_learning":
        return weights_of(-system.q_matrix)
    if algorithm == "advantage_learning":
        kk = _method(system, algorithm, "direct", None, k).k
        assert kk is not None
        n = system.n_states
        v = np.zeros((n + system.n_actions,) * 2)
        v[:n, :n] = -system.P
        return weights_of(v - system.advantage_matrix / kk)
    return np.concatenate([weights_of(-system.advantage_matrix), weights_of(-system.P)])


# -- the protocol's draws as weighted points ------------------------------------------------


@dataclass(frozen=True)
class _Points:
    """The learning updates at (x, u), u the explore action or, where ``greedy``, the greedy
    one; the normalizing updates at zn. Weights None: a Monte Carlo sample (plain means)."""

    x: _F
    u: _F
    greedy: npt.NDArray[np.bool_]
    weights: _F | None
    zn: _F
    zn_weights: _F | None
    kind: str

    def mean(self, values: np.ndarray) -> np.ndarray:
        return values.mean(0) if self.weights is None else _mul(self.weights, values)

    def mean_n(self, values: np.ndarray) -> np.ndarray:
        return values.mean(0) if self.zn_weights is None else _mul(self.zn_weights, values)


def _monte_carlo(n: int, m: int, n_samples: int, seed: int, explore_prob: float) -> _Points:
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1.0, 1.0, (n_samples, n))
    explores = rng.uniform(size=n_samples) < explore_prob
    u = rng.uniform(-1.0, 1.0, (n_samples, m))
    zn = rng.uniform(-1.0, 1.0, (n_samples, n + m))
    return _Points(x, u, ~explores, None, zn, None, "monte_carlo")


def _grid(d: int, nodes: int) -> tuple[_F, _F]:
    """The tensor Gauss-Legendre rule on [-1, 1]^d for the uniform density: points, weights."""
    t, c = np.polynomial.legendre.leggauss(nodes)
    pts = np.stack(np.meshgrid(*([t] * d), indexing="ij"), axis=-1).reshape(-1, d)
    wts = np.prod(np.stack(np.meshgrid(*([c / 2] * d), indexing="ij"), axis=-1), axis=-1)
    return pts, wts.reshape(-1)


def _grid2(n: int, m: int, nodes_x: int, nodes_u: int) -> tuple[_F, _F]:
    """The tensor rule on [-1, 1]^(n + m) with ``nodes_x`` nodes per state variable and
    ``nodes_u`` per action variable."""
    x, x_w = _grid(n, nodes_x)
    u, u_w = _grid(m, nodes_u)
    pts = np.hstack([np.repeat(x, len(u), axis=0), np.tile(u, (len(x), 1))])
    return pts, np.outer(x_w, u_w).reshape(-1)


def _gauss(n: int, m: int, nodes: int, explore_prob: float, algorithm: str) -> _Points:
    # Per variable the integrands' degree is <= 4 but in advantage updating's states (8,
    # module docs): min(nodes, 3) nodes there are as exact as ``nodes``.
    nodes_u = min(nodes, 3)
    nodes_x = nodes if algorithm == "advantage_updating" else nodes_u
    ex, ex_w = _grid2(n, m, nodes_x, nodes_u)
    gr, gr_w = _grid(n, nodes_x)
    parts = []
    if explore_prob > 0:
        parts.append((ex[:, :n], ex[:, n:], np.zeros(len(ex), bool), explore_prob * ex_w))
    if explore_prob < 1:
        parts.append(
            (gr, np.zeros((len(gr), m)), np.ones(len(gr), bool), (1 - explore_prob) * gr_w)
        )
    x, u, greedy, w = (np.concatenate(p) for p in zip(*parts, strict=True))
    return _Points(x, u, greedy, w, ex, ex_w, "gauss")


# -- G ----------------------------------------------------------------------------------------


def _clip(u: np.ndarray) -> np.ndarray:
    if np.iscomplexobj(u):
        # The complex step of clip: the bound, whose derivative is 0, where the real part
        # leaves the box.
        return np.where(np.abs(u.real) > 1.0, np.sign(u.real), u)
    return np.clip(u, -1.0, 1.0)


class _Problem:
    """G of one system, algorithm, method and set of points, for real or complex weights."""

    def __init__(self, system: LinearQuadratic, spec: _Method, points: _Points) -> None:
        n, m = system.n_states, system.n_actions
        self.n, self.m, self.spec, self.pts = n, m, spec, points
        self._steps: tuple[bytes, list[tuple[float, list[_F]]]] | None = None
        self.na, self.nv = (n + m) * (n + m + 1) // 2, n * (n + 1) // 2
        self.size = self.na + (self.nv if spec.algorithm == "advantage_updating" else 0)
        self.dt, self.g = system.dt, system.step_discount
        self.ad, self.bd = system.Ad, system.Bd
        self.w_reward = system.reward_matrix
        if self.dt > 0:
            # The scaled model: y = (x' - x)/dt = a x + b u, R/dt = -z'(W/dt)z, d = (1 - g)/dt.
            self.a, self.b = (self.ad - np.eye(n)) / self.dt, self.bd / self.dt
            self.w_rate = self.w_reward / self.dt
            self.d = -math.expm1(self.dt * math.log(system.gamma)) / self.dt
        else:
            self.a, self.b, self.w_rate = system.A, system.B, system.reward_rate_matrix
            self.d = -math.log(system.gamma)

    def greedy(self, wa: np.ndarray, x: np.ndarray) -> np.ndarray:
        """The linear reading: u = clip(-Wa_uu^-1 Wa_ux x) to the box."""
        n = self.n
        with np.errstate(all="ignore"):
            gain = np.linalg.solve(wa[n:, n:], wa[n:, :n])
        return _clip(-_mul(x, gain.T))

    def parts(self, w: np.ndarray) -> tuple[np.ndarray, ...]:
        """The mean step of each update, per unit rate, as full weight vectors: (A's main
        update, V's update 12, normalization 13) for advantage updating, else (the update,)."""
        spec, pts, mix = self.spec, self.pts, self.spec.mix
        n = self.n
        x = pts.x
        wa = _matrix(w[: self.na], n + self.m)
        ug = self.greedy(wa, x)
        u = np.where(pts.greedy[:, None], ug, pts.u)
        z, zg = np.hstack([x, u]), np.hstack([x, ug])
        fz, fg = _features(z), _features(zg)
        if spec.algorithm != "advantage_updating":
            xp = x @ self.ad.T + _mul(u, self.bd.T)
            zp = np.hstack([xp, self.greedy(wa, xp)])
            reward = -_form(self.w_reward, z)
            if spec.algorithm == "q_learning":
                # Eq. 7; its target's gradient g phi(x', u*(x')) (Danskin).
                delta = reward + self.g * _form(wa, zp) - _form(wa, z)
                target_grad = self.g * _features(zp) if mix else None
            else:
                assert spec.k is not None
                kdt = spec.k * self.dt
                a_max = _form(wa, zg)
                delta = a_max + (reward + self.g * _form(wa, zp) - a_max) / kdt - _form(wa, z)
                target_grad = (1 - 1 / kdt) * fg + (self.g / kdt) * _features(zp) if mix else None
            step = fz if target_grad is None else fz - mix * target_grad
            return (pts.mean(delta[:, None] * step),)
        wv = _matrix(w[self.na :], n)
        y = x @ self.a.T + _mul(u, self.b.T)
        xw = _mul(x, wv)
        td = (
            -_form(self.w_rate, z)
            - self.d * (xw * x).sum(1)
            + self.g * (2 * (xw * y).sum(1) + self.dt * _form(wv, y))
        )
        delta = _form(wa, zg) + td - _form(wa, z)
        # Update 11 (mixed): the A step per unit alpha, delta (phi(z) - phi phi(zg)).
        step_a = fz - mix * fg if mix else fz
        g_a = pts.mean(delta[:, None] * step_a)
        # Update 12 to first order: (A_ref_new - A_ref_old)/alpha = delta (phi(z) . phi(zg))
        # after the direct A step, scaled by 1 - phi; the residual gradient's V step is
        # -delta grad_wv td.
        psi = _features(x)
        g_v = 0.0
        if mix < 1:
            overlap = (fz * fg).sum(1)
            g_v = (1 - mix) * pts.mean((delta * overlap)[:, None] * psi)
        if mix > 0:
            grad_td = -self.d * psi + self.g * (_cross_features(x, y) + self.dt * _features(y))
            g_v = g_v - mix * pts.mean(delta[:, None] * grad_td)
        # Normalization 13: error -A_ref(xn), direct along phi(zn), residual gradient along
        # phi(zg(xn)).
        zn = pts.zn
        zng = np.hstack([zn[:, :n], self.greedy(wa, zn[:, :n])])
        fn = _features(zn)
        if mix:
            fn = (1 - mix) * fn + mix * _features(zng)
        g_n = pts.mean_n(-_form(wa, zng)[:, None] * fn)
        zero_v, zero_a = np.zeros(self.nv, dtype=w.dtype), np.zeros(self.na, dtype=w.dtype)
        return (
            np.concatenate([g_a, zero_v]),
            np.concatenate([zero_a, np.broadcast_to(g_v, (self.nv,))]),
            np.concatenate([g_n, zero_v]),
        )

    def _complex_steps(self, w: _F) -> list[tuple[float, list[_F]]]:
        """For each weight j: the step h and the imaginary parts of the parts at w + ih e_j."""
        key = w.tobytes()
        if self._steps is None or self._steps[0] != key:
            steps = []
            for j in range(len(w)):
                h = 1e-30 * max(1.0, abs(w[j]))
                e = w.astype(complex)
                e[j] += 1j * h
                steps.append((h, [g.imag for g in self.parts(e)]))
            self._steps = (key, steps)
        return self._steps[1]

    def update(self, w: np.ndarray, rates: tuple[float, ...]) -> np.ndarray:
        return sum(
            (r * g for r, g in zip(rates, self.parts(w), strict=True)),
            start=np.zeros(len(w), dtype=w.dtype),
        )

    def jacobian(self, w: _F, rates: tuple[float, ...], central: bool = True) -> _F:
        """dG/dw: by the complex step on an exact quadrature (G is there a rational function
        of w, and its derivative exact to rounding), else by finite differences on the
        sample (central, or forward for Newton's steps)."""
        k = len(w)
        jac = np.empty((k, k))
        if self.pts.kind == "gauss":
            # G is linear in the rates: the complex steps of the parts, kept for the last w,
            # give the Jacobian at any rates (to the bit the complex step of G, summed in
            # the same order).
            steps = self._complex_steps(w)
            for j, (h, parts) in enumerate(steps):
                col = sum((r * g for r, g in zip(rates, parts, strict=True)), start=np.zeros(k))
                jac[:, j] = col / h
            return jac
        base = None if central else self.update(w, rates)
        for j in range(k):
            h = 1e-6 * max(1.0, abs(w[j]))
            e = np.zeros(k)
            e[j] = h
            up = self.update(w + e, rates)
            if central:
                jac[:, j] = (up - self.update(w - e, rates)) / (2 * h)
            else:
                jac[:, j] = (up - base) / h
        return jac


def _no_clipping(system: LinearQuadratic, spec: _Method, w: _F, explore_prob: float) -> bool:
    """Whether the greedy action at w stays in the box at every state the updates meet:
    max over x in [-1, 1]^n of |(K_hat x)_j| is row j's 1-norm of K_hat; for Q-learning
    and advantage learning also at x' = Ad x + Bd u (x, u in their boxes: the 1-norms of
    K_hat Ad and K_hat Bd added) and x' = (Ad - Bd K_hat) x."""
    n, m = system.n_states, system.n_actions
    wa = matrix_of(w[: (n + m) * (n + m + 1) // 2], n + m)
    try:
        gain = np.linalg.solve(wa[n:, n:], wa[n:, :n])
    except np.linalg.LinAlgError:
        return False
    if not np.all(np.isfinite(gain)):
        return False
    bounds = [np.abs(gain).sum(1)]
    if spec.algorithm != "advantage_updating":
        ad, bd = system.Ad, system.Bd
        if explore_prob > 0:
            bounds.append(np.abs(gain @ ad).sum(1) + np.abs(gain @ bd).sum(1))
        if explore_prob < 1:
            bounds.append(np.abs(gain @ (ad - bd @ gain)).sum(1))
    return bool(max(float(b.max()) for b in bounds) <= 1.0)


class Options(TypedDict, total=False):
    """The keyword arguments :func:`expected_update`, :func:`jacobian`,
    :func:`max_real_part`, :func:`fixed_point` and :func:`stability` share: ``method``
    (:data:`METHODS`, default "direct"), ``phi`` (the residual method's, a float in [0, 1]),
    ``k`` (advantage learning's, default 1), ``quadrature`` (:data:`QUADRATURES`, default
    "auto"), ``nodes`` (per variable, default 5), ``n_samples`` (default 100,000), ``seed``
    (default 0) and ``explore_prob`` (default 0.5); see the module documentation."""

    method: str
    phi: float | None
    k: float | None
    quadrature: str
    nodes: int
    n_samples: int
    seed: int
    explore_prob: float


@dataclass(frozen=True)
class _Options:
    """:class:`Options` with their defaults."""

    method: str = "direct"
    phi: float | None = None
    k: float | None = None
    quadrature: str = "auto"
    nodes: int = 5
    n_samples: int = 100_000
    seed: int = 0
    explore_prob: float = 0.5


def _options(options: Options) -> _Options:
    """The keyword arguments of a public call; TypeError names one it does not take."""
    unknown = sorted(set(options) - set(Options.__annotations__))
    if unknown:
        raise TypeError(
            f"unexpected keyword argument {unknown[0]!r}; the options are "
            f"{tuple(Options.__annotations__)} (meanfield.Options)"
        )
    return _Options(**options)


def _setup(
    system: LinearQuadratic,
    algorithm: str,
    rates: Mapping[str, float] | None,
    weights: npt.ArrayLike | None,
    opts: _Options,
) -> tuple[_Problem, _F, tuple[float, ...]]:
    """The problem of a public call, its (checked) weights (w* for None) and its rates."""
    if not isinstance(system, LinearQuadratic):
        raise TypeError(f"system must be a LinearQuadratic, got {type(system).__name__}")
    spec = _method(system, algorithm, opts.method, opts.phi, opts.k)
    r = _rates(spec.algorithm, rates)
    quadrature = opts.quadrature
    if not isinstance(quadrature, str) or quadrature not in QUADRATURES:
        raise ValueError(f"quadrature must be one of {QUADRATURES}, got {quadrature!r}")
    nodes = _integer("nodes", opts.nodes, 1)
    n_samples = _integer("n_samples", opts.n_samples, 1)
    seed = _integer("seed", opts.seed, 0)
    p = _real("explore_prob", opts.explore_prob)
    if not 0.0 <= p <= 1.0:
        raise ValueError(f"explore_prob must be in [0, 1], got {opts.explore_prob!r}")
    n, m = system.n_states, system.n_actions
    if weights is None:
        w = optimal_weights(system, spec.algorithm, k=spec.k)
    else:
        w = _real_array("weights", weights)
        size = (n + m) * (n + m + 1) // 2 + (
            n * (n + 1) // 2 if spec.algorithm == "advantage_updating" else 0
        )
        if w.shape != (size,) or not np.all(np.isfinite(w)):
            raise ValueError(
                f"weights must be {size} finite numbers for {spec.algorithm}, got shape "
                f"{w.shape}" + ("" if w.shape != (size,) else " with non-finite values")
            )
    grid_points = nodes ** (n + m)
    if quadrature == "gauss" and grid_points > _GAUSS_MAX_POINTS:
        raise ValueError(
            f"nodes = {nodes} gives {grid_points:,} quadrature points in {n + m} dimensions, "
            f"more than {_GAUSS_MAX_POINTS:,}: use quadrature='monte_carlo'"
        )
    gauss = quadrature == "gauss" or (
        quadrature == "auto"
        and grid_points <= _GAUSS_MAX_POINTS
        and _no_clipping(system, spec, w, p)
    )
    points = (
        _gauss(n, m, nodes, p, spec.algorithm) if gauss else _monte_carlo(n, m, n_samples, seed, p)
    )
    return _Problem(system, spec, points), w, r


# -- the public functions -------------------------------------------------------------------


def expected_update(
    system: LinearQuadratic,
    algorithm: str,
    weights: npt.ArrayLike,
    rates: Mapping[str, float] | None = None,
    **options: Unpack[Options],
) -> _F:
    """G(w): the mean of one time step's updates at ``weights``, with ``rates`` (default all
    1; e.g. ``{"beta": 0.1}`` for a value rate a tenth of alpha).

    ``method``: ``"direct"``, ``"residual"`` (with a float ``phi`` in [0, 1]) or
    ``"residual_gradient"``; ``k``: advantage learning's (default 1); ``quadrature``,
    ``nodes``, ``n_samples``, ``seed``: how the expectation is taken (module documentation).
    """
    problem, w, r = _setup(
        system,
        algorithm,
        rates,
        weights,
        _options(options),
    )
    return problem.update(w, r)


def jacobian(
    system: LinearQuadratic,
    algorithm: str,
    weights: npt.ArrayLike,
    rates: Mapping[str, float] | None = None,
    **options: Unpack[Options],
) -> _F:
    """dG/dw at ``weights``: by the complex step on the exact quadrature, by central
    differences on a Monte Carlo sample (arguments as :func:`expected_update`)."""
    problem, w, r = _setup(
        system,
        algorithm,
        rates,
        weights,
        _options(options),
    )
    return problem.jacobian(w, r, central=True)


def max_real_part(
    system: LinearQuadratic,
    algorithm: str,
    rates: Mapping[str, float] | None = None,
    *,
    weights: npt.ArrayLike | None = None,
    **options: Unpack[Options],
) -> float:
    """The largest real part of the eigenvalues of dG/dw at ``weights`` (default w*), per
    unit rate: > 0 means the learners leave that point at any small rate."""
    problem, w, r = _setup(
        system,
        algorithm,
        rates,
        weights,
        _options(options),
    )
    return float(np.linalg.eigvals(problem.jacobian(w, r)).real.max())


def _newton(
    problem: _Problem, w: _F, rates: tuple[float, ...], iterations: int
) -> tuple[_F, float]:
    """Newton's method on G, each step halved (up to 4 times) until it shrinks max |G|; it
    stops where none does (no zero nearby, or one across a clipping boundary that the
    piecewise-smooth G hides from its Jacobian)."""
    scale = max(1.0, float(np.abs(w).max()))
    g = problem.update(w, rates)
    best = float(np.abs(g).max())
    for _ in range(iterations):
        if best <= 1e-12 * scale:
            break
        jac = problem.jacobian(w, rates, central=False)
        step = np.linalg.lstsq(jac, -g, rcond=None)[0]
        for _ in range(5):
            trial = w + step
            g_trial = problem.update(trial, rates)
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
    iterations: int = 30,
    **options: Unpack[Options],
) -> tuple[_F, float]:
    """A zero of G by Newton's method from ``start`` (default w*): (weights, max |G| there).
    ``quadrature="auto"`` decides at ``start``, for the whole search."""
    iterations = _integer("iterations", iterations, 0)
    problem, w, r = _setup(
        system,
        algorithm,
        rates,
        start,
        _options(options),
    )
    return _newton(problem, w, r, iterations)


def _gain(w: _F, n: int, m: int) -> _F:
    wa = matrix_of(w[: (n + m) * (n + m + 1) // 2], n + m)
    return np.asarray(np.linalg.solve(wa[n:, n:], wa[n:, :n]), dtype=np.float64)


@dataclass(frozen=True)
class Stability:
    """What :func:`stability` measured for one system, algorithm and method."""

    #: The fraction of the protocol's states at which the optimal action -Kx leaves the box
    #: (on ``n_samples`` uniform states of ``seed``).
    clipped_fraction: float
    #: max |G(w*)|, relative to max |w*|: 0 (to rounding or sampling) when w* is a fixed
    #: point.
    residual_at_optimum: float
    #: The largest real part of the Jacobian's eigenvalues at w* (per unit rate).
    max_real_at_optimum: float
    #: The fixed point Newton's method found from w*, max |G| there (relative), and
    #: ||K_hat - K||_F / ||K||_F of its gain.
    fixed_point_residual: float
    fixed_point_gain_error: float
    #: The largest real part of the Jacobian's eigenvalues at that fixed point.
    max_real_at_fixed_point: float
    #: How the expectations were taken: "gauss" (exact) or "monte_carlo".
    quadrature: str = "monte_carlo"

    @property
    def stable(self) -> bool:
        """The fixed point found is one (residual below 1e-6) and attracts the learners."""
        return self.fixed_point_residual < 1e-6 and self.max_real_at_fixed_point < 0


def stability(
    system: LinearQuadratic,
    algorithm: str,
    rates: Mapping[str, float] | None = None,
    **options: Unpack[Options],
) -> Stability:
    """The optimum's and the learners' fixed point's stability under the mean-field ODE
    (arguments as :func:`expected_update`; ``"auto"`` decides at w*)."""
    opts = _options(options)
    problem, w_star, r = _setup(system, algorithm, rates, None, opts)
    scale = max(1.0, float(np.abs(w_star).max()))
    if problem.pts.kind == "monte_carlo":
        states = problem.pts.x
    else:
        states = np.random.default_rng(opts.seed).uniform(
            -1.0, 1.0, (opts.n_samples, system.n_states)
        )
    clipped = float(np.mean(np.abs(states @ system.K.T).max(axis=1) > 1.0))
    residual = float(np.abs(problem.update(w_star, r)).max()) / scale
    eig_star = np.linalg.eigvals(problem.jacobian(w_star, r))
    w_fp, res_fp = _newton(problem, w_star, r, 20)
    n, m = system.n_states, system.n_actions
    try:
        gain_error = float(np.linalg.norm(_gain(w_fp, n, m) - system.K) / np.linalg.norm(system.K))
        # Where Newton took no step (w* is the fixed point), its Jacobian is the one above.
        eig_fp = eig_star if w_fp is w_star else np.linalg.eigvals(problem.jacobian(w_fp, r))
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
        quadrature=problem.pts.kind,
    )


def _at_optimum(problem: _Problem, w: _F, r: tuple[float, ...]) -> tuple[float, float, str]:
    """(max |G(w)| / max(1, max |w|), the largest real part at w, the quadrature), w the
    problem's w*: one problem for every rate, so that its complex steps are taken once."""
    residual = float(np.abs(problem.update(w, r)).max()) / max(1.0, float(np.abs(w).max()))
    top = float(np.linalg.eigvals(problem.jacobian(w, r)).real.max())
    return residual, top, problem.pts.kind


def _methods(phis: Iterable[float]) -> list[tuple[str, float | None]]:
    return [("direct", None), *(("residual", p) for p in phis), ("residual_gradient", None)]


def stability_table(
    system: LinearQuadratic,
    *,
    algorithms: Sequence[str] = ALGORITHMS,
    ratios: Sequence[float] = (1.0, 0.5, 0.3, 0.2, 0.1),
    phis: Sequence[float] = (0.1, 0.25, 0.5),
    k: float = 1.0,
    omega_ratio: float = 1.0,
    quadrature: str = "auto",
    nodes: int = 5,
    n_samples: int = 100_000,
    seed: int = 0,
    explore_prob: float = 0.5,
) -> list[dict[str, Any]]:
    """The optimum's stability for every algorithm and method, one row (a dict with the keys
    :data:`TABLE_COLUMNS`) per (algorithm, method and phi, beta/alpha).

    Each algorithm of ``algorithms`` is run with the direct method, the residual method at
    each phi of ``phis`` and the residual gradient; advantage updating at each
    beta/alpha of ``ratios`` (omega = ``omega_ratio`` alpha), the others (which have no beta)
    once. Columns: ``phi`` the mixing coefficient (0 for the direct method, 1 for the
    residual gradient), ``k`` advantage learning's (else None), ``beta_ratio`` and
    ``omega_ratio`` (None for the algorithms without them), ``residual_at_optimum``
    max |G(w*)| / max(1, max |w*|), ``max_real`` the largest real part of the Jacobian's
    eigenvalues at w* per unit rate, ``stable`` whether w* is a fixed point (residual below
    1e-6) that attracts (``max_real`` < 0), ``quadrature`` how the expectations were taken.
    """
    rows = []
    for name in algorithms:
        algorithm = _algorithm(name)
        au = algorithm == "advantage_updating"
        for method, phi in _methods(phis):
            each: Sequence[float | None] = ratios if au else (None,)
            kk = k if algorithm == "advantage_learning" else None
            opts = _Options(method, phi, kk, quadrature, nodes, n_samples, seed, explore_prob)
            problem, w, _ = _setup(system, algorithm, None, None, opts)
            for ratio in each:
                rates = None if ratio is None else {"beta": ratio, "omega": omega_ratio}
                residual, top, kind = _at_optimum(problem, w, _rates(algorithm, rates))
                rows.append(
                    {
                        "algorithm": algorithm,
                        "method": method,
                        "phi": {"direct": 0.0, "residual_gradient": 1.0}.get(method, phi),
                        "k": k if algorithm == "advantage_learning" else None,
                        "beta_ratio": ratio,
                        "omega_ratio": omega_ratio if au else None,
                        "residual_at_optimum": residual,
                        "max_real": top,
                        "stable": residual < 1e-6 and top < 0,
                        "quadrature": kind,
                    }
                )
    return rows


def beta_boundary(
    system: LinearQuadratic,
    *,
    method: str = "direct",
    phi: float | None = None,
    omega_ratio: float = 1.0,
    low: float = 0.01,
    high: float = 1.0,
    xtol: float = 1e-4,
    quadrature: str = "auto",
    nodes: int = 5,
    n_samples: int = 100_000,
    seed: int = 0,
    explore_prob: float = 0.5,
) -> float | None:
    """The beta/alpha in [``low``, ``high``] at which the largest real part of advantage
    updating's Jacobian at w* crosses 0, by bisection to ``xtol``: below it the optimum
    attracts, above it it repels. None when the largest real part has the same sign at both
    ends (no crossing to bisect). (On a Monte Carlo sample the crossing is the sample's.)"""
    lo, hi, tol = _real("low", low), _real("high", high), _real("xtol", xtol)
    if not (0 < lo < hi and math.isfinite(hi)):
        raise ValueError(f"low and high must satisfy 0 < low < high < inf, got {low!r}, {high!r}")
    if not (math.isfinite(tol) and tol > 0):
        raise ValueError(f"xtol must be a finite number > 0, got {xtol!r}")
    opts = _Options(method, phi, None, quadrature, nodes, n_samples, seed, explore_prob)
    problem, w, _ = _setup(system, "advantage_updating", None, None, opts)

    def top(ratio: float) -> float:
        rates = _rates("advantage_updating", {"beta": ratio, "omega": omega_ratio})
        return _at_optimum(problem, w, rates)[1]

    f_lo, f_hi = top(lo), top(hi)
    if (f_lo < 0) == (f_hi < 0):
        return None
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        if (top(mid) < 0) == (f_lo < 0):
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)
