"""The exact benchmark: integrals, step, reward and optimal solution against oracles."""

from __future__ import annotations

import math
import pickle

import control
import mp_reference as ref
import numpy as np
import pytest
from scipy import integrate

import advantage_updating as au

DTS = [0.0, 1e-9, 1e-6, 1e-4, 1e-3, 0.01, 0.03, 0.1, 0.3, 1.0, 3.0, 10.0]
GAMMAS = [0.01, 0.1, 0.5, 0.9, 0.99, 0.999999, 1.0]


def rel_err(a: float, b) -> float:
    b = float(b)
    return 0.0 if a == b else abs(a - b) / abs(b)


# -- the discount integrals ------------------------------------------------------------


@pytest.mark.parametrize("gamma", [*GAMMAS, 1e-6, 1 - 1e-12])
@pytest.mark.parametrize("dt", [*DTS[1:], 1e-12, 30.0, 100.0])
def test_integrals_match_mpmath(dt: float, gamma: float) -> None:
    got = au.discount_integrals(dt, gamma)
    want = ref.integrals(dt, gamma)
    for k in range(3):
        assert rel_err(got[k], want[k]) <= 1e-13, (k, got[k], want[k])


def test_integrals_at_zero_dt_are_zero() -> None:
    assert au.discount_integrals(0.0, 0.9) == (0.0, 0.0, 0.0)


def test_integrals_scan_z_densely() -> None:
    # Sweep z = dt * ln(1/gamma) across the series/closed-form switch points (z = 1, 12).
    for z in np.geomspace(1e-8, 2e3, 61):
        gamma = 0.5
        dt = z / math.log(2.0)
        got = au.discount_integrals(dt, gamma)
        want = ref.integrals(dt, gamma)
        for k in range(3):
            assert rel_err(got[k], want[k]) <= 1e-13, (z, k)


# -- the exact step ----------------------------------------------------------------------


@pytest.mark.parametrize("dt", [1e-3, 0.03, 0.5, 4.0])
@pytest.mark.parametrize("gamma", [0.01, 0.9, 1.0])
def test_reward_matches_quadrature_of_eq18(dt: float, gamma: float) -> None:
    rng = np.random.default_rng(0)
    for x, u in rng.uniform(-2, 2, size=(5, 2)):

        def integrand(t: float, x: float = x, u: float = u) -> float:
            return gamma**t * ((x + t * u) ** 2 + u**2)

        want, _ = integrate.quad(integrand, 0.0, dt, epsabs=0, epsrel=1e-13)
        _, got = au.lqr_step(x, u, dt, gamma)
        assert rel_err(-got, want) <= 1e-12
        assert rel_err(got, ref.reward(x, u, dt, gamma)) <= 1e-13


def test_reward_is_accurate_where_the_expanded_form_cancels() -> None:
    # At x = -(I1/I0) u the expanded quadratic cancels most of its digits.
    dt, gamma = 10.0, 1.0
    i0, i1, _ = au.discount_integrals(dt, gamma)
    u = 1.0
    x = -i1 / i0 * u
    _, got = au.lqr_step(x, u, dt, gamma)
    assert rel_err(got, ref.reward(x, u, dt, gamma)) <= 1e-14


def test_step_moves_the_state_exactly_and_broadcasts() -> None:
    x = np.linspace(-1, 1, 5)
    u = np.array([[-1.0], [0.5]])
    xn, r = au.lqr_step(x, u, 0.1, 0.9)
    assert xn.shape == r.shape == (2, 5)
    assert xn.dtype == r.dtype == np.float64
    np.testing.assert_array_equal(xn, x + 0.1 * u)
    i0, i1, i2 = au.discount_integrals(0.1, 0.9)
    np.testing.assert_allclose(r, -(i0 * x**2 + 2 * i1 * x * u + (i0 + i2) * u**2), rtol=1e-13)
    # Scalars in, floats out; dt = 0 is the identity with no reward.
    assert isinstance(au.lqr_step(0.5, 1.0, 0.1, 0.9)[0], float)
    assert au.lqr_step(0.5, 1.0, 0.0, 0.9) == (0.5, -0.0)
    # A large batch takes the GIL-free path and agrees with the small one.
    big = np.linspace(-1, 1, 100_000)
    xb, rb = au.lqr_step(big, 0.25, 0.1, 0.9)
    xs, rs = au.lqr_step(big[:10], 0.25, 0.1, 0.9)
    np.testing.assert_array_equal(xb[:10], xs)
    np.testing.assert_array_equal(rb[:10], rs)


# -- the exact solution --------------------------------------------------------------------


@pytest.mark.parametrize("gamma", [*GAMMAS, 1e-6])
@pytest.mark.parametrize("dt", DTS)
def test_solution_matches_mpmath(dt: float, gamma: float) -> None:
    s = au.LQRSolution(dt, gamma)
    k1, k2, k3 = ref.solution(dt, gamma)
    assert rel_err(s.k1, k1) <= 1e-12
    assert rel_err(s.k2, k2) <= 1e-12
    assert rel_err(s.k3, k3) <= 1e-12
    assert s.k1 > 0 and s.k2 > 0 and s.k3 > 0


