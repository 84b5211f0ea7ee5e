"""The batched learners against plain NumPy versions of the paper's updates (eq. 7, 11-14),
brute force, the exact solution, and on bad input."""

import copy
import math
import os
import pickle
import signal
import threading
import time

import numpy as np
import pytest

from advantage_updating import AdvantageUpdating, LearnResult, LQRSolution, QLearning, lqr_step

GAMMA = 0.9
TOL = 1e-12  # the updates are a few dozen flops: the NumPy versions agree to rounding


# --- Plain NumPy versions of the paper's equations, written from the notes, not the Rust ---


def quad(w2, w3, w4, x, u):
    return w2 * x**2 + w3 * x * u + w4 * u**2


def max_over_actions(w2, w3, w4, x):
    """max over u in [-1, 1]: the better end point, or the vertex where it is a maximum."""
    best = np.maximum(quad(w2, w3, w4, x, -1.0), quad(w2, w3, w4, x, 1.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        vertex = -w3 * x / (2.0 * w4)
    inside = (w4 < 0) & (np.abs(vertex) <= 1.0)
    at_vertex = quad(w2, w3, w4, x, np.where(inside, vertex, 0.0))
    return np.where(inside, np.maximum(best, at_vertex), best)


def linear_action(w2, w3, w4, x):
    """The linear reading's greedy action: u = clip(-w3 x / (2 w4), -1, 1), with the gain
    k_hat = w3 / (2 w4) infinite at w4 = 0 (signed zero), and u = 0 where -k_hat x is
    undefined."""
    with np.errstate(divide="ignore", invalid="ignore"):
        v = -(w3 / (2.0 * w4)) * x
    return np.where(np.isnan(v), 0.0, np.clip(v, -1.0, 1.0))


def linear_max(w2, w3, w4, x):
    """The linear reading's "maximum": the quadratic at the linear policy's action."""
    return quad(w2, w3, w4, x, linear_action(w2, w3, w4, x))


MAXIMUM = {"box": max_over_actions, "linear": linear_max}


def eq11_12(w, x, u, r, xn, dt, gamma, alpha, beta, maximum=max_over_actions):
    w1, w2, w3, w4 = w
    a_ref_old = maximum(w2, w3, w4, x)
    target = a_ref_old + (r + gamma**dt * w1 * xn**2 - w1 * x**2) / dt
    err = target - quad(w2, w3, w4, x, u)
    w2n, w3n, w4n = w2 + alpha * err * x**2, w3 + alpha * err * x * u, w4 + alpha * err * u**2
    a_ref_new = maximum(w2n, w3n, w4n, x)
    w1n = w1 + beta * ((w1 * x**2 + (a_ref_new - a_ref_old) / alpha) - w1 * x**2) * x**2
    return w1n, w2n, w3n, w4n


def eq14_12(w, x, u, r, gamma, alpha, beta, maximum=max_over_actions):
    w1, w2, w3, w4 = w
    a_ref_old = maximum(w2, w3, w4, x)
    dv_dt = 2.0 * w1 * x * u  # V'(x) dx/dt with dx/dt = u
    target = a_ref_old + r + math.log(gamma) * w1 * x**2 + dv_dt
    err = target - quad(w2, w3, w4, x, u)
    w2n, w3n, w4n = w2 + alpha * err * x**2, w3 + alpha * err * x * u, w4 + alpha * err * u**2
    a_ref_new = maximum(w2n, w3n, w4n, x)
    w1n = w1 + beta * (a_ref_new - a_ref_old) / alpha * x**2
    return w1n, w2n, w3n, w4n


def eq13(w, x, u, omega, maximum=max_over_actions):
    w1, w2, w3, w4 = w
    err = (quad(w2, w3, w4, x, u) - maximum(w2, w3, w4, x)) - quad(w2, w3, w4, x, u)
    return w1, w2 + omega * err * x**2, w3 + omega * err * x * u, w4 + omega * err * u**2


def eq7(w, x, u, r, xn, dt, gamma, alpha, maximum=max_over_actions):
    w2, w3, w4 = w
    err = r + gamma**dt * maximum(w2, w3, w4, xn) - quad(w2, w3, w4, x, u)
    return w2 + alpha * err * x**2, w3 + alpha * err * x * u, w4 + alpha * err * u**2


# --- Helpers ---


def random_weights(rng, n, k):
    w = rng.uniform(-2.0, 2.0, size=(k, n))
    w[-1, : n // 8] = 0.0  # w4 = 0: the linear case
    return w


def random_transitions(rng, n):
    return (
        rng.uniform(-1.5, 1.5, n),
        rng.uniform(-1.0, 1.0, n),
        rng.normal(size=n),
        rng.uniform(-1.5, 1.5, n),
    )


def set_weights(learner, w, names):
    for name, value in zip(names, w, strict=True):
        setattr(learner, name, value)


def weights(learner, names):
    return [getattr(learner, name) for name in names]


AU_W = ("w1", "w2", "w3", "w4")
Q_W = ("w2", "w3", "w4")


def bits(learner, names):
    return b"".join(getattr(learner, n).tobytes() for n in names)


# --- Every update against its NumPy version ---


@pytest.mark.parametrize("maximizer", ["box", "linear"])
@pytest.mark.parametrize("dt", [0.3, 0.03, 1e-3])
def test_updates_11_and_12(dt, maximizer):
    rng = np.random.default_rng(1)
    n, alpha, beta = 200, 0.3, 0.7
    au = AdvantageUpdating(
        n, dt, GAMMA, alpha, beta, 0.5, normalizations_per_step=0, maximizer=maximizer
    )
    for _ in range(5):
        w = random_weights(rng, n, 4)
        set_weights(au, w, AU_W)
        x, u, r, xn = random_transitions(rng, n)
        au.update(x, u, r, xn)
        expected = eq11_12(w, x, u, r, xn, dt, GAMMA, alpha, beta, MAXIMUM[maximizer])
        for got, want in zip(weights(au, AU_W), expected, strict=True):
            np.testing.assert_allclose(got, want, rtol=TOL, atol=TOL)


@pytest.mark.parametrize("maximizer", ["box", "linear"])
def test_update_14(maximizer):
    rng = np.random.default_rng(2)
    n, alpha, beta = 200, 0.4, 0.2
    au = AdvantageUpdating(
        n, 0.0, GAMMA, alpha, beta, 0.5, normalizations_per_step=0, maximizer=maximizer
    )
    for _ in range(5):
        w = random_weights(rng, n, 4)
        set_weights(au, w, AU_W)
        x, u, r, _ = random_transitions(rng, n)
        au.update(x, u, r)
        expected = eq14_12(w, x, u, r, GAMMA, alpha, beta, MAXIMUM[maximizer])
        for got, want in zip(weights(au, AU_W), expected, strict=True):
            np.testing.assert_allclose(got, want, rtol=TOL, atol=TOL)


@pytest.mark.parametrize("maximizer", ["box", "linear"])
def test_update_13(maximizer):
    rng = np.random.default_rng(3)
    n, omega = 200, 0.6
    au = AdvantageUpdating(n, 0.03, GAMMA, 0.1, 0.1, omega, maximizer=maximizer)
    for _ in range(5):
        w = random_weights(rng, n, 4)
        set_weights(au, w, AU_W)
        x, u, _, _ = random_transitions(rng, n)
        au.normalize(x, u)
        expected = eq13(w, x, u, omega, MAXIMUM[maximizer])
        for got, want in zip(weights(au, AU_W), expected, strict=True):
            np.testing.assert_allclose(got, want, rtol=TOL, atol=TOL)


@pytest.mark.parametrize("maximizer", ["box", "linear"])
@pytest.mark.parametrize("dt", [0.3, 0.03])
def test_update_7(dt, maximizer):
    rng = np.random.default_rng(4)
    n, alpha = 200, 0.45
    q = QLearning(n, dt, GAMMA, alpha, maximizer=maximizer)
    for _ in range(5):
        w = random_weights(rng, n, 3)
        set_weights(q, w, Q_W)
        x, u, r, xn = random_transitions(rng, n)
        q.update(x, u, r, xn)
        expected = eq7(w, x, u, r, xn, dt, GAMMA, alpha, MAXIMUM[maximizer])
        for got, want in zip(weights(q, Q_W), expected, strict=True):
            np.testing.assert_allclose(got, want, rtol=TOL, atol=TOL)
    assert q.steps_taken == 5


def test_normalizing_updates_follow_each_learning_update():
    # update() = update 11/12, then normalizations_per_step normalizing updates: with many
    # of them, A is driven to A_ref = 0 at the states it sees, so A_ref shrinks.
    rng = np.random.default_rng(5)
    n = 100
    a = AdvantageUpdating(n, 0.1, GAMMA, 0.1, 0.1, 0.5, normalizations_per_step=0)
    b = AdvantageUpdating(n, 0.1, GAMMA, 0.1, 0.1, 0.5, normalizations_per_step=50)
    w = random_weights(rng, n, 4)
    w[3] = -np.abs(w[3]) - 0.5
    set_weights(a, w, AU_W)
    set_weights(b, w, AU_W)
    x, u, r, xn = random_transitions(rng, n)
    a.update(x, u, r, xn)
    b.update(x, u, r, xn)
    np.testing.assert_array_equal(a.w1, b.w1)  # 13 leaves V alone
    probe = np.linspace(-1, 1, n)
    assert np.mean(np.abs(b.advantage_ref(probe))) < 0.2 * np.mean(np.abs(a.advantage_ref(probe)))


# --- The max over [-1, 1] ---


def test_max_over_actions_matches_a_grid():
    rng = np.random.default_rng(6)
    n = 2000
    w = random_weights(rng, n, 3)
    au = AdvantageUpdating(n)
    q = QLearning(n)
    set_weights(au, w, ("w2", "w3", "w4"))
    set_weights(q, w, Q_W)
    x = rng.uniform(-1.5, 1.5, n)
    grid = np.linspace(-1.0, 1.0, 20001)
    h = grid[1] - grid[0]
    values = quad(w[0][:, None], w[1][:, None], w[2][:, None], x[:, None], grid[None, :])
    grid_max = values.max(axis=1)
    for ref, actions, value in [
        (au.advantage_ref(x), au.act(x), au.advantage(x, au.act(x))),
        (q.max_q_value(x), q.act(x), q.q_value(x, q.act(x))),
    ]:
        assert np.all(np.abs(actions) <= 1.0)
        np.testing.assert_array_equal(value, ref)  # the greedy action attains the max
        assert np.all(ref >= grid_max - 1e-12)
        # The grid's best point is within half a spacing of the maximiser.
        slack = (np.abs(w[1] * x) + 2 * np.abs(w[2])) * h / 2
        assert np.all(ref - grid_max <= slack + 1e-12)
    # w4 >= 0 puts the maximum on an end point.
    convex = w[2] >= 0
    assert np.all(np.abs(au.act(x)[convex]) == 1.0)


# --- The optimum is a fixed point ---


@pytest.mark.parametrize("dt", [0.3, 0.03, 0.0])
def test_optimum_is_a_fixed_point_of_advantage_updating(dt):
    s = LQRSolution(dt, GAMMA)
    n = 300
    au = AdvantageUpdating(n, dt, GAMMA, 0.5, 0.5, 0.5, seed=3)
    opt = [-s.k2, -s.k3 * s.k1**2, -2 * s.k3 * s.k1, -s.k3]
    set_weights(au, [np.full(n, v) for v in opt], AU_W)
    rng = np.random.default_rng(7)
    x, u = rng.uniform(-1, 1, n), rng.uniform(-1, 1, n)
    if dt > 0:
        xn, r = lqr_step(x, u, dt, GAMMA)
        au.update(x, u, r, xn)
    else:
        au.update(x, u, -(x**2) - u**2)
    au.learn(300)  # the protocol, with exact, noise-free targets
    for got, want in zip(weights(au, AU_W), opt, strict=True):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


@pytest.mark.parametrize("dt", [0.1, 0.03])
def test_optimum_is_a_fixed_point_of_q_learning(dt):
    s = LQRSolution(dt, GAMMA)
    assert s.k1 * (1 + dt) <= 1.0  # the action bound does not bind at any x'
    n = 300
    q = QLearning(n, dt, GAMMA, 0.5, seed=3)
    opt = [-(s.k2 + dt * s.k1**2 * s.k3), -2 * dt * s.k1 * s.k3, -dt * s.k3]
    set_weights(q, [np.full(n, v) for v in opt], Q_W)
    q.learn(300)
    for got, want in zip(weights(q, Q_W), opt, strict=True):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


# --- Learning the optimal gain (the paper's criterion, mean |k_hat - k1| < 0.01) ---


@pytest.mark.parametrize("dt", [0.3, 0.1, 0.03, 0.0])
def test_advantage_updating_learns_k1(dt):
    au = AdvantageUpdating(100, dt, GAMMA, seed=11)
    res = au.learn(20_000, tol=0.01)
    assert res.learned and not res.diverged, res
    assert res.policy_error < 0.01 and au.policy_error == res.policy_error
    assert np.mean(np.abs(au.policy_gains - LQRSolution(dt, GAMMA).k1)) < 0.01
    assert au.steps_taken == res.steps


@pytest.mark.parametrize("dt", [0.3, 0.1, 0.03])
def test_q_learning_learns_k1(dt):
    q = QLearning(100, dt, GAMMA, seed=11)
    res = q.learn(200_000, tol=0.01)
    assert res.learned and not res.diverged, res
    assert np.mean(np.abs(q.policy_gains - q.k1)) < 0.01


def test_learn_stops_at_the_first_step_that_meets_the_criterion():
    a = AdvantageUpdating(50, 0.1, GAMMA, seed=2)
    res = a.learn(10_000, tol=0.05)
    assert res.learned
    b = AdvantageUpdating(50, 0.1, GAMMA, seed=2)
    b.learn(res.steps - 1)
    assert b.policy_error >= 0.05
    b.learn(1)
    assert b.policy_error < 0.05
    assert bits(a, AU_W) == bits(b, AU_W)
    # Without tol, or with a budget too small, it runs the whole budget.
    c = AdvantageUpdating(50, 0.1, GAMMA, seed=2)
    r2 = c.learn(res.steps - 1, tol=0.05)
    assert (r2.steps, r2.learned) == (res.steps - 1, False)
    assert c.learn(0) == LearnResult(0, False, c.policy_error, False, 0)


# --- Determinism, fair comparison, pickling ---


def test_same_seed_same_bits_and_different_seeds_differ():
    def run(cls, seed, **kw):
        learner = cls(64, 0.03, GAMMA, seed=seed, reward_noise_std=0.3, **kw)
        learner.learn(500)
        return learner

    names = {AdvantageUpdating: AU_W, QLearning: Q_W}
    for cls, w in names.items():
        assert bits(run(cls, 5), w) == bits(run(cls, 5), w)
        assert bits(run(cls, 5), w) != bits(run(cls, 6), w)


def test_system_numbers_depend_only_on_seed_and_index():
    # Different n_systems means different chunking; the first systems are unaffected.
    small = AdvantageUpdating(5, 0.03, GAMMA, seed=9, reward_noise_std=0.1)
    big = AdvantageUpdating(3000, 0.03, GAMMA, seed=9, reward_noise_std=0.1)
    small.learn(2000)
    big.learn(2000)
    for name in AU_W:
        np.testing.assert_array_equal(getattr(small, name), getattr(big, name)[:5])


def test_q_learner_starts_from_the_advantage_learners_weights():
    au = AdvantageUpdating(100, seed=4)
    q = QLearning(100, seed=4)
    for name in Q_W:
        np.testing.assert_array_equal(getattr(au, name), getattr(q, name))
    for w in weights(au, AU_W):
        assert np.all(np.abs(w) <= 1e-4) and np.unique(w).size == 100


@pytest.mark.parametrize("how", ["deepcopy", *(f"pickle{p}" for p in range(6))])
@pytest.mark.parametrize("cls", [AdvantageUpdating, QLearning])
def test_saved_mid_run_continues_bit_identically(cls, how):
    names = AU_W if cls is AdvantageUpdating else Q_W
    a = cls(40, 0.1, GAMMA, reward_noise_std=0.2, seed=8, maximizer="linear")
    a.learn(137)
    a.act(np.zeros(40), explore=True)
    if how == "deepcopy":
        b = copy.deepcopy(a)
    else:
        b = pickle.loads(pickle.dumps(a, protocol=int(how.removeprefix("pickle"))))
    assert b.maximizer == "linear" and b.divergence_bound is None
    assert b.steps_taken == a.steps_taken == 137
    ra, rb = a.learn(300, tol=1e-9), b.learn(300, tol=1e-9)
    assert ra == rb
    assert bits(a, names) == bits(b, names)
    np.testing.assert_array_equal(
        a.act(np.ones(40), explore=True), b.act(np.ones(40), explore=True)
    )
    assert repr(a) == repr(b)


def test_learn_result_pickles():
    r = AdvantageUpdating(10, seed=1).learn(3)
    assert pickle.loads(pickle.dumps(r)) == r
    assert "steps=3" in repr(r)


# --- act ---


def test_act_explores_with_the_given_probability():
    x = np.linspace(-1, 1, 500)
    greedy = AdvantageUpdating(500, explore_prob=0.0, seed=1)
    np.testing.assert_array_equal(greedy.act(x, explore=True), greedy.act(x))
    always = AdvantageUpdating(500, explore_prob=1.0, seed=1)
    u = always.act(x, explore=True)
    assert np.all(np.abs(u) <= 1) and np.mean(u != always.act(x)) > 0.99
    assert abs(np.mean(u)) < 0.1 and abs(np.mean(u**2) - 1 / 3) < 0.05


# --- Divergence ---


@pytest.mark.parametrize("bound", [None, 1e3])
@pytest.mark.parametrize("cls", [AdvantageUpdating, QLearning])
def test_a_huge_rate_is_reported_as_diverged_without_nan(cls, bound):
    kw = {"alpha": 50.0, "divergence_bound": bound}
    if cls is AdvantageUpdating:
        kw.update(beta=50.0, omega=50.0)
    learner = cls(30, 0.1, GAMMA, seed=1, **kw)
    res = learner.learn(5000, tol=0.01)
    assert res.diverged and not res.learned and res.n_diverged >= 1
    assert res.steps < 5000  # it stops: the criterion can no longer be met
    assert res.policy_error == math.inf  # a diverged system counts as +inf
    res = learner.learn(5000)
    assert res.diverged and res.n_diverged == 30 and learner.diverged.all()
    assert learner.policy_error == math.inf
    # The update that diverged was undone: every weight is one the system may hold.
    for w in weights(learner, AU_W if cls is AdvantageUpdating else Q_W):
        assert np.all(np.isfinite(w)) and (bound is None or np.all(np.abs(w) <= bound))


def test_a_large_excursion_that_returns_is_not_divergence():
    # The paper has no divergence rule: Q-learning at alpha = 2, dt = 0.03 makes excursions
    # to |w| ~ 1e16 and more that come back. By default nothing freezes such a system and
    # it learns; the old rule (a bound at 1e6 (1 + max |w*|)) stopped the same run.
    s = LQRSolution(0.03, GAMMA)
    w_star = max(s.k2 + 0.03 * s.k1**2 * s.k3, 2 * 0.03 * s.k1 * s.k3, 0.03 * s.k3)
    old_bound = 1e6 * (1 + w_star)
    q = QLearning(100, 0.03, GAMMA, alpha=2.0, seed=1)
    largest, steps = 0.0, 0
    while steps < 20_000:
        res = q.learn(25, tol=0.01)
        steps += res.steps
        largest = max(largest, float(np.max(np.abs(weights(q, Q_W)))))
        if res.learned or res.diverged:
            break
    assert res.learned and not q.diverged.any(), res
    assert largest > 1e3 * old_bound  # the excursion, far beyond the old bound
    bounded = QLearning(100, 0.03, GAMMA, alpha=2.0, seed=1, divergence_bound=old_bound)
    res = bounded.learn(20_000, tol=0.01)
    assert res.diverged and not res.learned and res.steps < steps
    assert bounded.divergence_bound == old_bound and q.divergence_bound is None


def test_one_diverging_system_leaves_the_others_alone():
    au = AdvantageUpdating(10, 0.1, GAMMA, seed=1)
    au.learn(300)
    before = au.w1
    x = np.zeros(10)
    x[3] = 1e100  # x^2 x^2 overflows: system 3's weights would be non-finite
    au.update(x, np.zeros(10), np.zeros(10), x)
    assert au.diverged.tolist() == [i == 3 for i in range(10)]
    assert au.w1[3] == before[3]  # the diverging update was undone
    assert au.policy_error == math.inf  # the criterion over all systems can no longer hold
    others = np.delete(np.arange(10), 3)
    w = au.w3.copy()
    res = au.learn(100)
    assert res.n_diverged == 1 and res.policy_error == math.inf
    assert au.w3[3] == w[3] and np.all(au.w3[others] != w[others])


# --- The two readings of the greedy action ---


def edge_weights(rng, n):
    """Weights of every sign, with w4 = +0 and -0, w3 = 0, and states with x = 0."""
    w = rng.uniform(-2.0, 2.0, size=(3, n))
    w[2, 0::7] = 0.0
    w[2, 1::7] = -0.0
    w[2, 2::7] = np.abs(w[2, 2::7]) * 1e-3  # w4 > 0 and small: the vertex far outside
    w[1, 3::7] = 0.0
    x = rng.uniform(-1.5, 1.5, n)
    x[4::7] = 0.0
    x[5::14] = -0.0
    return w, x


@pytest.mark.parametrize("cls", [AdvantageUpdating, QLearning])
def test_the_linear_reading_acts_with_the_clipped_linear_policy(cls):
    rng = np.random.default_rng(12)
    n = 7000
    w, x = edge_weights(rng, n)
    learner = cls(n, maximizer="linear")
    assert learner.maximizer == "linear" and cls(3).maximizer == "box"
    set_weights(learner, w, Q_W)
    u = learner.act(x)
    ref = learner.advantage_ref(x) if cls is AdvantageUpdating else learner.max_q_value(x)
    value = learner.advantage(x, u) if cls is AdvantageUpdating else learner.q_value(x, u)
    # The action is -k_hat x clipped, k_hat = policy_gains; (w3 x) (-1 / (2 w4)) and
    # -(w3 / (2 w4)) x may differ in the last bit.
    np.testing.assert_allclose(u, linear_action(*w, x), rtol=4e-16, atol=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        by_gain = -learner.policy_gains * x
    np.testing.assert_allclose(u, np.where(np.isnan(by_gain), 0, np.clip(by_gain, -1, 1)))
    # The "maximum" is the quadratic at that action, bit for bit with the evaluation.
    np.testing.assert_array_equal(ref, value)
    np.testing.assert_allclose(ref, quad(*w, x, u), rtol=1e-14, atol=1e-15)
    # The edge cases exactly: w4 = +0 gives k_hat = sign(w3) inf and u = -sign(w3 x);
    # w4 = -0 the opposite; an undefined product (x = 0 or w3 = 0 at w4 = 0) gives u = 0.
    zero4 = w[2] == 0
    undefined = zero4 & ((w[1] * x) == 0)
    assert np.all(u[undefined] == 0.0)
    plus = zero4 & ~undefined & ~np.signbit(w[2])
    np.testing.assert_array_equal(u[plus], -np.sign(w[1][plus] * x[plus]))
    minus = zero4 & ~undefined & np.signbit(w[2])
    np.testing.assert_array_equal(u[minus], np.sign(w[1][minus] * x[minus]))
    # Where A (or Q) is concave, the readings agree bit for bit; elsewhere they differ.
    box = cls(n)
    set_weights(box, w, Q_W)
    concave = w[2] < 0
    np.testing.assert_array_equal(box.act(x)[concave], u[concave])
    convex = (w[2] > 0) & (w[1] * x != 0)
    assert np.all(np.abs(box.act(x)[convex]) == 1.0) and np.any(np.abs(u[convex]) < 1.0)


@pytest.mark.parametrize("dt", [1e-4, 1e-5, 1e-6])
def test_q_learning_under_the_linear_reading_learns_at_small_dt(dt):
    # The box reading stops learning below dt ~ 1e-5 (a w4 > 0 puts the maximum on an end
    # point, which feeds w4 back into its target); the linear one keeps learning in a
    # number of steps that grows like 1/dt (about 5.7/dt at alpha = 2).
    res = QLearning(100, dt, GAMMA, alpha=2.0, maximizer="linear").learn(int(15 / dt), tol=0.01)
    assert res.learned and not res.diverged, res
    assert 4.0 < res.steps * dt < 7.4, res  # steps * dt within 30% of 5.7 at every dt
    if dt <= 1e-5:
        box = QLearning(100, dt, GAMMA, alpha=2.0).learn(int(15 / dt), tol=0.01)
        assert not box.learned, box


@pytest.mark.parametrize("cls", [AdvantageUpdating, QLearning])
def test_bad_maximizer_and_divergence_bound(cls):
    with pytest.raises(ValueError, match="maximizer must be 'box' or 'linear'"):
        cls(3, maximizer="max")
    with pytest.raises(TypeError, match="maximizer"):
        cls(3, maximizer=1)
    for bad in (0.0, -1.0, math.inf, math.nan):
        with pytest.raises(ValueError, match="divergence_bound"):
            cls(3, divergence_bound=bad)
    with pytest.raises(TypeError, match="divergence_bound"):
        cls(3, divergence_bound="big")


def test_rates_whose_ratio_overflows_are_refused():
    # Update 12 multiplies by beta / alpha: it must be a number, not inf.
    with pytest.raises(ValueError, match="beta / alpha"):
        AdvantageUpdating(3, alpha=1e-310)
    tiny = AdvantageUpdating(100, alpha=1e-310, beta=1e-310, omega=1e-310)
    res = tiny.learn(300, tol=0.01)
    assert not res.diverged and not res.learned  # learns (far too) slowly, no divergence
    res = QLearning(100, alpha=1e-310).learn(300, tol=0.01)
    assert not res.diverged and not res.learned


# --- Continuous time ---


def test_q_learning_has_no_continuous_time_form():
    with pytest.raises(ValueError, match="continuous-time"):
        QLearning(dt=0.0)


def test_continuous_time_update_takes_no_transition():
    au = AdvantageUpdating(3, dt=0.0)
    with pytest.raises(ValueError, match="x_next"):
        au.update(np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match="x_next"):
        AdvantageUpdating(3).update(np.zeros(3), np.zeros(3), np.zeros(3))


# --- Bad input ---


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"n_systems": 0}, "n_systems"),
        ({"n_systems": -3}, "n_systems"),
        ({"alpha": 0.0}, "alpha"),
        ({"alpha": -1.0}, "alpha"),
        ({"alpha": math.nan}, "alpha"),
        ({"alpha": math.inf}, "alpha"),
        ({"beta": 0.0}, "beta"),
        ({"omega": math.nan}, "omega"),
        ({"explore_prob": -0.1}, "explore_prob"),
        ({"explore_prob": 1.5}, "explore_prob"),
        ({"explore_prob": math.nan}, "explore_prob"),
        ({"reward_noise_std": -1.0}, "reward_noise_std"),
        ({"gamma": 0.0}, "gamma"),
        ({"gamma": 1.5}, "gamma"),
        ({"dt": -0.1}, "dt"),
        ({"dt": math.nan}, "dt"),
        ({"seed": -1}, "seed"),
        ({"normalizations_per_step": -1}, "normalizations_per_step"),
    ],
)
def test_bad_arguments_raise_value_error_naming_them(kwargs, name):
    for cls in (AdvantageUpdating, QLearning):
        if cls is QLearning and name in ("beta", "omega", "normalizations_per_step"):
            continue
        with pytest.raises(ValueError, match=name):
            cls(**kwargs)


