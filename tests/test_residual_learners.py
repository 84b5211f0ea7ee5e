"""Baird's residual algorithms (1995) and advantage learning on the n-dimensional learners.

The oracle is a plain NumPy version of one update of each algorithm (advantage updating
11/14 and 12 with the normalization 13, Q-learning's eq. 7, advantage learning), written
here from the project's spec of the methods (direct, residual with a fixed or automatic
phi, residual gradient): the learners are driven with ``update`` (and ``normalize``) from
random weights set through the matrix setters, on random transitions, and must agree to
1e-12 relative. The residual-gradient step is checked against central differences of the
NumPy residual (it is gradient descent on delta^2 / 2 at unclipped points); advantage
learning with k dt = 1 is Q-learning; runs are deterministic and survive pickling; bad
arguments are refused naming the argument.
"""

from __future__ import annotations

import pickle
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pytest

from advantage_updating import AdvantageLearning, AdvantageUpdating, LinearQuadratic, QLearning

GAMMA = 0.9


def double_integrator(dt: float) -> LinearQuadratic:
    return LinearQuadratic([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], np.eye(2), 20.0, dt=dt)


def random_system(dt: float) -> LinearQuadratic:
    return LinearQuadratic.preset("random", n_states=3, n_actions=2, seed=4, dt=dt)


# --- the oracle: weights as upper-triangle vectors (w_ii = M_ii, w_ij = 2 M_ij) -------------


def tri(f: np.ndarray) -> np.ndarray:
    return f[np.triu_indices(f.shape[0])]


def feat(z: np.ndarray) -> np.ndarray:
    """phi(z) = (z_i z_j)_{i<=j}."""
    return tri(np.outer(z, z))


def weights(m: np.ndarray) -> np.ndarray:
    return tri(2 * m - np.diag(np.diag(m)))


def matrix(w: np.ndarray, k: int) -> np.ndarray:
    up = np.zeros((k, k))
    up[np.triu_indices(k)] = w
    return (up + up.T) / 2


def quad(w: np.ndarray, z: np.ndarray) -> float:
    return float(w @ feat(z))


def greedy(wa: np.ndarray, x: np.ndarray, m: int, box: bool) -> np.ndarray:
    n = len(x)
    mat = matrix(wa, n + m)
    uu, ux = mat[n:, n:], mat[n:, :n]
    if box:
        c1, c2 = 2 * float(ux[0] @ x), float(uu[0, 0])

        def value(u: float) -> float:
            return u * (c1 + c2 * u)

        best = 1.0 if value(1.0) >= value(-1.0) else -1.0
        vertex = -c1 / (2 * c2)
        if c2 < 0 and abs(vertex) <= 1 and value(vertex) >= value(best):
            best = vertex
        return np.array([best])
    return np.clip(-np.linalg.solve(uu, ux @ x), -1, 1)


