"""The n-dimensional learners (AdvantageUpdating, QLearning) on LinearQuadratic systems.

What is checked: on the paper's system (n = m = 1) both learn like the 1-D classes; on
systems whose optimal action stays inside the box on the protocol's states they learn to
the criterion (Q-learning the double integrator with R = 20, advantage updating two
decoupled copies of the paper's system); the exact optimum is a fixed point (in the Rust
tests); numbers depend on the seed and a system's index only; bad input is refused.

The caller-driven API (update, normalize, act, the values, the weight setters, pickling) is
checked against plain NumPy versions of the paper's updates (eq. 7, 11-14) written from the
notes, on given weights and transitions; a pickled learner continues bit for bit; corrupt
states and bad arrays are refused, naming the argument, and change nothing.
"""

from __future__ import annotations

import copy
import math
import pickle
from typing import Any

import numpy as np
import pytest

from advantage_updating import (
    AdvantageUpdating,
    LinearQuadratic,
    QLearning,
)


def double_integrator(dt: float, r: float = 20.0) -> LinearQuadratic:
    # R = 20: ||K||_inf < 1, so the greedy action stays inside [-1, 1] on [-1, 1]^2.
    return LinearQuadratic([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], np.eye(2), r, dt=dt)


def test_the_papers_system_learns_as_the_1d_learners_do() -> None:
    paper = LinearQuadratic.preset("paper", dt=0.01)
    ours = AdvantageUpdating(100, system=paper).learn(10_000, tol=0.01)
    theirs = AdvantageUpdating(100, dt=0.01).learn(10_000, tol=0.01)
    assert ours.learned and theirs.learned
    # Different random numbers, the same arithmetic: 1-D learners take ~190 steps here.
    assert 0.7 < ours.steps / theirs.steps < 1.3, (ours.steps, theirs.steps)
    q = QLearning(100, system=paper).learn(100_000, tol=0.01)
    assert q.learned and q.steps > 3 * ours.steps


def test_continuous_time_advantage_updating() -> None:
    ours = AdvantageUpdating(50, system=LinearQuadratic.preset("paper", dt=0.0))
    result = ours.learn(10_000, tol=0.01)
    assert result.learned, result
    np.testing.assert_allclose(ours.policy_gains[:, 0, 0], ours.system.K[0, 0], atol=0.1)


def test_q_learning_learns_the_double_integrator() -> None:
    s = double_integrator(0.1)
    q = QLearning(20, system=s, alpha=0.3)
    result = q.learn(50_000, tol=0.05)
    assert result.learned and not result.diverged, result
    gains = q.policy_gains
    assert gains.shape == (20, 1, 2)
    err = np.linalg.norm(gains - s.K, axis=(1, 2)).mean()
    assert err == pytest.approx(result.policy_error, rel=1e-12)


def test_advantage_updating_learns_two_decoupled_copies_of_the_papers_system() -> None:
    s = LinearQuadratic(np.zeros((2, 2)), np.eye(2), np.eye(2), np.eye(2), dt=0.1)
    au = AdvantageUpdating(20, system=s, alpha=0.03, beta=0.03, omega=0.03)
    result = au.learn(50_000, tol=0.05)
    assert result.learned, result
    assert au.advantage_matrices.shape == (20, 4, 4)
    assert au.value_matrices.shape == (20, 2, 2)
    # V(x) = x'Wv x approaches V* = -x'Px.
    np.testing.assert_allclose(au.value_matrices.mean(axis=0), -s.P, atol=0.15)


def test_the_box_reading_learns_the_papers_system() -> None:
    paper = LinearQuadratic.preset("paper", dt=0.1)
    au = AdvantageUpdating(20, system=paper, maximizer="box")
    assert au.maximizer == "box" and au.learn(10_000, tol=0.05).learned
    assert QLearning(20, system=paper, maximizer="box").learn(10_000, tol=0.05).learned
    two = LinearQuadratic(np.zeros((2, 2)), np.eye(2), np.eye(2), np.eye(2))
    with pytest.raises(ValueError, match="needs a single action"):
        AdvantageUpdating(system=two, maximizer="box")
    with pytest.raises(ValueError, match="maximizer must be 'box' or 'linear'"):
        QLearning(system=paper, maximizer="vertex")


def test_numbers_depend_on_seed_and_index_only() -> None:
    s = double_integrator(0.03)
    a = AdvantageUpdating(6, system=s, seed=3)
    a.learn(200)
    b = AdvantageUpdating(4, system=s, seed=3)
    for _ in range(4):
        b.learn(50)
    np.testing.assert_array_equal(a.advantage_matrices[:4], b.advantage_matrices)
    np.testing.assert_array_equal(a.value_matrices[:4], b.value_matrices)
    assert a.steps_taken == b.steps_taken == 200
    q1 = QLearning(3, system=s, seed=3)
    q2 = QLearning(3, system=s, seed=3)
    # Q-learners start from the advantage learners' A weights.
    np.testing.assert_array_equal(
        q1.q_matrices, AdvantageUpdating(3, system=s, seed=3).advantage_matrices
    )
    q1.learn(100)
    q2.learn(100)
    np.testing.assert_array_equal(q1.q_matrices, q2.q_matrices)