def test_bad_argument_types_raise_type_error():
    with pytest.raises(TypeError, match="n_systems"):
        AdvantageUpdating(n_systems="ten")
    with pytest.raises(TypeError, match="alpha"):
        QLearning(alpha="fast")


@pytest.mark.parametrize("tol", [0.0, -0.01, math.nan, math.inf])
def test_bad_tol(tol):
    with pytest.raises(ValueError, match="tol"):
        AdvantageUpdating(4).learn(10, tol=tol)


def test_bad_max_steps():
    with pytest.raises(ValueError, match="max_steps"):
        QLearning(4).learn(-1)
    with pytest.raises(TypeError, match="max_steps"):
        QLearning(4).learn(1.5)


def test_bad_update_arrays():
    n = 4
    ok = np.zeros(n)
    for learner in (AdvantageUpdating(n), QLearning(n)):
        with pytest.raises(ValueError, match=r"x must have shape \(4,\)"):
            learner.update(np.zeros(3), ok, ok, ok)
        with pytest.raises(ValueError, match="reward must have shape"):
            learner.update(ok, ok, np.zeros((4, 1)), ok)
        with pytest.raises(TypeError, match="u must be an array of real numbers"):
            learner.update(ok, ok.astype(complex), ok, ok)
        with pytest.raises(TypeError, match="x_next"):
            learner.update(ok, ok, ok, np.array(["a"] * n))
        with pytest.raises(ValueError, match="reward must be finite"):
            learner.update(ok, ok, np.full(n, np.nan), ok)
        with pytest.raises(ValueError, match=r"u must be in the action bounds"):
            learner.update(ok, np.full(n, 1.5), ok, ok)
        with pytest.raises(ValueError, match="x must have shape"):
            learner.act(np.zeros(5))
        # Integer arrays and lists are real numbers.
        learner.update([0, 1, 0, 1], [1, 0, 0, -1], ok, ok)
        assert learner.steps_taken == 1


