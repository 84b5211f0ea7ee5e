"""The learning-rate search: the rate that learns fastest, to the paper's significant
digits (:func:`search_learning_rate`)."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from advantage_updating.experiments._pool import learn_threads
from advantage_updating.experiments.learners import _algorithm, _Setting, default_max_steps

__all__ = ["AROUND_WINDOW", "COARSE_RATES", "FIRST_BUDGET", "RateSearch", "search_learning_rate"]


@dataclass
class RateSearch:
    """The outcome of :func:`search_learning_rate`."""

    rate: float | None
    steps: int | None
    #: Every candidate evaluated, in order: (rate, steps to learn or None).
    trials: list[tuple[float, int | None]] = field(default_factory=list)
    #: The candidates at which some system diverged.
    diverged: list[float] = field(default_factory=list)
    #: How many systems diverged at each candidate, in the order of ``trials``.
    n_diverged: list[int] = field(default_factory=list)
    #: "grid" (the whole search) or "around R" (bracketed from the rate R, see ``around``).
    method: str = "grid"
    #: Time steps run over every candidate (reruns with larger budgets included): the cost.
    steps_run: int = 0

    @property
    def failure(self) -> str | None:
        """Why no rate learned: "diverged" (at every rate tried) or "max_steps"."""
        if self.rate is not None:
            return None
        return "diverged" if len(self.diverged) == len(self.trials) else "max_steps"

    @property
    def least_diverged(self) -> int:
        """The fewest systems that diverged at any candidate (0 if one kept them all)."""
        return min(self.n_diverged, default=0)


def _round_sig(x: float, digits: int) -> float:
    return float(f"{x:.{digits - 1}e}")


def _neighbours(rate: float, digits: int) -> tuple[float, float]:
    """The next smaller and next larger numbers with ``digits`` significant digits."""
    e = math.floor(math.log10(rate))
    unit = 10.0 ** (e - digits + 1)
    m = round(rate / unit)  # the integer mantissa, in [10^(d-1), 10^d)
    lower = (m - 1) * unit if m > 10 ** (digits - 1) else (10**digits - 1) * unit / 10
    return _round_sig(lower, digits), _round_sig((m + 1) * unit, digits)


def _between(lo: float, hi: float, digits: int) -> list[float]:
    """Every number with ``digits`` significant digits strictly between ``lo`` and ``hi``."""
    out = []
    x = _round_sig(lo, digits)
    if x <= lo:
        x = _neighbours(x, digits)[1]
    while x < hi:
        out.append(x)
        x = _neighbours(x, digits)[1]
    return out


#: The default coarse grid of :func:`search_learning_rate`: 1 and 3 per decade, 1e-4 to 30.
COARSE_RATES = tuple(sorted(m * 10.0**k for k in range(-4, 2) for m in (1, 3)))
#: A bracketed search (``around``) first scans the rates within this factor of its start.
AROUND_WINDOW = 1.15
#: The first step budget of the coarse stage (see ``search_learning_rate``).
FIRST_BUDGET = 1024
#: The most systems a search keeps paused to continue (see ``search_learning_rate``).
PAUSED_SYSTEMS = 4_000_000


def search_learning_rate(
    algorithm: str,
    dt: float,
    gamma: float = 0.9,
    reward_noise_std: float = 0.0,
    n_systems: int = 100,
    tol: float = 0.01,
    max_steps: int | None = None,
    seed: int = 0,
    digits: int | None = None,
    coarse: Sequence[float] = COARSE_RATES,
    maximizer: str = "box",
    divergence_bound: float | None = None,
    around: float | None = None,
    system: str | None = None,
    beta_ratio: float = 1.0,
    method: str = "direct",
    phi: float | str | None = None,
    k: float | None = None,
) -> RateSearch:
    """The learning rate that learns fastest, to ``digits`` significant digits.

    The paper's tuning: two significant digits for Q-learning, one for advantage updating
    with alpha = beta = omega (the defaults of ``digits``).

    1. Every rate of the coarse log grid ``coarse`` is tried, from the largest down, with
       step budgets growing fourfold from :data:`FIRST_BUDGET` until one learns: a rate
       that diverges ends its run at once, and one that cannot learn (too small, or too
       large under noise) costs about as much as the best rate, not all of ``max_steps``.
    2. For 1, then 2, ... up to ``digits`` significant digits: every rate with that many
       digits strictly between the best rate's neighbours at the previous precision (on
       the coarse grid, then with one digit fewer) is tried. An exhaustive scan of the
       bracket, not a hill climb: the step counts are integers with long plateaus, on
       which a hill climb stops short of the optimum.

    With ``around`` (for instance the optimum at a neighbouring dt, where the optimum barely
    moves), the search is bracketed instead: every rate with ``digits`` digits within a
    factor :data:`AROUND_WINDOW` of ``around`` is tried, nearest first, and the window grows
    by that factor on a side as long as the best rate is one of the two outermost tried
    there. If ``around`` itself does not learn, the whole search above runs instead.

    ``system``: None for the paper's 1-D learners, or a name of :data:`LQ_SYSTEMS`.
    ``beta_ratio``: advantage updating's beta as a multiple of the searched rate (alpha =
    omega); 1, the paper's single rate, by default. ``method``, ``phi``, ``k``: the form of
    the update and advantage learning's K (:func:`make_learner`). Advantage learning, a
    one-function learner like Q-learning, gets Q-learning's two digits.

    Every candidate runs with the best step count so far as its budget: it cannot win once it
    has run longer, so a losing candidate costs at most one winning run. A candidate given a
    larger budget than it ran out of continues its paused learners rather than starting
    over (the same numbers: a run cut into calls is one run). Ties keep the rate
    found first. The search is deterministic: every candidate uses the same ``seed``.
    """
    algorithm = _algorithm(algorithm)
    if digits is None:
        digits = 1 if algorithm == "advantage_updating" else 2
    if digits < 1:
        raise ValueError(f"digits must be >= 1, got {digits}")
    if around is not None and not (math.isfinite(around) and around > 0):
        raise ValueError(f"around must be a finite rate > 0 or None, got {around!r}")
    setting = _Setting(
        algorithm,
        dt,
        gamma,
        reward_noise_std,
        n_systems,
        tol,
        seed,
        maximizer,
        divergence_bound,
        system,
        beta_ratio,
        method,
        phi,
        k,
    )
    budget = default_max_steps(algorithm, dt) if max_steps is None else max_steps
    # rate -> (steps to learn or None, systems diverged, the step budget it ran with)
    seen: dict[float, tuple[int | None, int, int]] = {}
    # rate -> its learners, paused after the budget it ran out of: a candidate given a
    # larger budget continues from there (a run cut into calls gives the bits of one call),
    # so the fourfold budgets cost the last budget, not their sum. Kept up to
    # PAUSED_SYSTEMS systems in all; past that a candidate reruns from step 0, to the same
    # numbers.
    paused: dict[float, Any] = {}
    search = RateSearch(None, None)

    def evaluate(rate: float, sig: int, cap: int | None = None) -> int | None:
        rate = _round_sig(rate, sig)
        limit = min(budget, cap or budget, search.steps or budget)
        done = 0
        if rate in seen:
            steps, diverged, done = seen[rate]
            # Rerun only a candidate that ran out of a smaller budget than this one.
            if steps is not None or diverged or done >= limit:
                return steps
        learner = paused.pop(rate, None)
        if learner is None:
            learner, done = setting.learner(rate), 0
        result = learner.learn(limit - done, tol=setting.tol, threads=learn_threads())
        ran, diverged = int(result.steps), int(result.n_diverged)
        steps = done + ran if result.learned else None
        search.steps_run += ran
        seen[rate] = (steps, diverged, limit)
        if steps is None and not diverged and (len(paused) + 1) * n_systems <= PAUSED_SYSTEMS:
            paused[rate] = learner
        if steps is not None and (search.steps is None or steps < search.steps):
            search.rate, search.steps = rate, steps
        return steps

    def deepen(rates: Sequence[float], sig: int) -> None:
        """Every rate, in order, with budgets growing fourfold from FIRST_BUDGET until one
        learns: a rate that never learns (too small, or too large under noise) then costs
        about as much as the best one, not the whole ``max_steps``. The first round in
        which one learns is final: the others ran out of at least its step count."""
        cap = FIRST_BUDGET
        pending = list(rates)
        while pending:
            cap = min(cap, budget)
            for rate in pending:
                evaluate(rate, sig, cap)
            if search.rate is not None or cap >= budget:
                return
            pending = [r for r in pending if seen[_round_sig(r, sig)][1] == 0]
            cap *= 4

    try:
        if around is not None:
            start = _round_sig(around, digits)
            deepen([start], digits)
            if search.rate is not None:
                search.method = f"around {start:g}"
                _bracket(evaluate, start, digits, search)
                return search
        deepen(sorted(coarse, reverse=True), digits)
        if search.rate is None:
            return search
        grid = sorted(_round_sig(r, digits) for r in coarse)
        for sig in range(1, digits + 1):
            best = search.rate
            if sig == 1:
                i = grid.index(best)
                lo = grid[i - 1] if i > 0 else best / 3
                hi = grid[i + 1] if i + 1 < len(grid) else best * 3
            else:
                lo, hi = _neighbours(_round_sig(best, sig - 1), sig - 1)
            for rate in _between(lo, hi, sig):
                evaluate(rate, sig)
        return search
    finally:
        for rate, (steps, diverged, _) in seen.items():
            search.trials.append((rate, steps))
            search.n_diverged.append(diverged)
            if diverged:
                search.diverged.append(rate)


def _bracket(
    evaluate: Callable[[float, int], int | None], start: float, digits: int, search: RateSearch
) -> None:
    """The bracketed scan of :func:`search_learning_rate` (``around``), from ``start``."""
    lo, hi = start / AROUND_WINDOW, start * AROUND_WINDOW
    tried: set[float] = {start}
    # At most 1e-4 to 100: the coarse grid's span, and a bound on the window's growth.
    for _ in range(64):
        window = [r for r in _between(lo, hi, digits) if r not in tried]
        for rate in sorted(window, key=lambda r: abs(math.log(r / start))):
            evaluate(rate, digits)
            tried.add(rate)
        ordered = sorted(tried)
        best = search.rate
        grow_low = best in ordered[:2] and lo > 1e-4
        grow_high = best in ordered[-2:] and hi < 100
        if not (grow_low or grow_high):
            return
        if grow_low:
            lo /= AROUND_WINDOW
        if grow_high:
            hi *= AROUND_WINDOW