def test_bad_input_is_refused() -> None:
    s = double_integrator(0.1)
    with pytest.raises(ValueError, match="alpha must be a finite number > 0"):
        AdvantageUpdating(system=s, alpha=0.0)
    with pytest.raises(ValueError, match="n_systems must be an integer >= 1"):
        QLearning(0, system=s)
    with pytest.raises(ValueError, match="no continuous-time form"):
        QLearning(system=double_integrator(0.0))
    with pytest.raises(TypeError):
        AdvantageUpdating(10, system="double_integrator")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="tol must be"):
        AdvantageUpdating(system=s).learn(10, tol=-1.0)
    with pytest.raises(ValueError, match="max_steps"):
        AdvantageUpdating(system=s).learn(-1)


@pytest.mark.parametrize("cls", [AdvantageUpdating, QLearning])
def test_one_class_learns_the_papers_system_or_a_linear_quadratic_one(cls: Any) -> None:
    s = double_integrator(0.1)
    paper, general = cls(3), cls(3, system=s)
    # The 1-D defaults are the paper's; with a system, dt and gamma are the system's.
    assert (paper.dt, paper.gamma, paper.maximizer, paper.system) == (0.03, 0.9, "box", None)
    assert (general.dt, general.gamma, general.maximizer) == (0.1, 0.9, "linear")
    assert general.system == s and general.divergence_bound is None
    assert paper.policy_gains.shape == (3,) and general.policy_gains.shape == (3, 1, 2)
    assert paper.act(np.zeros(3)).shape == (3,) and general.act(np.zeros((3, 2))).shape == (3, 1)
    assert "system=LinearQuadratic(n_states=2" in repr(general) and "dt=0.03" in repr(paper)
    for name in ("dt", "gamma"):
        with pytest.raises(ValueError, match=f"{name} must be None with system="):
            cls(system=s, **{name: 0.1})
    with pytest.raises(ValueError, match="divergence_bound must be None with system="):
        cls(system=s, divergence_bound=10.0)
    # What only the 1-D system has says so, and hasattr is False for it.
    for name in ("k1", "w2", "w3", "w4") + (("w1",) if cls is AdvantageUpdating else ()):
        assert hasattr(paper, name) and not hasattr(general, name)
        with pytest.raises(AttributeError, match="belongs to the paper's 1-D system"):
            getattr(general, name)
        if name != "k1":
            with pytest.raises(AttributeError, match="belongs to the paper's 1-D system"):
                setattr(general, name, np.zeros(3))


def test_the_1d_weights_as_matrices() -> None:
    au, q = AdvantageUpdating(4, divergence_bound=10.0), QLearning(4)
    au.learn(50)
    q.learn(50)
    a = au.advantage_matrices
    np.testing.assert_array_equal(a[:, 0, 0], au.w2)
    np.testing.assert_array_equal(a[:, 0, 1] + a[:, 1, 0], au.w3)
    np.testing.assert_array_equal(a[:, 1, 1], au.w4)
    np.testing.assert_array_equal(au.value_matrices[:, 0, 0], au.w1)
    np.testing.assert_array_equal(q.q_matrices[:, 1, 1], q.w4)
    x, u = np.linspace(-1, 1, 4), np.linspace(1, -1, 4)
    z = np.stack([x, u], axis=1)
    np.testing.assert_allclose(au.advantage(x, u), np.einsum("si,sij,sj->s", z, a, z), rtol=1e-14)
    # Set, the matrices give the weights of their quadratic forms, all or nothing.
    m = np.array([[[-1.0, 0.25], [0.25, -2.0]]] * 4)
    au.advantage_matrices = m
    q.q_matrices = m
    for learner in (au, q):
        assert (learner.w2 == -1.0).all() and (learner.w3 == 0.5).all()
        assert (learner.w4 == -2.0).all()
    au.value_matrices = np.full((4, 1, 1), -0.5)
    assert (au.w1 == -0.5).all()
    before = au.advantage_matrices
    with pytest.raises(ValueError, match="symmetric"):
        au.advantage_matrices = np.array([[[-1.0, 0.0], [1.0, -2.0]]] * 4)
    with pytest.raises(ValueError, match="divergence_bound"):
        au.advantage_matrices = m * 100
    with pytest.raises(ValueError, match="shape"):
        au.value_matrices = np.zeros((4, 2, 2))
    np.testing.assert_array_equal(au.advantage_matrices, before)