def test_bad_weights_are_refused_and_leave_the_learner_unchanged():
    au = AdvantageUpdating(4)
    before = au.w2
    for bad, err, match in [
        (np.zeros(3), ValueError, "w2 must have shape"),
        (np.full(4, np.nan), ValueError, "w2 must be finite"),
        (np.full(4, np.inf), ValueError, "w2 must be finite"),
        (np.array(["x"] * 4), TypeError, "w2"),
    ]:
        with pytest.raises(err, match=match):
            au.w2 = bad
    np.testing.assert_array_equal(au.w2, before)
    au.w2 = [1, 2, 3, 4]
    assert au.w2.dtype == np.float64 and au.w2.tolist() == [1.0, 2.0, 3.0, 4.0]
    au.w2 = np.full(4, 1e300)  # no bound: any finite weight
    bounded = QLearning(4, divergence_bound=10.0)
    with pytest.raises(ValueError, match="divergence_bound"):
        bounded.w3 = np.full(4, 11.0)


@pytest.mark.parametrize("cls", [AdvantageUpdating, QLearning])
def test_bad_state_is_refused_and_changes_nothing(cls):
    learner = cls(4, seed=3)
    learner.learn(10)
    weights_, flags, streams, steps, layout = learner.__getstate__()
    before = learner.__getstate__()
    n_weights = 4 if cls is AdvantageUpdating else 3
    nan = bytearray(weights_)
    nan[8:16] = np.float64(np.nan).tobytes()
    big = bytearray(weights_)
    big[0:8] = np.float64(1e3).tobytes()
    zero = bytearray(streams)
    zero[32:64] = bytes(32)
    for state, match in [
        (cls(5).__getstate__(), "n_systems = 4"),
        ((bytes(nan), flags, streams, steps, layout), "non-finite"),
        ((weights_, b"\x00\xff\x00\x00", streams, steps, layout), "flag"),
        ((weights_, flags, bytes(zero), steps, layout), "all-zero generator"),
        ((weights_[:-1], flags, streams, steps, layout), "does not fit"),
    ]:
        with pytest.raises(ValueError, match=match):
            learner.__setstate__(state)
        assert learner.__getstate__() == before
    bounded = cls(4, divergence_bound=1.0)
    with pytest.raises(ValueError, match="divergence_bound"):
        bounded.__setstate__((bytes(big), flags, streams, steps, layout))
    assert len(weights_) == 8 * 4 * n_weights
    # A step count that more steps would wrap is refused before running.
    learner.__setstate__((weights_, flags, streams, 2**64 - 5, layout))
    with pytest.raises(ValueError, match="overflow"):
        learner.learn(10)
    learner.learn(4)
    assert learner.steps_taken == 2**64 - 1


