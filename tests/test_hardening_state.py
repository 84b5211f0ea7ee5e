"""Restored state passes the checks constructed state does (issue 24): a learner's pickled
state carries its layout (kind, system size, update form), so that a state whose lengths
happen to fit another learner is refused instead of reinterpreted; an environment's state
is checked against its bounds as construction checks its arguments."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

import advantage_updating as au


def lq(n: int, m: int) -> au.LinearQuadratic:
    """A stable system of n states and m actions (any will do: only its size matters)."""
    return au.LinearQuadratic(
        -np.diag(np.arange(1.0, n + 1)), np.ones((n, m)), np.eye(n), np.eye(m), dt=0.1
    )


def layout_cases() -> list[tuple[object, object]]:
    paper = au.LinearQuadratic.preset("paper")
    return [
        # Four weights per system both, w2 of the one is another weight of the other.
        (au.AdvantageUpdating(3, seed=1), au.AdvantageUpdating(3, system=paper)),
        (au.AdvantageUpdating(3, system=paper), au.AdvantageUpdating(3)),
        (au.QLearning(3, seed=1), au.QLearning(3, system=paper)),
        # 15 A weights and 1 V weight per system both.
        (au.AdvantageUpdating(3, system=lq(1, 4)), au.AdvantageUpdating(3, system=lq(3, 1))),
        # 10 Q weights per system: (n + m) = 4 both.
        (au.QLearning(3, system=lq(1, 3)), au.QLearning(3, system=lq(3, 1))),
        (au.QLearning(3, system=lq(1, 4)), au.AdvantageLearning(3, system=lq(1, 4))),
        (au.AdvantageLearning(3, system=lq(2, 2)), au.AdvantageLearning(3, system=lq(3, 1))),
        (
            au.AdvantageUpdating(3, system=paper),
            au.AdvantageUpdating(3, system=paper, method="residual_gradient"),
        ),
    ]


@pytest.mark.parametrize("case", range(len(layout_cases())))
def test_a_state_of_another_layout_is_refused_and_changes_nothing(case: int) -> None:
    source, target = layout_cases()[case]
    state = source.__getstate__()  # type: ignore[attr-defined]
    before = target.__getstate__()  # type: ignore[attr-defined]
    assert all(len(a) == len(b) for a, b in zip(state[:3], before[:3], strict=True))
    name = type(target).__name__
    with pytest.raises(
        ValueError, match=f"^{name}: the state does not fit this learner: it was saved by "
    ):
        target.__setstate__(state)  # type: ignore[attr-defined]
    assert target.__getstate__() == before  # type: ignore[attr-defined]


def test_a_state_of_the_same_layout_restores_whatever_the_seed() -> None:
    a = au.AdvantageUpdating(3, system=lq(1, 4), seed=1)
    a.learn(20)
    b = au.AdvantageUpdating(3, system=lq(1, 4), seed=2)
    b.__setstate__(a.__getstate__())
    assert b.__getstate__() == a.__getstate__()
    c = pickle.loads(pickle.dumps(a))
    assert c.__getstate__() == a.__getstate__()


def test_a_state_without_its_layout_is_refused() -> None:
    a = au.AdvantageUpdating(3)
    weights, flags, streams, steps, layout = a.__getstate__()
    assert "paper's 1-D" in layout
    for bad in [(weights, flags, streams, steps), (weights, flags, streams, steps, None)]:
        with pytest.raises(TypeError, match="layout: str"):
            a.__setstate__(bad)
    with pytest.raises(ValueError, match="saved by nonsense"):
        a.__setstate__((weights, flags, streams, steps, "nonsense"))