# --- Plain NumPy versions of the updates, on upper-triangle weights -------------------------
#
# A(x, u) = Sum_{i<=j} w_ij z_i z_j with z = (x, u), V(x) likewise in x: the gradient of
# each is its features z_i z_j (i <= j), and a matrix M has the weights M_ii and M_ij + M_ji.

TOL = 1e-12


def features(z: np.ndarray) -> np.ndarray:
    i, j = np.triu_indices(len(z))
    return z[i] * z[j]


def weights_of(m: np.ndarray) -> np.ndarray:
    i, j = np.triu_indices(m.shape[0])
    return np.where(i == j, m[i, j], m[i, j] + m[j, i])


def matrix_of(w: np.ndarray, k: int) -> np.ndarray:
    i, j = np.triu_indices(k)
    m = np.zeros((k, k))
    m[i, j] = np.where(i == j, w, w / 2)
    m[j, i] = m[i, j]
    return m


def greedy(wa: np.ndarray, x: np.ndarray, m: int, maximizer: str = "linear") -> np.ndarray:
    """The linear reading: the vertex -Wa_uu^-1 Wa_ux x clipped to [-1, 1]^m; the box one
    (m = 1): the best of the end points and, where A is concave in u, the vertex in range."""
    n = len(x)
    a = matrix_of(wa, n + m)
    vertex = -np.linalg.solve(a[n:, n:], a[n:, :n] @ x)
    if maximizer == "linear":
        return np.clip(vertex, -1.0, 1.0)
    candidates = [np.array([-1.0]), np.array([1.0])]
    if a[n, n] < 0 and abs(vertex[0]) <= 1:
        candidates.append(vertex)
    return max(candidates, key=lambda u: quad(wa, np.concatenate([x, u])))


def quad(w: np.ndarray, z: np.ndarray) -> float:
    return float(w @ features(z))


def eq11_12(wa, wv, x, u, r, xn, system, alpha, beta, maximizer="linear"):
    """Updates 11 and 12 (14 and 12 when dt = 0: then xn is not used)."""
    m, dt, gamma = len(u), system.dt, system.gamma
    z = np.concatenate([x, u])
    a_ref_old = quad(wa, np.concatenate([x, greedy(wa, x, m, maximizer)]))
    if dt > 0:
        target = a_ref_old + (r + gamma**dt * quad(wv, xn) - quad(wv, x)) / dt
    else:
        # dV/dt = V'(x) dx/dt = 2 x'Wv (Ax + Bu).
        dv_dt = 2 * x @ matrix_of(wv, len(x)) @ (system.A @ x + system.B @ u)
        target = a_ref_old + r + math.log(gamma) * quad(wv, x) + dv_dt
    wa = wa + alpha * (target - quad(wa, z)) * features(z)
    a_ref_new = quad(wa, np.concatenate([x, greedy(wa, x, m, maximizer)]))
    v_target = quad(wv, x) + (a_ref_new - a_ref_old) / alpha
    wv = wv + beta * (v_target - quad(wv, x)) * features(x)
    return wa, wv


def eq13(wa, x, u, omega, maximizer="linear"):
    z = np.concatenate([x, u])
    a_ref = quad(wa, np.concatenate([x, greedy(wa, x, len(u), maximizer)]))
    return wa + omega * ((quad(wa, z) - a_ref) - quad(wa, z)) * features(z)


def eq7(wq, x, u, r, xn, system, alpha, maximizer="linear"):
    z = np.concatenate([x, u])
    q_next = quad(wq, np.concatenate([xn, greedy(wq, xn, len(u), maximizer)]))
    target = r + system.gamma**system.dt * q_next
    return wq + alpha * (target - quad(wq, z)) * features(z)


# --- Helpers ------------------------------------------------------------------------------


def random_symmetric(rng: np.random.Generator, count: int, k: int, m: int) -> np.ndarray:
    """Symmetric matrices whose u-block is negative definite (the vertex is a maximum),
    with some large cross terms so that some greedy actions are clipped."""
    g = rng.normal(size=(count, k, k))
    mats = (g + g.transpose(0, 2, 1)) / 2
    h = rng.normal(size=(count, m, m))
    mats[:, k - m :, k - m :] = -(h @ h.transpose(0, 2, 1)) - 0.5 * np.eye(m)
    return mats


def transitions(rng: np.random.Generator, count: int, n: int, m: int) -> tuple[np.ndarray, ...]:
    return (
        rng.uniform(-1.0, 1.0, (count, n)),
        rng.uniform(-1.0, 1.0, (count, m)),
        rng.normal(size=count),
        rng.uniform(-1.0, 1.0, (count, n)),
    )


SYSTEMS = {
    "double_integrator": lambda dt: LinearQuadratic.preset("double_integrator", dt=dt),
    "random_3x2": lambda dt: LinearQuadratic.preset(
        "random", dt=dt, n_states=3, n_actions=2, seed=4
    ),
}


