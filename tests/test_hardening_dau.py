"""`DAU` as a user who makes every mistake would call it (issue 24): every constructor
argument's bad values (bools, NaN, inf, negative, zero, wrong types, unknown options) give
one clear exception naming the argument. Construction only (no learning), one env."""

from __future__ import annotations

import math
from typing import Any

import pytest

pytest.importorskip("stable_baselines3")

from advantage_updating import LQREnv
from advantage_updating.sb3 import DAU

NAN, INF = math.nan, math.inf

# (keyword, bad value, exception, the start of its message)
CASES: list[tuple[str, Any, type, str]] = [
    *[("dt", v, ValueError, "dt must be") for v in (NAN, INF, -0.1, 0.0, 1e-300, 1e300)],
    ("dt", True, TypeError, "dt must be a real number"),
    ("dt", "0.1", TypeError, "dt must be a real number"),
    ("dt", 0.05, ValueError, "dt=0.05 is not the env's dt"),
    *[
        ("gamma", v, ValueError, "gamma (per second) must be in (0, 1]")
        for v in (NAN, 1.5, 0.0, -1)
    ],
    ("gamma", True, TypeError, "gamma must be a real number"),
    ("gamma", "0.9", TypeError, "gamma must be a real number"),
    ("reward", "nope", ValueError, "reward must be 'integral' or 'rate'"),
    ("reward", True, ValueError, "reward must be 'integral' or 'rate'"),
    *[
        ("learning_rate", v, ValueError, "learning_rate must be finite and >= 0")
        for v in (NAN, INF, -1.0)
    ],
    ("learning_rate", True, TypeError, "learning_rate must be a real number"),
    ("learning_rate", "0.1", TypeError, "learning_rate must be a real number"),
    ("actor_learning_rate", NAN, ValueError, "actor_learning_rate must be finite and >= 0"),
    ("actor_learning_rate", False, TypeError, "actor_learning_rate must be a real number"),
    *[
        ("optimizer_time", v, ValueError, "optimizer_time must be finite and > 0")
        for v in (NAN, INF, -1, 0)
    ],
    ("optimizer_time", True, TypeError, "optimizer_time must be a real number"),
    ("exploration_std", -0.1, ValueError, "exploration_std must be finite and >= 0"),
    ("exploration_std", NAN, ValueError, "exploration_std must be finite and >= 0"),
    ("exploration_time", 0, ValueError, "exploration_time must be finite and > 0"),
    ("target_time", -1, ValueError, "target_time must be finite and >= 0"),
    ("target_time", INF, ValueError, "target_time must be finite and >= 0"),
    ("updates_per_second", 0, ValueError, "updates_per_second must be finite and > 0"),
    ("updates_per_second", True, TypeError, "updates_per_second must be a real number"),
    *[
        ("buffer_size", v, ValueError, "buffer_size must be an integer >= 1")
        for v in (0, -5, 1.5, True, NAN)
    ],
    *[
        ("batch_size", v, ValueError, "batch_size must be an integer >= 1")
        for v in (0, -1, 2.5, True)
    ],
    *[
        ("learning_starts", v, ValueError, "learning_starts must be an integer >= 0")
        for v in (-1, 1.5, True)
    ],
    *[
        ("gradient_steps", v, ValueError, "gradient_steps must be an integer >= -1")
        for v in (-2, 1.5, True)
    ],
    *[("train_freq", v, ValueError, "train_freq must be an integer >= 1") for v in (0, True, 1.5)],
    *[("n_steps", v, ValueError, "n_steps must be an integer >= 1") for v in (0, True)],
    ("seed", -1, ValueError, "seed must be in [0, 2**32)"),
    ("seed", 2**32, ValueError, "seed must be in [0, 2**32)"),
    ("seed", 1.5, TypeError, "seed must be an integer or None"),
    ("seed", True, TypeError, "seed must be an integer or None"),
    ("seed", "0", TypeError, "seed must be an integer or None"),
    ("action_noise", 5, TypeError, "action_noise must be an stable_baselines3 ActionNoise"),
    ("policy_kwargs", 5, TypeError, "policy_kwargs must be a dict or None"),
    ("bogus", 1, TypeError, "DAU.__init__() got an unexpected keyword argument 'bogus'"),
]


@pytest.mark.parametrize(("name", "value", "err", "start"), CASES, ids=lambda v: repr(v)[:30])
def test_every_bad_argument_is_one_clear_error_naming_it(
    name: str, value: Any, err: type, start: str
) -> None:
    with pytest.raises(err) as e:
        DAU("MlpPolicy", LQREnv(dt=0.1), **{name: value})
    assert str(e.value).startswith(start), str(e.value)
