"""The learners of the experiments: the algorithms and readings by name, their learning
rates, and the paper's measurement, the steps to learn of a batch of learners."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from advantage_updating._core import AdvantageLearning, AdvantageUpdating, QLearning
from advantage_updating.experiments._pool import learn_threads
from advantage_updating.experiments.systems import lq_system

__all__ = [
    "ALGORITHMS",
    "MAXIMIZERS",
    "METHODS",
    "PAPER_ALGORITHMS",
    "Rates",
    "default_max_steps",
    "make_learner",
    "steps_to_learn",
]

ALGORITHMS = ("advantage_updating", "q_learning", "advantage_learning")
#: The paper's two, the algorithms of its figures (the 1-D learners have no other).
PAPER_ALGORITHMS = ALGORITHMS[:2]
#: Baird's (1995) forms of every algorithm's update: the direct gradient step (the paper's),
#: the residual gradient, and their mix with weight ``phi``.
METHODS = ("direct", "residual", "residual_gradient")
#: The paper's two readings of its greedy action (notes section 5).
MAXIMIZERS = ("box", "linear")
_ALIASES = {
    "advantage_updating": "advantage_updating",
    "advantage": "advantage_updating",
    "au": "advantage_updating",
    "q_learning": "q_learning",
    "q": "q_learning",
    "qlearning": "q_learning",
    "advantage_learning": "advantage_learning",
    "al": "advantage_learning",
}
_CLASSES = {
    "advantage_updating": AdvantageUpdating,
    "q_learning": QLearning,
    "advantage_learning": AdvantageLearning,
}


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
            f"algorithm must be one of {ALGORITHMS} (or 'advantage', 'q', 'al'), got {name!r}"
        ) from None


def default_max_steps(algorithm: str, dt: float) -> int:
    """A step budget that comfortably covers learning with a good rate.

    Advantage updating learns in a roughly dt-independent number of steps; Q-learning needs
    O(1/dt) (the paper's ~10/dt), so its budget grows like 1/dt, and so does advantage
    learning's (whether it needs it is what the experiments measure).
    """
    if _algorithm(algorithm) == "advantage_updating" or dt <= 0:
        # (Q-learning and advantage learning at dt <= 0 are refused by the learners.)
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
    method: str = "direct",
    phi: float | str | None = None,
    k: float | None = None,
) -> AdvantageUpdating | QLearning | AdvantageLearning:
    """A batch of ``n_systems`` learners with the given learning ``rates``.

    Rates a mapping leaves out keep the learner's defaults. ``system``: None for the paper's
    1-D learners, or a name from :data:`LQ_SYSTEMS` for learners of that
    ``LinearQuadratic`` system (``system=``), which have no ``divergence_bound``.
    ``method``, ``phi``: the form of the update (:data:`METHODS`; Baird 1995), for the
    learners of a ``system`` only (the paper's 1-D learners are its direct form); ``k``:
    advantage learning's K (the learner's default when None).
    """
    algorithm = _algorithm(algorithm)
    cls = _CLASSES[algorithm]
    if system is not None:
        if divergence_bound is not None:
            raise ValueError(
                "divergence_bound must be None with a system: the n-dimensional learners "
                f"follow the paper (only non-finite weights diverge), got {divergence_bound!r}"
            )
        options: dict[str, object] = {"method": method}
        if phi is not None:
            options["phi"] = phi
        if k is not None:
            options["k"] = k
        return cls(  # type: ignore[no-any-return]
            n_systems,
            system=lq_system(system, dt, gamma),
            reward_noise_std=reward_noise_std,
            seed=seed,
            maximizer=maximizer,
            **options,
            **_rates(algorithm, rates),
        )
    if algorithm == "advantage_learning" or method != "direct" or phi is not None:
        raise ValueError(
            "advantage learning and the residual methods need a system (a name of "
            f"LQ_SYSTEMS, 'paper' for the paper's): got algorithm={algorithm!r}, "
            f"method={method!r} with system=None"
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
    method: str = "direct"
    phi: float | str | None = None
    k: float | None = None

    def __post_init__(self) -> None:
        r = self.beta_ratio
        if not (isinstance(r, int | float) and math.isfinite(r) and r > 0):
            raise ValueError(f"beta_ratio must be a finite number > 0, got {r!r}")

    def measure(self, rates: Rates, max_steps: int) -> tuple[int | None, int]:
        """(steps to learn or None, how many systems diverged)."""
        return self.run(rates, max_steps)[:2]

    def run(self, rates: Rates, max_steps: int) -> tuple[int | None, int, int]:
        """(steps to learn or None, how many systems diverged, time steps run)."""
        result = self.learner(rates).learn(max_steps, tol=self.tol, threads=learn_threads())
        learned = int(result.steps) if result.learned else None
        return learned, int(result.n_diverged), int(result.steps)

    def learner(self, rates: Rates) -> AdvantageUpdating | QLearning | AdvantageLearning:
        """A fresh batch of learners of this setting with ``rates``."""
        if self.beta_ratio != 1.0 and self.algorithm == "advantage_updating":
            if isinstance(rates, Mapping):
                raise ValueError("beta_ratio needs one rate, not a mapping of rates")
            rates = {"alpha": rates, "beta": rates * self.beta_ratio, "omega": rates}
        return make_learner(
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
            method=self.method,
            phi=self.phi,
            k=self.k,
        )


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