def set_random_weights(learner: Any, rng: np.random.Generator, count: int) -> None:
    s = learner.system
    n, m = s.n_states, s.n_actions
    if isinstance(learner, AdvantageUpdating):
        learner.advantage_matrices = random_symmetric(rng, count, n + m, m)
        g = rng.normal(size=(count, n, n))
        learner.value_matrices = g + g.transpose(0, 2, 1)
    else:
        learner.q_matrices = random_symmetric(rng, count, n + m, m)


def state_bits(learner: Any) -> bytes:
    return b"".join(
        part
        if isinstance(part, bytes)
        else part.encode()
        if isinstance(part, str)
        else int(part).to_bytes(8, "little")
        for part in learner.__getstate__()
    )


# --- update, normalize and act against NumPy -----------------------------------------------


@pytest.mark.parametrize("dt", [0.1, 0.01, 0.0])
@pytest.mark.parametrize("name", list(SYSTEMS))
def test_update_is_updates_11_and_12_or_14_and_12(name: str, dt: float) -> None:
    rng = np.random.default_rng(1)
    s = SYSTEMS[name](dt)
    n, m, count, alpha, beta = s.n_states, s.n_actions, 30, 0.3, 0.7
    au = AdvantageUpdating(count, system=s, alpha=alpha, beta=beta, normalizations_per_step=0)
    for _ in range(3):
        set_random_weights(au, rng, count)
        wa = [weights_of(a) for a in au.advantage_matrices]
        wv = [weights_of(v) for v in au.value_matrices]
        x, u, r, xn = transitions(rng, count, n, m)
        au.update(x, u, r, xn if dt > 0 else None)
        for i in range(count):
            want_a, want_v = eq11_12(wa[i], wv[i], x[i], u[i], r[i], xn[i], s, alpha, beta)
            np.testing.assert_allclose(
                weights_of(au.advantage_matrices[i]), want_a, rtol=TOL, atol=TOL
            )
            np.testing.assert_allclose(weights_of(au.value_matrices[i]), want_v, rtol=TOL, atol=TOL)
    assert au.steps_taken == 3 and not au.diverged.any()


@pytest.mark.parametrize("maximizer", ["linear", "box"])
def test_update_follows_the_maximizer(maximizer: str) -> None:
    rng = np.random.default_rng(2)
    s = SYSTEMS["double_integrator"](0.05)
    count = 40
    au = AdvantageUpdating(
        count, system=s, alpha=0.2, beta=0.4, normalizations_per_step=0, maximizer=maximizer
    )
    q = QLearning(count, system=s, alpha=0.6, maximizer=maximizer)
    set_random_weights(au, rng, count)
    # Some systems convex in u, where the readings differ.
    mats = au.advantage_matrices
    mats[::3, 2, 2] = np.abs(mats[::3, 2, 2])
    au.advantage_matrices = mats
    q.q_matrices = mats
    wa = [weights_of(a) for a in mats]
    wv = [weights_of(v) for v in au.value_matrices]
    x, u, r, xn = transitions(rng, count, 2, 1)
    au.update(x, u, r, xn)
    q.update(x, u, r, xn)
    for i in range(count):
        want_a, want_v = eq11_12(wa[i], wv[i], x[i], u[i], r[i], xn[i], s, 0.2, 0.4, maximizer)
        np.testing.assert_allclose(weights_of(au.advantage_matrices[i]), want_a, rtol=TOL, atol=TOL)
        np.testing.assert_allclose(weights_of(au.value_matrices[i]), want_v, rtol=TOL, atol=TOL)
        want_q = eq7(wa[i], x[i], u[i], r[i], xn[i], s, 0.6, maximizer)
        np.testing.assert_allclose(weights_of(q.q_matrices[i]), want_q, rtol=TOL, atol=TOL)


@pytest.mark.parametrize("dt", [0.1, 0.01])
@pytest.mark.parametrize("name", list(SYSTEMS))
def test_update_is_eq_7(name: str, dt: float) -> None:
    rng = np.random.default_rng(3)
    s = SYSTEMS[name](dt)
    n, m, count, alpha = s.n_states, s.n_actions, 30, 0.45
    q = QLearning(count, system=s, alpha=alpha)
    for _ in range(3):
        set_random_weights(q, rng, count)
        wq = [weights_of(a) for a in q.q_matrices]
        x, u, r, xn = transitions(rng, count, n, m)
        q.update(x, u, r, xn)
        for i in range(count):
            want = eq7(wq[i], x[i], u[i], r[i], xn[i], s, alpha)
            np.testing.assert_allclose(weights_of(q.q_matrices[i]), want, rtol=TOL, atol=TOL)
    assert q.steps_taken == 3


