"""The paper's Figures 1 and 2 as sweeps: their cases, and their tables."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from concurrent.futures import Executor
from typing import Any

from advantage_updating.experiments.cases import Case, run_cases
from advantage_updating.experiments.learners import PAPER_ALGORITHMS, _maximizers

__all__ = [
    "FIGURE1_DT",
    "FIGURE1_MAX_STEPS",
    "FIGURE1_NOISE",
    "FIGURE2_DTS",
    "figure1",
    "figure1_cases",
    "figure2",
    "figure2_cases",
]

#: Figure 1's defaults: a large time step, noise std from none to ~30% of a typical |R_dt|
#: (for |x|, |u| ~ 0.5 at dt = 0.1, |R_dt| ~ 0.05), and a step budget that lets Q-learning
#: finish at the noisiest level.
FIGURE1_DT = 0.1
FIGURE1_NOISE = (0.0, 0.001, 0.003, 0.01, 0.03)
FIGURE1_MAX_STEPS = 2_000_000
#: Figure 2's defaults: dt from 1 down to 1e-5 in half decades (plus dt = 0).
FIGURE2_DTS = (1.0, 0.3, 0.1, 0.03, 0.01, 3e-3, 1e-3, 3e-4, 1e-4, 3e-5, 1e-5)


def figure1_cases(
    dt: float = FIGURE1_DT,
    noise_levels: Sequence[float] = FIGURE1_NOISE,
    seed: int = 0,
    maximizer: str | Sequence[str] = "box",
    **kwargs: Any,
) -> list[Case]:
    """Figure 1: steps to learn against reward noise at a large dt, both algorithms, under
    each reading in ``maximizer`` ("box", "linear", "both" or a sequence)."""
    kwargs.setdefault("max_steps", FIGURE1_MAX_STEPS)
    return [
        Case("1", alg, dt, float(noise), seed=seed, maximizer=m, **kwargs)
        for m in _maximizers(maximizer)
        for noise in noise_levels
        for alg in PAPER_ALGORITHMS
    ]


def figure2_cases(
    dts: Sequence[float] = FIGURE2_DTS,
    seed: int = 0,
    continuous: bool = True,
    maximizer: str | Sequence[str] = "box",
    **kwargs: Any,
) -> list[Case]:
    """Figure 2: steps to learn against dt, both algorithms, and dt = 0 for advantage
    updating, under each reading in ``maximizer``."""
    cases = []
    for m in _maximizers(maximizer):
        cases += [
            Case("2", alg, float(dt), seed=seed, maximizer=m, **kwargs)
            for dt in dts
            for alg in PAPER_ALGORITHMS
        ]
        if continuous:
            cases.append(Case("2", "advantage_updating", 0.0, seed=seed, maximizer=m, **kwargs))
    return cases


def figure1(
    dt: float = FIGURE1_DT,
    noise_levels: Sequence[float] = FIGURE1_NOISE,
    seed: int = 0,
    executor: Executor | None = None,
    jobs: int | None = None,
    progress: Callable[[dict[str, Any]], None] | None = None,
    maximizer: str | Sequence[str] = "box",
    **kwargs: Any,
) -> list[dict[str, Any]]:
    """Figure 1's table: one row per (reading, noise level, algorithm), each at its best
    rate."""
    cases = figure1_cases(dt, noise_levels, seed, maximizer, **kwargs)
    return run_cases(cases, executor, jobs, progress)


def figure2(
    dts: Sequence[float] = FIGURE2_DTS,
    seed: int = 0,
    continuous: bool = True,
    executor: Executor | None = None,
    jobs: int | None = None,
    progress: Callable[[dict[str, Any]], None] | None = None,
    maximizer: str | Sequence[str] = "box",
    **kwargs: Any,
) -> list[dict[str, Any]]:
    """Figure 2's table: one row per (reading, dt, algorithm), plus dt = 0 for advantage
    updating."""
    cases = figure2_cases(dts, seed, continuous, maximizer, **kwargs)
    return run_cases(cases, executor, jobs, progress)
