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

Its modules, each one idea: :mod:`~advantage_updating.experiments.learners` (the algorithms
and the steps to learn), :mod:`~advantage_updating.experiments.systems` (the n-dimensional
systems by name), :mod:`~advantage_updating.experiments.rate_search`,
:mod:`~advantage_updating.experiments.cases` (sweeps, on the worker pool of ``_pool``),
:mod:`~advantage_updating.experiments.figures` and
:mod:`~advantage_updating.experiments.tables` (CSV files); and the experiments built on them:
:mod:`~advantage_updating.experiments.reproduce` (the paper's figures and report),
:mod:`~advantage_updating.experiments.lq` (Figure 2 on n-dimensional systems),
:mod:`~advantage_updating.experiments.meanfield` (its mean-field analysis) and
:mod:`~advantage_updating.experiments.deep` (deep advantage updating against DDPG and SAC).
"""

from advantage_updating.experiments.cases import Case, run_cases
from advantage_updating.experiments.figures import (
    FIGURE1_DT,
    FIGURE1_MAX_STEPS,
    FIGURE1_NOISE,
    FIGURE2_DTS,
    figure1,
    figure1_cases,
    figure2,
    figure2_cases,
)
from advantage_updating.experiments.learners import (
    ALGORITHMS,
    MAXIMIZERS,
    METHODS,
    PAPER_ALGORITHMS,
    Rates,
    default_max_steps,
    make_learner,
    steps_to_learn,
)
from advantage_updating.experiments.rate_search import (
    AROUND_WINDOW,
    COARSE_RATES,
    FIRST_BUDGET,
    RateSearch,
    search_learning_rate,
)
from advantage_updating.experiments.systems import LQ_SYSTEMS, RANDOM_ACTION_COSTS, lq_system
from advantage_updating.experiments.tables import (
    COLUMNS,
    LQ_COLUMNS,
    format_trials,
    parse_trials,
    read_csv,
    write_csv,
)

__all__ = [
    "ALGORITHMS",
    "AROUND_WINDOW",
    "COARSE_RATES",
    "COLUMNS",
    "FIGURE1_DT",
    "FIGURE1_MAX_STEPS",
    "FIGURE1_NOISE",
    "FIGURE2_DTS",
    "FIRST_BUDGET",
    "LQ_COLUMNS",
    "LQ_SYSTEMS",
    "MAXIMIZERS",
    "METHODS",
    "PAPER_ALGORITHMS",
    "RANDOM_ACTION_COSTS",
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
