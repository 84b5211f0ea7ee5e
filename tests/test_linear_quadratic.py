"""The n-dimensional linear quadratic problem: the exact one-step model and the exact optimal
solution against independent oracles (scipy's expm with Gauss-Legendre quadrature, scipy's
Riccati solvers, python-control's dlqr / lqr, and the 1-D closed form)."""

from __future__ import annotations

import math
import pickle
from pathlib import Path

import control
import numpy as np
import pytest
import scipy.linalg as sl

import advantage_updating as au
from advantage_updating import LinearQuadratic


def random_problem(n: int, m: int, seed: int, cross: bool = True):
    """A random stabilizable, detectable problem with a positive definite cost (cross term
    included), drawn with NumPy (independent of the Rust preset)."""
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(n, n)) / math.sqrt(n)
    b = rng.normal(size=(n, m))
    c = rng.normal(size=(n + m, n + m))
    cost = c @ c.T / (n + m) + 0.1 * np.eye(n + m)
    q, nn, r = cost[:n, :n], cost[:n, n:], cost[n:, n:]
    return a, b, q, r, (nn if cross else None)


def rel(a, b) -> float:
    return float(np.abs(np.asarray(a) - b).max() / max(np.abs(b).max(), 1e-300))


# -- the one-step model ------------------------------------------------------------------


def gauss_legendre(f, t: float, nodes: int = 40):
    """Int_0^t f(tau) dtau by a Gauss-Legendre rule on 8 panels."""
    x, w = np.polynomial.legendre.leggauss(nodes)
    total = 0.0
    h = t / 8
    for p in range(8):
        for xi, wi in zip(x, w, strict=True):
            total = total + wi * h / 2 * f(h * (p + (xi + 1) / 2))
    return total


@pytest.mark.parametrize("dt", [1e-6, 0.03, 1.0])
@pytest.mark.parametrize("gamma", [0.3, 0.9, 1.0])
def test_one_step_map_and_reward_match_expm_and_quadrature(dt: float, gamma: float) -> None:
    a, b, q, r, nn = random_problem(3, 2, seed=1)
    s = LinearQuadratic(a, b, q, r, nn, dt=dt, gamma=gamma)
    n, m = 3, 2
    ad = sl.expm(a * dt)
    bd = gauss_legendre(lambda t: sl.expm(a * t) @ b, dt)
    assert rel(s.Ad, ad) < 1e-13
    assert rel(s.Bd, bd) < 1e-13
    # z = (x, u) moves as dz/dt = F z; W = Int_0^dt gamma^tau e^{F'tau} M e^{F tau} dtau.
    f = np.zeros((n + m, n + m))
    f[:n, :n], f[:n, n:] = a, b
    cost = np.block([[q, nn], [nn.T, r]])
    w = gauss_legendre(lambda t: gamma**t * sl.expm(f.T * t) @ cost @ sl.expm(f * t), dt)
    assert rel(s.reward_matrix, w) < 1e-12
    assert rel(s.reward_rate_matrix, w / dt) < 1e-12
    rng = np.random.default_rng(2)
    x, u = rng.normal(size=(5, n)), rng.normal(size=(5, m))
    x_next, reward = s.step(x, u)
    np.testing.assert_allclose(x_next, x @ ad.T + u @ bd.T, rtol=1e-12, atol=1e-15)
    z = np.hstack([x, u])
    want = -np.einsum("bi,ij,bj->b", z, w, z)
    np.testing.assert_allclose(reward, want, rtol=1e-11)
    np.testing.assert_allclose(s.reward(x, u), want, rtol=1e-11)
    assert s.step_discount == pytest.approx(gamma**dt, rel=1e-15)


def test_zero_dt_is_the_identity_map_and_the_cost_rate() -> None:
    a, b, q, r, nn = random_problem(2, 1, seed=3)
    s = LinearQuadratic(a, b, q, r, nn, dt=0.0, gamma=0.9)
    np.testing.assert_array_equal(s.Ad, np.eye(2))
    np.testing.assert_array_equal(s.Bd, np.zeros((2, 1)))
    np.testing.assert_array_equal(s.reward_matrix, np.zeros((3, 3)))
    np.testing.assert_allclose(s.reward_rate_matrix, np.block([[q, nn], [nn.T, r]]), rtol=1e-15)
    assert s.step_discount == 1.0


