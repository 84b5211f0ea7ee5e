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
    "OUTPUTS",
    "PRESETS",
    "STABILITY_COLUMNS",
    "LQPreset",
    "figure2_cases",
    "report",
    "run_preset",
    "stability_rows",
]

OUTPUTS = ("lq_figure2.csv", "lq_stability.csv", "lq_figure2.png", "lq.md")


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


#: The systems of the default and full runs: two where the optimal action stays in the box
#: and the paper's analysis does or does not cover the dynamics, a random one, and the two
#: presets, where the box binds.
SYSTEMS = ("paper_2x", "double_integrator_r20", "random_4x2_r5", "double_integrator", "random_4x2")

PRESETS = {
    "quick": LQPreset(
        systems=("double_integrator_r20",),
        dts=(0.1, 0.03),
        n_systems=20,
        au_max_steps=4_000,
        q_max_steps=20_000,
        q_steps_per_second=200.0,
        stability_samples=20_000,
    ),
    "default": LQPreset(
        systems=SYSTEMS,
        dts=(0.1, 0.03, 0.01, 0.003, 0.001),
        au_max_steps=10_000,
        q_max_steps=20_000,
        q_steps_per_second=200.0,
        stability_dts=(0.1, 0.001),
        stability_samples=20_000,
    ),
    "full": LQPreset(
        systems=SYSTEMS,
        dts=(0.1, 0.03, 0.01, 0.003, 0.001, 3e-4),
        seeds=(0, 1, 2),
        au_max_steps=100_000,
        stability_dts=(0.1, 0.01, 0.001, 3e-4),
        stability_samples=100_000,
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


#: The learners of the sweep and of the mean-field analysis: (label, algorithm, beta as a
#: multiple of the rate). The paper used one rate for all of advantage updating's updates;
#: "beta = alpha / 10" is not the paper's, and is measured because the mean field says a
#: slower value update makes the double integrator's optimum attract advantage updating.
LEARNERS = (
    ("advantage updating", "advantage_updating", 1.0),
    ("advantage updating, beta = alpha / 10", "advantage_updating", 0.1),
    ("Q-learning", "q_learning", 1.0),
)


def _label(algorithm: str, beta_ratio: float) -> str:
    for label, alg, ratio in LEARNERS:
        if alg == algorithm and (ratio == beta_ratio or alg == "q_learning"):
            return label
    return f"{algorithm}, beta = {beta_ratio:g} alpha"


def figure2_cases(preset: LQPreset) -> list[list[Case]]:
    """One chain per (system, learner, seed): dt from the largest down, each rate search
    bracketed around the optimum at the dt before (``experiments.run_cases``)."""
    chains = []
    for name in preset.systems:
        for seed in preset.seeds:
            for _, alg, ratio in LEARNERS:
                au = alg == "advantage_updating"
                dts = [*preset.dts, 0.0] if au and preset.continuous else list(preset.dts)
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
                            alg,
                            dt,
                            tol=_tol(name, dt, preset.rel_tol),
                            n_systems=preset.n_systems,
                            max_steps=budget,
                            seed=seed,
                            maximizer="linear",
                            system=name,
                            beta_ratio=ratio,
                        )
                    )
                chains.append(chain)
    # The longest chains (Q-learning's, at the smallest dt) first, for the pool.
    chains.sort(key=lambda c: -sum(x.max_steps or 0 for x in c))
    return chains


def _stability_row(system: str, dt: float, variant: int, n_samples: int) -> dict[str, Any]:
    label, algorithm, ratio = LEARNERS[variant]
    rates = {"beta": ratio} if algorithm == "advantage_updating" else None
    st = meanfield.stability(lq_system(system, dt), algorithm, rates, n_samples=n_samples)
    return {"system": system, "dt": dt, "variant": label, **asdict(st), "stable": st.stable}


