"""Figure 2 beyond the paper: n-dimensional linear quadratic systems.

The paper closes: "Further research is necessary to determine whether this is true for
systems other than a simple LQR problem". This experiment measures it the way the paper
measured its own system: 100 learners of each algorithm on one system (see
:data:`advantage_updating.experiments.LQ_SYSTEMS`: the double integrator, the same with an
action cost that keeps its optimal action in the box, and a random 4-state, 2-input system),
the paper's protocol in n dimensions (``AdvantageUpdating`` and ``QLearning`` with
``system=``: states uniform in [-1, 1]^n, the linear reading of the greedy action), the
paper's rate search (alpha = beta = omega for advantage updating, one significant digit;
two for Q-learning), and steps to learn against dt. The criterion is the mean over the
learners of ||K_hat - K||_F below ``rel_tol`` ||K||_F (1%, as the paper's 0.01 is of k1 ~ 0.94).

Next to it, :mod:`advantage_updating.meanfield` says why an algorithm does or does not
learn a system: whether the exact optimum is a fixed point of the learners' expected update
and whether that fixed point attracts them.

``run_preset`` writes ``lq_figure2.csv`` (the columns of ``experiments.LQ_COLUMNS``),
``lq_stability.csv``, ``lq_figure2.png`` and ``lq.md`` (the report section), all from the
run that writes them, into a staging folder that replaces the old files only when complete.
"""

from __future__ import annotations

import csv
import math
import os
import statistics
import time
from collections.abc import Callable, Sequence
from concurrent.futures import as_completed
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from advantage_updating import experiments
from advantage_updating.experiments import (
    LQ_COLUMNS,
    LQ_SYSTEMS,
    Case,
    _results,
    lq_system,
    meanfield,
)
from advantage_updating.experiments._pool import _local_pool, check_jobs
from advantage_updating.experiments.cases import _run_chain

__all__ = [
    "LEARNERS",
    "OUTPUTS",
    "PHIS",
    "PRESETS",
    "STABILITY_COLUMNS",
    "SWEEP_COLUMNS",
    "LQPreset",
    "Learner",
    "figure2_cases",
    "report",
    "run_preset",
    "stability_rows",
    "sweep_rows",
]

OUTPUTS = (
    "lq_figure2.csv",
    "lq_stability.csv",
    "lq_stability_sweep.csv",
    "lq_figure2.png",
    "lq.md",
)


@dataclass(frozen=True)
class Learner:
    """One learner of the sweep: an algorithm, the form of its update (Baird 1995) and its
    options. ``beta_ratio``: advantage updating's beta as a multiple of the rate (the paper
    used one rate for all its updates); ``phi``: the residual form's weight (a number in
    [0, 1] or "auto"); ``k``: advantage learning's K (the learner's default when None)."""

    label: str
    algorithm: str
    beta_ratio: float = 1.0
    method: str = "direct"
    phi: float | str | None = None
    k: float | None = None

    def key(self) -> tuple[Any, ...]:
        return (self.algorithm, self.beta_ratio, self.method, self.phi, self.k)


def _residuals(name: str, algorithm: str) -> tuple[Learner, ...]:
    """An algorithm's residual forms: the residual gradient, then the mix at each phi of
    :data:`PHIS`."""
    return (
        Learner(f"{name}, residual gradient", algorithm, method="residual_gradient"),
        *(
            Learner(f"{name}, residual, phi = {phi}", algorithm, method="residual", phi=phi)
            for phi in PHIS
        ),
    )


#: The residual form's weights the sweep tries: three fixed ones and Baird's rule.
PHIS: tuple[float | str, ...] = (0.1, 0.25, 0.5, "auto")

#: The learners of the sweep: the paper's two algorithms in its direct form, advantage
#: updating also with beta = alpha / 10 (not the paper's: the mean field says a slower value
#: update makes the double integrator's optimum attract it), and every algorithm, advantage
#: learning included, in the residual forms of Baird 1995.
LEARNERS: tuple[Learner, ...] = (
    Learner("advantage updating", "advantage_updating"),
    Learner("advantage updating, beta = alpha / 10", "advantage_updating", beta_ratio=0.1),
    *_residuals("advantage updating", "advantage_updating"),
    Learner("Q-learning", "q_learning"),
    *_residuals("Q-learning", "q_learning"),
    Learner("advantage learning", "advantage_learning"),
    *_residuals("advantage learning", "advantage_learning"),
)


