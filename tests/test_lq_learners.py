"""The n-dimensional learners (LQAdvantageUpdating, LQQLearning) on LinearQuadratic systems.

What is checked: on the paper's system (n = m = 1) both learn like the 1-D classes; on
systems whose optimal action stays inside the box on the protocol's states they learn to
the criterion (Q-learning the double integrator with R = 20, advantage updating two
decoupled copies of the paper's system); the exact optimum is a fixed point (in the Rust
tests); numbers depend on the seed and a system's index only; bad input is refused.
"""

from __future__ import annotations

import numpy as np
import pytest

from advantage_updating import (
    AdvantageUpdating,
    LinearQuadratic,
    LQAdvantageUpdating,
    LQQLearning,
)


def double_integrator(dt: float, r: float = 20.0) -> LinearQuadratic:
    # R = 20: ||K||_inf < 1, so the greedy action stays inside [-1, 1] on [-1, 1]^2.
    return LinearQuadratic([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], np.eye(2), r, dt=dt)


def test_the_papers_system_learns_as_the_1d_learners_do() -> None:
    paper = LinearQuadratic.preset("paper", dt=0.01)
    ours = LQAdvantageUpdating(100, system=paper).learn(10_000, tol=0.01)
    theirs = AdvantageUpdating(100, dt=0.01).learn(10_000, tol=0.01)
    assert ours.learned and theirs.learned
    # Different random numbers, the same arithmetic: 1-D learners take ~190 steps here.
    assert 0.7 < ours.steps / theirs.steps < 1.3, (ours.steps, theirs.steps)
    q = LQQLearning(100, system=paper).learn(100_000, tol=0.01)
    assert q.learned and q.steps > 3 * ours.steps


def test_continuous_time_advantage_updating() -> None:
    ours = LQAdvantageUpdating(50, system=LinearQuadratic.preset("paper", dt=0.0))
    result = ours.learn(10_000, tol=0.01)
    assert result.learned, result
    np.testing.assert_allclose(ours.policy_gains[:, 0, 0], ours.system.K[0, 0], atol=0.1)


def test_q_learning_learns_the_double_integrator() -> None:
    s = double_integrator(0.1)
    q = LQQLearning(20, system=s, alpha=0.3)
    result = q.learn(50_000, tol=0.05)
    assert result.learned and not result.diverged, result
    gains = q.policy_gains
    assert gains.shape == (20, 1, 2)
    err = np.linalg.norm(gains - s.K, axis=(1, 2)).mean()
    assert err == pytest.approx(result.policy_error, rel=1e-12)


def test_advantage_updating_learns_two_decoupled_copies_of_the_papers_system() -> None:
    s = LinearQuadratic(np.zeros((2, 2)), np.eye(2), np.eye(2), np.eye(2), dt=0.1)
    au = LQAdvantageUpdating(20, system=s, alpha=0.03, beta=0.03, omega=0.03)
    result = au.learn(50_000, tol=0.05)
    assert result.learned, result
    assert au.advantage_matrices.shape == (20, 4, 4)
    assert au.value_matrices.shape == (20, 2, 2)
    # V(x) = x'Wv x approaches V* = -x'Px.
    np.testing.assert_allclose(au.value_matrices.mean(axis=0), -s.P, atol=0.15)


def test_the_box_reading_learns_the_papers_system() -> None:
    paper = LinearQuadratic.preset("paper", dt=0.1)
    au = LQAdvantageUpdating(20, system=paper, maximizer="box")
    assert au.maximizer == "box" and au.learn(10_000, tol=0.05).learned
    assert LQQLearning(20, system=paper, maximizer="box").learn(10_000, tol=0.05).learned
    two = LinearQuadratic(np.zeros((2, 2)), np.eye(2), np.eye(2), np.eye(2))
    with pytest.raises(ValueError, match="needs a single action"):
        LQAdvantageUpdating(system=two, maximizer="box")
    with pytest.raises(ValueError, match="maximizer must be 'linear' or 'box'"):
        LQQLearning(system=paper, maximizer="vertex")


def test_numbers_depend_on_seed_and_index_only() -> None:
    s = double_integrator(0.03)
    a = LQAdvantageUpdating(6, system=s, seed=3)
    a.learn(200)
    b = LQAdvantageUpdating(4, system=s, seed=3)
    for _ in range(4):
        b.learn(50)
    np.testing.assert_array_equal(a.advantage_matrices[:4], b.advantage_matrices)
    np.testing.assert_array_equal(a.value_matrices[:4], b.value_matrices)
    assert a.steps == b.steps == 200
    q1 = LQQLearning(3, system=s, seed=3)
    q2 = LQQLearning(3, system=s, seed=3)
    # Q-learners start from the advantage learners' A weights.
    np.testing.assert_array_equal(
        q1.q_matrices, LQAdvantageUpdating(3, system=s, seed=3).advantage_matrices
    )
    q1.learn(100)
    q2.learn(100)
    np.testing.assert_array_equal(q1.q_matrices, q2.q_matrices)


def test_bad_input_is_refused() -> None:
    s = double_integrator(0.1)
    with pytest.raises(ValueError, match="alpha must be a finite number > 0"):
        LQAdvantageUpdating(system=s, alpha=0.0)
    with pytest.raises(ValueError, match="n_systems must be an integer >= 1"):
        LQQLearning(0, system=s)
    with pytest.raises(ValueError, match="no continuous-time form"):
        LQQLearning(system=double_integrator(0.0))
    with pytest.raises(TypeError):
        LQAdvantageUpdating(10)  # type: ignore[call-arg]
    with pytest.raises(ValueError, match="tol must be"):
        LQAdvantageUpdating(system=s).learn(10, tol=-1.0)
    with pytest.raises(ValueError, match="max_steps"):
        LQAdvantageUpdating(system=s).learn(-1)