# -- the exact solution --------------------------------------------------------------------


@pytest.mark.parametrize("dt", [1e-4, 0.03, 0.3, 3.0])
@pytest.mark.parametrize("gamma", [0.1, 0.9, 1.0])
@pytest.mark.parametrize(("n", "m"), [(2, 1), (4, 2)])
def test_solution_matches_scipy_and_python_control(dt: float, gamma: float, n: int, m: int) -> None:
    a, b, q, r, nn = random_problem(n, m, seed=10 * n + m)
    s = LinearQuadratic(a, b, q, r, nn, dt=dt, gamma=gamma)
    # The discounted problem is the undiscounted one for sqrt(g) Ad, sqrt(g) Bd (eq. 19).
    g = gamma**dt
    ad = sl.expm(a * dt)
    w = s.reward_matrix
    wxx, wxu, wuu = w[:n, :n], w[:n, n:], w[n:, n:]
    p = sl.solve_discrete_are(math.sqrt(g) * ad, math.sqrt(g) * s.Bd, wxx, wuu, s=wxu)
    assert rel(s.P, p) < 1e-9
    k, p_control, _ = control.dlqr(math.sqrt(g) * ad, math.sqrt(g) * s.Bd, wxx, wuu, wxu)
    assert rel(s.K, k) < 1e-9
    assert rel(s.P, p_control) < 1e-9
    # S and the advantage / Q matrices from H = W + g [Ad Bd]'P[Ad Bd] (Q* = -z'Hz).
    ab = np.hstack([ad, s.Bd])
    h = w + g * ab.T @ p @ ab
    assert rel(s.S, h[n:, n:] / dt) < 1e-9
    assert rel(s.q_matrix, h) < 1e-9
    assert rel(s.advantage_matrix, (h - np.block([[p, 0 * wxu], [0 * wxu.T, 0 * wuu]])) / dt) < 1e-7


@pytest.mark.parametrize("gamma", [0.1, 0.9, 1.0])
@pytest.mark.parametrize(("n", "m"), [(1, 1), (2, 1), (4, 2), (6, 3)])
def test_continuous_time_matches_scipy_and_python_control(gamma: float, n: int, m: int) -> None:
    a, b, q, r, nn = random_problem(n, m, seed=7 * n + m)
    s = LinearQuadratic(a, b, q, r, nn, dt=0.0, gamma=gamma)
    # Discounting at rate c = ln(1/gamma) is A shifted by -c/2.
    shifted = a + 0.5 * math.log(gamma) * np.eye(n)
    p = sl.solve_continuous_are(shifted, b, q, r, s=nn)
    assert rel(s.P, p) < 1e-10
    k, p_control, _ = control.lqr(shifted, b, q, r, nn)
    assert rel(s.K, k) < 1e-10
    assert rel(s.P, p_control) < 1e-10
    assert rel(s.S, r) < 1e-15


@pytest.mark.parametrize("dt", [0.0, 1e-12, 1e-9, 1e-6, 1e-3, 0.03, 0.3, 1.0, 10.0])
@pytest.mark.parametrize("gamma", [0.01, 0.5, 0.9, 0.999999, 1.0])
def test_the_papers_system_is_lqr_solution(dt: float, gamma: float) -> None:
    s = LinearQuadratic(0.0, 1.0, 1.0, 1.0, dt=dt, gamma=gamma)
    want = au.LQRSolution(dt, gamma)
    assert rel(s.K[0, 0], want.k1) < 1e-12
    assert rel(s.P[0, 0], want.k2) < 1e-12
    assert rel(s.S[0, 0], want.k3) < 1e-12
    x = np.array([-0.9, 0.2, 0.7])
    u = np.array([0.3, -1.0, 0.5])
    np.testing.assert_allclose(s.policy(x[:, None])[:, 0], want.policy(x), rtol=1e-12)
    np.testing.assert_allclose(s.value(x[:, None]), want.value(x), rtol=1e-12)
    np.testing.assert_allclose(
        s.advantage(x[:, None], u[:, None]), want.advantage(x, u), rtol=1e-12
    )
    np.testing.assert_allclose(s.q_value(x[:, None], u[:, None]), want.q_value(x, u), rtol=1e-12)
    x_next, reward = s.step(x[:, None], u[:, None])
    x_want, r_want = au.lqr_step(x, u, dt, gamma)
    np.testing.assert_allclose(x_next[:, 0], x_want, rtol=1e-15)
    np.testing.assert_allclose(reward, r_want, rtol=1e-12, atol=1e-300)
    assert LinearQuadratic.preset("paper", dt=dt, gamma=gamma) == s


