"""The mean field of every algorithm and method (advantage_updating.experiments.meanfield):
its exact quadrature against Monte Carlo and against itself with more nodes, the optimum as
a fixed point, the Jacobian against finite differences, the residual gradient's symmetric
negative definite Jacobian, the numbers an independent implementation reported for
double_integrator_r20 (issue 20), and bad arguments (issue 24). The direct method's
Monte Carlo results before the methods existed are frozen here (commit dce2a07)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from advantage_updating import LinearQuadratic
from advantage_updating import meanfield as former_path
from advantage_updating.experiments import lq_system, meanfield

#: (algorithm, method, phi) for every algorithm and method, phi = 0.3 for the mix.
CASES = [
    (alg, method, 0.3 if method == "residual" else None)
    for alg in meanfield.ALGORITHMS
    for method in meanfield.METHODS
]
IDS = [f"{a}-{m}" for a, m, _ in CASES]


def _kw(alg: str, method: str, phi: float | None) -> dict[str, Any]:
    return {"method": method, "phi": phi, **({"k": 2.0} if alg == "advantage_learning" else {})}


def _near_optimum(s: LinearQuadratic, alg: str, seed: int = 0, size: float = 0.02) -> np.ndarray:
    """w* with relative noise of ``size``: off the fixed point, where nothing clips."""
    k = 2.0 if alg == "advantage_learning" else None
    w = meanfield.optimal_weights(s, alg, k=k)
    w = w * (1 + size * np.random.default_rng(seed).standard_normal(len(w)))
    spec = meanfield._method(s, alg, "direct", None, k)
    assert meanfield._no_clipping(s, spec, w, 0.5)
    return w


@pytest.mark.parametrize(("alg", "method", "phi"), CASES, ids=IDS)
def test_the_quadrature_is_the_monte_carlo_mean(alg: str, method: str, phi: float | None) -> None:
    s = lq_system("double_integrator_r20", 0.1)
    w = _near_optimum(s, alg)
    kw = _kw(alg, method, phi)
    exact = meanfield.expected_update(s, alg, w, quadrature="gauss", **kw)
    runs = np.array(
        [
            meanfield.expected_update(
                s, alg, w, quadrature="monte_carlo", n_samples=40_000, seed=seed, **kw
            )
            for seed in range(8)
        ]
    )
    se = runs.std(axis=0, ddof=1) / np.sqrt(len(runs))
    assert np.all(se < 0.05 * np.abs(exact).max()), (se, exact)  # the comparison resolves G
    assert np.all(np.abs(runs.mean(axis=0) - exact) < 5 * se), (runs.mean(axis=0), exact, se)


@pytest.mark.parametrize("name", ["double_integrator_r20", "random_4x2_r5"])
@pytest.mark.parametrize(("alg", "method", "phi"), CASES, ids=IDS)
def test_the_quadrature_is_exact(name: str, alg: str, method: str, phi: float | None) -> None:
    s = lq_system(name, 0.1)
    w = _near_optimum(s, alg, size=0.01)
    kw = _kw(alg, method, phi)
    five = meanfield.expected_update(s, alg, w, quadrature="gauss", nodes=5, **kw)
    seven = meanfield.expected_update(s, alg, w, quadrature="gauss", nodes=7, **kw)
    assert np.abs(five - seven).max() < 1e-12 * np.abs(seven).max(), (five, seven)
    # "auto" takes it here (nothing clips).
    np.testing.assert_array_equal(meanfield.expected_update(s, alg, w, **kw), five)


def _full_grid_update(s: LinearQuadratic, alg: str, w: np.ndarray, nodes: int, **kw: Any):
    """G on the full tensor grid, ``nodes`` nodes in every variable (explore half, greedy
    half, normalizing points), as the module took it before it gave the actions and
    Q-learning's and advantage learning's states 3 nodes."""
    n, m = s.n_states, s.n_actions
    ex, ex_w = meanfield._grid(n + m, nodes)
    gr, gr_w = meanfield._grid(n, nodes)
    pts = meanfield._Points(
        np.concatenate([ex[:, :n], gr]),
        np.concatenate([ex[:, n:], np.zeros((len(gr), m))]),
        np.concatenate([np.zeros(len(ex), bool), np.ones(len(gr), bool)]),
        np.concatenate([0.5 * ex_w, 0.5 * gr_w]),
        ex,
        ex_w,
        "gauss",
    )
    spec = meanfield._method(s, alg, kw.get("method", "direct"), kw.get("phi"), kw.get("k"))
    rates = meanfield._rates(spec.algorithm, None)
    return meanfield._Problem(s, spec, pts).update(w, rates)


@pytest.mark.parametrize("name", ["double_integrator_r20", "random_4x2_r5"])
@pytest.mark.parametrize(("alg", "method", "phi"), CASES, ids=IDS)
def test_three_nodes_in_the_actions_are_as_exact(name, alg, method, phi) -> None:
    # The integrands' degree is <= 4 in each action (and in Q-learning's and advantage
    # learning's states): the 3 nodes given them match 5 nodes in every variable.
    s = lq_system(name, 0.1)
    w = _near_optimum(s, alg, size=0.01)
    kw = _kw(alg, method, phi)
    full = _full_grid_update(s, alg, w, 5, **kw)
    got = meanfield.expected_update(s, alg, w, quadrature="gauss", nodes=5, **kw)
    assert np.abs(got - full).max() < 1e-12 * np.abs(full).max(), (got, full)


@pytest.mark.parametrize(("alg", "method", "phi"), CASES, ids=IDS)
def test_the_jacobian_at_any_rates_is_the_complex_step_of_g(alg, method, phi) -> None:
    # Oracle: the complex step of G at the rates, column by column, against the Jacobian
    # combined from the complex steps of the parts kept for w (reused across rates).
    s = lq_system("double_integrator_r20", 0.1)
    w = _near_optimum(s, alg)
    opts = meanfield._Options(method, phi, 2.0 if alg == "advantage_learning" else None)
    problem, w, _ = meanfield._setup(s, alg, None, w, opts)
    names = [{"beta": 0.1}, {"beta": 0.7, "omega": 0.3}, None]
    for rates in names if alg == "advantage_updating" else [None, {"alpha": 0.4}]:
        r = meanfield._rates(problem.spec.algorithm, rates)
        expect = np.empty((len(w), len(w)))
        for j in range(len(w)):
            h = 1e-30 * max(1.0, abs(w[j]))
            e = w.astype(complex)
            e[j] += 1j * h
            expect[:, j] = problem.update(e, r).imag / h
        np.testing.assert_array_equal(problem.jacobian(w, r), expect)


def test_too_few_nodes_are_not_exact() -> None:
    # Update 12's integrand has degree 8 (delta * phi(z).phi(zg) * psi(x)): 3 nodes (exact
    # to degree 5) miss it, 4 (degree 7) too, 5 (degree 9) not.
    s = lq_system("double_integrator_r20", 0.1)
    w = _near_optimum(s, "au")
    g = {n: meanfield.expected_update(s, "au", w, nodes=n) for n in (3, 4, 5, 6)}
    assert np.abs(g[3] - g[6]).max() > 1e-6 * np.abs(g[6]).max()
    assert np.abs(g[4] - g[6]).max() > 1e-9 * np.abs(g[6]).max()
    assert np.abs(g[5] - g[6]).max() < 1e-13 * np.abs(g[6]).max()


@pytest.mark.parametrize("dt", [0.0, 1e-3, 0.1])
@pytest.mark.parametrize("name", ["paper", "paper_2x", "double_integrator_r20", "random_4x2_r5"])
def test_the_optimum_is_a_fixed_point_of_every_method(name: str, dt: float) -> None:
    s = lq_system(name, dt)
    for alg, method, phi in CASES:
        if alg != "advantage_updating" and dt == 0:
            continue
        kw = _kw(alg, method, phi)
        w = meanfield.optimal_weights(s, alg, k=kw.get("k"))
        rates = {"beta": 0.5} if alg == "advantage_updating" else None
        g = meanfield.expected_update(s, alg, w, rates, **kw)
        assert np.abs(g).max() < 1e-12 * max(1.0, np.abs(w).max()), (alg, method, g)


def test_where_the_box_binds_the_optimum_is_no_fixed_point_and_auto_samples() -> None:
    di = lq_system("double_integrator", 0.1)
    for alg, method, phi in CASES:
        kw = _kw(alg, method, phi)
        st = meanfield.stability(di, alg, n_samples=5_000, **kw)
        assert st.quadrature == "monte_carlo" and st.residual_at_optimum > 1e-4, (alg, method)
    st = meanfield.stability(lq_system("double_integrator_r20", 0.1), "q")
    assert st.quadrature == "gauss" and st.clipped_fraction == 0


@pytest.mark.parametrize(("alg", "method", "phi"), CASES, ids=IDS)
def test_the_jacobian_is_the_derivative(alg: str, method: str, phi: float | None) -> None:
    # The complex-step Jacobian of the exact G against central differences of it, with a
    # step whose truncation (h^2) and rounding (eps / h) errors are both ~1e-10.
    s = lq_system("double_integrator_r20", 0.1)
    w = _near_optimum(s, alg, seed=1)
    kw = _kw(alg, method, phi)
    rates = {"beta": 0.7, "omega": 0.4} if alg == "advantage_updating" else None
    jac = meanfield.jacobian(s, alg, w, rates, **kw)
    fd = np.empty_like(jac)
    for j in range(len(w)):
        h = 1e-5 * max(1.0, abs(w[j]))
        e = np.zeros(len(w))
        e[j] = h
        up = meanfield.expected_update(s, alg, w + e, rates, **kw)
        down = meanfield.expected_update(s, alg, w - e, rates, **kw)
        fd[:, j] = (up - down) / (2 * h)
    assert np.abs(jac - fd).max() < 1e-7 * np.abs(jac).max(), np.abs(jac - fd).max()


@pytest.mark.parametrize("name", ["double_integrator_r20", "paper_2x", "paper"])
@pytest.mark.parametrize("alg", meanfield.ALGORITHMS)
def test_the_residual_gradients_jacobian_is_symmetric_negative_definite(
    name: str, alg: str
) -> None:
    # At w* every residual is 0, so the Jacobian of gradient descent on the mean squared
    # residuals (beta = alpha: one loss for all weights) is minus a Gram matrix.
    s = lq_system(name, 0.1)
    k = 2.0 if alg == "advantage_learning" else None
    jac = meanfield.jacobian(
        s, alg, meanfield.optimal_weights(s, alg, k=k), method="residual_gradient", k=k
    )
    assert np.abs(jac - jac.T).max() < 1e-12 * np.abs(jac).max()
    assert np.linalg.eigvalsh((jac + jac.T) / 2).max() < 0
    # With beta != alpha it is no longer symmetric.
    if alg == "advantage_updating":
        other = meanfield.jacobian(
            s, alg, meanfield.optimal_weights(s, alg), {"beta": 0.5}, method="residual_gradient"
        )
        assert np.abs(other - other.T).max() > 1e-6 * np.abs(other).max()


def test_advantage_learning_with_k_dt_one_is_q_learning() -> None:
    s = lq_system("double_integrator_r20", 0.1)
    np.testing.assert_allclose(
        meanfield.optimal_weights(s, "al", k=10.0), meanfield.optimal_weights(s, "q"), atol=1e-13
    )
    w = _near_optimum(s, "q")
    for method, phi in [("direct", None), ("residual", 0.4), ("residual_gradient", None)]:
        a = meanfield.expected_update(s, "al", w, method=method, phi=phi, k=10.0)
        q = meanfield.expected_update(s, "q", w, method=method, phi=phi)
        np.testing.assert_allclose(a, q, rtol=1e-12, atol=1e-15)


# -- the mix and update 12 ------------------------------------------------------------------


def _gauss_mean_of_update12_term(s: LinearQuadratic, w: np.ndarray) -> np.ndarray:
    """E[delta |phi(zg)|^2 psi(x)] over the protocol (explore coin 0.5), written out on a
    tensor Gauss-Legendre grid with the system's own step and reward (not meanfield's)."""
    n, m = s.n_states, s.n_actions
    na = (n + m) * (n + m + 1) // 2
    wa, wv = meanfield.matrix_of(w[:na], n + m), meanfield.matrix_of(w[na:], n)
    t, c = np.polynomial.legendre.leggauss(6)
    grids = [np.stack(np.meshgrid(*[t] * d, indexing="ij"), -1).reshape(-1, d) for d in (3, 2)]
    weights = [np.prod(np.stack(np.meshgrid(*[c / 2] * d, indexing="ij"), -1), -1).ravel()
               for d in (3, 2)]  # fmt: skip
    gain = np.linalg.solve(wa[n:, n:], wa[n:, :n])
    total = 0.0
    for (pts, wts), greedy in zip(zip(grids, weights, strict=True), (False, True), strict=True):
        x = pts[:, :n]
        ug = np.clip(-x @ gain.T, -1, 1)
        u = ug if greedy else pts[:, n:]
        xp, reward = s.step(x, u)
        q = lambda m_, v: np.einsum("ki,ij,kj->k", v, m_, v)  # noqa: E731
        zg, z = np.hstack([x, ug]), np.hstack([x, u])
        delta = q(wa, zg) + (reward + s.step_discount * q(wv, xp) - q(wv, x)) / s.dt - q(wa, z)
        i, j = np.triu_indices(n + m)
        fg = zg[:, i] * zg[:, j]
        a, b = np.triu_indices(n)
        total = total + 0.5 * wts @ ((delta * (fg**2).sum(1))[:, None] * (x[:, a] * x[:, b]))
    return np.concatenate([np.zeros(na), total])


def test_the_mix_is_the_interpolation_of_direct_and_residual_gradient() -> None:
    # Baird 1995: dw = (1 - phi) dw_direct + phi dw_rg, both from the same weights (update
    # 12's direct change the one the direct A step makes), so G_mix interpolates exactly.
    s = lq_system("double_integrator_r20", 0.1)
    w = _near_optimum(s, "au", seed=2, size=0.05)
    rates = {"beta": 0.6, "omega": 0.8}
    d = meanfield.expected_update(s, "au", w, rates)
    rg = meanfield.expected_update(s, "au", w, rates, method="residual_gradient")
    # The update-12 term the mix would gain if it followed the mixed A step instead.
    assert np.abs(_gauss_mean_of_update12_term(s, w)).max() > 1e-3
    for phi in (0.1, 0.5, 0.9):
        mix = meanfield.expected_update(s, "au", w, rates, method="residual", phi=phi)
        want = (1 - phi) * d + phi * rg
        np.testing.assert_allclose(mix, want, rtol=0, atol=1e-13 * np.abs(want).max())
    np.testing.assert_array_equal(
        meanfield.expected_update(s, "au", w, rates, method="residual", phi=0.0), d
    )
    np.testing.assert_allclose(
        meanfield.expected_update(s, "au", w, rates, method="residual", phi=1.0), rg, atol=1e-17
    )


# -- the numbers an independent implementation reported (issue 20) --------------------------


def test_the_independent_implementations_numbers() -> None:
    # double_integrator_r20 at dt = 0.1, advantage updating, per unit rate, as reported to
    # their last digit (so within one unit of it).
    s = lq_system("double_integrator_r20", 0.1)
    direct = {1.0: 0.0224, 0.5: 0.0071, 0.3: 0.0015, 0.2: -0.0004, 0.1: -0.0009}
    for ratio, theirs in direct.items():
        ours = meanfield.max_real_part(s, "au", {"beta": ratio})
        assert ours == pytest.approx(theirs, abs=1e-4), (ratio, ours)
    rg = meanfield.max_real_part(s, "au", method="residual_gradient")
    assert rg == pytest.approx(-0.0011, abs=1e-4)
    # Their mix is Baird's (1 - phi) G_direct + phi G_rg, as ours.
    for phi, theirs in {0.1: -0.0045, 0.2: -0.029, 0.3: -0.027, 0.5: -0.008}.items():
        ours = meanfield.max_real_part(s, "au", method="residual", phi=phi)
        digits = 1e-4 if phi == 0.1 else 1e-3
        assert ours == pytest.approx(theirs, abs=digits), (phi, ours)


def test_the_beta_boundary_of_the_direct_form() -> None:
    s = lq_system("double_integrator_r20", 0.1)
    b = meanfield.beta_boundary(s)
    assert b is not None and 0.2 < b < 0.3
    assert meanfield.max_real_part(s, "au", {"beta": b - 1e-3}) < 0
    assert meanfield.max_real_part(s, "au", {"beta": b + 1e-3}) > 0
    # The residual gradient is stable at every beta: no crossing.
    assert meanfield.beta_boundary(s, method="residual_gradient") is None


def test_the_stability_table() -> None:
    s = lq_system("double_integrator_r20", 0.1)
    rows = meanfield.stability_table(s, ratios=(1.0, 0.1), phis=(0.25,))
    # 3 methods x 2 ratios for advantage updating, 3 methods for the other two.
    assert len(rows) == 3 * 2 + 3 + 3
    assert all(tuple(r) == meanfield.TABLE_COLUMNS for r in rows)
    by = {(r["algorithm"], r["method"], r["beta_ratio"]): r for r in rows}
    au = by["advantage_updating", "direct", 1.0]
    assert au["phi"] == 0.0 and not au["stable"] and au["max_real"] > 0.02
    assert au["quadrature"] == "gauss" and au["residual_at_optimum"] < 1e-15
    assert by["advantage_updating", "direct", 0.1]["stable"]
    assert by["advantage_updating", "residual_gradient", 1.0]["phi"] == 1.0
    al = by["advantage_learning", "residual", None]
    assert al["phi"] == 0.25 and al["k"] == 1.0 and al["omega_ratio"] is None
    assert al["max_real"] == meanfield.max_real_part(s, "al", method="residual", phi=0.25, k=1.0)


# -- before the methods ---------------------------------------------------------------------


def test_the_direct_monte_carlo_results_are_the_former_ones() -> None:
    # Frozen from meanfield at commit dce2a07 (Monte Carlo only); the temporal difference is
    # now written in the scaled model, which moves them by rounding only.
    s = lq_system("double_integrator_r20", 0.1)
    w = meanfield.optimal_weights(s, "q") + 0.01 * np.arange(6)
    g = meanfield.expected_update(s, "q", w, n_samples=20_000, quadrature="monte_carlo")
    former = [-0.0034159737440857315, -0.0005535933419979663, -0.0010779531256251429,
              -0.0037491804087200803, -0.001747426313054642, -0.005530611732089729]  # fmt: skip
    np.testing.assert_allclose(g, former, rtol=1e-12)
    w = meanfield.optimal_weights(s, "au") + 0.01 * np.arange(9)
    g = meanfield.expected_update(
        s, "au", w, {"beta": 0.3, "omega": 0.5}, n_samples=20_000, seed=3, quadrature="monte_carlo"
    )
    former = [-0.004733481841234625, 0.007642007363562788, 0.0022575368617357883,
              -0.0034861514316399684, 0.009563997362552822, -0.0040580867056079885,
              -0.0016074984678388958, 0.0026969041939819325, -0.0014854966528338182]  # fmt: skip
    np.testing.assert_allclose(g, former, rtol=1e-9)
    st = meanfield.stability(lq_system("double_integrator", 0.1), "au", n_samples=20_000)
    assert st.quadrature == "monte_carlo"
    assert st.clipped_fraction == 0.36335
    assert st.max_real_at_optimum == pytest.approx(-0.03285406902912732, rel=1e-9)
    assert st.fixed_point_gain_error == pytest.approx(0.554190191107729, rel=1e-9)
    assert st.max_real_at_fixed_point == pytest.approx(-0.04678406945299175, rel=1e-9)


def test_the_former_path_has_the_new_functions() -> None:
    assert former_path.stability_table is meanfield.stability_table
    assert former_path.beta_boundary is meanfield.beta_boundary
    assert "max_real_part" in former_path.__all__


# -- bad arguments (issue 24) ---------------------------------------------------------------


def test_bad_arguments_are_refused() -> None:
    s = lq_system("double_integrator_r20", 0.1)
    w = meanfield.optimal_weights(s, "au")
    eu = meanfield.expected_update
    with pytest.raises(TypeError, match="explore_prob must be a real number"):
        eu(s, "au", w, explore_prob=True)
    with pytest.raises(TypeError, match="explore_prob must be a real number"):
        meanfield.stability(s, "q", explore_prob=0.5 + 0j)
    with pytest.raises(ValueError, match=r"explore_prob must be in \[0, 1\]"):
        eu(s, "au", w, explore_prob=float("nan"))
    with pytest.raises(TypeError, match="weights must be real numbers"):
        eu(s, "au", np.ones(9, dtype=bool))
    with pytest.raises(TypeError, match="weights must be real numbers"):
        eu(s, "au", w + 0j)
    with pytest.raises(TypeError, match="weights must be real numbers"):
        meanfield.jacobian(s, "au", [True] * 9)
    with pytest.raises(ValueError, match="weights must be 9 finite numbers"):
        eu(s, "au", w[:-1])
    with pytest.raises(ValueError, match="m must be a square matrix"):
        meanfield.weights_of(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="m must be a square matrix"):
        meanfield.weights_of(np.zeros(3))
    with pytest.raises(TypeError, match="m must be real numbers"):
        meanfield.weights_of(np.eye(2, dtype=complex))
    with pytest.raises(ValueError, match="w must be 6 weights for k = 3"):
        meanfield.matrix_of(np.zeros(5), 3)
    with pytest.raises(ValueError, match="method must be one of"):
        eu(s, "au", w, method="td")
    with pytest.raises(ValueError, match="method must be one of"):
        eu(s, "au", w, method=None)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"phi must be in \[0, 1\]"):
        eu(s, "au", w, method="residual", phi=1.5)
    with pytest.raises(ValueError, match=r"phi must be in \[0, 1\]"):
        eu(s, "au", w, method="residual", phi=-0.1)
    with pytest.raises(ValueError, match="no fixed-phi ODE"):
        eu(s, "au", w, method="residual", phi="auto")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="no fixed-phi ODE"):
        eu(s, "au", w, method="residual")
    with pytest.raises(TypeError, match="phi must be a real number"):
        eu(s, "au", w, method="residual", phi=True)
    with pytest.raises(ValueError, match="phi is for method='residual' only"):
        eu(s, "au", w, method="residual_gradient", phi=0.5)
    with pytest.raises(ValueError, match="phi is for method='residual' only"):
        eu(s, "au", w, phi=0.5)
    with pytest.raises(ValueError, match="k is advantage learning's"):
        eu(s, "au", w, k=1.0)
    with pytest.raises(ValueError, match="k must be a finite number > 0"):
        meanfield.optimal_weights(s, "al", k=0.0)
    with pytest.raises(ValueError, match="dt must be > 0 for advantage_learning"):
        meanfield.optimal_weights(lq_system("paper", 0.0), "al")
    with pytest.raises(ValueError, match="dt must be > 0 for q_learning"):
        meanfield.stability(lq_system("paper", 0.0), "q")
    with pytest.raises(ValueError, match="algorithm must be one of"):
        meanfield.stability(s, "sarsa")
    with pytest.raises(ValueError, match="quadrature must be one of"):
        eu(s, "au", w, quadrature="simpson")
    with pytest.raises(ValueError, match="nodes must be >= 1"):
        eu(s, "au", w, nodes=0)
    with pytest.raises(TypeError, match="nodes must be an integer"):
        eu(s, "au", w, nodes=5.0)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="n_samples must be an integer"):
        eu(s, "au", w, n_samples=True)
    with pytest.raises(ValueError, match="seed must be >= 0"):
        eu(s, "au", w, seed=-1)
    with pytest.raises(TypeError, match=r"rates\['beta'\] must be a real number"):
        eu(s, "au", w, {"beta": True})
    with pytest.raises(ValueError, match="rates must be finite and >= 0"):
        eu(s, "au", w, {"beta": -1.0})
    with pytest.raises(TypeError, match="system must be a LinearQuadratic"):
        eu("double_integrator_r20", "au", w)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="more than"):
        eu(s, "au", w, quadrature="gauss", nodes=200)
    with pytest.raises(ValueError, match="low and high must satisfy"):
        meanfield.beta_boundary(s, low=0.5, high=0.2)
    with pytest.raises(ValueError, match="xtol must be a finite number > 0"):
        meanfield.beta_boundary(s, xtol=0.0)