@pytest.mark.parametrize("name", list(SYSTEMS))
def test_normalize_is_update_13(name: str) -> None:
    rng = np.random.default_rng(4)
    s = SYSTEMS[name](0.03)
    n, m, count, omega = s.n_states, s.n_actions, 30, 0.6
    au = AdvantageUpdating(count, system=s, omega=omega)
    set_random_weights(au, rng, count)
    wa = [weights_of(a) for a in au.advantage_matrices]
    v_before = au.value_matrices
    x, u, _, _ = transitions(rng, count, n, m)
    au.normalize(x, u)
    for i in range(count):
        want = eq13(wa[i], x[i], u[i], omega)
        np.testing.assert_allclose(weights_of(au.advantage_matrices[i]), want, rtol=TOL, atol=TOL)
    np.testing.assert_array_equal(au.value_matrices, v_before)  # 13 leaves V alone
    assert au.steps_taken == 0  # a normalizing update is not a time step


def test_update_makes_the_normalizing_updates_after_11_and_12() -> None:
    # update() = 11 and 12, then normalizations_per_step updates 13 (at states and actions
    # from the normalizing stream): they leave V alone and drive A_ref towards 0.
    rng = np.random.default_rng(5)
    s = SYSTEMS["double_integrator"](0.1)
    count = 50
    a = AdvantageUpdating(count, system=s, alpha=0.1, normalizations_per_step=0)
    b = AdvantageUpdating(count, system=s, alpha=0.1, normalizations_per_step=50)
    set_random_weights(a, rng, count)
    b.advantage_matrices, b.value_matrices = a.advantage_matrices, a.value_matrices
    x, u, r, xn = transitions(rng, count, 2, 1)
    a.update(x, u, r, xn)
    b.update(x, u, r, xn)
    np.testing.assert_array_equal(a.value_matrices, b.value_matrices)
    probe = rng.uniform(-1, 1, (count, 2))
    assert np.mean(np.abs(b.advantage_ref(probe))) < 0.2 * np.mean(np.abs(a.advantage_ref(probe)))


@pytest.mark.parametrize("name", list(SYSTEMS))
def test_act_and_the_values_are_the_numpy_ones(name: str) -> None:
    rng = np.random.default_rng(6)
    s = SYSTEMS[name](0.03)
    n, m, count = s.n_states, s.n_actions, 60
    au = AdvantageUpdating(count, system=s)
    q = QLearning(count, system=s)
    set_random_weights(au, rng, count)
    q.q_matrices = au.advantage_matrices
    x, u, _, _ = transitions(rng, count, n, m)
    x *= 3.0  # large states: clipped actions
    acts = au.act(x)
    assert acts.shape == (count, m) and acts.dtype == np.float64
    np.testing.assert_array_equal(q.act(x), acts)
    wa = [weights_of(a) for a in au.advantage_matrices]
    wv = [weights_of(v) for v in au.value_matrices]
    want = np.array([greedy(wa[i], x[i], m) for i in range(count)])
    np.testing.assert_allclose(acts, want, rtol=0, atol=TOL)
    assert np.any(np.abs(acts) == 1.0) and np.any(np.abs(acts) < 1.0)
    z = np.concatenate([x, u], axis=1)
    zg = np.concatenate([x, acts], axis=1)
    np.testing.assert_allclose(au.value(x), [quad(wv[i], x[i]) for i in range(count)], rtol=TOL)
    np.testing.assert_allclose(au.advantage(x, u), [quad(wa[i], z[i]) for i in range(count)])
    np.testing.assert_allclose(au.advantage_ref(x), [quad(wa[i], zg[i]) for i in range(count)])
    np.testing.assert_array_equal(q.q_value(x, u), au.advantage(x, u))
    np.testing.assert_array_equal(q.max_q_value(x), au.advantage_ref(x))


def test_act_explores_from_its_own_stream() -> None:
    s = SYSTEMS["random_3x2"](0.03)
    count = 500
    x = np.random.default_rng(7).uniform(-1, 1, (count, 3))
    never = AdvantageUpdating(count, system=s, explore_prob=0.0)
    np.testing.assert_array_equal(never.act(x, explore=True), never.act(x))
    always = AdvantageUpdating(count, system=s, explore_prob=1.0)
    u = always.act(x, explore=True)
    assert np.all(np.abs(u) <= 1) and np.all(u != always.act(x))
    assert abs(np.mean(u)) < 0.05 and abs(np.mean(u**2) - 1 / 3) < 0.03
    half = QLearning(count, system=s, explore_prob=0.5)
    changed = np.any(half.act(x, explore=True) != half.act(x), axis=1)
    assert 0.4 < changed.mean() < 0.6
    # act draws from a stream of its own: learn's numbers do not change.
    a = AdvantageUpdating(5, system=s, seed=2)
    b = AdvantageUpdating(5, system=s, seed=2)
    a.act(x[:5], explore=True)
    a.learn(50)
    b.learn(50)
    np.testing.assert_array_equal(a.advantage_matrices, b.advantage_matrices)


