"""``advantage-updating reproduce``: the paper's Figures 1 and 2, their tables and a report.

Three presets trade reach for time (wall times on this project's 2-core machine are in the
README): ``quick`` (seconds: a reduced run for tests and a first look, at another dt than the
paper's for Figure 1), ``default`` (a few minutes: both figures' shapes, three seeds) and
``full`` (five seeds, eight noise levels, Figure 2 down to dt = 1e-7 under the linear reading,
where its measured speed-up passes the paper's 160,000, with two of the seeds below
dt = 1e-5, where one search costs minutes; under the box reading down to 1e-5, where
Q-learning stops learning). ``dt_min`` extends Figure 2 further.

Every figure is measured under each reading of the paper's greedy action that ``maximizers``
names (both by default, see ``AdvantageUpdating``), and every number in the report comes
from the rows of the run that writes it. The results are written into a staging folder and
moved into ``out`` together once complete, so ``out`` holds the previous complete results
or the new ones, never a mix.
"""

from __future__ import annotations

import math
import os
import platform
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from advantage_updating import experiments as ex
from advantage_updating.experiments import _results
from advantage_updating.experiments.learners import _maximizers, default_max_steps

__all__ = ["PRESETS", "Preset", "figure2_dts", "prepare_output", "report", "reproduce"]


@dataclass(frozen=True)
class Preset:
    """What one run of ``reproduce`` measures (every row with 100 systems, as the paper)."""

    figure1_dt: float
    figure1_noise: tuple[float, ...]
    figure1_max_steps: int
    figure2_dts: tuple[float, ...]
    seeds: tuple[int, ...] = (0,)
    #: Q-learning's rate searches at dt below this run as one chain per seed and reading,
    #: each bracketed from the optimum at the dt before it (``experiments.run_cases``).
    chain_below: float = 1e-5
    #: Why the preset is not the paper's experiment, if it is not (said beside every claim).
    reduced: str | None = None
    #: The smallest dt of Figure 2 under the box reading, if above the preset's smallest:
    #: there Q-learning stops learning at dt ~ 1e-5, and each smaller dt only costs more.
    box_dt_min: float | None = None
    #: How many of ``seeds`` (the first ones) run Figure 2 at dt below ``small_dt``, where a
    #: single rate search takes minutes; all of them if None. The report says so.
    small_dt_seeds: int | None = None
    small_dt: float = 1e-5


def _half_decades(smallest: float) -> tuple[float, ...]:
    """1, 0.3, 0.1, 0.03, ... down to ``smallest`` (included if it is on that grid)."""
    out = []
    k = 0
    while True:
        for m in (1.0, 0.3):
            v = float(f"{m * 10.0**-k:.1e}")
            if v < smallest * (1 - 1e-9):
                return tuple(out)
            out.append(v)
        k += 1


PRESETS = {
    "quick": Preset(
        0.3,
        (0.0, 0.01, 0.03),
        200_000,
        (1.0, 0.1, 0.01, 1e-3, 1e-4),
        reduced="reduced run (--quick): one seed, Figure 1 at dt = 0.3 instead of 0.1, five dt "
        "for Figure 2; the default and --full presets measure the paper's experiment",
    ),
    "default": Preset(
        ex.FIGURE1_DT, ex.FIGURE1_NOISE, ex.FIGURE1_MAX_STEPS, ex.FIGURE2_DTS, seeds=(0, 1, 2)
    ),
    "full": Preset(
        ex.FIGURE1_DT,
        (0.0, 0.001, 0.002, 0.003, 0.005, 0.01, 0.02, 0.03),
        5_000_000,
        _half_decades(1e-7),
        seeds=(0, 1, 2, 3, 4),
        chain_below=2e-5,
        box_dt_min=1e-5,
        small_dt_seeds=2,
    ),
}


def figure2_dts(preset: Preset, dt_min: float | None = None) -> tuple[float, ...]:
    """The preset's Figure 2 time steps, extended by half decades down to ``dt_min``
    (and ``dt_min`` itself when it is not on that grid)."""
    dts = preset.figure2_dts
    if dt_min is None or dt_min >= min(dts):
        return dts
    extra = [d for d in _half_decades(dt_min) if d < min(dts)]
    if not extra or extra[-1] > dt_min * (1 + 1e-9):
        extra.append(dt_min)
    return dts + tuple(extra)


