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


SINGLE_ENVS = {
    "LQREnv": lambda: au.LQREnv(dt=0.1, x_bound=1.5),
    "LinearQuadraticEnv": lambda: au.LinearQuadraticEnv("double_integrator", dt=0.1, x_bound=1.5),
}


def run_to_termination(env: object) -> tuple[np.ndarray, float]:
    """Steps `env` with full actions until it terminates: its last state, one step beyond
    x_bound, is a state a restore must accept."""
    env.reset(seed=0)  # type: ignore[attr-defined]
    core = env.unwrapped._core  # type: ignore[attr-defined]
    m = env.action_space.shape  # type: ignore[attr-defined]
    for _ in range(100_000):
        _, _, terminated, truncated, info = env.step(np.ones(m))  # type: ignore[attr-defined]
        if terminated:
            return np.atleast_1d(info["x"]), core.x_bound
        assert not truncated, "the episode ended at its time limit before leaving the bound"
    raise AssertionError("never terminated")


@pytest.mark.parametrize("name", list(SINGLE_ENVS))
def test_a_single_env_state_beyond_its_bound_is_refused(name: str) -> None:
    env = SINGLE_ENVS[name]()
    env.reset(seed=0)
    core = env.unwrapped._core
    x, steps, rng = core.__getstate__()
    bound = core.x_bound
    far = 1e9 if isinstance(x, float) else [1e9, *x[1:]]
    just_out = bound * 1.5 if isinstance(x, float) else [bound * 1.5, *x[1:]]
    before = core.__getstate__()
    for state, match in [
        ((far, steps + 1, rng), r"\|x\| must be <= .* one step reaches"),
        ((just_out, steps + 1, rng), r"\|x\| must be <= .* one step reaches"),
        ((np.negative(far).tolist(), steps + 1, rng), r"\|x\| must be <= "),
    ]:
        with pytest.raises(ValueError, match=match):
            core.__setstate__(state)
        assert core.__getstate__() == before
    # A state just beyond the bound, where a terminated episode is, before any step: no.
    nudge = bound * (1 + 1e-12)
    out = nudge if isinstance(x, float) else [nudge, *x[1:]]
    with pytest.raises(ValueError, match="before any step"):
        core.__setstate__((out, 0, rng))
    # The state a terminated episode ends in is restored, and pickles.
    env2 = SINGLE_ENVS[name]()
    last, _ = run_to_termination(env2)
    assert np.max(np.abs(last)) > env2.unwrapped._core.x_bound
    state = env2.unwrapped._core.__getstate__()
    core.__setstate__(state)
    assert core.__getstate__() == state
    assert pickle.loads(pickle.dumps(env2)).unwrapped._core.__getstate__() == state


VECTOR_ENVS = {
    "LQRVectorEnv": lambda: au.LQRVectorEnv(3, dt=0.1, x_bound=1.5),
    "LinearQuadraticVectorEnv": lambda: au.LinearQuadraticVectorEnv(
        3, system="double_integrator", dt=0.1, x_bound=1.5
    ),
}


@pytest.mark.parametrize("name", list(VECTOR_ENVS))
def test_a_vector_env_state_beyond_its_bound_is_refused(name: str) -> None:
    env = VECTOR_ENVS[name]()
    core = env._core
    # Never reset: the zeros of construction.
    x, steps, status, rng, threads = core.__getstate__()
    n = len(x) // 8 // 3
    bound = core.obs_bound
    far = np.full(3 * n, 1e9).tobytes()
    with pytest.raises(ValueError, match=r"never reset, so .*x_bound"):
        core.__setstate__((far, steps, status, rng, threads))
    # A finished episode: one step beyond the bound at most.
    env.reset(seed=0)
    m = env.single_action_space.shape
    for _ in range(100_000):
        _, _, terminated, _, _ = env.step(np.ones((3, *m)))
        if terminated.any():
            break
    x, steps, status, rng, threads = core.__getstate__()
    done = [i for i in range(3) if status[i] == 2]
    assert done, status
    i = done[0]
    xs = np.frombuffer(x, dtype="<f8").copy()
    xs[i * n] = 1e9
    before = core.__getstate__()
    with pytest.raises(ValueError, match=r"finished episode has \|x\| <= .* one step reaches"):
        core.__setstate__((xs.tobytes(), steps, status, rng, threads))
    assert core.__getstate__() == before
    xs[i * n] = -bound * 1.5
    with pytest.raises(ValueError, match=r"finished episode has \|x\| <= "):
        core.__setstate__((xs.tobytes(), steps, status, rng, threads))
    core.__setstate__(before)
    assert pickle.loads(pickle.dumps(env))._core.__getstate__() == before