def test_update_from_the_systems_own_transitions_learns() -> None:
    # The caller-driven loop of the protocol: act (exploring), step the system, update.
    s = double_integrator(0.1)
    q = QLearning(10, system=s, alpha=0.3, seed=1)
    rng = np.random.default_rng(8)
    for _ in range(20_000):
        x = rng.uniform(-1, 1, (10, 2))
        u = q.act(x, explore=True)
        xn, r = s.step(x, u)
        q.update(x, u, r, xn)
    assert q.policy_error < 0.1, q.policy_error
    assert q.steps_taken == 20_000


def test_a_diverging_system_is_restored_and_frozen() -> None:
    s = SYSTEMS["double_integrator"](0.1)
    au = AdvantageUpdating(4, system=s, seed=1)
    au.learn(30)
    a0, v0 = au.advantage_matrices, au.value_matrices
    x = np.full((4, 2), 0.5)
    x[2, 0] = 1e200  # its features overflow: system 2's weights would be non-finite
    au.update(x, np.zeros((4, 1)), np.zeros(4), x)
    assert au.diverged.tolist() == [False, False, True, False]
    np.testing.assert_array_equal(au.advantage_matrices[2], a0[2])
    np.testing.assert_array_equal(au.value_matrices[2], v0[2])
    assert np.all(au.value_matrices[[0, 1, 3]] != v0[[0, 1, 3]])
    # Frozen systems are skipped by every later update.
    x = np.full((4, 2), 0.3)
    au.update(x, np.zeros((4, 1)), np.ones(4), x)
    au.normalize(x, np.ones((4, 1)))
    au.learn(10)
    np.testing.assert_array_equal(au.advantage_matrices[2], a0[2])
    q = QLearning(2, system=s)
    x = np.array([[1e200, 0.0], [0.1, 0.2]])
    q.update(x, np.zeros((2, 1)), np.zeros(2), x)
    assert q.diverged.tolist() == [True, False] and np.all(np.isfinite(q.q_matrices))


def test_weight_setters_take_symmetric_finite_matrices_all_or_nothing() -> None:
    s = SYSTEMS["double_integrator"](0.1)
    au = AdvantageUpdating(3, system=s)
    q = QLearning(3, system=s)
    rng = np.random.default_rng(9)
    mats = random_symmetric(rng, 3, 3, 1)
    au.advantage_matrices = mats
    q.q_matrices = mats
    np.testing.assert_array_equal(au.advantage_matrices, mats)
    np.testing.assert_array_equal(q.q_matrices, mats)
    au.value_matrices = [[[1, 2], [2, 3]]] * 3  # lists of integers are real matrices
    assert au.value_matrices.dtype == np.float64 and au.value_matrices[1, 0, 1] == 2.0
    before = state_bits(au)
    asym = mats.copy()
    asym[1, 0, 2] += 1e-3
    huge = mats.copy()
    huge[0, 0, 1] = huge[0, 1, 0] = 1e308  # its weight, M_01 + M_10, overflows
    for value, err, match in [
        (asym, ValueError, r"advantage_matrices must be symmetric: system 1's matrix"),
        (mats[:2], ValueError, r"advantage_matrices must have shape \(3, 3, 3\)"),
        (mats[..., :2], ValueError, "advantage_matrices must have shape"),
        (np.where(mats > 0, np.nan, mats), ValueError, "advantage_matrices must be finite"),
        (huge, ValueError, "advantage_matrices: system 0's entries .* overflow"),
        (mats.astype(complex), TypeError, "advantage_matrices must be an array of real"),
        (np.full((3, 3, 3), "a"), TypeError, "advantage_matrices"),
        (None, TypeError, "advantage_matrices"),
    ]:
        with pytest.raises(err, match=match):
            au.advantage_matrices = value
    with pytest.raises(ValueError, match="value_matrices must be symmetric"):
        au.value_matrices = np.array([[[1.0, 2.0], [0.0, 1.0]]] * 3)
    with pytest.raises(ValueError, match=r"q_matrices must have shape \(3, 3, 3\)"):
        q.q_matrices = np.zeros((3, 2, 2))
    assert state_bits(au) == before
    # Rounding-level asymmetry is accepted: the quadratic form's weights are kept.
    nearly = mats.copy()
    nearly[:, 0, 1] *= 1 + 1e-14
    au.advantage_matrices = nearly
    np.testing.assert_allclose(au.advantage_matrices, (nearly + nearly.transpose(0, 2, 1)) / 2)


# --- Pickling ------------------------------------------------------------------------------