@pytest.mark.parametrize("dt", [1e-8, 1e-3, 0.1, 1.0])
def test_the_solution_satisfies_the_bellman_equation(dt: float) -> None:
    """V*(x) = max_u R_dt(x, u) + g V*(x'), at u = pi*(x); Q* = R_dt + g V*(x')."""
    s = LinearQuadratic.preset("random", n_states=4, n_actions=2, seed=3, dt=dt, gamma=0.9)
    rng = np.random.default_rng(0)
    x = rng.normal(size=(20, 4))
    g = s.step_discount

    def q(u):
        x_next, reward = s.step(x, u)
        return reward + g * s.value(x_next)

    u_star = s.policy(x)
    v = s.value(x)
    np.testing.assert_allclose(q(u_star), v, rtol=1e-10)
    for du in ([1e-3, 0.0], [0.0, -1e-3]):
        assert np.all(s.advantage(x, u_star + du) < 0)
        # At dt = 1e-8, Q* - V* = dt A* is below the rounding of V*.
        if dt >= 1e-3:
            assert np.all(q(u_star + du) < v)
    u = rng.normal(size=(20, 2))
    np.testing.assert_allclose(s.q_value(x, u), q(u), rtol=1e-12)
    # A* = (Q* - V*) / dt, where the look-ahead's difference keeps ~1e-16 |V*| / dt.
    np.testing.assert_allclose(
        s.advantage(x, u), (q(u) - v) / dt, rtol=1e-6, atol=1e-15 * abs(v).max() / dt
    )
    np.testing.assert_allclose(s.advantage(x, u_star), 0.0, atol=1e-12)


def test_small_dt_tends_to_continuous_time() -> None:
    """K and S are K(0) + dt K'(0) + ...: the slope (K(dt) - K(0)) / dt read at dt = 1e-12
    agrees with the one at dt = 1e-6, so nothing is lost to cancellation at tiny dt; P
    changes only at second order."""
    c = LinearQuadratic.preset("random", n_states=4, n_actions=2, seed=0, dt=0.0)

    def slope(dt: float, name: str) -> np.ndarray:
        s = LinearQuadratic.preset("random", n_states=4, n_actions=2, seed=0, dt=dt)
        return (getattr(s, name) - getattr(c, name)) / dt

    for name in ("K", "S"):
        assert rel(slope(1e-12, name), slope(1e-6, name)) < 1e-2
        assert rel(slope(1e-9, name), slope(1e-6, name)) < 1e-4
    for dt in (1e-12, 1e-9, 1e-6):
        s = LinearQuadratic.preset("random", n_states=4, n_actions=2, seed=0, dt=dt)
        assert rel(s.P, c.P) < 1e-13


@pytest.mark.parametrize("preset", ["paper", "double_integrator"])
@pytest.mark.parametrize("dt", [5e-324, 1e-322, 1e-320, 1e-300, 1e-250, 1e-200])
def test_a_subnormal_or_tiny_dt_is_exact(preset: str, dt: float) -> None:
    # dt ln(1/gamma) underflows there: the discount must not vanish (K was 1.0 for the
    # paper's system at 5e-324, the undiscounted gain), and the doubling start, which needs
    # log2(1/dt) iterations, must not leave Newton's iteration short of the solution.
    s = LinearQuadratic.preset(preset, dt=dt)
    k0 = LinearQuadratic.preset(preset, dt=0.0).K
    assert rel(s.K, k0) < 1e-12
    if preset == "paper":
        assert rel(s.K[0, 0], au.LQRSolution(dt=dt, gamma=0.9).k1) < 1e-14