@dataclass(frozen=True)
class LQPreset:
    """One size of the experiment."""

    systems: tuple[str, ...]
    dts: tuple[float, ...]
    #: Also advantage updating at dt = 0 (update 14).
    continuous: bool = True
    seeds: tuple[int, ...] = (0,)
    n_systems: int = 100
    rel_tol: float = 0.01
    #: Advantage updating's step budget (it learns in a dt-independent number of steps
    #: where it learns at all).
    au_max_steps: int = 10_000
    #: Q-learning's budget is q_max_steps + q_steps_per_second / dt.
    q_max_steps: int = 20_000
    q_steps_per_second: float = 200.0
    #: The dts at which the mean-field analysis runs, and its sample size.
    stability_dts: tuple[float, ...] = (0.1,)
    stability_samples: int = 50_000
    #: The learners of the sweep.
    learners: tuple[Learner, ...] = LEARNERS
    #: Systems on which only the paper's learners run (:data:`PAPERS_LEARNERS`): where the
    #: optimal action leaves the box, the optimum is a fixed point of no learner's expected
    #: update (the mean field shows it), so the other forms cost their whole budgets there.
    paper_only: tuple[str, ...] = ()
    #: Systems that run fewer dts or seeds than :attr:`dts` and :attr:`seeds`, as
    #: (system, values) pairs: where the run is costly (the 4 x 2 systems, whose
    #: Q-learning and advantage learning budgets grow like 1/dt) and the rest answers.
    dts_of_system: tuple[tuple[str, tuple[float, ...]], ...] = ()
    seeds_of_system: tuple[tuple[str, tuple[int, ...]], ...] = ()

    def learners_of(self, system: str) -> tuple[Learner, ...]:
        """The learners that run on ``system``."""
        if system in self.paper_only:
            return tuple(v for v in self.learners if v.label in PAPERS_LEARNERS)
        return self.learners

    def dts_of(self, system: str) -> tuple[float, ...]:
        """The dts > 0 that run on ``system``."""
        return dict(self.dts_of_system).get(system, self.dts)

    def seeds_of(self, system: str) -> tuple[int, ...]:
        """The seeds that run on ``system``."""
        return dict(self.seeds_of_system).get(system, self.seeds)

    def reduced(self) -> list[str]:
        """What this preset leaves out of its own dts and seeds, in words (for the report)."""
        out = []
        for name in self.systems:
            dts, seeds = self.dts_of(name), self.seeds_of(name)
            if dts != self.dts:
                out.append(f"{name} at dt = {', '.join(f'{dt:g}' for dt in dts)} only")
            if seeds != self.seeds:
                out.append(
                    f"{name} with seed{'s' if len(seeds) > 1 else ''} "
                    f"{', '.join(map(str, seeds))} only"
                )
        return out


#: The systems of the default and full runs: the paper's own (learned by the n-dimensional
#: learners), three more where the optimal action stays in the box (two copies of it, the
#: double integrator with a larger action cost, a random 4 x 2 one) and the two presets,
#: where the box binds.
SYSTEMS = (
    "paper",
    "paper_2x",
    "double_integrator_r20",
    "random_4x2_r5",
    "double_integrator",
    "random_4x2",
)
#: The systems whose optimal action stays in the box on the protocol's states: there the
#: optimum is a fixed point of every learner's expected update.
UNCLIPPED = ("paper", "paper_2x", "double_integrator_r20", "random_4x2_r5")

