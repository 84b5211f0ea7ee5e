"""The paper's experiments: steps to learn, the learning-rate search, Figures 1 and 2.

The measurement (the paper's "simulation results"): 100 learners of one algorithm run the
protocol side by side, and the number of time steps until the mean |k_hat - k1| over them
falls below ``tol`` is the *steps to learn*. Each configuration uses the learning rate that
learns fastest, found by :func:`search_learning_rate` (two significant digits for Q-learning,
one for advantage updating with alpha = beta = omega, as in the paper).

Every function that builds learners takes ``maximizer``, the reading of the paper's greedy
action (``"box"``: the true maximum over [-1, 1]; ``"linear"``: the linear policy's clipped
action, see ``AdvantageUpdating``), and ``divergence_bound`` (None, the paper's: only
non-finite weights diverge).

Sweeps are lists of independent configurations, or of *chains* (configurations run one
after another, each rate search bracketed from the previous one's optimum), and run on any
:class:`concurrent.futures.Executor`: all local cores by default, or, for instance, the
executor of a ``dask.distributed`` client. Results are tidy tables (lists of dicts, or
pandas-free CSV files) with the columns of :data:`COLUMNS`.
"""

from __future__ import annotations

import csv
import math
import os
import signal
import sys
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from concurrent.futures import Executor, ProcessPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from advantage_updating._core import (
    AdvantageUpdating,
    LinearQuadratic,
    QLearning,
)

__all__ = [
    "ALGORITHMS",
    "COARSE_RATES",
    "COLUMNS",
    "LQ_COLUMNS",
    "LQ_SYSTEMS",
    "MAXIMIZERS",
    "Case",
    "RateSearch",
    "Rates",
    "default_max_steps",
    "figure1",
    "figure1_cases",
    "figure2",
    "figure2_cases",
    "format_trials",
    "lq_system",
    "make_learner",
    "parse_trials",
    "read_csv",
    "run_cases",
    "search_learning_rate",
    "steps_to_learn",
    "write_csv",
]

ALGORITHMS = ("advantage_updating", "q_learning")
#: The paper's two readings of its greedy action (notes section 5).
MAXIMIZERS = ("box", "linear")
_ALIASES = {
    "advantage_updating": "advantage_updating",
    "advantage": "advantage_updating",
    "au": "advantage_updating",
    "q_learning": "q_learning",
    "q": "q_learning",
    "qlearning": "q_learning",
}

#: The columns of every results table, in order.
COLUMNS = (
    "figure",
    "algorithm",
    "maximizer",
    "dt",
    "reward_noise_std",
    "learning_rate",
    "steps_to_learn",
    "learned",
    "seed",
    "failure",
    "n_diverged",
    "gamma",
    "tol",
    "n_systems",
    "max_steps",
    "divergence_bound",
    "search",
    "candidates_tried",
    "trials",
    "seconds",
)

#: The columns of a table of n-dimensional systems (:data:`LQ_SYSTEMS`): the system's name
#: first, and advantage updating's beta as a multiple of its rate last.
LQ_COLUMNS = ("system", *COLUMNS, "beta_ratio")

#: The action costs c (R = c I) tried when choosing a random system whose optimal action
#: stays in the box (``random_4x2_r5``; the rule is tested).
RANDOM_ACTION_COSTS = (1, 2, 5, 10, 20, 50, 100)