@pytest.mark.parametrize("how", ["deepcopy", *(f"pickle{p}" for p in range(6))])
@pytest.mark.parametrize("cls", [AdvantageUpdating, QLearning])
def test_pickled_learners_continue_bit_for_bit(cls: type, how: str) -> None:
    s = SYSTEMS["random_3x2"](0.05)
    kw: dict[str, Any] = {"alpha": 0.05, "reward_noise_std": 0.2, "explore_prob": 0.3}
    if cls is AdvantageUpdating:
        kw.update(beta=0.05, omega=0.1, normalizations_per_step=2)
    a = cls(6, system=s, seed=8, **kw)
    a.learn(100)
    a.act(np.zeros((6, 3)), explore=True)
    x, u, r, xn = transitions(np.random.default_rng(10), 6, 3, 2)
    a.update(x, u, r, xn)
    if how == "deepcopy":
        b = copy.deepcopy(a)
    else:
        b = pickle.loads(pickle.dumps(a, protocol=int(how.removeprefix("pickle"))))
    assert type(b) is cls and b.system == a.system and repr(b) == repr(a)
    for name in ("n_systems", "seed", "alpha", "reward_noise_std", "explore_prob", "maximizer"):
        assert getattr(b, name) == getattr(a, name), name
    assert b.steps_taken == a.steps_taken == 101
    ra, rb = a.learn(100), b.learn(100)
    assert ra == rb
    assert state_bits(a) == state_bits(b)
    a.update(x, u, r, xn)
    b.update(x, u, r, xn)
    np.testing.assert_array_equal(a.act(x, explore=True), b.act(x, explore=True))
    assert state_bits(a) == state_bits(b)
    if cls is AdvantageUpdating:
        assert (b.beta, b.omega, b.normalizations_per_step) == (0.05, 0.1, 2)
        np.testing.assert_array_equal(a.value_matrices, b.value_matrices)


def test_the_box_reading_and_frozen_systems_survive_pickling() -> None:
    s = LinearQuadratic.preset("paper", dt=0.1)
    a = AdvantageUpdating(3, system=s, maximizer="box")
    x = np.array([[0.5], [1e200], [0.1]])
    a.update(x, np.zeros((3, 1)), np.zeros(3), x)
    b = pickle.loads(pickle.dumps(a))
    assert b.maximizer == "box" and b.diverged.tolist() == [False, True, False]


@pytest.mark.parametrize("cls", [AdvantageUpdating, QLearning])
def test_bad_states_are_refused_and_change_nothing(cls: type) -> None:
    s = SYSTEMS["double_integrator"](0.1)
    learner = cls(4, system=s, seed=3)
    learner.learn(10)
    weights, flags, streams, steps, layout = learner.__getstate__()
    before = learner.__getstate__()
    per_system = 6 + (3 if cls is AdvantageUpdating else 0)
    assert len(weights) == 8 * 4 * per_system and len(streams) == 4 * 5 * 32
    nan = bytearray(weights)
    nan[8:16] = np.float64(np.nan).tobytes()
    inf = bytearray(weights)
    inf[-8:] = np.float64(-np.inf).tobytes()
    zero = bytearray(streams)
    zero[32:64] = bytes(32)
    other = QLearning if cls is AdvantageUpdating else AdvantageUpdating
    for state, match in [
        (cls(5, system=s).__getstate__(), "n_systems = 4"),
        (other(4, system=s).__getstate__(), "does not fit"),
        (cls(4, system=SYSTEMS["random_3x2"](0.1)).__getstate__(), "does not fit"),
        ((bytes(nan), flags, streams, steps, layout), "non-finite"),
        ((bytes(inf), flags, streams, steps, layout), "non-finite"),
        ((weights, b"\x00\x02\x00\x00", streams, steps, layout), "flag"),
        ((weights, flags, bytes(zero), steps, layout), "all-zero generator"),
        ((weights[:-1], flags, streams, steps, layout), "does not fit"),
        ((weights, flags, streams[:-32], steps, layout), "does not fit"),
    ]:
        with pytest.raises(ValueError, match=f"^{cls.__name__}: .*{match}"):
            learner.__setstate__(state)
        assert learner.__getstate__() == before
    for state, err in [
        ((weights, flags, streams, steps), TypeError),
        ((weights, flags, streams, steps, layout, 0), TypeError),
        ((weights, flags, streams, steps, 0), TypeError),
        ((weights, flags, streams, steps, layout.encode()), TypeError),
        ((weights, flags, "streams", steps, layout), TypeError),
        ((weights, flags, streams, 1.5, layout), TypeError),
        ((weights, flags, streams, True, layout), TypeError),
        ([weights, flags, streams, steps, layout], TypeError),
        ("state", TypeError),
        (None, TypeError),
        ((weights, flags, streams, -1, layout), ValueError),
        ((weights, flags, streams, 2**64, layout), ValueError),
    ]:
        with pytest.raises(err, match=f"^{cls.__name__}: .*state"):
            learner.__setstate__(state)
        assert learner.__getstate__() == before
    # bytearrays are bytes.
    learner.__setstate__((bytearray(weights), bytearray(flags), bytearray(streams), steps, layout))
    assert learner.__getstate__() == before
    # A step count that more steps would wrap is refused before anything runs.
    learner.__setstate__((weights, flags, streams, 2**64 - 5, layout))
    with pytest.raises(ValueError, match=r"max_steps: .* overflow"):
        learner.learn(10)
    assert learner.__getstate__()[3] == 2**64 - 5
    learner.learn(3)
    x = np.zeros((4, 2))
    learner.update(x, np.zeros((4, 1)), np.zeros(4), x)
    assert learner.steps_taken == 2**64 - 1
    with pytest.raises(ValueError, match=r"update: .* overflow"):
        learner.update(x, np.zeros((4, 1)), np.zeros(4), x)