PRESETS = {
    "quick": LQPreset(
        systems=("double_integrator_r20",),
        dts=(0.1, 0.03),
        n_systems=20,
        learners=tuple(
            v
            for v in LEARNERS
            if v.label
            in (
                "advantage updating",
                "advantage updating, residual, phi = 0.25",
                "Q-learning",
                "advantage learning",
            )
        ),
        au_max_steps=4_000,
        q_max_steps=20_000,
        q_steps_per_second=200.0,
        stability_samples=20_000,
    ),
    "default": LQPreset(
        systems=SYSTEMS,
        dts=(0.1, 0.01, 0.001),
        paper_only=("double_integrator", "random_4x2"),
        # dt = 0.001 on the 4 x 2 systems is 3/4 of the run's cost (Q-learning's and
        # advantage learning's budgets of 220,000 steps on 13 coarse rates where they do not
        # learn); --full runs it.
        dts_of_system=(("random_4x2_r5", (0.1, 0.01)), ("random_4x2", (0.1, 0.01))),
        au_max_steps=10_000,
        q_max_steps=20_000,
        q_steps_per_second=200.0,
        stability_dts=(0.1, 0.001),
        stability_samples=20_000,
    ),
    "full": LQPreset(
        systems=SYSTEMS,
        dts=(0.1, 0.03, 0.01, 0.003, 0.001),
        seeds=(0, 1, 2),
        # As in the default run: where the box binds no learner's optimum is a fixed point
        # of its expected update (the mean field), so the residual forms would spend their
        # whole budgets there.
        paper_only=("double_integrator", "random_4x2"),
        # Three seeds where the question is (the double integrator, Q-learning's seeds 0
        # and 1 of the issue) and on the paper's system, one elsewhere; dt down to 0.003 on
        # the 4 x 2 systems (dt = 0.001 there is Q-learning's and advantage learning's
        # 220,000-step budgets on 13 rates where they do not learn, most of a run): the
        # whole of it would take over an hour on 2 cores.
        seeds_of_system=(("paper_2x", (0,)), ("random_4x2_r5", (0,)), ("random_4x2", (0,))),
        dts_of_system=(
            ("random_4x2_r5", (0.1, 0.03, 0.01, 0.003)),
            ("random_4x2", (0.1, 0.03, 0.01, 0.003)),
        ),
        au_max_steps=20_000,
        stability_dts=(0.1, 0.01, 0.001),
        # The Monte Carlo sample of the systems where the box binds (elsewhere the
        # quadrature is exact): Newton's method on it is the run's slowest mean field.
        stability_samples=20_000,
    ),
}

STABILITY_COLUMNS = (
    "system",
    "dt",
    "variant",
    "clipped_fraction",
    "residual_at_optimum",
    "max_real_at_optimum",
    "fixed_point_residual",
    "fixed_point_gain_error",
    "max_real_at_fixed_point",
    "stable",
)


def _tol(system: str, dt: float, rel_tol: float) -> float:
    return rel_tol * float(np.linalg.norm(lq_system(system, dt).K))


#: The paper's two algorithms in its direct form (and advantage updating's slower value
#: update), as the experiment ran them before the residual forms.
PAPERS_LEARNERS = ("advantage updating", "advantage updating, beta = alpha / 10", "Q-learning")


def _key(row: dict[str, Any]) -> tuple[Any, ...]:
    return (
        row["algorithm"],
        row.get("beta_ratio", 1.0),
        row.get("method", "direct"),
        row.get("phi"),
        row.get("k"),
    )


def _label(row: dict[str, Any]) -> str:
    """The label of a row's learner."""
    key = _key(row)
    for learner in LEARNERS:
        if learner.key() == key:
            return learner.label
    alg, ratio, method, phi, k = key
    return ", ".join(
        [alg, method]
        + ([f"beta = {ratio:g} alpha"] if ratio != 1.0 else [])
        + ([f"phi = {phi}"] if phi is not None else [])
        + ([f"k = {k:g}"] if k is not None else [])
    )


def figure2_cases(preset: LQPreset) -> list[list[Case]]:
    """One chain per (system, learner, seed): dt from the largest down, each rate search
    bracketed around the optimum at the dt before (``experiments.run_cases``)."""
    chains = []
    for name in preset.systems:
        for seed in preset.seeds_of(name):
            for learner in preset.learners_of(name):
                au = learner.algorithm == "advantage_updating"
                dts = [*preset.dts_of(name)] + ([0.0] if au and preset.continuous else [])
                chain = []
                for dt in dts:
                    budget = (
                        preset.au_max_steps
                        if au
                        else int(preset.q_max_steps + preset.q_steps_per_second / dt)
                    )
                    chain.append(
                        Case(
                            "2",
                            learner.algorithm,
                            dt,
                            tol=_tol(name, dt, preset.rel_tol),
                            n_systems=preset.n_systems,
                            max_steps=budget,
                            seed=seed,
                            maximizer="linear",
                            system=name,
                            beta_ratio=learner.beta_ratio,
                            method=learner.method,
                            phi=learner.phi,
                            k=learner.k,
                        )
                    )
                chains.append(chain)
    # The longest chains (Q-learning's, at the smallest dt) first, for the pool.
    chains.sort(key=lambda c: -sum(x.max_steps or 0 for x in c))
    return chains


def _meanfield_learners(preset: LQPreset) -> list[Learner]:
    """The learners of a preset that have a mean-field ODE: every one but phi = "auto",
    whose phi follows the run (Baird's rule), not a fixed update."""
    return [v for v in preset.learners if v.phi != "auto"]