@dataclass
class Oracle:
    """One system's learner, in NumPy."""

    algorithm: str
    system: LinearQuadratic
    method: str
    phi: float | str | None
    wa: np.ndarray
    wv: np.ndarray
    alpha: float = 0.3
    beta: float = 0.2
    omega: float = 0.25
    k: float = 1.0
    mu: float = 0.1
    trace: float = 0.01
    box: bool = False
    t_d: np.ndarray = field(default_factory=lambda: np.zeros(0))
    t_rg: np.ndarray = field(default_factory=lambda: np.zeros(0))
    last_phi: float = 0.0

    def __post_init__(self) -> None:
        size = len(self.wa) + len(self.wv)
        self.t_d, self.t_rg = np.zeros(size), np.zeros(size)

    def step_phi(self) -> float:
        if self.method == "direct":
            return 0.0
        if self.method == "residual_gradient":
            return 1.0
        if self.phi != "auto":
            assert isinstance(self.phi, float)
            return self.phi
        a, b = self.t_d @ self.t_rg, self.t_rg @ self.t_rg
        phi0 = 0.0 if a >= 0 else a / (a - b)
        return min(1.0, phi0 + self.mu)

    def delta(self, wa, wv, x, u, r, xn) -> float:
        """The residual of the update as a function of the weights, the greedy actions at
        the given weights' reading held as they are computed (for the finite differences,
        at unclipped points)."""
        return self._parts(wa, wv, x, u, r, xn)[0]

    def _parts(self, wa, wv, x, u, r, xn):
        s, m = self.system, len(u)
        dt, g = s.dt, GAMMA**s.dt
        z = np.concatenate([x, u])
        zg = np.concatenate([x, greedy(wa, x, m, self.box)])
        if self.algorithm == "au":
            if dt > 0:
                td = (r + g * quad(wv, xn) - quad(wv, x)) / dt
                y, d = (xn - x) / dt, (1 - g) / dt
            else:
                y = s.A @ x + s.B @ u
                td = r + np.log(GAMMA) * quad(wv, x) + 2 * x @ matrix(wv, len(x)) @ y
                d = -np.log(GAMMA)
            delta = quad(wa, zg) + td - quad(wa, z)
            gtd = tri(
                -d * np.outer(x, x) + g * (np.outer(x, y) + np.outer(y, x) + dt * np.outer(y, y))
            )
            return delta, z, zg, gtd, None
        zn = np.concatenate([xn, greedy(wa, xn, m, self.box)])
        if self.algorithm == "q":
            delta = r + g * quad(wa, zn) - quad(wa, z)
            return delta, z, zg, g * feat(zn), zn
        kdt = self.k * dt
        amax, amax_n = quad(wa, zg), quad(wa, zn)
        delta = amax + (r + g * amax_n - amax) / kdt - quad(wa, z)
        grad = (1 - 1 / kdt) * feat(zg) + (g / kdt) * feat(zn)
        return delta, z, zg, grad, zn

    def update(self, x, u, r, xn) -> None:
        phi = self.step_phi()
        delta, z, zg, grad, _ = self._parts(self.wa, self.wv, x, u, r, xn)
        a = self.alpha * delta
        fz = feat(z)
        if self.algorithm == "au":
            fg = feat(zg)
            wa = self.wa + a * (fz - phi * fg)
            # Baird's mix: update 12's direct change is the one the direct A step makes.
            wd = self.wa + a * fz
            aref_d = quad(wd, np.concatenate([x, greedy(wd, x, len(u), self.box)]))
            dv_d = self.beta * (aref_d - quad(self.wa, zg)) / self.alpha * feat(x)
            dv_rg = -self.beta * delta * grad
            self.wv = self.wv + (1 - phi) * dv_d + phi * dv_rg
            dw_d = np.concatenate([a * fz, dv_d])
            dw_rg = np.concatenate([a * (fz - fg), dv_rg])
        else:
            wa = self.wa + a * (fz - phi * grad)
            dw_d, dw_rg = a * fz, a * (fz - grad)
        self.wa = wa
        if self.phi == "auto":
            self.t_d = (1 - self.trace) * self.t_d + self.trace * dw_d
            self.t_rg = (1 - self.trace) * self.t_rg + self.trace * dw_rg
            self.last_phi = phi

    def normalize(self, x, u) -> None:
        phi = self.step_phi()
        zn = np.concatenate([x, u])
        zg = np.concatenate([x, greedy(self.wa, x, len(u), self.box)])
        self.wa = self.wa - self.omega * quad(self.wa, zg) * ((1 - phi) * feat(zn) + phi * feat(zg))


# --- learners and random inputs -------------------------------------------------------------

CLASSES = {"au": AdvantageUpdating, "q": QLearning, "al": AdvantageLearning}
METHODS: list[tuple[str, float | str | None]] = [
    ("direct", None),
    ("residual", 0.3),
    ("residual", "auto"),
    ("residual_gradient", None),
]


def learner(o: Oracle, n_systems: int) -> Any:
    kw: dict[str, Any] = {"system": o.system, "alpha": o.alpha, "method": o.method, "seed": 5}
    if o.phi is not None:
        kw["phi"] = o.phi
    if o.phi == "auto":
        kw.update(mu=o.mu, trace=o.trace)
    kw["maximizer"] = "box" if o.box else "linear"
    if o.algorithm == "au":
        kw.update(beta=o.beta, omega=o.omega, normalizations_per_step=0)
    if o.algorithm == "al":
        kw["k"] = o.k
    return CLASSES[o.algorithm](n_systems, **kw)


def a_matrices(learner: Any) -> np.ndarray:
    return learner.q_matrices if isinstance(learner, QLearning) else learner.advantage_matrices


def random_weights(rng: np.random.Generator, n: int, m: int) -> tuple[np.ndarray, np.ndarray]:
    """Wa with a negative definite Wa_uu and a small Wa_ux (the vertex inside the box on
    |x| <= 1), and a negative definite Wv."""
    p = n + m
    g = rng.normal(size=(p, p))
    ma = -(g @ g.T) / p - 0.5 * np.eye(p)
    ma[n:, :n] *= 0.3
    ma[:n, n:] = ma[n:, :n].T
    h = rng.normal(size=(n, n))
    return ma, -(h @ h.T) / n - 0.5 * np.eye(n)


