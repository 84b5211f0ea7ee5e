"""The NumPy baseline of benches/bench_lq_learners.py is the n-dimensional learners' algorithm.

What is checked: on the paper's system (dt = 0.1) the NumPy advantage-updating and
Q-learning versions learn to mean ||K_hat - K|| < 0.05 in about as many steps as the Rust
`AdvantageUpdating` / `QLearning`; one NumPy Q-learning update on given weights and a
given transition is eq. 7 worked out by hand with `LinearQuadratic`'s own `step`, `reward`,
`q_value` and `value`; one NumPy advantage update (11, 12, 13) on the paper's system is the
1-D Rust `AdvantageUpdating`'s; the exact optimum is a fixed point of both NumPy learners.
"""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path

import numpy as np
import pytest

from advantage_updating import (
    AdvantageUpdating,
    LinearQuadratic,
    QLearning,
)

BENCH = Path(__file__).resolve().parents[1] / "benches" / "bench_lq_learners.py"


def _load_bench():
    # The benchmark sets the BLAS thread variables at import: keep them out of the tests'
    # environment (and of the subprocesses other tests start).
    names = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
    saved = {k: os.environ.get(k) for k in names}
    spec = importlib.util.spec_from_file_location("bench_lq_learners", BENCH)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(module)
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    return module


bench = _load_bench()
NumpyLQLearner = bench.NumpyLQLearner


def weights_of(m: np.ndarray) -> np.ndarray:
    """Upper-triangle weights of z'Mz, row by row: M_ii on the diagonal, 2 M_ij off it."""
    i, j = np.triu_indices(len(m))
    return np.where(i == j, m[i, j], m[i, j] + m[j, i])


def double_integrator(dt: float) -> LinearQuadratic:
    # R = 20: ||K||_inf < 1, so the optimal action stays inside [-1, 1] near [-1, 1]^2.
    return LinearQuadratic([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], np.eye(2), 20.0, dt=dt)


@pytest.mark.parametrize("advantage", [True, False], ids=["advantage", "q"])
def test_the_numpy_learners_learn_the_papers_system(advantage: bool) -> None:
    paper = LinearQuadratic.preset("paper", dt=0.1)
    ours = NumpyLQLearner(paper, 50, advantage, seed=0)
    steps, learned = ours.learn(5_000, tol=0.05)
    assert learned and not ours.diverged.any(), steps
    assert ours.policy_error() < 0.05
    if advantage:
        rate = bench.AU_RATE
        rust = AdvantageUpdating(50, system=paper, alpha=rate, beta=rate, omega=rate)
    else:
        rust = QLearning(50, system=paper, alpha=bench.Q_RATE)
    result = rust.learn(5_000, tol=0.05)
    assert result.learned, result
    # Different random numbers, the same algorithm: ~880 (AU) and ~440 (Q) steps each.
    assert 0.67 < steps / result.steps < 1.5, (steps, result.steps)