#: The n-dimensional systems the experiments know by name: (what it is, its constructor
#: from (dt, gamma)). ``system=None`` everywhere means the paper's own 1-D learners.
LQ_SYSTEMS: dict[str, tuple[str, Callable[[float, float], LinearQuadratic]]] = {
    "paper": (
        "the paper's system, dx/dt = u, r = -x^2 - u^2, learned by the n-dimensional learners",
        lambda dt, gamma: LinearQuadratic.preset("paper", dt=dt, gamma=gamma),
    ),
    "paper_2x": (
        "two decoupled copies of the paper's system, dx/dt = u and r = -|x|^2 - |u|^2 in "
        "two dimensions: a coupled approximator (every weight of 4 x 4 and 2 x 2 symmetric "
        "matrices) on dynamics the paper's analysis covers",
        lambda dt, gamma: LinearQuadratic(
            ((0.0, 0.0), (0.0, 0.0)),
            ((1.0, 0.0), (0.0, 1.0)),
            ((1.0, 0.0), (0.0, 1.0)),
            ((1.0, 0.0), (0.0, 1.0)),
            dt=dt,
            gamma=gamma,
        ),
    ),
    "double_integrator": (
        "the double integrator dx1/dt = x2, dx2/dt = u, r = -(x1^2 + x2^2 + u^2) (the preset)",
        lambda dt, gamma: LinearQuadratic.preset("double_integrator", dt=dt, gamma=gamma),
    ),
    "double_integrator_r20": (
        "the double integrator with the action cost R = 20, r = -(x1^2 + x2^2 + 20 u^2): "
        "its optimal action stays in [-1, 1] on the protocol's states, as the paper's does",
        lambda dt, gamma: _with_action_cost(
            LinearQuadratic.preset("double_integrator", dt=dt, gamma=gamma), 20.0
        ),
    ),
    "random_4x2": (
        "the random 4-state, 2-input preset (seed 0): A, B with N(0, 1/4) entries, Q = I, R = I",
        lambda dt, gamma: LinearQuadratic.preset(
            "random", n_states=4, n_actions=2, seed=0, dt=dt, gamma=gamma
        ),
    ),
    "random_4x2_r5": (
        "a random 4-state, 2-input system whose optimal action stays in the box: the random "
        "preset's seed 7 with R = 5 I, the first seed of 0 to 29 for which some "
        f"R = c I, c in {RANDOM_ACTION_COSTS}, keeps -Kx in [-1, 1]^2 on [-1, 1]^4 (the "
        "smallest such c); seed 0's K keeps a row sum of |K| above 2.2 for every c",
        lambda dt, gamma: _with_action_cost(
            LinearQuadratic.preset("random", n_states=4, n_actions=2, seed=7, dt=dt, gamma=gamma),
            5.0,
        ),
    ),
}


def _with_action_cost(s: LinearQuadratic, scale: float) -> LinearQuadratic:
    """The system ``s`` with its action cost R scaled by ``scale``."""
    return LinearQuadratic(s.A, s.B, s.Q, scale * s.R, s.N, dt=s.dt, gamma=s.gamma)


def lq_system(name: str, dt: float, gamma: float = 0.9) -> LinearQuadratic:
    """The system of :data:`LQ_SYSTEMS` called ``name``, at (dt, gamma)."""
    try:
        build = LQ_SYSTEMS[name][1]
    except (KeyError, TypeError):
        raise ValueError(f"system must be one of {tuple(LQ_SYSTEMS)}, got {name!r}") from None
    return build(dt, gamma)


def _maximizers(maximizer: str | Sequence[str]) -> tuple[str, ...]:
    """One reading, "both", or a sequence of readings, as a tuple of readings."""
    names = (
        MAXIMIZERS
        if maximizer == "both"
        else ((maximizer,) if isinstance(maximizer, str) else tuple(maximizer))
    )
    for m in names:
        if m not in MAXIMIZERS:
            raise ValueError(f"maximizer must be one of {MAXIMIZERS} or 'both', got {m!r}")
    if not names:
        raise ValueError("maximizer must name at least one reading")
    return names


def _algorithm(name: str) -> str:
    try:
        return _ALIASES[name.lower()]
    except (KeyError, AttributeError):
        raise ValueError(
            f"algorithm must be one of {ALGORITHMS} (or 'advantage', 'q'), got {name!r}"
        ) from None


def default_max_steps(algorithm: str, dt: float) -> int:
    """A step budget that comfortably covers learning with a good rate.

    Advantage updating learns in a roughly dt-independent number of steps; Q-learning needs
    O(1/dt) (the paper's ~10/dt), so its budget grows like 1/dt.
    """
    if _algorithm(algorithm) == "advantage_updating" or dt <= 0:
        # (Q-learning at dt <= 0 is refused by the learner itself.)
        return 100_000
    # Q-learning learns in 6/dt to 8/dt steps at its best rate (both readings, dt <= 0.01):
    # 20/dt leaves room for slower rates, and bounds what a rate that cannot learn costs.
    return int(min(2e9, 100_000 + 20 / dt))


#: A learning rate: one number (alpha for Q-learning; alpha = beta = omega for advantage
#: updating, as in the paper) or a mapping of the algorithm's rate names to values.
Rates = float | Mapping[str, float]


def _rates(algorithm: str, rates: Rates) -> dict[str, float]:
    names = ("alpha", "beta", "omega") if algorithm == "advantage_updating" else ("alpha",)
    if isinstance(rates, Mapping):
        unknown = set(rates) - set(names)
        if unknown or not rates:
            raise ValueError(
                f"rates for {algorithm} must be a number or a mapping with keys from {names}, "
                f"got {dict(rates)!r}"
            )
        return dict(rates)
    return dict.fromkeys(names, rates)


