"""The n-dimensional Q-learners' steps to learn against a plain NumPy Q-learner of the
documented protocol, written from the notes (section 5 in n dimensions), not from the Rust.

The question (issue 20): on ``double_integrator_r20`` at dt = 0.1, rate 0.54, an independent
implementation's Q-learning needed 5,277 and 5,209 steps (seeds 0 and 1) where the
project's reports 3,237 and 3,619. The learners here share no random numbers with the
project's, so single runs cannot be compared; their distributions can. The oracle below:
monomial weights z_i z_j (i <= j) of z = (x, u), all starting uniform in [-1e-4, 1e-4]; each
time step x uniform in [-1, 1]^n, a coin (explore with probability 0.5), a uniform action on
exploring steps, else the linear reading clip(-K_hat x) with K_hat = Wuu^-1 Wux; the exact
step x' = Ad x + Bd u and the exact reward R_dt (the system's ``reward``); eq. 7 with the
greedy u' at x'; the criterion of ``experiments.lq``: the mean over a run's learners of
||K_hat - K||_F below 1% of ||K||_F, checked after every step.
"""

from __future__ import annotations

import time

import numpy as np

from advantage_updating import LinearQuadratic, QLearning
from advantage_updating.experiments import lq, lq_system

DT, RATE, N_SYSTEMS = 0.1, 0.54, 100
SEEDS = 24


def _pieces(s: LinearQuadratic) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The upper-triangle indices of z's features, and each weight's share of W (1 or 1/2)."""
    iu, ju = np.triu_indices(s.n_states + s.n_actions)
    return iu, ju, np.where(iu == ju, 1.0, 0.5)


def gains(s: LinearQuadratic, w: np.ndarray) -> np.ndarray:
    """K_hat = Wuu^-1 Wux of every learner's weights w (learners, features): (learners, m, n)."""
    n, p = s.n_states, s.n_states + s.n_actions
    iu, ju, half = _pieces(s)
    wm = np.zeros((len(w), p, p))
    wm[:, iu, ju] = w * half
    wm[:, ju, iu] = w * half
    if s.n_actions == 1:
        return wm[:, n:, :n] / wm[:, n:, n:]
    return np.linalg.solve(wm[:, n:, n:], wm[:, n:, :n])


def act(gain: np.ndarray, x: np.ndarray) -> np.ndarray:
    """The linear reading clip(-K_hat x)."""
    return np.clip(-(gain * x[:, None, :]).sum(2), -1, 1)


def q_update(
    s: LinearQuadratic, w: np.ndarray, gain: np.ndarray, x: np.ndarray, u: np.ndarray, alpha: float
) -> np.ndarray:
    """Eq. 7 on the exact transition: w + alpha delta phi(z), delta = R_dt + g Q(x', u*(x'))
    - Q(z), u*(x') the greedy action of ``gain`` (the learners' K_hat)."""
    iu, ju, _ = _pieces(s)
    xp = x @ s.Ad.T + u @ s.Bd.T
    z, zp = np.hstack([x, u]), np.hstack([xp, act(gain, xp)])
    fz, fp = z[:, iu] * z[:, ju], zp[:, iu] * zp[:, ju]
    delta = s.reward(x, u) + s.step_discount * (w * fp).sum(1) - (w * fz).sum(1)
    return w + alpha * delta[:, None] * fz


def numpy_q_learning(
    s: LinearQuadratic,
    alpha: float,
    n_runs: int,
    n_systems: int,
    tol: float,
    max_steps: int,
    rng: np.random.Generator,
) -> np.ndarray:
    """Steps to learn of ``n_runs`` independent runs of ``n_systems`` Q-learners each (the
    runs not yet done stepped as one batch): a run's count is the first step after which the
    mean over its learners of ||K_hat - K||_F is below ``tol`` (-1: not within
    ``max_steps``)."""
    n, m = s.n_states, s.n_actions
    w = rng.uniform(-1e-4, 1e-4, (n_runs * n_systems, len(_pieces(s)[0])))
    run = np.repeat(np.arange(n_runs), n_systems)  # the run of each learner
    steps = np.full(n_runs, -1)
    gain = gains(s, w)
    for step in range(1, max_steps + 1):
        k = len(w)
        x = rng.uniform(-1, 1, (k, n))
        explores = rng.uniform(size=k) < 0.5
        u_explore = rng.uniform(-1, 1, (k, m))
        u = np.where(explores[:, None], u_explore, act(gain, x))
        w = q_update(s, w, gain, x, u, alpha)
        gain = gains(s, w)
        err = np.sqrt(((gain - s.K) ** 2).sum((1, 2)))
        live = np.unique(run)
        mean_err = np.bincount(run, err, minlength=n_runs)[live] / n_systems
        done = live[mean_err < tol]
        if len(done):
            steps[done] = step
            keep = ~np.isin(run, done)
            w, gain, run = w[keep], gain[keep], run[keep]
            if not len(w):
                break
    return steps