#: The smallest ``dt_min`` run without ``force``: below it Q-learning's step budget, capped
#: at 2e9 steps (``default_max_steps``), is less than the ~7/dt to 10/dt steps it needs, so
#: each further dt costs the whole budget of every candidate rate and measures nothing new.
DT_MIN_SUPPORTED = 1e-8


def check_dt_min(dt_min: float | None, force: bool = False) -> None:
    """``dt_min``: None or a time step in (0, 1], at least :data:`DT_MIN_SUPPORTED` unless
    ``force``; ValueError (naming ``--dt-min``) otherwise."""
    if dt_min is None:
        return
    if isinstance(dt_min, bool) or not isinstance(dt_min, (int, float)):
        raise ValueError(f"--dt-min must be a number, got {type(dt_min).__name__}")
    if not (math.isfinite(dt_min) and 0 < dt_min <= 1):
        raise ValueError(f"--dt-min must be a time step in (0, 1], got {dt_min:g}")
    if dt_min < DT_MIN_SUPPORTED and not force:
        raise ValueError(
            f"--dt-min {dt_min:g} is below the supported {DT_MIN_SUPPORTED:g}: there "
            "Q-learning's step budget (2e9 steps) is less than the ~10/dt steps it needs, and "
            "every further dt costs hours; add --force to run it anyway"
        )


def figure2_budget(
    preset: str, dt_min: float | None = None, maximizers: str | Sequence[str] = "both"
) -> int:
    """The step budget of Figure 2 (learner-steps: each case's step budget times its number
    of systems, summed over the cases of every seed and reading) with ``dt_min``: the run's
    cost scales with it, since each rate-search candidate runs up to that budget."""
    p = PRESETS[preset]
    dts = figure2_dts(p, dt_min)
    items = _cases("2", p, list(p.seeds), _maximizers(maximizers), dts)
    cases = [c for i in items for c in ((i,) if isinstance(i, ex.Case) else i)]
    return sum((c.max_steps or default_max_steps(c.algorithm, c.dt)) * c.n_systems for c in cases)


#: The files a run writes into ``out``; only these are ever replaced or removed there.
OUTPUTS = ("figure1.csv", "figure1.png", "figure2.csv", "figure2.png", "report.md")


def prepare_output(out: str | os.PathLike[str]) -> Path:
    """Checks that results can be written to ``out`` before any computing: creates it if
    needed (its last level only: its parent must exist) and returns a fresh staging folder
    inside it. ValueError says what is wrong."""
    return _results.prepare(out, "reproduce")[0]