def test_clustered_eigenvalues_match_scipy() -> None:
    # A = -I with one input (13 unreachable but stable modes): was refused as "no stabilizing
    # solution ... try another dt", because the real Schur form did not converge at one ulp.
    n, dt, gamma = 14, 0.03, 0.9
    s = LinearQuadratic(-np.eye(n), np.ones((n, 1)), np.eye(n), [[1.0]], dt=dt, gamma=gamma)
    g = gamma**dt
    w = s.reward_matrix
    p = sl.solve_discrete_are(
        math.sqrt(g) * s.Ad, math.sqrt(g) * s.Bd, w[:n, :n], w[n:, n:], s=w[:n, n:]
    )
    assert rel(s.P, p) < 1e-9
    kc, *_ = control.dlqr(math.sqrt(g) * s.Ad, math.sqrt(g) * s.Bd, w[:n, :n], w[n:, n:], w[:n, n:])
    assert rel(s.K, kc) < 1e-9


def test_double_integrator_preset() -> None:
    s = LinearQuadratic.preset("double_integrator", dt=0.0, gamma=1.0)
    np.testing.assert_array_equal(s.A, [[0.0, 1.0], [0.0, 0.0]])
    np.testing.assert_array_equal(s.B, [[0.0], [1.0]])
    # The textbook continuous-time answer for Q = I, R = 1: K = [1, sqrt(3)].
    np.testing.assert_allclose(s.K, [[1.0, math.sqrt(3.0)]], rtol=1e-14)
    np.testing.assert_allclose(s.P, [[math.sqrt(3.0), 1.0], [1.0, math.sqrt(3.0)]], rtol=1e-14)


def test_random_preset_is_seeded_and_stabilizable() -> None:
    a = LinearQuadratic.preset("random", n_states=4, n_actions=2, seed=5)
    assert a == LinearQuadratic.preset("random", n_states=4, n_actions=2, seed=5)
    assert a != LinearQuadratic.preset("random", n_states=4, n_actions=2, seed=6)
    assert (a.n_states, a.n_actions) == (4, 2)
    closed = a.Ad - a.Bd @ a.K
    assert np.abs(np.linalg.eigvals(closed)).max() * math.sqrt(a.step_discount) < 1


# -- batches, pickling, errors -------------------------------------------------------------


def test_batches_broadcast_and_scalars() -> None:
    s = LinearQuadratic.preset("double_integrator", dt=0.1)
    assert isinstance(s.value([1.0, 2.0]), float)
    assert s.policy([1.0, 2.0]).shape == (1,)
    assert s.policy(np.zeros((3, 5, 2))).shape == (3, 5, 1)
    assert s.advantage(np.zeros((4, 2)), [0.5]).shape == (4,)
    x_next, reward = s.step(np.ones((3, 1, 2)), np.ones((4, 1)))
    assert x_next.shape == (3, 4, 2) and reward.shape == (3, 4)
    one = s.q_value([0.3, -0.2], [0.1])
    np.testing.assert_array_equal(s.q_value([[0.3, -0.2]] * 2, [[0.1]]), [one, one])
    assert not s.K.flags.writeable


def test_pickle_and_equality() -> None:
    a, b, q, r, nn = random_problem(3, 2, seed=4)
    s = LinearQuadratic(a, b, q, r, nn, dt=0.05, gamma=0.8)
    t = pickle.loads(pickle.dumps(s))
    assert t == s
    np.testing.assert_array_equal(t.K, s.K)
    assert repr(s) == "LinearQuadratic(n_states=3, n_actions=2, dt=0.05, gamma=0.8)"