# --- Ctrl-C ---


@pytest.mark.serial
@pytest.mark.parametrize("cls", [AdvantageUpdating, QLearning])
def test_ctrl_c_interrupts_learn_promptly(cls):
    learner = cls(1000, seed=1)
    # Python's own handler, as in a terminal: a shell without job control (a background CI
    # job) may have started the tests with SIGINT ignored.
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    timer = threading.Timer(0.3, os.kill, (os.getpid(), signal.SIGINT))
    start = time.monotonic()
    timer.start()
    # Long enough (seconds to a minute) that only Ctrl-C can end it within 5 s, short
    # enough that a broken check fails the test instead of hanging it.
    steps = 10_000_000
    try:
        with pytest.raises(KeyboardInterrupt):
            learner.learn(steps)
    finally:
        timer.cancel()
        signal.signal(signal.SIGINT, previous)
    assert time.monotonic() - start < 5.0
    assert 0 < learner.steps_taken < steps  # left at the end of a whole chunk
    learner.learn(1)  # and still usable


@pytest.mark.serial
def test_learn_releases_the_gil():
    # While one thread runs a long `learn`, a pure-Python loop in this thread must keep
    # running; with the GIL held it would stall until `learn` returned.
    learner = AdvantageUpdating(n_systems=1000, dt=0.03, gamma=GAMMA, seed=0)
    done = threading.Event()

    def work():
        learner.learn(300_000)
        done.set()

    t = threading.Thread(target=work)
    start = time.perf_counter()
    t.start()
    spins = 0
    while not done.is_set():
        spins += 1
    t.join()
    elapsed = time.perf_counter() - start
    assert elapsed > 0.2, "the run was too short to tell"
    # A free Python loop spins ~1e7 times a second; a GIL-holding kernel would allow only a
    # few hundred switch intervals' worth.
    assert spins > 50_000 * elapsed


