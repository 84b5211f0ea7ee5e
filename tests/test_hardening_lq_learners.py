"""Issue 24, the n-dimensional learners: results that were silently wrong (NaN actions from
zero weights, a finite LearnResult.policy_error beside diverged=True) and messages that did
not name the argument."""

from __future__ import annotations

import math

import numpy as np
import pytest

import advantage_updating as au
from advantage_updating import AdvantageUpdating, QLearning

SYSTEMS = {
    "double_integrator": lambda: au.LinearQuadratic.preset("double_integrator", dt=0.1),
    "random 3 x 2": lambda: au.LinearQuadratic.preset("random", n_states=3, n_actions=2, dt=0.1),
    # The scalar loop (beyond the column kernel's n <= 4, m <= 2).
    "random 5 x 3": lambda: au.LinearQuadratic.preset("random", n_states=5, n_actions=3, dt=0.1),
}


@pytest.mark.parametrize("system", list(SYSTEMS))
@pytest.mark.parametrize("cls", [AdvantageUpdating, QLearning])
def test_zero_weights_give_no_nan(cls: type, system: str) -> None:
    s = SYSTEMS[system]()
    n, m = s.n_states, s.n_actions
    learners = cls(3, system=s, explore_prob=0.5, seed=1)
    zero = np.zeros((3, n + m, n + m))
    if cls is AdvantageUpdating:
        learners.advantage_matrices = zero
        learners.value_matrices = np.zeros((3, n, n))
    else:
        learners.q_matrices = zero
    x = np.linspace(-1, 1, 3 * n).reshape(3, n)
    for explore in (False, True):
        u = learners.act(x, explore=explore)
        assert not np.isnan(u).any(), u
    # Undefined (0/0) everywhere: the greedy action is 0, and so is each K_hat entry.
    np.testing.assert_array_equal(learners.act(x), np.zeros((3, m)))
    assert not np.isnan(learners.policy_gains).any()
    # The criterion stays +inf where K_hat is undefined.
    assert learners.policy_error == math.inf
    learners.learn(5)
    assert not np.isnan(learners.act(x)).any()


def test_learn_result_policy_error_is_inf_when_a_system_diverged() -> None:
    s = au.LinearQuadratic.preset("random", n_states=32, n_actions=32, dt=0.1)
    learners = AdvantageUpdating(2, system=s, alpha=1e-6, seed=0)
    result = learners.learn(2000)
    assert result.diverged, result
    assert result.policy_error == math.inf, result


@pytest.mark.parametrize("cls", [AdvantageUpdating, QLearning])
@pytest.mark.parametrize("system", [None, "double_integrator"])
def test_act_names_explore(cls: type, system: str | None) -> None:
    learners = cls(2) if system is None else cls(2, system=SYSTEMS[system]())
    n = 1 if system is None else 2
    x = np.zeros(2) if system is None else np.zeros((2, n))
    for bad in (0.0, 1, "yes", None):
        with pytest.raises(TypeError, match=r"^explore must be a bool"):
            learners.act(x, explore=bad)
    learners.act(x, explore=np.True_)


@pytest.mark.parametrize("seed", [np.array(0.1), np.zeros((2, 2), dtype=int)])
def test_vector_env_reset_names_seed(seed: np.ndarray) -> None:
    env = au.LQRVectorEnv(2)
    with pytest.raises(TypeError, match=r"^seed must be an int"):
        env.reset(seed=seed)


def test_vector_env_reset_takes_a_0d_integer_seed() -> None:
    a, b = au.LQRVectorEnv(2), au.LQRVectorEnv(2)
    np.testing.assert_array_equal(a.reset(seed=np.array(7))[0], b.reset(seed=7)[0])