def make_learner(
    algorithm: str,
    dt: float,
    rates: Rates,
    *,
    gamma: float = 0.9,
    reward_noise_std: float = 0.0,
    n_systems: int = 100,
    seed: int = 0,
    maximizer: str = "box",
    divergence_bound: float | None = None,
    system: str | None = None,
) -> AdvantageUpdating | QLearning:
    """A batch of ``n_systems`` learners with the given learning ``rates``.

    Rates a mapping leaves out keep the learner's defaults. ``system``: None for the paper's
    1-D learners, or a name from :data:`LQ_SYSTEMS` for learners of that
    ``LinearQuadratic`` system (``system=``), which have no ``divergence_bound``.
    """
    algorithm = _algorithm(algorithm)
    cls = AdvantageUpdating if algorithm == "advantage_updating" else QLearning
    if system is not None:
        if divergence_bound is not None:
            raise ValueError(
                "divergence_bound must be None with a system: the n-dimensional learners "
                f"follow the paper (only non-finite weights diverge), got {divergence_bound!r}"
            )
        return cls(
            n_systems,
            system=lq_system(system, dt, gamma),
            reward_noise_std=reward_noise_std,
            seed=seed,
            maximizer=maximizer,
            **_rates(algorithm, rates),
        )
    return cls(
        n_systems=n_systems,
        dt=dt,
        gamma=gamma,
        reward_noise_std=reward_noise_std,
        seed=seed,
        maximizer=maximizer,
        divergence_bound=divergence_bound,
        **_rates(algorithm, rates),
    )


@dataclass(frozen=True)
class _Setting:
    """Everything but the rate and the step budget that one measurement depends on."""

    algorithm: str
    dt: float
    gamma: float = 0.9
    reward_noise_std: float = 0.0
    n_systems: int = 100
    tol: float = 0.01
    seed: int = 0
    maximizer: str = "box"
    divergence_bound: float | None = None
    system: str | None = None
    beta_ratio: float = 1.0

    def __post_init__(self) -> None:
        r = self.beta_ratio
        if not (isinstance(r, int | float) and math.isfinite(r) and r > 0):
            raise ValueError(f"beta_ratio must be a finite number > 0, got {r!r}")

    def measure(self, rates: Rates, max_steps: int) -> tuple[int | None, int]:
        """(steps to learn or None, how many systems diverged)."""
        return self.run(rates, max_steps)[:2]

    def run(self, rates: Rates, max_steps: int) -> tuple[int | None, int, int]:
        """(steps to learn or None, how many systems diverged, time steps run)."""
        if self.beta_ratio != 1.0 and self.algorithm == "advantage_updating":
            if isinstance(rates, Mapping):
                raise ValueError("beta_ratio needs one rate, not a mapping of rates")
            rates = {"alpha": rates, "beta": rates * self.beta_ratio, "omega": rates}
        learner = make_learner(
            self.algorithm,
            self.dt,
            rates,
            gamma=self.gamma,
            reward_noise_std=self.reward_noise_std,
            n_systems=self.n_systems,
            seed=self.seed,
            maximizer=self.maximizer,
            divergence_bound=self.divergence_bound,
            system=self.system,
        )
        result = learner.learn(max_steps, tol=self.tol)
        learned = int(result.steps) if result.learned else None
        return learned, int(result.n_diverged), int(result.steps)