@pytest.mark.parametrize(
    ("kwargs", "exc", "match"),
    [
        ({"R": 0.0}, ValueError, "R must be positive definite"),
        ({"R": [[1.0, 0.0], [0.0, 1.0]]}, ValueError, r"R must have shape \(m, m\)"),
        ({"Q": [[1.0, 0.0], [0.0, -1.0]]}, ValueError, "positive semidefinite"),
        ({"Q": [[1.0, 0.5], [0.0, 1.0]]}, ValueError, "Q must be symmetric"),
        ({"N": [[2.0], [0.0]]}, ValueError, "positive semidefinite"),
        ({"A": [[1.0, 0.0], [0.0, 0.0]], "B": [[0.0], [1.0]]}, ValueError, "not stabilizable"),
        ({"A": [[1.0, 0.0], [0.0, 0.0]], "Q": np.diag([0.0, 1.0])}, ValueError, "does not see"),
        ({"A": [[0.0, 1.0], [0.0, 0.0]], "Q": np.zeros((2, 2)), "gamma": 1.0}, ValueError, "see"),
        ({"A": [[np.nan, 0.0], [0.0, 0.0]]}, ValueError, "A must be finite"),
        ({"A": [1.0, 2.0]}, ValueError, "A must be a 2-D array"),
        ({"A": "A"}, TypeError, "A must be a real matrix"),
        ({"B": np.ones((3, 1))}, ValueError, r"B must have shape \(n, m\)"),
        ({"dt": -1.0}, ValueError, "dt must be"),
        ({"dt": 1e5}, ValueError, "dt is too long"),
        ({"gamma": 0.0}, ValueError, "gamma must be in"),
        ({"gamma": "x"}, TypeError, "gamma must be a real number"),
    ],
)
def test_bad_problems_are_clear_errors(kwargs, exc, match) -> None:
    args = {"A": [[0.0, 1.0], [0.0, 0.0]], "B": [[1.0], [1.0]], "Q": np.eye(2), "R": 1.0}
    args.update(kwargs)
    with pytest.raises(exc, match=match):
        LinearQuadratic(**args)


def test_discounting_can_make_an_unreachable_mode_harmless() -> None:
    # Re(lambda) = 0.1 < ln(1/gamma)/2: the discounted cost of leaving it alone is finite.
    s = LinearQuadratic(np.diag([0.1, 0.0]), [[0.0], [1.0]], np.eye(2), 1.0, gamma=0.5)
    assert s.K[0, 0] == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(ValueError, match="not stabilizable"):
        LinearQuadratic(np.diag([0.1, 0.0]), [[0.0], [1.0]], np.eye(2), 1.0, gamma=0.9)


def test_batch_and_preset_errors() -> None:
    s = LinearQuadratic.preset("double_integrator")
    with pytest.raises(ValueError, match=r"x must have shape \(\.\.\., 2\)"):
        s.value([1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match=r"u must have shape \(\.\.\., 1\)"):
        s.advantage([1.0, 2.0], [1.0, 2.0])
    with pytest.raises(ValueError, match="x must be finite"):
        s.policy([np.inf, 0.0])
    with pytest.raises(ValueError, match="cannot be broadcast"):
        s.reward(np.zeros((3, 2)), np.zeros((4, 1)))
    with pytest.raises(ValueError, match="unknown preset"):
        LinearQuadratic.preset("pendulum")
    with pytest.raises(ValueError, match="needs n_states and n_actions"):
        LinearQuadratic.preset("random", n_states=3)
    with pytest.raises(ValueError, match="n_states must be in"):
        LinearQuadratic.preset("random", n_states=0, n_actions=1)


def test_readme_example() -> None:
    """The README's example, run as written there."""
    readme = (Path(__file__).parents[1] / "README.md").read_text()
    section = readme.split("## Beyond the paper: n-dimensional")[1]
    section = section.split("\n## ")[0]
    blocks = [b.split("```")[0] for b in section.split("```python\n")[1:]]
    assert len(blocks) == 2
    namespace: dict = {}
    for code in blocks:
        exec(code, namespace)
    assert namespace["learners"].steps_taken > 0
    lq = namespace["lq"]
    np.testing.assert_array_equal(lq.Ad, [[1.0, 0.1], [0.0, 1.0]])
    k = LinearQuadratic(A=[[0.0]], B=[[1.0]], Q=[[1.0]], R=[[1.0]], dt=0.03).K
    assert round(float(k[0, 0]), 5) == 0.93537