def _stability(system: str, dt: float, learner: Learner, n_samples: int) -> meanfield.Stability:
    rates = {"beta": learner.beta_ratio} if learner.algorithm == "advantage_updating" else None
    options: dict[str, Any] = {"method": learner.method}
    if learner.phi is not None:
        options["phi"] = learner.phi
    if learner.k is not None:
        options["k"] = learner.k
    return meanfield.stability(
        lq_system(system, dt), learner.algorithm, rates, n_samples=n_samples, **options
    )


def _stability_row(system: str, dt: float, learner: Learner, n_samples: int) -> dict[str, Any]:
    st = _stability(system, dt, learner, n_samples)
    return {
        "system": system,
        "dt": dt,
        "variant": learner.label,
        **asdict(st),
        "stable": st.stable,
    }


def stability_rows(preset: LQPreset) -> list[tuple[str, float, Learner, int]]:
    """The mean-field jobs of a preset: (system, dt, learner, samples)."""
    return [
        (name, dt, v, preset.stability_samples)
        for name in preset.systems
        for dt in preset.stability_dts
        for v in _meanfield_learners(preset)
        if v in preset.learners_of(name)
    ]


#: The stability table over advantage updating's beta/alpha and the residual form's phi, at
#: the first of the preset's stability dts, on the systems whose optimum is a fixed point:
#: ``meanfield.stability_table``'s rows (phi 0 is the direct form, 1 the residual gradient;
#: Q-learning and advantage learning have no beta), with the direct form's beta/alpha
#: boundary beside them.
BETA_RATIOS = (1.0, 0.5, 0.3, 0.2, 0.1)
SWEEP_COLUMNS = (
    "system",
    "dt",
    "algorithm",
    "method",
    "phi",
    "beta_ratio",
    "max_real",
    "stable",
    "quadrature",
    "beta_boundary",
)


def _sweep(
    system: str, dt: float, phis: tuple[float, ...], n: int, algorithm: str
) -> list[dict[str, Any]]:
    s = lq_system(system, dt)
    rows = meanfield.stability_table(
        s, algorithms=(algorithm,), ratios=BETA_RATIOS, phis=phis, n_samples=n
    )
    # The boundary is advantage updating's (the row of the table's other algorithms too).
    boundary = (
        meanfield.beta_boundary(s, n_samples=n) if algorithm == "advantage_updating" else None
    )
    return [{"system": system, "dt": dt, **r, "beta_boundary": boundary} for r in rows]


def sweep_rows(preset: LQPreset) -> list[tuple[str, float, tuple[float, ...], int, str]]:
    """The jobs of the stability table over beta/alpha and phi: (system, dt, phis, samples,
    algorithm), one per system whose optimum is a fixed point and algorithm."""
    phis = tuple(p for p in PHIS if isinstance(p, float))
    return [
        (name, preset.stability_dts[0], phis, preset.stability_samples, alg)
        for name in preset.systems
        if name in UNCLIPPED
        for alg in experiments.ALGORITHMS
    ]


def _write(rows: Sequence[dict[str, Any]], columns: Sequence[str], path: Path) -> None:
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(columns))
        w.writeheader()
        for row in rows:
            w.writerow({k: row[k] for k in columns})


def _describe(row: dict[str, Any]) -> str:
    steps = row["steps_to_learn"]
    return f"{row['system']} {_label(row)} dt={row['dt']:g}: " + (
        f"{steps} steps" if row["learned"] else "not learned"
    )