def setup(
    algorithm: str,
    system: LinearQuadratic,
    method: str,
    phi: Any,
    *,
    n_systems: int = 4,
    box: bool = False,
    k: float = 1.0,
    seed: int = 0,
) -> tuple[Any, list[Oracle]]:
    rng = np.random.default_rng(seed)
    n, m = system.n_states, system.n_actions
    mats = [random_weights(rng, n, m) for _ in range(n_systems)]
    oracles = [
        Oracle(
            algorithm,
            system,
            method,
            phi,
            weights(ma),
            weights(mv) if algorithm == "au" else np.zeros(0),
            box=box,
            k=k,
        )
        for ma, mv in mats
    ]
    lr = learner(oracles[0], n_systems)
    ma_all = np.array([ma for ma, _ in mats])
    if algorithm == "q":
        lr.q_matrices = ma_all
    else:
        lr.advantage_matrices = ma_all
    if algorithm == "au":
        lr.value_matrices = np.array([mv for _, mv in mats])
    return lr, oracles


def assert_agrees(lr: Any, oracles: list[Oracle]) -> None:
    n_sys = len(oracles)
    got_a = a_matrices(lr)
    for i, o in enumerate(oracles):
        k = got_a.shape[1]
        np.testing.assert_allclose(
            weights(got_a[i]), o.wa, rtol=1e-12, atol=1e-12 * np.abs(o.wa).max()
        )
        if o.algorithm == "au":
            got_v = weights(lr.value_matrices[i])
            np.testing.assert_allclose(got_v, o.wv, rtol=1e-12, atol=1e-12 * np.abs(o.wv).max())
        assert k == o.system.n_states + o.system.n_actions
        # The weights agree to rounding only: carry on from the same ones, so that each
        # step is compared, not the growth of rounding over steps.
        o.wa = weights(got_a[i])
        if o.algorithm == "au":
            o.wv = weights(lr.value_matrices[i])
    if oracles[0].phi == "auto":
        np.testing.assert_allclose(
            lr.phi_auto, [o.last_phi for o in oracles], rtol=1e-12, atol=1e-15
        )
    assert not lr.diverged.any() and len(lr.diverged) == n_sys


def drive(
    lr: Any,
    oracles: list[Oracle],
    steps: int,
    rng: np.random.Generator,
    *,
    normalize: bool = False,
    scale: float = 1.0,
) -> None:
    s = oracles[0].system
    n, m, ns = s.n_states, s.n_actions, len(oracles)
    for _ in range(steps):
        x = rng.uniform(-1, 1, (ns, n)) * scale
        u = rng.uniform(-1, 1, (ns, m))
        r = rng.normal(size=ns)
        xn = x + 0.1 * rng.normal(size=(ns, n))
        continuous = s.dt == 0
        lr.update(x, u, r, None if continuous else xn)
        for i, o in enumerate(oracles):
            o.update(x[i], u[i], r[i], xn[i])
        if normalize:
            xq, uq = rng.uniform(-1, 1, (ns, n)), rng.uniform(-1, 1, (ns, m))
            lr.normalize(xq, uq)
            for i, o in enumerate(oracles):
                o.normalize(xq[i], uq[i])
        assert_agrees(lr, oracles)


KERNELS = [
    ("au", double_integrator(0.1)),
    ("au", double_integrator(0.0)),
    ("au", random_system(0.05)),
    ("q", double_integrator(0.1)),
    ("q", random_system(0.05)),
    ("al", double_integrator(0.1)),
    ("al", random_system(0.05)),
]


@pytest.mark.parametrize(("method", "phi"), METHODS)
@pytest.mark.parametrize(("algorithm", "system"), KERNELS)
def test_update_is_the_numpy_update(
    algorithm: str, system: LinearQuadratic, method: str, phi: Any
) -> None:
    k = 3.0 if algorithm == "al" else 1.0
    lr, oracles = setup(algorithm, system, method, phi, k=k)
    drive(lr, oracles, 15, np.random.default_rng(1), normalize=algorithm == "au")


