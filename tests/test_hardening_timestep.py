"""`TimeStep` as a user who makes every mistake would call it (issue 24): every bad
argument is one clear exception naming it, the wrapped environment left as it was."""

from __future__ import annotations

import math
from typing import Any

import gymnasium
import numpy as np
import pytest

from advantage_updating.envs.wrappers import TimeStep


def pendulum() -> gymnasium.Env[Any, Any]:
    return gymnasium.make("Pendulum-v1")  # dt 0.05 s, 200 steps: 10 s episodes


@pytest.mark.parametrize(
    ("dt", "err", "match"),
    [
        (True, TypeError, "dt must be a real number, got bool"),
        (np.bool_(True), TypeError, "dt must be a real number, got bool"),
        ("0.1", TypeError, "dt must be a real number, got str"),
        (b"0.1", TypeError, "dt must be a real number, got bytes"),
        (1j, TypeError, "dt must be a real number, got complex"),
        (None, TypeError, "dt must be a real number, got NoneType"),
        (np.array([0.1]), TypeError, "dt must be a real number, got ndarray"),
        (math.nan, ValueError, "dt must be finite and > 0, got nan"),
        (math.inf, ValueError, "dt must be finite and > 0, got inf"),
        (-math.inf, ValueError, "dt must be finite and > 0"),
        (-0.01, ValueError, "dt must be finite and > 0"),
        (0, ValueError, "dt must be finite and > 0"),
        (-0.0, ValueError, "dt must be finite and > 0"),
        # An episode of 10 s in more than 2**63 steps: refused with the smallest dt.
        (1e-300, ValueError, r"dt must be >= 1\.0842e-18 for this environment"),
        (5e-324, ValueError, r"dt must be >= .* more than 2\*\*63 steps"),
    ],
)
def test_bad_dt_is_refused_naming_it(dt: Any, err: type, match: str) -> None:
    env = pendulum()
    with pytest.raises(err, match=match):
        TimeStep(env, dt)
    assert env.unwrapped.dt == 0.05  # type: ignore[attr-defined]


@pytest.mark.parametrize(
    ("attr", "err", "match"),
    [
        (5, TypeError, "attr must be a str"),
        (None, TypeError, "attr must be a str"),
        (b"dt", TypeError, "attr must be a str"),
        ("", ValueError, "no positive time step attribute ''"),
        ("nope", ValueError, "no positive time step attribute 'nope'"),
        ("max_speed", None, None),  # a positive number: taken as the step (the user's call)
    ],
)
def test_bad_attr_is_refused_naming_it(attr: Any, err: type | None, match: str | None) -> None:
    env = pendulum()
    if err is None:
        TimeStep(env, 0.01, attr=attr)
        return
    with pytest.raises(err, match=match):
        TimeStep(env, 0.01, attr=attr)
    assert env.unwrapped.dt == 0.05  # type: ignore[attr-defined]


@pytest.mark.parametrize("native", [math.nan, math.inf, -0.05, 0.0, True, "0.05"])
def test_an_env_whose_step_is_not_a_positive_number_is_refused(native: Any) -> None:
    env = pendulum()
    env.unwrapped.dt = native  # type: ignore[attr-defined]
    with pytest.raises(ValueError, match="no positive time step attribute 'dt'"):
        TimeStep(env, 0.01)


@pytest.mark.parametrize("env", [None, 5, "Pendulum-v1"])
def test_what_is_not_an_env_is_refused(env: Any) -> None:
    with pytest.raises(TypeError, match=r"gymnasium\.Env"):
        TimeStep(env, 0.01)


def test_unknown_and_extra_arguments_are_refused() -> None:
    with pytest.raises(TypeError, match="unexpected keyword argument 'foo'"):
        TimeStep(pendulum(), 0.01, foo=3)  # type: ignore[call-arg]
    with pytest.raises(TypeError, match="positional arguments"):
        TimeStep(pendulum(), 0.01, "dt", 3)  # type: ignore[call-arg]


def test_valid_real_numbers_are_accepted() -> None:
    for dt in (np.float32(0.01), np.float64(0.01), 1, 1e-12, 1e300):
        env = TimeStep(pendulum(), dt)
        assert env.dt == float(dt)
        env.reset(seed=0)
        env.step(env.action_space.sample())
