"""Sweeps: a :class:`Case` is one configuration, searched for its best rate and reported as
a row of a results table; :func:`run_cases` runs many, or chains of them, on an executor."""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass, replace
from typing import Any

from advantage_updating.experiments._pool import _local_pool, check_jobs
from advantage_updating.experiments.learners import _algorithm, _Setting, default_max_steps
from advantage_updating.experiments.rate_search import search_learning_rate
from advantage_updating.experiments.tables import format_trials

__all__ = ["Case", "run_cases"]


@dataclass(frozen=True)
class Case:
    """One configuration of a sweep: searched for its best rate, then reported."""

    figure: str
    algorithm: str
    dt: float
    reward_noise_std: float = 0.0
    gamma: float = 0.9
    tol: float = 0.01
    n_systems: int = 100
    max_steps: int | None = None
    seed: int = 0
    #: A fixed learning rate skips the search.
    rate: float | None = None
    maximizer: str = "box"
    divergence_bound: float | None = None
    #: A rate to bracket the search around (``search_learning_rate``'s ``around``).
    around: float | None = None
    #: None: the paper's 1-D learners; else a name of :data:`LQ_SYSTEMS`.
    system: str | None = None
    #: Advantage updating's beta as a multiple of the rate (1: the paper's single rate).
    beta_ratio: float = 1.0
    #: The form of the update (``METHODS``: Baird 1995), its mixing weight ``phi`` (a number
    #: in [0, 1] or "auto", for "residual") and advantage learning's ``k``: for the learners
    #: of a named system only.
    method: str = "direct"
    phi: float | str | None = None
    k: float | None = None


def _run_case(case: Case) -> dict[str, Any]:
    start = time.perf_counter()
    if case.system is None and (
        case.beta_ratio != 1.0 or case.method != "direct" or case.phi is not None or case.k
    ):
        # The 1-D tables (COLUMNS) have no column to record them in.
        raise ValueError(
            "beta_ratio must be 1 and method 'direct' (no phi, no k) for the paper's 1-D "
            f"learners (system=None), got beta_ratio={case.beta_ratio!r}, "
            f"method={case.method!r}, phi={case.phi!r}, k={case.k!r}; a named system's "
            "table records them"
        )
    max_steps = case.max_steps or default_max_steps(case.algorithm, case.dt)
    setting = _Setting(
        _algorithm(case.algorithm),
        case.dt,
        case.gamma,
        case.reward_noise_std,
        case.n_systems,
        case.tol,
        case.seed,
        case.maximizer,
        case.divergence_bound,
        case.system,
        case.beta_ratio,
        case.method,
        case.phi,
        case.k,
    )
    if case.rate is None:
        found = search_learning_rate(
            case.algorithm,
            case.dt,
            case.gamma,
            case.reward_noise_std,
            case.n_systems,
            case.tol,
            max_steps,
            case.seed,
            maximizer=case.maximizer,
            divergence_bound=case.divergence_bound,
            around=case.around,
            system=case.system,
            beta_ratio=case.beta_ratio,
            method=case.method,
            phi=case.phi,
            k=case.k,
        )
        rate, steps, tried, failure = found.rate, found.steps, len(found.trials), found.failure
        method = found.method
        # A learned row's run kept every system; a failed one reports the best any rate did.
        n_diverged = 0 if steps is not None else found.least_diverged
        trials = format_trials(found.trials, found.n_diverged)
    else:
        rate, tried, method = case.rate, 1, "fixed"
        steps, n_diverged = setting.measure(case.rate, max_steps)
        failure = None if steps is not None else ("diverged" if n_diverged else "max_steps")
        trials = format_trials([(rate, steps)], [n_diverged])
    row = {
        "figure": case.figure,
        "algorithm": setting.algorithm,
        "maximizer": case.maximizer,
        "dt": case.dt,
        "reward_noise_std": case.reward_noise_std,
        "learning_rate": rate,
        "steps_to_learn": steps,
        "learned": steps is not None,
        "seed": case.seed,
        "failure": failure,
        "n_diverged": n_diverged,
        "gamma": case.gamma,
        "tol": case.tol,
        "n_systems": case.n_systems,
        "max_steps": max_steps,
        "divergence_bound": case.divergence_bound,
        "search": method,
        "candidates_tried": tried,
        "trials": trials,
        "seconds": round(time.perf_counter() - start, 3),
    }
    if case.system is None:
        return row
    # A row of an n-dimensional system has the columns of LQ_COLUMNS.
    return {
        "system": case.system,
        **row,
        "beta_ratio": case.beta_ratio,
        "method": case.method,
        "phi": case.phi,
        "k": case.k,
    }


def _run_chain(chain: Sequence[Case]) -> list[dict[str, Any]]:
    """Runs cases one after another; each with ``around=None`` and no fixed rate after the
    first is bracketed from the optimum of the case before it, when that one learned."""
    rows: list[dict[str, Any]] = []
    for i, case in enumerate(chain):
        if i > 0 and case.rate is None and case.around is None:
            previous = rows[-1]["learning_rate"]
            if rows[-1]["learned"] and previous is not None:
                case = replace(case, around=previous)
        rows.append(_run_case(case))
    return rows


def run_cases(
    cases: Iterable[Case | Sequence[Case]],
    executor: Executor | None = None,
    jobs: int | None = None,
    progress: Callable[[dict[str, Any]], None] | None = None,
) -> list[dict[str, Any]]:
    """Runs every case, in parallel, and returns the rows in the order of ``cases``.

    An item may also be a *chain*, a sequence of cases run one after another in one worker,
    each searched around the optimum of the one before (see ``_run_chain``); its rows come
    in its order. ``executor``: any :class:`concurrent.futures.Executor`; by default a
    process pool over ``jobs`` local cores (all of them, and never more than the items).
    ``progress`` is called with each finished row.
    """
    chains = [(c,) if isinstance(c, Case) else tuple(c) for c in cases]
    check_jobs(jobs)
    if executor is None:
        jobs = min(jobs or os.cpu_count() or 1, max(len(chains), 1))
        if jobs == 1:
            rows = []
            for chain in chains:
                for row in _run_chain(chain):
                    rows.append(row)
                    if progress:
                        progress(row)
            return rows
        with _local_pool(jobs) as pool:
            return _collect(pool, chains, progress)
    return _collect(executor, chains, progress)


def _collect(
    executor: Executor,
    chains: Sequence[tuple[Case, ...]],
    progress: Callable[[dict[str, Any]], None] | None,
) -> list[dict[str, Any]]:
    futures = [executor.submit(_run_chain, c) for c in chains]
    rows = []
    for f in futures:
        for row in f.result():
            rows.append(row)
            if progress:
                progress(row)
    return rows