def test_learning_from_lqrenv_trajectories():
    # The learners need not use the paper's random states: drive one advantage learner per
    # environment with real trajectories, exploring as in the protocol.
    from advantage_updating import LQREnv

    n, dt = 16, 0.1
    envs = [LQREnv(dt=dt, gamma=GAMMA, episode_time=5.0) for _ in range(n)]
    x = np.array([env.reset(seed=i)[1]["x"] for i, env in enumerate(envs)])
    learner = AdvantageUpdating(n_systems=n, dt=dt, gamma=GAMMA, seed=0)
    for _ in range(3000):
        u = learner.act(x, explore=True)
        x_next, reward, ended = np.empty(n), np.empty(n), np.zeros(n, dtype=bool)
        for i, env in enumerate(envs):
            _, reward[i], term, trunc, info = env.step(np.array([u[i]], dtype=np.float32))
            x_next[i], ended[i] = info["x"], term or trunc
        # The env receives u as float32; learn from the action it really applied.
        learner.update(x, u.astype(np.float32).astype(np.float64), reward, x_next)
        x = x_next.copy()
        for i in np.flatnonzero(ended):
            x[i] = envs[i].reset()[1]["x"]
    assert not learner.diverged.any()
    assert learner.policy_error < 1e-3, learner.policy_gains