def stability_rows(preset: LQPreset) -> list[tuple[str, float, int, int]]:
    """The mean-field jobs of a preset: (system, dt, variant index, samples)."""
    return [
        (name, dt, v, preset.stability_samples)
        for name in preset.systems
        for dt in preset.stability_dts
        for v in range(len(LEARNERS))
    ]


def _write_stability(rows: Sequence[dict[str, Any]], path: Path) -> None:
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(STABILITY_COLUMNS))
        w.writeheader()
        for row in rows:
            w.writerow({k: row[k] for k in STABILITY_COLUMNS})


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
        chains = figure2_cases(spec)
        jobs_ = stability_rows(spec)
        n = min(jobs or os.cpu_count() or 1, len(chains) + len(jobs_))
        rows: list[dict[str, Any]] = []
        stab: list[dict[str, Any]] = []
        with _local_pool(n) as pool:
            futures = {pool.submit(_run_chain, c): "chain" for c in chains}
            futures.update({pool.submit(_stability_row, *j): "stability" for j in jobs_})
            for f in as_completed(futures):
                if futures[f] == "chain":
                    done = f.result()
                    rows += done
                    for row in done:
                        if progress:
                            steps = row["steps_to_learn"]
                            who = _label(row["algorithm"], row["beta_ratio"])
                            progress(
                                f"{row['system']} {who} dt={row['dt']:g}: "
                                + (f"{steps} steps" if row["learned"] else "not learned")
                            )
                else:
                    st = f.result()
                    stab.append(st)
                    if progress:
                        progress(f"mean field: {st['system']} dt={st['dt']:g} {st['variant']}")
        seconds = time.perf_counter() - start
        order = {name: i for i, name in enumerate(spec.systems)}
        labels = [v[0] for v in LEARNERS]
        rows.sort(
            key=lambda r: (
                order[r["system"]],
                r["seed"],
                labels.index(_label(r["algorithm"], r["beta_ratio"])),
                -r["dt"],
            )
        )
        stab.sort(key=lambda r: (order[r["system"]], labels.index(r["variant"]), -r["dt"]))
        experiments.write_csv(rows, staging / "lq_figure2.csv", LQ_COLUMNS)
        _write_stability(stab, staging / "lq_stability.csv")
        import matplotlib.pyplot as plt

        from advantage_updating.plotting import plot_lq_figure2

        plt.close(plot_lq_figure2(rows, staging / "lq_figure2.png"))
        header = (
            f"Preset {preset!r}: {len(rows)} rate searches and {len(stab)} mean-field "
            f"analyses in {seconds:.0f} s wall on {n} processes ({cpu_model()})."
        )
        (staging / "lq.md").write_text(report(rows, stab, spec, header))
    return rows, stab


# -- the report ------------------------------------------------------------------------------


def _fmt_steps(row: dict[str, Any]) -> str:
    if row["learned"]:
        return f"{row['steps_to_learn']:,} (rate {row['learning_rate']:g})"
    if row["failure"] == "diverged":
        return f"diverged (best: {row['n_diverged']} of {row['n_systems']})"
    return f"not in {row['max_steps']:,} steps"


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
    return [
        r for r in rows if r["system"] == name and _label(r["algorithm"], r["beta_ratio"]) == label
    ]


def _learned_text(label: str, mine: Sequence[dict[str, Any]]) -> str:
    dts = sorted({r["dt"] for r in mine}, reverse=True)
    steps = {dt: _median_steps([r for r in mine if r["dt"] == dt]) for dt in dts}
    learned = [dt for dt in dts if steps[dt] is not None]
    if not learned:
        return f"{label} reached the criterion at no dt."
    where = ", ".join(f"{steps[dt]:,.0f} steps at dt = {dt:g}" for dt in learned)
    text = f"{label} learned at {len(learned)} of {len(dts)} dt ({where})"
    positive = [dt for dt in learned if dt > 0]
    # Q-learning's count grows like 1/dt (the paper's ~10/dt); say by how much.
    if label.startswith("Q") and len(positive) > 1:
        per = [steps[dt] * dt for dt in positive]  # type: ignore[operator]
        text += f", that is {min(per):.0f}/dt to {max(per):.0f}/dt"
    return text + "."