@pytest.mark.parametrize("gamma", [0.5, 0.9, 0.99, 1.0])
@pytest.mark.parametrize("dt", [0.01, 0.03, 0.1, 0.3, 1.0])
def test_solution_matches_python_control_dlqr(dt: float, gamma: float) -> None:
    # The mapping of the notes: x' = sqrt(g) (x + dt u) after absorbing the discount, stage
    # cost I0 x^2 + 2 I1 x u + (I0 + I2) u^2.
    i0, i1, i2 = au.discount_integrals(dt, gamma)
    g = gamma**dt
    k, s, _ = control.dlqr(
        np.array([[math.sqrt(g)]]),
        np.array([[math.sqrt(g) * dt]]),
        np.array([[i0]]),
        np.array([[i0 + i2]]),
        np.array([[i1]]),
    )
    sol = au.LQRSolution(dt, gamma)
    assert rel_err(sol.k1, k[0, 0]) <= 1e-9
    assert rel_err(sol.k2, s[0, 0]) <= 1e-9


def test_limits_and_the_papers_setting() -> None:
    s = au.LQRSolution(0.0, 1.0)
    assert (s.k1, s.k2, s.k3) == (1.0, 1.0, 1.0)
    c = au.LQRSolution(0.0, 0.9)
    k = (math.log(0.9) + math.sqrt(math.log(0.9) ** 2 + 4)) / 2
    assert rel_err(c.k1, k) <= 1e-15 and rel_err(c.k2, k) <= 1e-15 and c.k3 == 1.0
    # The paper: at dt = 0.03 the optimal policy reduces x by 90% in 81 time steps.
    p = au.LQRSolution(0.03, 0.9)
    assert round(p.k1, 5) == 0.93537
    steps = math.ceil(math.log(0.1) / math.log(1 - 0.03 * p.k1))
    assert steps == 81
    # Continuity: the discrete solution tends to the continuous one.
    tiny = au.LQRSolution(1e-12, 0.9)
    assert rel_err(tiny.k1, c.k1) < 1e-11 and rel_err(tiny.k3, 1.0) < 1e-11


def test_solution_functions_follow_eq_20_to_23() -> None:
    s = au.LQRSolution(0.1, 0.9)
    x = np.linspace(-1, 1, 7)
    u = np.linspace(1, -1, 7)
    np.testing.assert_array_equal(s.policy(x), -s.k1 * x)
    np.testing.assert_allclose(s.value(x), -s.k2 * x**2, rtol=1e-15)
    np.testing.assert_allclose(s.advantage(x, u), -s.k3 * (s.k1 * x + u) ** 2, rtol=1e-15)
    np.testing.assert_allclose(s.q_value(x, u), s.value(x) + 0.1 * s.advantage(x, u), rtol=1e-15)
    # A* is normalised: its maximum over u, at u = pi*(x), is zero.
    assert np.all(s.advantage(x, s.policy(x)) == 0.0)
    # Scalars give floats, arrays give float64 arrays, shapes broadcast.
    assert isinstance(s.value(0.5), float) and isinstance(s.q_value(0.5, 0.1), float)
    assert s.advantage(x[:, None], u[None, :]).shape == (7, 7)
    assert s.policy([1, 2]).dtype == np.float64


def test_solution_pickles_and_compares() -> None:
    s = au.LQRSolution(0.03, 0.9)
    t = pickle.loads(pickle.dumps(s))
    assert t == s and (t.k1, t.k2, t.k3) == (s.k1, s.k2, s.k3)
    assert "k1=0.935" in repr(s)


# -- integrator and solution together -----------------------------------------------------


@pytest.mark.parametrize("dt", [0.01, 0.03, 0.3, 1.0])
@pytest.mark.parametrize("gamma", [0.5, 0.9, 1.0])
def test_following_pi_star_earns_v_star_and_no_gain_does_better(dt: float, gamma: float) -> None:
    s = au.LQRSolution(dt, gamma)
    x0 = 0.5
    g = gamma**dt
    gains = s.k1 * np.array([1.0, 0.5, 0.8, 0.95, 0.99, 1.01, 1.05, 1.2, 1.5])
    gains = gains[np.abs(gains * dt) < 2]  # stable closed loops only
    x = np.full(gains.shape, x0)
    ret = np.zeros_like(gains)
    disc = 1.0
    steps = 0
    while True:
        x_next, r = au.lqr_step(x, -gains * x, dt, gamma)
        ret += disc * r
        disc *= g
        x = x_next
        steps += 1
        # Telescoped Bellman identity for the optimal gain: return so far plus the discounted
        # optimal value of where it stands is V*(x0), at every step.
        tail = disc * s.value(x[0])
        assert rel_err(ret[0] + tail, s.value(x0)) <= 1e-12
        # Stop once every gain's remaining return is negligible (each closed loop is stable).
        if disc * np.max(x**2) * s.k2 < 1e-17 * abs(s.value(x0)) or steps > 200_000:
            break
    assert rel_err(ret[0], s.value(x0)) <= 1e-13
    assert np.all(ret[1:] < ret[0])