def steps_to_learn(
    algorithm: str,
    dt: float,
    gamma: float = 0.9,
    reward_noise_std: float = 0.0,
    rates: Rates = 0.1,
    n_systems: int = 100,
    tol: float = 0.01,
    max_steps: int | None = None,
    seed: int = 0,
    maximizer: str = "box",
    divergence_bound: float | None = None,
) -> int | None:
    """Time steps until the mean |k_hat - k1| of ``n_systems`` learners falls below ``tol``.

    The paper's measurement. ``rates`` is one number (alpha for Q-learning, alpha = beta =
    omega for advantage updating) or a mapping such as ``{"alpha": 0.5, "omega": 0.1}``.
    ``None`` when the criterion is not met within ``max_steps`` (default
    :func:`default_max_steps`) or a system diverges (it then never can be).
    """
    if max_steps is None:
        max_steps = default_max_steps(algorithm, dt)
    setting = _Setting(
        _algorithm(algorithm),
        dt,
        gamma,
        reward_noise_std,
        n_systems,
        tol,
        seed,
        maximizer,
        divergence_bound,
    )
    return setting.measure(rates, max_steps)[0]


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
    omega); 1, the paper's single rate, by default.

    Every candidate runs with the best step count so far as its budget: it cannot win once it
    has run longer, so a losing candidate costs at most one winning run. Ties keep the rate
    found first. The search is deterministic: every candidate uses the same ``seed``.
    """
    algorithm = _algorithm(algorithm)
    if digits is None:
        digits = 2 if algorithm == "q_learning" else 1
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
    )
    budget = default_max_steps(algorithm, dt) if max_steps is None else max_steps
    # rate -> (steps to learn or None, systems diverged, the step budget it ran with)
    seen: dict[float, tuple[int | None, int, int]] = {}
    search = RateSearch(None, None)

    def evaluate(rate: float, sig: int, cap: int | None = None) -> int | None:
        rate = _round_sig(rate, sig)
        limit = min(budget, cap or budget, search.steps or budget)
        if rate in seen:
            steps, diverged, ran = seen[rate]
            # Rerun only a candidate that ran out of a smaller budget than this one.
            if steps is not None or diverged or ran >= limit:
                return steps
        steps, diverged, ran = setting.run(rate, limit)
        search.steps_run += ran
        seen[rate] = (steps, diverged, limit)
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


# -- sweeps ----------------------------------------------------------------------------------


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


def _run_case(case: Case) -> dict[str, Any]:
    start = time.perf_counter()
    if case.system is None and case.beta_ratio != 1.0:
        # The 1-D tables (COLUMNS) have no column to record it in.
        raise ValueError(
            f"beta_ratio must be 1 for the paper's 1-D learners (system=None), got "
            f"{case.beta_ratio!r}; a named system's table records it"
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
    return {"system": case.system, **row, "beta_ratio": case.beta_ratio}


def format_trials(trials: Sequence[tuple[float, int | None]], n_diverged: Sequence[int]) -> str:
    """A search's candidates as one table cell, "rate=outcome" joined by ";", in the order
    tried: the steps to learn, "dK" when K systems diverged (which ends a run), or "-" when
    the run used up its step budget (the best count so far, or max_steps)."""
    cells = []
    for (rate, steps), k in zip(trials, n_diverged, strict=True):
        outcome = str(steps) if steps is not None else (f"d{k}" if k else "-")
        cells.append(f"{rate:g}={outcome}")
    return ";".join(cells)


def parse_trials(cell: str | None) -> list[tuple[float, int | None, int]]:
    """:func:`format_trials`' cell back as (rate, steps to learn or None, systems diverged)."""
    out: list[tuple[float, int | None, int]] = []
    for item in (cell or "").split(";"):
        if not item:
            continue
        rate, outcome = item.split("=")
        if outcome.startswith("d"):
            out.append((float(rate), None, int(outcome[1:])))
        elif outcome == "-":
            out.append((float(rate), None, 0))
        else:
            out.append((float(rate), int(outcome), 0))
    return out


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


@contextmanager
def _local_pool(jobs: int) -> Iterator[ProcessPoolExecutor]:
    """A process pool of ``jobs`` workers that die with this process and, on Ctrl-C or a
    failure, are killed at once rather than waited for (they may be minutes into a case)."""
    executor = ProcessPoolExecutor(
        max_workers=jobs, initializer=_init_worker, initargs=(os.getpid(),)
    )
    try:
        yield executor
    except BaseException:
        _kill_workers(executor)
        raise
    finally:
        executor.shutdown(wait=True, cancel_futures=True)


def _init_worker(parent: int) -> None:
    """In a worker: Ctrl-C is the parent's to handle (it stops the workers itself), and on
    Linux the worker is killed when its parent dies, however it dies (SIGKILL, say), rather
    than computing on as an orphan for minutes."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            pr_set_pdeathsig = 1
            ctypes.CDLL(None).prctl(pr_set_pdeathsig, signal.SIGKILL)
        except (OSError, AttributeError):
            return
        if os.getppid() != parent:  # the parent died before prctl
            os._exit(1)


def _kill_workers(executor: Executor) -> None:
    kill = getattr(executor, "kill_workers", None)  # Python >= 3.14
    if callable(kill):
        kill()
        return
    for process in list((getattr(executor, "_processes", None) or {}).values()):
        process.kill()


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
        for alg in ALGORITHMS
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
            for alg in ALGORITHMS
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


# -- tables ----------------------------------------------------------------------------------


def write_csv(
    rows: Sequence[dict[str, Any]],
    path: str | os.PathLike[str],
    columns: Sequence[str] = COLUMNS,
) -> Path:
    """Writes a results table with ``columns`` (:data:`COLUMNS`, or :data:`LQ_COLUMNS` for
    n-dimensional systems); empty cells stand for None (not learned)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(columns), extrasaction="ignore")
        w.writeheader()
        for row in rows:
            w.writerow({k: ("" if row.get(k) is None else row.get(k)) for k in columns})
    return path


