"""The learners' value methods at inputs too large for float64 (issue 24): refused as the
exact solutions refuse them (`LQRSolution`'s ValueError "... overflows float64 at ...: the
input is too large in magnitude"), never inf or NaN returned."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

import advantage_updating as au

BIG = 1e308


def calls() -> dict[str, Callable[[], Any]]:
    di = au.LinearQuadratic.preset("double_integrator", dt=0.1)
    au_lq = au.AdvantageUpdating(2, system=di, seed=1)
    q_lq = au.QLearning(2, system=di, seed=1)
    al = au.AdvantageLearning(2, system=di, seed=1)
    au_1d, q_1d = au.AdvantageUpdating(2, seed=1), au.QLearning(2, seed=1)
    x2, u1 = np.full((2, 2), BIG), np.zeros((2, 1))
    x1, u0 = np.full(2, BIG), np.zeros(2)
    return {
        "AU(system).value": lambda: au_lq.value(x2),
        "AU(system).advantage": lambda: au_lq.advantage(x2, u1),
        "AU(system).advantage_ref": lambda: au_lq.advantage_ref(x2),
        "Q(system).q_value": lambda: q_lq.q_value(x2, u1),
        "Q(system).max_q_value": lambda: q_lq.max_q_value(x2),
        "AL.advantage": lambda: al.advantage(x2, u1),
        "AL.value": lambda: al.value(x2),
        "AU.value": lambda: au_1d.value(x1),
        "AU.advantage": lambda: au_1d.advantage(x1, u0),
        "AU.advantage_ref": lambda: au_1d.advantage_ref(x1),
        "Q.q_value": lambda: q_1d.q_value(x1, u0),
        "Q.max_q_value": lambda: q_1d.max_q_value(x1),
        # The exact solution, the reference the learners match.
        "LQRSolution.value": lambda: au.LQRSolution(0.1, 0.9).value(x1),
    }


@pytest.mark.parametrize("name", list(calls()))
def test_values_that_overflow_float64_are_refused(name: str) -> None:
    with pytest.raises(
        ValueError, match=r"overflows float64 at .*x = .*: the input is too large in magnitude"
    ):
        calls()[name]()


def test_large_but_representable_values_are_returned() -> None:
    # 1e150 squared is 1e300: finite, and returned as it is.
    di = au.LinearQuadratic.preset("double_integrator", dt=0.1)
    learner = au.AdvantageUpdating(2, system=di, seed=1)
    x = np.full((2, 2), 1e150)
    wv = learner.value_matrices
    assert np.allclose(learner.value(x), np.einsum("si,sij,sj->s", x, wv, x), rtol=1e-12, atol=0)
    assert np.all(np.isfinite(au.AdvantageUpdating(2, seed=1).value(np.full(2, 1e150))))
    # act saturates at the action bound instead of overflowing.
    assert np.all(np.abs(learner.act(np.full((2, 2), BIG))) <= 1.0)


def test_advantage_learning_act_names_explore_as_the_other_learners_do() -> None:
    di = au.LinearQuadratic.preset("double_integrator", dt=0.1)
    x = np.zeros((2, 2))
    for learner in (au.AdvantageLearning(2, system=di), au.QLearning(2, system=di)):
        for bad in (0.0, 1, "yes", None):
            with pytest.raises(TypeError, match=r"^explore must be a bool \(True or False\)"):
                learner.act(x, explore=bad)