def run_preset(
    preset: str = "default",
    out: str | os.PathLike[str] = "results-lq",
    jobs: int | None = None,
    progress: Callable[[str], None] | None = None,
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Runs a preset and writes :data:`OUTPUTS` into ``out`` (checked writable before any
    computing; the old files are replaced only once all new ones are written)."""
    from advantage_updating.experiments.reproduce import cpu_model

    try:
        spec = PRESETS[preset]
    except KeyError:
        raise ValueError(f"preset must be one of {tuple(PRESETS)}, got {preset!r}") from None
    check_jobs(jobs)
    with _results.staged(out, OUTPUTS, "lq") as staging:
        start = time.perf_counter()
        cpu_start = _children_cpu()
        chains = figure2_cases(spec)
        stab_jobs = stability_rows(spec)
        sweep_jobs = sweep_rows(spec)
        n = min(jobs or os.cpu_count() or 1, len(chains) + len(stab_jobs) + len(sweep_jobs))
        rows: list[dict[str, Any]] = []
        stab: list[dict[str, Any]] = []
        sweep: list[dict[str, Any]] = []
        with _local_pool(n) as pool:
            futures = {pool.submit(_run_chain, c): "chain" for c in chains}
            futures.update({pool.submit(_stability_row, *j): "stability" for j in stab_jobs})
            futures.update({pool.submit(_sweep, *j): "sweep" for j in sweep_jobs})
            for f in as_completed(futures):
                kind = futures[f]
                if kind == "chain":
                    done = f.result()
                    rows += done
                    for row in done:
                        if progress:
                            progress(_describe(row))
                elif kind == "stability":
                    st = f.result()
                    stab.append(st)
                    if progress:
                        progress(f"mean field: {st['system']} dt={st['dt']:g} {st['variant']}")
                else:
                    sweep += f.result()
        seconds = time.perf_counter() - start
        # The workers' CPU time (the pool has joined them): the run's cost whatever else
        # shares the machine, where the wall time is not.
        cpu = _children_cpu() - cpu_start
        order = {name: i for i, name in enumerate(spec.systems)}
        labels = [v.label for v in spec.learners]
        rows.sort(key=lambda r: (order[r["system"]], r["seed"], labels.index(_label(r)), -r["dt"]))
        stab.sort(key=lambda r: (order[r["system"]], labels.index(r["variant"]), -r["dt"]))
        # The sweep's jobs in the order of their systems and algorithms (stable: each job's
        # rows keep theirs), each row with its system's beta/alpha boundary.
        algs = experiments.ALGORITHMS
        sweep.sort(key=lambda r: (order[r["system"]], algs.index(r["algorithm"])))
        bounds = {r["system"]: r["beta_boundary"] for r in sweep if r["algorithm"] == algs[0]}
        for r in sweep:
            r["beta_boundary"] = bounds.get(r["system"])
        experiments.write_csv(rows, staging / "lq_figure2.csv", LQ_COLUMNS)
        _write(stab, STABILITY_COLUMNS, staging / "lq_stability.csv")
        _write(sweep, SWEEP_COLUMNS, staging / "lq_stability_sweep.csv")
        import matplotlib.pyplot as plt

        from advantage_updating.plotting import plot_lq_figure2

        plt.close(plot_lq_figure2(rows, staging / "lq_figure2.png"))
        header = (
            f"Preset {preset!r}: {len(rows)} rate searches and {len(stab) + len(sweep)} "
            f"mean-field analyses in {seconds:.0f} s wall on {n} processes ({cpu_model()}), "
            f"{cpu:.0f} s of CPU time in them"
            + (f" (load average {_load()})" if _load() else "")
            + "."
        )
        (staging / "lq.md").write_text(report(rows, stab, spec, header, sweep))
    return rows, stab


def _children_cpu() -> float:
    """User + system CPU seconds of this process's joined children (0 where unknown)."""
    try:
        import resource
    except ImportError:  # Windows
        return 0.0
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return float(usage.ru_utime + usage.ru_stime)


def _load() -> str:
    """The 1-minute load average at the end of the run, where the platform has one."""
    try:
        return f"{os.getloadavg()[0]:.1f}"
    except (AttributeError, OSError):
        return ""


# -- the report ------------------------------------------------------------------------------


def _fmt_steps(row: dict[str, Any]) -> str:
    if row["learned"]:
        return f"{row['steps_to_learn']:,} ({row['learning_rate']:g})"
    if row["failure"] == "diverged":
        return f"diverged ({row['n_diverged']}/{row['n_systems']})"
    return f"not in {row['max_steps']:,}"


def _median_steps(rows: Sequence[dict[str, Any]]) -> float | None:
    if not rows or not all(r["learned"] for r in rows):
        return None
    return float(statistics.median(r["steps_to_learn"] for r in rows))


def _found(st: dict[str, Any]) -> bool:
    return bool(st["fixed_point_residual"] < 1e-6)


def _verdict(st: dict[str, Any]) -> str:
    if not _found(st):
        return "no fixed point found near the optimum"
    off = st["fixed_point_gain_error"]
    kind = "stable" if st["max_real_at_fixed_point"] < 0 else "unstable"
    if off <= 1e-6:
        return f"the optimum is a fixed point, {kind}"
    article = "a" if kind == "stable" else "an"
    return f"{article} {kind} fixed point whose gain is {100 * off:.0f}% off K"


def _of(rows: Sequence[dict[str, Any]], name: str, label: str) -> list[dict[str, Any]]:
    return [r for r in rows if r["system"] == name and _label(r) == label]


def _steps_by_dt(mine: Sequence[dict[str, Any]]) -> dict[float, float | None]:
    """The median over seeds of the steps to learn at each dt (None where a seed did not
    learn), dt from the largest down."""
    dts = sorted({r["dt"] for r in mine}, reverse=True)
    return {dt: _median_steps([r for r in mine if r["dt"] == dt]) for dt in dts}


def _growth(steps: dict[float, float | None]) -> tuple[float, float, float] | None:
    """(largest dt, smallest dt > 0, p) where the steps grow like dt^-p between them, for a
    learner that learned at every dt > 0 of at least two; else None."""
    positive = [dt for dt in steps if dt > 0]
    if len(positive) < 2 or any(steps[dt] is None for dt in positive):
        return None
    hi, lo = positive[0], positive[-1]
    p = math.log(steps[lo] / steps[hi]) / math.log(hi / lo)  # type: ignore[operator]
    return hi, lo, p


#: A learner keeps advantage updating's dt-invariance when its steps to learn grow slower
#: than dt^-INVARIANT_EXPONENT as dt shrinks (Q-learning's grow like dt^-1).
INVARIANT_EXPONENT = 0.25


def _invariance(rows: Sequence[dict[str, Any]], preset: LQPreset) -> list[str]:
    lines = []
    for name in preset.systems:
        kept, lost, failed = [], [], []
        for v in preset.learners_of(name):
            g = _growth(_steps_by_dt(_of(rows, name, v.label)))
            if g is None:
                failed.append(v.label)
            elif g[2] < INVARIANT_EXPONENT:
                kept.append(f"{v.label} (dt^-{max(g[2], 0):.2f})")
            else:
                lost.append(f"{v.label} (dt^-{g[2]:.2f})")
        text = f"- **{name}**: "
        text += ("dt-invariant: " + "; ".join(kept) + ". ") if kept else "none dt-invariant. "
        if lost:
            text += "Growing: " + "; ".join(lost) + ". "
        if failed:
            text += "Not learned at every dt: " + "; ".join(failed) + "."
        lines.append(text.rstrip())
    return lines


def _best_residual(rows: Sequence[dict[str, Any]], name: str, algorithm: str) -> str | None:
    """The label of an algorithm's residual mix (among the phis) with the fewest steps summed
    over the dts, among those that learned at every dt; None if none did."""
    best: tuple[float, str] | None = None
    for v in LEARNERS:
        if v.algorithm != algorithm or v.method != "residual":
            continue
        steps = _steps_by_dt(_of(rows, name, v.label))
        if steps and all(s is not None for s in steps.values()):
            total = sum(steps.values())  # type: ignore[arg-type]
            if best is None or total < best[0]:
                best = (total, v.label)
    return None if best is None else best[1]


def _against_q(rows: Sequence[dict[str, Any]], name: str, preset: LQPreset) -> list[str]:
    q = _steps_by_dt(_of(rows, name, "Q-learning"))
    lines = []
    for v in preset.learners_of(name):
        if v.algorithm == "q_learning" and v.method == "direct":
            continue
        steps = _steps_by_dt(_of(rows, name, v.label))
        learned = {dt: s for dt, s in steps.items() if s is not None}
        if not learned:
            continue
        cells = []
        for dt, s in learned.items():
            cell = f"{s:,.0f} at dt = {dt:g}"
            if q.get(dt):
                cell += f" (Q-learning {q[dt]:,.0f}: {q[dt] / s:,.1f}x)"  # type: ignore[operator]
            cells.append(cell)
        missing = [f"{dt:g}" for dt, s in steps.items() if s is None]
        text = f"- {v.label}: " + "; ".join(cells)
        if missing:
            text += f"; not learned at dt = {', '.join(missing)}"
        lines.append(text + ".")
    return lines


def _cost(rows: Sequence[dict[str, Any]], preset: LQPreset) -> list[str]:
    """On each system where an algorithm's direct form learned at every dt: the steps of
    its residual forms as a multiple of the direct form's (median over the dts)."""
    lines = []
    for name in preset.systems:
        for alg, direct in (
            ("advantage_updating", "advantage updating"),
            ("q_learning", "Q-learning"),
            ("advantage_learning", "advantage learning"),
        ):
            base = _steps_by_dt(_of(rows, name, direct))
            if not base or any(s is None for s in base.values()):
                continue
            cells = []
            for v in preset.learners_of(name):
                if v.algorithm != alg or v.method == "direct":
                    continue
                steps = _steps_by_dt(_of(rows, name, v.label))
                ratios = [
                    steps[dt] / base[dt]  # type: ignore[operator]
                    for dt in base
                    if steps.get(dt) is not None
                ]
                if len(ratios) == len(base):
                    cells.append(f"{v.label.split(', ', 1)[1]} {statistics.median(ratios):.2g}x")
                else:
                    cells.append(
                        f"{v.label.split(', ', 1)[1]} learned at {len(ratios)} of {len(base)} dt"
                    )
            if cells:
                lines.append(f"- {name}, {direct}: " + "; ".join(cells) + ".")
    return lines


def _sweep_table(sweep: Sequence[dict[str, Any]], name: str) -> list[str]:
    mine = [r for r in sweep if r["system"] == name]
    if not mine:
        return []
    phis = sorted({r["phi"] for r in mine})
    au = [r for r in mine if r["algorithm"] == "advantage_updating"]
    lines = [
        f"**{name}** (dt = {mine[0]['dt']:g}): the largest real part per unit rate at the "
        "optimum; phi = 0 is the paper's direct form, phi = 1 the residual gradient.",
        "",
        "| learner | " + " | ".join(f"phi = {p:g}" for p in phis) + " |",
        "|---|" + "---:|" * len(phis),
    ]
    groups: list[tuple[str, list[dict[str, Any]]]] = [
        (f"advantage updating, beta = {ratio:g} alpha", [r for r in au if r["beta_ratio"] == ratio])
        for ratio in sorted({r["beta_ratio"] for r in au}, reverse=True)
    ]
    for alg, label in (("q_learning", "Q-learning"), ("advantage_learning", "advantage learning")):
        groups.append((label, [r for r in mine if r["algorithm"] == alg]))
    for label, these in groups:
        if not these:
            continue
        cells = []
        for phi in phis:
            found = [r for r in these if r["phi"] == phi]
            cells.append(f"{found[0]['max_real']:+.4f}" if found else "-")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    bound = mine[0]["beta_boundary"]
    lines.append("")
    if bound is not None:
        lines.append(
            f"The direct form's optimum attracts advantage updating for beta/alpha < "
            f"{bound:.3f} and repels it above (bisection of the largest real part)."
        )
    else:
        direct = [r for r in au if r["phi"] == 0.0]
        stable = all(r["max_real"] < 0 for r in direct)
        lines.append(
            "The direct form's optimum "
            + (
                "attracts advantage updating at every beta/alpha in [0.01, 1]."
                if stable
                else "repels advantage updating at every beta/alpha in [0.01, 1]."
            )
        )
    return [*lines, ""]


def report(
    rows: Sequence[dict[str, Any]],
    stab: Sequence[dict[str, Any]],
    preset: LQPreset,
    header: str,
    sweep: Sequence[dict[str, Any]] = (),
) -> str:
    """The report section: the question, the measured answers, the tables."""
    lo, hi = min(experiments.COARSE_RATES), max(experiments.COARSE_RATES)
    lines = [
        "# Beyond the paper: n-dimensional linear quadratic systems",
        "",
        header,
        "",
        'The paper: "Further research is necessary to determine whether this is true for '
        "systems other than a simple LQR problem.\" Measured here with the paper's protocol "
        f"in n dimensions ({preset.n_systems} learners per algorithm, states uniform in "
        "[-1, 1]^n, actions uniform in [-1, 1]^m on exploring steps, the linear reading of "
        "the greedy action, quadratic V and A or Q with every weight learned by updates "
        "11-14 and 7), the criterion mean ||K_hat - K||_F < "
        f"{100 * preset.rel_tol:g}% of ||K||_F, and next to the paper's direct updates "
        "Baird's (1995) residual forms (the residual gradient, and the mix (1 - phi) direct + "
        "phi residual gradient at a fixed phi or with his rule for phi, 'auto') and "
        "advantage learning (one function A with A = V + (Q - V)/(K dt), here K = 1 per "
        "second).",
        "",
        "Tuning effort, the same for every learner: its own rate search (the paper's: coarse "
        f"grid {lo:g} to {hi:g}, then one significant digit for advantage updating, two for "
        "Q-learning and advantage learning, as the paper tuned its two), each phi a learner "
        "of its own; step budgets "
        f"{preset.au_max_steps:,} for advantage updating and {preset.q_max_steps:,} + "
        f"{preset.q_steps_per_second:g}/dt for Q-learning and advantage learning (whose "
        f"counts grow like 1/dt where they learn); seeds {', '.join(map(str, preset.seeds))}"
        + (f" ({'; '.join(preset.reduced())})" if preset.reduced() else "")
        + ".",
        "",
        "## Answer",
        "",
        "### Which forms keep advantage updating's dt-invariance",
        "",
        "Steps to learn (median over seeds) grow like dt^-p between the largest and the "
        f"smallest dt; a learner is called dt-invariant when p < {INVARIANT_EXPONENT:g} "
        "(Q-learning's p is about 1).",
        "",
        *_invariance(rows, preset),
        "",
    ]
    if "double_integrator_r20" in preset.systems:
        lines += [
            "### The double integrator",
            "",
            "double_integrator_r20, steps to learn (median over seeds) against Q-learning's at "
            "the same dt:",
            "",
            *_against_q(rows, "double_integrator_r20", preset),
            "",
        ]
    cost = _cost(rows, preset)
    if cost:
        lines += [
            "### What the residual forms cost where the direct form learns",
            "",
            "Steps to learn as a multiple of the same algorithm's direct form (median over "
            "the dts):",
            "",
            *cost,
            "",
        ]
    if sweep:
        lines += ["### Stability over beta/alpha and phi (mean field)", ""]
        for name in preset.systems:
            lines += _sweep_table(sweep, name)
    lines += [
        "The mean field: for small rates the learners follow dw/dt = G(w), G their expected "
        "update (`advantage_updating.meanfield`). Where the optimal action stays in the box "
        "the optimum w* is a fixed point (G(w*) ~ 1e-16), and an eigenvalue of dG/dw with a "
        "positive real part there means the learners leave the optimum at any small rate, "
        "growing as exp(Re(lambda) alpha t) over t steps. Where the box binds (the clipped "
        "column: states at which -Kx leaves it) w* is not a fixed point; the fixed point "
        "Newton's method finds from it has another gain, so no learner can meet the "
        "criterion there, however long it runs.",
        "",
        "## Steps to learn",
        "",
        'Each cell: steps to learn at the best rate (the rate), "not in N" when no rate '
        'learned within the budget N, "diverged (k/n)" when every rate that could have '
        "learned diverged (k of n systems at the best).",
        "",
    ]
    for name in preset.systems:
        mine = [r for r in rows if r["system"] == name]
        if not mine:
            continue
        dts = sorted({r["dt"] for r in mine}, reverse=True)
        lines += [
            f"**{name}** ({LQ_SYSTEMS[name][0]})",
            "",
            "| learner | seed | " + " | ".join(f"dt = {dt:g}" for dt in dts) + " |",
            "|---|---:|" + "---:|" * len(dts),
        ]
        for v in preset.learners_of(name):
            for seed in preset.seeds_of(name):
                these = [r for r in _of(mine, name, v.label) if r["seed"] == seed]
                if not these:
                    continue
                cells = []
                for dt in dts:
                    found = [r for r in these if r["dt"] == dt]
                    cells.append(_fmt_steps(found[0]) if found else "-")
                lines.append(f"| {v.label} | {seed} | " + " | ".join(cells) + " |")
        lines.append("")
    lines += [
        "## Mean field (per unit rate)",
        "",
        "| system | dt | learner | clipped | residual at w* | max Re at w* | fixed point's "
        "residual | its gain error | max Re there | |",
        "|---|---:|---|---:|---:|---:|---:|---:|---:|---|",
    ]
    for st in stab:
        found = _found(st)
        lines.append(
            f"| {st['system']} | {st['dt']:g} | {st['variant']} | "
            f"{100 * st['clipped_fraction']:.0f}% | {st['residual_at_optimum']:.1e} | "
            f"{st['max_real_at_optimum']:+.4f} | {st['fixed_point_residual']:.1e} | "
            + (
                f"{_pct(st['fixed_point_gain_error'])} | {st['max_real_at_fixed_point']:+.4f}"
                if found
                else "- | -"
            )
            + f" | {_verdict(st)} |"
        )
    lines.append("")
    return "\n".join(lines)


def _pct(v: float) -> str:
    return "-" if not math.isfinite(v) else f"{100 * v:.2g}%"