# --- Bad input to the caller-driven API ----------------------------------------------------


@pytest.mark.parametrize("cls", [AdvantageUpdating, QLearning])
def test_bad_arrays_are_refused_naming_the_argument(cls: type) -> None:
    s = SYSTEMS["random_3x2"](0.1)
    learner = cls(4, system=s)
    x, u, r, xn = np.zeros((4, 3)), np.zeros((4, 2)), np.zeros(4), np.zeros((4, 3))
    before = state_bits(learner)
    for call, err, match in [
        (lambda: learner.update(x[:3], u, r, xn), ValueError, r"x must have shape \(4, 3\)"),
        (lambda: learner.update(x[:, :2], u, r, xn), ValueError, r"got \(4, 2\)"),
        (lambda: learner.update(x.ravel(), u, r, xn), ValueError, "x must have shape"),
        (lambda: learner.update(x, u[:, :1], r, xn), ValueError, r"u must have shape \(4, 2\)"),
        (lambda: learner.update(x, u, r[:3], xn), ValueError, r"reward must have shape \(4,\)"),
        (lambda: learner.update(x, u, r, xn[None]), ValueError, "x_next must have shape"),
        (
            lambda: learner.update(x, u, r, np.full((4, 3), np.nan)),
            ValueError,
            "x_next must be finite",
        ),
        (lambda: learner.update(x, u + 1.5, r, xn), ValueError, r"u must be in the action bounds"),
        (lambda: learner.update(x, u, r + np.inf, xn), ValueError, "reward must be finite"),
        (
            lambda: learner.update(x.astype(complex), u, r, xn),
            TypeError,
            "x must be an array of real",
        ),
        (lambda: learner.update(x, u > 0, r, xn), TypeError, "u must be an array of real"),
        (lambda: learner.update(x, u, "r", xn), TypeError, "reward must be an array of real"),
        (lambda: learner.update(x, u, r, [[1, 2], [3]]), ValueError, "x_next must be an array"),
        (lambda: learner.act(x[:, :2]), ValueError, r"x must have shape \(4, 3\)"),
        (lambda: learner.act(x, explore="yes"), TypeError, "explore"),
        (lambda: learner.act(np.ma.masked_array(x)), TypeError, "x must not be a masked array"),
    ]:
        with pytest.raises(err, match=match):
            call()
    if cls is AdvantageUpdating:
        calls = [
            (lambda: learner.normalize(x, u * 3 - 2), ValueError, "u must be in the action"),
            (lambda: learner.normalize(x, u[:2]), ValueError, "u must have shape"),
            (lambda: learner.value(x[0]), ValueError, "x must have shape"),
            (lambda: learner.advantage(x, u[:, 0]), ValueError, "u must have shape"),
            (
                lambda: learner.advantage_ref(np.full((4, 3), np.nan)),
                ValueError,
                "x must be finite",
            ),
            (lambda: learner.update(x, u, r), ValueError, "x_next is required when dt > 0"),
        ]
    else:
        calls = [
            (lambda: learner.q_value(x, np.zeros((4, 3))), ValueError, "u must have shape"),
            (lambda: learner.max_q_value(x.T), ValueError, "x must have shape"),
            (lambda: learner.update(x, u, r), TypeError, "x_next"),
        ]
    for call, err, match in calls:
        with pytest.raises(err, match=match):
            call()
    assert state_bits(learner) == before
    # Integer arrays, other float dtypes and nested lists are real numbers.
    learner.update(x.astype(np.int32), u.astype(np.float32).tolist(), [0, 1, 0, 1], xn)
    assert learner.steps_taken == 1


def test_continuous_time_update_takes_no_transition() -> None:
    s = SYSTEMS["double_integrator"](0.0)
    au = AdvantageUpdating(3, system=s)
    x, u, r = np.zeros((3, 2)), np.zeros((3, 1)), np.zeros(3)
    with pytest.raises(ValueError, match="x_next must be None at dt = 0"):
        au.update(x, u, r, x)
    au.update(x, u, r)
    au.update(x, u, r, None)
    assert au.steps_taken == 2