def _answer(name: str, rows: Sequence[dict[str, Any]], stab: Sequence[dict[str, Any]]) -> str:
    """One system's answer, every number from ``rows`` and ``stab``."""
    text = [f"**{name}** ({LQ_SYSTEMS[name][0]})."]
    for label, _, _ in LEARNERS:
        mine = _of(rows, name, label)
        if mine:
            text.append(_learned_text(label[0].upper() + label[1:], mine))
    q = _of(rows, name, "Q-learning")
    for label, algorithm, _ in LEARNERS:
        if algorithm != "advantage_updating":
            continue
        au = _of(rows, name, label)
        both = sorted(
            {a["dt"] for a in au if a["learned"] and a["dt"] > 0}
            & {b["dt"] for b in q if b["learned"]},
            reverse=True,
        )
        if both:
            dt = both[-1]
            ratio = _median_steps([r for r in q if r["dt"] == dt]) / _median_steps(  # type: ignore[operator]
                [r for r in au if r["dt"] == dt]
            )
            text.append(f"At dt = {dt:g} Q-learning took {ratio:,.1f}x the steps of {label}.")
    parts = []
    for label, _, _ in LEARNERS:
        mine = [st for st in stab if st["system"] == name and st["variant"] == label]
        if mine:
            each = "; ".join(
                f"dt = {st['dt']:g}: {_verdict(st)}"
                + (
                    f" (Re(lambda) up to {st['max_real_at_fixed_point']:+.4f})"
                    if _found(st)
                    else ""
                )
                for st in mine
            )
            parts.append(f"{label[0].upper() + label[1:]}, {each}")
    if parts:
        text.append("Mean field: " + ". ".join(parts) + ".")
    return " ".join(text)


def report(
    rows: Sequence[dict[str, Any]],
    stab: Sequence[dict[str, Any]],
    preset: LQPreset,
    header: str,
) -> str:
    """The report section: the question, the measured answer per system, the tables."""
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
        "11-14 and 7), the paper's rate search (coarse grid "
        f"{lo:g} to {hi:g}, then one significant digit for advantage updating, two for "
        "Q-learning), and the criterion mean ||K_hat - K||_F < "
        f"{100 * preset.rel_tol:g}% of ||K||_F.",
        "",
        "## Answer",
        "",
    ]
    for name in preset.systems:
        lines += [_answer(name, rows, stab), ""]
    lines += [
        "The mean field: for small rates the learners follow dw/dt = G(w), G their expected "
        "update (`advantage_updating.meanfield`). Where the optimal action stays in the box "
        "the optimum w* is a fixed point (G(w*) ~ 1e-16), and an eigenvalue of dG/dw with a "
        "positive real part there means the learners leave the optimum at any small rate, "
        "growing as exp(Re(lambda) alpha t) over t steps. Where the box binds (the clipped "
        "column: states at which -Kx leaves it) w* is not a fixed point; the fixed point "
        "Newton's method finds from it has another gain, so neither algorithm can meet the "
        "criterion there, however long it runs.",
        "",
        "## Steps to learn",
        "",
        "| system | dt | " + " | ".join(label for label, _, _ in LEARNERS) + " |",
        "|---|---:|" + "---:|" * len(LEARNERS),
    ]
    for name in preset.systems:
        for seed in preset.seeds:
            mine = [r for r in rows if r["system"] == name and r["seed"] == seed]
            tag = f"{name}" + (f" (seed {seed})" if len(preset.seeds) > 1 else "")
            for dt in sorted({r["dt"] for r in mine}, reverse=True):
                cells = []
                for label, _, _ in LEARNERS:
                    found = [r for r in _of(mine, name, label) if r["dt"] == dt]
                    cells.append(_fmt_steps(found[0]) if found else "-")
                lines.append(f"| {tag} | {dt:g} | " + " | ".join(cells) + " |")
    lines += [
        "",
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