@pytest.mark.parametrize(("method", "phi"), METHODS)
@pytest.mark.parametrize("algorithm", ["au", "q", "al"])
def test_update_with_the_box_reading(algorithm: str, method: str, phi: Any) -> None:
    lr, oracles = setup(algorithm, double_integrator(0.1), method, phi, box=True, k=2.0)
    drive(lr, oracles, 15, np.random.default_rng(2), normalize=algorithm == "au")


@pytest.mark.parametrize("algorithm", ["au", "q", "al"])
@pytest.mark.parametrize("dt", [0.1, 0.0])
def test_residual_gradient_is_gradient_descent_on_the_squared_residual(
    algorithm: str, dt: float
) -> None:
    if dt == 0 and algorithm != "au":
        pytest.skip("only advantage updating has a continuous-time form")
    system = random_system(dt) if dt > 0 else double_integrator(0.0)
    k = 4.0 if algorithm == "al" else 1.0
    lr, oracles = setup(algorithm, system, "residual_gradient", None, n_systems=3, k=k)
    rng = np.random.default_rng(3)
    n, m = system.n_states, system.n_actions
    x = rng.uniform(-0.5, 0.5, (3, n))
    u = rng.uniform(-1, 1, (3, m))
    r = rng.normal(size=3)
    xn = x + 0.05 * rng.normal(size=(3, n))
    before = [(o.wa.copy(), o.wv.copy()) for o in oracles]
    lr.update(x, u, r, None if dt == 0 else xn)
    got_a = a_matrices(lr)
    for i, o in enumerate(oracles):
        wa, wv = before[i]
        # Unclipped greedy actions at x and x': the maximum's gradient is exact there.
        assert np.all(np.abs(greedy(wa, x[i], m, False)) < 1)
        assert np.all(np.abs(greedy(wa, xn[i], m, False)) < 1)
        w = np.concatenate([wa, wv])
        na = len(wa)

        def loss(w: np.ndarray, i: int = i, o: Oracle = o, na: int = na) -> float:
            return 0.5 * o.delta(w[:na], w[na:], x[i], u[i], r[i], xn[i]) ** 2

        h = 1e-6
        grad = np.array([(loss(w + h * e) - loss(w - h * e)) / (2 * h) for e in np.eye(len(w))])
        step_a = weights(got_a[i]) - wa
        np.testing.assert_allclose(step_a, -o.alpha * grad[:na], rtol=1e-6, atol=1e-9)
        if algorithm == "au":
            step_v = weights(lr.value_matrices[i]) - wv
            np.testing.assert_allclose(step_v, -o.beta * grad[na:], rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize(("method", "phi"), METHODS)
def test_advantage_learning_with_k_dt_1_is_q_learning(method: str, phi: Any) -> None:
    dt = 0.1
    system = double_integrator(dt)
    kw: dict[str, Any] = {"system": system, "alpha": 0.5, "seed": 3, "method": method}
    if phi is not None:
        kw["phi"] = phi
    al = AdvantageLearning(20, k=1 / dt, **kw)
    q = QLearning(20, **kw)
    # The same initial weights (and, below, the same draws).
    np.testing.assert_array_equal(al.advantage_matrices, q.q_matrices)
    for _ in range(4):
        al.learn(10)
        q.learn(10)
        np.testing.assert_allclose(al.advantage_matrices, q.q_matrices, rtol=1e-12, atol=1e-13)
        if phi == "auto":
            np.testing.assert_allclose(al.phi_auto, q.phi_auto, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize(("method", "phi"), METHODS[1:])
@pytest.mark.parametrize("algorithm", ["au", "q", "al"])
def test_same_seed_same_bits_and_pickling_continues(algorithm: str, method: str, phi: Any) -> None:
    kw: dict[str, Any] = {
        "system": random_system(0.05),
        "method": method,
        "seed": 9,
        "reward_noise_std": 0.3,
        "alpha": 0.05,
    }
    if phi is not None:
        kw["phi"] = phi
    cls = CLASSES[algorithm]
    a, b = cls(30, **kw), cls(30, **kw)
    a.learn(40)
    b.learn(40)
    assert pickle.dumps(a) == pickle.dumps(b)
    c = pickle.loads(pickle.dumps(a))
    assert (c.method, c.phi, c.mu, c.trace) == (a.method, a.phi, a.mu, a.trace)
    a.learn(25)
    c.learn(25)
    assert a.__getstate__() == c.__getstate__()
    np.testing.assert_array_equal(a_matrices(a), a_matrices(c))
    if phi == "auto":
        np.testing.assert_array_equal(a.phi_auto, c.phi_auto)
        assert np.all((a.phi_auto >= a.mu) & (a.phi_auto <= 1))
    assert repr(a).split(" after ")[0] == repr(c).split(" after ")[0]


def test_a_corrupt_auto_state_is_refused_and_changes_nothing() -> None:
    lr = AdvantageUpdating(3, system=double_integrator(0.1), method="residual")
    lr.learn(5)
    weights_b, flags, gens, steps, layout = lr.__getstate__()
    before = lr.__getstate__()
    bad_phi = weights_b[:-8] + np.float64(1.5).tobytes()
    with pytest.raises(ValueError, match="phi_mix"):
        lr.__setstate__((bad_phi, flags, gens, steps, layout))
    nan = weights_b[:-32] + np.float64(np.nan).tobytes() + weights_b[-24:]  # a trace
    with pytest.raises(ValueError, match="non-finite"):
        lr.__setstate__((nan, flags, gens, steps, layout))
    # A direct learner's state does not fit a learner with traces.
    direct = AdvantageUpdating(3, system=double_integrator(0.1))
    with pytest.raises(ValueError, match="does not fit"):
        lr.__setstate__(direct.__getstate__())
    assert lr.__getstate__() == before


BAD = [
    ({"method": "foo"}, "method"),
    ({"method": "residual", "phi": 1.5}, "phi"),
    ({"method": "residual", "phi": -0.1}, "phi"),
    ({"method": "residual", "phi": "sometimes"}, "phi"),
    ({"method": "direct", "phi": 0.5}, "phi"),
    ({"method": "residual_gradient", "phi": 0.5}, "phi"),
    ({"method": "residual", "mu": 1.5}, "mu"),
    ({"method": "residual", "mu": -0.5}, "mu"),
    ({"method": "residual", "trace": 0.0}, "trace"),
    ({"method": "residual", "trace": 2.0}, "trace"),
]


@pytest.mark.parametrize(("kwargs", "name"), BAD)
@pytest.mark.parametrize("cls", [AdvantageUpdating, QLearning, AdvantageLearning])
def test_bad_arguments_name_the_argument(cls: Any, kwargs: dict[str, Any], name: str) -> None:
    with pytest.raises(ValueError, match=name):
        cls(2, system=double_integrator(0.1), **kwargs)


@pytest.mark.parametrize("k", [0.0, -1.0, float("inf"), float("nan"), 1e-320])
def test_advantage_learning_refuses_a_bad_k(k: float) -> None:
    with pytest.raises(ValueError, match="k"):
        AdvantageLearning(2, system=double_integrator(0.1), k=k)


def test_advantage_learning_refuses_dt_0() -> None:
    with pytest.raises(ValueError, match="dt"):
        AdvantageLearning(2, system=double_integrator(0.0))


@pytest.mark.parametrize("cls", [AdvantageUpdating, QLearning])
def test_the_1d_learners_are_direct_only(cls: Any) -> None:
    with pytest.raises(ValueError, match=r"system=LinearQuadratic\.preset\(\"paper\"\)"):
        cls(2, method="residual")
    with pytest.raises(ValueError, match="phi"):
        cls(2, phi=0.5)
    assert cls(2).method == "direct" and cls(2).phi is None and cls(2).phi_auto is None


def test_attributes() -> None:
    s = double_integrator(0.1)
    a = AdvantageUpdating(2, system=s, method="residual")
    assert (a.method, a.phi, a.mu, a.trace) == ("residual", "auto", 0.1, 0.01)
    assert a.phi_auto is not None and list(a.phi_auto) == [0.0, 0.0]
    q = QLearning(2, system=s, method="residual", phi=0.25)
    assert (q.method, q.phi, q.mu, q.trace, q.phi_auto) == ("residual", 0.25, None, None, None)
    al = AdvantageLearning(2, system=s, k=2.0, method="residual_gradient")
    assert (al.method, al.phi, al.k, al.maximizer) == ("residual_gradient", 1.0, 2.0, "linear")
    assert "method='residual_gradient'" in repr(al) and "k=2" in repr(al)
    x = np.array([[0.3, -0.2], [0.1, 0.5]])
    np.testing.assert_array_equal(al.value(x), al.advantage(x, al.act(x)))
    assert al.policy_gains.shape == (2, 1, 2)
    r = al.learn(3, tol=1e-9)
    assert r.steps == 3 and not r.learned and al.steps_taken == 3