def test_one_update_is_the_learners_update() -> None:
    # The oracle's arithmetic against QLearning.update on the same weights and transitions
    # (greedy and exploring actions), so that the comparison below is one of protocols.
    s = lq_system("double_integrator_r20", DT)
    ql = QLearning(64, system=s, alpha=RATE, seed=5, maximizer="linear")
    rng = np.random.default_rng(1)
    ql.q_matrices = -s.q_matrix + rng.normal(0, 0.3, (64, 3, 3)) * np.eye(3)
    iu, ju, _ = _pieces(s)
    for _ in range(3):
        wm = ql.q_matrices
        w = wm[:, iu, ju] / _pieces(s)[2]
        gain = gains(s, w)
        np.testing.assert_allclose(gain, ql.policy_gains, rtol=1e-12)
        x = rng.uniform(-1, 1, (64, 2))
        u = np.where(rng.uniform(size=(64, 1)) < 0.5, rng.uniform(-1, 1, (64, 1)), act(gain, x))
        x_next, reward = s.step(x, u)
        ql.update(x, u, reward, x_next)
        want = q_update(s, w, gain, x, u, RATE)
        got = ql.q_matrices[:, iu, ju] / _pieces(s)[2]
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-14)


def test_the_q_learners_steps_to_learn_match_a_plain_numpy_q_learner() -> None:
    start = time.perf_counter()
    s = lq_system("double_integrator_r20", DT)
    # experiments.lq's criterion: rel_tol ||K||_F, rel_tol of the presets.
    tol = lq._tol("double_integrator_r20", DT, lq.PRESETS["default"].rel_tol)
    assert tol == 0.01 * np.linalg.norm(s.K)
    ours = []
    for seed in range(SEEDS):
        r = QLearning(N_SYSTEMS, system=s, alpha=RATE, seed=seed, maximizer="linear").learn(
            20_000, tol=tol
        )
        assert r.learned and r.n_diverged == 0
        ours.append(r.steps)
    ours_a = np.array(ours, dtype=float)
    # The lq report's two runs (seeds 0 and 1 at this rate).
    assert ours[:2] == [3237, 3619]
    oracle = numpy_q_learning(
        s, RATE, SEEDS, N_SYSTEMS, tol, 20_000, np.random.default_rng(20_2024)
    ).astype(float)
    assert np.all(oracle > 0), oracle
    # Welch's t on the means of the two samples of runs: the two implementations of one
    # protocol agree when |t| < 3 (two-sided, ~0.3% false alarms under normality).
    se = np.sqrt(ours_a.var(ddof=1) / SEEDS + oracle.var(ddof=1) / SEEDS)
    t = (ours_a.mean() - oracle.mean()) / se
    seconds = time.perf_counter() - start
    summary = (
        f"project {ours_a.mean():.0f} +- {ours_a.std(ddof=1) / np.sqrt(SEEDS):.0f}, "
        f"numpy {oracle.mean():.0f} +- {oracle.std(ddof=1) / np.sqrt(SEEDS):.0f}, "
        f"t = {t:+.2f}, {seconds:.1f} s"
    )
    print(summary)
    assert abs(t) < 3, summary
    # The comparison resolves a difference as large as the one reported: the independent
    # runs' mean, 5,243, is more than 3 standard errors of the difference from both means.
    assert 5243 - max(ours_a.mean(), oracle.mean()) > 3 * se, summary
    # Where the independent implementation's 5,277 and 5,209 fall (reported, not asserted:
    # two runs say little about a distribution this wide).
    both = np.concatenate([ours_a, oracle])
    print(f"runs at >= 5,209 steps: {np.mean(both >= 5209):.0%} of {len(both)}")