class _Progress:
    """A tqdm bar when stderr is a terminal, else one plain line per finished row."""

    def __init__(self, total: int, desc: str) -> None:
        self.bar = None
        if sys.stderr.isatty():
            try:
                from tqdm.auto import tqdm

                self.bar = tqdm(total=total, desc=desc, unit="case", file=sys.stderr)
            except ImportError:
                pass
        self.desc, self.total, self.done = desc, total, 0

    def __call__(self, row: dict[str, Any]) -> None:
        self.done += 1
        steps = row["steps_to_learn"]
        msg = (
            f"{row['algorithm']} ({row['maximizer']}) dt={row['dt']:g} "
            f"noise={row['reward_noise_std']:g}: "
            f"{'did not learn' if steps is None else f'{steps} steps'} "
            f"(rate {row['learning_rate']}, {row['seconds']:.1f} s)"
        )
        if self.bar is not None:
            self.bar.set_postfix_str(msg, refresh=False)
            self.bar.update(1)
        else:
            print(f"[{self.desc} {self.done}/{self.total}] {msg}", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _cases(
    fig: str,
    p: Preset,
    seeds: Sequence[int],
    maximizers: Sequence[str],
    dts: Sequence[float],
) -> list[ex.Case | tuple[ex.Case, ...]]:
    """The items of one figure: cases, and for Figure 2 one chain per (reading, seed) of
    Q-learning's cases below ``chain_below``, the slowest items, submitted first."""
    items: list[ex.Case | tuple[ex.Case, ...]] = []
    chains: list[tuple[ex.Case, ...]] = []
    for m in maximizers:
        for i, s in enumerate(seeds):
            if fig == "1":
                items += ex.figure1_cases(
                    p.figure1_dt, p.figure1_noise, s, maximizer=m, max_steps=p.figure1_max_steps
                )
                continue
            floor = p.box_dt_min if m == "box" and p.box_dt_min else 0.0
            if p.small_dt_seeds is not None and i >= p.small_dt_seeds:
                floor = max(floor, p.small_dt)
            cases = ex.figure2_cases([d for d in dts if d >= floor], s, maximizer=m)
            chained = [c for c in cases if c.algorithm == "q_learning" and 0 < c.dt < p.chain_below]
            items += [c for c in cases if c not in chained]
            if chained:
                chains.append(tuple(sorted(chained, key=lambda c: -c.dt)))
    return [*chains, *items]


def _sort_key(row: dict[str, Any]) -> tuple[Any, ...]:
    return (
        row["maximizer"] != "box",
        row["seed"],
        -row["dt"] if row["figure"] == "2" else row["reward_noise_std"],
        row["algorithm"],
    )


def reproduce(
    figures: Sequence[str] = ("1", "2"),
    preset: str = "default",
    out: str | os.PathLike[str] = "results",
    jobs: int | None = None,
    executor: Executor | None = None,
    seed: int = 0,
    plot: bool = True,
    maximizers: str | Sequence[str] = "both",
    dt_min: float | None = None,
    progress: bool = True,
    force: bool = False,
) -> dict[str, list[dict[str, Any]]]:
    """Runs the figures, writes ``figure{N}.csv``, ``figure{N}.png`` and ``report.md``.

    ``out`` is checked before any computing (``prepare_output``), and written only once
    every result is there. ``maximizers``: "box", "linear", "both" or a sequence of them.
    ``dt_min`` extends Figure 2 below the preset's smallest dt (see ``figure2_dts``), down
    to :data:`DT_MIN_SUPPORTED` unless ``force``.
    """
    if preset not in PRESETS:
        raise ValueError(f"preset must be one of {sorted(PRESETS)}, got {preset!r}")
    for fig in figures:
        if fig not in ("1", "2"):
            raise ValueError(f"figure must be '1' or '2', got {fig!r}")
    check_dt_min(dt_min, force)
    readings = _maximizers(maximizers)
    p = PRESETS[preset]
    dts = figure2_dts(p, dt_min)
    seeds = [seed + s for s in p.seeds]
    with _results.staged(out, OUTPUTS, "reproduce") as staging:
        tables: dict[str, list[dict[str, Any]]] = {}
        start = time.perf_counter()
        for fig in figures:
            items = _cases(fig, p, seeds, readings, dts)
            total = sum(1 if isinstance(i, ex.Case) else len(i) for i in items)
            bar: Callable[[dict[str, Any]], None] | None = None
            if progress:
                bar = _Progress(total, f"figure {fig}")
            try:
                rows = ex.run_cases(items, executor=executor, jobs=jobs, progress=bar)
            finally:
                if isinstance(bar, _Progress):
                    bar.close()
            rows.sort(key=_sort_key)
            tables[fig] = rows
            ex.write_csv(rows, staging / f"figure{fig}.csv")
            if plot:
                import matplotlib.pyplot as plt

                from advantage_updating import plotting

                draw = plotting.plot_figure1 if fig == "1" else plotting.plot_figure2
                plt.close(draw(rows, staging / f"figure{fig}.png"))
        seconds = time.perf_counter() - start
        (staging / "report.md").write_text(report(tables, preset, seconds, jobs=jobs))
    return tables


def cpu_model() -> str:
    """The CPU's model name (Linux), else what ``platform`` knows."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


# -- the report ------------------------------------------------------------------------------


def _median(values: Sequence[float]) -> float:
    v = sorted(values)
    n = len(v)
    return v[n // 2] if n % 2 else (v[n // 2 - 1] + v[n // 2]) / 2


def _steps(rows: Sequence[dict[str, Any]], algorithm: str, x: str) -> dict[float, float | None]:
    """Median steps to learn over seeds per value of ``x``; None unless every seed learned."""
    groups: dict[float, list[int | None]] = {}
    for r in rows:
        if r["algorithm"] == algorithm:
            groups.setdefault(r[x], []).append(r["steps_to_learn"])
    return {
        k: (None if any(s is None for s in v) else _median([float(s) for s in v if s is not None]))
        for k, v in sorted(groups.items())
    }


def _speedups(rows: Sequence[dict[str, Any]], x: str) -> list[tuple[float, float, float, float]]:
    """(x, AU steps, Q steps, Q / AU) wherever both learned (medians over seeds)."""
    au = _steps(rows, "advantage_updating", x)
    q = _steps(rows, "q_learning", x)
    out = []
    for k in sorted(set(au) & set(q)):
        a, b = au[k], q[k]
        if a is not None and b is not None:
            out.append((k, a, b, b / a))
    return out


def _span(values: Sequence[float], fmt: str = ".0f") -> str:
    lo, hi = min(values), max(values)
    return f"{lo:{fmt}}" if f"{lo:{fmt}}" == f"{hi:{fmt}}" else f"{lo:{fmt}} to {hi:{fmt}}"


def _onset(rows: Sequence[dict[str, Any]], algorithm: str, learned: float, failed: float) -> str:
    """What the runs show where ``algorithm`` stopped learning: at dt = ``failed`` (after
    learning at dt = ``learned``), how its searches' candidates ended (column ``trials``)."""
    at = {
        r["seed"]: r
        for r in rows
        if r["algorithm"] == algorithm and r["dt"] == failed and not r["learned"]
    }
    before = {r["seed"]: r for r in rows if r["algorithm"] == algorithm and r["dt"] == learned}
    seeds = {r["seed"] for r in rows if r["algorithm"] == algorithm and r["dt"] == failed}
    if not at:
        return ""
    n = next(iter(at.values()))["n_systems"]
    out = f"{len(at)} of {len(seeds)} seeds learned at no rate"
    # The rate that learned fastest at the larger dt, tried again at the smaller one.
    blown = []
    for seed, row in at.items():
        prev = before.get(seed)
        rate = prev["learning_rate"] if prev and prev["learned"] else None
        outcome = {r: k for r, s_, k in ex.parse_trials(row["trials"]) if s_ is None}
        if rate is not None and rate in outcome:
            blown.append(outcome[rate])
    if blown:
        out += (
            f"; at the rate that learned fastest at dt = {learned:g}, {_span(blown)} of the "
            f"{n} systems' weights became non-finite"
        )
    trials = [t for row in at.values() for t in ex.parse_trials(row["trials"])]
    diverged = [r for r, _, k in trials if k > 0]
    ran_out = [r for r, s_, k in trials if s_ is None and k == 0]
    if trials:
        out += f"; of all {len(trials)} runs there, {len(diverged)} ended with non-finite weights"
        if ran_out:
            out += (
                f" and {len(ran_out)} ran out of steps (rates {min(ran_out):g} to {max(ran_out):g})"
            )
    return out


def _claims(rows1: list[dict[str, Any]], rows2: list[dict[str, Any]]) -> list[tuple[str, str]]:
    """(claim, what these rows give) for each of the paper's claims, for one reading."""
    out: list[tuple[str, str]] = []
    if rows2:
        au = _steps(rows2, "advantage_updating", "dt")
        q = _steps(rows2, "q_learning", "dt")
        small = [s for d, s in au.items() if 0 < d <= 0.01 and s is not None]
        cell = f"{_span(small)} steps at every dt <= 0.01" if small else "did not learn"
        failed_au = [d for d, s in au.items() if s is None]
        if au.get(0.0) is not None:
            cell += f", {au[0.0]:.0f} at dt = 0 (continuous time)"
        if failed_au:
            cell += "; did not learn at dt = " + ", ".join(f"{d:g}" for d in failed_au)
        out.append(("as dt -> 0, advantage updating learns in a constant ~216 steps", cell))
        per = [(d, s * d) for d, s in q.items() if s is not None and d <= 0.01]
        if per:
            cell = (
                f"{_span([c for _, c in per], '.1f')}/dt steps for "
                f"{min(d for d, _ in per):g} <= dt <= {max(d for d, _ in per):g}"
            )
        else:
            cell = "did not learn at any dt <= 0.01"
        out.append(("Q-learning needs ~10/dt time steps", cell))
        sp = _speedups(rows2, "dt")
        sp = [s for s in sp if s[0] > 0]
        failed = sorted((d for d, s in q.items() if s is None and d > 0), reverse=True)
        if sp:
            d, _, _, ratio = min(sp)
            best = max(sp, key=lambda s: s[3])
            smallest = min(x for x in q if x > 0)
            cell = f"{best[3]:,.0f}x ({best[2]:,.0f} vs {best[1]:.0f} steps) at dt = {best[0]:g}"
            if best[0] == smallest:
                cell += ", the smallest dt simulated"
            elif best[0] != d:
                cell += f"; {ratio:,.0f}x at dt = {d:g}, the smallest dt at which both learned"
            below = [f for f in failed if f < d]
            if below:
                cell += (
                    f"; Q-learning learned at dt = {d:g} and not at dt = {below[0]:g}: "
                    + _onset(rows2, "q_learning", d, below[0])
                )
                if len(below) > 1:
                    cell += f"; nor at any smaller dt ({', '.join(f'{x:g}' for x in below[1:])})"
        else:
            cell = "Q-learning learned at no dt where advantage updating did"
        out.append(("a speed-up of over 160,000 at the smallest dt simulated", cell))
        at = [s for s in sp if abs(s[0] - 0.03) < 1e-12]
        if at:
            out.append(
                (
                    "at dt = 0.03 advantage updating learned about twice as fast",
                    f"{at[0][3]:.2f}x ({at[0][1]:.0f} vs {at[0][2]:.0f} steps)",
                )
            )
    if rows1:
        sp1 = [s for s in _speedups(rows1, "reward_noise_std") if s[0] > 0]
        dt1 = sorted({r["dt"] for r in rows1})
        if sp1:
            best = max(sp1, key=lambda s: s[3])
            cell = f"up to {best[3]:.1f}x (noise std {best[0]:g}, dt = {dt1[0]:g}); " + ", ".join(
                f"{r:.1f}x at {n:g}" for n, _, _, r in sp1
            )
        else:
            cell = "no noise level where both learned"
        out.append(("with noise in the reinforcement, up to 7 times faster", cell))
    every = [("dt", s) for s in _speedups(rows2, "dt")] + [
        ("noise std", s) for s in _speedups(rows1, "reward_noise_std")
    ]
    if every:
        slower = [(k, s) for k, s in every if s[3] < 1]
        cell = (
            f"never slower in these runs ({len(every)} configurations)"
            if not slower
            else f"slower in {len(slower)} of {len(every)} configurations: "
            + ", ".join(
                f"{s[3]:.2f}x at {k} = {s[0]:g} ({s[1]:.0f} vs {s[2]:.0f} steps)" for k, s in slower
            )
        )
        out.append(("advantage updating was never slower than Q-learning", cell))
    return out


def _fewer_seeds(rows: Sequence[dict[str, Any]], seeds: Sequence[int]) -> str:
    """Where Figure 2's rows have fewer seeds than the run (the longest runs of ``full``)."""
    per: dict[float, set[int]] = {}
    for r in rows:
        if r["dt"] > 0:
            per.setdefault(r["dt"], set()).add(r["seed"])
    fewer = sorted((dt for dt, s in per.items() if s != set(seeds)), reverse=True)
    if not fewer:
        return ""
    groups: dict[tuple[int, ...], list[float]] = {}
    for dt in fewer:
        groups.setdefault(tuple(sorted(per[dt])), []).append(dt)
    parts = [
        f"seeds {list(s)} at dt = {', '.join(f'{d:g}' for d in dts)}" for s, dts in groups.items()
    ]
    return " Figure 2 has " + "; ".join(parts) + "."


def report(
    tables: dict[str, list[dict[str, Any]]],
    preset: str,
    seconds: float,
    jobs: int | None = None,
    reduced: str | None = None,
) -> str:
    """A markdown report: each of the paper's claims beside the numbers measured under each
    reading of its greedy action. Every number comes from ``tables`` (and the run's time).
    ``reduced`` says how the run is smaller than the paper's experiment (default: the
    preset's own note), beside every claim."""
    f1, f2 = tables.get("1", []), tables.get("2", [])
    rows = f1 + f2
    seeds = sorted({r["seed"] for r in rows})
    readings = sorted({r["maximizer"] for r in rows}, key=lambda m: (m != "box", m))
    if reduced is None and preset in PRESETS:
        reduced = PRESETS[preset].reduced
    workers = jobs or os.cpu_count()
    lines = [
        "# Baird (1994), advantage updating: the paper's claims, measured",
        "",
    ]
    if reduced:
        lines += [f"**This is a {reduced}.**", ""]
    lines += [
        f"Preset `{preset}`: {seconds:.0f} s wall time on {cpu_model()} "
        f"({os.cpu_count()} cores, {workers} worker processes), Python "
        f"{platform.python_version()}, seeds {seeds}, readings {readings}."
        + _fewer_seeds(f2, seeds),
        "",
        "*Steps to learn*: time steps until the mean |k_hat - k1| of the learners falls below "
        "the tolerance (the rows give n_systems, tol and gamma), each configuration at its "
        "fastest learning rate (Q-learning to two significant digits, advantage updating to "
        "one, alpha = beta = omega), medians over seeds. Nothing stops a learner but "
        "non-finite weights (the paper has no divergence rule). *Readings* of the paper's "
        "greedy action: `box`, the true maximum over [-1, 1]; `linear`, the linear policy's "
        "action clip(-w3 x / (2 w4)). The tables below give every row; `figure*.csv` hold "
        "them with their seeds, rates and searches, so any row can be rerun with "
        "`steps_to_learn`.",
        "",
    ]
    per = {m: dict(_claims(_of(f1, m), _of(f2, m))) for m in readings}
    claims = list(dict.fromkeys(c for m in readings for c in per[m]))
    note = ", reduced run" if reduced else ""
    lines.append("| the paper | " + " | ".join(f"{m} reading{note}" for m in readings) + " |")
    lines.append("|---|" + "---|" * len(readings))
    for c in claims:
        lines.append(f"| {c} | " + " | ".join(per[m].get(c, "n/a") for m in readings) + " |")
    chained = sorted({r["dt"] for r in f2 if (r["search"] or "").startswith("around")})
    if chained:
        lines += [
            "",
            "Q-learning's rate searches at dt = "
            + ", ".join(f"{d:g}" for d in chained)
            + " were bracketed from the optimum at the dt before (column `search`): every "
            f"two-significant-digit rate within a factor {ex.AROUND_WINDOW:g} of it, the window "
            "growing while "
            "the best rate lies at its edge; the others searched the whole grid.",
        ]
    for fig, rows_ in tables.items():
        lines += ["", f"## Figure {fig}", "", _markdown_table(rows_)]
    return "\n".join(lines) + "\n"


def _of(rows: Sequence[dict[str, Any]], reading: str) -> list[dict[str, Any]]:
    return [r for r in rows if r["maximizer"] == reading]


def _markdown_table(rows: Sequence[dict[str, Any]]) -> str:
    cols = [
        "maximizer",
        "algorithm",
        "dt",
        "reward_noise_std",
        "seed",
        "learning_rate",
        "steps_to_learn",
        "failure",
        "n_diverged",
        "candidates_tried",
        "seconds",
    ]
    out = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for r in rows:
        out.append("| " + " | ".join("" if r[c] is None else str(r[c]) for c in cols) + " |")
    return "\n".join(out)
