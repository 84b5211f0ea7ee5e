"""Issue 21: ``learn(..., threads=...)`` gives the same bits at every thread count (weights,
diverged flags, generators, step count and the LearnResult), for every learner, algorithm
and method, with and without ``tol``; bad ``threads`` is a clear error; Ctrl-C still stops
a threaded learn promptly and leaves the learner as a shorter run."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import pytest
from test_interrupt import interrupt

import advantage_updating as au

THREADS = [1, 2, 3, 7]
# 8 blocks of 64 systems, the last one partial: 7 threads get one or two blocks each.
N_SYSTEMS = 500


def outcome(make: Callable[[], Any], steps: int, tol: float | None, threads: int | None) -> Any:
    learner = make()
    # Two calls: a run cut into calls is the same run, at every thread count.
    first = learner.learn(steps // 2, tol=tol, threads=threads)
    second = learner.learn(steps - steps // 2, tol=tol, threads=threads)
    return first, second, learner.__getstate__()


def assert_same_bits(make: Callable[[], Any], steps: int, tol: float | None) -> None:
    one = outcome(make, steps, tol, 1)
    for t in [*THREADS[1:], None]:
        assert outcome(make, steps, tol, t) == one, t


PAPER = {
    "AdvantageUpdating": lambda **k: au.AdvantageUpdating(**k),
    "AdvantageUpdating noisy linear": lambda **k: au.AdvantageUpdating(
        reward_noise_std=0.1, maximizer="linear", normalizations_per_step=2, **k
    ),
    "QLearning": lambda **k: au.QLearning(**k),
    "QLearning noisy linear": lambda **k: au.QLearning(
        reward_noise_std=0.1, maximizer="linear", **k
    ),
    # Large rates: some systems diverge, which the criterion must see at every count.
    "QLearning diverging": lambda **k: au.QLearning(alpha=30.0, **k),
}


@pytest.mark.parametrize("tol", [None, 1e-3, 1e-9])
@pytest.mark.parametrize("name", list(PAPER))
def test_paper_learners_are_the_same_bits_at_every_thread_count(
    name: str, tol: float | None
) -> None:
    assert_same_bits(lambda: PAPER[name](n_systems=N_SYSTEMS, seed=5), 1500, tol)


METHODS: list[dict[str, Any]] = [
    {"method": "direct"},
    {"method": "residual", "phi": 0.5},
    {"method": "residual"},  # phi = "auto"
    {"method": "residual_gradient"},
]
CLASSES = {
    "AdvantageUpdating": au.AdvantageUpdating,
    "QLearning": au.QLearning,
    "AdvantageLearning": au.AdvantageLearning,
}


# (2, 1) and (4, 2) run the column kernel, (5, 1) the scalar loop (one thread).
@pytest.mark.parametrize(("n", "m"), [(2, 1), (4, 2), (5, 1)])
@pytest.mark.parametrize("tol", [None, 0.05])
@pytest.mark.parametrize("method", range(len(METHODS)), ids=lambda i: METHODS[i]["method"])
@pytest.mark.parametrize("cls", list(CLASSES))
def test_n_dimensional_learners_are_the_same_bits_at_every_thread_count(
    cls: str, method: int, tol: float | None, n: int, m: int
) -> None:
    system = au.LinearQuadratic.preset("random", n_states=n, n_actions=m, dt=0.1, seed=2)
    n_systems = N_SYSTEMS if (n, m) != (5, 1) else 70

    def make() -> Any:
        return CLASSES[cls](
            n_systems, system=system, alpha=0.2, seed=1, reward_noise_std=0.05, **METHODS[method]
        )

    assert_same_bits(make, 60, tol)


@pytest.mark.parametrize("tol", [None, 1e-3])
def test_more_threads_than_systems_and_one_system(tol: float | None) -> None:
    for n_systems in (1, 3, 64, 65):
        assert_same_bits(lambda n=n_systems: au.QLearning(n_systems=n, seed=2), 800, tol)
    system = au.LinearQuadratic.preset("double_integrator", dt=0.1)
    for n_systems in (1, 65):
        assert_same_bits(
            lambda n=n_systems: au.AdvantageUpdating(n, system=system, seed=3), 40, tol
        )


@pytest.mark.parametrize(
    ("bad", "error"),
    [
        (0, ValueError),
        (-1, ValueError),
        (1025, ValueError),
        (10**30, ValueError),
        (True, TypeError),
        (2.0, TypeError),
        ("2", TypeError),
    ],
)
def test_bad_threads_is_an_error_naming_it(bad: Any, error: type[Exception]) -> None:
    system = au.LinearQuadratic.preset("double_integrator", dt=0.1)
    for learner in (
        au.AdvantageUpdating(4),
        au.QLearning(4),
        au.QLearning(4, system=system),
        au.AdvantageLearning(4, system=system),
    ):
        before = learner.__getstate__()
        with pytest.raises(error, match="threads"):
            learner.learn(10, threads=bad)
        assert learner.__getstate__() == before


def test_threads_1024_is_accepted() -> None:
    learner = au.QLearning(10)
    assert learner.learn(5, threads=1024).steps == 5


INTERRUPTED = """
import time
make = lambda: {make}
learner = make()
READY
try:
    learner.learn(10**9, {tol}threads=2)
except KeyboardInterrupt:
    caught = time.monotonic()
    steps = learner.steps_taken
    twin = make()
    twin.learn(steps, {tol}threads=1)
    assert twin.__getstate__() == learner.__getstate__(), steps
    print("shorter run", steps, caught, flush=True)
    raise
"""


@pytest.mark.serial
@pytest.mark.parametrize(
    ("make", "tol"),
    [
        ("au.AdvantageUpdating(n_systems=100_000)", ""),
        ("au.QLearning(n_systems=100_000, alpha=1e-6)", "tol=1e-12, "),
        (
            "au.AdvantageUpdating(100_000, system=au.LinearQuadratic.preset('random', "
            "n_states=4, n_actions=2, dt=0.1), alpha=1e-6, beta=1e-6, omega=1e-6)",
            "tol=1e-12, ",
        ),
    ],
)
def test_ctrl_c_stops_a_threaded_learn_and_leaves_a_shorter_run(make: str, tol: str) -> None:
    start, _, code, out, err = interrupt(INTERRUPTED.format(make=make, tol=tol), 0.5, 120)
    assert err.strip().splitlines()[-1].startswith("KeyboardInterrupt"), err
    assert out.startswith("shorter run"), (out, err)
    assert code != 0
    # From the signal to the KeyboardInterrupt (CLOCK_MONOTONIC is the machine's), not
    # counting the twin's rerun.
    seconds = float(out.split()[-1]) - start
    assert seconds < 2.0, seconds


def test_the_experiments_workers_share_the_cores() -> None:
    import os

    from advantage_updating.experiments import _pool

    cores = os.cpu_count() or 1
    # The parent (a single job runs in it) uses every core; jobs workers, a share each.
    assert _pool.learn_threads() is None
    for jobs in (1, 2, 3, cores, 4 * cores):
        assert _pool.threads_per_worker(jobs) >= 1
        assert jobs * _pool.threads_per_worker(jobs) <= max(cores, jobs)
    with _pool._local_pool(2) as pool:
        got = {pool.submit(_pool.learn_threads).result() for _ in range(4)}
    assert got == {max(1, cores // 2)}