def test_one_q_learning_update_is_eq_7_by_hand() -> None:
    s = double_integrator(0.1)
    alpha, n = 0.3, 3
    q = NumpyLQLearner(s, n, advantage=False, alpha=alpha)
    rng = np.random.default_rng(1)
    # Symmetric Wq per system, concave in u (Wq_uu < 0), so the max over u' in [-1, 1] of
    # the quadratic is its vertex clipped to the box; the third system's vertex is clipped.
    mats = []
    for i in range(n):
        a = rng.uniform(-1.0, 1.0, (3, 3))
        m = (a + a.T) / 2
        m[2, 2] = -1.5 if i < 2 else -0.05
        mats.append(m)
    q.wa = np.array([weights_of(m) for m in mats])
    w_before = q.wa.copy()
    x = rng.uniform(-1.0, 1.0, (n, 2))
    u = rng.uniform(-1.0, 1.0, (n, 1))
    xn, r = s.step(x, u)
    np.testing.assert_allclose(s.reward(x, u), r, rtol=1e-14)
    np.testing.assert_allclose(q.transition(x, u)[0], xn, rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(q.transition(x, u)[1], r, rtol=1e-12)
    grid = np.linspace(-1.0, 1.0, 200_001)
    deltas = []
    for i, m in enumerate(mats):
        z = np.concatenate([x[i], u[i]])
        q_xu = z @ m @ z
        # max_u' Q(x', u') by brute force over the box, and the greedy u' it is at.
        zg = np.stack([np.full_like(grid, xn[i, 0]), np.full_like(grid, xn[i, 1]), grid], 1)
        values = np.einsum("ki,ij,kj->k", zg, m, zg)
        u_star = np.clip(-(m[2, :2] @ xn[i]) / m[2, 2], -1.0, 1.0)
        assert abs(grid[values.argmax()] - u_star) < 2e-5
        if i == 2:
            assert abs(u_star) == 1.0
        max_q = values.max()
        deltas.append(r[i] + s.step_discount * max_q - q_xu)
    q.update(x, u, r, xn)
    z = np.concatenate([x, u], axis=1)
    phi = q.features(z)
    want = w_before + alpha * np.array(deltas)[:, None] * phi
    np.testing.assert_allclose(q.wa, want, rtol=1e-9, atol=1e-12)
    # Q at the trained point moves by alpha delta ||phi||^2 (the gradient step of eq. 7).
    np.testing.assert_allclose(
        q.quadratic(q.wa, z) - q.quadratic(w_before, z),
        alpha * np.array(deltas) * (phi * phi).sum(axis=1),
        rtol=1e-8,
    )


def test_the_optimum_is_a_fixed_point_of_both_numpy_learners() -> None:
    s = double_integrator(0.1)
    rng = np.random.default_rng(2)
    x = rng.uniform(-1.0, 1.0, (4, 2))
    u = rng.uniform(-1.0, 1.0, (4, 1))
    xn, r = s.step(x, u)
    # Q-learning at Q*: the weights reproduce LinearQuadratic.q_value, and eq. 7's target
    # R + g max_u' Q*(x', u') = R + g V*(x') is Q*(x, u) (Bellman), so nothing moves.
    q = NumpyLQLearner(s, 4, advantage=False, alpha=0.3)
    q.wa = np.tile(weights_of(-s.q_matrix), (4, 1))
    w_star = q.wa.copy()
    z = np.concatenate([x, u], axis=1)
    np.testing.assert_allclose(q.quadratic(q.wa, z), s.q_value(x, u), rtol=1e-12)
    np.testing.assert_allclose(
        q.quadratic(q.wa, np.concatenate([xn, q.greedy(q.wa, xn)], axis=1)), s.value(xn), rtol=1e-12
    )
    np.testing.assert_allclose(r + s.step_discount * s.value(xn), s.q_value(x, u), rtol=1e-10)
    q.update(x, u, r, xn)
    np.testing.assert_allclose(q.wa, w_star, rtol=1e-9, atol=1e-12)
    # Advantage updating at A* and V* (with a normalizing update: A*(x, u*(x)) = 0).
    au = NumpyLQLearner(s, 4, advantage=True, alpha=0.03)
    au.wa = np.tile(weights_of(-s.advantage_matrix), (4, 1))
    au.wv = np.tile(weights_of(-s.P), (4, 1))
    wa_star, wv_star = au.wa.copy(), au.wv.copy()
    np.testing.assert_allclose(au.quadratic(au.wa, z), s.advantage(x, u), rtol=1e-12)
    au.update(x, u, r, xn, zs=rng.uniform(-1.0, 1.0, (4, 3)))
    np.testing.assert_allclose(au.wa, wa_star, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(au.wv, wv_star, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(au.policy_gains(), np.tile(s.K, (4, 1, 1)), rtol=1e-10)
    assert au.policy_error() < 1e-10


def test_one_advantage_update_is_the_1d_rust_learners() -> None:
    paper = LinearQuadratic.preset("paper", dt=0.1)
    n, (alpha, beta, omega) = 4, (0.3, 0.2, 0.1)
    ours = NumpyLQLearner(paper, n, advantage=True, alpha=alpha, beta=beta, omega=omega)
    theirs = AdvantageUpdating(
        n,
        dt=0.1,
        gamma=paper.gamma,
        alpha=alpha,
        beta=beta,
        omega=omega,
        normalizations_per_step=0,
        maximizer="linear",
    )
    rng = np.random.default_rng(3)
    w1 = rng.uniform(-1.5, -0.5, n)
    w2, w3 = rng.uniform(-1.0, 1.0, n), rng.uniform(-2.0, 2.0, n)
    w4 = np.array([-1.2, -0.3, 0.4, -0.8])  # one convex system: its greedy action is clipped
    theirs.w1, theirs.w2, theirs.w3, theirs.w4 = w1, w2, w3, w4
    ours.wv = w1[:, None].copy()
    ours.wa = np.stack([w2, w3, w4], axis=1)
    x, u = rng.uniform(-1.0, 1.0, (n, 1)), rng.uniform(-1.0, 1.0, (n, 1))
    zs = rng.uniform(-1.0, 1.0, (n, 2))
    xn, r = paper.step(x, u)
    ours.update(x, u, r, xn, zs=zs)
    theirs.update(x[:, 0], u[:, 0], r, xn[:, 0])
    theirs.normalize(zs[:, 0], zs[:, 1])
    np.testing.assert_allclose(ours.wv[:, 0], theirs.w1, rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(
        ours.wa, np.stack([theirs.w2, theirs.w3, theirs.w4], axis=1), rtol=1e-10, atol=1e-13
    )
    assert not np.allclose(ours.wa, np.stack([w2, w3, w4], axis=1))


def _matrices(w: np.ndarray, k: int) -> np.ndarray:
    """The symmetric matrices of upper-triangle weights (the inverse of weights_of)."""
    i, j = np.triu_indices(k)
    m = np.zeros((len(w), k, k))
    m[:, i, j] = np.where(i == j, w, w / 2)
    m[:, j, i] = m[:, i, j]
    return m


@pytest.mark.parametrize(
    ("name", "advantage", "method", "phi"),
    [v for v in bench.LEARNERS if v[2] != "direct" or v[1] == "al"],
    ids=[v[0] for v in bench.LEARNERS if v[2] != "direct" or v[1] == "al"],
)
def test_the_numpy_residual_forms_are_the_rust_learners(
    name: str, advantage: bool | str, method: str, phi: float | str | None
) -> None:
    # The benchmark's NumPy versions of Baird's residual forms and of advantage learning do
    # the Rust learners' arithmetic: a few updates from the same weights and transitions
    # (clipped greedy actions included), with the normalizing update 13 at a fixed phi.
    s = double_integrator(0.1)
    n, rng = 5, np.random.default_rng(4)
    ours = bench.numpy_learner(s, n, advantage, method=method, phi=phi)
    theirs = bench.rust_learner(s, n, advantage, method=method, phi=phi)
    if advantage is True:
        theirs = AdvantageUpdating(
            n,
            system=s,
            alpha=ours.alpha,
            beta=ours.beta,
            omega=ours.omega,
            normalizations_per_step=0,
            **bench._options(method, phi),
        )
    mats = []
    for i in range(n):
        a = rng.uniform(-1.0, 1.0, (3, 3))
        m = (a + a.T) / 2
        m[2, 2] = -1.5 if i < 3 else -0.05  # the last two systems' greedy actions clip
        mats.append(m)
    ours.wa = np.array([weights_of(m) for m in mats])
    matrices = "q_matrices" if advantage is False else "advantage_matrices"
    setattr(theirs, matrices, _matrices(ours.wa, 3))
    if advantage is True:
        ours.wv = np.array([weights_of(-np.eye(2) * c) for c in rng.uniform(1, 3, n)])
        theirs.value_matrices = _matrices(ours.wv, 2)
    normalize = advantage is True and phi != "auto"
    moved = False
    for _ in range(8 if phi == "auto" else 3):
        x, u = rng.uniform(-1.0, 1.0, (n, 2)), rng.uniform(-1.0, 1.0, (n, 1))
        xn, r = s.step(x, u)
        zs = rng.uniform(-1.0, 1.0, (n, 3)) if normalize else None
        used = ours.mix()
        moved |= bool((used > ours.mu).any())
        ours.update(x, u, r, xn, zs)
        theirs.update(x, u, r, xn)
        if normalize:
            theirs.normalize(zs[:, :2], zs[:, 2:])
        scale = np.abs(ours.wa).max()
        np.testing.assert_allclose(
            _matrices(ours.wa, 3), getattr(theirs, matrices), rtol=0, atol=1e-11 * scale
        )
        if advantage is True:
            np.testing.assert_allclose(
                _matrices(ours.wv, 2), theirs.value_matrices, rtol=0, atol=1e-11 * scale
            )
    if phi == "auto":
        # The phi of the last step (Baird's rule from the traces before it).
        np.testing.assert_allclose(used, theirs.phi_auto, rtol=0, atol=1e-9)
        assert moved  # the rule moved some phi off its floor, mu, at some step