_INT_COLUMNS = frozenset(
    {"steps_to_learn", "seed", "n_systems", "max_steps", "candidates_tried", "n_diverged"}
)
_FLOAT_COLUMNS = frozenset(
    {
        "dt",
        "reward_noise_std",
        "learning_rate",
        "gamma",
        "tol",
        "divergence_bound",
        "seconds",
        "beta_ratio",
    }
)
#: The columns that are empty where a value does not apply (None).
_OPTIONAL_COLUMNS = frozenset(
    {
        "learning_rate",
        "steps_to_learn",
        "failure",
        "max_steps",
        "divergence_bound",
        "search",
        "trials",
    }
)
_CHOICES: dict[str, tuple[str, ...]] = {
    "algorithm": ALGORITHMS,
    "maximizer": MAXIMIZERS,
    "learned": ("True", "False"),
    "failure": ("diverged", "max_steps"),
    "system": tuple(LQ_SYSTEMS),
}


def _cell(column: str, text: str) -> Any:
    """One cell of a results table as its value; ValueError says what is wrong with it."""
    if text == "":
        if column in _OPTIONAL_COLUMNS:
            return None
        raise ValueError("is empty")
    if column in _CHOICES and text not in _CHOICES[column]:
        raise ValueError(f"must be one of {_CHOICES[column]}, got {text!r}")
    if column == "learned":
        return text == "True"
    if column in _INT_COLUMNS:
        try:
            return int(text)
        except ValueError:
            raise ValueError(f"must be an integer, got {text!r}") from None
    if column == "trials":
        try:
            parse_trials(text)
        except ValueError:
            raise ValueError(f"must be rate=outcome items joined by ';', got {text!r}") from None
        return text
    if column in _FLOAT_COLUMNS:
        try:
            v = float(text)
        except ValueError:
            raise ValueError(f"must be a number, got {text!r}") from None
        if not math.isfinite(v):
            raise ValueError(f"must be finite, got {text!r}")
        return v
    return text


def read_csv(
    path: str | os.PathLike[str], columns: Sequence[str] = COLUMNS
) -> list[dict[str, Any]]:
    """Reads a table written by :func:`write_csv`, with numbers and booleans restored.

    Every row is checked: the header must hold exactly ``columns`` (default
    :data:`COLUMNS`; :data:`LQ_COLUMNS` for an n-dimensional table), each
    row one field per column, each cell a value of its column's type (a ValueError names
    the file, the line and the column). A leading byte-order mark is allowed.
    """
    columns = tuple(columns)
    path = Path(path)
    rows = []
    with path.open(newline="", encoding="utf-8-sig") as f:
        reader = csv.reader(f)
        try:
            header = next(reader)
        except StopIteration:
            raise ValueError(f"{path}: empty file, expected the header {columns}") from None
        except csv.Error as e:
            raise ValueError(f"{path}, line 1: {e}") from None
        if tuple(header) != columns:
            missing = [c for c in columns if c not in header]
            extra = [c for c in header if c not in columns]
            raise ValueError(
                f"{path}, line 1: the header must be the columns {columns} in order"
                + (f"; missing {missing}" if missing else "")
                + (f"; unknown {extra}" if extra else "")
            )
        try:
            for fields in reader:
                line = reader.line_num
                if len(fields) != len(columns):
                    raise ValueError(
                        f"{path}, line {line}: {len(fields)} fields, expected {len(columns)}"
                    )
                row: dict[str, Any] = {}
                for column, text in zip(columns, fields, strict=True):
                    try:
                        row[column] = _cell(column, text)
                    except ValueError as e:
                        raise ValueError(f"{path}, line {line}, column {column!r}: {e}") from None
                rows.append(row)
        except csv.Error as e:
            raise ValueError(f"{path}, line {reader.line_num}: {e}") from None
    return rows
